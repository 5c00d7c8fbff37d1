"""Keys of config/planner.yaml that belong to the ``ldog_planner`` node, not to PlannerParams."""

NODE_KEYS: tuple[str, ...] = ("goal_x", "goal_y", "planner", "start_delay", "map_file")


def planner_section(params: dict) -> dict:
    """The PlannerParams part of the ``ldog_planner`` parameter mapping."""
    return {k: v for k, v in params.items() if k not in NODE_KEYS}


def planner_params_with(overrides: dict):
    """config/planner.yaml's PlannerParams with ``overrides`` (its keys) replaced; ConfigError names
    an unknown key or a bad value. Imports the planner only when called."""
    from ldog_planner.plan import PlannerParams
    from msg_defs.resources import node_parameters

    return PlannerParams.from_params(planner_section(node_parameters("planner", "ldog_planner")) | overrides)


def default_start_delay() -> float:
    """The ``ldog_planner`` node's ``start_delay`` from config/planner.yaml: plan time 0 is this
    long (s of sim time) after the start state."""
    from msg_defs.resources import node_parameters

    return float(node_parameters("planner", "ldog_planner")["start_delay"])
