"""ldog_experiment: the --quick Table I sweep (structure, resume, a finding), tracking, merge, model error.

The quick sweep (3 controllers x 3 heights x 1 trial) runs once per module, in two halves
as a resumed sweep would: ``--shard 0/2`` first, then the whole sweep, which must compute
only the trials the first half did not.
"""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from ldog_sim.sim_config import SimConfig
from ldog_tools.analysis.metrics import feedforward_share
from ldog_tools.experiments.experiment import main
from ldog_tools.experiments.experiment_config import CM, ExperimentConfig
from ldog_tools.experiments.experiment_tables import TABLE1_COLUMNS
from ldog_tools.experiments.experiment_trials import Trial, trial_spec
from ldog_tools.experiments.model_error import perturbed_robot
from msg_defs.errors import ConfigError
from msg_defs.resources import config_path

SUMMARY = re.compile(r"table1: (\d+) trials \((\d+) computed, (\d+) kept, (\d+) failed\)")
SWEEP_TIMEOUT = 600.0
PNG_MAGIC = b"\x89PNG"
AFTER_FALL_TOLERANCE = 0.005
"""m: distance difference allowed between two bags of the same fall (they stop at different ticks)."""
AFTER_FALL_TIME = 0.5
"""s: ... and sim-time difference."""


def _run(*args: str) -> str:
    done = subprocess.run([sys.executable, "-m", "ldog_tools.experiments.experiment", *args], capture_output=True,
                          text=True, timeout=SWEEP_TIMEOUT, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def _counts(stdout: str) -> tuple[int, int, int, int]:
    m = SUMMARY.search(stdout)
    assert m, stdout
    return tuple(int(x) for x in m.groups())


@pytest.fixture(scope="module")
def cfg() -> ExperimentConfig:
    return ExperimentConfig.load()


@pytest.fixture(scope="module")
def sweep(tmp_path_factory, cfg):
    out = tmp_path_factory.mktemp("table1")
    first = _run("table1", "--quick", "--shard", "0/2", "--jobs", "2", "--out", str(out))
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "trials").glob("*.json")}
    second = _run("table1", "--quick", "--jobs", "2", "--out", str(out))
    results = [json.loads(p.read_text()) for p in sorted((out / "trials").glob("*.json"))]
    return {"out": out, "first": _counts(first), "second": _counts(second), "stamps": stamps, "results": results}


@pytest.mark.slow
def test_resume_recomputes_nothing_finished(sweep, cfg):
    q = cfg.quick
    total = len(q.controllers) * len(q.heights_cm) * q.trials
    half = (total + 1) // 2  # shard 0/2 takes trials 0, 2, 4, ...
    assert sweep["first"] == (half, half, 0, 0)
    assert sweep["second"] == (total, total - half, half, 0)
    out = sweep["out"]
    assert {p.name: p.stat().st_mtime_ns for p in (out / "trials").glob("*.json")
            if p.name in sweep["stamps"]} == sweep["stamps"]  # finished files untouched
    assert len(sweep["results"]) == total and len(list((out / "bags").glob("*.npz"))) == total


