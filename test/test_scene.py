"""The viewer's numbers and messages: link transforms, fixed frames and the terrain mesh.

References: pinocchio's ``framesForwardKinematics`` of the whole floating-base configuration,
the URDF read with an XML parser, and the height map's own bilinear lookup.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from tf_util import compose

from ldog_common.terrain import load_course, obstacle
from ldog_sim.scene import LinkFrames, terrain_triangles
from ldog_sim.sim_config import SimConfig
from msg_defs import contract, convert, viz
from msg_defs.errors import ConfigError
from msg_defs.height_map import HeightMap
from msg_defs.resources import urdf_path

SAMPLES = 25
TOLERANCE = 1e-9
"""m and rotation-matrix entries: the same kinematics by another route, only rounding differs."""
BASE_SPAN = 2.0
"""m, random base positions lie in a cube of this half-width."""


def _random_q(robot, rng) -> np.ndarray:
    q = pin.randomConfiguration(robot.model, np.r_[-BASE_SPAN * np.ones(3), robot.model.lowerPositionLimit[3:]],
                                np.r_[BASE_SPAN * np.ones(3), robot.model.upperPositionLimit[3:]])
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(robot.lower_limit, robot.upper_limit)
    return q


def _urdf_joints() -> list[tuple[str, str, str]]:
    """(type, parent link, child link) of every URDF joint."""
    root = ET.parse(urdf_path()).getroot()
    return [(j.get("type"), j.find("parent").get("link"), j.find("child").get("link")) for j in root.iter("joint")]


def test_the_frames_are_the_urdf_links(robot):
    frames = LinkFrames(robot)
    joints = _urdf_joints()
    assert sorted(frames.moving_links) == sorted(c for kind, _, c in joints if kind != "fixed")
    assert sorted((f.parent, f.child) for f in frames.fixed_links) == sorted((p, c) for kind, p, c in joints
                                                                            if kind == "fixed")
    assert {f.child for f in frames.fixed_links} >= set(contract.FOOT_FRAMES)


def test_tf_message_composes_to_pinocchio_frame_placements_at_random_q(robot, rng):
    frames = LinkFrames(robot)
    tf = viz.TfBuilder(frames.moving_links)
    static = viz.static_tf(convert.stamp(0.0), frames.fixed_links)
    data = robot.model.createData()
    for n in range(SAMPLES):
        q = _random_q(robot, rng)
        msg = tf.fill(convert.stamp(0.01 * n), q[:7], frames.body_to_links(q[7:]))
        pin.framesForwardKinematics(robot.model, data, q)
        base = msg.transforms[0]
        assert (base.header.frame_id, base.child_frame_id) == (contract.WORLD_FRAME, contract.BASE_LINK)
        assert all(t.header.frame_id == contract.BASE_LINK and t.header.stamp == base.header.stamp
                   for t in msg.transforms[1:])
        X_W = compose(contract.WORLD_FRAME, [*msg.transforms, *static.transforms])  # the feet via their links
        del X_W[contract.WORLD_FRAME]
        assert len(X_W) == 1 + len(frames.moving_links) + len(frames.fixed_links)
        for name, (p, R) in X_W.items():
            ref = data.oMf[robot.model.getFrameId(name)]
            np.testing.assert_allclose(p, ref.translation, atol=TOLERANCE, err_msg=name)
            np.testing.assert_allclose(R, ref.rotation, atol=TOLERANCE, err_msg=name)


def test_tf_period_must_be_a_whole_multiple_of_the_control_period():
    assert SimConfig(tf_period=0.05).tf_ticks == 5
    assert SimConfig(control_period=0.002).tf_ticks == 10
    with pytest.raises(ConfigError, match=r"tf_period=0.015 must be a whole multiple of control_period=0.01"):
        SimConfig(tf_period=0.015)
    with pytest.raises(ConfigError, match=r"tf_period=0.005"):
        SimConfig(tf_period=0.005)
    with pytest.raises(ConfigError, match=r"tf_period"):
        SimConfig.from_params({"tf_period": 0.0})


def _triangles(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(projected area (t,), normal z (t,)) of each triangle of a triangle list."""
    a, b, c = vertices[0::3], vertices[1::3], vertices[2::3]
    n = np.cross(b - a, c - a)
    return 0.5 * np.abs(n[:, 2]), n[:, 2]


@pytest.mark.parametrize("course", ["steps", "logs", "rocks", "round_rocks"])
def test_terrain_mesh_covers_the_map_at_its_heights(course):
    hm = load_course(course).height_map()
    v = terrain_triangles(hm)
    assert len(v) % 3 == 0 and len(v) > 0
    np.testing.assert_allclose(v[:, 2], hm.height(v[:, 0], v[:, 1]), atol=1e-12)
    area, normal_z = _triangles(v)
    assert np.all(normal_z > 0), "every triangle faces up"
    np.testing.assert_allclose(area.sum(), (hm.x_max - hm.x0) * (hm.y_max - hm.y0), rtol=1e-9)
    assert len(v) < 6 * (hm.shape[0] - 1) * (hm.shape[1] - 1)


def test_terrain_mesh_merges_flat_runs_and_leaves_holes_out():
    res = 0.1
    flat = HeightMap(0.0, 0.0, res, np.zeros((4, 5)))
    assert len(terrain_triangles(flat)) == 3 * 6, "one quad per strip along x"
    holed = np.zeros((4, 5))
    holed[1, 2] = np.nan
    v = terrain_triangles(HeightMap(0.0, 0.0, res, holed))
    area, _ = _triangles(v)
    np.testing.assert_allclose(area.sum(), (3 * 4 - 4) * res * res)  # the 4 quads at the hole are missing
    assert np.all(np.isfinite(v))


def test_obstacle_markers_are_the_boxes_and_clear_when_there_are_none():
    course = load_course("flat", (obstacle(0.45, 0.06, 0.02),))
    box = course.obstacle_boxes[0]
    (m,) = viz.obstacle_markers(convert.stamp(0.0), course.obstacle_boxes).markers
    assert (m.header.frame_id, m.ns, m.action) == (contract.WORLD_FRAME, viz.OBSTACLE_NAMESPACE, m.ADD)
    assert m.pose.position.z - m.scale.z / 2 == pytest.approx(box.bottom)
    assert m.pose.position.z + m.scale.z / 2 == pytest.approx(box.top)
    assert (m.pose.position.x, m.scale.x, m.scale.y) == pytest.approx((box.x, box.sx, box.sy))
    (clear,) = viz.obstacle_markers(convert.stamp(0.0), ()).markers
    assert clear.action == clear.DELETEALL and clear.ns == viz.OBSTACLE_NAMESPACE
