"""``ldog_replay --check-controller`` on a real (composed) walk bag, recorded once for the module."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from ldog_control.control_law import VARIANT_NAMES
from ldog_tools.bringup.walk import BAG_DIR, WalkOptions, walk
from ldog_tools.recording.bag import BagMessage, BagReader, BagWriter, message_class
from ldog_tools.recording.check_controller import CheckResult, check_controller
from ldog_tools.recording.replay import EXIT_FAILURE, EXIT_OK, EXIT_USAGE, main
from msg_defs import contract, convert

pytestmark = [pytest.mark.ros, pytest.mark.slow]

T = contract.TOPICS
NEEDED = (T.robot_state, T.torque_command, T.plan, T.controller_diagnostics)
WALK_GOAL_X, WALK_DURATION = 0.1, 6.0
CHANGED_KNEE_GAIN = 20  # differs from the config's onboard_kp_knee and host_kp_knee
STALE_DELAY_NS = 600_000_000
"""A staleness command comes after the node's state_timeout (0.5 s) without a state."""
WORST_LINE = re.compile(r"largest deviation  (?P<dev>\S+) (?P<unit>[^,]*) at tick (?P<tick>\d+), "
                        r"(?P<field>\w+) (?P<joint>\w+)")

Transform = Callable[[BagMessage], Iterator[BagMessage]]


@pytest.fixture(scope="module")
def walk_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cc") / "walk"
    result = walk(WalkOptions(course="flat", goal_x=WALK_GOAL_X, duration=WALK_DURATION, out=out, report=False,
                              composed=True))
    assert result.error == "", result.error
    return out / BAG_DIR


@pytest.fixture(scope="module")
def baseline(walk_bag: Path) -> CheckResult:
    return check_controller(walk_bag)


def _copy(src: Path, dst: Path, topics: tuple[str, ...], transform: Transform | None = None) -> Path:
    """``src`` restricted to ``topics``; ``transform`` may drop, change or add messages."""
    reader = BagReader(src, require_metadata=False)
    with BagWriter(dst) as writer:
        for name in topics:
            info = reader.topics.get(name)
            if info is not None:
                writer.add_topic(name, info.type, info.offered_qos_profiles)
        for m in reader.messages(topics):
            for out in (transform(m) if transform else (m,)):
                writer.write(out.topic, out.data, out.log_time_ns)
    return dst


def _with_stale_command(last_tick: int) -> Transform:
    """Append a damping command for ``last_tick`` after its real one, as the node's staleness timer does."""
    def transform(m: BagMessage) -> Iterator[BagMessage]:
        yield m
        if m.topic == T.torque_command and deserialize_message(m.data, message_class(m.type)).tick == last_tick:
            stale = convert.torque_command(last_tick, 0.0, np.full(contract.NUM_JOINTS, 0.001))
            yield BagMessage(m.topic, m.type, serialize_message(stale), m.log_time_ns + STALE_DELAY_NS)
    return transform


def _with_resent_plan(after_commands: int) -> Transform:
    """Log the plan again after the ``after_commands``-th command, as the recorder does when the planner
    sends it again to a subscriber that matched late (``msg_defs.latched``)."""
    plans: list[BagMessage] = []
    commands = 0

    def transform(m: BagMessage) -> Iterator[BagMessage]:
        nonlocal commands
        yield m
        if m.topic == T.plan:
            plans.append(m)
        elif m.topic == T.torque_command:
            commands += 1
            if commands == after_commands:
                yield BagMessage(T.plan, plans[-1].type, plans[-1].data, m.log_time_ns + 1)
    return transform


