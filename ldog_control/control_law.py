"""The motor command: PD + inverse dynamics + force control (paper Sec. III, eqs. 6 and 9).

    u = u_ID(q, q̇, q̈_d) − K_P (q − q_d) − K_D (q̇ − q̇_d)   [+ u_F]              (eq. 6)
    u_F = K_F J_fᵀ (F_m − F̂)   per leg                                          (eq. 9)

u_ID is eq. (4) evaluated at the MEASURED state with the desired acceleration
(``FloatingBaseID``); F̂ the forces it predicts (eq. 7, zero for a swing foot); F_m the
measured ground-on-foot forces in W; J_f the foot's 3×3 translational Jacobian (W axes)
with respect to its own leg's joints.

Twelve controllers (paper Sec. V): gain set HG | MG | LG (MG = HG/2, LG = HG/6 for K_P
and K_D; K_F is not scaled) × law PD | F | F/ID | ID:
- PD: pure position control, u = −K_P(q − q_d) − K_D(q̇ − q̇_d); NO gravity compensation
  and no feed-forward at all (the paper's PD is the robot's position servo);
- F: PD + u_F; F̂ still comes from the inverse-dynamics model (eq. 7) although u_ID is
  not applied **[choice]**: the force term then only reacts to forces the planned motion
  does not explain (F̂ = 0 would make the stance legs yield under the body's weight);
- F/ID: PD + u_ID + u_F;  ID: PD + u_ID.

**[choice] sign and gain of eq. (9).** A joint torque J_fᵀ f does the same work as a force
f applied to the foot, so u_F = +K_F J_fᵀ (F_m − F̂) with K_F > 0 adds to the foot the part
of the ground's push that the model did not predict, moving the foot along it: away from
an unexpected obstacle. In the quasi-static limit a leg of Cartesian stiffness k pressed a
depth d into an unperceived obstacle pushes with F = k d / (1 + K_F) instead of k d: the
leg yields. K_F is dimensionless. It must stay below 1: against stiff ground the measured
force answers the command within a tick, F[n+1] ≈ F₀ − K_F F[n], an alternating loop that
diverges for K_F ≥ 1 (K_F = 1 made the standing robot chatter in PyBullet, 0.7 already
disturbed HG-F); the default 0.5 (config/controller.yaml) cuts unexpected forces to 2/3.
``test/test_control_law.py`` proves the sign in PyBullet.

The total is clamped to ± (effort_limit_scale × URDF effort limit). Pure core: no rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ldog_common.robot_model import RobotModel
from ldog_control.inverse_dynamics import DIM_FOOT, FORCE_DISTRIBUTIONS, ID_METHODS, NUM_FEET, FloatingBaseID
from ldog_control.touchdown import TouchdownParams
from msg_defs import contract
from msg_defs.errors import ConfigError, check_choice, check_range
from msg_defs.servo_command import SERVO_SETTINGS, ServoCommand

GAIN_SETS: tuple[str, ...] = ("HG", "MG", "LG")
GAIN_SCALE: dict[str, float] = {"HG": 1.0, "MG": 1.0 / 2.0, "LG": 1.0 / 6.0}
"""Factor applied to the HG K_P and K_D (paper Sec. V)."""
LAWS: tuple[str, ...] = ("PD", "F", "F/ID", "ID")
LAWS_WITH_ID: frozenset[str] = frozenset({"F/ID", "ID"})
LAWS_WITH_FORCE: frozenset[str] = frozenset({"F", "F/ID"})
VARIANT_SEPARATOR = "-"
VARIANT_NAMES: tuple[str, ...] = tuple(f"{g}{VARIANT_SEPARATOR}{law}" for g in GAIN_SETS for law in LAWS)
"""The twelve controllers, e.g. "LG-F/ID"."""

DEFAULT_VARIANT = "LG-F/ID"
DEFAULT_KP: dict[str, float] = {"hip_roll": 8.0, "hip_pitch": 8.0, "knee": 8.0}
"""HG stiffness (N m/rad) per joint type; see config/controller.yaml for how it was chosen."""
DEFAULT_KD: dict[str, float] = {"hip_roll": 0.03, "hip_pitch": 0.03, "knee": 0.03}
"""HG damping (N m s/rad) per joint type."""
DEFAULT_KF = 0.5
"""Eq. (9) gain K_F (dimensionless, < 1 for a stable loop through stiff contacts)."""
DEFAULT_EFFORT_LIMIT_SCALE = 1.0
DEFAULT_DAMPING_KD = 0.05
DEFAULT_STATE_TIMEOUT = 0.05
DEFAULT_TILT_LIMIT = 0.8
DEFAULT_HEADING_BLEND_TIME = 0.5
"""s: a plan's heading is entered from the measured yaw over this time (``heading_blend``)."""
MAX_HEADING_BLEND_TIME = 10.0
DEFAULT_ID_METHOD = "qr"
DEFAULT_FORCE_DISTRIBUTION = "min_tangential"
"""[choice] not eq. (4)'s min-torque split: the same motion with the least tangential foot forces (inverse_dynamics)."""
MAX_TILT = math.pi
PARAM_KP_PREFIX = "kp_"
PARAM_KD_PREFIX = "kd_"
DEFAULT_TOUCHDOWN = TouchdownParams()
SWITCH_KEYS = ("touchdown_wait", "stumble_reflex", "follow_foot_down", "anchor_follow_down", "anchor_rate_limit",
               "blocked_touchdown", "damped_rates", "nearest_reach")
