"""Parameters of the simulator, validated once (``SimConfig.from_params``)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from msg_defs.errors import ConfigError, check_choice, check_range

MODES = ("lockstep", "realtime")
MAX_LATENCY_TICKS = 50
PERIOD_RATIO_TOLERANCE = 1e-9


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines a simulation run; with ``seed`` it is reproducible.

    Periods in seconds; noise values are standard deviations (rad, rad/s, N, m, rad);
    ``latency_ticks`` delays every sensor reading by that many control ticks.
    An ``obstacle_height`` of 0 means no unperceived obstacle.
    """

    course: str = "flat"
    mode: str = "lockstep"
    seed: int = 0
    control_period: float = 0.002
    physics_period: float = 0.001
    gui: bool = False
    urdf: str = ""
    start_x: float = 0.0
    start_y: float = 0.0
    obstacle_height: float = 0.0
    obstacle_x: float = 0.45
    obstacle_y: float = 0.06
    foot_friction: float = 0.8
    joint_damping: float = 0.0
    joint_friction: float = 0.0
    contact_threshold: float = 0.5
    noise_joint_angle: float = 0.0
    noise_joint_velocity: float = 0.0
    noise_foot_force: float = 0.0
    noise_gyro: float = 0.0
    noise_accel: float = 0.0
    noise_mocap_position: float = 0.0
    latency_ticks: int = 0
    fall_height: float = 0.06
    fall_tilt: float = 1.0
    command_timeout: float = 1.0
    map_resolution: float = 0.01

    def __post_init__(self) -> None:
        from ldog_sim.terrain import course_names

        check_choice("course", self.course, course_names())
        check_choice("mode", self.mode, MODES)
        check_range("control_period", self.control_period, 0.0, 0.1, low_open=True)
        check_range("physics_period", self.physics_period, 0.0, 0.01, low_open=True)
        ratio = self.control_period / self.physics_period
        if abs(ratio - round(ratio)) > PERIOD_RATIO_TOLERANCE * ratio or round(ratio) < 1:
            raise ConfigError(f"control_period={self.control_period} must be a whole multiple of "
                              f"physics_period={self.physics_period}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed={self.seed!r} must be a non-negative integer")
        check_range("obstacle_height", self.obstacle_height, 0.0, 0.10)
        check_range("foot_friction", self.foot_friction, 0.0, 5.0)
        check_range("joint_damping", self.joint_damping, 0.0, 1.0)
        check_range("joint_friction", self.joint_friction, 0.0, 1.0)
        check_range("contact_threshold", self.contact_threshold, 0.0, 100.0)
        for f in fields(self):
            if f.name.startswith("noise_"):
                check_range(f.name, getattr(self, f.name), 0.0, 10.0)
        if not isinstance(self.latency_ticks, int) or not 0 <= self.latency_ticks <= MAX_LATENCY_TICKS:
            raise ConfigError(f"latency_ticks={self.latency_ticks!r} is out of range [0, {MAX_LATENCY_TICKS}]")
        check_range("fall_height", self.fall_height, 0.0, 1.0)
        check_range("fall_tilt", self.fall_tilt, 0.0, math.pi, low_open=True)
        check_range("command_timeout", self.command_timeout, 0.0, 60.0, low_open=True)
        check_range("map_resolution", self.map_resolution, 0.0, 0.2, low_open=True)

    @property
    def substeps(self) -> int:
        return round(self.control_period / self.physics_period)

    @staticmethod
    def from_params(params: dict) -> SimConfig:
        """Build from a parameter mapping (e.g. ``config/sim.yaml``); unknown keys are refused."""
        known = {f.name: f for f in fields(SimConfig)}
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ConfigError(f"unknown simulator parameters {unknown}; valid: {', '.join(known)}")
        kwargs = {}
        for name, value in params.items():
            want = type(getattr(SimConfig(), name)) if name != "course" else str
            if want is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if not isinstance(value, want) or (want is int and isinstance(value, bool)):
                raise ConfigError(f"simulator parameter {name}={value!r} must be of type {want.__name__}")
            kwargs[name] = value
        return SimConfig(**kwargs)
