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

How it is computed. ``method="qr"`` (the default, the paper's) does eqs. (3), (4), (7):
one Householder QR of J_cᵀ whose reflections are also applied to Sᵀ and to M v̇_d + h
(``qr_solve``: no Q is formed), the right pseudo-inverse through one Cholesky solve with
A Aᵀ, and λ̂ by one solve with R. ``reference_qr`` is the same, term by term with Q formed.
``method="kkt"`` computes the same numbers with cheaper linear algebra: eq. (4) is the
minimum-norm τ for which eq. (1) can hold with some λ (S_u Qᵀ annihilates J_cᵀ, and A⁺
is the minimum-norm solution operator of A τ = c for A = S_u Qᵀ Sᵀ of full row rank). So
(τ, λ̂) is the unique minimiser of ½‖τ‖² subject to Sᵀτ + J_cᵀλ = M v̇_d + h. Its Lagrange
conditions (multiplier y ∈ R^18: τ = S y, J_c y = 0) are the KKT system

    [SᵀS  J_cᵀ] [y ]   [M v̇_d + h]
    [J_c   0  ] [λ̂] = [    0    ],      τ = S y.

Conversely, J_c y = 0 makes y = Q S_uᵀ z; the first row, premultiplied by S_u Qᵀ, gives
A Aᵀ z = S_u Qᵀ (M v̇_d + h), hence τ = S y = Aᵀ(AAᵀ)⁻¹ S_u Qᵀ (M v̇_d + h): eq. (4); and
J_cᵀλ̂ = M v̇_d + h − Sᵀτ with J_cᵀ = Q₁R gives eq. (7). The matrix is nonsingular exactly
when eq. (5) holds (J_c full row rank, and no base-only motion y = (ξ, 0) in null(J_c),
i.e. the base block has rank 6). One partial-pivoting LU of this (18+k)-matrix from Eigen
(through eigenpy) replaces numpy's QR (mostly call overhead on 18×12). Neither forms M.
``test/test_inverse_dynamics.py`` checks both against each other, against ``reference_qr``
and against pinocchio's own constrained forward dynamics; ``bench/bench_controller.py``
times both.

Force distribution (**[choice]**, not in the paper). With k > 6 constraint rows, eq. (1)
leaves k − 6 internal forces free (feet pushing against each other through the body), and
eq. (4) picks them by the smallest ‖τ‖. That ignores friction: min-torque forces point
along the legs, so an inclined leg on a raised foothold gets a large tangential force
(measured on ``steps``: |λ_t|/λ_n = 0.9-1.7 on a 3 N foot with μ = 0.8; it slid and the
robot fell). ``force_distribution="min_tangential"`` re-chooses the internal forces
(Righetti et al. 2013 did this on the same QR decomposition): every exact solution is
τ = τ₄ − J_jᵀ d, λ = λ̂₇ + d with d an internal force, J_bᵀ d = 0 (J_b, J_j the base and
joint columns of J_c), and d minimises ‖P_t λ‖² + ``TANGENTIAL_TORQUE_WEIGHT`` ‖τ‖²,
P_t dropping the vertical (W z) component of every foot force: one small KKT solve. The desired accelerations
are realised exactly as before (eq. 1 holds); only the split between the feet changes.
``min_torque`` (the default) is eq. (4) as written.

Graceful degradation. When the assumptions fail (0-2 stance feet, feet on a line, J_c
rank-deficient) eq. (3) is replaced by its rank-revealing counterpart, the SVD
J_cᵀ = U Σ Vᵀ (U₁ takes the role of Q₁, U₂ᵀ that of S_u Qᵀ, Σ V₁ᵀ that of R), and both
pseudo-inverses keep only singular values above named floors. The result is the
least-squares best τ, finite and bounded by ‖b‖ / ``BASE_SIGMA_MIN``, and
``assumptions_ok`` is False with a reason.

One instance per user (it owns its pinocchio ``Data``); not thread-safe.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import eigenpy
import numpy as np
import pinocchio as pin

from ldog_common.robot_model import FootJacobians, RobotModel
from msg_defs import contract

NUM_FEET = len(contract.LEGS)
DIM_FOOT = 3
"""Rows per point contact (translational constraint)."""
DIM_BASE = 6
MIN_FEET_FOR_FULL_BASE_RANK = 3
"""Two point feet leave the rotation about their connecting line free (base rank 5)."""
KKT_SOLUTION_MAX = 1e6
"""A partial-pivoting LU of a singular KKT matrix (eq. 5 violated) divides by a vanishing
pivot: a solution (N m, N) that is non-finite or larger than this sends the tick to the
rank-revealing degraded path, which then measures the ranks."""
ID_METHODS = ("qr", "kkt")
FORCE_DISTRIBUTIONS = ("min_torque", "min_tangential")
TANGENTIAL_TORQUE_WEIGHT = 10.0
"""min_tangential: weight (1/m²) of ‖τ‖² (N² m²) against ‖λ_t‖² (N²): a leg lever of ~0.1 m
makes 1 N of tangential force worth ~0.1 N m, so 10 lets the tangential forces dominate
while keeping the torques bounded."""
QR_RANK_RTOL = 1e-9
"""QR path: |R_ii| below this fraction of the largest means J_c is rank-deficient (eq. 5 fails)."""
JC_SIGMA_RTOL = 1e-9
"""Degraded path: singular values of J_c below this fraction of the largest are dropped."""
BASE_SIGMA_MIN = 1e-3
"""Degraded path: singular values of S_u Qᵀ Sᵀ (all in [0, 1]) below this are dropped,
which bounds the torques by ‖M v̇_d + h‖ / BASE_SIGMA_MIN."""
FORCE_SIGMA_MIN = 1e-4
"""Degraded path: floor (m, or 1 for base translation) on the kept singular values of J_c
used in eq. (7), which bounds the predicted forces."""
_SOLUTION_MAX_SQUARED = KKT_SOLUTION_MAX**2
_SUCCESS = eigenpy.ComputationInfo.Success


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
    """Per-stance-set work cached across ticks: row indices, KKT buffers, LU workspace."""

    rows: np.ndarray
    k: int
    kkt: np.ndarray = field(repr=False)
    rhs: np.ndarray = field(repr=False)
    lu: object = field(repr=False)
    qr_work: np.ndarray = field(repr=False)


def stance_rows(stance: np.ndarray) -> np.ndarray:
    """Row indices into the stacked foot Jacobian of the stance feet (contract order)."""
    feet = np.flatnonzero(np.asarray(stance, dtype=bool))
    return (DIM_FOOT * feet[:, None] + np.arange(DIM_FOOT)[None, :]).ravel()


def qr_solve(b: np.ndarray, J_c: np.ndarray, work: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray] | None:
    """Eqs. (3), (4), (7) by one Householder QR: (τ (12,), λ̂ (k,)); None when eq. (5) fails.

    The QR runs on the augmented matrix [J_cᵀ | Sᵀ | b] (18 × (k+13)). Householder QR
    works column by column, so its first k reflections are exactly the QR of J_cᵀ
    (eq. 3) and leave the other columns as Qᵀ Sᵀ and Qᵀ b, with no Q formed (LAPACK's
    ``ormqr`` idea). Rows :k of those columns are S_c Qᵀ Sᵀ and S_c Qᵀ b; rows k: are
    W S_u Qᵀ Sᵀ and W S_u Qᵀ b, where W is the orthogonal map of the later reflections,
    and eq. (4) does not depend on W: (W A)⁺ W c = A⁺ c. Making diag(R) positive flips the
    rows of R and of S_c Qᵀ together, which leaves λ̂ unchanged, so it needs no work.
    ``work`` is a (18, k+13) buffer whose column block k:k+12 holds Sᵀ (see ``qr_workspace``).
    """
    k = J_c.shape[0]
    aug = qr_workspace(k) if work is None else work
    aug[:, :k] = J_c.T
    aug[:, k + contract.NUM_JOINTS] = b
    T = eigenpy.HouseholderQR(aug).matrixQR()  # eq. (3), reflections applied to Sᵀ and b
    T *= _upper_mask(T.shape)  # drop the reflectors stored below the diagonal (as numpy.triu)
    diag = [abs(x) for x in T.diagonal()[:k].tolist()]
    if min(diag) <= QR_RANK_RTOL * max(diag):
        return None  # J_c rank-deficient
    n = contract.NUM_JOINTS
    A = T[k:, k:k + n]  # W S_u Qᵀ Sᵀ
    llt = eigenpy.LLT(A @ A.T)
    z = llt.solve(T[k:, k + n])  # (A Aᵀ)⁻¹ W S_u Qᵀ (M v̇_d + h)
    if llt.info() != _SUCCESS or not z.dot(z) < _SOLUTION_MAX_SQUARED:
        return None  # A lost row rank: the base block of J_c has rank < 6
    tau = A.T @ z  # eq. (4): right pseudo-inverse
    lam = eigenpy.PartialPivLU(T[:k, :k]).solve(T[:k, k + n] - T[:k, k:k + n] @ tau)  # eq. (7)
    if not lam.dot(lam) < _SOLUTION_MAX_SQUARED:
        return None
    return tau, lam


@functools.cache
def _upper_mask(shape: tuple[int, int]) -> np.ndarray:
    """1 on and above the diagonal, 0 below: ``T * mask`` is ``numpy.triu(T)`` in one multiply."""
    mask = np.triu(np.ones(shape))
    mask.setflags(write=False)
    return mask


def qr_workspace(k: int) -> np.ndarray:
    """The (18, k+13) buffer of ``qr_solve`` with Sᵀ in its middle column block."""
    work = np.zeros((contract.NV, k + contract.NUM_JOINTS + 1))
    work[DIM_BASE:, k:k + contract.NUM_JOINTS] = np.eye(contract.NUM_JOINTS)
    return work


def reference_qr(b: np.ndarray, J_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (3), (4), (7) term by term with numpy, Q formed: (τ, λ̂). For tests and the benchmark."""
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


@functools.cache
def _tangential_selector(k: int) -> tuple[np.ndarray, np.ndarray]:
    """P_t for k stacked foot rows: its diagonal (1 for the horizontal W x, y rows, 0 for
    each foot's W z row) and the (k + 6)-square matrix with P_t in its top-left block."""
    diag = (np.arange(k) % DIM_FOOT != DIM_FOOT - 1).astype(float)
    block = np.zeros((k + DIM_BASE, k + DIM_BASE))
    block[:k, :k] = np.diag(diag)
    for a in (diag, block):
        a.setflags(write=False)
    return diag, block


def min_tangential(tau: np.ndarray, lam: np.ndarray, J_c: np.ndarray,
                   torque_weight: float = TANGENTIAL_TORQUE_WEIGHT) -> tuple[np.ndarray, np.ndarray]:
    """The exact solution (τ, λ) of eq. (1) with the least ‖P_t λ‖² + torque_weight ‖τ‖²
    among those that differ from (``tau``, ``lam``) by internal forces (module docstring).

    Internal forces d (J_bᵀ d = 0) change λ to λ + d and τ to τ − J_jᵀ d. The optimum solves

        [P_t + c J_j J_jᵀ   J_b] [d]   [c J_j τ − P_t λ]
        [J_bᵀ                0 ] [μ] = [       0       ]

    (c = ``torque_weight``). J_j J_jᵀ is positive definite (every leg's 3×3 Jacobian is
    nonsingular), so the matrix is nonsingular whenever J_b has rank 6, which the eq. (4)
    solve has already checked; a non-finite or huge d leaves (``tau``, ``lam``) unchanged.
    """
    k = J_c.shape[0]
    J_b, J_j = J_c[:, :DIM_BASE], J_c[:, DIM_BASE:]
    p_t, P_t = _tangential_selector(k)
    kkt = P_t.copy()
    kkt[:k, :k] += torque_weight * (J_j @ J_j.T)
    kkt[:k, k:] = J_b
    kkt[k:, :k] = J_b.T
    rhs = np.zeros(k + DIM_BASE)
    rhs[:k] = torque_weight * (J_j @ tau) - p_t * lam
    d = eigenpy.PartialPivLU(kkt).solve(rhs)[:k]
    if not d.dot(d) < _SOLUTION_MAX_SQUARED:
        return tau, lam
    return tau - J_j.T @ d, lam + d


class FloatingBaseID:
    """Eqs. (3)-(4)-(7) for one robot model; see the module docstring."""

    def __init__(self, robot: RobotModel, method: str = "qr", force_distribution: str = "min_torque") -> None:
        if method not in ID_METHODS:
            raise ValueError(f"method={method!r} is not valid; choose one of: {', '.join(ID_METHODS)}")
        if force_distribution not in FORCE_DISTRIBUTIONS:
            raise ValueError(f"force_distribution={force_distribution!r} is not valid; choose one of: "
                             f"{', '.join(FORCE_DISTRIBUTIONS)}")
        self.force_distribution = force_distribution
        self.method = method
        self.robot = robot
        self._model = robot.model
        self._data = robot.data()
        self._jacobians = FootJacobians(robot, self._data)
        self._plans: dict[bytes, _StancePlan] = {}

    def foot_jacobians(self, q: np.ndarray) -> np.ndarray:
        """Stacked (12, 18) foot Jacobians at q (see ``FootJacobians``)."""
        return self._jacobians(q)

    def _plan(self, stance: np.ndarray) -> _StancePlan:
        key = stance.tobytes()
        plan = self._plans.get(key)
        if plan is None:
            rows = stance_rows(stance)
            k = rows.size
            nv = contract.NV
            kkt = np.zeros((nv + k, nv + k))
            kkt[DIM_BASE:nv, DIM_BASE:nv] = np.eye(contract.NUM_JOINTS)  # SᵀS
            plan = _StancePlan(rows=rows, k=k, kkt=kkt, rhs=np.zeros(nv + k),
                               lu=eigenpy.PartialPivLU(np.eye(nv + k)), qr_work=qr_workspace(k))
            self._plans[key] = plan
        return plan

    def compute(self, q: np.ndarray, v: np.ndarray, a_des: np.ndarray, stance: np.ndarray,
                foot_jacobian: np.ndarray | None = None) -> IDResult:
        """Torques and predicted forces for desired acceleration ``a_des`` at state (q, v).

        ``stance`` (4,) bool; ``foot_jacobian`` the (12, 18) result of ``foot_jacobians(q)``
        if the caller already has it (else it is computed here).
        """
        if not (isinstance(stance, np.ndarray) and stance.dtype == np.bool_):
            stance = np.asarray(stance, dtype=bool)
        b = pin.rnea(self._model, self._data, q, v, a_des)  # M v̇_d + h, one RNEA pass
        J = self.foot_jacobians(q) if foot_jacobian is None else foot_jacobian
        plan = self._plan(stance)
        k = plan.k
        nv = contract.NV
        J_c = J if k == NUM_FEET * DIM_FOOT else J[plan.rows]
        if k >= MIN_FEET_FOR_FULL_BASE_RANK * DIM_FOOT:
            solved = qr_solve(b, J_c, plan.qr_work) if self.method == "qr" else self._kkt(b, J_c, plan)
            if solved is not None:
                tau, lam = solved
                if self.force_distribution == "min_tangential":
                    tau, lam = min_tangential(tau, lam, J_c)
                if k == NUM_FEET * DIM_FOOT:
                    forces = lam.reshape(NUM_FEET, DIM_FOOT)
                else:
                    forces = np.zeros((NUM_FEET, DIM_FOOT))
                    forces.reshape(-1)[plan.rows] = lam
                return IDResult(tau, forces, True, k)
        tau, lam, rank, base_rank = degraded_solve(b, J_c)
        forces = np.zeros((NUM_FEET, DIM_FOOT))
        forces.reshape(-1)[plan.rows] = lam
        n_feet = k // DIM_FOOT
        if rank < k:
            reason = f"J_c has rank {rank} < {k} ({n_feet} stance feet)"
        elif base_rank < nv - rank:
            reason = (f"base block of J_c has rank < {DIM_BASE} with {n_feet} stance feet"
                      f" (S_u Qᵀ Sᵀ rank {base_rank} < {nv - rank})")
        else:
            reason = f"the eq. (5) system is near-singular with {n_feet} stance feet"
        return IDResult(tau, forces, False, rank, reason)

    @staticmethod
    def _kkt(b: np.ndarray, J_c: np.ndarray, plan: _StancePlan) -> tuple[np.ndarray, np.ndarray] | None:
        """The same τ and λ̂ from the KKT system (module docstring); None when eq. (5) fails."""
        nv = contract.NV
        kkt, rhs, lu = plan.kkt, plan.rhs, plan.lu
        kkt[:nv, nv:] = J_c.T
        kkt[nv:, :nv] = J_c
        rhs[:nv] = b
        lu.compute(kkt)
        sol = lu.solve(rhs)
        if not sol.dot(sol) < _SOLUTION_MAX_SQUARED:  # eq. (5) fails (also for NaN/inf)
            return None
        return sol[DIM_BASE:nv], sol[nv:]