"""ControllerConfig's robustness switches (each true or false)."""
TOUCHDOWN_KEYS = (*SWITCH_KEYS, "touchdown_grace_time", "touchdown_search_speed", "touchdown_max_depth",
                  "touchdown_max_wait", "touchdown_ramp_time")
"""ControllerConfig keys of the robustness switches and the late touch-down wait's parameters (``touchdown``,
``foot_targets``, ``desired_state``)."""
DEFAULT_SERVO = "onboard"
DEFAULT_CONTROL_PERIOD = 0.01
"""s: the host controller's tick (paper Sec. III.A: 100 Hz)."""
MAX_CONTROL_PERIOD = 0.1
BLOCK_KEYS: tuple[str, ...] = ("control_period", *(PARAM_KP_PREFIX + j for j in contract.JOINTS_PER_LEG),
                               *(PARAM_KD_PREFIX + j for j in contract.JOINTS_PER_LEG), "kf")
"""Keys of one servo setting's block in config/controller.yaml, each prefixed ``<servo>_``."""


def _per_joint(per_type: tuple[float, ...]) -> np.ndarray:
    """Expand (hip_roll, hip_pitch, knee) values to the 12 joints in contract order."""
    return np.tile(np.asarray(per_type, dtype=float), len(contract.LEGS))