def test_same_variant_is_bit_identical(walk_bag: Path, baseline: CheckResult,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert baseline.variant == "LG-F/ID"
    assert baseline.ticks_compared > 0
    assert baseline.identical and baseline.max_abs_deviation == 0.0 and baseline.worst_tick is None
    assert baseline.skipped_no_state == 0 and baseline.skipped_unmatched == 0 and baseline.safety_mismatches == 0
    assert main([str(walk_bag), "--check-controller"]) == EXIT_OK
    out = capsys.readouterr().out
    assert f"ticks compared     {baseline.ticks_compared}" in out
    assert "bit-identical      yes" in out and "PASS" in out


def test_changed_gain_is_reported(walk_bag: Path, baseline: CheckResult,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(walk_bag), "--check-controller", "--param", f"kp_knee={CHANGED_KNEE_GAIN}"]) == EXIT_FAILURE
    out = capsys.readouterr().out
    assert "bit-identical      no" in out and "FAIL" in out
    assert f"ticks compared     {baseline.ticks_compared} " in out
    found = WORST_LINE.search(out)
    assert found is not None, out
    deviation, tick, joint = float(found["dev"]), int(found["tick"]), found["joint"]
    assert deviation > 0.0 and baseline.first_tick <= tick <= baseline.last_tick
    assert joint in contract.JOINT_NAMES and joint.endswith("knee")  # only the knee gain changed
    # an onboard command carries the gains (the knee's kp moves most), a host command only the torque
    expected = ("kp", "N m/rad") if baseline.servo == "onboard" else ("effort", "N m")
    assert (found["field"], found["unit"]) == expected
    changed = replace(baseline, identical=False, max_abs_deviation=deviation)
    assert changed.passed(deviation) and not changed.passed(deviation / 2)


def test_unknown_variant_lists_the_valid_ones(walk_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(walk_bag), "--check-controller", "--variant", "XG-PD"]) == EXIT_USAGE  # before reading
    err = capsys.readouterr().err
    assert "XG-PD" in err and all(name in err for name in VARIANT_NAMES)
    assert main([str(walk_bag), "--check-controller", "--param", "kp_toe=1"]) == EXIT_USAGE
    assert "kp_knee" in capsys.readouterr().err


def test_bag_without_torque_commands(walk_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = _copy(walk_bag, tmp_path / "no_cmd", (T.robot_state, T.plan, T.controller_diagnostics))
    assert main([str(bag), "--check-controller"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert f"no {T.torque_command} messages" in err and "needs the recorded robot states and torque commands" in err


def test_staleness_command_is_skipped(walk_bag: Path, baseline: CheckResult, tmp_path: Path) -> None:
    bag = _copy(walk_bag, tmp_path / "stale", NEEDED, _with_stale_command(baseline.last_tick))
    result = check_controller(bag)
    assert result.skipped_no_state == 1
    assert result.identical and result.ticks_compared == baseline.ticks_compared


def test_without_diagnostics_needs_variant(walk_bag: Path, baseline: CheckResult, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    bag = _copy(walk_bag, tmp_path / "no_diag", (T.robot_state, T.torque_command, T.plan),
                _with_stale_command(baseline.last_tick))
    assert main([str(bag), "--check-controller"]) == EXIT_USAGE
    assert "--variant" in capsys.readouterr().err
    result = check_controller(bag, variant=baseline.variant)
    assert result.identical and result.ticks_compared == baseline.ticks_compared and result.skipped_no_state == 1


def test_a_plan_sent_again_keeps_the_running_one(walk_bag: Path, baseline: CheckResult, tmp_path: Path) -> None:
    # the node keeps a plan equal to the running one (its clock and heading blend go on); a fresh
    # set_plan would restart them, and the commands would differ in the last bits from then on
    resent_at = baseline.ticks_compared // 2
    bag = _copy(walk_bag, tmp_path / "resent", NEEDED, _with_resent_plan(resent_at))
    def plans(path: Path) -> int:
        return sum(1 for _ in BagReader(path, require_metadata=False).messages((T.plan,)))

    assert plans(bag) == plans(walk_bag) + 1
    result = check_controller(bag)
    assert result.identical and result.ticks_compared == baseline.ticks_compared
    assert result.resent_plans == baseline.resent_plans + 1
