"""The wire contract of the ldog stack, defined once and imported by every node.

Order: pinocchio builds sibling branches of the URDF tree in name order, so with a
free-flyer root the legs come as lf, lh, rf, rh, each hip_roll, hip_pitch, knee.
That order is used everywhere: joint vectors, feet, stance flags, forces.
``test/test_model.py`` asserts that it matches the model built from the URDF.

Frame naming (used in every module): ``W`` world (REP-103: x forward, y left, z up),
``B`` the body (base) frame, ``F`` a foot frame. On ``/tf`` the frames are named ``WORLD_FRAME``,
``BASE_LINK`` and the URDF's link names. ``p_W_foot`` is a foot position in W;
``X_WB`` the pose of B in W; ``v_B`` a velocity expressed in B. SI units throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

LEGS: tuple[str, ...] = ("lf", "lh", "rf", "rh")
"""Legs in contract order (left/right, front/hind)."""

JOINTS_PER_LEG: tuple[str, ...] = ("hip_roll", "hip_pitch", "knee")
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{j}" for leg in LEGS for j in JOINTS_PER_LEG)
"""The 12 actuated joints in contract (pinocchio) order."""

FOOT_FRAMES: tuple[str, ...] = tuple(f"{leg}_foot" for leg in LEGS)
BASE_LINK = "body"
WORLD_FRAME = "world"
NUM_JOINTS = len(JOINT_NAMES)
NQ = 7 + NUM_JOINTS
NV = 6 + NUM_JOINTS

SWING_ORDER: tuple[str, ...] = ("lh", "lf", "rh", "rf")
"""Steady-state crawl order (paper Sec. IV): on each side hind then front."""

GOAL_TOLERANCE = 0.05
"""A walk has reached its goal when the body is within this distance (m) short of goal x:
the planner stops within half a step of the goal rather than squaring up."""


@dataclass(frozen=True)
class Topics:
    """Topic names (absolute, so a namespace is applied by remapping)."""

    clock: str = "/clock"
    joint_states: str = "/ldog/joint_states"
    foot_forces: str = "/ldog/foot_forces"
    imu: str = "/ldog/imu"
    base_pose: str = "/ldog/base_pose"
    robot_state: str = "/ldog/robot_state"
    sim_status: str = "/ldog/sim_status"
    obstacle_contacts: str = "/ldog/obstacle_contacts"
    torque_command: str = "/ldog/torque_command"
    controller_diagnostics: str = "/ldog/controller_diagnostics"
    plan: str = "/ldog/plan"
    plan_markers: str = "/ldog/plan_markers"
    goal: str = "/ldog/goal"
    height_map: str = "/ldog/height_map"
    diagnostics: str = "/diagnostics"
    tf: str = "/tf"
    tf_static: str = "/tf_static"
    robot_description: str = "/robot_description"
    terrain_markers: str = "/ldog/terrain_markers"
    obstacle_markers: str = "/ldog/obstacle_markers"


TOPICS = Topics()

HEIGHT_MAP_REQUEST_SERVICE = "/ldog/publish_height_map"
"""The sim's std_srvs/Trigger service that sends the latched height map once more. A planner still
without a map after its waiting period asks for it: the re-send on subscription match once went
missing for a restarted planner on a loaded machine, and nothing retried."""

SENSOR_QOS_DEPTH = 10
"""History depth of the per-tick streams (state, command, diagnostics) as subscribed."""
STREAM_PUBLISHER_DEPTH = 500
"""History the sim's and the controller's per-tick publishers keep for their reliable subscribers:
one that stalls for fewer ticks than this (a recorder descheduled on a loaded host) still gets
every message. At depth 10 a recorder paused for 0.5 s lost 94 robot states on this 2-core host,
and a CI run lost 70 in a row; the lockstep loop never has more than one state in flight."""
LATCHED_QOS_DEPTH = 1
"""Depth of latched topics (plan, markers, height map): the last one is what counts."""


def sensor_qos(depth: int = SENSOR_QOS_DEPTH):
    """QoS of the per-tick streams: reliable, volatile, keep-last ``depth``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def stream_publisher_qos():
    """QoS of a per-tick publisher: ``sensor_qos`` with ``STREAM_PUBLISHER_DEPTH`` of history."""
    return sensor_qos(STREAM_PUBLISHER_DEPTH)


def latched_qos():
    """QoS of the plan, markers and height map: reliable, transient-local."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=LATCHED_QOS_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def clock_qos(depth: int = SENSOR_QOS_DEPTH):
    """QoS of /clock as rclpy's time source expects it (the sim publishes it ``STREAM_PUBLISHER_DEPTH`` deep)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


TOPIC_TYPES: dict[str, str] = {
    TOPICS.clock: "rosgraph_msgs/msg/Clock",
    TOPICS.joint_states: "sensor_msgs/msg/JointState",
    TOPICS.foot_forces: "ldog_msgs/msg/FootForces",
    TOPICS.imu: "sensor_msgs/msg/Imu",
    TOPICS.base_pose: "geometry_msgs/msg/PoseStamped",
    TOPICS.robot_state: "ldog_msgs/msg/RobotState",
    TOPICS.sim_status: "ldog_msgs/msg/SimStatus",
    TOPICS.obstacle_contacts: "ldog_msgs/msg/ObstacleContacts",
    TOPICS.torque_command: "ldog_msgs/msg/TorqueCommand",
    TOPICS.controller_diagnostics: "ldog_msgs/msg/ControllerDiagnostics",
    TOPICS.plan: "ldog_msgs/msg/WalkPlan",
    TOPICS.plan_markers: "visualization_msgs/msg/MarkerArray",
    TOPICS.goal: "geometry_msgs/msg/PoseStamped",
    TOPICS.height_map: "ldog_msgs/msg/HeightMap",
    TOPICS.diagnostics: "diagnostic_msgs/msg/DiagnosticArray",
    TOPICS.tf: "tf2_msgs/msg/TFMessage",
    TOPICS.tf_static: "tf2_msgs/msg/TFMessage",
    TOPICS.robot_description: "std_msgs/msg/String",
    TOPICS.terrain_markers: "visualization_msgs/msg/MarkerArray",
    TOPICS.obstacle_markers: "visualization_msgs/msg/MarkerArray",
}
"""Every topic of the stack and its type (a recorder can subscribe before publishers exist)."""

LATCHED_TOPICS: tuple[str, ...] = (TOPICS.plan, TOPICS.plan_markers, TOPICS.height_map, TOPICS.tf_static,
                                   TOPICS.robot_description, TOPICS.terrain_markers, TOPICS.obstacle_markers)
"""Topics published reliable + transient-local (``latched_qos``): a late subscriber gets the last message."""
