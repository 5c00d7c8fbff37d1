"""Fixed-layout wire codecs for the messages of every host tick: RobotState, TorqueCommand and the
sim's stream topics (``SimStreamWire``).

Problem. Every host tick the sim publishes one ``RobotState`` and waits for the controller's
``TorqueCommand``; both lie on the loop's critical path, and the sim's other topics share its
process. rclpy's generic path builds a Python message object, converts it to C and serializes it
inside ``publish``, and on the receiving side deserializes into a Python object that
``msg_defs.convert`` then turns into arrays. With the contract's joint and foot names and the
arrays' sizes fixed, every such message has the same byte layout; only the numbers differ. A
``FixedLayout`` computes that layout once from the CDR rules that rmw_fastrtps writes (XCDR1,
little endian: a 4-byte encapsulation header, then every primitive aligned to its own size, at
most 8, counted from the end of the header; a sequence is its uint32 length, then its elements),
encodes by writing the numbers into a copy of the template, and decodes received bytes with numpy
after checking that every constant byte (names, sequence lengths) is the template's. The padding
bytes are neither written nor compared: a serializer may leave anything there.

Received bytes that do not have the layout (a permuted joint order, other sizes, another
serializer's choice of alignment) go through rclpy's ``deserialize_message`` and
``msg_defs.convert``, and both paths end in the same checks (``convert.checked_state``,
``convert.checked_servo_command``), so a message is accepted or refused, with the same error, on
either path. The tests compare both directions with rclpy's own serialization.
"""

from __future__ import annotations

import struct

import numpy as np
from ldog_msgs.msg import RobotState, TorqueCommand
from rclpy.serialization import deserialize_message

from msg_defs import contract, convert
from msg_defs.errors import MessageError
from msg_defs.servo_command import FOOT_DIM, NUM_FEET, ServoCommand

ENCAPSULATION_CDR_LE = b"\x00\x01\x00\x00"
"""The header of a serialized ROS 2 message: plain CDR, little endian, no options."""
MAX_ALIGNMENT = 8


