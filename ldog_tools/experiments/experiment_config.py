"""Settings of ``ldog_experiment`` (``config/experiments.yaml``), validated once.

Typed frozen dataclasses, one per YAML block; every value is range-checked in
``__post_init__`` and an unknown key is refused, so a typo cannot silently fall back to
a default.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Self

from ldog_control.control_law import VARIANT_NAMES
from msg_defs import contract
from msg_defs.errors import ConfigError, check_choice, check_range
from msg_defs.resources import config_path, load_yaml

CONFIG_NAME = "experiments"
SECTION = "ldog_experiment"
MAX_HEIGHT_CM = 10.0
"""The simulator accepts unperceived obstacles up to 0.10 m (ldog_sim.sim_config.RANGES)."""
MAX_TRIALS = 1000
MAX_JITTER = 0.1
MAX_SWING_CLEARANCE = 0.2
"""m, ldog_planner.swing.SwingParams' range for ``clearance``."""
CM = 0.01


def _build(cls: type, name: str, raw: Any) -> Any:
    if not isinstance(raw, dict):
        raise ConfigError(f"{CONFIG_NAME}.yaml: {name} must be a mapping, not {type(raw).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ConfigError(f"{CONFIG_NAME}.yaml: unknown keys {unknown} in {name}; valid: {', '.join(sorted(known))}")
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()}
    return cls(**kwargs)


def check_controllers(name: str, controllers: tuple[str, ...]) -> tuple[str, ...]:
    if not controllers:
        raise ConfigError(f"{name} is empty; choose from: {', '.join(VARIANT_NAMES)}")
    for c in controllers:
        check_choice(name, c, VARIANT_NAMES)
    return controllers


def check_heights(name: str, heights_cm: tuple[float, ...]) -> tuple[float, ...]:
    if not heights_cm:
        raise ConfigError(f"{name} is empty; give obstacle heights in cm, in [0, {MAX_HEIGHT_CM:g}]")
    for h in heights_cm:
        check_range(name, h, 0.0, MAX_HEIGHT_CM)
    return heights_cm


def check_count(name: str, n: int, low: int = 1, high: int = MAX_TRIALS) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or not low <= n <= high:
        raise ConfigError(f"{name}={n!r} must be an integer in [{low}, {high}]")
    return n


@dataclass(frozen=True)
class TrialGeometry:
    course: str
    obstacle_x: float
    obstacle_y: float
    approach: float
    body_length: float
    goal_margin: float
    obstacle_reveal_distance: float
    servo: str

    def __post_init__(self) -> None:
        from msg_defs.servo_command import SERVO_SETTINGS

        check_choice("trial.servo", self.servo, SERVO_SETTINGS)
        for name in ("obstacle_x", "obstacle_y"):
            check_range(f"trial.{name}", getattr(self, name), -10.0, 10.0)
        for name in ("approach", "body_length", "goal_margin", "obstacle_reveal_distance"):
            check_range(f"trial.{name}", getattr(self, name), 0.0, 1.0)

    @property
    def goal_x(self) -> float:
        """Goal: all four feet past the obstacle (body origin within GOAL_TOLERANCE of it)."""
        return self.obstacle_x + self.body_length + self.goal_margin


@dataclass(frozen=True)
class Variation:
    obstacle_x_jitter: float
    obstacle_y_jitter: float
    start_x_jitter: float
    start_y_jitter: float
    start_yaw_jitter: float
    friction_jitter: float
    noise_joint_angle: float
    noise_joint_velocity: float
    noise_foot_force: float
    noise_mocap_position: float

    def __post_init__(self) -> None:
        for f in fields(self):
            check_range(f"variation.{f.name}", getattr(self, f.name), 0.0, MAX_JITTER if "jitter" in f.name else 1.0)


TRIAL_OWNED_SIM_PARAMS = frozenset({
    "course", "seed", "mode", "gui", "duration", "obstacle_height", "obstacle_x", "obstacle_y",
    "obstacle_reveal_distance", "start_x", "start_y",
    "start_yaw", "foot_friction", "noise_joint_angle", "noise_joint_velocity", "noise_foot_force",
    "noise_mocap_position"})
"""Simulator parameters a trial sets itself (course, seed, obstacle, start pose, variation)."""


@dataclass(frozen=True)
class SimSettings:
    """Further ``config/sim.yaml`` keys for every trial's simulator, e.g. ``{"joint_damping": 0.02}``."""

    params: dict[str, Any]

    def __post_init__(self) -> None:
        if not isinstance(self.params, dict):
            raise ConfigError(f"sim.params must be a mapping of config/sim.yaml keys, not {self.params!r}")
        known = set(_sim_fields())
        allowed = ", ".join(sorted(known - TRIAL_OWNED_SIM_PARAMS))
        unknown = sorted(set(self.params) - known)
        if unknown:
            raise ConfigError(f"unknown simulator parameters {unknown} (sim.params, --sim-param); valid: {allowed}")
        owned = sorted(TRIAL_OWNED_SIM_PARAMS & set(self.params))
        if owned:
            raise ConfigError(f"simulator parameters {owned} are set by each trial itself (sim.params, "
                              f"--sim-param may set: {allowed})")
        self.overrides()  # names a bad type or value

    def overrides(self) -> dict[str, Any]:
        """``params`` as SimConfig holds them (validated: types, ranges; 1 read as 1.0)."""
        from ldog_sim.sim_config import DEFAULTS, SimConfig

        built = SimConfig.from_params({**{f: getattr(DEFAULTS, f) for f in _sim_fields()}, **self.params})
        return {k: getattr(built, k) for k in self.params}

    def with_params(self, more: dict[str, Any]) -> SimSettings:
        return SimSettings({**self.params, **more})


