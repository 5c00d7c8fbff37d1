"""A walk that fell is reported up to the tick the sim declared the fall.

Between processes the lockstep loop may run a tick or two after the fall before ``ldog_walk``
stops the controller (how many depends on when its SIGINT lands), so a report read to the
bag's last tick would not be reproducible. A synthetic bag with ticks after the fall (the body
moved far, the fall flag cleared) must give the numbers of the same bag cut at the fall.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from ldog_msgs.msg import ControllerDiagnostics, SimStatus
from rclpy.serialization import serialize_message

from ldog_common.robot_model import load_robot
from ldog_tools.analysis.report import compute_numbers, load_run
from ldog_tools.recording.bag import BagWriter
from msg_defs import contract, convert

TICKS = 20
FALL_TICK = 12
AFTER = 3
"""Ticks recorded after the fall, as a late stop leaves them."""
DT = 0.01
STEP_X = 0.001
"""m the body moves forward per tick before the fall; afterwards it jumps 1 m per tick."""


def _write(directory: Path, last_tick: int, fall_tick: int | None = FALL_TICK) -> Path:
    """Ticks 0..last_tick; the sim flags ``fall_tick`` fallen (None: no fall)."""
    robot = load_robot()
    with BagWriter(directory) as writer:
        writer.add_topic(contract.TOPICS.robot_state, "ldog_msgs/RobotState", [contract.sensor_qos()])
        writer.add_topic(contract.TOPICS.sim_status, "ldog_msgs/SimStatus", [contract.sensor_qos()])
        writer.add_topic(contract.TOPICS.controller_diagnostics, "ldog_msgs/ControllerDiagnostics",
                         [contract.sensor_qos()])
        for tick in range(last_tick + 1):
            t = tick * DT
            x = tick * STEP_X if fall_tick is None or tick <= fall_tick else 1.0 * (tick - fall_tick)
            q = robot.q_nominal.copy()
            q[0] = x
            zeros = np.zeros(contract.NV - 6)
            state = convert.robot_state_msg(tick, t, q, np.zeros(contract.NV), zeros, np.zeros((4, 3)),
                                            np.ones(4, dtype=bool), q[3:7], np.zeros(3), np.zeros(3), q[:3], q[3:7])
            status = SimStatus()
            status.header.stamp = convert.stamp(t)
            status.tick, status.fallen = tick, tick == fall_tick
            status.base_pose_truth = convert.pose(q[:3], q[3:7])
            diag = ControllerDiagnostics()
            diag.header.stamp = convert.stamp(t)
            diag.tick, diag.plan_time = tick, t
            ns = round(t * 1e9)
            writer.write(contract.TOPICS.robot_state, serialize_message(state), ns)
            writer.write(contract.TOPICS.sim_status, serialize_message(status), ns + 1)
            if tick < last_tick:  # the command answering the last state never reached the bag
                writer.write(contract.TOPICS.controller_diagnostics, serialize_message(diag), ns + 2)
    return directory


def test_ticks_after_the_declared_fall_change_nothing(tmp_path: Path) -> None:
    cut = load_run(_write(tmp_path / "cut", FALL_TICK))
    late = load_run(_write(tmp_path / "late", FALL_TICK + AFTER))
    assert late.fallen and cut.fallen
    np.testing.assert_array_equal(late.tick, np.arange(FALL_TICK + 1))
    np.testing.assert_array_equal(late.tick, cut.tick)
    np.testing.assert_array_equal(late.truth_pos, cut.truth_pos)
    np.testing.assert_array_equal(late.plan_t, cut.plan_t)
    numbers_cut, _, _ = compute_numbers(cut)
    numbers_late, _, _ = compute_numbers(late)
    numbers_cut.pop("messages"), numbers_late.pop("messages")  # the bag's own size
    assert numbers_late == numbers_cut
    assert numbers_late["distance_m"] == FALL_TICK * STEP_X  # the truth at the declared fall
    assert numbers_late["sim_time_s"] == FALL_TICK * DT


def test_a_walk_without_a_fall_is_read_to_its_last_tick(tmp_path: Path) -> None:
    run = load_run(_write(tmp_path / "nofall", TICKS, fall_tick=None))
    assert not run.fallen
    np.testing.assert_array_equal(run.tick, np.arange(TICKS + 1))
    numbers, _, _ = compute_numbers(run)
    assert numbers["distance_m"] == TICKS * STEP_X