@pytest.mark.slow
def test_table1_files(sweep, cfg):
    out, q = sweep["out"], cfg.quick
    records = json.loads((out / "table1.json").read_text())
    assert all(tuple(r) == TABLE1_COLUMNS for r in records)
    assert {(r["controller"], r["height_cm"]) for r in records} == {(c, float(h)) for c in q.controllers
                                                                     for h in q.heights_cm}
    with open(out / "table1.csv") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == TABLE1_COLUMNS and len(rows) == len(records)
    # the table against the trial files themselves (passes = outcome 'goal', errors = the trial's)
    by_cell = {(r["spec"]["trial"]["controller"], r["spec"]["trial"]["height_cm"]): r for r in sweep["results"]}
    for rec in records:
        trial = by_cell[(rec["controller"], rec["height_cm"])]
        assert rec["trials"] == 1 and rec["passes"] == int(trial["outcome"] == "goal")
        assert rec["foothold_error_mm_mean"] == pytest.approx(trial["numbers"]["foothold_error_mm_mean"])
    # Table I, then distance walked, then the falls by first contact with the obstacle
    table_i, distances, failures = (out / "table1.md").read_text().split("\n\n**")
    md = table_i.splitlines()
    header = next(line for line in md if line.startswith("| obstacle"))
    assert [c.strip() for c in header.strip("|").split("|")][1:] == [c for c in q.controllers]  # paper's order
    body = [line for line in md if re.match(r"\| \d+ cm \|", line)]
    assert len(body) == len(q.heights_cm) and all(set(c.strip()) <= {"P", "F"} for line in body
                                                   for c in line.strip("|").split("|")[1:])
    assert any(line.startswith("| avg. foothold error (mm)") for line in md)
    lg_pd = next(line for line in distances.splitlines() if line.startswith(f"| {q.heights_cm[0]:g} cm"))
    cells = [c.strip() for c in lg_pd.strip("|").split("|")]
    d = _cell(sweep, "LG-PD", float(q.heights_cm[0]))["numbers"]["distance_m"]
    assert cells[1 + q.controllers.index("LG-PD")] == f"{d:.3f}"
    assert (out / "table1.png").read_bytes()[:4] == PNG_MAGIC
    falls = [r for r in sweep["results"] if r["spec"]["trial"]["height_cm"] and r["outcome"] == "fell"]
    assert falls and all(r["numbers"]["failure_mode"] for r in falls)
    counted = sum(int(c) for line in failures.splitlines()[4:] if not line.startswith("| median")
                  for c in line.strip("|").split("|")[1:] if c.strip())
    assert counted == len(falls), failures


HOST_ERROR_RATIO = 2.5
"""MG-PD's flat foothold error with ``servo: host`` is at least this many times the on-board servo's
(seed 0: 7.8 against 1.5 mm; seed 1: 6.2 against 2.2 mm)."""
ID_ERROR_RATIO = 2.0
"""Without an obstacle LG-F/ID's mean foothold error is at most 1/this of LG-PD's (measured 3.1 on the
--quick sweep's seed 0, 2.6 over the 8 flat evaluation seeds, docs/results.md)."""


def _cell(sweep, controller: str, height: float) -> dict:
    return next(r for r in sweep["results"] if r["spec"]["trial"]["controller"] == controller
                and r["spec"]["trial"]["height_cm"] == height)


@pytest.mark.slow
def test_findings_low_gains_need_inverse_dynamics(sweep, cfg):
    """Paper Sec. V: with LG, PD cannot track well enough to walk, and ID makes low gains usable.

    Measured here (docs/results.md, the on-board servo): LG-F/ID reaches the goal on flat ground in
    every Table I and evaluation seed and passes 1-3 cm in every seed. LG-PD does walk here (flat:
    9 of 10 Table I seeds, 5 of 8 evaluation seeds), which the paper's cannot, but with about three
    times LG-F/ID's foothold error. Seed 0 (the --quick sweep): LG-F/ID reaches the goal at every
    height, takes at least as many steps as LG-PD (which falls at 1 cm) and, without an obstacle,
    lands its feet ID_ERROR_RATIO times nearer the plan.
    """
    seen, errors = [], {"LG-F/ID": [], "LG-PD": []}
    for h in cfg.quick.heights_cm:
        lg_fid, lg_pd = (_cell(sweep, c, float(h)) for c in ("LG-F/ID", "LG-PD"))
        n_fid, n_pd = lg_fid["numbers"], lg_pd["numbers"]
        seen.append(f"{h} cm: LG-PD {lg_pd['outcome']} after {n_pd['steps_evaluated']} touch-downs, "
                    f"{n_pd['distance_m']:.3f} m, {n_pd['foothold_error_mm_mean']:.2f} mm; LG-F/ID "
                    f"{lg_fid['outcome']} after {n_fid['steps_evaluated']} touch-downs, {n_fid['distance_m']:.3f} m, "
                    f"{n_fid['foothold_error_mm_mean']:.2f} mm")
        assert lg_fid["outcome"] == "goal", seen
        assert n_fid["steps_evaluated"] >= n_pd["steps_evaluated"], seen
        errors["LG-F/ID"].append(n_fid["foothold_error_mm_mean"])
        errors["LG-PD"].append(n_pd["foothold_error_mm_mean"])
    # with the same low gains, ID is what makes the feet land where planned (0 cm: both
    # touch-down sets are before any obstacle)
    assert ID_ERROR_RATIO * errors["LG-F/ID"][0] <= errors["LG-PD"][0], errors
    print("\n".join(seen), errors)


