"""WalkPlan (core) <-> ldog_msgs/WalkPlan (wire): exact, the splines travel as coefficients."""

from __future__ import annotations

import itertools
import json

import numpy as np
from ldog_msgs.msg import Footstep as FootstepMsg
from ldog_msgs.msg import PolynomialSegment
from ldog_msgs.msg import WalkPlan as WalkPlanMsg

from ldog_common.splines import PiecewisePolynomial
from ldog_common.walk_plan import Footstep, WalkPlan
from msg_defs import convert
from msg_defs.errors import ConfigError, MessageError


def polynomial_to_msgs(poly: PiecewisePolynomial) -> list[PolynomialSegment]:
    return [PolynomialSegment(t_start=s["t_start"], duration=s["duration"], dimension=s["dimension"],
                              coefficients=s["coefficients"]) for s in poly.to_segments()]


def polynomial_from_msgs(segments) -> PiecewisePolynomial:
    return PiecewisePolynomial.from_segments([
        {"t_start": s.t_start, "duration": s.duration, "dimension": s.dimension,
         "coefficients": list(s.coefficients)} for s in segments])


def plan_to_msg(plan: WalkPlan, start_time: float, plan_id: int) -> WalkPlanMsg:
    """The wire form of ``plan``, whose time 0 is the sim time ``start_time``."""
    msg = WalkPlanMsg()
    msg.header.stamp = convert.stamp(start_time)
    msg.header.frame_id = "world"
    msg.plan_id = int(plan_id)
    msg.planner = plan.planner
    msg.foot_names = list(plan.feet)
    msg.initial_footholds = [convert.point(p) for p in plan.initial_footholds]
    for s in plan.steps:
        fs = FootstepMsg(leg=s.leg, t_liftoff=s.t_liftoff, t_touchdown=s.t_touchdown)
        fs.start, fs.target = convert.point(s.start), convert.point(s.target)
        fs.swing = polynomial_to_msgs(s.swing)
        msg.steps.append(fs)
    msg.cog = polynomial_to_msgs(plan.cog)
    msg.dco = [convert.point(p) for p in plan.dco]
    msg.si = [convert.point(p) for p in plan.si]
    msg.so = [convert.point(p) for p in plan.so]
    msg.duration = float(plan.duration)
    msg.heading = float(plan.heading)
    msg.com_offset_body = convert.vec3(plan.com_offset_B)
    msg.attitude = [] if plan.attitude is None else polynomial_to_msgs(plan.attitude)
    msg.params_json = json.dumps(plan.params)
    return msg


def plan_from_msg(msg: WalkPlanMsg) -> tuple[WalkPlan, float]:
    """The core plan and the sim time of its t = 0; MessageError if malformed."""
    try:
        steps = [Footstep(s.leg, s.t_liftoff, s.t_touchdown, convert.xyz(s.start), convert.xyz(s.target),
                          polynomial_from_msgs(s.swing)) for s in msg.steps]
        plan = WalkPlan(msg.planner, tuple(msg.foot_names), np.array([convert.xyz(p) for p in msg.initial_footholds]),
                        steps, polynomial_from_msgs(msg.cog),
                        np.array([convert.xyz(p) for p in msg.dco]).reshape(-1, 3),
                        np.array([convert.xyz(p) for p in msg.si]).reshape(-1, 3),
                        np.array([convert.xyz(p) for p in msg.so]).reshape(-1, 3),
                        json.loads(msg.params_json or "{}"), msg.duration, msg.heading,
                        convert.xyz(msg.com_offset_body),
                        polynomial_from_msgs(msg.attitude) if len(msg.attitude) else None)
    except (ConfigError, ValueError, json.JSONDecodeError) as exc:
        raise MessageError(f"walk plan {msg.plan_id} is malformed: {exc}") from exc
    if not (np.isfinite(plan.duration) and plan.duration >= 0.0):
        raise MessageError(f"walk plan {msg.plan_id} has duration {plan.duration}; it must be finite and >= 0 s")
    times = [s.t_liftoff for s in plan.steps]
    if any(b < a for a, b in itertools.pairwise(times)):
        raise MessageError(f"walk plan {msg.plan_id} has steps going back in time: lift-off times {times}")
    return plan, convert.seconds(msg.header.stamp)
