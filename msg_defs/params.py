"""Building a frozen parameter dataclass from a flat ROS-parameter mapping."""

from __future__ import annotations

from dataclasses import fields
from typing import Any, Self


class FromParams:
    """Mixin for frozen dataclasses: ``from_params`` takes the keys that are its fields."""

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> Self:
        """Build from a ROS-parameter mapping (keys not of this class are ignored)."""
        return cls(**{f.name: params[f.name] for f in fields(cls) if f.name in params})


KEY_VALUE_SEPARATOR = "="


def parse_key_values(items, option: str, error=None) -> dict[str, Any]:
    """``["kp_knee=20", "id_method=kkt"]`` -> ``{"kp_knee": 20, "id_method": "kkt"}`` (values read
    as YAML scalars). A malformed item raises ``error`` (default ConfigError) naming it and ``option``."""
    import yaml

    from msg_defs.errors import ConfigError

    error = error or ConfigError
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition(KEY_VALUE_SEPARATOR)
        if not sep or not key.strip():
            raise error(f"{option} {item!r} must look like key{KEY_VALUE_SEPARATOR}value, e.g. kp_knee=20")
        try:
            out[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise error(f"{option} {item!r}: the value is not a valid scalar: {exc}") from None
    return out
