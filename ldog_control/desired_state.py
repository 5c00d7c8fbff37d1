"""Task-space target -> whole-body desired state (q_d, v_d, a_d) in pinocchio conventions.

Base (free-flyer): q_d[:7] is the target body pose; the velocity is the body twist in B,
v_B = R_WBᵀ ṗ_W, ω_B = R_WBᵀ ω_W, and the acceleration is its time derivative
(what pinocchio's ``a`` means for a free-flyer, NOT the classical acceleration):

    d/dt (R_WBᵀ ṗ_W) = R_WBᵀ p̈_W − ω_B × v_B,      d/dt (R_WBᵀ ω_W) = R_WBᵀ α_W.

Legs: the foot targets in B, p_B = R_WBᵀ (p_W_foot − p_W_body), are solved by damped
Newton iterations on the pinocchio model (base at identity, so world axes are B), started
from ``q_nominal`` (or a given guess) and kept inside the joint limits. A target that the
leg cannot reach within its limits gives the nearest configuration Newton finds ([choice] below),
or with that off raises ``UnreachableTargetError`` beyond ``IK_ACCEPT_ERROR``. Joint rates follow
from v_W_foot = J v (J the LOCAL_WORLD_ALIGNED foot Jacobian), and joint accelerations from
a_W_foot = J a + J̇ v, where J̇ v is pinocchio's classical foot acceleration computed with
(q_d, v_d, a = 0). Only the leg's own 3×3 block is inverted, so a stretched (singular)
leg also raises ``UnreachableTargetError``.

[choice] Near a stretched leg the rates are damped. The exact inverse grows as 1/σ (σ the leg
Jacobian's smallest singular value) and J̇ v with it as 1/σ². A leg whose σ is below
``RATE_DAMPING_SIGMA`` maps its foot's rates by damped least squares (Wampler 1986, Nakamura and
Hanafusa 1986), with the variable damping λ² = (1 − (σ/σ₀)²) λ_max² (Chiaverini 1997):

    q̇_leg = J_fᵀ (J_f J_fᵀ + λ² I)⁻¹ ẋ,   the q̇ minimising |J_f q̇ − ẋ|² + λ² |q̇|².

It then tracks the foot's motion only as far as the leg can follow, instead of asking its joints for
rates and accelerations without bound. A leg above σ₀ keeps the exact solve. The paper does not say how
its desired joint trajectories are derived.

[choice] A foot target out of reach gives the nearest posture (``nearest``, the controller's
``nearest_reach``): the leg stretched towards the target as far as its joint limits let it, whatever
the miss, and a stretched leg's rates from the damped inverse above. The alternative, an error for a
miss beyond ``IK_ACCEPT_ERROR``, makes the controller hold its last posture and, after 0.1 s, give
up (``bad_plan``): traced on ``rocks`` (seeds 11, 12 and 18, LG-F/ID), a stance hind or front
foot's target 6-9 mm out of reach at 22.2-22.4 s stopped the walk, and the robot sank onto the
rocks (in seed 11 it tipped over to 47°) and lay there until the time limit. A leg that cannot
reach its target is what a walking robot's leg does anyway; the controller goes on with the plan.
"""

from __future__ import annotations

import math

import eigenpy
import numpy as np
import pinocchio as pin

from ldog_common.fastmath import cross3, rotation_rows, transpose_times, unit_quaternion
from ldog_common.leg_ik import LegIK
from ldog_common.robot_model import RobotModel
from ldog_common.task_space import TaskTarget
from msg_defs import contract
from msg_defs.errors import MessageError

