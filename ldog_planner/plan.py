"""The walk plan: footholds, swing splines and the COG spline, sampled as task targets.

``make_plan`` chains the pieces of paper Sec. IV: footholds (Sec. IV.A, our own search),
the COG path (Sec. IV.B, line-based or the polygon baseline) and the swing trajectories.
``WalkPlan.sample(t)`` gives the :class:`TaskTarget` at time t: the body follows the COG,
feet stay at their footholds in stance and follow their swing spline in swing. All pieces
are quintic with continuous acceleration.

[choice] Body target = COG target - R com_B, with com_B the constant COM offset of the
nominal posture in the body frame (the legs' motion shifts the true COM by a few mm; the
whole-body IK may correct for it) and R = Rz(heading) Ry(pitch) Rx(roll). The body keeps the
walking heading (yaw = direction to the goal, 0 for a goal straight ahead); pitch and roll
follow the footholds and the body height keeps every stance foot in reach (``body_pose``),
both quintic splines (C2). With Euler rates (pitch', roll') and axes a_p = Rz e_y,
a_r = Rz Ry e_x: omega = pitch' a_p + roll' a_r, alpha = pitch'' a_p + roll'' a_r +
pitch' roll' (a_p x a_r), and the body's v, a follow from d/dt (R com_B) = omega x R com_B.

[choice] ``WalkPlan.attitude`` (2-D spline: pitch, roll) defaults to None = level body, so
plans made without it (older plan.json, the wire message) keep their meaning; plan.json
stores it under the key "attitude" (absent or null: level).

Final check (``check_reach``): every stance foot within ``REACH_CHECK_FRACTION`` of the leg
length (+ ``REACH_TOL``) of its hip-pitch joint, at the planned body pose, every
``REACH_CHECK_PERIOD``; PlanningError otherwise.
"""

from __future__ import annotations

import bisect
import json
import math
from dataclasses import dataclass, field, fields

import numpy as np

from ldog_control.fastmath import cross3, times
from ldog_control.task_space import TaskTarget
from ldog_planner.body_pose import BodyParams, plan_body
from ldog_planner.cog_planner import CogParams, CogPlan, plan_cog_line
from ldog_planner.footholds import FootholdParams, FootholdPlan, nominal_footholds, plan_footholds
from ldog_planner.kinematics import LegGeometry, leg_geometry, quaternion_zyx, rotation_zyx, rotation_zyx_rows
from ldog_planner.polygon_planner import plan_cog_polygon
from ldog_planner.splines import PiecewisePolynomial
from ldog_planner.swing import SwingParams, swing_trajectory
from msg_defs import contract
from msg_defs.errors import ConfigError, PlanningError, check_choice
from msg_defs.height_map import HeightMap

PLANNERS: tuple[str, ...] = ("line", "polygon")
JSON_SAMPLE_PERIOD = 0.01
"""COG samples in plan.json are at most this far apart (s)."""
REACH_CHECK_PERIOD = 0.05
"""Period (s) at which the finished plan's stance feet are checked for reach."""
REACH_CHECK_FRACTION = 1.0
"""Fraction of the leg length a stance foot may be from its hip in the finished plan."""
REACH_TOL = 0.006
"""Tolerance (m) of that check: the foothold search only estimates the body path."""
PLAN_JSON_VERSION = 1
_ZERO3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PlannerParams:
    """All planner parameters; ``from_params`` reads the flat ``ldog_planner`` ROS mapping."""

    footholds: FootholdParams = field(default_factory=FootholdParams)
    cog: CogParams = field(default_factory=CogParams)
    swing: SwingParams = field(default_factory=SwingParams)
    body: BodyParams = field(default_factory=BodyParams)

    def __post_init__(self) -> None:
        if self.body.min_body_height > self.cog.body_height:
            raise ConfigError(f"min_body_height={self.body.min_body_height} must not exceed "
                              f"body_height={self.cog.body_height}")

    @classmethod
    def from_params(cls, params: dict) -> PlannerParams:
        known = {f.name for c in (FootholdParams, CogParams, SwingParams, BodyParams) for f in fields(c)}
        unknown = sorted(set(params) - known)
        if unknown:
            raise ConfigError(f"unknown planner parameter(s) {unknown}; valid: {sorted(known)}")
        return cls(FootholdParams.from_params(params), CogParams.from_params(params),
                   SwingParams.from_params(params), BodyParams.from_params(params))

    def to_dict(self) -> dict:
        out: dict = {}
        for part in (self.footholds, self.cog, self.swing, self.body):
            out.update({f.name: getattr(part, f.name) for f in fields(part)})
        return out


