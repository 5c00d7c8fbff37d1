"""The walk plan as data: footsteps, the COG spline and the body attitude, sampled as task targets.

The planner (``ldog_planner.plan.make_plan``) builds a :class:`WalkPlan`; the controller samples
it every host tick (``WalkPlan.sample(t)`` gives the :class:`TaskTarget` at time t: the body
follows the COG, feet stay at their footholds in stance and follow their swing spline in
swing); the analysis tools read its footholds and support triangles. It lives below all
three so that none of them imports another. All pieces are quintic with continuous
acceleration (paper Sec. IV).

[choice] Body target = COG target - R com_B, with com_B the constant COM offset of the
nominal posture in the body frame and R = Rz(heading) Ry(pitch) Rx(roll). With Euler rates
(pitch', roll') and axes a_p = Rz e_y, a_r = Rz Ry e_x: omega = pitch' a_p + roll' a_r,
alpha = pitch'' a_p + roll'' a_r + pitch' roll' (a_p x a_r), and the body's v, a follow from
d/dt (R com_B) = omega x R com_B.

[choice] ``WalkPlan.attitude`` (2-D spline: pitch, roll) defaults to None = level body, so
plans made without it (older plan.json, the wire message) keep their meaning; plan.json
stores it under the key "attitude" (absent or null: level).
"""

from __future__ import annotations

import bisect
import json
import math
from dataclasses import dataclass, field

import numpy as np

from ldog_common.fastmath import cross3, times
from ldog_common.rotations import quaternion_zyx, rotation_zyx, rotation_zyx_rows
from ldog_common.splines import PiecewisePolynomial
from ldog_common.task_space import TaskTarget
from msg_defs import contract
from msg_defs.errors import ConfigError, check_choice

JSON_SAMPLE_PERIOD = 0.01
"""COG samples in plan.json are at most this far apart (s)."""
PLAN_JSON_VERSION = 1
_ZERO3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Footstep:
    """One swing of ``leg``: lift off at ``t_liftoff`` from ``start``, touch down on ``target``."""

    leg: str
    t_liftoff: float
    t_touchdown: float
    start: np.ndarray
    target: np.ndarray
    swing: PiecewisePolynomial | None
    """The foot's spline; None only in the planner's stance layouts (``ldog_planner.plan._plan_once`` without
    swings), never in a plan it returns."""

    def __post_init__(self) -> None:
        check_choice("leg", self.leg, contract.LEGS)
        if not self.t_touchdown > self.t_liftoff:
            raise ConfigError(f"footstep {self.leg}: t_touchdown {self.t_touchdown} <= t_liftoff {self.t_liftoff}")
        object.__setattr__(self, "start", np.asarray(self.start, dtype=float).reshape(3))
        object.__setattr__(self, "target", np.asarray(self.target, dtype=float).reshape(3))


