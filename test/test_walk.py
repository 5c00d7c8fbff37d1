"""The whole system: sim, planner, controller and recorder walk flat ground, recorded.

One walk with separate processes and the same walk composed in one process (module
fixtures, each about a minute or two on this machine); the bag is then checked with the
independent ``mcap`` / ``mcap_ros2`` readers and against its ``metadata.yaml``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from ldog_planner.plan import PlannerParams
from ldog_tools.analysis.report import load_run, write_report
from ldog_tools.bringup.walk import BAG_DIR, WalkOptions, walk
from msg_defs import contract

pytestmark = [pytest.mark.ros, pytest.mark.slow]
WALK_DISTANCE = 1.0
"""The issue's floor: at least 1 m of flat ground without a fall."""
GOAL_X = WALK_DISTANCE + contract.GOAL_TOLERANCE
TIME_LIMIT = 70.0
SHUTDOWN_CUT_TICKS = 1
MODE_TOLERANCE = 0.0
"""Separate processes and composed must agree exactly: lockstep makes the same messages flow."""
FOOTHOLD_ERROR_LIMIT_MM = 1000 * PlannerParams().footholds.patch_radius
"""12 mm, the planner's foothold patch radius: it checks the terrain within this distance of each target,
so a foot that lands farther away stands on ground the plan never looked at."""


def _walk(tmp_path_factory, composed: bool):
    out = tmp_path_factory.mktemp("composed" if composed else "separate") / "run"
    result = walk(WalkOptions(course="flat", goal_x=GOAL_X, duration=TIME_LIMIT, out=out, composed=composed))
    return result, out


@pytest.fixture(scope="module")
def separate(tmp_path_factory):
    return _walk(tmp_path_factory, composed=False)


@pytest.fixture(scope="module")
def composed(tmp_path_factory):
    return _walk(tmp_path_factory, composed=True)


def test_walks_a_metre_on_flat_without_falling(separate):
    result, out = separate
    print(f"separate: {result.outcome}, {result.distance:.3f} m in {result.sim_time:.1f} s, "
          f"{result.ticks_per_second:.0f} ticks/s, {result.record_stats.get('written')} messages")
    assert result.outcome == "goal", result.error
    assert result.distance >= WALK_DISTANCE
    assert result.missed_ticks == 0 and result.rejected_commands == 0
    assert result.record_stats["dropped"] == 0 and result.record_stats["lost"] == 0
    saved = json.loads((out / "result.json").read_text())
    assert saved["outcome"] == "goal"


