"""Obstacle contacts of a Table I trial (``ldog_tools.analysis.obstacle_contacts``) against geometry.

The simulator reports which robot link touched an unperceived obstacle and the obstacle's
surface normal there; the foot sphere's centre, from pinocchio's kinematics of the true
state, must then lie one foot radius from the box, on the face the normal names.
"""

from __future__ import annotations

import numpy as np
import pytest

from ldog_common.robot_model import foot_positions, load_robot
from ldog_sim.physics import LittleDogSim
from ldog_sim.sim_config import SimConfig
from ldog_tools.analysis.obstacle_contacts import NO_CONTACT, face_of, link_part, obstacle_numbers
from ldog_tools.bringup.batch import run_walk
from ldog_tools.experiments.experiment_config import ExperimentConfig
from ldog_tools.experiments.experiment_trials import Trial, trial_spec
from msg_defs import contract

PENETRATION_TOLERANCE = 0.0005
"""m: PyBullet's contacts allow a little overlap (and report from its collision margin)."""
NORMAL_TOLERANCE = 0.05
"""The reported normal's z against the geometry's (PyBullet's contact point sits within its margin)."""
TIME_LIMIT = 3.2
"""s of sim time: past the left front foot's swing over the obstacle in these trials."""


def _trial(controller: str, height_cm: float):
    spec = trial_spec(Trial("table1", controller, 0, height_cm=height_cm), ExperimentConfig.load())
    sim_config = SimConfig(**spec["sim"])
    return sim_config, run_walk(sim_config, controller, goal=tuple(spec["goal"]), time_limit=TIME_LIMIT)


def _distance_to_box(p: np.ndarray, box) -> float:
    lo = np.array([box.x - box.sx / 2, box.y - box.sy / 2, box.bottom])
    hi = np.array([box.x + box.sx / 2, box.y + box.sy / 2, box.top])
    return float(np.linalg.norm(p - np.clip(p, lo, hi)))


@pytest.mark.slow
@pytest.mark.parametrize("height_cm", [1.0, 4.0])
def test_first_obstacle_contact_is_where_the_geometry_puts_the_foot(height_cm):
    sim_config, rec = _trial("LG-F/ID", height_cm)
    assert rec.obstacle_contacts, "the left feet's swing path crosses the obstacle"
    with LittleDogSim(sim_config) as sim:
        (box,) = sim.course.obstacle_boxes
    robot = load_robot()
    t, touching = rec.obstacle_contacts[0]
    i = int(np.flatnonzero(np.isclose(rec.t, t))[0])  # the state of that tick (rows hold the truth)
    feet = foot_positions(robot, robot.data(), rec.q[i])
    for link, normal_z in touching:
        leg, part = link_part(link)
        assert part == "foot" and leg in ("lf", "lh"), touching  # the obstacle is under the left feet
        p = feet[contract.LEGS.index(leg)]
        gap = _distance_to_box(p, box) - robot.foot_radius
        assert abs(gap) < PENETRATION_TOLERANCE, (link, p, gap)
        # the contact normal of a sphere on a box points from the box's closest point to the sphere's centre
        lo = np.array([box.x - box.sx / 2, box.y - box.sy / 2, box.bottom])
        hi = np.array([box.x + box.sx / 2, box.y + box.sy / 2, box.top])
        offset = p - np.clip(p, lo, hi)
        expected_z = float(offset[2] / np.linalg.norm(offset))
        assert abs(normal_z - expected_z) < NORMAL_TOLERANCE, (link, normal_z, expected_z, p, box)
        print(f"  {link}: normal z {normal_z:.3f} (geometry {expected_z:.3f}), face {face_of(normal_z)}")
    print(f"{height_cm} cm: first contact {rec.numbers['obstacle_first_contact']} at {t:.3f} s")
    if height_cm == 1.0:
        assert rec.numbers["obstacle_first_contact"] == "lf foot on its top in swing"


@pytest.mark.slow
def test_no_obstacle_no_contacts_and_a_fall_is_classified():
    _, rec = _trial("LG-F/ID", 0.0)
    assert rec.obstacle_contacts == [] and rec.numbers["obstacle_contact_ticks"] == 0
    assert rec.numbers["failure_mode"] is None  # walking on
    fell = obstacle_numbers([], rec.plan, rec.t, rec.plan_times(), True, 2.0)
    assert fell["failure_mode"] == NO_CONTACT and fell["fall_after_contact_s"] is None
    touched = obstacle_numbers([(1.5, (("lf_lower_leg", 0.0),))], rec.plan, rec.t, rec.plan_times(), True, 2.0)
    assert touched["failure_mode"].startswith("shank on its side in ")
    assert touched["fall_after_contact_s"] == pytest.approx(0.5)


def test_link_parts_and_faces():
    assert link_part("lf_lower_leg") == ("lf", "shank") and link_part("rh_foot") == ("rh", "foot")
    assert link_part("body") == ("", "trunk") and link_part("xx_foot") == ("", "trunk")
    assert [face_of(z) for z in (1.0, 0.99, 0.5, 0.01, -0.02)] == ["top", "top", "edge", "side", "side"]


def test_report_reads_contacts_from_a_bag_and_skips_a_malformed_one(tmp_path):
    from ldog_msgs.msg import ObstacleContacts, RobotState
    from rclpy.serialization import serialize_message

    from ldog_tools.analysis.report import load_run
    from ldog_tools.recording.bag import BagWriter
    from msg_defs.contract import TOPIC_TYPES, TOPICS, sensor_qos
    from msg_defs.convert import stamp

    t0 = 1_700_000_000_000_000_000

    def write_states(writer: BagWriter, topics: tuple[str, ...]) -> None:
        for topic in topics:
            writer.add_topic(topic, TOPIC_TYPES[topic], [sensor_qos()])
        for tick in range(3):
            state = RobotState(tick=tick, q=[0.0] * contract.NQ, v=[0.0] * contract.NV, foot_forces=[0.0] * 12)
            state.header.stamp = stamp(0.002 * tick)
            writer.write(TOPICS.robot_state, serialize_message(state), t0 + tick)

    with BagWriter(tmp_path / "old") as writer:  # a bag from before the topic existed
        write_states(writer, (TOPICS.robot_state,))
    assert load_run(tmp_path / "old").obstacle_contacts is None  # unknown, not "no contact"
    with BagWriter(tmp_path / "bag") as writer:
        write_states(writer, (TOPICS.robot_state, TOPICS.obstacle_contacts))
        good = ObstacleContacts(tick=1, links=["lf_foot"], normal_z=[1.0])
        good.header.stamp = stamp(0.002)
        bad = ObstacleContacts(tick=2, links=["lf_foot", "lf_lower_leg"], normal_z=[0.0])
        bad.header.stamp = stamp(0.004)
        for i, msg in enumerate((good, bad)):
            writer.write(TOPICS.obstacle_contacts, serialize_message(msg), t0 + 10 + i)
    run = load_run(tmp_path / "bag")
    assert run.obstacle_contacts == [(pytest.approx(0.002), (("lf_foot", 1.0),))]
    assert any("2 links but 1 normals" in w for w in run.warnings), run.warnings
