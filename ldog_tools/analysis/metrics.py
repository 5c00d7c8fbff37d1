"""Walk metrics from recorded arrays (no ROS): what the summary and Table I report.

- distance walked: forward displacement of the true base position (course x axis);
- foothold tracking error at touch-down (paper Sec. V, Table I): for every planned step,
  the distance between the foot centre measured at the planned touch-down time and the
  planned foothold, 3-D and horizontal;
- landing error and touch-down delay ([choice], beside it): where and when the foot is first
  loaded (|F| above the contact threshold) within ``LANDING_WINDOW`` of its planned touch-down,
  against the planned foothold and time. The error at the planned time mixes where a foot
  lands with when: a foot still coming down is counted where it hangs;
- static stability margin: during each planned single-leg swing, the signed distance of
  the actual COG's ground projection to the nearest edge of the triangle of the three
  planned stance footholds (positive inside); the minimum over the walk.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ldog_common.geometry import signed_distances_to_triangles
from ldog_common.robot_model import RobotModel, foot_positions
from ldog_common.walk_plan import WalkPlan

TOUCHDOWN_SETTLE = 0.0
"""Foot positions are taken this long (s) after the planned touch-down."""
LANDING_WINDOW = (-0.1, 0.3)
"""Plan-time window (s) around a step's planned touch-down in which its first loaded sample counts as
its landing: from the last third of a 0.35 s swing to about a swing's length after."""


def _until_clock_end(t_plan: np.ndarray) -> np.ndarray:
    """``t_plan`` up to the plan clock's latest time (a controller in its safe stop reports 0 after it)."""
    t_plan = np.asarray(t_plan, dtype=float)
    if t_plan.size and np.any(np.isfinite(t_plan)):
        t_plan = t_plan[:int(np.nanargmax(t_plan)) + 1]
    return t_plan


@dataclass(frozen=True)
class FootholdErrors:
    legs: tuple[str, ...]
    error_3d: np.ndarray
    error_xy: np.ndarray

    @property
    def mean_mm(self) -> float:
        return float(1000 * self.error_3d.mean()) if self.error_3d.size else float("nan")

    @property
    def max_mm(self) -> float:
        return float(1000 * self.error_3d.max()) if self.error_3d.size else float("nan")


def foothold_errors(plan: WalkPlan, t_plan: np.ndarray, feet_W: np.ndarray) -> FootholdErrors:
    """Foothold error of every step whose touch-down lies within the recorded times.

    ``t_plan`` (n,) plan times of the samples, ``feet_W`` (n, 4, 3) measured foot centres. Samples
    after the plan clock's latest time are left out (a controller in its safe stop reports 0).
    """
    from msg_defs import contract

    t_plan = _until_clock_end(t_plan)
    legs, e3, exy = [], [], []
    for step in plan.steps:
        t = step.t_touchdown + TOUCHDOWN_SETTLE
        if t_plan.size == 0 or t > t_plan[-1] or t < t_plan[0]:
            continue
        k = int(np.searchsorted(t_plan, t))
        k = min(k, t_plan.size - 1)
        d = feet_W[k, contract.LEGS.index(step.leg)] - step.target
        legs.append(step.leg)
        e3.append(float(np.linalg.norm(d)))
        exy.append(float(np.linalg.norm(d[:2])))
    return FootholdErrors(tuple(legs), np.array(e3), np.array(exy))


@dataclass(frozen=True)
class LandingErrors:
    """Per landed step: leg, 3-D distance (m) of the first loaded foot centre to its planned foothold,
    and the delay (s) of that sample after the planned touch-down; ``missed`` steps never loaded."""

    legs: tuple[str, ...]
    error_3d: np.ndarray
    delay: np.ndarray
    missed: int


