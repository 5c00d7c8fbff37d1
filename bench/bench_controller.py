"""Per-tick cost of the controller core, side by side (no asserts; numbers vary with load).

Rows: the full control law (ID + λ̂ + PD + force term, ``ControlLaw.compute`` for LG-F/ID)
with four and three stance feet, with the paper's QR (``id_method: qr``, the default) and
with the equivalent KKT solve (``id_method: kkt``); ``FloatingBaseID.compute`` alone; ``pinocchio.rnea`` alone
(the floor: the one RNEA pass that ID needs); the literal eq. (3)-(4)-(7) with numpy's QR
(after the same rnea and Jacobians); and a textbook KKT constrained forward dynamics
(crba + nonLinearEffects + J_c + J̇_c v, then one numpy solve of [M J_cᵀ; J_c 0]); and
numpy's QR of an 18×12 matrix alone, a yardstick of the machine's numpy call overhead
(the ≤ 30 µs target was set where this cost ~17 µs).
Run: ``.venv/bin/python bench/bench_controller.py [ticks]``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ldog_common.robot_model import load_robot
from ldog_control.control_law import ControlLaw, ControllerConfig
from ldog_control.inverse_dynamics import FloatingBaseID, reference_qr, stance_rows

DEFAULT_TICKS = 20000
WARMUP = 500
SEED = 7
SPREAD = 0.2
P99 = 99.0
NS_PER_US = 1e3


def _time(fn: Callable[[], object], ticks: int) -> tuple[float, float]:
    """(median, p99) µs of one call of ``fn``."""
    for _ in range(WARMUP):
        fn()
    samples = np.empty(ticks)
    clock = time.perf_counter_ns
    for i in range(ticks):
        t0 = clock()
        fn()
        samples[i] = clock() - t0
    samples /= NS_PER_US
    return float(np.median(samples)), float(np.percentile(samples, P99))


def main(argv: list[str] | None = None) -> dict[str, tuple[float, float]]:
    args = sys.argv[1:] if argv is None else argv
    ticks = int(args[0]) if args else DEFAULT_TICKS
    robot = load_robot()
    model = robot.model
    rng = np.random.default_rng(SEED)
    q = pin.integrate(model, robot.q_nominal, SPREAD * rng.standard_normal(model.nv))
    v = SPREAD * rng.standard_normal(model.nv)
    q_d = pin.integrate(model, q, SPREAD * 0.1 * rng.standard_normal(model.nv))
    v_d = v + 0.01 * rng.standard_normal(model.nv)
    a_d = rng.standard_normal(model.nv)
    F_m = rng.standard_normal((4, 3))
    four = np.ones(4, dtype=bool)
    three = np.array([True, True, False, True])

    law = ControlLaw(robot, ControllerConfig.from_params({"variant": "LG-F/ID"}))
    law_kkt = ControlLaw(robot, ControllerConfig.from_params({"variant": "LG-F/ID", "id_method": "kkt"}))
    ident = FloatingBaseID(robot)
    ident_kkt = FloatingBaseID(robot, "kkt")
    data = robot.data()
    rows4 = stance_rows(four)

    def literal_qr():
        b = pin.rnea(model, data, q, v, a_d)
        J = ident.foot_jacobians(q)
        return reference_qr(b, J[rows4])

    frames = robot.foot_frames
    J_T = ident.foot_jacobians(q).T.copy()
    kkt = np.zeros((model.nv + 12, model.nv + 12))
    rhs = np.zeros(model.nv + 12)
    tau_full = np.zeros(model.nv)

    def textbook_kkt():
        M = pin.crba(model, data, q)
        h = pin.nonLinearEffects(model, data, q, v)
        pin.computeJointJacobians(model, data, q)
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        J = np.vstack([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3] for f in frames])
        drift = np.concatenate([pin.getFrameClassicalAcceleration(model, data, f, pin.LOCAL_WORLD_ALIGNED).linear
                                for f in frames])
        kkt[:model.nv, :model.nv] = np.triu(M) + np.triu(M, 1).T
        kkt[:model.nv, model.nv:] = J.T
        kkt[model.nv:, :model.nv] = J
        rhs[:model.nv] = tau_full - h
        rhs[model.nv:] = -drift
        return np.linalg.solve(kkt, rhs)

    rows = {
        "control law LG-F/ID, 4 feet, QR (default)": lambda: law.compute(q, v, q_d, v_d, a_d, four, F_m),
        "control law LG-F/ID, 3 feet, QR (default)": lambda: law.compute(q, v, q_d, v_d, a_d, three, F_m),
        "control law LG-F/ID, 4 feet, KKT": lambda: law_kkt.compute(q, v, q_d, v_d, a_d, four, F_m),
        "FloatingBaseID.compute, 4 feet, QR": lambda: ident.compute(q, v, a_d, four),
        "FloatingBaseID.compute, 4 feet, KKT": lambda: ident_kkt.compute(q, v, a_d, four),
        "pinocchio.rnea alone (floor)": lambda: pin.rnea(model, data, q, v, a_d),
        "literal eq. 3-4-7, numpy QR, 4 feet": literal_qr,
        "textbook KKT FD (crba + M solve), 4 feet": textbook_kkt,
        "yardstick: numpy.linalg.qr(18×12) alone": lambda: np.linalg.qr(J_T, mode="complete"),
    }
    results = {name: _time(fn, ticks) for name, fn in rows.items()}
    floor = results["pinocchio.rnea alone (floor)"][0]
    law_median = results["control law LG-F/ID, 4 feet, QR (default)"][0]
    print(f"{ticks} ticks each; µs per call")
    print(f"{'':44s} {'median':>8s} {'p99':>8s} {'/rnea':>7s} {'/law':>7s}")
    for name, (median, p99) in results.items():
        print(f"{name:44s} {median:8.1f} {p99:8.1f} {median / floor:7.1f} {median / law_median:7.2f}")
    return results


if __name__ == "__main__":
    main()
