"""A minimal test controller process: PD hold of the nominal posture over topics.

Used by the simulator's node integration test; it knows nothing but the contract.
Usage: python test/hold_controller.py [KP KD]
"""

from __future__ import annotations

import sys

from ldog_msgs.msg import RobotState, TorqueCommand
from rclpy.node import Node

from ldog_control.robot_model import load_robot
from msg_defs import contract, convert
from msg_defs.runner import run_node

DEFAULT_KP, DEFAULT_KD = 8.0, 0.05


class HoldController(Node):
    def __init__(self, kp: float, kd: float) -> None:
        super().__init__("hold_controller")
        self.kp, self.kd = kp, kd
        self.q_nominal = load_robot().q_nominal[7:]
        self.pub = self.create_publisher(TorqueCommand, contract.TOPICS.torque_command, contract.sensor_qos())
        self.create_subscription(RobotState, contract.TOPICS.robot_state, self._on_state, contract.sensor_qos())

    def _on_state(self, msg: RobotState) -> None:
        s = convert.state_from_msg(msg)
        tau = -self.kp * (s.q[7:] - self.q_nominal) - self.kd * s.v[6:]
        self.pub.publish(convert.torque_command(s.tick, s.t, tau))


if __name__ == "__main__":
    gains = [float(a) for a in sys.argv[1:3]] or [DEFAULT_KP, DEFAULT_KD]
    sys.exit(run_node("hold_controller", lambda: HoldController(*gains), sys.argv[:1]))
