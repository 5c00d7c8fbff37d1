"""The LittleDog pinocchio model: one ``Model`` per process, each user its own ``Data``.

Conventions (pinocchio free-flyer): ``q`` (19,) = base position in W, base quaternion
(x, y, z, w), 12 joint angles; ``v`` (18,) = base linear and angular velocity expressed
in B, then 12 joint rates. Joint and foot order is the contract's (``msg_defs.contract``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from msg_defs import contract
from msg_defs.errors import ModelError
from msg_defs.resources import config_path, load_yaml, urdf_path

GRAVITY = 9.81
"""Standard gravity (m/s^2): the sim's world and pinocchio's model (its default) both use it."""


@dataclass(frozen=True)
class RobotModel:
    """The model plus the indices every algorithm needs.

    ``foot_frames[i]`` is the pinocchio frame id of foot i (contract order);
    ``leg_v_slices[i]`` the slice of leg i's joints in ``v``; ``leg_q_slices`` in ``q``.
    """

    model: pin.Model
    foot_frames: tuple[int, ...]
    leg_q_slices: tuple[slice, ...]
    leg_v_slices: tuple[slice, ...]
    q_nominal: np.ndarray = field(repr=False)
    foot_radius: float
    total_mass: float

    def data(self) -> pin.Data:
        """A fresh workspace; every user keeps its own."""
        return self.model.createData()

    @property
    def effort_limit(self) -> np.ndarray:
        return np.asarray(self.model.effortLimit[6:], dtype=float)

    @property
    def lower_limit(self) -> np.ndarray:
        return np.asarray(self.model.lowerPositionLimit[7:], dtype=float)

    @property
    def upper_limit(self) -> np.ndarray:
        return np.asarray(self.model.upperPositionLimit[7:], dtype=float)


def build_pin_model(path: Path | str) -> pin.Model:
    """Build the free-flyer model from a URDF file; ModelError if that fails."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"URDF file {path} does not exist")
    try:
        model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"URDF file {path} could not be parsed: {exc}") from exc
    names = tuple(model.names[i] for i in range(2, model.njoints))
    if names != contract.JOINT_NAMES:
        raise ModelError(f"URDF {path} joints {names} differ from the contract {contract.JOINT_NAMES}")
    for foot in contract.FOOT_FRAMES:
        if not model.existFrame(foot):
            raise ModelError(f"URDF {path} has no frame {foot!r}; feet must be {contract.FOOT_FRAMES}")
    return model


def make_robot_model(model: pin.Model) -> RobotModel:
    """Wrap a pinocchio model (possibly a perturbed copy) with the contract indices."""
    robot = load_yaml(config_path("robot"))["robot"]
    q_nominal = pin.neutral(model)
    q_nominal[2] = float(robot["nominal_height"])
    q_nominal[7:] = np.asarray(robot["nominal_joints"], dtype=float)
    n = len(contract.JOINTS_PER_LEG)
    return RobotModel(
        model=model,
        foot_frames=tuple(model.getFrameId(f) for f in contract.FOOT_FRAMES),
        leg_q_slices=tuple(slice(7 + n * i, 7 + n * (i + 1)) for i in range(len(contract.LEGS))),
        leg_v_slices=tuple(slice(6 + n * i, 6 + n * (i + 1)) for i in range(len(contract.LEGS))),
        q_nominal=q_nominal,
        foot_radius=float(robot["foot_radius"]),
        total_mass=float(pin.computeTotalMass(model)),
    )


@functools.cache
def load_robot(path: str | None = None) -> RobotModel:
    """The process-wide robot model (built once per URDF path)."""
    return make_robot_model(build_pin_model(path or urdf_path()))


def foot_positions(robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Foot (sphere centre) positions in W, (4, 3), contract order.

    Updates the joint placements and the foot frames only (not every frame of ``data``).
    """
    model = robot.model
    pin.forwardKinematics(model, data, q)
    return np.array([pin.updateFramePlacement(model, data, f).translation for f in robot.foot_frames])


class FootJacobians:
    """The four feet's 3-row translational Jacobians stacked (12, 18), LOCAL_WORLD_ALIGNED.

    Row block i belongs to foot i (contract order); in its joint columns only leg i's are
    non-zero, so ``J[:, 6:]`` is block diagonal with the legs' 3×3 J_f. Computed with one
    ``computeJointJacobians`` and pinocchio's stacked constraint Jacobian of 3D point
    contacts at the foot frames (cheaper than four ``getFrameJacobian`` calls).
    """

    def __init__(self, robot: RobotModel, data: pin.Data) -> None:
        model = robot.model
        self._model, self._data = model, data
        self._cmodels = pin.StdVec_RigidConstraintModel()
        self._cdatas = pin.StdVec_RigidConstraintData()
        for fid in robot.foot_frames:
            frame = model.frames[fid]
            cm = pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, model, frame.parentJoint,
                                          frame.placement, pin.LOCAL_WORLD_ALIGNED)
            self._cmodels.append(cm)
            self._cdatas.append(cm.createData())
        self._pairs = tuple(zip(self._cmodels, self._cdatas, strict=True))

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """J at q (runs the kinematics on the shared Data)."""
        model, data = self._model, self._data
        pin.computeJointJacobians(model, data, q)
        for cm, cd in self._pairs:
            cm.calc(model, data, cd)  # foot placements, which the stacked Jacobian reads
        return pin.getConstraintsJacobian(model, data, self._cmodels, self._cdatas)
