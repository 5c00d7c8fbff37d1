"""The URDF, the pinocchio model and PyBullet agree with each other and the contract."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from ldog_common.robot_model import build_pin_model
from msg_defs import contract
from msg_defs.errors import ModelError
from msg_defs.resources import urdf_path

MASS = 2.746404  # sum of the link masses in littledog_model.md


def _generator():
    path = Path(urdf_path()).parent / "make_littledog_urdf.py"
    spec = importlib.util.spec_from_file_location("make_littledog_urdf", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_urdf_is_the_generator_output():
    assert urdf_path().read_text() == _generator().make_urdf()


def test_contract_order_is_the_model_order(robot):
    names = tuple(robot.model.names[i] for i in range(2, robot.model.njoints))
    assert names == contract.JOINT_NAMES
    assert contract.LEGS == tuple(sorted(contract.LEGS))  # pinocchio orders sibling legs by name
    assert [robot.model.frames[f].name for f in robot.foot_frames] == list(contract.FOOT_FRAMES)
    assert robot.model.nq == contract.NQ and robot.model.nv == contract.NV


def test_total_mass_in_pinocchio_and_pybullet(robot):
    assert pin.computeTotalMass(robot.model) == pytest.approx(MASS, abs=1e-5)
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(urdf_path()), flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        links = range(-1, pb.getNumJoints(body, physicsClientId=client))
        total = sum(pb.getDynamicsInfo(body, i, physicsClientId=client)[0] for i in links)
    finally:
        pb.disconnect(physicsClientId=client)
    assert total == pytest.approx(MASS, abs=1e-5)


def test_foot_positions_agree_between_pinocchio_and_pybullet(robot, rng):
    from ldog_sim.physics import LittleDogSim

    data = robot.data()
    with LittleDogSim() as sim:
        for _ in range(20):
            q = pin.randomConfiguration(robot.model, -np.ones(19), np.ones(19))
            q[:3] = rng.uniform(-0.5, 0.5, 3) + [0, 0, 1.0]
            sim.set_state(q, np.zeros(contract.NV))
            pin.framesForwardKinematics(robot.model, data, q)
            for fid, link in zip(robot.foot_frames, sim.foot_links, strict=True):
                p_pb = np.asarray(pb.getLinkState(sim.body, link, computeForwardKinematics=1,
                                                  physicsClientId=sim.client)[4])
                np.testing.assert_allclose(data.oMf[fid].translation, p_pb, atol=1e-6)


def test_nominal_posture_puts_feet_under_the_hips(robot):
    data = robot.data()
    pin.framesForwardKinematics(robot.model, data, robot.q_nominal)
    for leg, fid in zip(contract.LEGS, robot.foot_frames, strict=True):
        hip = data.oMi[robot.model.getJointId(f"{leg}_hip_pitch")].translation
        foot = data.oMf[fid].translation
        np.testing.assert_allclose(foot[:2], hip[:2], atol=1e-3)
        assert foot[2] - robot.foot_radius == pytest.approx(0.0, abs=1e-3)  # body at nominal height
    q = robot.q_nominal[7:]
    assert np.all(q >= robot.lower_limit) and np.all(q <= robot.upper_limit)


def test_missing_and_malformed_urdf_give_model_errors(tmp_path):
    with pytest.raises(ModelError, match="does not exist"):
        build_pin_model(tmp_path / "nope.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ModelError):
        build_pin_model(bad)