@dataclass(frozen=True)
class Footstep:
    """One swing of ``leg``: lift off at ``t_liftoff`` from ``start``, touch down on ``target``."""

    leg: str
    t_liftoff: float
    t_touchdown: float
    start: np.ndarray
    target: np.ndarray
    swing: PiecewisePolynomial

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


def plan_cog(fplan: FootholdPlan, params: CogParams, geometry: LegGeometry, planner: str = "line") -> CogPlan:
    """Dispatch to the line-based planner or the polygon baseline."""
    check_choice("planner", planner, PLANNERS)
    return (plan_cog_line if planner == "line" else plan_cog_polygon)(fplan, params, geometry)


def start_feet(height_map: HeightMap, start, geometry: LegGeometry) -> np.ndarray:
    """Start footholds: a (4, 3) array as given, or a pose (x, y, yaw) standing nominally."""
    arr = np.asarray(start, dtype=float)
    if arr.shape == (4, 3):
        return arr
    if arr.shape == (3,):
        return nominal_footholds(height_map, geometry, arr[0], arr[1], arr[2])
    raise ConfigError(f"start must be footholds (4, 3) or a pose (x, y, yaw); got shape {arr.shape}")


def make_plan(height_map: HeightMap, start, goal: tuple[float, float], params: PlannerParams | dict | None = None,
              planner: str = "line", geometry: LegGeometry | None = None) -> WalkPlan:
    """Plan a crawl from ``start`` (footholds (4, 3) or pose (x, y, yaw)) to ``goal`` (x, y)."""
    check_choice("planner", planner, PLANNERS)
    goal_xy = np.asarray(goal, dtype=float)
    if goal_xy.shape != (2,) or not np.all(np.isfinite(goal_xy)):
        raise PlanningError(f"goal must be two finite coordinates (x, y) in m, got {goal!r}")
    if not np.all(np.isfinite(np.asarray(start, dtype=float))):
        raise PlanningError(f"start must be finite (footholds (4, 3) or a pose (x, y, yaw)), got {start!r}")
    if params is None:
        params = PlannerParams()
    elif isinstance(params, dict):
        params = PlannerParams.from_params(params)
    geometry = geometry or leg_geometry()
    feet0 = start_feet(height_map, start, geometry)
    fplan = plan_footholds(height_map, feet0, goal, geometry, params.footholds, body=params.body,
                           margin=params.cog.margin)
    cplan = plan_cog(fplan, params.cog, geometry, planner)
    states = fplan.states()
    steps = []
    for k, leg in enumerate(fplan.legs):
        t0, t1 = (float(x) for x in cplan.swing_times[k])
        traj = swing_trajectory(height_map, states[k, leg], fplan.targets[k], t0, t1, params.swing,
                                geometry.foot_radius)
        steps.append(Footstep(contract.LEGS[leg], t0, t1, states[k, leg], fplan.targets[k], traj))
    body = plan_body(cplan.cog, states, fplan.legs, cplan.swing_times, fplan.heading, params.body,
                     params.cog.body_height, geometry, params.footholds.reach_min_fraction)
    plan = WalkPlan(planner, contract.LEGS, fplan.initial, steps, body.cog, cplan.dco, cplan.si, cplan.so,
                    params.to_dict(), body.cog.end, fplan.heading, geometry.com_B, body.attitude)
    check_reach(plan, geometry)
    return plan


def check_reach(plan: WalkPlan, geometry: LegGeometry, fraction: float = REACH_CHECK_FRACTION) -> None:
    """PlanningError if a stance foot leaves its hip's reach (at the planned body pose) along the plan."""
    ts = np.arange(0.0, plan.duration, REACH_CHECK_PERIOD)
    body, R = plan.body_at(ts)
    hips = body[:, None, :] + np.einsum("nij,kj->nki", R, geometry.hip_B)
    feet, stance = plan.contacts_at(ts)
    viol = geometry.reach_violation(feet, hips, 0.0, fraction) * stance
    bad = np.flatnonzero(np.any(viol > REACH_TOL, axis=1))
    if bad.size:
        n = int(bad[0])
        i = int(np.argmax(viol[n]))
        raise PlanningError(f"at t={ts[n]:.2f} s the {contract.LEGS[i]} foot is {viol[n, i]:.3f} m beyond reach "
                            f"of its hip (body at {body[n, :2].round(3).tolist()})")
