"""Floating-base inverse dynamics without contact-force sensing (paper Sec. II, eqs. 1-5, 7).

Problem. With k point contacts (3 rows per stance foot) the equations of motion are

    M(q) v̇ + h(q, v) = Sᵀ τ + J_cᵀ λ                                   (eq. 1)

with S = [0_{12×6}  I_12] selecting the actuated joints, J_c (k×18) the stacked 3-row
translational Jacobians of the stance feet (LOCAL_WORLD_ALIGNED, i.e. world axes, base
twist in B as pinocchio's free-flyer wants) and λ the ground-on-foot forces in W.
Given a desired acceleration v̇_d that keeps the stance feet still (eq. 2), find joint
torques τ that realise it, without measuring λ and without inverting M:

    J_cᵀ = Q [R; 0],  R upper triangular with positive diagonal          (eq. 3)
    τ = (S_u Qᵀ Sᵀ)⁺ S_u Qᵀ (M v̇_d + h),  A⁺ = Aᵀ (A Aᵀ)⁻¹                (eq. 4)
    λ̂ = R⁻¹ S_c Qᵀ (M v̇_d + h − Sᵀ τ)                                     (eq. 7)

Assumptions (eq. 5): J_c has full row rank k and its base block J_b (k×6) rank 6, so at
least three feet in stance. M v̇_d + h comes from ONE call of ``pinocchio.rnea``.

How it is computed (same numbers, cheaper linear algebra). With J_cᵀ = Q₁R (the first k
columns of Q), the rows of S_u Qᵀ are an orthonormal basis of null(J_c) and S_c Qᵀ = Q₁ᵀ.
Because A⁺ gives the minimum-norm solution of A τ = c when A has full row rank, eq. (4)
is the minimum-norm τ for which M v̇_d + h − Sᵀτ lies in range(J_cᵀ) = range(Q₁), i.e.
for which some λ satisfies eq. (1); that λ is unique (J_cᵀ has full column rank) and
equals R⁻¹Q₁ᵀ(M v̇_d + h − Sᵀτ), eq. (7). So (τ, λ̂) is the unique minimiser of
½‖τ‖² subject to eq. (1). Writing b = M v̇_d + h = (b_b, b_j) and J_c = [J_b  J_j], the joint
rows give τ = b_j − J_jᵀλ, and the base rows J_bᵀλ = b_b constrain λ; the optimality
conditions are the symmetric (k+6)-system

    [J_j J_jᵀ   J_b] [λ̂]   [J_j b_j]
    [J_bᵀ        0 ] [μ] = [b_b    ]

which is nonsingular exactly when the assumptions of eq. (5) hold (J_b full column rank
and J_jJ_jᵀ positive definite on null(J_bᵀ) ⟺ J_c full row rank). It is solved with one
full-pivoting LU from Eigen (through eigenpy), whose rank also checks eq. (5): ~6 µs
instead of ~40 µs for numpy's QR of the 18×k J_cᵀ. ``reference_qr`` below is the literal
eq. (3)-(4)-(7) with numpy's QR, kept for readers and for the benchmark;
``test/test_inverse_dynamics.py`` checks both against pinocchio's constrained forward
dynamics.

Graceful degradation. When the assumptions fail (0-2 stance feet, feet on a line, J_c
rank-deficient) eq. (3) is replaced by its rank-revealing counterpart, the SVD
J_cᵀ = U Σ Vᵀ (U₁ takes the role of Q₁, U₂ᵀ that of S_u Qᵀ, Σ V₁ᵀ that of R), and both
pseudo-inverses keep only singular values above named floors. The result is the
least-squares best τ, finite and bounded by ‖b‖ / ``BASE_SIGMA_MIN``, and
``assumptions_ok`` is False with a reason.

One instance per user (it owns its pinocchio ``Data``); not thread-safe.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import eigenpy
import numpy as np
import pinocchio as pin

from ldog_control.robot_model import RobotModel
from msg_defs import contract

NUM_FEET = len(contract.LEGS)
DIM_FOOT = 3
"""Rows per point contact (translational constraint)."""
DIM_BASE = 6
MIN_FEET_FOR_FULL_BASE_RANK = 3
"""Two point feet leave the rotation about their connecting line free (base rank 5)."""
KKT_PIVOT_RTOL = 1e-9
"""FullPivLU: a pivot below this fraction of the largest one counts as zero (eq. 5 check)."""
JC_SIGMA_RTOL = 1e-9
"""Degraded path: singular values of J_c below this fraction of the largest are dropped."""
BASE_SIGMA_MIN = 1e-3
"""Degraded path: singular values of S_u Qᵀ Sᵀ (all in [0, 1]) below this are dropped,
which bounds the torques by ‖M v̇_d + h‖ / BASE_SIGMA_MIN."""
FORCE_SIGMA_MIN = 1e-4
"""Degraded path: floor (m, or 1 for base translation) on the kept singular values of J_c
used in eq. (7), which bounds the predicted forces."""


@dataclass(frozen=True)
class IDResult:
    """Output of one inverse-dynamics solve.

    ``tau`` (12,) joint torques (eq. 4); ``contact_forces`` (4, 3) predicted ground-on-foot
    forces in W (eq. 7), zero rows for swing feet; ``assumptions_ok`` whether eq. (5)
    held; ``rank`` the numerical row rank of J_c (3 per stance foot when all is well);
    ``reason`` empty, or why the degraded path was taken.
    """

    tau: np.ndarray
    contact_forces: np.ndarray
    assumptions_ok: bool
    rank: int
    reason: str = ""

    def __post_init__(self) -> None:
        if self.tau.shape != (contract.NUM_JOINTS,):
            raise ValueError(f"tau must have shape ({contract.NUM_JOINTS},), got {self.tau.shape}")
        if self.contact_forces.shape != (NUM_FEET, DIM_FOOT):
            raise ValueError(f"contact_forces must have shape (4, 3), got {self.contact_forces.shape}")


@dataclass
class _StancePlan:
    """Per-stance-set work cached across ticks: row indices and solver buffers."""

    rows: np.ndarray
    k: int
    kkt: np.ndarray = field(repr=False)
    rhs: np.ndarray = field(repr=False)
    lu: object = field(repr=False)


def foot_jacobians(robot: RobotModel, data: pin.Data, q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """The four feet's 3-row translational Jacobians stacked (12, 18), LOCAL_WORLD_ALIGNED.

    Row block i belongs to foot i (contract order); in its joint columns only leg i's are
    non-zero, so ``J[:, 6:]`` is block diagonal with the legs' 3×3 J_f. Runs the kinematics.
    """
    model = robot.model
    if out is None:
        out = np.empty((NUM_FEET * DIM_FOOT, contract.NV))
    pin.computeJointJacobians(model, data, q)
    for i, fid in enumerate(robot.foot_frames):
        out[DIM_FOOT * i: DIM_FOOT * (i + 1)] = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
    return out


def stance_rows(stance: np.ndarray) -> np.ndarray:
    """Row indices into the stacked foot Jacobian of the stance feet (contract order)."""
    feet = np.flatnonzero(np.asarray(stance, dtype=bool))
    return (DIM_FOOT * feet[:, None] + np.arange(DIM_FOOT)[None, :]).ravel()


def reference_qr(b: np.ndarray, J_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Literal eqs. (3), (4), (7) with numpy's QR: (tau (12,), lambda (k,)). Needs eq. (5)."""
    k = J_c.shape[0]
    Q, R_full = np.linalg.qr(J_c.T, mode="complete")  # eq. (3)
    signs = np.where(np.diag(R_full[:k]) < 0.0, -1.0, 1.0)
    Q[:, :k] *= signs  # make diag(R) positive: the unique factorisation
    R = signs[:, None] * R_full[:k]
    Su_Qt = Q[:, k:].T
    A = Su_Qt[:, DIM_BASE:]  # S_u Qᵀ Sᵀ
    tau = A.T @ np.linalg.solve(A @ A.T, Su_Qt @ b)  # eq. (4)
    resid = b.copy()
    resid[DIM_BASE:] -= tau
    lam = np.linalg.solve(R, Q[:, :k].T @ resid)  # eq. (7)
    return tau, lam