IK_TOL = 1e-10
"""Newton stops when every foot is this close (m) to its target."""
IK_MAX_ITER = 50
IK_ACCEPT_ERROR = 0.005
"""With ``nearest`` off, a target at most this far (m) out of reach gives the nearest configuration
within the joint limits instead of an error: a foot that landed a little long (and is anchored where
it landed) must not stop the controller. With ``nearest`` on (the controller's ``nearest_reach``),
any target out of reach does."""
IK_STALL_ITERATIONS = 5
"""Newton stops after this many iterations without getting the worst foot closer by
``IK_STALL_GAIN`` and returns the best iterate: a target out of reach (a stretched leg)
makes the steps circle the nearest point instead of converging."""
IK_STALL_GAIN = 1e-7
"""Improvement (m) of the worst foot's distance that counts as progress."""
IK_MAX_STEP = 0.3
"""Largest joint step (rad) per Newton iteration, so a far target does not overshoot."""
IK_DAMPING = 1e-6
"""Levenberg damping (m) of the Newton step, so a near-singular leg stays finite."""
MIN_LEG_DET = 1e-9
"""|det J_f| (m³) below which a leg counts as singular when mapping rates (legs ~1e-4)."""
RATE_DAMPING_SIGMA = 0.01
"""σ₀ (m/rad): a leg whose foot Jacobian's smallest singular value is below this has its rates damped.
σ is 0.01 with the knee bent by 30° (0.52 rad; singular at 0.25 rad), about where the leg reaches
the planner's ``height_reach_fraction`` of 0.97 (a knee bent by at least 28°), so only a leg stretched
beyond what the body pose plans is damped. Table I walks keep σ at or above 0.027 on flat ground and
0.012 at 5 cm, rough-course walks above 0.02 in 99 % of their ticks (median 0.039). In a
``round_rocks`` fall (seed 14, with ``leg_check_footholds``) a stance hind foot stood 1.2 cm beyond
its foothold. Its knee straightened within 0.1 s (σ from 0.015 to 0.0003), the exact inverse asked
for 6·10⁴ rad/s² at that knee, and the ID predicted foot forces of ±1500 N."""
RATE_DAMPING_MAX = 0.01
"""λ_max (m): the damping at σ = 0. A damped leg's joint rates are at most |ẋ| / (2 λ)."""
DIM_FOOT = 3
NUM_FOOT_ROWS = DIM_FOOT * len(contract.LEGS)
NB_V = contract.NV - contract.NUM_JOINTS
NB_Q = contract.NQ - contract.NUM_JOINTS
_ZERO_ACCELERATION = np.zeros(contract.NV)
_ZERO_ACCELERATION.setflags(write=False)


class UnreachableTargetError(MessageError):
    """A foot target lies out of the leg's reach (or beyond its joint limits)."""


def leg_inverse_kinematics(robot: RobotModel, data: pin.Data, p_B_feet: np.ndarray,
                           q_guess: np.ndarray | None = None, nearest: bool = False) -> np.ndarray:
    """Joint angles (12,) placing the feet at ``p_B_feet`` (4, 3), expressed in B; for a target out of
    reach the nearest configuration Newton finds within the joint limits, if it misses by at most
    ``IK_ACCEPT_ERROR`` or ``nearest`` is set, else ``UnreachableTargetError``."""
    model = robot.model
    lower, upper = robot.lower_limit, robot.upper_limit
    q = pin.neutral(model)
    q[NB_Q:] = robot.q_nominal[NB_Q:] if q_guess is None else np.clip(q_guess, lower, upper)
    target = np.asarray(p_B_feet, dtype=float)
    eye = np.eye(DIM_FOOT)
    best_q, best_err, best_dist, stalled = q[NB_Q:].copy(), np.full_like(target, np.inf), np.inf, 0
    iterations = 0
    for _ in range(IK_MAX_ITER):
        iterations += 1
        pin.computeJointJacobians(model, data, q)  # also the forward kinematics
        pin.updateFramePlacements(model, data)
        err = target - np.array([data.oMf[f].translation for f in robot.foot_frames])
        if np.abs(err).max() < IK_TOL:
            return q[NB_Q:].copy()
        dist = float(np.linalg.norm(err, axis=1).max())
        if dist < best_dist - IK_STALL_GAIN:
            best_q, best_err, best_dist, stalled = q[NB_Q:].copy(), err, dist, 0
        else:
            stalled += 1  # a target out of reach: Newton circles the nearest point
            if stalled >= IK_STALL_ITERATIONS:
                break
        D = np.array([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3, s]
                      for f, s in zip(robot.foot_frames, robot.leg_v_slices, strict=True)])
        Dt = D.transpose(0, 2, 1)
        try:
            step = (Dt @ np.linalg.solve(D @ Dt + IK_DAMPING**2 * eye, err[:, :, None]))[:, :, 0]
        except np.linalg.LinAlgError as exc:  # only with non-finite kinematics: refused like an unreachable target
            raise UnreachableTargetError(f"foot targets {target.tolist()} (in B): the leg IK failed ({exc})") from exc
        scale = min(1.0, IK_MAX_STEP / max(np.abs(step).max(), IK_MAX_STEP * 1e-12))
        q[NB_Q:] = np.clip(q[NB_Q:] + scale * step.reshape(-1), lower, upper)
    worst = int(np.argmax(np.linalg.norm(best_err, axis=1)))
    if best_dist <= IK_ACCEPT_ERROR or nearest:
        return best_q  # the nearest configuration within the limits that Newton found: close enough
    raise UnreachableTargetError(
        f"foot {contract.FOOT_FRAMES[worst]} target {target[worst]} (in B) is out of reach within the joint "
        f"limits: {best_dist:.3g} m short after {iterations} Newton steps")