def landing_errors(plan: WalkPlan, t_plan: np.ndarray, feet_W: np.ndarray, forces_W: np.ndarray,
                   threshold: float) -> LandingErrors:
    """Where and when each step's foot is first loaded (|F| > ``threshold`` N) within ``LANDING_WINDOW``
    of its planned touch-down; ``forces_W`` (n, 4, 3) the ground's forces on the feet. Samples after the
    plan clock's latest time are left out, and steps whose window is not wholly recorded."""
    from msg_defs import contract

    t_plan = _until_clock_end(t_plan)
    loaded = np.linalg.norm(np.asarray(forces_W, dtype=float)[:t_plan.size], axis=-1) > threshold
    legs, e3, delay, missed = [], [], [], 0
    for step in plan.steps:
        t0, t1 = step.t_touchdown + LANDING_WINDOW[0], step.t_touchdown + LANDING_WINDOW[1]
        if t_plan.size == 0 or t0 < t_plan[0] or t1 > t_plan[-1]:
            continue
        i = contract.LEGS.index(step.leg)
        k0, k1 = int(np.searchsorted(t_plan, t0)), int(np.searchsorted(t_plan, t1, side="right"))
        hits = np.flatnonzero(loaded[k0:k1, i])
        if not hits.size:
            missed += 1
            continue
        k = k0 + int(hits[0])
        legs.append(step.leg)
        e3.append(float(np.linalg.norm(feet_W[k, i] - step.target)))
        delay.append(float(t_plan[k] - step.t_touchdown))
    return LandingErrors(tuple(legs), np.array(e3), np.array(delay), missed)


def stability_margins(plan: WalkPlan, t_plan: np.ndarray, cog_W: np.ndarray) -> np.ndarray:
    """Signed margin of the actual COG at each sample that lies in a planned single-leg swing (NaN elsewhere)."""
    t_plan = np.asarray(t_plan, dtype=float)
    out = np.full(t_plan.shape, np.nan)
    during = (t_plan >= 0.0) & (t_plan <= plan.duration)
    footholds, stance = plan.contacts_at(t_plan[during])
    three = stance.sum(axis=1) == 3
    if not three.any():
        return out
    tri = footholds[three][stance[three]].reshape(-1, 3, 3)[:, :, :2]  # stance feet in contract order
    rows = np.flatnonzero(during)[three]
    out[rows] = signed_distances_to_triangles(cog_W[rows, :2], tri)
    return out


def kinematics(robot: RobotModel, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Foot positions (n, 4, 3) and COM (n, 3) of a sequence of configurations."""
    data = robot.data()
    feet = np.empty((len(qs), 4, 3))
    com = np.empty((len(qs), 3))
    for k, q in enumerate(qs):
        feet[k] = foot_positions(robot, data, q)
        com[k] = pin.centerOfMass(robot.model, data, q)
    return feet, com


def plan_tracking_numbers(plan: WalkPlan, t_plan: np.ndarray, feet_W: np.ndarray, cog_W: np.ndarray,
                          forces_W: np.ndarray | None = None, threshold: float | None = None) -> dict:
    """The summary's plan-tracking figures: foothold errors at touch-down, the minimum margin and,
    given the feet's forces and the contact threshold, the landing errors and touch-down delays."""
    errs = foothold_errors(plan, t_plan, feet_W)
    margins = stability_margins(plan, t_plan, cog_W)
    landing = {}
    if forces_W is not None and threshold is not None:
        land = landing_errors(plan, t_plan, feet_W, forces_W, threshold)
        some = land.error_3d.size > 0
        landing = {"landing_error_mm_mean": float(1000 * land.error_3d.mean()) if some else float("nan"),
                   "touchdown_delay_ms_mean": float(1000 * land.delay.mean()) if some else float("nan"),
                   "steps_landed": int(land.error_3d.size), "steps_not_landed": land.missed}
    return landing | {
        "steps_planned": len(plan.steps), "steps_evaluated": int(errs.error_3d.size),
        "foothold_error_mm_mean": errs.mean_mm, "foothold_error_mm_max": errs.max_mm,
        "foothold_error_xy_mm_mean": float(1000 * errs.error_xy.mean()) if errs.error_xy.size else float("nan"),
        "min_stability_margin_mm": float(1000 * np.nanmin(margins)) if np.any(np.isfinite(margins))
        else float("nan"),
    }


def feedforward_share(tau_feedforward: np.ndarray, tau_feedback: np.ndarray) -> float:
    """Share of the motor command that is feed-forward: Σ|u_ff| / (Σ|u_ff| + Σ|u_fb|) (paper Fig. 5)."""
    ff = float(np.abs(tau_feedforward).sum())
    fb = float(np.abs(tau_feedback).sum())
    return ff / (ff + fb) if ff + fb > 0 else float("nan")