@dataclass(frozen=True)
class Gains:
    """Joint gains: ``kp`` (12,) N m/rad, ``kd`` (12,) N m s/rad, ``kf`` (dimensionless)."""

    kp: np.ndarray
    kd: np.ndarray
    kf: float

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (contract.NUM_JOINTS,):
                raise ConfigError(f"{name} must have {contract.NUM_JOINTS} entries, got shape {arr.shape}")
            if not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise ConfigError(f"{name} must be finite and >= 0, got {arr}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "kf", check_range("kf", self.kf, 0.0))

    def scaled(self, factor: float) -> Gains:
        """K_P and K_D times ``factor`` (K_F unchanged)."""
        return Gains(self.kp * factor, self.kd * factor, self.kf)


@dataclass(frozen=True)
class Variant:
    """One of the twelve controllers: ``gain_set`` in GAIN_SETS, ``law`` in LAWS."""

    gain_set: str
    law: str

    def __post_init__(self) -> None:
        check_choice("gain_set", self.gain_set, GAIN_SETS)
        check_choice("law", self.law, LAWS)

    @staticmethod
    def parse(name: str) -> Variant:
        """"LG-F/ID" -> Variant("LG", "F/ID"); ConfigError listing the 12 names otherwise."""
        check_choice("variant", name, VARIANT_NAMES)
        gain_set, law = name.split(VARIANT_SEPARATOR, 1)
        return Variant(gain_set, law)

    @property
    def name(self) -> str:
        return f"{self.gain_set}{VARIANT_SEPARATOR}{self.law}"

    @property
    def uses_id(self) -> bool:
        return self.law in LAWS_WITH_ID

    @property
    def uses_force(self) -> bool:
        return self.law in LAWS_WITH_FORCE

    @property
    def gain_scale(self) -> float:
        return GAIN_SCALE[self.gain_set]


@dataclass(frozen=True)
class ControllerConfig:
    """The controller's parameters (the ``ldog_controller`` node's ros__parameters).

    ``kp_hg``/``kd_hg``: HG gains per joint type (hip_roll, hip_pitch, knee); ``kf``: eq. 9
    gain; ``effort_limit_scale``: fraction of the URDF effort limit the command may use;
    ``damping_kd``: joint damping of the safety state (N m s/rad); ``state_timeout``: s
    without a fresh state before the safety state; ``tilt_limit``: body tilt (rad) beyond
    which the controller goes to the safety state; ``id_method``: ``qr`` (eqs. 3-4-7 as
    written) or ``kkt`` (the same numbers by one LU, see ``inverse_dynamics``);
    ``force_distribution``: ``min_torque`` (eq. 4) or ``min_tangential`` (see ``inverse_dynamics``);
    ``heading_blend_time``: s over which a new plan's heading is entered from the measured yaw
    (0 = at once; see ``heading_blend``). ``servo``: ``host`` (the whole torque every tick, a pure
    torque command) or ``onboard`` (references, gains and feed-forward for the sim's servo);
    ``control_period``: the host tick (s) the setting is run at. ``from_params`` takes the gains and
    the period from the setting's block (``<servo>_kp_knee`` ...); plain ``kp_*``/``kd_*``/``kf``/
    ``control_period`` keys, if given, override it.
    """

    variant: Variant = field(default_factory=lambda: Variant.parse(DEFAULT_VARIANT))
    kp_hg: tuple[float, ...] = tuple(DEFAULT_KP.values())
    kd_hg: tuple[float, ...] = tuple(DEFAULT_KD.values())
    kf: float = DEFAULT_KF
    effort_limit_scale: float = DEFAULT_EFFORT_LIMIT_SCALE
    damping_kd: float = DEFAULT_DAMPING_KD
    state_timeout: float = DEFAULT_STATE_TIMEOUT
    tilt_limit: float = DEFAULT_TILT_LIMIT
    id_method: str = DEFAULT_ID_METHOD
    force_distribution: str = DEFAULT_FORCE_DISTRIBUTION
    heading_blend_time: float = DEFAULT_HEADING_BLEND_TIME
    servo: str = DEFAULT_SERVO
    control_period: float = DEFAULT_CONTROL_PERIOD
    touchdown_wait: bool = False
    touchdown_grace_time: float = DEFAULT_TOUCHDOWN.grace_time
    touchdown_search_speed: float = DEFAULT_TOUCHDOWN.search_speed
    touchdown_max_depth: float = DEFAULT_TOUCHDOWN.max_depth
    touchdown_max_wait: float = DEFAULT_TOUCHDOWN.max_wait
    touchdown_ramp_time: float = DEFAULT_TOUCHDOWN.ramp_time
    stumble_reflex: bool = False
    follow_foot_down: bool = True
    anchor_follow_down: bool = True
    anchor_rate_limit: bool = True
    blocked_touchdown: bool = True
    damped_rates: bool = True
    nearest_reach: bool = True

    def __post_init__(self) -> None:
        for name in SWITCH_KEYS:
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name}={getattr(self, name)!r} must be true or false")
        _ = self.touchdown  # validates the touch-down parameters
        check_choice("servo", self.servo, SERVO_SETTINGS)
        object.__setattr__(self, "control_period", check_range("control_period", self.control_period, 0.0,
                                                               MAX_CONTROL_PERIOD, low_open=True))
        check_choice("id_method", self.id_method, ID_METHODS)
        check_choice("force_distribution", self.force_distribution, FORCE_DISTRIBUTIONS)
        if not isinstance(self.variant, Variant):
            raise ConfigError(f"variant must be a Variant, got {self.variant!r}")
        n = len(contract.JOINTS_PER_LEG)
        for name, prefix in (("kp_hg", PARAM_KP_PREFIX), ("kd_hg", PARAM_KD_PREFIX)):
            values = tuple(getattr(self, name))
            if len(values) != n:
                raise ConfigError(f"{name} needs {n} values {contract.JOINTS_PER_LEG}, got {values}")
            checked = tuple(check_range(f"{prefix}{j}", v, 0.0) for j, v in zip(contract.JOINTS_PER_LEG, values,
                                                                                  strict=True))
            object.__setattr__(self, name, checked)
        object.__setattr__(self, "kf", check_range("kf", self.kf, 0.0))
        object.__setattr__(self, "effort_limit_scale",
                           check_range("effort_limit_scale", self.effort_limit_scale, 0.0, 1.0, low_open=True))
        object.__setattr__(self, "damping_kd", check_range("damping_kd", self.damping_kd, 0.0))
        object.__setattr__(self, "state_timeout", check_range("state_timeout", self.state_timeout, 0.0,
                                                              low_open=True))
        object.__setattr__(self, "heading_blend_time", check_range("heading_blend_time", self.heading_blend_time,
                                                                   0.0, MAX_HEADING_BLEND_TIME))
        object.__setattr__(self, "tilt_limit", check_range("tilt_limit", self.tilt_limit, 0.0, MAX_TILT,
                                                           low_open=True))

    @staticmethod
    def param_names() -> tuple[str, ...]:
        """Every key ``from_params`` accepts."""
        joints = contract.JOINTS_PER_LEG
        blocks = tuple(f"{servo}_{key}" for servo in SERVO_SETTINGS for key in BLOCK_KEYS)
        return ("variant", *(PARAM_KP_PREFIX + j for j in joints), *(PARAM_KD_PREFIX + j for j in joints),
                "kf", "effort_limit_scale", "damping_kd", "state_timeout", "tilt_limit", "id_method",
                "force_distribution", "heading_blend_time", "servo", "control_period", *TOUCHDOWN_KEYS, *blocks)

    @staticmethod
    def override_names() -> tuple[str, ...]:
        """The keys that override the active servo setting's block (not in config/controller.yaml)."""
        return BLOCK_KEYS

    @staticmethod
    def from_params(params: dict) -> ControllerConfig:
        """Build from the flat ros__parameters mapping; missing keys take the defaults.

        Unknown keys, wrong types and negative gains raise ConfigError naming the key.
        """
        if not isinstance(params, dict):
            raise ConfigError(f"controller parameters must be a mapping, got {type(params).__name__}")
        valid = ControllerConfig.param_names()
        unknown = sorted(set(params) - set(valid))
        if unknown:
            raise ConfigError(f"unknown controller parameter(s) {unknown}; valid: {', '.join(valid)}")
        defaults = ControllerConfig()
        variant = params.get("variant", defaults.variant.name)
        if not isinstance(variant, str):
            raise ConfigError(f"variant={variant!r} must be a string; choose one of: {', '.join(VARIANT_NAMES)}")
        servo = params.get("servo", defaults.servo)
        check_choice("servo", servo, SERVO_SETTINGS)

        joints = contract.JOINTS_PER_LEG
        scalars = {name: params.get(name, getattr(defaults, name))
                   for name in ("effort_limit_scale", "damping_kd", "state_timeout", "tilt_limit",
                                "id_method", "force_distribution", "heading_blend_time", *TOUCHDOWN_KEYS)}

        def config_for(setting: str) -> ControllerConfig:
            def block(key: str, default):  # the plain key overrides the setting's block
                return params.get(key, params.get(f"{setting}_{key}", default))

            kp = tuple(block(PARAM_KP_PREFIX + j, d) for j, d in zip(joints, defaults.kp_hg, strict=True))
            kd = tuple(block(PARAM_KD_PREFIX + j, d) for j, d in zip(joints, defaults.kd_hg, strict=True))
            return ControllerConfig(variant=Variant.parse(variant), kp_hg=kp, kd_hg=kd, kf=block("kf", defaults.kf),
                                    servo=setting, control_period=block("control_period", defaults.control_period),
                                    **scalars)

        # the other setting's block is validated too, so a bad value there is refused before a switch uses it
        for other in SERVO_SETTINGS:
            if other != servo:
                config_for(other)
        return config_for(servo)

    @property
    def touchdown(self) -> TouchdownParams:
        """The late touch-down wait's parameters (``ldog_control.touchdown``)."""
        return TouchdownParams(self.touchdown_wait, self.touchdown_grace_time, self.touchdown_search_speed,
                               self.touchdown_max_depth, self.touchdown_max_wait, self.touchdown_ramp_time)

    @property
    def hg_gains(self) -> Gains:
        return Gains(_per_joint(self.kp_hg), _per_joint(self.kd_hg), self.kf)

    @property
    def gains(self) -> Gains:
        """The gains of the configured variant (HG scaled by its gain set)."""
        return self.hg_gains.scaled(self.variant.gain_scale)