@dataclass(frozen=True)
class WalkPlan:
    """A complete crawl: ``steps`` in time order, ``cog`` (3-D) over [0, duration]."""

    planner: str
    feet: tuple[str, ...]
    initial_footholds: np.ndarray
    steps: list[Footstep]
    cog: PiecewisePolynomial
    dco: np.ndarray
    si: np.ndarray
    so: np.ndarray
    params: dict
    duration: float
    heading: float = 0.0
    com_offset_B: np.ndarray = field(default_factory=lambda: np.zeros(3))
    attitude: PiecewisePolynomial | None = None
    _legs: tuple = field(init=False, repr=False, compare=False)
    _legs_lists: tuple = field(init=False, repr=False, compare=False)
    """``_legs`` with lift-off times as lists, for ``bisect`` on the per-tick path."""
    _heading_cos_sin: tuple = field(init=False, repr=False, compare=False)
    _com_offset_list: list = field(init=False, repr=False, compare=False)
    _initial_foothold_rows: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if tuple(self.feet) != contract.LEGS:
            raise ConfigError(f"plan feet {self.feet} must be the contract order {contract.LEGS}")
        object.__setattr__(self, "initial_footholds", np.asarray(self.initial_footholds, dtype=float).reshape(4, 3))
        object.__setattr__(self, "com_offset_B", np.asarray(self.com_offset_B, dtype=float).reshape(3))
        if self.attitude is not None and self.attitude.dim != 2:
            raise ConfigError(f"plan attitude must be a 2-D (pitch, roll) spline, got dimension {self.attitude.dim}")
        for name in ("dco", "si", "so"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float).reshape(-1, 3))
        per_leg = []
        for leg in contract.LEGS:
            mine = [s for s in self.steps if s.leg == leg]
            per_leg.append((np.array([s.t_liftoff for s in mine]), mine))
        object.__setattr__(self, "_legs", tuple(per_leg))
        object.__setattr__(self, "_legs_lists", tuple((t_lift.tolist(), mine) for t_lift, mine in per_leg))
        object.__setattr__(self, "_heading_cos_sin", (math.cos(self.heading), math.sin(self.heading)))
        object.__setattr__(self, "_com_offset_list", self.com_offset_B.tolist())
        object.__setattr__(self, "_initial_foothold_rows", tuple(self.initial_footholds.tolist()))

    def footholds_at(self, t: float) -> np.ndarray:
        """The foothold of each foot last touched down by time t (swinging feet: their start)."""
        out = self.initial_footholds.copy()
        for i, (t_lift, mine) in enumerate(self._legs):
            k = int(np.searchsorted(t_lift, t, side="right")) - 1
            if k >= 0:
                out[i] = mine[k].target if t >= mine[k].t_touchdown else mine[k].start
        return out

    def contacts_at(self, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised ``footholds_at`` and ``stance_at`` over times ts (n,): (n, 4, 3) and (n, 4) bool."""
        ts = np.asarray(ts, dtype=float).reshape(-1)
        feet = np.repeat(self.initial_footholds[None], ts.size, axis=0)
        stance = np.ones((ts.size, 4), dtype=bool)
        for i, (t_lift, mine) in enumerate(self._legs):
            if not mine:
                continue
            k = np.searchsorted(t_lift, ts, side="right") - 1
            started = k >= 0
            kk = np.maximum(k, 0)
            down = np.array([s.t_touchdown for s in mine])[kk]
            pos = np.where((ts >= down)[:, None], np.array([s.target for s in mine])[kk],
                           np.array([s.start for s in mine])[kk])
            feet[started, i] = pos[started]
            stance[:, i] = ~started | (ts >= down)
        return feet, stance

    def attitude_at(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(pitch, roll) at times t (arrays shaped like t); zeros for a level plan."""
        ts = np.asarray(t, dtype=float)
        if self.attitude is None:
            return np.zeros(ts.shape), np.zeros(ts.shape)
        ang = self.attitude.evaluate(np.clip(ts, 0.0, self.duration))
        return ang[..., 0], ang[..., 1]

    def body_at(self, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body positions (n, 3) and rotations (n, 3, 3) at times ts (vectorised)."""
        ts = np.clip(np.asarray(ts, dtype=float).reshape(-1), 0.0, self.duration)
        pitch, roll = self.attitude_at(ts)
        R = rotation_zyx(self.heading, pitch, roll)
        return self.cog.evaluate(ts) - R @ self.com_offset_B, R

    def _orientation(self, t: float) -> tuple[tuple, np.ndarray, list[float], list[float]]:
        """R (rows, floats), quaternion (x, y, z, w), omega_W and alpha_W (floats) at t.

        Scalar math: with a_p = Rz e_y = (-sin ψ, cos ψ, 0), a_r = Rz Ry e_x =
        (cos ψ cos θ, sin ψ cos θ, -sin θ) and a_p × a_r = (-cos ψ sin θ, -sin ψ sin θ, -cos θ).
        """
        if self.attitude is None:
            pitch = roll = r_p = r_r = c_p = c_r = 0.0
        else:
            (pitch, roll), (r_p, r_r), (c_p, c_r) = self.attitude.evaluate3_lists(t)
        cy, sy = self._heading_cos_sin
        cp, sp = math.cos(pitch), math.sin(pitch)
        a_p = (-sy, cy, 0.0)
        a_r = (cy * cp, sy * cp, -sp)
        a_pr = (-cy * sp, -sy * sp, -cp)
        rr = r_p * r_r
        omega = [r_p * a_p[j] + r_r * a_r[j] for j in range(3)]
        alpha = [c_p * a_p[j] + c_r * a_r[j] + rr * a_pr[j] for j in range(3)]
        return rotation_zyx_rows(self.heading, pitch, roll), quaternion_zyx(self.heading, pitch, roll), omega, alpha

    def swing_at(self, i: int, t: float) -> Footstep | None:
        """Foot i's swing under way at time t (lifted off, not yet down), or None."""
        t_lift, mine = self._legs[i]
        k = int(np.searchsorted(t_lift, t, side="right")) - 1
        return mine[k] if k >= 0 and t < mine[k].t_touchdown else None

    def stance_at(self, t: float) -> np.ndarray:
        """(4,) bool: True for the feet on the ground at time t."""
        out = np.ones(4, dtype=bool)
        for i, (t_lift, mine) in enumerate(self._legs):
            k = int(np.searchsorted(t_lift, t, side="right")) - 1
            out[i] = k < 0 or t >= mine[k].t_touchdown
        return out

    def sample(self, t: float) -> TaskTarget:
        """Task-space target at time t (clamped to [0, duration]).

        The per-tick path, in floats: one array is built per field at the end.
        """
        t = min(max(float(t), 0.0), self.duration)
        R, quat, omega, alpha = self._orientation(t)
        p, v, a = self.cog.evaluate3_lists(t)
        c = times(R, self._com_offset_list)  # R r_B_com
        wc = cross3(omega, c)
        ac = cross3(alpha, c)
        wwc = cross3(omega, wc)
        p = [p[j] - c[j] for j in range(3)]
        v = [v[j] - wc[j] for j in range(3)]
        a = [a[j] - ac[j] - wwc[j] for j in range(3)]
        feet = list(self._initial_foothold_rows)
        v_feet = [_ZERO3] * len(feet)
        a_feet = [_ZERO3] * len(feet)
        stance = [True] * len(feet)
        for i, (t_lift, mine) in enumerate(self._legs_lists):
            k = bisect.bisect_right(t_lift, t) - 1
            if k < 0:
                continue
            step = mine[k]
            if t < step.t_touchdown:
                feet[i], v_feet[i], a_feet[i] = step.swing.evaluate3_lists(t)
                stance[i] = False
            else:
                feet[i] = step.target
        return TaskTarget.trusted(t, np.array(p), np.array(v), np.array(a), quat, np.array(omega), np.array(alpha),
                                  np.array(feet, dtype=float), np.array(v_feet), np.array(a_feet), np.array(stance))

    def to_dict(self) -> dict:
        n = max(2, int(np.ceil(self.duration / JSON_SAMPLE_PERIOD)) + 1)
        ts = np.linspace(0.0, self.duration, n)
        return {
            "version": PLAN_JSON_VERSION,
            "planner": self.planner,
            "feet": list(self.feet),
            "initial_footholds": {leg: self.initial_footholds[i].tolist() for i, leg in enumerate(self.feet)},
            "steps": [{"leg": s.leg, "t_liftoff": s.t_liftoff, "t_touchdown": s.t_touchdown,
                       "from": s.start.tolist(), "to": s.target.tolist(), "swing": s.swing.to_segments()}
                      for s in self.steps],
            "cog": {"t": ts.tolist(), "p": self.cog.evaluate(ts).tolist(), "segments": self.cog.to_segments()},
            "dco": self.dco.tolist(), "si": self.si.tolist(), "so": self.so.tolist(),
            "params": self.params, "duration": self.duration, "heading": self.heading,
            "com_offset_B": self.com_offset_B.tolist(),
            "attitude": None if self.attitude is None else self.attitude.to_segments(),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @staticmethod
    def from_dict(d: dict) -> WalkPlan:
        try:
            steps = [Footstep(s["leg"], float(s["t_liftoff"]), float(s["t_touchdown"]), s["from"], s["to"],
                              PiecewisePolynomial.from_segments(s["swing"])) for s in d["steps"]]
            return WalkPlan(d["planner"], tuple(d["feet"]),
                            np.array([d["initial_footholds"][leg] for leg in d["feet"]]), steps,
                            PiecewisePolynomial.from_segments(d["cog"]["segments"]), d["dco"], d["si"], d["so"],
                            dict(d["params"]), float(d["duration"]), float(d.get("heading", 0.0)),
                            np.asarray(d.get("com_offset_B", [0.0, 0.0, 0.0])),
                            PiecewisePolynomial.from_segments(d["attitude"]) if d.get("attitude") else None)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ConfigError(f"plan data is malformed: {exc!r}") from exc

    @staticmethod
    def from_json(text: str) -> WalkPlan:
        try:
            return WalkPlan.from_dict(json.loads(text))
        except json.JSONDecodeError as exc:
            raise ConfigError(f"plan JSON is malformed: {exc}") from exc
