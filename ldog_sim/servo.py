"""The robot's on-board servo: PD + feed-forward + force control next to the joints (paper Sec. III.A).

Problem. The host sends, once per control tick, a ``ServoCommand`` (references, gains,
feed-forward, predicted foot forces; ``msg_defs.servo_command``). Between host ticks the
servo closes the loops itself, every ``servo_period``, from the joint state and foot forces
measured at that instant:

    q_ref(t) = q_ref + q̇_ref · s,   s = t − t_cmd,  for s ≤ T_hold          [choice, below]
    u_PD     = K_P (q_ref(t) − q) + K_D (q̇_ref − q̇)                       (eq. 6, feedback part)
    u_F      = K_F J_f(q)ᵀ (F_m − F̂)   per leg                             (eq. 9)
    u        = clip(u_ff + u_PD + u_F, ±effort limit)                       (eq. 6)

J_f is the leg's own 3 × 3 translational foot Jacobian in W axes at the measured joint angles
and base orientation (``FootJacobians``, the same the host's ID uses); F_m the ground-on-foot
force in W of the last physics step; F̂ the host's eq. (7) prediction.

**[choice] reference between host ticks** (``hold_time``, ``config/sim.yaml`` ``servo_hold_time``).
0 (the default): the paper's servo. Its host sends joint *angle* references (Sec. III.A), so
the servo holds the latest q_ref and its D term damps the measured rate: u_PD = K_P (q_ref − q)
− K_D q̇. > 0: a first-order hold, q_ref(t) = q_ref + q̇_ref s with the D term on q̇ − q̇_ref, for
s = t − t_cmd ≤ ``hold_time``; after that the reference stops where it got to and q̇_ref is
taken as 0, so a lost host leaves its last posture held (the sim's safe stop takes over after
``command_timeout``). Measured on the gain-tuning walks (``docs/method.md`` "Servo"): the held
angle reference tracked footholds better at every K_P of the grid, so it is the default.

**[choice] servo state.** The servo reads the simulator's true joint angles, rates and foot
forces (the encoders and force sensors next to it, without the host's sensor noise and
latency model, which describe the host's view through the robot's sensing chain).

Safe stop (``fade``): with (t_lost, ramp_time, damping_kd, torque_limit) the servo fades its
command into torque-limited damping, u = w u_servo + (1 − w) clip(−k_d q̇, ±τ_max),
w = max(0, 1 − (t − t_lost) / ramp_time); ``ldog_sim.safe_stop`` fades a held torque command
per tick with the same two functions.

Pure core: no rclpy. Units SI; joint and foot order per ``msg_defs.contract``.
"""

from __future__ import annotations

import numpy as np

from ldog_common.robot_model import FootJacobians, RobotModel
from msg_defs import contract
from msg_defs.servo_command import ServoCommand

ZERO_LIST = [0.0] * contract.NUM_JOINTS
"""Twelve zeros as floats (a zero reference rate or force term of ``evaluate_floats``)."""
NUM_BASE_Q = 7
"""Base coordinates in pinocchio's q (position, quaternion); the servo's Jacobian does not use the position."""


def ramp_weight(elapsed: float, ramp_time: float) -> float:
    """w of the safe stop: 1 when the host was lost, 0 after ``ramp_time`` (0 = at once)."""
    if ramp_time <= 0.0:
        return 0.0
    return max(0.0, 1.0 - elapsed / ramp_time)


def clipped_damping(v_joints: np.ndarray, damping_kd: float, torque_limit: float) -> np.ndarray:
    """The safe stop's joint damping, clip(−k_d q̇, ±τ_max) (12,)."""
    return np.clip(-damping_kd * v_joints, -torque_limit, torque_limit)


class TickCommand:
    """A ``ServoCommand`` unpacked once per host tick for ``OnboardServo.evaluate_floats`` (plain floats).

    The servo runs every physics step, ten times per host tick; numpy's per-call cost on
    12-vectors (~1-3 µs each) is many times the arithmetic, so the per-period evaluation works on
    float lists and only the force term's Jacobian product stays in numpy."""

    __slots__ = ("command", "kd", "kf_column", "kp", "q_ref", "tau_ff", "uses_force", "v_ref")

    def __init__(self, command: ServoCommand) -> None:
        self.command = command
        self.uses_force = command.uses_force
        self.tau_ff = command.tau_ff.tolist()
        self.q_ref = command.q_ref.tolist()
        self.v_ref = command.v_ref.tolist()
        self.kp = command.kp.tolist()
        self.kd = command.kd.tolist()
        self.kf_column = command.kf[:, None]


