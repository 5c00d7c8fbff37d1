"""``ldog_planner``: plans a walk from the perceived height map and the robot's start state.

Inputs: the latched ``/ldog/height_map`` (or ``map_file``), the first RobotState (start
footholds by forward kinematics), the goal (parameters ``goal_x``/``goal_y`` or a
``geometry_msgs/PoseStamped`` on ``/ldog/goal``). Output: the WalkPlan and its markers,
both latched (transient-local, and sent again to each new subscriber: ``msg_defs.latched``), so a
late controller or recorder still gets them.
Replans on a new goal or on the ``~/replan`` service (std_srvs/Trigger), starting from
the feet where they are then. A plan's time 0 is ``start_delay`` after its start state.
"""

from __future__ import annotations

import json
from pathlib import Path

from geometry_msgs.msg import PoseStamped
from ldog_msgs.msg import HeightMap, RobotState
from ldog_msgs.msg import WalkPlan as WalkPlanMsg
from rclpy.node import Node
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ldog_common.plan_msg import plan_to_msg
from ldog_common.robot_model import foot_positions, load_robot
from ldog_common.walk_plan import WalkPlan
from ldog_planner.markers import plan_markers
from ldog_planner.node_keys import NODE_KEYS
from ldog_planner.plan import PLANNERS, PlannerParams, make_plan
from msg_defs import contract, convert
from msg_defs.errors import ConfigError, MessageError, PlanningError, check_choice, check_range
from msg_defs.height_map import HeightMap as CoreHeightMap
from msg_defs.latched import LatchedPublisher
from msg_defs.node_params import declare_from_config
from msg_defs.runner import run_node
from msg_defs.wire import RobotStateWire

DESCRIPTION = "The walk planner: footholds, COG path and swings from the height map; publishes the plan."
NODE_NAME = "ldog_planner"
MAX_START_DELAY = 60.0
WAITING_LOG_PERIOD = 5.0
"""Until the first plan, say this often (s) which inputs have not arrived."""