def _sim_fields() -> tuple[str, ...]:
    from ldog_sim.sim_config import SimConfig

    return tuple(f.name for f in fields(SimConfig))


@dataclass(frozen=True)
class Table1Settings:
    heights_cm: tuple[float, ...]
    trials: int
    first_seed: int
    swing_clearance: float

    def __post_init__(self) -> None:
        check_heights("table1.heights_cm", self.heights_cm)
        check_count("table1.trials", self.trials)
        check_count("table1.first_seed", self.first_seed, 0, 2**31 - 1 - MAX_TRIALS)
        check_range("table1.swing_clearance", self.swing_clearance, 0.0, MAX_SWING_CLEARANCE)

    def planner_overrides(self) -> dict:
        """The planner parameters (config/planner.yaml keys) a Table I trial sets."""
        return {"clearance": float(self.swing_clearance)}


@dataclass(frozen=True)
class QuickSettings:
    controllers: tuple[str, ...]
    heights_cm: tuple[float, ...]
    trials: int

    def __post_init__(self) -> None:
        check_controllers("quick.controllers", self.controllers)
        check_heights("quick.heights_cm", self.heights_cm)
        check_count("quick.trials", self.trials)


@dataclass(frozen=True)
class TerrainSettings:
    courses: tuple[str, ...]
    controllers: tuple[str, ...]
    trials: int

    def __post_init__(self) -> None:
        from ldog_common.terrain import course_names

        for c in self.courses:
            check_choice("terrains.courses", c, course_names())
        check_controllers("terrains.controllers", self.controllers)
        check_count("terrains.trials", self.trials)


@dataclass(frozen=True)
class MismatchSettings:
    levels: tuple[float, ...]
    com_offsets_x: tuple[float, ...]
    controllers: tuple[str, ...]
    height_cm: float
    trials: int

    def __post_init__(self) -> None:
        from ldog_tools.experiments.model_error import MAX_COM_OFFSET, MAX_SCALE_ERROR

        for e in self.levels:
            check_range("mismatch.levels", e, -MAX_SCALE_ERROR, MAX_SCALE_ERROR)
        for d in self.com_offsets_x:
            check_range("mismatch.com_offsets_x", d, -MAX_COM_OFFSET, MAX_COM_OFFSET)
        check_controllers("mismatch.controllers", self.controllers)
        check_heights("mismatch.height_cm", (self.height_cm,))
        check_count("mismatch.trials", self.trials)


@dataclass(frozen=True)
class PushSettings:
    impulses: tuple[float, ...]
    duration: float
    time: float
    survive: float
    controllers: tuple[str, ...]
    trials: int

    def __post_init__(self) -> None:
        for j in self.impulses:
            check_range("push.impulses", j, 0.0, 100.0)
        check_range("push.duration", self.duration, 0.0, 10.0, low_open=True)
        check_range("push.time", self.time, 0.0, 100.0)
        check_range("push.survive", self.survive, self.duration, 100.0)
        check_controllers("push.controllers", self.controllers)
        check_count("push.trials", self.trials)


@dataclass(frozen=True)
class TrackingSettings:
    controller: str
    joint: str
    height_cm: float

    def __post_init__(self) -> None:
        check_controllers("tracking.controller", (self.controller,))
        check_choice("tracking.joint", self.joint, contract.JOINT_NAMES)
        check_heights("tracking.height_cm", (self.height_cm,))


@dataclass(frozen=True)
class ExperimentConfig:
    trial: TrialGeometry
    variation: Variation
    sim: SimSettings
    table1: Table1Settings
    quick: QuickSettings
    terrains: TerrainSettings
    mismatch: MismatchSettings
    push: PushSettings
    tracking: TrackingSettings

    @classmethod
    def load(cls, path: str | None = None) -> Self:
        """Read ``config/experiments.yaml`` (or ``path``); ConfigError names any bad value."""
        data = load_yaml(path or config_path(CONFIG_NAME))
        if SECTION not in data:
            raise ConfigError(f"{path or CONFIG_NAME + '.yaml'} has no {SECTION!r} section")
        raw = data[SECTION]
        if not isinstance(raw, dict):
            raise ConfigError(f"{CONFIG_NAME}.yaml: {SECTION} must be a mapping")
        sections = {f.name: f.type for f in fields(cls)}
        missing = sorted(set(sections) - set(raw))
        if missing:
            raise ConfigError(f"{CONFIG_NAME}.yaml: missing sections {missing}")
        built = {name: _build(globals()[kind] if isinstance(kind, str) else kind, name, raw[name])
                 for name, kind in sections.items()}
        return _build(cls, SECTION, {**raw, **built})
