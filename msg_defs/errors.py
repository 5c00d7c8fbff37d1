"""Project exception types: each names the bad value and what is valid."""

from __future__ import annotations


class LdogError(Exception):
    """Base class of every error the ldog stack raises on purpose."""


class ConfigError(LdogError, ValueError):
    """A parameter, config file or command-line value is invalid."""


class ModelError(LdogError):
    """The robot model (URDF) is missing or malformed."""


class PlanningError(LdogError):
    """A walk plan cannot be made; the message says where and why."""


class SimulationError(LdogError):
    """The simulator was asked for something its state does not allow."""


class MessageError(LdogError, ValueError):
    """A received message is malformed (NaN, wrong size, unknown names)."""


def check_choice(name: str, value: str, valid: tuple[str, ...] | list[str]) -> str:
    """Return ``value`` if it is one of ``valid``, else raise ConfigError listing them."""
    if value not in valid:
        raise ConfigError(f"{name}={value!r} is not valid; choose one of: {', '.join(valid)}")
    return value


def check_range(name: str, value: float, low: float | None = None, high: float | None = None,
                *, low_open: bool = False) -> float:
    """Return ``value`` if it lies in [low, high] (or (low, high] with ``low_open``)."""
    import math

    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ConfigError(f"{name}={value!r} must be a finite number")
    too_low = low is not None and (value <= low if low_open else value < low)
    too_high = high is not None and value > high
    if too_low or too_high:
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        bracket = "(" if low_open else "["
        raise ConfigError(f"{name}={value!r} is out of range {bracket}{lo}, {hi}]")
    return float(value)
