"""An obstacle that enters the world on approach, and trials that share the walk up to it.

``SimConfig.obstacle_reveal_distance``: the box is added to the PyBullet world when a robot
link first comes within that distance of its reveal volume. Checked against the box being
there from the start (the same first contact, the walk before it bit for bit), and that
nothing before the reveal depends on the height. ``shared_prefix.run_trial_group`` forks at
the reveal; each trial's result must equal that trial run alone, number for number.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from ldog_sim.physics import LittleDogSim
from ldog_sim.sim_config import SimConfig
from ldog_tools.bringup.batch import planner_params_with, run_walk
from ldog_tools.experiments.experiment_config import ExperimentConfig
from ldog_tools.experiments.experiment_trials import Trial, run_trial, trial_spec
from ldog_tools.experiments.shared_prefix import group_key, run_trial_group, share_groups
from msg_defs.errors import SimulationError

CONTROLLER = "MG-PD"
GROUP_HEIGHTS = (1.0, 6.0, 7.0)
"""cm: seed 0 reaches the goal over the 1 cm box and falls over the 6 and 7 cm boxes, at different ticks."""
TIME_LIMIT = 2.7
"""s of sim time: past the first contact with the 6 and 7 cm boxes (2.43 and 2.41 s) in seed 0."""
REVEAL_DISTANCE = 0.03


def _spec(height_cm: float, controller: str = CONTROLLER, cfg: ExperimentConfig | None = None) -> dict:
    return trial_spec(Trial("table1", controller, 0, height_cm=height_cm), cfg or ExperimentConfig.load())


def _walk(sim_config: SimConfig, spec: dict, on_reveal=None):
    """The trial's walk (Table I's swing clearance) for ``TIME_LIMIT`` s."""
    return run_walk(sim_config, spec["trial"]["controller"], goal=tuple(spec["goal"]), time_limit=TIME_LIMIT,
                    planner_params=planner_params_with(spec["planner"]), on_reveal=on_reveal)


@pytest.mark.slow
def test_a_revealed_box_is_met_as_one_that_was_there_from_the_start():
    spec = _spec(5.0)
    revealed = replace(SimConfig(**spec["sim"]), obstacle_reveal_distance=REVEAL_DISTANCE)
    always = replace(revealed, obstacle_reveal_distance=0.0)
    a, b = _walk(revealed, spec), _walk(always, spec)
    assert b.obstacle_revealed_tick == 0
    assert 0 < a.obstacle_revealed_tick, "the box enters during the walk"
    assert a.obstacle_contacts and b.obstacle_contacts
    t_first = a.obstacle_contacts[0][0]
    assert t_first == b.obstacle_contacts[0][0], "the first contact comes on the same tick"
    assert a.t[a.obstacle_revealed_tick] < t_first
    before = a.t < t_first
    # bit for bit up to the first contact, though the box entered the world more than 0.1 s earlier
    np.testing.assert_array_equal(a.q[before], b.q[before])
    # a row's torque is what the servo applied over the tick after its state: the last row before the
    # contact already holds the contact's physics steps
    whole_tick_before = np.append(before[1:], False)
    np.testing.assert_array_equal(a.tau[whole_tick_before], b.tau[whole_tick_before])
    print(f"revealed at tick {a.obstacle_revealed_tick}, first contact at {t_first:.3f} s")


@pytest.mark.slow
def test_nothing_before_the_reveal_depends_on_the_height_and_a_changed_height_takes_over():
    spec1, spec5 = _spec(1.0), _spec(5.0)
    ticks = {}

    def stop_there(height_m):
        def hook(sim):
            ticks[height_m] = sim._tick
            sim.set_obstacle_height(height_m)
        return hook

    low = _walk(SimConfig(**spec1["sim"]), spec1)
    high = _walk(SimConfig(**spec5["sim"]), spec5)
    switched = _walk(SimConfig(**spec1["sim"]), spec1, on_reveal=stop_there(spec5["sim"]["obstacle_height"]))
    k = low.obstacle_revealed_tick
    assert k == high.obstacle_revealed_tick, "the reveal volume does not depend on the height"
    np.testing.assert_array_equal(low.q[:k + 1], high.q[:k + 1])
    assert not np.array_equal(low.q, high.q[:len(low.q)]), "the heights differ after the reveal"
    assert ticks and switched.obstacle_revealed_tick == k
    # the 1 cm walk given the 5 cm box at the reveal is the 5 cm walk
    assert len(switched.q) == len(high.q)
    np.testing.assert_array_equal(switched.q, high.q)
    np.testing.assert_array_equal(switched.tau, high.tau)


def test_set_obstacle_height_is_refused_once_the_box_is_there():
    spec = _spec(3.0)
    with LittleDogSim(replace(SimConfig(**spec["sim"]), obstacle_reveal_distance=0.0)) as sim:
        with pytest.raises(SimulationError, match="obstacle_reveal_distance"):
            sim.set_obstacle_height(0.02)
    with LittleDogSim(SimConfig(**spec["sim"])) as sim:
        with pytest.raises(SimulationError, match="> 0"):
            sim.set_obstacle_height(0.0)


def test_groups_are_the_heights_of_one_controller_and_seed():
    cfg = ExperimentConfig.load()
    trials = [Trial("table1", c, s, height_cm=h) for c in ("HG-PD", "LG-ID") for s in (0, 1) for h in (0, 2, 5)]
    groups = share_groups(trials, cfg, "inprocess")
    assert sorted(len(g) for g in groups) == [1] * 4 + [2] * 4  # 0 cm: no box, nothing to share
    for g in groups:
        assert len({(t.controller, t.seed) for t in g}) == 1
    assert all(len(g) == 1 for g in share_groups(trials, cfg, "processes"))
    assert group_key(_spec(2.0)) == group_key(_spec(5.0)) != group_key(_spec(5.0, "LG-ID"))


@pytest.mark.slow
@pytest.mark.parametrize("fall_height", [None, 0.5])
def test_a_group_gives_each_trial_the_result_it_has_alone(tmp_path, fall_height):
    """Forked at the reveal (three heights), or all ending before it (a fall at once: fall_height 0.5 m)."""
    cfg = ExperimentConfig.load()
    if fall_height is not None:
        cfg = replace(cfg, sim=cfg.sim.with_params({"fall_height": fall_height}))
    group = [Trial("table1", CONTROLLER, 0, height_cm=h) for h in GROUP_HEIGHTS]
    shared = run_trial_group(group, cfg, tmp_path / "group", bags=True)
    for trial in group:
        alone = run_trial(trial, cfg, tmp_path / "alone", bags=True)
        got = shared[trial.trial_id]
        assert isinstance(got, dict), got
        for key in ("spec", "outcome", "numbers", "ticks", "obstacle_revealed_tick"):
            assert got[key] == alone[key], key
        assert got["shared_prefix"]["trials"] == len(group)
        with np.load(tmp_path / "group" / got["bag"]) as a, np.load(tmp_path / "alone" / alone["bag"]) as b:
            for name in b.files:
                np.testing.assert_array_equal(a[name], b[name])
        stored = json.loads((tmp_path / "group" / "trials" / f"{trial.trial_id}.json").read_text())
        assert stored["numbers"] == got["numbers"]
    outcomes = {shared[t.trial_id]["ticks"] for t in group}
    if fall_height is None:
        assert all(shared[t.trial_id]["obstacle_revealed_tick"] > 0 for t in group)
        assert len(outcomes) == len(group), "the heights end differently"
    else:
        assert all(shared[t.trial_id]["obstacle_revealed_tick"] is None for t in group)
        assert outcomes == {shared[group[0].trial_id]["ticks"]}
