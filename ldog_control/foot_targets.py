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
- **Early touch-down** [choice]: a swing foot that is loaded from below (vertical force above
  ``ANCHOR_MIN_FORCE`` and larger than the horizontal) while its planned path goes down has
  landed on something the map does not show. Its target stops descending there (height
  held, no vertical velocity or acceleration) and the stance that follows keeps that height.
  (Without it, LG-F/ID on a 2 cm box: the swing target went on 2 cm into the box for the
  last 40 ms of the swing, the leg pushed the body up and rolled it 2.7°, and at the planned
  touch-down the target jumped back up to the touch-down height; the foot sprang 2.8 cm off
  the box and slid off its edge.) A foot pressed against a box's side (mostly horizontal
  force) or hit while not descending follows its plan as before; ``early_touchdown=False``
  restores the old behaviour.
- **Blocked descent** [choice]: a descending swing foot measured more than ``BLOCKED_GAP``
  above its target is held up by its leg: no foot force, but its lower leg rests on something
  the map does not show. It is treated as an early touch-down at the foot's height. (Without it,
  LG-F/ID coming down past a 5-6 cm box: the front lower leg, a 1.2 cm cylinder leaning back from
  the foot, landed on the box's top 3-4 cm behind the foot; the target went on down to the ground,
  the leg pressed the body up and rolled it 0.09 rad in 40 ms, and the diagonal feet lifted off.)
  ``blocked_touchdown=False`` restores the old behaviour.
- **Stumble reflex** [choice]: a swing foot pushed back against its direction of travel, more
  horizontally than vertically (``STUMBLE_FORCE``), has struck the side of something the map does
  not show. It is lifted ``STUMBLE_LIFT`` higher while held ``STUMBLE_RETRACT`` back, carried forward
  at that height, and lowered onto the plan's path again, each phase a quintic of
  ``STUMBLE_PHASE_TIME``; the plan's clock waits meanwhile (``ldog_control.touchdown``). A second
  strike lifts it again, up to ``STUMBLE_MAX_LIFT``. (Without it a 7 cm box, above the 6 cm swing,
  stops the front foot at its side in every Table I seed.)
- **Lift-off blending**: a swing starts where the foot really is. The offset between the
  actual lift-off point and the planned one fades out over the swing with a quintic
  (zero velocity and acceleration at both ends), so the foot still touches down on the
  planned foothold and the desired trajectory stays twice differentiable. Without it the
  first swing tick yanks the foot back to the planned lift-off point (11 cm after the
  slide above, 1.9 N m on a hip).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ldog_common.task_space import TaskTarget

ANCHOR_MIN_FORCE = 1.0
"""A stance foot counts as on the ground for anchoring when its measured force exceeds this (N)."""
STUMBLE_FORCE = 1.0
"""N: a swing foot pushed back along its direction of travel by more than this has struck something."""
STUMBLE_MIN_SPEED = 0.05
"""m/s: the stumble test needs the swing to be travelling (its planned horizontal speed above this)."""
STUMBLE_LIFT = 0.03
"""m a stumbling foot is lifted per strike."""
STUMBLE_MAX_LIFT = 0.06
"""m: the most a swing is lifted above its plan by repeated strikes."""
STUMBLE_RETRACT = 0.01
"""m a stumbling foot is held back from where it struck, while it rises."""
STUMBLE_PHASE_TIME = 0.15
"""s (sim time) of each of the reflex's three phases: rise, forward, down."""
STUMBLE_PHASES = 3
ANCHOR_DROP = 0.002
"""m: ``anchor_follow_down`` releases a stance foot's anchor once the foot is measured this far below it.
Well above the height jitter of a foot standing still (joint-angle noise 0.0005 rad over the ~0.2 m leg
is 0.1 mm; a compliant contact sinks 0.26 mm) and a fifth of the foot radius (1.03 cm): a foot rolling
off a box's edge drops past it before its centre is over the edge."""
ANCHOR_RELEASE_HEIGHT = 0.005
"""m: ``anchor_follow_down`` releases only an anchor this far above the stance's planned foothold: the foot
stood on something the planner's map does not show (an unperceived box), and sliding lower it has slid off
it. On the perceived terrain a stance foot stands within a few millimetres of its foothold, and one that
slides down an incline there keeps its anchor, which holds it (docs/method.md "Robustness")."""
BLOCKED_GAP = 0.015
"""m: a descending swing foot this far above its target is blocked (``blocked_touchdown``). A free swing
lags its target by at most 11.6 mm while it descends (flat ground, all twelve controllers, on-board servo,
docs/method.md "Robustness"); the gap adds 3.4 mm to that and is a little above the foot's radius (1.03 cm)."""
ANCHOR_MAX_SPEED = 0.02
"""A loaded stance foot re-anchors only while it moves slower than this (m/s)."""
SPEED_WINDOW_TICKS = 10
"""Foot speed = displacement over this many host ticks (18 ms at 500 Hz, 90 ms at 100 Hz): white
position noise of 0.2 mm per tick (motion capture) then reads as at most ~1.4 cm/s instead of
14 cm/s. Counted in ticks [choice]: at 100 Hz a span of 18 ms instead (3 ticks) re-anchors a foot
that just touched down sooner, and Table I lost 33 of its 75 passes (docs/method.md "Servo")."""