class FixedLayout:
    """The CDR byte layout of one message whose strings and sequence lengths are fixed.

    Built field by field in the message's order: ``constant_*`` fields are part of the template
    and checked on decoding, ``*_field`` ones are named slots for the numbers.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.constant_spans: list[tuple[int, int]] = []
        """(start, end) byte ranges of the constant bytes (header, names, sequence lengths)."""
        self.slots: dict[str, tuple[int, np.dtype, int]] = {}
        """name -> (byte offset, dtype, element count)."""
        self.stamps = 0
        """``builtin_interfaces/Time`` fields: slots ``sec0``/``nanosec0``, ``sec1``/... in order."""
        self._append_constant(ENCAPSULATION_CDR_LE)

    # -- building ----------------------------------------------------------------------
    def _align(self, size: int) -> None:
        size = min(size, MAX_ALIGNMENT)
        self._buf += bytes(-(len(self._buf) - len(ENCAPSULATION_CDR_LE)) % size)

    def _append_constant(self, data: bytes) -> None:
        start = len(self._buf)
        self._buf += data
        if self.constant_spans and self.constant_spans[-1][1] == start:  # adjacent: one span to compare
            self.constant_spans[-1] = (self.constant_spans[-1][0], len(self._buf))
        else:
            self.constant_spans.append((start, len(self._buf)))

    def constant_uint32(self, value: int) -> FixedLayout:
        self._align(4)
        self._append_constant(struct.pack("<I", value))
        return self

    def constant_string(self, text: str) -> FixedLayout:
        data = text.encode() + b"\x00"
        self.constant_uint32(len(data))
        self._append_constant(data)
        return self

    def constant_strings(self, texts: tuple[str, ...] | list[str]) -> FixedLayout:
        self.constant_uint32(len(texts))
        for text in texts:
            self.constant_string(text)
        return self

    def _slot(self, name: str, dtype: str, count: int) -> None:
        dt = np.dtype(dtype)
        if count:
            self._align(dt.itemsize)
        self.slots[name] = (len(self._buf), dt, count)
        self._buf += bytes(dt.itemsize * count)

    def scalar_field(self, name: str, dtype: str) -> FixedLayout:
        self._slot(name, dtype, 1)
        return self

    def array_field(self, name: str, dtype: str, count: int) -> FixedLayout:
        """A fixed-size array, or consecutive primitives of one type (a Vector3, a Pose)."""
        self._slot(name, dtype, count)
        return self

    def sequence_field(self, name: str, dtype: str, count: int) -> FixedLayout:
        self.constant_uint32(count)
        self._slot(name, dtype, count)
        return self

    def stamp_field(self) -> FixedLayout:
        """``builtin_interfaces/Time``: int32 sec, uint32 nanosec; every stamp of a message is set at once."""
        k = self.stamps
        self.stamps += 1
        return self.scalar_field(f"sec{k}", "<i4").scalar_field(f"nanosec{k}", "<u4")

    def header(self, frame_id: str) -> FixedLayout:
        """``std_msgs/Header``: a stamp and a fixed frame id."""
        return self.stamp_field().constant_string(frame_id)

    # -- using -------------------------------------------------------------------------
    @property
    def size(self) -> int:
        return len(self._buf)

    def writer(self) -> LayoutWriter:
        return LayoutWriter(self)

    def matches(self, data: bytes) -> bool:
        """True when ``data`` has this layout: every constant byte. Bytes past the layout's end are
        not the message's (rmw_fastrtps sizes its buffer with padding for empty sequences that
        it does not write), so ``data`` may be longer."""
        if len(data) < len(self._buf):
            return False
        buf = self._buf
        return all(data[a:b] == buf[a:b] for a, b in self.constant_spans)

    def read(self, data: bytes, name: str) -> np.ndarray:
        """A copy of slot ``name``'s values in ``data`` (which ``matches``)."""
        offset, dt, count = self.slots[name]
        return np.frombuffer(data, dt, count, offset).copy()

    def read_scalar(self, data: bytes, name: str) -> int:
        offset, dt, _ = self.slots[name]
        return int(np.frombuffer(data, dt, 1, offset)[0])


class LayoutWriter:
    """A buffer holding a ``FixedLayout``'s template, with a writable view per slot.

    One writer per publisher: ``fill`` sets the stamps and the named slots and gives the message's
    bytes. Slots keep their values until set again.
    """

    def __init__(self, layout: FixedLayout) -> None:
        self._buf = bytearray(layout._buf)
        self.views = {name: np.frombuffer(self._buf, dt, count, offset)
                      for name, (offset, dt, count) in layout.slots.items()}
        self._stamps = [(self.views[f"sec{k}"], self.views[f"nanosec{k}"]) for k in range(layout.stamps)]

    def set(self, name: str, values) -> None:
        self.views[name][:] = np.ravel(values)

    def set_stamp(self, t: float) -> None:
        """Every stamp of the message to ``t`` (s), rounded to the nanosecond like ``convert.stamp``."""
        sec, nanosec = convert.stamp_parts(t)
        for sec_view, nanosec_view in self._stamps:
            sec_view[0], nanosec_view[0] = sec, nanosec

    def fill(self, t: float, **values) -> bytes:
        """The message stamped ``t`` with the named slots set: its bytes."""
        self.set_stamp(t)
        for name, value in values.items():
            self.set(name, value)
        return bytes(self._buf)


def _header(layout: FixedLayout, frame_id: str) -> FixedLayout:
    return layout.header(frame_id).scalar_field("tick", "<u8")


STATE_ARRAYS = (("q", contract.NQ), ("v", contract.NV), ("tau_measured", contract.NUM_JOINTS))
STATE_IMU_MOCAP = (("imu_orientation", 4), ("imu_angular_velocity", 3), ("imu_linear_acceleration", 3),
                   ("mocap_pose", 7))


