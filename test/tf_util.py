"""Composing TFMessage transforms in the tests, with the quaternion written out here (not the code under test's)."""

from __future__ import annotations

import numpy as np


def quat_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def pose(msg) -> tuple[np.ndarray, np.ndarray]:
    """(p, R) of a geometry_msgs/TransformStamped: the child frame in the parent frame."""
    t, r = msg.transform.translation, msg.transform.rotation
    return np.array([t.x, t.y, t.z]), quat_matrix(r.x, r.y, r.z, r.w)


def compose(root: str, transforms) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every frame reachable from ``root`` through ``transforms`` (parent -> child): {frame: (p, R) in root}."""
    by_parent: dict[str, list] = {}
    for t in transforms:
        by_parent.setdefault(t.header.frame_id, []).append(t)
    out = {root: (np.zeros(3), np.eye(3))}
    todo = [root]
    while todo:
        parent = todo.pop()
        p0, R0 = out[parent]
        for t in by_parent.get(parent, []):
            p, R = pose(t)
            out[t.child_frame_id] = (p0 + R0 @ p, R0 @ R)
            todo.append(t.child_frame_id)
    return out
