"""Where each foot is told to be: the plan's footholds corrected by where the feet really are.

The paper (Sec. IV) derives the stance-leg joint trajectories from the COG path and fixed
stance feet, and the swing legs from splines between planned footholds. Two corrections
keep that consistent with a robot whose feet do not land exactly on the plan:

- **Stance anchoring** [choice]: a loaded stance foot is held where it *is*, not where it
  was planned. Taking "fixed" as the planned footholds makes joint-space tracking blind to
  where the body is in the world: when stance feet creep (PyBullet's friction lets them,
  ~1 mm per step), body and footholds drift off the plan together (measured: 76 mm after
  1.2 m on flat). The anchor follows the foot only while the foot is still (slower than
  ``ANCHOR_MAX_SPEED``): a lightly loaded foot that slides keeps its last anchor, so the
  leg pulls it back instead of chasing it. (Re-anchoring a sliding foot every tick let an
  unloaded hind foot slide 8.5 cm under the body before its swing, 1 cm obstacle, LG-F/ID.)
  The first loaded tick of a stance fixes the foot's *height* where it touched down, still
  or not: a foot that lands on something higher than planned (an unperceived obstacle)
  stays there instead of being driven down to the planned foothold; until it is still its
  horizontal target stays the planned one. (Waiting for stillness let a hind foot landing
  on a 3 cm box aim 3 cm below the box top for 0.1 s; the leg lifted the body and rolled it
  0.13 rad; the robot fell. Anchoring all three coordinates at the first contact instead
  made HG-PD fall on flat ground in 3/3 trials: its feet still slide when they touch down.)
  A stance foot that is not loaded yet (a late touch-down) aims at its planned foothold:
  it must be driven down to the ground, not held where it hangs.
- **Lift-off blending**: a swing starts where the foot really is. The offset between the
  actual lift-off point and the planned one fades out over the swing with a quintic
  (zero velocity and acceleration at both ends), so the foot still touches down on the
  planned foothold and the desired trajectory stays twice differentiable. Without it the
  first swing tick yanks the foot back to the planned lift-off point (11 cm after the
  slide above, 1.9 N m on a hip).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ldog_control.task_space import TaskTarget

ANCHOR_MIN_FORCE = 1.0
"""A stance foot counts as on the ground for anchoring when its measured force exceeds this (N)."""
ANCHOR_MAX_SPEED = 0.02
"""A loaded stance foot re-anchors only while it moves slower than this (m/s)."""
SPEED_WINDOW_TICKS = 10
"""Foot speed = displacement over this many ticks (20 ms at 500 Hz): white position noise of
0.2 mm per tick (motion capture) then reads as at most ~1.4 cm/s instead of 14 cm/s."""


def quintic_fade(s: float, duration: float) -> tuple[float, float, float]:
    """w(s) = 1 - (10 s^3 - 15 s^4 + 6 s^5) for s in [0, 1], and dw/dt, d2w/dt2 for s = t / duration."""
    if s >= 1.0:
        return 0.0, 0.0, 0.0
    s = max(s, 0.0)
    w = 1.0 - s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)
    dw = -30.0 * s * s * (1.0 - s) ** 2 / duration
    ddw = -60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / duration ** 2
    return w, dw, ddw


class FootTargets:
    """Per-foot state for ``adapt``: anchors of stance feet and lift-off offsets of swing feet."""

    def __init__(self, num_feet: int) -> None:
        self.anchors = np.zeros((num_feet, 3))
        self.anchored = np.zeros(num_feet, dtype=bool)
        self._was_stance = np.ones(num_feet, dtype=bool)
        self._swing_offset = np.zeros((num_feet, 3))
        self._swing_window = np.zeros((num_feet, 2))
        self._touch_z = np.full(num_feet, np.nan)
        """Height of each stance foot at its first loaded tick (NaN: not touched down yet)."""
        self._history: deque[tuple[float, np.ndarray]] = deque(maxlen=SPEED_WINDOW_TICKS)

    def adapt(self, target: TaskTarget, p_W_feet: np.ndarray, foot_forces: np.ndarray, t: float,
              swing_window) -> TaskTarget:
        """``target`` with anchored stance feet and blended swing starts.

        ``p_W_feet`` are the measured foot positions, ``t`` the plan time, and
        ``swing_window(i, t)`` gives (t_liftoff, t_touchdown) of foot i's swing at t.
        """
        speed = self._speeds(p_W_feet, t)
        feet, v_feet, a_feet = target.p_W_feet.copy(), target.v_W_feet.copy(), target.a_W_feet.copy()
        lifting = self._was_stance & ~target.stance
        for i in np.flatnonzero(lifting):
            start = self.anchors[i] if self.anchored[i] else feet[i]
            self._swing_offset[i] = start - feet[i]
            self._swing_window[i] = swing_window(i, t)
        self._was_stance = target.stance.copy()
        self.anchored &= target.stance  # a swing ends the foot's anchor
        self._touch_z[~target.stance] = np.nan
        loaded = target.stance & (np.linalg.norm(foot_forces, axis=1) > ANCHOR_MIN_FORCE)
        touching = loaded & np.isnan(self._touch_z)
        self._touch_z[touching] = p_W_feet[touching, 2]
        still = loaded & (speed < ANCHOR_MAX_SPEED)
        self.anchors[still] = p_W_feet[still]
        self.anchored |= still
        landed = target.stance & ~self.anchored & ~np.isnan(self._touch_z)
        feet[landed, 2] = self._touch_z[landed]
        feet[self.anchored] = self.anchors[self.anchored]
        for i in np.flatnonzero(~target.stance):
            t0, t1 = self._swing_window[i]
            w, dw, ddw = quintic_fade((t - t0) / (t1 - t0), t1 - t0)
            if w:
                feet[i] += w * self._swing_offset[i]
                v_feet[i] += dw * self._swing_offset[i]
                a_feet[i] += ddw * self._swing_offset[i]
        return TaskTarget.trusted(target.t, target.p_W_body, target.v_W_body, target.a_W_body, target.quat_WB,
                                  target.omega_W, target.alpha_W, feet, v_feet, a_feet, target.stance)

    def _speeds(self, p_W_feet: np.ndarray, t: float) -> np.ndarray:
        """Foot speeds over the last ``SPEED_WINDOW_TICKS`` ticks (infinite until there are two)."""
        if self._history and t <= self._history[-1][0]:
            self._history.clear()  # time went backwards: a new run
        self._history.append((t, p_W_feet.copy()))
        t0, p0 = self._history[0]
        if t <= t0:
            return np.full(len(p_W_feet), np.inf)
        return np.linalg.norm(p_W_feet - p0, axis=1) / (t - t0)
