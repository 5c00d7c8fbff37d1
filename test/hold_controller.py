"""A minimal test controller process: PD hold of the nominal posture over topics.

Used by the simulator's node integration tests; it knows nothing but the contract.
It sends a servo command (q_ref = nominal posture, v_ref = 0, the gains, no feed-forward):
the simulator's servo closes the PD loop at its own rate, so the hold is stable at any host
tick. ``--torque`` sends the PD torque computed here instead (a pure torque command).
Usage: python test/hold_controller.py [KP KD] [--torque]
"""

from __future__ import annotations

import sys

import numpy as np
from ldog_msgs.msg import RobotState, TorqueCommand
from rclpy.node import Node

from ldog_common.robot_model import load_robot
from msg_defs import contract, convert
from msg_defs.runner import run_node
from msg_defs.servo_command import ServoCommand

DEFAULT_KP, DEFAULT_KD = 8.0, 0.05
TORQUE_FLAG = "--torque"


class HoldController(Node):
    def __init__(self, kp: float, kd: float, torque: bool = False) -> None:
        super().__init__("hold_controller")
        self.kp, self.kd, self.torque = kp, kd, torque
        self.q_nominal = load_robot().q_nominal[7:]
        self._kp = np.full(contract.NUM_JOINTS, kp)
        self._kd = np.full(contract.NUM_JOINTS, kd)
        self._zero = np.zeros(contract.NUM_JOINTS)
        self.pub = self.create_publisher(TorqueCommand, contract.TOPICS.torque_command, contract.sensor_qos())
        self.create_subscription(RobotState, contract.TOPICS.robot_state, self._on_state, contract.sensor_qos())

    def _on_state(self, msg: RobotState) -> None:
        s = convert.state_from_msg(msg)
        if self.torque:
            tau = -self.kp * (s.q[7:] - self.q_nominal) - self.kd * s.v[6:]
            self.pub.publish(convert.torque_command(s.tick, s.t, tau))
            return
        command = ServoCommand(s.t, self._zero, self.q_nominal, self._zero, self._kp, self._kd)
        self.pub.publish(convert.torque_command_msg(s.tick, command))


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != TORQUE_FLAG]
    gains = [float(a) for a in args[:2]] or [DEFAULT_KP, DEFAULT_KD]
    sys.exit(run_node("hold_controller", lambda: HoldController(*gains, TORQUE_FLAG in sys.argv), sys.argv[:1]))