@dataclass(frozen=True)
class CommandTerms:
    """One tick's command and its parts (12,) each, N m; ``tau_total`` is clamped.

    ``tau_feedforward`` u_ID (zero for PD and F); ``tau_p``, ``tau_d`` the PD terms;
    ``tau_force`` u_F (zero for PD and ID); ``contact_forces_predicted`` (4, 3) F̂ in W
    (zero for PD); ``id_assumptions_ok`` False when the ID ran in its degraded mode.
    Before clamping, tau_feedforward + tau_p + tau_d + tau_force is the total.
    """

    tau_total: np.ndarray
    tau_feedforward: np.ndarray
    tau_p: np.ndarray
    tau_d: np.ndarray
    tau_force: np.ndarray
    contact_forces_predicted: np.ndarray
    id_assumptions_ok: bool

    def __post_init__(self) -> None:
        if self.tau_total.shape != (contract.NUM_JOINTS,):
            raise ValueError(f"tau_total must have shape ({contract.NUM_JOINTS},), got {self.tau_total.shape}")


def damping_command(v: np.ndarray, kd: float | np.ndarray | ControllerConfig,
                    limit: np.ndarray | None = None) -> np.ndarray:
    """Safety-state torques: pure joint damping −kd q̇ (12,), clamped to ±limit if given.

    ``kd`` may be a ControllerConfig, whose ``damping_kd`` is then used.
    """
    if isinstance(kd, ControllerConfig):
        kd = kd.damping_kd
    tau = -np.asarray(kd, dtype=float) * np.asarray(v, dtype=float)[contract.NV - contract.NUM_JOINTS:]
    if limit is not None:
        tau = np.minimum(np.maximum(tau, -limit), limit)
    return tau


