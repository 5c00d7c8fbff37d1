"""The task-space target at one instant: what a plan asks of body and feet.

The planner produces it (``WalkPlan.sample(t)``); ``desired_state`` turns it into the
whole-body joint-space desired state (q_d, v_d, a_d) that the controller tracks.
All quantities are in the world frame W, SI units, feet in contract order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from msg_defs.errors import MessageError


def _as(name: str, value, shape: tuple[int, ...], dtype=float) -> np.ndarray:
    arr = np.asarray(value, dtype=dtype)
    if arr.shape != shape:
        raise MessageError(f"{name} must have shape {shape}, got {arr.shape}")
    if dtype is float and not np.all(np.isfinite(arr)):
        raise MessageError(f"{name} holds NaN or inf: {arr}")
    return arr


TRUSTED_FIELDS = ("t", "p_W_body", "v_W_body", "a_W_body", "quat_WB", "omega_W", "alpha_W", "p_W_feet",
                  "v_W_feet", "a_W_feet", "stance")


@dataclass(frozen=True)
class TaskTarget:
    """Desired body and foot motion at time ``t``.

    ``p_W_body``/``v_W_body``/``a_W_body``: body (base frame origin) position, velocity,
    acceleration. ``quat_WB`` (x, y, z, w) orientation, ``omega_W``/``alpha_W`` its angular
    velocity/acceleration in W. ``p_W_feet``/``v_W_feet``/``a_W_feet`` (4, 3): foot centres.
    ``stance`` (4,) bool: True where the foot is planned on the ground.
    """

    t: float
    p_W_body: np.ndarray
    v_W_body: np.ndarray
    a_W_body: np.ndarray
    quat_WB: np.ndarray
    omega_W: np.ndarray
    alpha_W: np.ndarray
    p_W_feet: np.ndarray
    v_W_feet: np.ndarray
    a_W_feet: np.ndarray
    stance: np.ndarray

    def __post_init__(self) -> None:
        for name in ("p_W_body", "v_W_body", "a_W_body", "omega_W", "alpha_W"):
            object.__setattr__(self, name, _as(name, getattr(self, name), (3,)))
        for name in ("p_W_feet", "v_W_feet", "a_W_feet"):
            object.__setattr__(self, name, _as(name, getattr(self, name), (4, 3)))
        quat = _as("quat_WB", self.quat_WB, (4,))
        norm = float(np.linalg.norm(quat))
        if not 0.5 < norm < 1.5:
            raise MessageError(f"quat_WB {quat} is far from unit length (norm {norm:.3g})")
        object.__setattr__(self, "quat_WB", quat / norm)
        object.__setattr__(self, "stance", _as("stance", self.stance, (4,), dtype=bool))

    @classmethod
    def trusted(cls, t: float, p_W_body, v_W_body, a_W_body, quat_WB, omega_W, alpha_W, p_W_feet, v_W_feet,
                a_W_feet, stance) -> TaskTarget:
        """A target built from already-validated numbers (the planner's own splines), unchecked.

        The per-tick path: a plan's splines are finite by construction (``PiecewisePolynomial``
        refuses anything else), so the checks of ``__post_init__`` would only cost time.
        """
        obj = object.__new__(cls)
        obj.__dict__.update(zip(TRUSTED_FIELDS, (t, p_W_body, v_W_body, a_W_body, quat_WB, omega_W, alpha_W,
                                                 p_W_feet, v_W_feet, a_W_feet, stance), strict=True))
        return obj

    @staticmethod
    def standing(p_W_body: np.ndarray, p_W_feet: np.ndarray, t: float = 0.0,
                 quat_WB: np.ndarray | None = None) -> TaskTarget:
        """A still body over four planted feet (level, facing +x unless ``quat_WB``)."""
        zero3 = np.zeros(3)
        zero43 = np.zeros((4, 3))
        quat = np.array([0.0, 0.0, 0.0, 1.0]) if quat_WB is None else quat_WB
        return TaskTarget(t, p_W_body, zero3, zero3, quat, zero3, zero3,
                          p_W_feet, zero43, zero43, np.ones(4, dtype=bool))
