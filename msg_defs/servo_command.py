"""The joint command the host controller sends to the robot's on-board servo (paper Sec. III.A).

Problem. The paper's host computes, at 100 Hz, joint angle references, gains and feed-forward
torques; the robot's low-level controller servos every actuator at a higher rate with

    u = u_ff − K_P (q − q_ref(t)) − K_D (q̇ − q̇_ref)                       (eq. 6)
      + K_F J_f(q)ᵀ (F_m − F̂)   per leg                                    (eq. 9)

evaluated at the joint state and foot forces measured at that instant. ``ServoCommand``
holds one such command (arrays in ``msg_defs.contract`` joint and foot order, SI units):
``tau_ff`` u_ff (u_ID of eq. 4 where the law has ID, else 0), ``q_ref``/``v_ref`` the desired
joint angles and rates at the command's time ``t``, ``kp``/``kd`` per joint, ``f_hat`` the
predicted ground-on-foot forces F̂ of eq. (7) in W (4 × 3, zero rows for swing feet) and
``kf`` K_F per foot. A command whose ``kp``, ``kd`` and ``kf`` are all zero is a pure torque
command: the servo applies ``tau_ff`` as it is (``ServoCommand.torque``).

Pure data (no rclpy, no simulator): the controller core makes it, ``msg_defs.convert`` puts it
on the wire (``ldog_msgs/TorqueCommand``) and the simulator's servo (``ldog_sim.servo``) turns it
into joint torques.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from msg_defs import contract
from msg_defs.errors import MessageError

NUM_FEET = len(contract.FOOT_FRAMES)
FOOT_DIM = 3
SERVO_SETTINGS: tuple[str, ...] = ("host", "onboard")
"""``host``: the controller sends the whole joint torque every control tick (pure torque
commands); ``onboard``: it sends references, gains and feed-forward, the sim's servo closes the
PD and force loops at its own rate (the paper's architecture, the default)."""

_ZERO_JOINTS = np.zeros(contract.NUM_JOINTS)
_ZERO_JOINTS.setflags(write=False)
_ZERO_FORCES = np.zeros((NUM_FEET, FOOT_DIM))
_ZERO_FORCES.setflags(write=False)
_ZERO_FEET = np.zeros(NUM_FEET)
_ZERO_FEET.setflags(write=False)


@dataclass(frozen=True)
class ServoCommand:
    """One host command for the on-board servo; see the module docstring."""

    t: float
    tau_ff: np.ndarray
    q_ref: np.ndarray = field(default_factory=lambda: _ZERO_JOINTS)
    v_ref: np.ndarray = field(default_factory=lambda: _ZERO_JOINTS)
    kp: np.ndarray = field(default_factory=lambda: _ZERO_JOINTS)
    kd: np.ndarray = field(default_factory=lambda: _ZERO_JOINTS)
    f_hat: np.ndarray = field(default_factory=lambda: _ZERO_FORCES)
    kf: np.ndarray = field(default_factory=lambda: _ZERO_FEET)

    @staticmethod
    def torque(t: float, tau: np.ndarray) -> ServoCommand:
        """A pure torque command (kp = kd = K_F = 0): the servo applies ``tau`` as it is."""
        return ServoCommand(float(t), np.asarray(tau, dtype=float))

    @property
    def pure_torque(self) -> bool:
        """True when the servo adds nothing to ``tau_ff`` (no PD, no force term)."""
        return not (self.kp.any() or self.kd.any() or self.kf.any())

    @property
    def uses_force(self) -> bool:
        return bool(self.kf.any())

    def validate(self) -> ServoCommand:
        """This command if its arrays have the contract's shapes, are finite and its gains >= 0;
        ``MessageError`` naming the field and the values otherwise."""
        if not np.isfinite(self.t):
            raise MessageError(f"servo command time t={self.t!r} must be finite")
        arrays = {name: np.asarray(getattr(self, name)) for name in _SHAPES}
        for name, shape in _SHAPES.items():
            if arrays[name].shape != shape:
                raise MessageError(f"servo command {name} has shape {arrays[name].shape}, expected {shape}")
        # one check for all arrays (called every host tick); the loops below name the bad field
        if not np.isfinite(np.concatenate([arr.ravel() for arr in arrays.values()])).all():
            for name, arr in arrays.items():
                if not np.all(np.isfinite(arr)):
                    bad = np.flatnonzero(~np.isfinite(arr.ravel()))
                    raise MessageError(f"servo command {name} holds NaN/inf at indices {bad.tolist()}")
        if min(arrays[name].min() for name in _GAINS) < 0:
            for name in _GAINS:
                if np.any(arrays[name] < 0):
                    raise MessageError(f"servo command {name} must be >= 0, got {arrays[name].tolist()}")
        return self


_SHAPES: dict[str, tuple[int, ...]] = {
    "tau_ff": (contract.NUM_JOINTS,), "q_ref": (contract.NUM_JOINTS,), "v_ref": (contract.NUM_JOINTS,),
    "kp": (contract.NUM_JOINTS,), "kd": (contract.NUM_JOINTS,), "f_hat": (NUM_FEET, FOOT_DIM), "kf": (NUM_FEET,)}
"""Each array field of ``ServoCommand`` and its shape, in field order."""
_GAINS = ("kp", "kd", "kf")
"""The gain fields, which must be >= 0."""
