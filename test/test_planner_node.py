"""The planner node as a real process: plans from the sim's map and state, latched, replans."""

from __future__ import annotations

import numpy as np
import pytest
import ros_util
from geometry_msgs.msg import PoseStamped
from ldog_msgs.msg import HeightMap, WalkPlan
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ldog_common.plan_msg import plan_from_msg
from ldog_planner.node import WAITING_LOG_PERIOD
from msg_defs import contract, convert
from msg_defs.height_map import HeightMap as CoreHeightMap

pytestmark = pytest.mark.ros
TIMEOUT = 60.0


class LateListener(ros_util.GraphProbe):
    """Joins after the plan was published: the latched QoS must still deliver it."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id, "late_listener")
        self.plans: list[WalkPlan] = []
        self.markers: list[MarkerArray] = []
        self.subscribe(WalkPlan, contract.TOPICS.plan, contract.latched_qos(), self.plans.append)
        self.subscribe(MarkerArray, contract.TOPICS.plan_markers, contract.latched_qos(), self.markers.append)
        self.goal_pub = self.publisher(PoseStamped, contract.TOPICS.goal, contract.sensor_qos())


@pytest.mark.slow
def test_plan_is_latched_and_replanned_on_a_new_goal(tmp_path):
    domain = ros_util.fresh_domain_id()
    sim = ros_util.start(["ldog_sim"], domain, tmp_path, "sim")
    planner = ros_util.start(["ldog_planner", "--ros-args", "-p", "goal_x:=0.6"], domain, tmp_path, "planner")
    procs = (sim, planner)
    try:
        ros_util.wait_for(lambda: "plan 1 (line)" in ros_util.log_text(planner), TIMEOUT, "the first plan",
                          procs=procs)
        listener = LateListener(domain)
        try:
            ros_util.wait_for(lambda: listener.plans and listener.markers, TIMEOUT, "the latched plan and markers",
                              poll=listener.spin, procs=procs)
            plan, start = plan_from_msg(listener.plans[-1])
            assert plan.steps and plan.duration > 0
            assert max(s.target[0] for s in plan.steps) > 0.4  # it walks towards x = 0.6
            assert start == pytest.approx(0.5)  # start_delay after the tick-0 state
            assert len(listener.markers[-1].markers) == 6

            def replanned() -> bool:
                goal = PoseStamped()
                goal.pose.position.x = 0.9
                listener.goal_pub.publish(goal)
                return any(p.plan_id >= 2 for p in listener.plans)

            ros_util.wait_for(replanned, TIMEOUT, "a replan for the new goal", poll=listener.spin, procs=procs)
            new_plan, _ = plan_from_msg(listener.plans[-1])
            assert max(s.target[0] for s in new_plan.steps) > max(s.target[0] for s in plan.steps)
        finally:
            listener.close()
    finally:
        for p in procs:
            ros_util.stop(p)


@pytest.mark.slow
def test_plan_is_sent_again_to_each_new_subscriber_and_the_controller_keeps_it(tmp_path):
    """A subscriber joining makes the planner send its plan again (``msg_defs.latched``): a listener
    that already had it gets an equal copy, and the controller keeps the plan it runs."""
    domain = ros_util.fresh_domain_id()
    sim = ros_util.start(["ldog_sim"], domain, tmp_path, "sim")
    planner = ros_util.start(["ldog_planner", "--ros-args", "-p", "goal_x:=0.6"], domain, tmp_path, "planner")
    ctrl = ros_util.start(["ldog_controller"], domain, tmp_path, "controller")
    procs = (sim, planner, ctrl)
    first = second = None
    try:
        ros_util.wait_for(lambda: "plan 1:" in ros_util.log_text(ctrl), TIMEOUT, "the controller's plan",
                          procs=procs)
        first = LateListener(domain)
        ros_util.wait_for(lambda: first.plans, TIMEOUT, "the latched plan", poll=first.spin, procs=procs)
        had = len(first.plans)
        second = LateListener(domain)

        def both_have_it() -> bool:
            first.spin()
            second.spin()
            return len(first.plans) > had and bool(second.plans)

        ros_util.wait_for(both_have_it, TIMEOUT, "the plan sent again when a subscriber joined", procs=procs)
        assert all(p == first.plans[0] for p in (*first.plans, *second.plans))
        ros_util.wait_for(lambda: "plan 1 again" in ros_util.log_text(ctrl), TIMEOUT,
                          "the controller to see the copy", procs=procs)
    finally:
        for listener in (first, second):
            if listener is not None:
                listener.close()
        for p in procs:
            ros_util.stop(p)
    log = ros_util.log_text(ctrl)
    assert log.count("plan 1:") == 1, log  # taken once, every copy after it kept as it is


@pytest.mark.parametrize("course", ["flat", "steps"])
def test_plan_message_round_trip_is_exact(course):
    """Every sample of the plan rebuilt from the wire equals the original (splines travel as coefficients)."""
    from ldog_common.plan_msg import plan_to_msg
    from ldog_common.terrain import course_height_map, load_course
    from ldog_planner.plan import make_plan

    goal = (load_course(course).goal_x, 0.0)
    plan = make_plan(course_height_map(course), (0.0, 0.0, 0.0), goal)
    back, start = plan_from_msg(plan_to_msg(plan, 1.25, 3))
    assert start == pytest.approx(1.25)
    assert (plan.attitude is None) == (back.attitude is None)
    for t in np.linspace(0.0, plan.duration, 97):
        a, b = plan.sample(t), back.sample(t)
        for name in ("p_W_body", "v_W_body", "a_W_body", "quat_WB", "omega_W", "alpha_W", "p_W_feet",
                     "v_W_feet", "a_W_feet", "stance"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"{name} at t={t}")


class MapServer(ros_util.GraphProbe):
    """Stands in for the sim's map service: publishes a flat map only when asked for it."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id, "map_server")
        self.requests = 0
        self.pub = self.publisher(HeightMap, contract.TOPICS.height_map, contract.latched_qos())
        self.node.create_service(Trigger, contract.HEIGHT_MAP_REQUEST_SERVICE, self._on_request)

    def _on_request(self, _request, response):
        self.requests += 1
        self.pub.publish(convert.height_map_msg(CoreHeightMap(-0.5, -0.5, 0.05, np.zeros((41, 21)))))
        response.success = True
        return response