class OnboardServo:
    """Evaluates a ``ServoCommand`` at a measured joint state; see the module docstring."""

    def __init__(self, robot: RobotModel, effort_limit: np.ndarray, hold_time: float) -> None:
        self._jacobians = FootJacobians(robot, robot.data())
        self._q = robot.q_nominal.copy()
        self._limit = np.asarray(effort_limit, dtype=float)
        self._neg_limit = -self._limit
        self._limit_list = self._limit.tolist()
        self.hold_time = float(hold_time)
        self._zero = np.zeros(contract.NUM_JOINTS)
        self._zero.setflags(write=False)

    def reference(self, command: ServoCommand, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_ref(t), q̇_ref(t)) of the first-order hold at time ``t``."""
        if self.hold_time <= 0.0:  # the paper's angle reference: held, the D term damps q̇
            return command.q_ref, self._zero
        s = t - command.t
        if s <= 0.0:
            return command.q_ref, command.v_ref
        if s <= self.hold_time:
            return command.q_ref + command.v_ref * s, command.v_ref
        return command.q_ref + command.v_ref * self.hold_time, self._zero

    def foot_jacobians(self, q_joints: np.ndarray, quat_WB) -> np.ndarray:
        """(12, 18) stacked foot Jacobians (W axes) at these joint angles and base orientation."""
        q = self._q
        q[3:NUM_BASE_Q] = quat_WB
        q[NUM_BASE_Q:] = q_joints
        return self._jacobians(q)

    def _reference_floats(self, tc: TickCommand, t: float) -> tuple[list[float], list[float]]:
        """``reference`` on float lists (the same operations, element by element)."""
        if self.hold_time <= 0.0:
            return tc.q_ref, ZERO_LIST
        s = t - tc.command.t
        if s <= 0.0:
            return tc.q_ref, tc.v_ref
        if s <= self.hold_time:
            return [q + v * s for q, v in zip(tc.q_ref, tc.v_ref, strict=True)], tc.v_ref
        h = self.hold_time
        return [q + v * h for q, v in zip(tc.q_ref, tc.v_ref, strict=True)], ZERO_LIST

    def evaluate_floats(self, tc: TickCommand, t: float, q_joints: list[float], v_joints: list[float],
                        quat_WB, forces_W: list[list[float]]) -> tuple[list[float], list[float], list[float]]:
        """``evaluate`` without the safe-stop fade, on float lists: (applied torque clamped to the
        effort limits, u_PD, u_F); u_ff is ``tc.tau_ff``. Bit for bit ``evaluate``'s numbers
        (``test_servo_core``): the same IEEE operations in the same order, and the force term by
        the same numpy product."""
        q_ref, v_ref = self._reference_floats(tc, t)
        u_pd = [kp * (qr - q) + kd * (vr - v)
                for kp, qr, q, kd, vr, v in zip(tc.kp, q_ref, q_joints, tc.kd, v_ref, v_joints, strict=True)]
        if tc.uses_force:
            J = self.foot_jacobians(q_joints, quat_WB)
            dF = (np.array(forces_W) - tc.command.f_hat) * tc.kf_column
            u_f = (J[:, 6:].T @ dF.reshape(-1)).tolist()
        else:
            u_f = ZERO_LIST
        tau = [min(max(ff + pd + f, -lim), lim)
               for ff, pd, f, lim in zip(tc.tau_ff, u_pd, u_f, self._limit_list, strict=True)]
        return tau, u_pd, u_f

    def evaluate(self, command: ServoCommand, t: float, q_joints: np.ndarray, v_joints: np.ndarray,
                 quat_WB, forces_W: np.ndarray, fade: tuple[float, float, float, float] | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(applied torque clamped to the effort limits, u_ff, u_PD, u_F), each (12,), at time ``t``.

        ``forces_W`` (4, 3) measured ground-on-foot forces; ``quat_WB`` (x, y, z, w) the base
        orientation (only read when the command has a force term); ``fade`` the safe stop.
        """
        q_ref, v_ref = self.reference(command, t)
        u_pd = command.kp * (q_ref - q_joints) + command.kd * (v_ref - v_joints)
        if command.uses_force:
            J = self.foot_jacobians(q_joints, quat_WB)
            dF = (np.asarray(forces_W, dtype=float) - command.f_hat) * command.kf[:, None]
            # J[:, 6:] is block diagonal with the legs' J_f: one product gives every leg's J_fᵀ ΔF
            u_f = J[:, 6:].T @ dF.reshape(-1)
        else:
            u_f = self._zero
        u_ff = command.tau_ff
        total = u_ff + u_pd + u_f
        if fade is not None:
            t_lost, ramp_time, damping_kd, torque_limit = fade
            w = ramp_weight(t - t_lost, ramp_time)
            damping = clipped_damping(np.asarray(v_joints, dtype=float), damping_kd, torque_limit)
            total = w * total + (1.0 - w) * damping
            u_ff, u_pd, u_f = w * u_ff, w * u_pd + (1.0 - w) * damping, w * u_f  # damping counts as PD
        return np.minimum(np.maximum(total, self._neg_limit), self._limit), u_ff, u_pd, u_f