class ControlLaw:
    """Eq. (6) with the configured variant; one instance per user (owns its ID and Data)."""

    def __init__(self, robot: RobotModel, config: ControllerConfig) -> None:
        self.robot = robot
        self.config = config
        gains = config.gains
        self._kp, self._kd, self._kf = gains.kp, gains.kd, gains.kf
        self.limit = config.effort_limit_scale * robot.effort_limit
        self._neg_limit = -self.limit
        self._id = FloatingBaseID(robot, config.id_method, config.force_distribution)
        self._uses_id = config.variant.uses_id
        self._uses_force = config.variant.uses_force
        self._zero_tau = np.zeros(contract.NUM_JOINTS)
        self._zero_tau.setflags(write=False)
        self._zero_forces = np.zeros((NUM_FEET, DIM_FOOT))
        self._zero_forces.setflags(write=False)
        self._zero_feet = np.zeros(NUM_FEET)
        self._zero_feet.setflags(write=False)
        self._kf_feet = np.full(NUM_FEET, self._kf)
        self._kf_feet.setflags(write=False)
        self._damping_kd = np.full(contract.NUM_JOINTS, config.damping_kd)
        self._damping_kd.setflags(write=False)

    @property
    def inverse_dynamics(self) -> FloatingBaseID:
        return self._id

    def compute(self, q: np.ndarray, v: np.ndarray, q_d: np.ndarray, v_d: np.ndarray, a_d: np.ndarray,
                stance: np.ndarray, F_measured: np.ndarray) -> CommandTerms:
        """Eq. (6) [+ eq. (9)] at measured (q (19,), v (18,)) for the desired (q_d, v_d, a_d).

        ``stance`` (4,) bool planned contacts; ``F_measured`` (4, 3) ground-on-foot forces in W.
        """
        nb = contract.NV - contract.NUM_JOINTS
        tau_p = self._kp * (q_d[nb + 1:] - q[nb + 1:])  # −K_P (q − q_d)
        tau_d = self._kd * (v_d[nb:] - v[nb:])  # −K_D (q̇ − q̇_d)
        tau_ff = tau_force = self._zero_tau
        forces = self._zero_forces
        ok = True
        if self._uses_id or self._uses_force:
            J = self._id.foot_jacobians(q)
            result = self._id.compute(q, v, a_d, stance, foot_jacobian=J)
            forces, ok = result.contact_forces, result.assumptions_ok
            if self._uses_id:
                tau_ff = result.tau  # u_ID, eq. (4)
            if self._uses_force:
                # eq. (9): J[:, 6:] is block diagonal with the legs' J_f, so one product does all legs
                tau_force = self._kf * (J[:, nb:].T @ (F_measured - forces).reshape(-1))
        total = tau_ff + tau_p + tau_d + tau_force
        total = np.minimum(np.maximum(total, self._neg_limit), self.limit)
        return CommandTerms(total, tau_ff, tau_p, tau_d, tau_force, forces, ok)

    def damping(self, v: np.ndarray) -> np.ndarray:
        """The safety state's command: damping with ``config.damping_kd``, clamped."""
        return damping_command(v, self.config.damping_kd, self.limit)

    def command(self, t: float, q_d: np.ndarray, v_d: np.ndarray, terms: CommandTerms) -> ServoCommand:
        """What the host sends for this tick (``config.servo``).

        ``host``: the clamped total as a pure torque command. ``onboard``: u_ff = u_ID (laws with ID),
        the desired joints q_d, q̇_d, this gain set's K_P and K_D, and for the laws with force control
        F̂ (eq. 7) with K_F on every foot; the servo evaluates eqs. (6) and (9) itself.
        """
        if self.config.servo == "host":
            return ServoCommand.torque(t, terms.tau_total)
        nb = contract.NV - contract.NUM_JOINTS
        if self._uses_force:
            f_hat, kf = terms.contact_forces_predicted, self._kf_feet
        else:
            f_hat, kf = self._zero_forces, self._zero_feet
        return ServoCommand(float(t), terms.tau_feedforward, q_d[nb + 1:], v_d[nb:], self._kp, self._kd, f_hat, kf)

    def damping_servo(self, t: float, v: np.ndarray) -> ServoCommand:
        """The safety state's command for ``config.servo``: ``host`` the clamped damping torque,
        ``onboard`` a servo command of pure damping (K_D = damping_kd, q̇_ref = 0), which the servo
        evaluates at its own rate (a damping torque held for a 10 ms host tick is not stable on the
        lightest links)."""
        if self.config.servo == "host":
            return ServoCommand.torque(t, self.damping(v))
        return ServoCommand(float(t), self._zero_tau, self._zero_tau, self._zero_tau, self._zero_tau,
                            self._damping_kd)
