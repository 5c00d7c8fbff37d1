"""Declare a node's parameters from its config section, with descriptors and ranges.

Defaults come from ``config/<file>.yaml`` (``<node>: ros__parameters:``); users override
them with ``--ros-args -p name:=value`` or ``--params-file``. Declaration errors (wrong
type, out of range) become ``ConfigError``s that name the parameter and what is valid;
the core's frozen dataclass then validates the whole set once more.
"""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from msg_defs.errors import ConfigError
from msg_defs.resources import node_parameters

Range = tuple[float, float, bool]


def declare_from_config(node: Node, file: str, ranges: dict[str, Range] | None = None,
                        descriptions: dict[str, str] | None = None) -> dict:
    """Declare every parameter of ``config/<file>.yaml`` for ``node``; return the values."""
    ranges = ranges or {}
    descriptions = descriptions or {}
    defaults = node_parameters(file, node.get_name())
    values = {}
    overrides = node._parameter_overrides
    for name, default in defaults.items():
        given = overrides.get(name)
        if given is not None and isinstance(default, float) and given.type_ == Parameter.Type.INTEGER:
            overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(given.value))  # 1 means 1.0
        desc = ParameterDescriptor(description=descriptions.get(name, f"see config/{file}.yaml"))
        if name in ranges and not isinstance(default, bool):
            low, high, _ = ranges[name]
            if isinstance(default, int):
                desc.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
            elif isinstance(default, float):
                desc.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high))]
        try:
            values[name] = node.declare_parameter(name, default, desc).value
        except InvalidParameterTypeException as exc:
            raise ConfigError(f"parameter {name}: {exc}; expected {type(default).__name__} like {default!r}") from exc
        except InvalidParameterValueException as exc:
            low, high, _ = ranges.get(name, (None, None, False))
            raise ConfigError(f"parameter {name} is out of range [{low}, {high}]: {exc}") from exc
        except ParameterUninitializedException as exc:
            raise ConfigError(f"parameter {name} has no value: {exc}") from exc
    undeclared = sorted(set(overrides) - set(values) - {"use_sim_time"})
    if undeclared:
        raise ConfigError(f"unknown parameters {undeclared} for {node.get_name()}; valid: {', '.join(values)}")
    return values