def test_bag_decodes_with_independent_readers_and_matches_metadata(separate):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    _, out = separate
    bag = out / BAG_DIR
    mcap_files = sorted(bag.glob("*.mcap"))
    assert len(mcap_files) == 1
    counts: dict[str, int] = {}
    ticks: dict[str, list[int]] = {contract.TOPICS.torque_command: [], contract.TOPICS.controller_diagnostics: []}
    with open(mcap_files[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == contract.TOPICS.robot_state:
                assert len(decoded.q) == contract.NQ
            if channel.topic in ticks:
                ticks[channel.topic].append(decoded.tick)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == sum(counts.values())
    meta_counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert {t: c for t, c in meta_counts.items() if c} == counts
    for topic in (contract.TOPICS.robot_state, contract.TOPICS.torque_command, contract.TOPICS.clock,
                  contract.TOPICS.plan, contract.TOPICS.controller_diagnostics, contract.TOPICS.sim_status):
        assert counts.get(topic, 0) > 0, topic
    # the controller answers no state before the recorder has matched its publishers (ldog_walk's
    # wait_for_subscribers): the bag has the first command, of the tick the sim held (a CI run
    # whose recorder matched late had started at tick 321)
    commands, diags = ticks[contract.TOPICS.torque_command], ticks[contract.TOPICS.controller_diagnostics]
    assert commands[0] == diags[0] == 0, (commands[:3], diags[:3])
    # one diagnostics message per command; the controller is stopped first, and its SIGINT may
    # fall between the command and the diagnostics of its very last tick
    surplus = len(commands) - len(diags)
    assert 0 <= surplus <= SHUTDOWN_CUT_TICKS


def _foothold_errors_from_bag(bag: Path) -> np.ndarray:
    """Touch-down errors (m) from the MCAP file alone, with the ``mcap`` readers and pinocchio on the URDF: for
    every planned step whose touch-down time the controller's plan clock reached, the distance from the
    foot centre in the first state at or after that plan time to the step's target."""
    import pinocchio as pin
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from msg_defs.resources import urdf_path

    model = pin.buildModelFromUrdf(str(urdf_path()), pin.JointModelFreeFlyer())
    data = model.createData()
    topics = contract.TOPICS
    states, plan_times, plan = {}, {}, None
    (mcap_file,) = bag.glob("*.mcap")
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        wanted = [topics.robot_state, topics.controller_diagnostics, topics.plan]
        for _schema, channel, _message, msg in reader.iter_decoded_messages(topics=wanted):
            if channel.topic == topics.robot_state:
                states[msg.tick] = msg  # the last of each tick (tick 0 repeats while the sim waits)
            elif channel.topic == topics.controller_diagnostics:
                plan_times[msg.tick] = msg.plan_time
            else:
                plan = msg  # the plan in force: the last one sent
    assert plan is not None and states
    plan_start = plan.header.stamp.sec + 1e-9 * plan.header.stamp.nanosec
    ticks = sorted(states)
    plan_t = np.array([plan_times.get(k, states[k].header.stamp.sec + 1e-9 * states[k].header.stamp.nanosec
                                      - plan_start) for k in ticks])
    errors = []
    for step in plan.steps:
        reached = np.flatnonzero(plan_t >= step.t_touchdown)
        if step.t_touchdown < plan_t[0] or not reached.size:
            continue
        state = states[ticks[reached[0]]]
        names = list(state.joint_names)
        q = np.array(state.q)
        q_model = np.r_[q[:7], [q[7 + names.index(model.names[j])] for j in range(2, model.njoints)]]
        pin.framesForwardKinematics(model, data, q_model)
        foot = data.oMf[model.getFrameId(f"{step.leg}_foot")].translation
        errors.append(np.linalg.norm(foot - [step.target.x, step.target.y, step.target.z]))
    return np.array(errors)


def test_report_from_the_bag(separate):
    _, out = separate
    report = write_report(out)
    n = report.numbers
    assert n["distance_m"] >= WALK_DISTANCE and not n["fell"]
    # the report's foothold errors against the same errors recomputed from the bag with other readers
    errors = _foothold_errors_from_bag(out / BAG_DIR)
    print(f"foothold error from the bag: {1000 * errors.mean():.2f} mm mean, {1000 * errors.max():.2f} mm max "
          f"over {errors.size} steps")
    assert n["steps_evaluated"] == errors.size > 0
    assert n["foothold_error_mm_mean"] == pytest.approx(1000 * errors.mean(), abs=1e-6)
    assert n["foothold_error_mm_max"] == pytest.approx(1000 * errors.max(), abs=1e-6)
    assert n["foothold_error_mm_max"] < FOOTHOLD_ERROR_LIMIT_MM
    assert n["feedforward_share"] > 0.5  # the paper: the command is mostly feed-forward
    for name in ("top_view.png", "knee_tracking.png", "foot_forces.png", "base.png", "summary.md"):
        assert (out / name).stat().st_size > 0, name


def test_composed_run_equals_separate_processes(separate, composed):
    (r_sep, out_sep), (r_com, out_com) = separate, composed
    assert r_com.outcome == r_sep.outcome == "goal"
    a, b = load_run(out_sep / BAG_DIR), load_run(out_com / BAG_DIR)
    np.testing.assert_array_equal(a.plan.initial_footholds, b.plan.initial_footholds)
    targets = [np.array([s.target for s in run.plan.steps]) for run in (a, b)]
    np.testing.assert_array_equal(*targets)
    n = min(len(a.tick), len(b.tick))
    assert n > 0.9 * max(len(a.tick), len(b.tick))
    np.testing.assert_allclose(a.q[:n], b.q[:n], atol=MODE_TOLERANCE, rtol=0)
    np.testing.assert_allclose(np.array(r_com.final_position), np.array(r_sep.final_position), atol=MODE_TOLERANCE)
    print(f"composed: {r_com.ticks_per_second:.0f} ticks/s vs separate {r_sep.ticks_per_second:.0f}")


def test_walk_refuses_a_used_output_directory(tmp_path):
    (tmp_path / "old.txt").write_text("keep me")
    from ldog_tools.bringup.walk import main

    assert main(["--out", str(tmp_path), "--duration", "1"]) == 2
    assert (tmp_path / "old.txt").read_text() == "keep me"


def test_bad_options_name_the_value(tmp_path, capsys):
    from ldog_tools.bringup.walk import main

    assert main(["--course", "moon", "--out", str(tmp_path / "x")]) == 2
    assert "course='moon'" in capsys.readouterr().err
    assert main(["--controller", "XX-PD", "--out", str(tmp_path / "y")]) == 2
    assert "LG-F/ID" in capsys.readouterr().err
    assert not Path(tmp_path / "x").exists()


@pytest.mark.parametrize(("item", "needle"), [
    ("joint_damping=-1", "joint_damping"),        # out of range
    ("joint_dampin=0.1", "joint_dampin"),         # unknown key
    ("seed=3", "own options"),                    # has its own option
    ("joint_damping", "key=value"),               # no value
    ("foot_friction=high", "foot_friction"),      # wrong type
])
def test_bad_sim_params_name_the_value(item, needle, tmp_path, capsys):
    from ldog_tools.bringup.walk import main

    assert main(["--sim-param", item, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_sim_params_reach_the_simulator():
    from ldog_sim.sim_config import SimConfig
    from ldog_tools.bringup.walk import parse_args

    opts = parse_args(["--sim-param", "joint_damping=0.02", "--sim-param", "start_x=0.1", "--seed", "4"])
    cfg = SimConfig.from_params(opts.sim_params())
    assert (cfg.joint_damping, cfg.start_x, cfg.seed) == (0.02, 0.1, 4)
