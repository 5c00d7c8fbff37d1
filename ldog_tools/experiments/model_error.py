"""An imprecise robot model for the controller while the simulator keeps the true robot.

Problem: the paper's inverse-dynamics controller (eqs. 3-7) is only as good as its model,
and the authors note theirs was poor (Sec. V.B); the claim to test is that the ID
controller degrades gracefully. This module builds the perturbed pinocchio model handed to
``ldog_tools.bringup.batch.run_walk(controller_robot=...)``:

- every body's mass and rotational inertia (trunk and all leg links) scaled by
  ``1 + scale_error`` (e.g. -0.3 ... +0.3), centres of mass kept;
- the trunk's centre of mass shifted by ``com_offset_B`` (m, body frame).

The total mass therefore scales exactly by ``1 + scale_error`` and the whole-body COM
moves by ``m_trunk (1 + e) com_offset / m_total (1 + e)`` = ``m_trunk com_offset / m_total``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ldog_common.robot_model import RobotModel, make_robot_model
from msg_defs.errors import ConfigError, check_range

MAX_SCALE_ERROR = 0.9
"""|scale_error| must stay below this: a body with no mass has no dynamics."""
MAX_COM_OFFSET = 0.1
"""Largest trunk COM offset per axis (m); the trunk is 0.2 m long."""
TRUNK_JOINT = 1
"""Index of the free-flyer joint in pinocchio's model; its inertia is the trunk's."""


def perturbed_robot(robot: RobotModel, scale_error: float = 0.0,
                    com_offset_B: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)) -> RobotModel:
    """A copy of ``robot`` with masses and inertias scaled by ``1 + scale_error`` and the trunk COM moved."""
    check_range("scale_error", scale_error, -MAX_SCALE_ERROR, MAX_SCALE_ERROR)
    offset = np.asarray(com_offset_B, dtype=float)
    if offset.shape != (3,):
        raise ConfigError(f"com_offset_B={com_offset_B!r} must be 3 numbers (m)")
    for axis, value in zip("xyz", offset, strict=True):
        check_range(f"com_offset_B.{axis}", float(value), -MAX_COM_OFFSET, MAX_COM_OFFSET)
    model = robot.model.copy()
    factor = 1.0 + scale_error
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        lever = np.array(inertia.lever) + (offset if j == TRUNK_JOINT else 0.0)
        rotational = np.array(inertia.inertia) * factor  # about the COM
        model.inertias[j] = pin.Inertia(inertia.mass * factor, lever, rotational)
    return make_robot_model(model)
