"""Keys of config/planner.yaml that belong to the ``ldog_planner`` node, not to PlannerParams."""

NODE_KEYS: tuple[str, ...] = ("goal_x", "goal_y", "planner", "start_delay", "map_file")


def planner_section(params: dict) -> dict:
    """The PlannerParams part of the ``ldog_planner`` parameter mapping."""
    return {k: v for k, v in params.items() if k not in NODE_KEYS}
