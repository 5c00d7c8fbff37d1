"""The simulator's safe command when its controller is lost (pure core, no rclpy).

Problem: in lockstep the sim waits for the command answering tick k. When none comes within
``command_timeout`` (controller killed, message lost) holding the last command forever is
unsafe (a walking torque keeps pushing a leg), and jumping to zero is a torque spike.
What a careful motor driver does instead: fade the last command out while fading in pure
joint damping, torque-limited:

    w(s)  = max(0, 1 - s / T_ramp)                 s: sim time since the controller was lost
    τ(s)  = w(s) τ_held + (1 - w(s)) clip(-k_d q̇, ±τ_max)

τ is continuous at s = 0 (τ = τ_held), so the change per tick is bounded by
``dt / T_ramp · (|τ_held| + τ_max) + k_d |Δq̇|``; after the ramp |τ| ≤ τ_max. This is the
damping-only safety state of the controller (``damping_command``, paper Sec. III's PD with
q_d tracking dropped), applied by the sim itself. Units SI; joint order per msg_defs.contract.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ldog_sim.servo import clipped_damping, ramp_weight
from msg_defs import contract
from msg_defs.errors import MessageError, check_range
from msg_defs.params import FromParams

DEFAULT_SAFE_DAMPING_KD = 0.05
"""N m s/rad: the controller's ``damping_kd``; below the sampled-loop bound ~0.057 (config/controller.yaml)."""
DEFAULT_SAFE_TORQUE_LIMIT = 1.0
"""N m per joint: a third of the URDF effort limit, enough to damp a falling leg."""
DEFAULT_SAFE_RAMP_TIME = 0.05
"""s: the last command fades out over this time (5 host ticks at 100 Hz, 50 servo periods)."""
MAX_SAFE_DAMPING_KD = 1.0
MAX_SAFE_TORQUE_LIMIT = 3.0
"""The URDF effort limit of every LittleDog joint."""
MAX_SAFE_RAMP_TIME = 5.0


@dataclass(frozen=True)
class SafeStopParams(FromParams):
    """How the sim damps the robot while no controller answers (see module docstring)."""

    safe_damping_kd: float = DEFAULT_SAFE_DAMPING_KD
    safe_torque_limit: float = DEFAULT_SAFE_TORQUE_LIMIT
    safe_ramp_time: float = DEFAULT_SAFE_RAMP_TIME

    def __post_init__(self) -> None:
        object.__setattr__(self, "safe_damping_kd", check_range("safe_damping_kd", self.safe_damping_kd, 0.0,
                                                                MAX_SAFE_DAMPING_KD))
        object.__setattr__(self, "safe_torque_limit", check_range("safe_torque_limit", self.safe_torque_limit,
                                                                  0.0, MAX_SAFE_TORQUE_LIMIT, low_open=True))
        object.__setattr__(self, "safe_ramp_time", check_range("safe_ramp_time", self.safe_ramp_time, 0.0,
                                                               MAX_SAFE_RAMP_TIME))


KEYS: tuple[str, ...] = tuple(SafeStopParams.__dataclass_fields__)
"""Keys of config/sim.yaml that belong to the sim node's safe stop, not to SimConfig."""


def safe_torques(tau_held: np.ndarray, v_joints: np.ndarray, elapsed: float, params: SafeStopParams) -> np.ndarray:
    """τ(s) of the module docstring: (12,) joint torques, contract order, N m.

    Non-finite inputs never leave here: a NaN velocity damps as zero, a NaN held command
    (impossible: the sim refuses such commands) counts as zero.
    """
    v = np.nan_to_num(np.asarray(v_joints, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
    held = np.nan_to_num(np.asarray(tau_held, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
    if v.shape != (contract.NUM_JOINTS,) or held.shape != (contract.NUM_JOINTS,):
        raise MessageError(f"safe_torques needs {contract.NUM_JOINTS} joint values, got {v.shape} and {held.shape}")
    damping = clipped_damping(v, params.safe_damping_kd, params.safe_torque_limit)
    w = ramp_weight(elapsed, params.safe_ramp_time)
    return w * held + (1.0 - w) * damping
