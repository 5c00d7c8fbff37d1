"""Waiting for a late touch-down: the plan's clock slows to a halt while a foot searches for the ground.

Problem. The plan (paper Sec. IV) is a function of time: at a step's planned touch-down the
foot is a stance foot, the inverse dynamics (eq. 4) counts on its contact and the COG moves
on towards the next support triangle. A foot that is still in the air then (a step down from an
unperceived box, or a swing that lags its reference behind the 100 Hz host) is counted on
while it carries nothing: the body rolls towards it, and the robot falls stepping *down*.

[choice] (the paper is silent; its robot's gait is timed). While a foot is late its stance
has not begun: from ``grace_time`` after its planned touch-down until it is loaded, the foot
searches downwards below its planned foothold at ``search_speed`` (for at most ``max_depth``),
it is left out of the contact set, and the plan's clock slows to a halt (the rate r falls to 0
over ``ramp_time``; the COG waits where the plan had it at touch-down, inside the support
triangle of the three other feet, which the COG planner keeps with a margin). Once the foot is
loaded the rate returns to 1. A foot that has not found the ground after ``max_wait`` is given
up on: the plan goes on as before, with the foot in stance (and the robot likely falls).

Time scaling: with plan time s(t), ds/dt = r(t), a target sampled at s has, in t,
    v = r v_s,    a = r² a_s + ṙ v_s
(``scaled``); r ramps linearly, so v is continuous and a jumps by at most v_s / ramp_time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ldog_common.task_space import TaskTarget
from msg_defs.errors import ConfigError, check_range

MAX_GRACE = 0.5
MAX_SEARCH_SPEED = 1.0
MAX_WAIT = 10.0
MAX_DEPTH = 0.2
MAX_RAMP = 2.0


@dataclass(frozen=True)
class TouchdownParams:
    """``enabled``: wait for late touch-downs at all; times in s, ``search_speed`` m/s, ``max_depth`` m.
    Defaults here; the controller's in ``config/controller.yaml`` (``touchdown_*``)."""

    enabled: bool = False
    grace_time: float = 0.02
    search_speed: float = 0.05
    max_depth: float = 0.08
    max_wait: float = 1.5
    ramp_time: float = 0.2

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"touchdown_wait={self.enabled!r} must be true or false")
        check_range("touchdown_grace_time", self.grace_time, 0.0, MAX_GRACE)
        check_range("touchdown_search_speed", self.search_speed, 0.0, MAX_SEARCH_SPEED, low_open=True)
        check_range("touchdown_max_depth", self.max_depth, 0.0, MAX_DEPTH)
        check_range("touchdown_max_wait", self.max_wait, 0.0, MAX_WAIT)
        check_range("touchdown_ramp_time", self.ramp_time, 0.0, MAX_RAMP, low_open=True)


def scaled(target: TaskTarget, rate: float, rate_dot: float) -> TaskTarget:
    """``target`` sampled at plan time s, re-expressed in sim time t with ds/dt = ``rate``."""
    if rate == 1.0 and rate_dot == 0.0:
        return target
    r2 = rate * rate
    return TaskTarget.trusted(target.t, target.p_W_body, rate * target.v_W_body,
                              r2 * target.a_W_body + rate_dot * target.v_W_body, target.quat_WB,
                              rate * target.omega_W, r2 * target.alpha_W + rate_dot * target.omega_W,
                              target.p_W_feet, rate * target.v_W_feet,
                              r2 * target.a_W_feet + rate_dot * target.v_W_feet, target.stance)


class TouchdownWait:
    """The plan clock and the late feet; ``advance`` once per tick, then ``apply`` to the adapted target."""

    def __init__(self, params: TouchdownParams, num_feet: int) -> None:
        self.params = params
        self.plan_time = 0.0
        self.rate = 1.0
        self.rate_dot = 0.0
        self.paused_time = 0.0
        """Sim time the plan has lost to waiting (s): 1 - r integrated."""
        self.late = [False] * num_feet
        self.hold = False
        """Hold the plan for another reason (a swing foot in its stumble reflex, ``foot_targets``)."""
        self._late_since = [0.0] * num_feet
        self._given_up = [False] * num_feet
        self._last_t: float | None = None
        self.waits = 0
        """Late touch-downs waited for so far."""

    def reset(self, plan_time: float, t: float) -> None:
        self.plan_time, self.rate, self.rate_dot, self._last_t = plan_time, 1.0, 0.0, t
        self.late = [False] * len(self.late)
        self._given_up = [False] * len(self.late)

    def advance(self, t: float) -> float:
        """Move the plan clock to sim time ``t`` at the current rate; the plan time."""
        if self._last_t is not None and t > self._last_t:
            dt = t - self._last_t
            want = 0.0 if any(self.late) or self.hold else 1.0
            step = dt / self.params.ramp_time
            new = min(want, self.rate + step) if want > self.rate else max(want, self.rate - step)
            self.rate_dot = (new - self.rate) / dt
            self.plan_time += 0.5 * (self.rate + new) * dt
            self.paused_time += dt - 0.5 * (self.rate + new) * dt
            self.rate = new
        else:
            self.rate_dot = 0.0
        self._last_t = t
        return self.plan_time

    def update(self, t: float, i: int, planned_stance: bool, waiting_for_load: bool, since_touchdown: float) -> None:
        """Foot i's lateness at sim time ``t``: ``waiting_for_load`` (a planned stance after a swing not
        yet loaded), ``since_touchdown`` plan time since its planned touch-down."""
        p = self.params
        if not planned_stance or not waiting_for_load:
            self.late[i] = False
            self._given_up[i] = False
            return
        if self._given_up[i]:
            return
        if not self.late[i]:
            if since_touchdown >= p.grace_time:
                self.late[i], self._late_since[i] = True, t
                self.waits += 1
            return
        if t - self._late_since[i] > p.max_wait:
            self.late[i], self._given_up[i] = False, True

    def search_depth(self, i: int, t: float) -> float:
        """How far below its planned foothold late foot i is sent now (m)."""
        return min(self.params.max_depth, self.params.search_speed * (t - self._late_since[i]))

    def apply(self, target: TaskTarget, t: float) -> tuple[TaskTarget, np.ndarray]:
        """(target with the late feet searching downwards, the contact set without them)."""
        target = scaled(target, self.rate, self.rate_dot)
        if not any(self.late):
            return target, target.stance
        feet, v_feet, a_feet = target.p_W_feet.copy(), target.v_W_feet.copy(), target.a_W_feet.copy()
        stance = target.stance.copy()
        for i, late in enumerate(self.late):
            if not late:
                continue
            depth = self.search_depth(i, t)
            feet[i, 2] -= depth
            v_feet[i] = 0.0
            a_feet[i] = 0.0
            if depth < self.params.max_depth:
                v_feet[i, 2] = -self.params.search_speed
            stance[i] = False
        return TaskTarget.trusted(target.t, target.p_W_body, target.v_W_body, target.a_W_body, target.quat_WB,
                                  target.omega_W, target.alpha_W, feet, v_feet, a_feet, stance), stance
