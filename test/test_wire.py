"""The fixed-layout wire codecs (msg_defs/wire.py) against rclpy's own serialization.

Every encoder's bytes must deserialize, with rclpy, to the message built field by field with the
rosidl classes, and equal rclpy's serialization of that message on every byte but the padding;
every decoder must give what ``msg_defs.convert`` gives for rclpy's bytes, refuse what it refuses
with the same error, and fall back to it for any other layout.
"""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, Vector3
from ldog_msgs.msg import FootForces, RobotState, TorqueCommand
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from msg_defs import contract, convert, wire
from msg_defs.errors import MessageError
from msg_defs.servo_command import ServoCommand

N = contract.NUM_JOINTS
FEET = len(contract.FOOT_FRAMES)
SAMPLES = 20


def _payload_mask(layout: wire.FixedLayout) -> np.ndarray:
    """True on every byte that is not padding: the constants and the numbers' slots."""
    mask = np.zeros(layout.size, dtype=bool)
    for start, end in layout.constant_spans:
        mask[start:end] = True
    for offset, dtype, count in layout.slots.values():
        mask[offset:offset + dtype.itemsize * count] = True
    return mask


def _assert_same_bytes(layout: wire.FixedLayout, ours: bytes, msg) -> None:
    """``ours`` reads back as ``msg`` and equals rclpy's bytes of it except in the padding (rclpy's
    buffer may be longer: it sizes empty sequences with padding it does not write)."""
    assert deserialize_message(ours, type(msg)) == msg
    theirs = serialize_message(msg)
    assert len(ours) == layout.size <= len(theirs)
    mask = _payload_mask(layout)
    a, b = np.frombuffer(ours, np.uint8), np.frombuffer(theirs, np.uint8)[:layout.size]
    assert mask.sum() > 0.9 * layout.size
    np.testing.assert_array_equal(a[mask], b[mask])


def _stamp(rng) -> float:
    return float(rng.integers(0, 10**6)) + float(rng.integers(0, 10**9)) * 1e-9


def _state_args(rng) -> tuple:
    q = rng.normal(size=contract.NQ)
    q[3:7] /= np.linalg.norm(q[3:7])
    return (int(rng.integers(0, 2**63)), _stamp(rng), q, rng.normal(size=contract.NV), rng.normal(size=N),
            rng.normal(size=(FEET, 3)), rng.random(FEET) < 0.5, q[3:7], rng.normal(size=3), rng.normal(size=3),
            rng.normal(size=3), rng.normal(size=4))


def _reference_state(tick, t, q, v, tau, forces, contact, imu_quat, gyro, accel, position, quat) -> RobotState:
    """A RobotState built field by field with rosidl's classes (no convert, no wire)."""
    msg = RobotState(tick=tick, joint_names=list(contract.JOINT_NAMES), q=q.tolist(), v=v.tolist(),
                     tau_measured=tau.tolist(), foot_names=list(contract.FOOT_FRAMES),
                     foot_forces=forces.ravel().tolist(), contact=[bool(c) for c in contact],
                     imu_orientation=imu_quat.tolist(), imu_angular_velocity=gyro.tolist(),
                     imu_linear_acceleration=accel.tolist(), mocap_pose=[*position.tolist(), *quat.tolist()])
    msg.header.stamp, msg.header.frame_id = convert.stamp(t), contract.WORLD_FRAME
    return msg


def _random_command(rng) -> ServoCommand:
    return ServoCommand(_stamp(rng), rng.normal(size=N), rng.normal(size=N), rng.normal(size=N), rng.random(N) * 20,
                        rng.random(N), rng.normal(size=(FEET, 3)), rng.random(FEET))


def _reference_command(tick: int, c: ServoCommand) -> TorqueCommand:
    msg = TorqueCommand(tick=tick, joint_names=list(contract.JOINT_NAMES), effort=c.tau_ff.tolist())
    msg.header.stamp = convert.stamp(c.t)
    if not c.pure_torque:
        msg.position, msg.velocity, msg.kp, msg.kd = (a.tolist() for a in (c.q_ref, c.v_ref, c.kp, c.kd))
        msg.foot_names, msg.kf = list(contract.FOOT_FRAMES), c.kf.tolist()
        msg.contact_forces_predicted = c.f_hat.ravel().tolist()
    return msg