@pytest.mark.slow
def test_findings_mg_pd_walks_with_the_onboard_servo(cfg, tmp_path):
    """Paper Sec. V: with MG, PD alone still fulfils the task pretty well. Measured (docs/results.md,
    flat ground, 8 evaluation seeds): with the on-board servo (HG K_P 48, MG 24) MG-PD reaches the
    goal in 8 of 8 with 1.9 mm mean foothold error. With ``servo: host`` (the whole torque every 2 ms,
    HG K_P 16, MG 8), on seed 0, the same Table I trial, it reaches the goal too, but with 7.8 mm
    against 1.5 mm (HOST_ERROR_RATIO)."""
    from ldog_tools.experiments.experiment_trials import run_trial

    trial = Trial("table1", "MG-PD", 0, height_cm=0.0)
    runs = {servo: run_trial(trial, replace(cfg, trial=replace(cfg.trial, servo=servo)), tmp_path / servo, bags=False)
            for servo in ("host", "onboard")}
    err = {servo: r["numbers"]["foothold_error_mm_mean"] for servo, r in runs.items()}
    seen = {servo: f"{r['outcome']} after {r['numbers']['distance_m']:.3f} m, {err[servo]:.2f} mm"
            for servo, r in runs.items()}
    assert runs["onboard"]["outcome"] == "goal", seen
    assert err["host"] >= HOST_ERROR_RATIO * err["onboard"], seen
    assert runs["host"]["spec"]["sim"]["control_period"] == 0.002 and runs["host"]["spec"]["servo"] == "host"
    assert runs["onboard"]["spec"]["sim"]["control_period"] == 0.01 and runs["onboard"]["spec"]["servo"] == "onboard"
    print(seen)


@pytest.mark.slow
def test_tracking_from_bags(sweep, tmp_path, capsys):
    """Fig. 5 numbers from the bags: LG-F/ID's command is mostly feed-forward; PD has none."""
    out = sweep["out"]
    lg = _cell(sweep, "LG-F/ID", float(ExperimentConfig.load().quick.heights_cm[0]))
    hg = _cell(sweep, "HG-PD", float(ExperimentConfig.load().quick.heights_cm[0]))
    shares = {}
    for name, rec in (("lg", lg), ("hg", hg)):
        assert main(["tracking", "--bag", str(out / rec["bag"]), "--out", str(tmp_path / name)]) == 0
        shares[name] = json.loads((tmp_path / name / "tracking.json").read_text())["feedforward_share"]
        assert (tmp_path / name / "tracking.png").read_bytes()[:4] == PNG_MAGIC
    assert shares["lg"] > 0.5 and shares["hg"] == 0.0, shares
    # the bag holds the trial's arrays: its ticks, and the trial's own share over all of them (float32)
    with np.load(out / lg["bag"]) as f:
        assert f["q"].shape == (lg["ticks"], 19)
        tau, ff = f["tau"].astype(float), f["tau_ff"].astype(float)
    assert feedforward_share(ff, tau - ff) == pytest.approx(lg["numbers"]["feedforward_share"], rel=1e-4)


@pytest.mark.slow
def test_merge_of_one_folder_reproduces_the_table(sweep, tmp_path):
    assert main(["merge", str(sweep["out"]), "--out", str(tmp_path)]) == 0
    assert json.loads((tmp_path / "table1.json").read_text()) == json.loads((sweep["out"] / "table1.json").read_text())
    assert len(list((tmp_path / "trials").glob("*.json"))) == len(sweep["results"])


