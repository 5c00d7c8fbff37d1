"""What a 3-D viewer needs of the simulated world, as numbers (no ROS): link poses and terrain geometry.

``LinkFrames`` gives the pose of every moving URDF link in the body frame B from the joint angles
(pinocchio forward kinematics with the base at the origin), and the fixed transforms of the URDF's
fixed joints (the feet), parent link to child link. A pose is ``(7,)``: position (m), then the unit
quaternion (x, y, z, w), the layout of pinocchio's ``SE3ToXYZQUAT`` and of a ROS Transform.

``terrain_triangles`` turns a height map into a triangle list of its surface for a triangle-list
marker; ``height_colors`` colours its vertices by height.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ldog_common.robot_model import RobotModel
from msg_defs import contract
from msg_defs.height_map import HeightMap

POSE_SIZE = 7
"""Position (3) and quaternion x, y, z, w (4)."""
VERTICES_PER_QUAD = 6
"""Two triangles of three vertices each."""
LOW_COLOR = np.array([0.35, 0.30, 0.25, 1.0])
"""RGBA of the lowest terrain (dark brown)."""
HIGH_COLOR = np.array([0.85, 0.80, 0.65, 1.0])
"""RGBA of the highest terrain (sand)."""


@dataclass(frozen=True)
class FixedLink:
    """A link on a fixed URDF joint: its pose ``X_parent_child`` (7,) in its parent link's frame."""

    parent: str
    child: str
    X_parent_child: np.ndarray


class LinkFrames:
    """Poses of the URDF links in B from joint angles (contract order), and the fixed links.

    Uses its own pinocchio ``Data``; not thread-safe (one per node).
    """

    def __init__(self, robot: RobotModel) -> None:
        model = robot.model
        self._model, self._data = model, model.createData()
        frames = model.frames
        self._base = model.getFrameId(contract.BASE_LINK)
        moving, fixed = [], []
        for fid, frame in enumerate(frames):
            if frame.type != pin.FrameType.BODY or fid == self._base:
                continue
            joint_frame = frames[frame.parentFrame]
            if joint_frame.type == pin.FrameType.JOINT:
                moving.append(fid)
            elif joint_frame.type == pin.FrameType.FIXED_JOINT:
                parent = frames[joint_frame.parentFrame]  # the BODY frame of the parent link
                X = parent.placement.actInv(frame.placement)  # both are placements in the same joint's frame
                fixed.append(FixedLink(parent.name, frame.name, pin.SE3ToXYZQUAT(X)))
        self._moving = tuple(moving)
        self.moving_links: tuple[str, ...] = tuple(frames[f].name for f in moving)
        """Names of the links moved by a joint (every BODY frame on a revolute joint), in model order."""
        self.fixed_links: tuple[FixedLink, ...] = tuple(fixed)
        self._q = pin.neutral(model)

    def body_to_links(self, joint_q: np.ndarray) -> np.ndarray:
        """``X_B_link`` of each of ``moving_links`` at joint angles ``joint_q`` (12,): (n, 7)."""
        q = self._q
        q[7:] = joint_q
        model, data = self._model, self._data
        pin.forwardKinematics(model, data, q)
        X_WB_inv = pin.updateFramePlacement(model, data, self._base).inverse()
        out = np.empty((len(self._moving), POSE_SIZE))
        for k, fid in enumerate(self._moving):
            out[k] = pin.SE3ToXYZQUAT(X_WB_inv * pin.updateFramePlacement(model, data, fid))
        return out


def terrain_triangles(height_map: HeightMap) -> np.ndarray:
    """The surface of ``height_map`` as a triangle list (3 consecutive vertices per triangle), (k, 3) in W.

    Between two neighbouring grid columns x_i, x_i+1 the surface is a strip of quads along y; a run of
    quads whose corner heights stay the same along y (flat ground, steps, logs, ramps across the path)
    becomes one quad, so a course of boxes and logs takes a few thousand vertices instead of the full
    grid's. Quads with an unknown (NaN) corner are left out. Triangles wind counter-clockwise seen from
    above (normals up).
    """
    H = height_map.heights
    nx, ny = height_map.shape
    res = height_map.resolution
    xs = height_map.x0 + res * np.arange(nx)
    ys = height_map.y0 + res * np.arange(ny)
    quads: list[tuple[int, int, int]] = []  # (strip i, first y index j, last y index k)
    for i in range(nx - 1):
        h0, h1 = H[i], H[i + 1]
        known = np.isfinite(h0[:-1]) & np.isfinite(h0[1:]) & np.isfinite(h1[:-1]) & np.isfinite(h1[1:])
        extruded = (h0[:-1] == h0[1:]) & (h1[:-1] == h1[1:])  # the quad's heights do not change along y
        j = 0
        while j < ny - 1:
            if not known[j]:
                j += 1
                continue
            k = j + 1
            if extruded[j]:
                while k < ny - 1 and known[k] and extruded[k] and h0[k] == h0[j] and h1[k] == h1[j]:
                    k += 1
            quads.append((i, j, k))
            j = k
    if not quads:
        return np.empty((0, 3))
    q = np.array(quads)
    i, j, k = q[:, 0], q[:, 1], q[:, 2]
    a = np.stack([xs[i], ys[j], H[i, j]], axis=1)
    b = np.stack([xs[i + 1], ys[j], H[i + 1, j]], axis=1)
    c = np.stack([xs[i + 1], ys[k], H[i + 1, k]], axis=1)
    d = np.stack([xs[i], ys[k], H[i, k]], axis=1)
    return np.stack([a, b, c, a, c, d], axis=1).reshape(-1, 3)


def height_colors(z: np.ndarray) -> np.ndarray:
    """RGBA (k, 4) for heights ``z`` (k,): ``LOW_COLOR`` at the lowest, ``HIGH_COLOR`` at the highest."""
    z = np.asarray(z, dtype=float)
    if z.size == 0:
        return np.empty((0, 4))
    span = float(z.max() - z.min())
    t = (z - z.min()) / span if span > 0 else np.zeros_like(z)
    return LOW_COLOR + t[:, None] * (HIGH_COLOR - LOW_COLOR)