def robot_state_layout() -> FixedLayout:
    """``ldog_msgs/RobotState`` as ``convert.robot_state_msg`` fills it (fields in the .msg order)."""
    layout = _header(FixedLayout(), contract.WORLD_FRAME).constant_strings(contract.JOINT_NAMES)
    for name, count in STATE_ARRAYS:
        layout.sequence_field(name, "<f8", count)
    layout.constant_strings(contract.FOOT_FRAMES)
    layout.sequence_field("foot_forces", "<f8", NUM_FEET * FOOT_DIM).sequence_field("contact", "u1", NUM_FEET)
    for name, count in STATE_IMU_MOCAP:
        layout.sequence_field(name, "<f8", count)
    return layout


def torque_command_layout(pure_torque: bool) -> FixedLayout:
    """``ldog_msgs/TorqueCommand`` as ``convert.torque_command_msg`` fills it: a pure torque command
    (``effort`` only, the servo arrays empty) or a full servo command."""
    layout = _header(FixedLayout(), "").constant_strings(contract.JOINT_NAMES)
    layout.sequence_field("effort", "<f8", contract.NUM_JOINTS)
    for name in convert.SERVO_JOINT_FIELDS:
        layout.sequence_field(name, "<f8", 0 if pure_torque else contract.NUM_JOINTS)
    layout.constant_strings(() if pure_torque else contract.FOOT_FRAMES)
    layout.sequence_field("contact_forces_predicted", "<f8", 0 if pure_torque else NUM_FEET * FOOT_DIM)
    layout.sequence_field("kf", "<f8", 0 if pure_torque else NUM_FEET)
    return layout


def _seconds(layout: FixedLayout, data: bytes) -> float:
    return layout.read_scalar(data, "sec0") + layout.read_scalar(data, "nanosec0") / convert.NS_PER_S


class RobotStateWire:
    """Encode (the sim) and decode (controller, planner) ``RobotState`` bytes; one per node."""

    layout = robot_state_layout()

    def __init__(self) -> None:
        self._writer = self.layout.writer()

    def encode(self, tick: int, t: float, q, v, tau, forces, contact, imu_quat, imu_gyro, imu_accel,
               mocap_position, mocap_quat) -> bytes:
        """The bytes of ``convert.robot_state_msg`` with the same arguments."""
        return self._writer.fill(t, tick=tick, q=q, v=v, tau_measured=tau, foot_forces=forces,
                                 contact=np.asarray(contact, dtype=bool), imu_orientation=imu_quat,
                                 imu_angular_velocity=imu_gyro, imu_linear_acceleration=imu_accel,
                                 mocap_pose=np.concatenate([mocap_position, mocap_quat]))

    @classmethod
    def decode(cls, data: bytes) -> convert.MeasuredState:
        """The validated state in ``data``; MessageError names what is wrong."""
        layout = cls.layout
        if not layout.matches(data):
            return convert.state_from_msg(deserialize_message(data, RobotState))
        return convert.checked_state(layout.read_scalar(data, "tick"), _seconds(layout, data),
                                     *(layout.read(data, name) for name, _ in STATE_ARRAYS),
                                     layout.read(data, "foot_forces"), layout.read(data, "contact") != 0)