def degraded_solve(b: np.ndarray, J_c: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Rank-revealing eqs. (3)-(4)-(7) via SVD: (tau, lambda, rank J_c, rank of S_u Qᵀ Sᵀ)."""
    nv = b.shape[0]
    k = J_c.shape[0]
    if k:
        U, s, Vt = np.linalg.svd(J_c.T, full_matrices=True)  # rank-revealing eq. (3)
        r = int(np.count_nonzero(s > JC_SIGMA_RTOL * s[0])) if s[0] > 0 else 0
    else:
        U, s, Vt, r = np.eye(nv), np.zeros(0), np.zeros((0, 0)), 0
    N = U[:, r:]  # plays S_u Qᵀ (transposed)
    A = N[DIM_BASE:, :].T  # S_u Qᵀ Sᵀ
    Ua, sa, Vta = np.linalg.svd(A, full_matrices=False)
    keep = sa > BASE_SIGMA_MIN
    tau = Vta[keep].T @ ((Ua[:, keep].T @ (N.T @ b)) / sa[keep])  # eq. (4), truncated
    lam = np.zeros(k)
    if r:
        resid = b.copy()
        resid[DIM_BASE:] -= tau
        s_kept = np.maximum(s[:r], FORCE_SIGMA_MIN)
        lam = Vt[:r].T @ ((U[:, :r].T @ resid) / s_kept)  # eq. (7): λ = V₁ Σ⁻¹ U₁ᵀ (b − Sᵀτ)
    return tau, lam, r, int(np.count_nonzero(keep))


class FloatingBaseID:
    """Eqs. (3)-(4)-(7) for one robot model; see the module docstring."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        self._model = robot.model
        self._data = robot.data()
        self._J = np.zeros((NUM_FEET * DIM_FOOT, contract.NV))
        self._forces = np.zeros(NUM_FEET * DIM_FOOT)
        self._plans: dict[bytes, _StancePlan] = {}

    def foot_jacobians(self, q: np.ndarray) -> np.ndarray:
        """Stacked (12, 18) foot Jacobians at q (a buffer reused by the next call)."""
        return foot_jacobians(self.robot, self._data, q, self._J)

    def _plan(self, stance: np.ndarray) -> _StancePlan:
        key = stance.tobytes()
        plan = self._plans.get(key)
        if plan is None:
            rows = stance_rows(stance)
            k = rows.size
            n = k + DIM_BASE
            lu = eigenpy.FullPivLU(np.eye(n))
            lu.setThreshold(KKT_PIVOT_RTOL)
            plan = _StancePlan(rows=rows, k=k, kkt=np.zeros((n, n)), rhs=np.zeros(n), lu=lu)
            self._plans[key] = plan
        return plan

    def compute(self, q: np.ndarray, v: np.ndarray, a_des: np.ndarray, stance: np.ndarray,
                foot_jacobian: np.ndarray | None = None) -> IDResult:
        """Torques and predicted forces for desired acceleration ``a_des`` at state (q, v).

        ``stance`` (4,) bool; ``foot_jacobian`` the (12, 18) result of ``foot_jacobians(q)``
        if the caller already has it (else it is computed here).
        """
        stance = np.asarray(stance, dtype=bool)
        b = pin.rnea(self._model, self._data, q, v, a_des)  # M v̇_d + h, one RNEA pass
        J = self.foot_jacobians(q) if foot_jacobian is None else foot_jacobian
        plan = self._plan(stance)
        k = plan.k
        J_c = J if k == NUM_FEET * DIM_FOOT else J[plan.rows]
        forces = self._forces
        forces[:] = 0.0
        if k >= MIN_FEET_FOR_FULL_BASE_RANK * DIM_FOOT:
            J_b = J_c[:, :DIM_BASE]
            J_j = J_c[:, DIM_BASE:]
            kkt, rhs = plan.kkt, plan.rhs
            kkt[:k, :k] = J_j @ J_j.T
            kkt[:k, k:] = J_b
            kkt[k:, :k] = J_b.T
            rhs[:k] = J_j @ b[DIM_BASE:]
            rhs[k:] = b[:DIM_BASE]
            lu = plan.lu
            lu.compute(kkt)
            if lu.rank() == k + DIM_BASE:  # eq. (5) holds
                lam = lu.solve(rhs)[:k]  # eq. (7): λ̂ = R⁻¹ S_c Qᵀ (M v̇_d + h − Sᵀτ)
                tau = b[DIM_BASE:] - J_j.T @ lam  # eq. (4): joint rows of eq. (1)
                forces[plan.rows] = lam
                return IDResult(tau, forces.reshape(NUM_FEET, DIM_FOOT).copy(), True, k)
        tau, lam, rank, base_rank = degraded_solve(b, J_c)
        forces[plan.rows] = lam
        n_feet = k // DIM_FOOT
        if rank < k:
            reason = f"J_c has rank {rank} < {k} ({n_feet} stance feet)"
        else:
            reason = (f"base block of J_c has rank < {DIM_BASE} with {n_feet} stance feet"
                      f" (S_u Qᵀ Sᵀ rank {base_rank} < {contract.NV - rank})")
        return IDResult(tau, forces.reshape(NUM_FEET, DIM_FOOT).copy(), False, rank, reason)
