"""A WalkPlan as ``visualization_msgs/MarkerArray`` for rviz or Foxglove (latched)."""

from __future__ import annotations

import numpy as np
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ldog_common.walk_plan import WalkPlan
from msg_defs import contract, convert

NAMESPACE = "ldog_plan"
COG_SAMPLE_PERIOD = 0.02
FOOTHOLD_DIAMETER = 0.015
POINT_DIAMETER = 0.012
LINE_WIDTH = 0.003
COLORS = {
    "foothold": (0.1, 0.4, 0.9, 1.0), "diagonal": (0.5, 0.5, 0.5, 0.8), "cog": (0.9, 0.5, 0.0, 1.0),
    "dco": (0.8, 0.0, 0.8, 1.0), "si": (0.0, 0.7, 0.2, 1.0), "so": (0.8, 0.1, 0.1, 1.0),
}


def _marker(mid: int, kind: int, color: str, scale: float, points, stamp) -> Marker:
    m = Marker()
    m.header.frame_id = contract.WORLD_FRAME
    m.header.stamp = stamp
    m.ns, m.id, m.type, m.action = NAMESPACE, mid, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = scale
    m.color = ColorRGBA(r=COLORS[color][0], g=COLORS[color][1], b=COLORS[color][2], a=COLORS[color][3])
    m.points = [convert.point(p) for p in points]
    return m


def diagonal_segments(plan: WalkPlan) -> list[np.ndarray]:
    """At each lift-off, the two support diagonals of the feet then on the ground (paper Fig. 2)."""
    out = []
    for step in plan.steps:
        feet = plan.footholds_at(step.t_liftoff + 1e-6)
        lf, lh, rf, rh = (feet[contract.LEGS.index(leg)] for leg in ("lf", "lh", "rf", "rh"))
        out += [lf, rh, rf, lh]
    return out


def plan_markers(plan: WalkPlan, start_time: float) -> MarkerArray:
    stamp = convert.stamp(start_time)
    ts = np.arange(0.0, plan.duration + COG_SAMPLE_PERIOD, COG_SAMPLE_PERIOD)
    footholds = [plan.initial_footholds[i] for i in range(4)] + [s.target for s in plan.steps]
    arr = MarkerArray()
    arr.markers = [
        _marker(0, Marker.SPHERE_LIST, "foothold", FOOTHOLD_DIAMETER, footholds, stamp),
        _marker(1, Marker.LINE_LIST, "diagonal", LINE_WIDTH, diagonal_segments(plan), stamp),
        _marker(2, Marker.LINE_STRIP, "cog", LINE_WIDTH, plan.cog.evaluate(ts), stamp),
        _marker(3, Marker.SPHERE_LIST, "dco", POINT_DIAMETER, plan.dco, stamp),
        _marker(4, Marker.SPHERE_LIST, "si", POINT_DIAMETER, plan.si, stamp),
        _marker(5, Marker.SPHERE_LIST, "so", POINT_DIAMETER, plan.so, stamp),
    ]
    return arr