def _last_line(log: str) -> str:
    """The message of a node log's last line (after the ``[level] [stamp] [node]: `` prefix)."""
    lines = log.rstrip().splitlines()
    return lines[-1].split("]: ", 1)[-1] if lines else ""


@pytest.mark.slow
def test_a_planner_without_a_height_map_asks_for_it_and_gets_it(tmp_path):
    domain = ros_util.fresh_domain_id()
    server = MapServer(domain)
    planner = ros_util.start(["ldog_planner"], domain, tmp_path, "planner")
    try:
        ros_util.wait_for(lambda: server.requests >= 1, TIMEOUT, "the planner's request for the map",
                          poll=server.spin, procs=(planner,))
        # got it: from the next waiting period on it lacks only the robot state and asks no more
        ros_util.wait_for(lambda: _last_line(ros_util.log_text(planner)).startswith("still no robot state "),
                          TIMEOUT + 2 * WAITING_LOG_PERIOD, "the planner holding the map", poll=server.spin,
                          procs=(planner,))
    finally:
        server.close()
        ros_util.stop(planner)
    # each request is logged before it is sent; one may still be on its way when the server stops
    assert ros_util.log_text(planner).count("asked for the height map again") >= server.requests >= 1


@pytest.mark.slow
def test_the_sim_sends_its_height_map_again_on_request(tmp_path):
    domain = ros_util.fresh_domain_id()
    probe = ros_util.GraphProbe(domain, "map_listener")
    maps: list[HeightMap] = []
    probe.subscribe(HeightMap, contract.TOPICS.height_map, contract.latched_qos(), maps.append)
    client = probe.node.create_client(Trigger, contract.HEIGHT_MAP_REQUEST_SERVICE)
    sim = ros_util.start(["ldog_sim"], domain, tmp_path, "sim")
    try:
        ros_util.wait_for(lambda: maps and client.service_is_ready(), TIMEOUT, "the latched map and the service",
                          poll=probe.spin, procs=(sim,))
        had = len(maps)
        future = client.call_async(Trigger.Request())
        ros_util.wait_for(lambda: future.done() and len(maps) > had, TIMEOUT, "the map sent again",
                          poll=probe.spin, procs=(sim,))
    finally:
        probe.close()
        ros_util.stop(sim)
    assert future.result().success
    again, first = maps[-1], maps[0]
    assert (again.nx, again.ny) == (first.nx, first.ny) and np.array_equal(again.heights, first.heights)
    assert "height map sent again on request" in ros_util.log_text(sim)


def _state_bytes(robot, t: float) -> bytes:
    """A RobotState at sim time ``t``, standing nominally at the origin, serialized as on the wire."""
    from rclpy.serialization import serialize_message

    q, v = robot.q_nominal.copy(), np.zeros(contract.NV)
    q[2] = 0.16
    tau, forces = np.zeros(contract.NUM_JOINTS), np.zeros((len(contract.LEGS), 3))
    msg = convert.robot_state_msg(round(t / 0.01), t, q, v, tau, forces, [True] * 4, q[3:7], np.zeros(3),
                                  np.zeros(3), q[:3], q[3:7])
    return serialize_message(msg)


def test_a_replan_starts_from_the_latest_state_though_states_after_the_plan_are_kept_serialized():
    import rclpy
    from rclpy.context import Context

    from ldog_common.robot_model import load_robot
    from ldog_planner.node import PlannerNode

    context = Context()
    rclpy.init(context=context, domain_id=ros_util.fresh_domain_id())
    try:
        node = PlannerNode(context=context)
        try:
            robot = load_robot()
            node.height_map = CoreHeightMap(-0.5, -0.5, 0.01, np.zeros((260, 100)))
            node._on_state(_state_bytes(robot, 0.0))
            assert node.plan_id == 1 and node.state.t == 0.0
            node._on_state(_state_bytes(robot, 3.0))  # kept as it came: the plan needs no newer state
            assert node.state.t == 0.0
            response = node._on_replan(Trigger.Request(), Trigger.Response())
            assert response.success, response.message
            assert node.plan_id == 2 and node.state.t == 3.0
            assert "starts at t=3.500 s" in response.message  # start_delay 0.5 s after the latest state
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
