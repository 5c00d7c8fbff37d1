"""Parameters of the simulator, validated once (``SimConfig.from_params``)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from msg_defs.errors import ConfigError, check_choice, check_range

MODES = ("lockstep", "realtime")
CONTACT_MODELS = ("rigid", "compliant")
MAX_LATENCY_TICKS = 50
PERIOD_RATIO_TOLERANCE = 1e-9
MAX_SEED = 2**31 - 1

# name: (low, high, low bound open). Used by SimConfig and by the node's parameter ranges.
RANGES: dict[str, tuple[float, float, bool]] = {
    "seed": (0, MAX_SEED, False),
    "control_period": (0.0, 0.1, True),
    "physics_period": (0.0, 0.01, True),
    "servo_period": (0.0, 0.01, True),
    "servo_hold_time": (0.0, 1.0, False),
    "obstacle_height": (0.0, 0.10, False),
    "obstacle_x": (-10.0, 10.0, False),
    "obstacle_y": (-10.0, 10.0, False),
    "obstacle_reveal_distance": (0.0, 1.0, False),
    "start_x": (-10.0, 10.0, False),
    "start_y": (-10.0, 10.0, False),
    "start_yaw": (-math.pi, math.pi, False),
    "foot_friction": (0.0, 5.0, False),
    "leg_friction": (0.0, 5.0, False),
    "contact_stiffness": (0.0, 1e7, True),
    "contact_damping": (0.0, 1e5, False),
    "joint_damping": (0.0, 1.0, False),
    "joint_friction": (0.0, 1.0, False),
    "contact_threshold": (0.0, 100.0, False),
    "noise_joint_angle": (0.0, 1.0, False),
    "noise_joint_velocity": (0.0, 10.0, False),
    "noise_foot_force": (0.0, 10.0, False),
    "noise_gyro": (0.0, 10.0, False),
    "noise_accel": (0.0, 10.0, False),
    "noise_mocap_position": (0.0, 1.0, False),
    "latency_ticks": (0, MAX_LATENCY_TICKS, False),
    "fall_height": (0.0, 1.0, False),
    "fall_tilt": (0.0, math.pi, True),
    "fall_speed": (0.0, 100.0, False),
    "command_timeout": (0.0, 60.0, True),
    "map_resolution": (0.0, 0.2, True),
    "duration": (0.0, 1e6, False),
    "tf_period": (0.0, 1.0, True),
}
INTEGER_FIELDS = ("seed", "latency_ticks")


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines a simulation run; with ``seed`` it is reproducible.

    Periods in seconds: ``control_period`` the host tick (one state out, one command in),
    ``servo_period`` the on-board servo's (``ldog_sim.servo``; a whole multiple of ``physics_period``
    that divides ``control_period``), ``servo_hold_time`` how long the servo's reference follows the
    commanded velocity after the command's time before it holds. ``start_yaw`` in rad (about world
    z); noise values are standard deviations (rad, rad/s, N, m, rad);
    ``latency_ticks`` delays every sensor reading by that many control (host) ticks.
    The robot has fallen when its body origin is less than ``fall_height`` (m) above the terrain,
    tilts more than ``fall_tilt`` (rad), or its COM moves faster than ``fall_speed`` (m/s, 0 = no
    such check): thrown by the contact solver, not walking. An ``obstacle_height`` of 0 means no
    unperceived obstacle. ``contact_model`` "rigid" is Bullet's default foot contact; "compliant" makes
    each foot's contacts a spring-damper of ``contact_stiffness`` (N/m) and ``contact_damping`` (N s/m)
    (``ldog_sim.physics``: a rubber foot on wood). With ``obstacle_reveal_distance`` > 0 (m)
    the obstacle enters the physics world only when a robot link first comes that close to its
    reveal volume (its footprint up to ``terrain.MAX_OBSTACLE_HEIGHT``, whatever its height): until
    then nothing the sim computes depends on the height, so runs that differ only in it share that
    prefix (``LittleDogSim.set_obstacle_height``). A ``duration`` of 0 runs
    until stopped; ``wait_for_controller`` holds tick 0 until the first command arrives.
    ``tf_period`` (s, a whole multiple of ``control_period``) is how often the node publishes the
    link transforms on /tf for a viewer (every host tick would cost loop speed for nothing a viewer shows).
    """

    course: str = "flat"
    mode: str = "lockstep"
    seed: int = 0
    control_period: float = 0.01
    physics_period: float = 0.001
    servo_period: float = 0.001
    servo_hold_time: float = 0.0
    gui: bool = False
    urdf: str = ""
    start_x: float = 0.0
    start_y: float = 0.0
    start_yaw: float = 0.0
    obstacle_height: float = 0.0
    obstacle_x: float = 0.45
    obstacle_y: float = 0.06
    obstacle_reveal_distance: float = 0.0
    foot_friction: float = 0.8
    leg_friction: float = 0.4
    contact_model: str = "rigid"
    contact_stiffness: float = 2.6e4
    contact_damping: float = 58.0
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
    fall_speed: float = 0.6
    command_timeout: float = 1.0
    map_resolution: float = 0.01
    duration: float = 0.0
    wait_for_controller: bool = True
    tf_period: float = 0.02

    def __post_init__(self) -> None:
        from ldog_common.terrain import course_names

        check_choice("course", self.course, course_names())
        check_choice("mode", self.mode, MODES)
        check_choice("contact_model", self.contact_model, CONTACT_MODELS)
        for name, (low, high, low_open) in RANGES.items():
            value = getattr(self, name)
            if isinstance(value, int) and not isinstance(value, bool) and name in INTEGER_FIELDS:
                if not low <= value <= high:
                    raise ConfigError(f"{name}={value!r} is out of range [{low}, {high}]")
            else:
                check_range(name, value, low, high, low_open=low_open)
        ratio = self.control_period / self.physics_period
        if abs(ratio - round(ratio)) > PERIOD_RATIO_TOLERANCE * ratio or round(ratio) < 1:
            raise ConfigError(f"control_period={self.control_period} must be a whole multiple of "
                              f"physics_period={self.physics_period}")
        servo_ratio = self.servo_period / self.physics_period
        per_tick = self.control_period / self.servo_period
        if (abs(servo_ratio - round(servo_ratio)) > PERIOD_RATIO_TOLERANCE * servo_ratio or round(servo_ratio) < 1
                or abs(per_tick - round(per_tick)) > PERIOD_RATIO_TOLERANCE * per_tick or round(per_tick) < 1):
            raise ConfigError(f"servo_period={self.servo_period} must be a whole multiple of physics_period="
                              f"{self.physics_period} and divide control_period={self.control_period}")
        tf_ratio = self.tf_period / self.control_period
        if abs(tf_ratio - round(tf_ratio)) > PERIOD_RATIO_TOLERANCE * tf_ratio or round(tf_ratio) < 1:
            raise ConfigError(f"tf_period={self.tf_period} must be a whole multiple of control_period="
                              f"{self.control_period} (e.g. {self.control_period * max(1, round(tf_ratio)):g})")
        for name in INTEGER_FIELDS:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"{name}={value!r} must be an integer")

    @property
    def substeps(self) -> int:
        """Physics steps per control (host) tick."""
        return round(self.control_period / self.physics_period)

    @property
    def tf_ticks(self) -> int:
        """Host ticks per /tf message."""
        return round(self.tf_period / self.control_period)

    @property
    def servo_substeps(self) -> int:
        """Physics steps per servo period."""
        return round(self.servo_period / self.physics_period)

    @staticmethod
    def from_params(params: dict) -> SimConfig:
        """Build from a parameter mapping (e.g. ``config/sim.yaml``); unknown keys are refused."""
        known = {f.name: f for f in fields(SimConfig)}
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ConfigError(f"unknown simulator parameters {unknown}; valid: {', '.join(known)}")
        kwargs = {}
        for name, value in params.items():
            want = type(getattr(DEFAULTS, name))
            if want is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if not isinstance(value, want) or (want is int and isinstance(value, bool)):
                raise ConfigError(f"simulator parameter {name}={value!r} must be of type {want.__name__}")
            kwargs[name] = value
        return SimConfig(**kwargs)


DEFAULTS = SimConfig()
