"""A plan's body heading, entered from the heading the robot stands in.

The planner walks the body at a constant heading ψ_p (the direction to the goal,
``ldog_planner.plan``). A robot standing at another yaw ψ_0 when the plan is taken would be
asked to turn by δ₀ = ψ_0 − ψ_p within one tick: a step of the orientation target that a
high-gain PD answers with a jerk. The controller instead tracks the plan's orientation
turned about world z by

    δ(t) = δ₀ w(s),  s = (t − t₀) / T,  w = quintic fade from 1 to 0  (``foot_targets.quintic_fade``)

so the body starts where it stands and reaches the plan's heading after T with zero yaw
rate and acceleration at both ends. With R' = R_z(δ) R:

    ω' = R_z(δ) ω + δ̇ e_z,   α' = R_z(δ) α + δ̈ e_z + δ̇ e_z × (R_z(δ) ω).

Positions, feet and stance are the plan's. The same applies to a standing hold without a
plan: it keeps the measured yaw. Not in the paper (its robot starts aligned with the
course); a choice that keeps a yawed start from being a step input.
"""

from __future__ import annotations

import math

import numpy as np

from ldog_common.rotations import quat_multiply, wrap_angle, yaw_of, yaw_quaternion
from ldog_common.task_space import TaskTarget
from ldog_control.foot_targets import quintic_fade


def turned(target: TaskTarget, delta: float, d_delta: float, dd_delta: float) -> TaskTarget:
    """``target`` with its body orientation turned by δ about world z (module docstring)."""
    c, s = math.cos(delta), math.sin(delta)
    def rz(u: np.ndarray) -> np.ndarray:
        return np.array([c * u[0] - s * u[1], s * u[0] + c * u[1], u[2]])
    omega = rz(target.omega_W)
    alpha = rz(target.alpha_W) + np.array([-d_delta * omega[1], d_delta * omega[0], dd_delta])
    omega[2] += d_delta
    return TaskTarget.trusted(target.t, target.p_W_body, target.v_W_body, target.a_W_body,
                              quat_multiply(yaw_quaternion(delta), target.quat_WB), omega, alpha,
                              target.p_W_feet, target.v_W_feet, target.a_W_feet, target.stance)


class HeadingBlend:
    """δ(t) for one plan: ``reset`` when a plan is taken; the first ``apply`` after it measures δ₀."""

    def __init__(self, blend_time: float) -> None:
        self.blend_time = blend_time
        self._delta0: float | None = None
        self._t0 = 0.0

    def reset(self) -> None:
        """A new plan: the next ``apply`` measures the offset again."""
        self._delta0 = None

    def apply(self, target: TaskTarget, t: float, quat_measured) -> TaskTarget:
        """``target`` turned by δ(t); the first call after ``reset`` sets δ₀ from the measured yaw."""
        if self._delta0 is None:
            self._delta0 = wrap_angle(yaw_of(quat_measured) - yaw_of(target.quat_WB))
            self._t0 = t
        if self._delta0 == 0.0 or self.blend_time <= 0.0:
            return target
        w, dw, ddw = quintic_fade((t - self._t0) / self.blend_time, self.blend_time)
        if w == 0.0:
            return target
        return turned(target, self._delta0 * w, self._delta0 * dw, self._delta0 * ddw)