def _supports(f: list[float]) -> bool:
    """A foot force that carries the foot from below: loaded, and more vertical than horizontal."""
    return f[2] > ANCHOR_MIN_FORCE and f[2] * f[2] >= f[0] * f[0] + f[1] * f[1]


def _toward(a: list[float], b: list[float], max_move: float) -> list[float]:
    """The point from ``a`` towards ``b`` at most ``max_move`` away from ``a`` (``b`` itself if it is closer)."""
    d = [b[j] - a[j] for j in range(3)]
    n = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if n <= max_move:
        return b
    k = max_move / n
    return [a[j] + k * d[j] for j in range(3)]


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
    """Per-foot state for ``adapt``: anchors of stance feet and lift-off offsets of swing feet.

    Kept in plain lists and floats: four feet of three numbers each, where numpy's per-call
    cost would be most of the time.
    """

    def __init__(self, num_feet: int, early_touchdown: bool = True, stumble: bool = False,
                 follow_down: bool = True, anchor_follow_down: bool = True,
                 anchor_rate_limit: bool = True, blocked_touchdown: bool = True) -> None:
        self.early_touchdown = early_touchdown
        self.blocked_touchdown = blocked_touchdown
        self.stumble = stumble
        self.follow_down = follow_down
        self.anchor_follow_down = anchor_follow_down
        """[choice] A stance foot measured ``ANCHOR_DROP`` below its anchor has slid off what it was anchored
        on (a box's edge): the anchor is released and the foot's held height follows it down, so the stance
        aims at the planned foothold at the foot's height, as for a foot not yet still, instead of holding
        the leg at the edge it left. Off: an anchor holds its height until the foot is still elsewhere
        (``follow_down`` then only acts before the first anchor of a stance)."""
        self.anchor_rate_limit = anchor_rate_limit
        """[choice] A re-anchored foot's anchor moves towards the measured foot at most ``ANCHOR_MAX_SPEED``
        (the speed below which a foot counts as still): a foot that slipped reads as still again only
        ``SPEED_WINDOW_TICKS`` later, and moving its anchor there in one step steps the leg's joint
        reference (measured on a log's crest: 2-3 mm, 0.04 rad at the knee; the lightly loaded foot sprang
        off and slid further down each time, every 0.1 s, until it fell off). Off: the anchor jumps."""
        self.anchors = [[0.0, 0.0, 0.0] for _ in range(num_feet)]
        self.anchored = [False] * num_feet
        self._was_stance = [True] * num_feet
        self._swing_offset = [[0.0, 0.0, 0.0] for _ in range(num_feet)]
        self._swing_window = [(0.0, 0.0)] * num_feet
        self._touch_z: list[float | None] = [None] * num_feet
        """Height of each stance foot at its first loaded tick (None: not touched down yet)."""
        self._swung = [False] * num_feet
        """Whether the foot has swung since it was last loaded (its stance then waits for a touch-down)."""
        self._lift = [0.0] * num_feet
        """Stumble lift of each swing foot (m), the sim time of its strike and the point it backs off to."""
        self._lift_t0 = [0.0] * num_feet
        self._lift_xy = [[0.0, 0.0] for _ in range(num_feet)]
        self._history: deque[tuple[float, list]] = deque(maxlen=SPEED_WINDOW_TICKS)

    def adapt(self, target: TaskTarget, p_W_feet: np.ndarray, foot_forces: np.ndarray, t: float,
              swing_window, t_sim: float | None = None) -> TaskTarget:
        """``target`` with anchored stance feet and blended swing starts.

        ``p_W_feet`` are the measured foot positions, ``t`` the plan time, ``t_sim`` the sim time
        (default ``t``; the two differ once the plan has waited), and ``swing_window(i, t)`` gives
        (t_liftoff, t_touchdown) of foot i's swing at t.
        """
        measured = np.asarray(p_W_feet, dtype=float).tolist()
        t_sim = t if t_sim is None else t_sim
        speed = self._speeds(measured, t_sim)
        # the time since the last tick, from the speed window (a new run or a repeated tick starts it afresh)
        max_move = (ANCHOR_MAX_SPEED * (t_sim - self._history[-2][0])
                    if self.anchor_rate_limit and len(self._history) > 1 else math.inf)
        stance = target.stance.tolist()
        feet = target.p_W_feet.tolist()
        v_feet = a_feet = None
        for i, (on, p, f) in enumerate(zip(stance, measured, foot_forces.tolist(), strict=True)):
            if self._was_stance[i] and not on:  # lifting off: the swing starts where the foot is
                start = self.anchors[i] if self.anchored[i] else feet[i]
                self._swing_offset[i] = [start[j] - feet[i][j] for j in range(3)]
                self._swing_window[i] = swing_window(i, t)
                self.anchored[i] = False  # a swing ends the foot's anchor
                self._touch_z[i] = None
                self._swung[i] = True
                self._lift[i] = 0.0
            self._was_stance[i] = on
            if self.follow_down and self._touch_z[i] is not None and p[2] < self._touch_z[i]:
                self._touch_z[i] = p[2]  # the foot is below where it touched: the surface is lower
            if (self.anchor_follow_down and on and self.anchored[i]
                    and p[2] < self.anchors[i][2] - ANCHOR_DROP
                    and self.anchors[i][2] > feet[i][2] + ANCHOR_RELEASE_HEIGHT):
                self.anchored[i] = False  # slid off its support: aim as a foot that is not still yet
                self._touch_z[i] = p[2]
            if not on:
                t0, t1 = self._swing_window[i]
                w, dw, ddw = quintic_fade((t - t0) / (t1 - t0), t1 - t0)
                if w:
                    if v_feet is None:
                        v_feet, a_feet = target.v_W_feet.copy(), target.a_W_feet.copy()
                    off = self._swing_offset[i]
                    for j in range(3):
                        feet[i][j] += w * off[j]
                        v_feet[i, j] += dw * off[j]
                        a_feet[i, j] += ddw * off[j]
                if self.stumble:
                    if self._struck(i, target.v_W_feet[i], f, t_sim):
                        self._lift[i] = min(STUMBLE_MAX_LIFT, self._lift[i] + STUMBLE_LIFT)
                        back = STUMBLE_RETRACT / math.hypot(target.v_W_feet[i, 0], target.v_W_feet[i, 1])
                        self._lift_t0[i] = t_sim
                        self._lift_xy[i] = [p[0] - back * target.v_W_feet[i, 0], p[1] - back * target.v_W_feet[i, 1]]
                    if self.stumbling(i, t_sim):
                        if v_feet is None:
                            v_feet, a_feet = target.v_W_feet.copy(), target.a_W_feet.copy()
                        self._reflex(i, t_sim, feet, v_feet, a_feet)
                if self.early_touchdown:
                    vz = target.v_W_feet[i, 2] if v_feet is None else v_feet[i, 2]
                    if self._touch_z[i] is None and vz < 0.0 and (
                            _supports(f) or (self.blocked_touchdown and feet[i][2] < p[2] - BLOCKED_GAP)):
                        self._touch_z[i] = p[2]  # an early touch-down on its way down, on the foot or its leg
                    if self._touch_z[i] is not None and feet[i][2] < self._touch_z[i]:
                        if v_feet is None:
                            v_feet, a_feet = target.v_W_feet.copy(), target.a_W_feet.copy()
                        feet[i][2] = self._touch_z[i]  # stop the descent where the foot is standing
                        v_feet[i, 2] = a_feet[i, 2] = 0.0
                continue
            if math.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]) > ANCHOR_MIN_FORCE:  # loaded
                if self._touch_z[i] is None:
                    self._touch_z[i] = p[2]
                if speed[i] < ANCHOR_MAX_SPEED:
                    self.anchors[i] = _toward(self.anchors[i], p, max_move) if self.anchored[i] else p
                    self.anchored[i] = True
            if self.anchored[i]:
                feet[i] = list(self.anchors[i])
            elif self._touch_z[i] is not None:
                feet[i][2] = self._touch_z[i]
        return TaskTarget.trusted(target.t, target.p_W_body, target.v_W_body, target.a_W_body, target.quat_WB,
                                  target.omega_W, target.alpha_W, np.array(feet),
                                  target.v_W_feet if v_feet is None else v_feet,
                                  target.a_W_feet if a_feet is None else a_feet, target.stance)

    def _struck(self, i: int, v_plan, f: list[float], t_sim: float) -> bool:
        """Foot i, swinging at planned velocity ``v_plan``, is pushed back by force ``f`` (mostly horizontal)."""
        vx, vy = float(v_plan[0]), float(v_plan[1])
        v = math.hypot(vx, vy)
        if v < STUMBLE_MIN_SPEED or self._lift[i] >= STUMBLE_MAX_LIFT or self._touch_z[i] is not None:
            return False
        if self.stumbling(i, t_sim) and t_sim - self._lift_t0[i] < STUMBLE_PHASE_TIME:
            return False  # still rising from the last strike
        horizontal2 = f[0] * f[0] + f[1] * f[1]
        return (f[0] * vx + f[1] * vy) / v < -STUMBLE_FORCE and f[2] * f[2] < horizontal2

    def stumbling(self, i: int, t_sim: float) -> bool:
        """Foot i is in its stumble reflex (the plan waits meanwhile)."""
        return self._lift[i] > 0.0 and t_sim - self._lift_t0[i] < STUMBLE_PHASES * STUMBLE_PHASE_TIME

    def _reflex(self, i: int, t_sim: float, feet: list, v_feet: np.ndarray, a_feet: np.ndarray) -> None:
        """Foot i's target in its reflex: rise held back, forward at the height, down onto the plan."""
        T = STUMBLE_PHASE_TIME
        tau = t_sim - self._lift_t0[i]
        lift = self._lift[i]
        if tau < T:  # rise, held back: + L (1 - w)
            w, dw, ddw = quintic_fade(tau / T, T)
            z, vz, az = lift * (1.0 - w), -lift * dw, -lift * ddw
            hw, hdw, hddw = 1.0, 0.0, 0.0
        elif tau < 2 * T:  # forward at the lifted height, back onto the plan's horizontal path
            z, vz, az = lift, 0.0, 0.0
            hw, hdw, hddw = quintic_fade((tau - T) / T, T)
        else:  # down onto the plan's path
            w, dw, ddw = quintic_fade((tau - 2 * T) / T, T)
            z, vz, az = lift * w, lift * dw, lift * ddw
            hw = hdw = hddw = 0.0
        feet[i][2] += z
        v_feet[i, 2] += vz
        a_feet[i, 2] += az
        if hw:
            for j in range(2):
                off = self._lift_xy[i][j] - feet[i][j]
                feet[i][j] += hw * off
                v_feet[i, j] = (1.0 - hw) * v_feet[i, j] + hdw * off
                a_feet[i, j] = (1.0 - hw) * a_feet[i, j] + hddw * off

    def awaiting_touchdown(self, i: int) -> bool:
        """Foot i has swung and has not been loaded since (early touch-downs count as loaded)."""
        return self._swung[i] and self._touch_z[i] is None

    def planned_touchdown(self, i: int) -> float:
        """Plan time of foot i's last planned touch-down (the end of its last swing window)."""
        return self._swing_window[i][1]

    def _speeds(self, p_W_feet: list, t: float) -> list[float]:
        """Foot speeds over the last ``SPEED_WINDOW_TICKS`` ticks (infinite until there are two)."""
        if self._history and t <= self._history[-1][0]:
            self._history.clear()  # time went backwards: a new run
        self._history.append((t, p_W_feet))
        t0, p0 = self._history[0]
        if t <= t0:
            return [math.inf] * len(p_W_feet)
        dt = t - t0
        return [math.sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1])
                          + (p[2] - q[2]) * (p[2] - q[2])) / dt for p, q in zip(p_W_feet, p0, strict=True)]