class PlannerNode(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        values = declare_from_config(self, "planner")
        node_values = {k: values.pop(k) for k in NODE_KEYS}
        self.params = PlannerParams.from_params(values)
        self.planner = check_choice("planner", node_values["planner"], PLANNERS)
        self.goal = (check_range("goal_x", node_values["goal_x"]), check_range("goal_y", node_values["goal_y"]))
        self.start_delay = check_range("start_delay", node_values["start_delay"], 0.0, MAX_START_DELAY)
        self.height_map: CoreHeightMap | None = None
        if node_values["map_file"]:
            self.height_map = self._load_map(Path(node_values["map_file"]))
        self.robot = load_robot()
        self.data = self.robot.data()
        self.state = None
        self._state_raw: bytes | None = None
        """The latest RobotState as received (serialized), read only when a plan is made (``_read_state``)."""
        self._states_received = 0
        self.plan: WalkPlan | None = None
        self.plan_id = 0
        self.done = False
        t, qos, latched = contract.TOPICS, contract.sensor_qos(), contract.latched_qos()
        self.pub_plan = LatchedPublisher(self, WalkPlanMsg, t.plan)  # sent again to each new subscriber
        self.pub_markers = LatchedPublisher(self, MarkerArray, t.plan_markers)
        self._map_sub = self.create_subscription(HeightMap, t.height_map, self._on_map, latched)
        self.create_subscription(RobotState, t.robot_state, self._on_state, qos, raw=True)
        self.create_subscription(PoseStamped, t.goal, self._on_goal, qos)
        self.create_service(Trigger, "~/replan", self._on_replan)
        self._map_request = self.create_client(Trigger, contract.HEIGHT_MAP_REQUEST_SERVICE)
        self._waiting_timer = self.create_timer(WAITING_LOG_PERIOD, self._log_waiting)
        self.get_logger().info(f"waiting for {t.height_map} and {t.robot_state}")

    def _log_waiting(self) -> None:
        if self.plan is not None:
            self._waiting_timer.cancel()
            return
        missing = [name for name, got in (("height map", self.height_map), ("robot state", self.state)) if got is None]
        if missing:
            # DDS-level matches of the map reader (0: this participant never matched the sim's map writer)
            # and the robot states received so far: they separate a discovery failure from a lost delivery
            self.get_logger().info(f"still no {' and no '.join(missing)} (map reader matched to "
                                   f"{self._map_sub.get_publisher_count()} writers, {self._states_received} "
                                   f"robot states received)")
        if self.height_map is None:
            # a fresh reader: the sim's writer matches it anew, so the latched map is delivered to it again
            # (transient local and the sim's re-send on match), whatever became of the old reader's copy
            self.destroy_subscription(self._map_sub)
            self._map_sub = self.create_subscription(HeightMap, contract.TOPICS.height_map, self._on_map,
                                                     contract.latched_qos())
            if self._map_request.service_is_ready():
                self.get_logger().info(f"asked for the height map again ({contract.HEIGHT_MAP_REQUEST_SERVICE}), "
                                       f"on a fresh subscription")
                self._map_request.call_async(Trigger.Request())

    @staticmethod
    def _load_map(path: Path) -> CoreHeightMap:
        if not path.is_file():
            raise ConfigError(f"map_file {path} does not exist")
        try:
            return CoreHeightMap.from_dict(json.loads(path.read_text()))
        except json.JSONDecodeError as exc:
            raise ConfigError(f"map_file {path} is not valid JSON: {exc}") from exc

    def _on_map(self, msg: HeightMap) -> None:
        try:
            self.height_map = convert.height_map_from_msg(msg)
        except (MessageError, ConfigError) as exc:
            self.get_logger().error(f"refused height map: {exc}")
            return
        self._plan_if_ready()

    def _on_state(self, data: bytes) -> None:
        """Keep the latest state serialized. A plan needs only the state it starts from, so once the walk is
        planned a state costs this node no deserialization and no checks (in the lockstep walk it
        arrives with each host tick, while the controller computes its answer on the same cores)."""
        self._states_received += 1
        self._state_raw = data
        self._plan_if_ready()

    def _read_state(self) -> bool:
        """Take the latest received state into ``state`` (a refused one is logged and the last good one
        kept); whether there is a state."""
        if self._state_raw is not None:
            data, self._state_raw = self._state_raw, None
            try:
                self.state = RobotStateWire.decode(data)
            except MessageError as exc:
                self.get_logger().error(f"refused robot state: {exc}", throttle_duration_sec=1.0)
        return self.state is not None

    def _on_goal(self, msg: PoseStamped) -> None:
        self.goal = (msg.pose.position.x, msg.pose.position.y)
        self.get_logger().info(f"new goal ({self.goal[0]:.3f}, {self.goal[1]:.3f}): replanning")
        self.plan = None
        self._plan_if_ready()

    def _on_replan(self, _request, response):
        if not self._read_state() or self.height_map is None:
            response.success, response.message = False, "no height map or robot state yet"
            return response
        self.plan = None
        ok, text = self._make_plan()
        response.success, response.message = ok, text
        return response

    def _plan_if_ready(self) -> None:
        if self.plan is None and self._read_state() and self.height_map is not None:
            self._make_plan()

    def _make_plan(self) -> tuple[bool, str]:
        feet = foot_positions(self.robot, self.data, self.state.q)
        try:
            plan = make_plan(self.height_map, feet, self.goal, self.params, self.planner)
        except (PlanningError, ConfigError) as exc:
            self.get_logger().error(f"planning failed: {exc}")
            self.plan = None
            return False, str(exc)
        self.plan = plan
        self.plan_id += 1
        start = self.state.t + self.start_delay
        self.pub_plan.publish(plan_to_msg(plan, start, self.plan_id))
        self.pub_markers.publish(plan_markers(plan, start))
        text = (f"plan {self.plan_id} ({self.planner}): {len(plan.steps)} steps, {plan.duration:.2f} s, "
                f"to ({self.goal[0]:.2f}, {self.goal[1]:.2f}), starts at t={start:.3f} s")
        self.get_logger().info(text)
        return True, text


def main(args: list[str] | None = None) -> int:
    return run_node(NODE_NAME, PlannerNode, args, DESCRIPTION, "planner")