class TorqueCommandWire:
    """Encode (the controller) and decode (the sim) ``TorqueCommand`` bytes; one per node."""

    pure_layout = torque_command_layout(pure_torque=True)
    servo_layout = torque_command_layout(pure_torque=False)

    def __init__(self) -> None:
        self._pure, self._servo = self.pure_layout.writer(), self.servo_layout.writer()

    def encode(self, tick: int, command: ServoCommand) -> bytes:
        """The bytes of ``convert.torque_command_msg(tick, command)``."""
        if command.pure_torque:
            return self._pure.fill(command.t, tick=tick, effort=command.tau_ff)
        return self._servo.fill(command.t, tick=tick, effort=command.tau_ff, position=command.q_ref,
                                velocity=command.v_ref, kp=command.kp, kd=command.kd,
                                contact_forces_predicted=command.f_hat, kf=command.kf)

    @classmethod
    def decode(cls, data: bytes) -> tuple[int, ServoCommand]:
        """The tick and validated command in ``data``; MessageError (naming the tick) if malformed."""
        for layout in (cls.servo_layout, cls.pure_layout):
            if layout.matches(data):
                tick, t = layout.read_scalar(data, "tick"), _seconds(layout, data)
                try:
                    if layout is cls.pure_layout:
                        return tick, convert.checked_torque_command(t, layout.read(data, "effort"))
                    arrays = [layout.read(data, name) for name, _ in convert.SERVO_SIZES]
                    return tick, convert.checked_servo_command(t, arrays)
                except MessageError as exc:
                    raise MessageError(f"tick {tick}: {exc}") from exc
        msg = deserialize_message(data, TorqueCommand)
        try:
            return int(msg.tick), convert.servo_command_from_msg(msg)
        except MessageError as exc:
            raise MessageError(f"tick {msg.tick}: {exc}") from exc


COVARIANCE_SIZE = 9


class SimStreamWire:
    """The bytes of the sim's other per-tick topics (``/clock``, joint states, foot forces, IMU,
    base pose), laid out as the standard messages; one per sim node."""

    clock_layout = FixedLayout().stamp_field()
    joint_state_layout = (FixedLayout().header("").constant_strings(contract.JOINT_NAMES)
                          .sequence_field("position", "<f8", contract.NUM_JOINTS)
                          .sequence_field("velocity", "<f8", contract.NUM_JOINTS)
                          .sequence_field("effort", "<f8", contract.NUM_JOINTS))
    foot_forces_layout = (FixedLayout().header(contract.WORLD_FRAME).constant_strings(contract.FOOT_FRAMES)
                          .constant_uint32(NUM_FEET).array_field("forces", "<f8", NUM_FEET * FOOT_DIM)
                          .sequence_field("contact", "u1", NUM_FEET))
    imu_layout = (FixedLayout().header(contract.BASE_LINK)
                  .array_field("orientation", "<f8", 4).array_field("orientation_covariance", "<f8", COVARIANCE_SIZE)
                  .array_field("angular_velocity", "<f8", 3)
                  .array_field("angular_velocity_covariance", "<f8", COVARIANCE_SIZE)
                  .array_field("linear_acceleration", "<f8", 3)
                  .array_field("linear_acceleration_covariance", "<f8", COVARIANCE_SIZE))
    pose_layout = FixedLayout().header(contract.WORLD_FRAME).array_field("pose", "<f8", 7)

    def __init__(self) -> None:
        self._clock, self._joints = self.clock_layout.writer(), self.joint_state_layout.writer()
        self._forces, self._imu = self.foot_forces_layout.writer(), self.imu_layout.writer()
        self._pose = self.pose_layout.writer()

    def clock(self, t: float) -> bytes:
        """``rosgraph_msgs/Clock`` at sim time ``t``."""
        return self._clock.fill(t)

    def joint_state(self, t: float, q_joints, v_joints, tau) -> bytes:
        """``sensor_msgs/JointState``: the contract's joints, angles, rates and efforts."""
        return self._joints.fill(t, position=q_joints, velocity=v_joints, effort=tau)

    def foot_forces(self, t: float, forces, contact) -> bytes:
        """``ldog_msgs/FootForces`` in ``world``: one Vector3 (N) and a contact flag per foot."""
        return self._forces.fill(t, forces=forces, contact=np.asarray(contact, dtype=bool))

    def imu(self, t: float, quat, gyro, accel) -> bytes:
        """``sensor_msgs/Imu`` in the body frame; the covariances stay zero (unknown)."""
        return self._imu.fill(t, orientation=quat, angular_velocity=gyro, linear_acceleration=accel)

    def pose(self, t: float, position, quat) -> bytes:
        """``geometry_msgs/PoseStamped`` in ``world``: position (m), quaternion x, y, z, w."""
        return self._pose.fill(t, pose=np.concatenate([position, quat]))