def _assert_states_equal(a: convert.MeasuredState, b: convert.MeasuredState) -> None:
    assert (a.tick, a.t) == (b.tick, b.t)
    for name in ("q", "v", "tau_measured", "foot_forces", "contact"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _assert_commands_equal(a: ServoCommand, b: ServoCommand) -> None:
    assert a.t == b.t
    for name in ("tau_ff", "q_ref", "v_ref", "kp", "kd", "f_hat", "kf"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


# -- RobotState --------------------------------------------------------------------------------
def test_robot_state_bytes_are_rclpy_s(rng) -> None:
    codec = wire.RobotStateWire()
    for _ in range(SAMPLES):
        args = _state_args(rng)
        _assert_same_bytes(codec.layout, codec.encode(*args), _reference_state(*args))


def test_robot_state_decodes_as_convert_does(rng) -> None:
    for _ in range(SAMPLES):
        msg = _reference_state(*_state_args(rng))
        data = serialize_message(msg)
        assert wire.RobotStateWire.layout.matches(data)
        _assert_states_equal(wire.RobotStateWire.decode(data), convert.state_from_msg(msg))


def test_robot_state_of_another_layout_falls_back_to_convert(rng) -> None:
    in_order = _reference_state(*_state_args(rng))
    msg = _reference_state(*_state_args(rng))
    order = rng.permutation(N)  # a permuted joint order is put back by name
    msg.joint_names = [contract.JOINT_NAMES[i] for i in order]
    msg.q = [*in_order.q[:7], *np.array(in_order.q[7:])[order]]
    msg.v = [*in_order.v[:6], *np.array(in_order.v[6:])[order]]
    msg.tau_measured = np.array(in_order.tau_measured)[order].tolist()
    msg.header, msg.tick, msg.foot_forces, msg.contact = in_order.header, in_order.tick, in_order.foot_forces, \
        in_order.contact
    data = serialize_message(msg)
    assert not wire.RobotStateWire.layout.matches(data)
    _assert_states_equal(wire.RobotStateWire.decode(data), convert.state_from_msg(in_order))


@pytest.mark.parametrize("field, index, value, error", [
    ("q", 9, float("nan"), r"q holds NaN/inf at indices \[9\]"),
    ("q", 3, 3.0, r"base quaternion .* has norm"),
    ("foot_forces", 4, float("inf"), r"foot_forces holds NaN/inf at indices \[4\]"),
])
def test_a_bad_robot_state_is_refused_alike_on_both_paths(rng, field, index, value, error) -> None:
    msg = _reference_state(*_state_args(rng))
    values = list(getattr(msg, field))
    values[index] = value
    setattr(msg, field, values)
    data = serialize_message(msg)
    assert wire.RobotStateWire.layout.matches(data)
    with pytest.raises(MessageError, match=error) as fast:
        wire.RobotStateWire.decode(data)
    with pytest.raises(MessageError) as slow:
        convert.state_from_msg(msg)
    assert str(fast.value) == str(slow.value)


def test_a_robot_state_with_an_unknown_joint_name_is_refused(rng) -> None:
    msg = _reference_state(*_state_args(rng))
    names = list(msg.joint_names)
    names[0] = names[0][:-1] + "X"  # same length: the sizes still match, the constant bytes do not
    msg.joint_names = names
    data = serialize_message(msg)
    assert len(data) >= wire.RobotStateWire.layout.size and not wire.RobotStateWire.layout.matches(data)
    with pytest.raises(MessageError, match="joint names do not match the contract"):
        wire.RobotStateWire.decode(data)


# -- TorqueCommand -----------------------------------------------------------------------------
@pytest.mark.parametrize("pure", [False, True])
def test_torque_command_bytes_are_rclpy_s(rng, pure) -> None:
    codec = wire.TorqueCommandWire()
    layout = codec.pure_layout if pure else codec.servo_layout
    for _ in range(SAMPLES):
        command = ServoCommand.torque(_stamp(rng), rng.normal(size=N)) if pure else _random_command(rng)
        tick = int(rng.integers(0, 2**63))
        ours = codec.encode(tick, command)
        _assert_same_bytes(layout, ours, _reference_command(tick, command))
        got_tick, back = wire.TorqueCommandWire.decode(serialize_message(_reference_command(tick, command)))
        assert got_tick == tick
        _assert_commands_equal(back, convert.servo_command_from_msg(_reference_command(tick, command)))
        _assert_commands_equal(wire.TorqueCommandWire.decode(ours)[1], back)


def test_a_bad_torque_command_names_its_tick_on_both_paths(rng) -> None:
    msg = _reference_command(7, _random_command(rng))
    msg.kd = [*msg.kd[:5], -1.0, *msg.kd[6:]]
    with pytest.raises(MessageError, match=r"^tick 7: kd must be >= 0; indices \[5\]") as fast:
        wire.TorqueCommandWire.decode(serialize_message(msg))
    msg.joint_names = list(reversed(msg.joint_names))  # another layout: rclpy and convert
    with pytest.raises(MessageError, match=r"^tick 7: kd must be >= 0") as slow:
        wire.TorqueCommandWire.decode(serialize_message(msg))
    assert "kd" in str(fast.value) and "kd" in str(slow.value)


def test_a_torque_command_of_another_layout_falls_back_to_convert(rng) -> None:
    command = _random_command(rng)
    msg = _reference_command(3, command)
    msg.header.frame_id = "base_link"  # any other frame id is another layout
    data = serialize_message(msg)
    assert not any(layout.matches(data) for layout in (wire.TorqueCommandWire.servo_layout,
                                                       wire.TorqueCommandWire.pure_layout))
    tick, back = wire.TorqueCommandWire.decode(data)
    assert tick == 3
    _assert_commands_equal(back, command)


# -- the sim's other per-tick topics -----------------------------------------------------------
def test_the_sim_stream_bytes_are_rclpy_s(rng) -> None:
    codec = wire.SimStreamWire()
    for _ in range(SAMPLES):
        t = _stamp(rng)
        stamp = convert.stamp(t)
        q, v, tau = rng.normal(size=N), rng.normal(size=N), rng.normal(size=N)
        js = JointState(name=list(contract.JOINT_NAMES), position=q.tolist(), velocity=v.tolist(),
                        effort=tau.tolist())
        js.header.stamp = stamp
        _assert_same_bytes(codec.joint_state_layout, codec.joint_state(t, q, v, tau), js)
        forces, contact = rng.normal(size=(FEET, 3)), rng.random(FEET) < 0.5
        ff = FootForces(foot_names=list(contract.FOOT_FRAMES), contact=[bool(c) for c in contact],
                        forces=[Vector3(x=f[0], y=f[1], z=f[2]) for f in forces.tolist()])
        ff.header.stamp, ff.header.frame_id = stamp, contract.WORLD_FRAME
        _assert_same_bytes(codec.foot_forces_layout, codec.foot_forces(t, forces, contact), ff)
        quat, gyro, accel = rng.normal(size=4), rng.normal(size=3), rng.normal(size=3)
        imu = Imu()
        imu.header.stamp, imu.header.frame_id = stamp, contract.BASE_LINK
        o = imu.orientation
        o.x, o.y, o.z, o.w = quat.tolist()
        imu.angular_velocity = Vector3(x=gyro[0], y=gyro[1], z=gyro[2])
        imu.linear_acceleration = Vector3(x=accel[0], y=accel[1], z=accel[2])
        _assert_same_bytes(codec.imu_layout, codec.imu(t, quat, gyro, accel), imu)
        position = rng.normal(size=3)
        ps = PoseStamped()
        ps.header.stamp, ps.header.frame_id = stamp, contract.WORLD_FRAME
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = position.tolist()
        p = ps.pose.orientation
        p.x, p.y, p.z, p.w = quat.tolist()
        _assert_same_bytes(codec.pose_layout, codec.pose(t, position, quat), ps)
        _assert_same_bytes(codec.clock_layout, codec.clock(t), Clock(clock=stamp))


def test_a_layout_aligns_each_primitive_to_its_size_after_the_encapsulation_header() -> None:
    """The CDR rule the layouts rely on, on a layout worked out by hand (byte offsets in the
    buffer, whose 4-byte encapsulation header does not count for alignment): stamp at 4-11, the
    frame id's length at 12-15 and "a\\0" at 16-17, padding to payload byte 16, the uint64 at 20-27."""
    layout = wire.FixedLayout().header("a").scalar_field("tick", "<u8")
    assert layout.slots["sec0"][0] == 4 and layout.slots["nanosec0"][0] == 8
    assert layout.constant_spans == [(0, 4), (12, 18)]
    assert layout.slots["tick"][0] == 20 and layout.size == 28
