"""A leg's extension in the tests, measured by pinocchio (not the planner's closed form under test)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from msg_defs import contract


def pinocchio_extensions(robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Foot centres (4, 3) in the world and hip-pitch joint to foot centre distances (4,) at ``q``."""
    model, data = robot.model, robot.data()
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    feet = np.array([data.oMf[f].translation for f in robot.foot_frames])
    hips = np.array([data.oMi[model.getJointId(f"{leg}_hip_pitch")].translation for leg in contract.LEGS])
    return feet, np.linalg.norm(feet - hips, axis=1)