def test_variation_is_paired_and_in_range(cfg):
    a, b = (trial_spec(Trial("table1", c, 3, height_cm=2.0), cfg) for c in ("HG-PD", "LG-F/ID"))
    assert a["sim"] == b["sim"] and a["goal"] == b["goal"]  # same seed: same obstacle, start, friction, noise seed
    c = trial_spec(Trial("table1", "HG-PD", 4, height_cm=2.0), cfg)
    assert c["sim"]["obstacle_x"] != a["sim"]["obstacle_x"] and c["sim"]["seed"] == 4
    v, g = cfg.variation, cfg.trial
    for s in (a, c):
        assert abs(s["sim"]["obstacle_x"] - g.obstacle_x) <= v.obstacle_x_jitter
        assert abs(s["sim"]["obstacle_y"] - g.obstacle_y) <= v.obstacle_y_jitter
        assert s["sim"]["obstacle_height"] == pytest.approx(2.0 * CM)
        assert 0.0 < abs(s["sim"]["start_yaw"]) <= v.start_yaw_jitter
        assert s["goal"][0] == pytest.approx(g.obstacle_x + g.body_length + g.goal_margin)
    # the front feet start `approach` (within the jitters) before the obstacle's near edge
    from ldog_tools.experiments.experiment_trials import front_foot_offset

    gap = a["sim"]["obstacle_x"] - 0.025 - (a["sim"]["start_x"] + front_foot_offset())
    assert abs(gap - g.approach) <= v.obstacle_x_jitter + v.start_x_jitter + 1e-12


def test_sim_params_reach_every_trial_and_only_what_they_name(cfg):
    damped = replace(cfg, sim=cfg.sim.with_params({"joint_damping": 0.02, "latency_ticks": 1}))
    for trial in (Trial("table1", "MG-PD", 1, height_cm=1.0), Trial("terrains", "HG-PD", 0, course="steps")):
        plain, spec = trial_spec(trial, cfg), trial_spec(trial, damped)
        assert plain["sim"]["joint_damping"] == 0.0 and spec["sim"]["joint_damping"] == 0.02
        assert spec["sim"]["latency_ticks"] == 1
        changed = {k for k in spec["sim"] if spec["sim"][k] != plain["sim"][k]}
        assert changed == {"joint_damping", "latency_ticks"}  # the trial's own variation is untouched
        assert SimConfig(**spec["sim"]).joint_damping == 0.02


def test_table1_swing_clearance_reaches_both_runners_and_only_table1(cfg):
    """Table I walks swing over the box (table1.swing_clearance); other experiments keep the
    planner's default. The in-process runner and the ROS planner node get the same value."""
    from ldog_tools.bringup.batch import default_planner_params, planner_params_with
    from ldog_tools.bringup.walk import WalkOptions

    clearance = cfg.table1.swing_clearance
    assert clearance != default_planner_params().swing.clearance  # else this test proves nothing
    spec = trial_spec(Trial("table1", "LG-F/ID", 0, height_cm=3.0), cfg)
    assert spec["planner"] == {"clearance": clearance}
    assert planner_params_with(spec["planner"]).swing.clearance == clearance
    assert trial_spec(Trial("terrains", "LG-F/ID", 0, course="steps"), cfg)["planner"] == {}
    assert trial_spec(Trial("mismatch", "LG-ID", 0, height_cm=0.0), cfg)["planner"] == {}
    opts = WalkOptions(planner_overrides=spec["planner"], report=False)
    assert opts.planner_params()["clearance"] == clearance
    other = replace(cfg, table1=replace(cfg.table1, swing_clearance=0.03))
    assert trial_spec(Trial("table1", "LG-F/ID", 0, height_cm=3.0), other)["planner"] == {"clearance": 0.03}
    with pytest.raises(ConfigError, match="swing_clearance"):
        replace(cfg.table1, swing_clearance=0.5)
    with pytest.raises(ConfigError, match="clearence"):
        WalkOptions(planner_overrides={"clearence": 0.05}, report=False)


@pytest.mark.parametrize("error", [-0.3, 0.15, 0.3])
def test_model_error_scales_mass_and_moves_com(robot, error):
    offset = np.array([0.01, -0.005, 0.0])
    bad = perturbed_robot(robot, error, offset)
    assert bad.total_mass == pytest.approx((1 + error) * robot.total_mass, rel=1e-12)
    q = robot.q_nominal
    com_true = pin.centerOfMass(robot.model, robot.data(), q)
    com_bad = pin.centerOfMass(bad.model, bad.data(), q)
    trunk = robot.model.inertias[1].mass
    np.testing.assert_allclose(com_bad - com_true, trunk * offset / robot.total_mass, atol=1e-12)
    for j in range(2, robot.model.njoints):  # every leg link's rotational inertia scaled, COM kept
        np.testing.assert_allclose(bad.model.inertias[j].inertia, (1 + error) * robot.model.inertias[j].inertia)
        np.testing.assert_allclose(bad.model.inertias[j].lever, robot.model.inertias[j].lever)
    assert robot.total_mass == pytest.approx(pin.computeTotalMass(robot.model))  # the true model is untouched


