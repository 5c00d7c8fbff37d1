"""Keys of config/controller.yaml that belong to the ``ldog_controller`` node, not to ControllerConfig."""

NODE_KEYS: tuple[str, ...] = ("wait_for_plan", "wait_for_subscribers", "sway_amplitude", "sway_period")


def controller_section(params: dict) -> dict:
    """The ControllerConfig part of the ``ldog_controller`` parameter mapping."""
    return {k: v for k, v in params.items() if k not in NODE_KEYS}
