"""Waiting for a late touch-down (``ldog_control.touchdown``): the plan clock and its time scaling."""

from __future__ import annotations

import numpy as np
import pytest

from ldog_common.task_space import TaskTarget
from ldog_control.touchdown import TouchdownParams, TouchdownWait, scaled
from msg_defs.errors import ConfigError

DT = 0.001
PARAMS = TouchdownParams(enabled=True, grace_time=0.02, search_speed=0.05, max_depth=0.03, max_wait=0.8,
                         ramp_time=0.1)


def _target(s: float) -> TaskTarget:
    """Body x = s^3, foot 0 z = sin(s): a target sampled at plan time s, derivatives in s."""
    body = np.array([s ** 3, 0.0, 0.2])
    v, a = np.array([3 * s * s, 0.0, 0.0]), np.array([6 * s, 0.0, 0.0])
    feet = np.zeros((4, 3))
    vf, af = np.zeros((4, 3)), np.zeros((4, 3))
    feet[0, 2], vf[0, 2], af[0, 2] = np.sin(s), np.cos(s), -np.sin(s)
    return TaskTarget(s, body, v, a, np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3), feet, vf, af,
                      np.ones(4, dtype=bool))


def _run(late_from: float, late_to: float, t_end: float = 1.0):
    """Foot 0 planned to touch down at plan time 0.3 s, loaded only from sim time ``late_to``."""
    wait = TouchdownWait(PARAMS, 4)
    wait.reset(0.0, 0.0)
    ts = np.arange(0.0, t_end, DT)
    rows = []
    for t in ts:
        s = wait.advance(t)
        awaiting = s >= 0.3 and t < late_to
        wait.update(t, 0, True, awaiting, s - 0.3)
        target, stance = wait.apply(_target(s), t)
        rows.append((s, wait.rate, target, stance.copy(), list(wait.late)))
    return ts, rows, wait


def test_clock_halts_while_late_and_resumes():
    ts, rows, wait = _run(0.3, 1.0, t_end=1.4)
    s = np.array([r[0] for r in rows])
    rate = np.array([r[1] for r in rows])
    late = np.array([r[4][0] for r in rows])
    first_late = ts[late.argmax()]
    assert first_late == pytest.approx(0.32, abs=2 * DT)  # after the grace time
    assert rate[ts < first_late].min() == 1.0
    assert rate[(ts > first_late + PARAMS.ramp_time + DT) & (ts < 1.0)].max() == 0.0  # halted
    assert rate[-1] == 1.0 and wait.waits == 1
    # the clock is the integral of the rate (trapezoid), and lost exactly the paused time
    np.testing.assert_allclose(np.diff(s), 0.5 * (rate[1:] + rate[:-1]) * DT, atol=1e-12)
    assert ts[-1] - s[-1] == pytest.approx(wait.paused_time, abs=1e-12)
    # while late the foot is out of the contact set and searches down, by at most max_depth
    stance0 = np.array([r[3][0] for r in rows])
    assert not stance0[late].any() and stance0[~late].all()
    dz = np.array([r[2].p_W_feet[0, 2] - np.sin(r[0]) for r in rows])
    assert dz[late].min() == pytest.approx(-PARAMS.max_depth)
    k = np.flatnonzero(late)[5]
    assert dz[k] == pytest.approx(-PARAMS.search_speed * (ts[k] - first_late))


def test_scaled_target_derivatives_match_finite_differences():
    _, rows, _ = _run(0.3, 0.6)
    x = np.array([r[2].p_W_body[0] for r in rows])
    v = np.array([r[2].v_W_body[0] for r in rows])
    a = np.array([r[2].a_W_body[0] for r in rows])
    # central differences in sim time of the position actually commanded
    v_fd = (x[2:] - x[:-2]) / (2 * DT)
    a_fd = (x[2:] - 2 * x[1:-1] + x[:-2]) / DT ** 2
    # the rate is piecewise linear: skip the ticks next to those where its slope jumps
    kink = np.abs(np.diff(np.array([r[1] for r in rows]), 2)) > 1e-9
    smooth = ~(kink | np.roll(kink, 1) | np.roll(kink, -1))
    assert smooth.sum() > 0.9 * len(smooth)
    np.testing.assert_allclose(v[1:-1][smooth], v_fd[smooth], atol=1e-4)  # O(DT^2) of the differences
    np.testing.assert_allclose(a[1:-1][smooth], a_fd[smooth], atol=1e-3)


def test_scaled_is_identity_at_full_rate():
    target = _target(0.4)
    assert scaled(target, 1.0, 0.0) is target


def test_given_up_after_max_wait():
    _, rows, _ = _run(0.3, 10.0, t_end=1.5)
    late = np.array([r[4][0] for r in rows])
    assert late.any() and not late[-1]  # late for max_wait, then given up on
    assert np.count_nonzero(late) * DT == pytest.approx(PARAMS.max_wait, abs=2 * DT)
    assert rows[-1][1] == 1.0


def test_params_are_checked():
    with pytest.raises(ConfigError, match="touchdown_search_speed"):
        TouchdownParams(search_speed=0.0)
    with pytest.raises(ConfigError, match="touchdown_ramp_time"):
        TouchdownParams(ramp_time=-1.0)


@pytest.mark.slow
def test_a_step_down_from_an_unperceived_box_waits_for_the_foot():
    """Table I, LG-F/ID, 5 cm, seed 0, with ``blocked_touchdown`` off: the front foot comes down past the
    box, its lower leg on the box's far edge, and is still in the air at its planned touch-down. The plan's
    clock waits (it lags sim time by the time lost) and the foot, left out of the contact set, comes down to
    the ground. (With ``blocked_touchdown`` on, the default, the hanging foot counts as touched down.)"""
    from ldog_sim.sim_config import SimConfig
    from ldog_tools.bringup.batch import planner_params_with, run_walk
    from ldog_tools.experiments.experiment_config import ExperimentConfig
    from ldog_tools.experiments.experiment_trials import Trial, trial_spec

    spec = trial_spec(Trial("table1", "LG-F/ID", 0, height_cm=5.0), ExperimentConfig.load())
    rec = run_walk(SimConfig(**spec["sim"]), "LG-F/ID", goal=tuple(spec["goal"]),
                   planner_params=planner_params_with(spec["planner"]), time_limit=7.0,
                   controller_overrides={"touchdown_wait": True,  # off by default (config/controller.yaml)
                                         "blocked_touchdown": False})
    lost = (rec.t - rec.plan_start) - rec.plan_t
    assert np.all(np.diff(lost) >= -1e-9)  # the plan never runs ahead of sim time
    assert lost[-1] > 0.05, lost[-1]
    waiting = np.flatnonzero(np.diff(lost) > 0.5 * np.diff(rec.t))  # ticks at less than half rate
    assert len(waiting), "no wait"
    print(f"plan waited {lost[-1]:.2f} s over {len(waiting)} ticks; outcome {rec.outcome}")