def test_model_error_refuses_bad_values(robot):
    with pytest.raises(ConfigError, match=r"scale_error=-1\.0"):
        perturbed_robot(robot, -1.0)
    with pytest.raises(ConfigError, match="com_offset_B"):
        perturbed_robot(robot, 0.0, (0.5, 0.0, 0.0))


@pytest.mark.parametrize(("argv", "needle"), [
    (["table1", "--shard", "2/2"], "--shard '2/2'"),
    (["table1", "--controllers", "XG-PD"], "XG-PD"),
    (["table1", "--heights", "1,12"], "12"),
    (["table1", "--trials", "2", "--seeds", "0-3"], "not both"),
    (["push", "--jobs", "0"], "--jobs=0"),
    (["table1", "--sim-param", "joint_damping=2"], "joint_damping=2.0 is out of range [0, 1]"),
    (["table1", "--sim-param", "seed=3"], "['seed'] are set by each trial"),
    (["table1", "--sim-param", "joint_dampin=0.1"], "unknown simulator parameters ['joint_dampin']"),
    (["table1", "--sim-param", "joint_damping"], "key=value"),
])
def test_bad_input_is_one_line_and_exit_2(argv, needle, tmp_path, capsys):
    assert main([*argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not (tmp_path / "trials").exists()  # nothing ran


def test_config_refuses_unknown_keys(tmp_path, cfg):
    text = config_path("experiments").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("approach:", "aproach:"))
    with pytest.raises(ConfigError, match="aproach"):
        ExperimentConfig.load(str(bad))


@pytest.mark.slow
@pytest.mark.ros
def test_ros_runners_agree_and_record_a_bag(tmp_path, cfg):
    """One short trial (LG-PD falls within seconds, after its left front foot touched the 2 cm box)
    as separate node processes and composed: the same lockstep messages, so the same numbers from
    their MCAP bags (the obstacle contacts from SimStatus); in-process (no ROS) runs the same cores
    and falls too, after the same first contact."""
    results = {}
    for runner in ("processes", "composed", "inprocess"):
        out = tmp_path / runner
        _run("table1", "--controllers", "LG-PD", "--heights", "2", "--trials", "1", "--jobs", "1",
             "--runner", runner, "--out", str(out))
        (result_file,) = (out / "trials").glob("*.json")
        results[runner] = json.loads(result_file.read_text())
        assert results[runner]["runner"] == runner
    sep, com = results["processes"], results["composed"]
    assert sep["outcome"] == com["outcome"] == results["inprocess"]["outcome"] == "fell"
    assert sep["ticks"] == com["ticks"]  # the monitor saw the fall on the same tick
    assert sep["numbers"]["foothold_error_mm_mean"] == pytest.approx(com["numbers"]["foothold_error_mm_mean"],
                                                                     abs=1e-9)
    # the bags run on for a few ticks after the fall until the nodes are stopped, by wall-clock
    # timing, so the numbers over the whole bag agree only to the motion of those ticks
    assert sep["numbers"]["distance_m"] == pytest.approx(com["numbers"]["distance_m"], abs=AFTER_FALL_TOLERANCE)
    assert sep["numbers"]["sim_time_s"] == pytest.approx(com["numbers"]["sim_time_s"], abs=AFTER_FALL_TIME)
    first = {r: results[r]["numbers"]["obstacle_first_contact"] for r in results}
    assert first["processes"] is not None and len(set(first.values())) == 1, first
    assert sep["numbers"]["obstacle_first_contact_s"] == com["numbers"]["obstacle_first_contact_s"]
    modes = {r["numbers"]["failure_mode"] for r in (sep, com, results["inprocess"])}
    assert modes == {first["processes"].split(" ", 1)[1]}, modes  # "lf foot on ..." -> "foot on ..."
    bag = tmp_path / "processes" / sep["bag"]
    assert (bag / "metadata.yaml").is_file() and list(bag.glob("*.mcap"))


def test_ros_runners_refuse_in_process_only_experiments(tmp_path, capsys):
    assert main(["mismatch", "--runner", "processes", "--out", str(tmp_path)]) == 2
    assert "needs runner 'inprocess'" in capsys.readouterr().err
