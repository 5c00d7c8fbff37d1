"""Messages for a 3-D viewer (Foxglove, rviz): transforms, terrain and obstacle markers (no rclpy).

The numbers come from ``ldog_sim.scene``; this module only lays them out in ``tf2_msgs/TFMessage``
and ``visualization_msgs/MarkerArray``. Every marker is in ``contract.WORLD_FRAME``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from std_msgs.msg import ColorRGBA
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from msg_defs import contract, convert

TERRAIN_NAMESPACE = "terrain"
OBSTACLE_NAMESPACE = "unperceived_obstacle"
OBSTACLE_COLOR = (0.9, 0.15, 0.1, 0.8)
"""RGBA of the unperceived obstacle: red, a little transparent."""


def set_transform(msg: TransformStamped, pose: Sequence[float]) -> None:
    """Write a pose (7,): position, quaternion x, y, z, w, into ``msg.transform``."""
    t, r = msg.transform.translation, msg.transform.rotation
    t.x, t.y, t.z, r.x, r.y, r.z, r.w = (float(v) for v in pose)


def transform(stamp: Time, parent: str, child: str, pose: Sequence[float]) -> TransformStamped:
    msg = TransformStamped()
    msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp, parent, child
    set_transform(msg, pose)
    return msg


class TfBuilder:
    """The /tf message: ``world`` -> ``body``, then ``body`` -> each moving link.

    The message and its transforms are built once and refilled on every call (publishing
    serialises at once, so reusing them is safe): this runs at the viewer's rate in the sim loop.
    """

    def __init__(self, links: Sequence[str]) -> None:
        zero, identity = convert.stamp(0.0), (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
        self._base = transform(zero, contract.WORLD_FRAME, contract.BASE_LINK, identity)
        self._links = [transform(zero, contract.BASE_LINK, link, identity) for link in links]
        self.msg = TFMessage(transforms=[self._base, *self._links])

    def fill(self, stamp: Time, X_WB: Sequence[float], X_B_links: np.ndarray) -> TFMessage:
        """``X_WB`` (7,) the body's pose in W, ``X_B_links`` (n, 7) the links' poses in B."""
        self._base.header.stamp = stamp
        set_transform(self._base, X_WB)
        for msg, pose in zip(self._links, X_B_links.tolist(), strict=True):
            msg.header.stamp = stamp
            set_transform(msg, pose)
        return self.msg


def static_tf(stamp: Time, fixed_links) -> TFMessage:
    """/tf_static: each fixed link (``ldog_sim.scene.FixedLink``) in its parent link's frame."""
    return TFMessage(transforms=[transform(stamp, f.parent, f.child, f.X_parent_child) for f in fixed_links])


def _color(rgba: Sequence[float]) -> ColorRGBA:
    return ColorRGBA(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))


def _world_marker(stamp: Time, namespace: str, mid: int, kind: int) -> Marker:
    m = Marker()
    m.header.frame_id, m.header.stamp = contract.WORLD_FRAME, stamp
    m.ns, m.id, m.type, m.action = namespace, mid, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.frame_locked = True
    return m


def terrain_markers(stamp: Time, vertices: np.ndarray, colors: np.ndarray) -> MarkerArray:
    """The terrain surface as one triangle-list marker (``ldog_sim.scene.terrain_triangles``), coloured per vertex."""
    m = _world_marker(stamp, TERRAIN_NAMESPACE, 0, Marker.TRIANGLE_LIST)
    m.scale.x = m.scale.y = m.scale.z = 1.0
    m.color = _color((1.0, 1.0, 1.0, 1.0))
    m.points = [convert.point(p) for p in vertices.tolist()]
    m.colors = [_color(c) for c in colors.tolist()]
    return MarkerArray(markers=[m])


def obstacle_markers(stamp: Time, boxes) -> MarkerArray:
    """The unperceived obstacles (``ldog_common.terrain.Box``, ground truth) as cubes; with none, a DELETEALL
    of the namespace (so the latched topic always has a message and a viewer clears an old one)."""
    markers = []
    for mid, box in enumerate(boxes):
        m = _world_marker(stamp, OBSTACLE_NAMESPACE, mid, Marker.CUBE)
        m.pose.position = convert.point((box.x, box.y, (box.top + box.bottom) / 2))
        m.scale.x, m.scale.y, m.scale.z = float(box.sx), float(box.sy), float(box.top - box.bottom)
        m.color = _color(OBSTACLE_COLOR)
        markers.append(m)
    if not markers:
        clear = _world_marker(stamp, OBSTACLE_NAMESPACE, 0, Marker.CUBE)
        clear.action = Marker.DELETEALL
        markers.append(clear)
    return MarkerArray(markers=markers)
