"""PyBullet <-> pinocchio state conversion, checked against both libraries' kinematics."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from ldog_common.robot_model import build_pin_model, make_robot_model
from ldog_sim.conversions import (
    BulletBaseState,
    bullet_to_pin,
    bullet_to_pin_with_rotation,
    pin_to_bullet,
    quat_to_matrix,
)
from msg_defs import contract
from msg_defs.resources import urdf_path

COM_OFFSET = "0.012 -0.006 0.004"


def _random_state(model, rng):
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    q[2] += 1.0
    v = rng.normal(0.0, 1.0, model.nv)
    return q, v


def test_quaternion_matrix_matches_pinocchio(rng):
    for _ in range(20):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        R = pin.Quaternion(quat[3], *quat[:3]).toRotationMatrix()  # pinocchio ctor takes w first
        np.testing.assert_allclose(quat_to_matrix(quat), R, atol=1e-12)


def test_round_trip_with_com_offset(robot, rng):
    r = np.array([0.01, -0.02, 0.005])
    for _ in range(50):
        q, v = _random_state(robot.model, rng)
        base, jq, jv = pin_to_bullet(q, v, r)
        q2, v2 = bullet_to_pin(base, jq, jv, r)
        np.testing.assert_allclose(q2, q, atol=1e-12)
        np.testing.assert_allclose(v2, v, atol=1e-12)
        _, _, R = bullet_to_pin_with_rotation(base, jq, jv, r)
        np.testing.assert_allclose(R, pin.Quaternion(q[6], *q[3:6]).toRotationMatrix(), atol=1e-12)


@pytest.fixture(scope="module")
def offset_urdf(tmp_path_factory):
    """The LittleDog URDF with the body's centre of mass moved off the link origin."""
    text = urdf_path().read_text()
    body = text.index('<link name="body">')
    start = text.index('<origin xyz="0 0 0"', body)
    text = text[:start] + f'<origin xyz="{COM_OFFSET}"' + text[start + len('<origin xyz="0 0 0"'):]
    path = tmp_path_factory.mktemp("urdf") / "offset.urdf"
    path.write_text(text)
    return path


@pytest.mark.parametrize("variant", ["nominal", "com_offset"])
def test_foot_velocities_agree_between_libraries(variant, offset_urdf, rng):
    """Set a random state through the conversion, then compare foot velocities (W)."""
    from ldog_sim.physics import LittleDogSim
    from ldog_sim.sim_config import SimConfig

    path = str(urdf_path() if variant == "nominal" else offset_urdf)
    robot = make_robot_model(build_pin_model(path))
    data = robot.data()
    with LittleDogSim(SimConfig(urdf=path), robot=robot) as sim:
        if variant == "com_offset":
            np.testing.assert_allclose(sim.r_B_com, [float(s) for s in COM_OFFSET.split()], atol=1e-9)
        for _ in range(20):
            q, v = _random_state(robot.model, rng)
            sim.set_state(q, v)
            q_back, v_back = sim.true_state()
            np.testing.assert_allclose(pin.difference(robot.model, q, q_back), 0.0, atol=1e-9)  # q ~ -q
            np.testing.assert_allclose(v_back, v, atol=1e-9)
            pin.forwardKinematics(robot.model, data, q, v)
            pin.updateFramePlacements(robot.model, data)
            for fid, link in zip(robot.foot_frames, sim.foot_links, strict=True):
                ls = pb.getLinkState(sim.body, link, computeLinkVelocity=1, computeForwardKinematics=1,
                                     physicsClientId=sim.client)
                v_pin = pin.getFrameVelocity(robot.model, data, fid, pin.LOCAL_WORLD_ALIGNED)
                np.testing.assert_allclose(v_pin.linear, ls[6], atol=1e-7)
                np.testing.assert_allclose(v_pin.angular, ls[7], atol=1e-7)


def test_base_state_fields_are_world_frame_at_com():
    q = np.zeros(contract.NQ)
    q[3:7] = [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]  # yaw 90 degrees
    v = np.zeros(contract.NV)
    v[0] = 1.0  # forward in the base frame = +y in the world
    base, _, _ = pin_to_bullet(q, v, np.zeros(3))
    assert isinstance(base, BulletBaseState)
    np.testing.assert_allclose(base.v_W_com, [0.0, 1.0, 0.0], atol=1e-12)
