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