_IK_CACHE: dict[int, LegIK] = {}


def _closed_form_ik(robot: RobotModel) -> LegIK:
    """The closed-form IK of ``robot`` (built once per model); Newton remains the fallback."""
    ik = _IK_CACHE.get(id(robot.model))
    if ik is None or ik.robot is not robot:
        ik = _IK_CACHE[id(robot.model)] = LegIK(robot)
    return ik


def leg_jacobian_lu(J_legs: np.ndarray) -> tuple[eigenpy.PartialPivLU, list[float]]:
    """LU of the feet's (12, 12) joint Jacobian and each leg's |det J_f| (contract order).

    The matrix is block diagonal (each foot moves with its own leg only), so a partial-
    pivoting LU never pivots across legs: it is the four legs' 3×3 LUs at once, and a leg's
    |det J_f| is the product of its three |U_jj|.
    """
    lu = eigenpy.PartialPivLU(J_legs)
    u = np.abs(lu.matrixLU().diagonal()).tolist()
    return lu, [u[i] * u[i + 1] * u[i + 2] for i in range(0, len(u), DIM_FOOT)]


def whole_body_desired(robot: RobotModel, data: pin.Data, target: TaskTarget,
                       q_guess: np.ndarray | None = None, damped: bool = True,
                       nearest: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q_d (19,), v_d (18,), a_d (18,)) realising ``target``; see the module docstring.

    ``q_guess`` (12,) warm-starts the IK (default ``q_nominal``); ``data`` is the caller's; ``damped``
    damps a nearly stretched leg's rates (``damped_leg_inverses``; the controller's ``damped_rates``),
    False gives every leg the exact solve; ``nearest`` with ``damped`` takes the nearest posture for a
    foot target out of reach (the controller's ``nearest_reach``), a stretched leg included.
    """
    model = robot.model
    # Floats for the base's 3-vectors, numpy for the stacked Jacobians: on a dozen numbers
    # numpy's per-call cost is many times the arithmetic.
    R = rotation_rows(*unit_quaternion(target.quat_WB))
    p_body = target.p_W_body.tolist()
    p_B_feet = [transpose_times(R, [a - b for a, b in zip(p, p_body, strict=True)])
                for p in target.p_W_feet.tolist()]  # Rᵀ (p_W_foot − p_W_body)
    if not all(map(math.isfinite, (c for p in p_B_feet for c in p))):
        raise UnreachableTargetError(f"foot targets {p_B_feet} (in B) are not finite")
    nearest = nearest and damped  # the nearest posture needs the damped rates of a stretched leg
    q_legs, _ = _closed_form_ik(robot).solve(p_B_feet, q_guess)
    if q_legs is None:
        q_legs = leg_inverse_kinematics(robot, data, np.array(p_B_feet), q_guess, nearest)
    q_d = np.concatenate((target.p_W_body, target.quat_WB, q_legs))

    v_B = transpose_times(R, target.v_W_body.tolist())
    w_B = transpose_times(R, target.omega_W.tolist())
    v_base = v_B + w_B
    a_base = [a - c for a, c in zip(transpose_times(R, target.a_W_body.tolist()), cross3(w_B, v_B),
                                    strict=True)]  # d/dt of the B-frame linear velocity
    a_base += transpose_times(R, target.alpha_W.tolist())

    pin.computeJointJacobians(model, data, q_d)
    J = np.array([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3]
                  for f in robot.foot_frames]).reshape(NUM_FOOT_ROWS, contract.NV)
    lu, dets = leg_jacobian_lu(J[:, NB_V:])
    if not nearest:  # else a stretched leg's rates are the damped inverse's, bounded
        for leg, det in zip(contract.LEGS, dets, strict=True):
            if det < MIN_LEG_DET:
                raise UnreachableTargetError(f"leg {leg} is singular (stretched) at its target")
    J_base = J[:, :NB_V]
    inverses = damped_leg_inverses(J[:, NB_V:], dets) if damped else {}
    v_base = np.array(v_base)
    v_d = np.concatenate((v_base, _solve_legs(lu, inverses, target.v_W_feet.reshape(-1) - J_base @ v_base)))
    pin.forwardKinematics(model, data, q_d, v_d, _ZERO_ACCELERATION)
    drift = np.array([pin.getFrameClassicalAcceleration(model, data, f, pin.LOCAL_WORLD_ALIGNED).linear
                      for f in robot.foot_frames]).reshape(-1)
    a_base = np.array(a_base)
    a_d = np.concatenate((a_base, _solve_legs(lu, inverses, target.a_W_feet.reshape(-1) - drift - J_base @ a_base)))
    return q_d, v_d, a_d


def damped_leg_inverses(J_legs: np.ndarray, dets: list[float], sigma_0: float = RATE_DAMPING_SIGMA,
                        lambda_max: float = RATE_DAMPING_MAX) -> dict[int, np.ndarray]:
    """The damped inverses J_fᵀ (J_f J_fᵀ + λ² I)⁻¹ (3, 3), by leg index (contract order), of the legs of
    the feet's block-diagonal (12, 12) joint Jacobian whose smallest singular value σ is below ``sigma_0``
    (module docstring); the others are left to the exact solve. ``dets`` are the legs' |det J_f|
    (``leg_jacobian_lu``): since |det J_f| = σ₁ σ₂ σ ≤ σ ‖J_f‖²_F / 2, a leg whose |det J_f| is at least
    σ₀ ‖J_f‖²_F / 2 is above σ₀ and needs no SVD."""
    row_norms = np.einsum("ij,ij->i", J_legs, J_legs).tolist()  # block diagonal: each row is its leg's
    out = {}
    for i, det in enumerate(dets):
        rows = slice(DIM_FOOT * i, DIM_FOOT * (i + 1))
        if det >= 0.5 * sigma_0 * sum(row_norms[rows]):
            continue
        Jf = J_legs[rows, rows]
        sigma = float(np.linalg.svd(Jf, compute_uv=False)[-1])
        if sigma < sigma_0:
            lam2 = (1.0 - (sigma / sigma_0) ** 2) * lambda_max**2
            out[i] = Jf.T @ np.linalg.inv(Jf @ Jf.T + lam2 * np.eye(DIM_FOOT))
    return out


def _solve_legs(lu: eigenpy.PartialPivLU, damped: dict[int, np.ndarray], rhs: np.ndarray) -> np.ndarray:
    """The legs' joint rates (12,) for foot rates ``rhs`` (12,): the exact LU solve, a damped leg's own."""
    x = lu.solve(rhs)
    for i, inverse in damped.items():
        rows = slice(DIM_FOOT * i, DIM_FOOT * (i + 1))
        x[rows] = inverse @ rhs[rows]
    return x
