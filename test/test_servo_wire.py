"""The servo command on the wire: TorqueCommand <-> ServoCommand, the servo split in SimStatus,
bags recorded with the TorqueCommand/SimStatus layouts from before the servo fields (reader,
replay, report, --check-controller), and the nodes' use of them."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from ldog_msgs.msg import SimStatus, TorqueCommand
from mcap_ros2._dynamic import serialize_dynamic
from rclpy.serialization import deserialize_message, serialize_message

from ldog_tools.recording import bag as bag_module
from ldog_tools.recording.bag import DEFINITION_SEPARATOR, BagReader, BagWriter, message_definition_text
from msg_defs import contract, convert
from msg_defs.errors import MessageError
from msg_defs.resources import node_parameters
from msg_defs.servo_command import ServoCommand
from msg_defs.wire import TorqueCommandWire

T = contract.TOPICS
N = contract.NUM_JOINTS
FEET = len(contract.FOOT_FRAMES)
COMMAND_TYPE = contract.TOPIC_TYPES[T.torque_command]
STATUS_TYPE = contract.TOPIC_TYPES[T.sim_status]
STATE_TYPE = contract.TOPIC_TYPES[T.robot_state]
OLD_TORQUE_COMMAND = "std_msgs/Header header\nuint64 tick\nstring[] joint_names\nfloat64[] effort\n"
"""TorqueCommand.msg before the servo fields (comments dropped: they do not change the layout)."""
OLD_SIM_STATUS = ("std_msgs/Header header\nuint64 tick\nuint64 missed_commands\nuint64 rejected_commands\n"
                  "string last_rejection\nbool fallen\ngeometry_msgs/Pose base_pose_truth\n")
"""SimStatus.msg before the servo split."""
T0_NS = 1_700_000_000_000_000_000
ANSWER_DELAY_NS = 1000
"""A command is logged this long after the state it answers."""
TICKS = 12
TAMPER = 0.25
"""Added to one recorded value to see --check-controller find it (in the field's unit)."""
EFFORT_LIMIT = 3.0


def _random_command(rng: np.random.Generator, t: float = 1.25) -> ServoCommand:
    return ServoCommand(t, rng.normal(size=N), rng.normal(size=N), rng.normal(size=N), rng.random(N) * 20,
                        rng.random(N), rng.normal(size=(FEET, 3)) * 5, rng.random(FEET))


def _fields_equal(a: ServoCommand, b: ServoCommand) -> None:
    for name in ("tau_ff", "q_ref", "v_ref", "kp", "kd", "f_hat", "kf"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


# -- TorqueCommand <-> ServoCommand ------------------------------------------------------------
def test_servo_command_round_trips_through_the_wire(rng) -> None:
    command = _random_command(rng)
    msg = deserialize_message(serialize_message(convert.torque_command_msg(42, command)), TorqueCommand)
    assert msg.tick == 42 and convert.seconds(msg.header.stamp) == pytest.approx(command.t, abs=1e-9)
    assert list(msg.joint_names) == list(contract.JOINT_NAMES) and list(msg.foot_names) == list(contract.FOOT_FRAMES)
    np.testing.assert_array_equal(np.array(msg.contact_forces_predicted), command.f_hat.ravel())  # row-major
    back = convert.servo_command_from_msg(msg)
    _fields_equal(command, back)
    assert back.t == pytest.approx(command.t, abs=1e-9) and not back.pure_torque


def test_pure_torque_command_leaves_the_servo_arrays_empty(rng) -> None:
    tau = rng.normal(size=N)
    pure = convert.torque_command_msg(3, ServoCommand.torque(0.5, tau))
    servo = convert.torque_command_msg(3, _random_command(rng, 0.5))
    for name in (*convert.SERVO_JOINT_FIELDS, *convert.SERVO_FOOT_FIELDS, "foot_names"):
        assert len(getattr(pure, name)) == 0, name
    assert len(serialize_message(pure)) < len(serialize_message(servo))
    back = convert.servo_command_from_msg(pure)
    assert back.pure_torque
    np.testing.assert_array_equal(back.tau_ff, tau)
    np.testing.assert_array_equal(back.kp, np.zeros(N))
    # the helpers the tests and tools use for pure torques agree
    np.testing.assert_array_equal(convert.torques_from_msg(pure), tau)
    np.testing.assert_array_equal(convert.torques_from_msg(convert.torque_command(3, 0.5, tau)), tau)


def test_torques_from_msg_refuses_a_servo_command(rng) -> None:
    with pytest.raises(MessageError, match=r"not a pure torque command.*kp"):
        convert.torques_from_msg(convert.torque_command_msg(9, _random_command(rng)))


def test_permuted_joint_and_foot_names_are_put_back_by_name(rng) -> None:
    command = _random_command(rng)
    msg = convert.torque_command_msg(1, command)
    joints = rng.permutation(N)
    feet = rng.permutation(FEET)
    msg.joint_names = [contract.JOINT_NAMES[i] for i in joints]
    for name in ("effort", *convert.SERVO_JOINT_FIELDS):
        setattr(msg, name, convert.f64(np.asarray(getattr(msg, name))[joints]))
    msg.foot_names = [contract.FOOT_FRAMES[i] for i in feet]
    msg.contact_forces_predicted = convert.f64(command.f_hat[feet])
    msg.kf = convert.f64(command.kf[feet])
    _fields_equal(command, convert.servo_command_from_msg(msg))


@pytest.mark.parametrize(("field", "value", "error"), [
    ("position", [np.nan] + [0.0] * (N - 1), r"position holds NaN/inf at indices \[0\]"),
    ("velocity", [0.0] * (N - 1) + [np.inf], rf"velocity holds NaN/inf at indices \[{N - 1}\]"),
    ("kd", [0.1] * (N - 1), rf"kd has {N - 1} values, expected {N}"),
    ("contact_forces_predicted", [0.0] * 11, r"contact_forces_predicted has 11 values, expected 12"),
    ("kp", [1.0] * 3 + [-2.0] + [1.0] * (N - 4), r"kp must be >= 0; indices \[3\] hold \[-2.0\]"),
    ("kf", [0.5, 0.5, -0.1, 0.5], r"kf must be >= 0; indices \[2\] hold \[-0.1\]"),
    ("effort", [0.0] * 5, rf"effort has 5 values, expected {N}"),
])
def test_malformed_servo_commands_are_refused_naming_the_field(rng, field, value, error) -> None:
    msg = convert.torque_command_msg(1, _random_command(rng))
    setattr(msg, field, convert.f64(value))
    with pytest.raises(MessageError, match=error):
        convert.servo_command_from_msg(msg)


def test_half_filled_servo_arrays_and_bad_foot_names_are_refused(rng) -> None:
    msg = convert.torque_command(1, 0.0, np.zeros(N))
    msg.kp = convert.f64(np.ones(N))  # gains but no references: not a pure torque command, not complete
    with pytest.raises(MessageError, match=f"position has 0 values, expected {N}"):
        convert.servo_command_from_msg(msg)
    msg = convert.torque_command_msg(1, _random_command(rng))
    msg.foot_names = ["lf_foot", "tail", "rf_foot", "rh_foot"]
    with pytest.raises(MessageError, match=r"foot names do not match the contract: unknown \['tail'\]"):
        convert.servo_command_from_msg(msg)


def test_servo_split_in_sim_status(rng) -> None:
    parts = [rng.normal(size=N) for _ in range(4)]
    msg = SimStatus()
    assert convert.servo_split_from_msg(msg) is None  # none sent (e.g. the layout before it)
    convert.set_servo_split(msg, convert.ServoSplit(*parts))
    msg = deserialize_message(serialize_message(msg), SimStatus)
    for name, values in zip(convert.SERVO_SPLIT_FIELDS, parts, strict=True):
        np.testing.assert_array_equal(np.array(getattr(msg, name)), values)
    order = rng.permutation(N)
    msg.joint_names = [contract.JOINT_NAMES[i] for i in order]
    for name, values in zip(convert.SERVO_SPLIT_FIELDS, parts, strict=True):
        setattr(msg, name, convert.f64(values[order]))
    split = convert.servo_split_from_msg(msg)
    for got, values in zip((split.applied, split.feedforward, split.pd, split.force), parts, strict=True):
        np.testing.assert_array_equal(got, values)
    msg.tau_servo_pd = convert.f64(np.zeros(3))
    with pytest.raises(MessageError, match=f"tau_servo_pd has 3 values, expected {N}"):
        convert.servo_split_from_msg(msg)


def test_fresh_schema_text_has_the_servo_fields(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "bag") as writer:
        writer.add_topic(T.torque_command, COMMAND_TYPE, "")
        writer.add_topic(T.sim_status, STATUS_TYPE, "")
    definitions = BagReader(tmp_path / "bag").definitions()
    command_text = definitions[COMMAND_TYPE].split(DEFINITION_SEPARATOR)[0]
    for line in ("float64[] effort", "float64[] position", "float64[] velocity", "float64[] kp", "float64[] kd",
                 "string[] foot_names", "float64[] contact_forces_predicted", "float64[] kf"):
        assert line in command_text, line
    assert "float64[] tau_servo_pd" in definitions[STATUS_TYPE]


# -- bags with the layouts from before the servo fields ----------------------------------------
def _old_definition(type_name: str, own_text: str) -> str:
    """A recorded schema: ``own_text`` with the installed dependencies (Header, Time, Pose ... unchanged)."""
    current = message_definition_text(type_name)
    return own_text + current[current.index("\n" + DEFINITION_SEPARATOR):]


def _old_encoder(type_name: str, own_text: str):
    return serialize_dynamic(type_name, _old_definition(type_name, own_text))[type_name]


def _stamp(t: float) -> dict:
    s = convert.stamp(t)
    return {"sec": s.sec, "nanosec": s.nanosec}


def _old_command(tick: int, t: float, effort) -> bytes:
    return _old_encoder(COMMAND_TYPE, OLD_TORQUE_COMMAND)({
        "header": {"stamp": _stamp(t), "frame_id": ""}, "tick": tick, "joint_names": list(contract.JOINT_NAMES),
        "effort": [float(x) for x in effort]})


def _old_status(tick: int, t: float, missed: int, z: float) -> bytes:
    pose = {"position": {"x": 0.0, "y": 0.0, "z": z}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
    return _old_encoder(STATUS_TYPE, OLD_SIM_STATUS)({
        "header": {"stamp": _stamp(t), "frame_id": ""}, "tick": tick, "missed_commands": missed,
        "rejected_commands": 0, "last_rejection": "", "fallen": False, "base_pose_truth": pose})


def _state_msg(tick: int, s) -> bytes:
    return serialize_message(convert.robot_state_msg(tick, s.t, s.q, s.v, s.tau_measured, s.foot_forces, s.contact,
                                                     s.imu_quat, s.imu_gyro, s.imu_accel, s.mocap_position,
                                                     s.mocap_quat))


def _walk(servo: str, ticks: int = TICKS):
    """(states, commands) of a short in-process stand: a ``servo`` controller of config/controller.yaml
    (variant LG-F/ID, no plan) driving the sim at that setting's control period."""
    from ldog_common.robot_model import load_robot
    from ldog_control.controller import WholeBodyController
    from ldog_sim.physics import LittleDogSim
    from ldog_sim.sim_config import SimConfig
    from ldog_tools.bringup.walk import controller_config

    config = controller_config("LG-F/ID", servo)
    states, commands = [], []
    with LittleDogSim(SimConfig(control_period=config.control_period)) as sim:
        s = sim.reset()
        ctrl = WholeBodyController(load_robot(), config)
        for _ in range(ticks):
            out = ctrl.step(s.t, s.q, s.v, s.foot_forces)
            states.append(s)
            commands.append(out.command)
            s = sim.step(out.command)
    return states, commands


@pytest.fixture(scope="module")
def host_walk():
    return _walk("host")


@pytest.fixture(scope="module")
def onboard_walk():
    return _walk("onboard")


def _write_old_bag(path: Path, states, commands, tamper: tuple[int, int] | None = None) -> Path:
    """States (installed RobotState) with the old TorqueCommand and SimStatus layouts."""
    with BagWriter(path) as writer:
        writer.add_topic(T.robot_state, STATE_TYPE, "")
        writer.add_topic(T.torque_command, COMMAND_TYPE, "", definition=_old_definition(COMMAND_TYPE,
                                                                                         OLD_TORQUE_COMMAND))
        writer.add_topic(T.sim_status, STATUS_TYPE, "", definition=_old_definition(STATUS_TYPE, OLD_SIM_STATUS))
        for tick, (s, c) in enumerate(zip(states, commands, strict=True)):
            ns = T0_NS + round(s.t * convert.NS_PER_S)
            writer.write(T.robot_state, _state_msg(tick, s), ns)
            writer.write(T.sim_status, _old_status(tick, s.t, tick // 5, float(s.truth_q[2])), ns)
            effort = c.tau_ff.copy()
            if tamper is not None and tamper[0] == tick:
                effort[tamper[1]] += TAMPER
            writer.write(T.torque_command, _old_command(tick, s.t, effort), ns + ANSWER_DELAY_NS)
    return path


def _write_new_bag(path: Path, states, commands, tamper: tuple[int, str, int] | None = None,
                   split=None) -> Path:
    with BagWriter(path) as writer:
        for topic, type_name in ((T.robot_state, STATE_TYPE), (T.torque_command, COMMAND_TYPE),
                                 (T.sim_status, STATUS_TYPE)):
            writer.add_topic(topic, type_name, "")
        for tick, (s, c) in enumerate(zip(states, commands, strict=True)):
            ns = T0_NS + round(s.t * convert.NS_PER_S)
            writer.write(T.robot_state, _state_msg(tick, s), ns)
            status = SimStatus(tick=tick)
            status.header.stamp = convert.stamp(s.t)
            if split is not None:
                convert.set_servo_split(status, split(tick))
            writer.write(T.sim_status, serialize_message(status), ns)
            msg = convert.torque_command_msg(tick, c)
            if tamper is not None and tamper[0] == tick:
                values = np.array(getattr(msg, tamper[1]))
                values[tamper[2]] += TAMPER
                setattr(msg, tamper[1], convert.f64(values))
            writer.write(T.torque_command, serialize_message(msg), ns + ANSWER_DELAY_NS)
    return path


def test_bag_reader_fills_old_layouts_by_field_name(tmp_path: Path, host_walk) -> None:
    states, commands = host_walk
    reader = BagReader(_write_old_bag(tmp_path / "old", states, commands))
    assert not reader.current_layout(T.torque_command) and not reader.current_layout(T.sim_status)
    assert reader.current_layout(T.robot_state)
    got = {T.torque_command: [], T.sim_status: [], T.robot_state: []}
    for m in reader.messages():
        msg = reader.decode(m)
        assert isinstance(msg, bag_module.message_class(m.type))
        # what replay publishes: the installed layout, decodable by the installed class
        assert deserialize_message(reader.current_data(m), type(msg)) == msg
        got[m.topic].append(msg)
    for tick, (msg, s, c) in enumerate(zip(got[T.torque_command], states, commands, strict=True)):
        assert msg.tick == tick and convert.seconds(msg.header.stamp) == pytest.approx(s.t, abs=1e-9)
        np.testing.assert_array_equal(convert.torques_from_msg(msg), c.tau_ff)
        assert len(msg.kp) == 0 and len(msg.foot_names) == 0  # not in the old layout: defaults
    for tick, status in enumerate(got[T.sim_status]):
        assert status.missed_commands == tick // 5
        assert status.base_pose_truth.position.z == pytest.approx(float(states[tick].truth_q[2]))
        assert convert.servo_split_from_msg(status) is None


def test_report_reads_an_old_bag_and_plots_the_servo_split_of_a_new_one(tmp_path: Path, host_walk,
                                                                         onboard_walk) -> None:
    from ldog_tools.analysis.report import load_run, write_report

    states, commands = host_walk
    run_dir = tmp_path / "old_run"
    _write_old_bag(run_dir / "bag", states, commands)
    old = load_run(run_dir / "bag")
    assert len(old.t) == TICKS and old.missed == (TICKS - 1) // 5 and old.servo == {}
    np.testing.assert_allclose(old.truth_pos[:, 2], [s.truth_q[2] for s in states])
    report = write_report(run_dir)
    assert report.numbers["missed_ticks"] == (TICKS - 1) // 5 and all(p.is_file() for p in report.plots)

    states, commands = onboard_walk
    rng = np.random.default_rng(7)
    splits = [convert.ServoSplit(*(rng.normal(size=N) for _ in range(4))) for _ in states]
    new = load_run(_write_new_bag(tmp_path / "new_run" / "bag", states, commands, split=splits.__getitem__))
    assert new.servo["t"] == pytest.approx([s.t for s in states])
    for name in ("applied", "feedforward", "pd", "force"):
        np.testing.assert_array_equal(new.servo[name], [getattr(sp, name) for sp in splits])
    report = write_report(tmp_path / "new_run")
    assert any(p.name == "knee_tracking.png" for p in report.plots)


def test_check_controller_on_an_old_layout_bag_compares_effort_with_a_host_controller(
        tmp_path: Path, host_walk, capsys: pytest.CaptureFixture[str]) -> None:
    from ldog_tools.recording.check_controller import LEGACY_LAYOUT_NOTE, check_controller
    from ldog_tools.recording.replay import EXIT_FAILURE, EXIT_OK, EXIT_USAGE, main

    states, commands = host_walk
    bag = _write_old_bag(tmp_path / "old", states, commands)
    result = check_controller(bag, variant="LG-F/ID")
    assert result.legacy_layout and result.servo == "host"
    assert result.identical and result.ticks_compared == TICKS
    assert main([str(bag), "--check-controller", "--variant", "LG-F/ID"]) == EXIT_OK
    out = capsys.readouterr().out
    assert f"command layout     {LEGACY_LAYOUT_NOTE}" in out and "PASS" in out
    # an onboard controller cannot be checked against whole torques: refused, exit 2
    assert main([str(bag), "--check-controller", "--variant", "LG-F/ID", "--param", "servo=onboard"]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert "pure-torque TorqueCommand layout from before the servo fields" in err and "onboard" in err
    # a changed effort is found where it was changed
    joint = contract.JOINT_NAMES.index("rh_knee")
    tampered = check_controller(_write_old_bag(tmp_path / "tampered", states, commands, (5, joint)), "LG-F/ID")
    assert not tampered.identical and tampered.ticks_differing == 1
    assert (tampered.worst_tick, tampered.worst_field, tampered.worst_element) == (5, "effort", "rh_knee")
    assert tampered.max_abs_deviation == pytest.approx(TAMPER)
    assert main([str(tmp_path / "tampered"), "--check-controller", "--variant", "LG-F/ID"]) == EXIT_FAILURE


@pytest.mark.parametrize(("field", "index", "element"), [
    ("kp", 4, contract.JOINT_NAMES[4]), ("position", 11, contract.JOINT_NAMES[11]),
    ("contact_forces_predicted", 5, f"{contract.FOOT_FRAMES[1]} z"), ("kf", 3, contract.FOOT_FRAMES[3])])
def test_check_controller_compares_the_whole_servo_command(tmp_path: Path, onboard_walk, field, index,
                                                           element) -> None:
    from ldog_tools.recording.check_controller import check_controller

    states, commands = onboard_walk
    assert not commands[0].pure_torque  # the onboard setting sends gains
    baseline = check_controller(_write_new_bag(tmp_path / "same", states, commands), "LG-F/ID")
    assert baseline.identical and not baseline.legacy_layout and baseline.servo == "onboard"
    assert baseline.servo_source == "from the recorded commands" and baseline.ticks_compared == TICKS
    tampered = check_controller(_write_new_bag(tmp_path / "tampered", states, commands, (7, field, index)),
                                "LG-F/ID")
    assert not tampered.identical and tampered.ticks_differing == 1
    assert (tampered.worst_tick, tampered.worst_field, tampered.worst_element) == (7, field, element)
    assert tampered.max_abs_deviation == pytest.approx(TAMPER)


# -- nodes (in this process, no spinning: the callbacks are called directly) ---------------------
@pytest.fixture
def context(monkeypatch: pytest.MonkeyPatch):
    import rclpy
    import ros_util
    from rclpy.context import Context

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_util.fresh_domain_id())
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _spy(obj, name: str) -> list:
    calls: list = []
    real = getattr(obj, name)

    def spy(*args, **kwargs):
        calls.append((args, kwargs))
        return real(*args, **kwargs)

    setattr(obj, name, spy)
    return calls


@pytest.mark.ros
def test_sim_node_safe_stop_fades_a_servo_command_in_the_servo_and_a_torque_as_before(context) -> None:
    from ldog_common.robot_model import load_robot
    from ldog_sim import safe_stop
    from ldog_sim.node import SimNode

    node = SimNode(context=context)
    try:
        steps, statuses = _spy(node.sim, "step"), _spy(node.pub_status, "publish")
        q_nominal = load_robot().q_nominal[7:]
        hold = ServoCommand(0.0, np.zeros(N), q_nominal, np.zeros(N), np.full(N, 8.0), np.full(N, 0.05))
        node._on_command(serialize_message(convert.torque_command_msg(0, hold)))  # lockstep: tick 0 answered, stepped
        (command,), kwargs = steps[-1]
        _fields_equal(command, hold)
        assert kwargs == {} and node.state.tick == 1
        split = convert.servo_split_from_msg(statuses[-1][0][0])
        np.testing.assert_array_equal(split.applied, node.state.tau_measured)
        for got, want in ((split.feedforward, node.state.servo_ff), (split.pd, node.state.servo_pd),
                          (split.force, node.state.servo_force)):
            np.testing.assert_array_equal(got, want)
        # the controller is lost: the held servo command goes to the servo with the fade from this time
        t_lost, p = node.state.t, node.safe_params
        node._begin_safe_stop(1.0)
        node._safe_tick()
        node._safe_tick()
        for (command,), kwargs in steps[-2:]:
            _fields_equal(command, hold)
            assert kwargs == {"fade": (t_lost, p.safe_ramp_time, p.safe_damping_kd, p.safe_torque_limit)}
        # a pure torque command for the current tick ends it; a loss then fades that torque per tick as before
        tau = np.linspace(-4.0, 4.0, N)  # beyond the effort limit at both ends: the held torque is the clamped one
        first = len(steps)  # the sim's step may call itself for a pure torque command: look at the outer call
        node._on_command(serialize_message(convert.torque_command(node.state.tick, node.state.t, tau)))
        (command,), kwargs = steps[first]
        assert kwargs == {} and command.pure_torque
        node._begin_safe_stop(1.0)
        held = np.clip(tau, -EFFORT_LIMIT, EFFORT_LIMIT)
        for k in range(2):  # the fade clock: k ticks since the loss
            v = node.state.v[6:].copy()
            first = len(steps)
            node._safe_tick()
            (command,), kwargs = steps[first]
            expected = safe_stop.safe_torques(held, v, k * node.config.control_period, p)
            assert kwargs == {} and isinstance(command, np.ndarray)
            np.testing.assert_array_equal(command, expected)
        assert not np.array_equal(command, held)  # it did fade
    finally:
        node.sim.close()
        node.destroy_node()


@pytest.mark.ros
@pytest.mark.parametrize("servo", ["onboard", "host"])
def test_controller_node_sends_the_core_command_and_its_damping_command(context, servo) -> None:
    from rclpy.parameter import Parameter

    from ldog_common.robot_model import load_robot
    from ldog_control.controller import WholeBodyController
    from ldog_control.node import ControllerNode
    from ldog_sim.physics import LittleDogSim
    from ldog_sim.sim_config import SimConfig

    damping_kd = node_parameters("controller", "ldog_controller")["damping_kd"]
    node = ControllerNode(context=context, parameter_overrides=[Parameter("servo", value=servo)])
    try:
        sent = _spy(node.pub_cmd, "publish")
        with LittleDogSim(SimConfig(control_period=node.config.control_period)) as sim:
            s = sim.reset()
        node._on_state(serialize_message(convert.robot_state_msg(
            0, s.t, s.q, s.v, s.tau_measured, s.foot_forces, s.contact, s.imu_quat, s.imu_gyro, s.imu_accel,
            s.mocap_position, s.mocap_quat)))
        reference = WholeBodyController(load_robot(), node.config).step(s.t, s.q, s.v, s.foot_forces).command
        got = TorqueCommandWire.decode(sent[-1][0][0])[1]
        assert got.pure_torque == (servo == "host")
        _fields_equal(got, convert.servo_command_from_msg(convert.torque_command_msg(0, reference)))
        # the state stream stops: the damping command for this setting
        v = np.linspace(-2.0, 2.0, contract.NV)
        node._last_v = v
        node._last_state_wall = time.monotonic() - 2 * node.config.state_timeout
        node._check_staleness()
        damping = TorqueCommandWire.decode(sent[-1][0][0])[1]
        if servo == "onboard":  # the servo damps at its own rate: kd only, no reference rate, no torque
            np.testing.assert_array_equal(damping.kd, np.full(N, damping_kd))
            for name in ("tau_ff", "kp", "v_ref", "kf"):
                assert not np.any(getattr(damping, name)), name
        else:  # the damping torque, clamped
            assert damping.pure_torque
            np.testing.assert_allclose(damping.tau_ff, np.clip(-damping_kd * v[6:], -EFFORT_LIMIT, EFFORT_LIMIT),
                                       rtol=0, atol=1e-12)
    finally:
        node.destroy_node()


# -- ldog_walk --servo ---------------------------------------------------------------------------
@pytest.mark.parametrize("servo", ["host", "onboard"])
def test_walk_servo_option_sets_the_controller_and_the_sim_period(servo) -> None:
    from ldog_sim.sim_config import SimConfig
    from ldog_tools.bringup.walk import parse_args

    yaml_params = node_parameters("controller", "ldog_controller")
    opts = parse_args(["--servo", servo])
    assert opts.servo == servo and opts.controller_params()["servo"] == servo
    assert SimConfig.from_params(opts.sim_params()).control_period == yaml_params[f"{servo}_control_period"]
    assert parse_args([]).servo == yaml_params["servo"]  # the default: config/controller.yaml


def test_walk_help_lists_servo_and_a_contradicting_sim_period_is_refused(tmp_path: Path, capsys) -> None:
    from ldog_tools.bringup.walk import main

    with pytest.raises(SystemExit):
        main(["--help"])
    assert "--servo {host,onboard}" in capsys.readouterr().out
    host_period = node_parameters("controller", "ldog_controller")["host_control_period"]
    assert main(["--servo", "onboard", "--sim-param", f"control_period={host_period}",
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert f"control_period={host_period}" in err and "--servo" in err
    assert not (tmp_path / "x").exists()


# -- replay of an old-layout bag -----------------------------------------------------------------
@pytest.mark.ros
def test_replay_publishes_an_old_layout_command_in_the_installed_layout(tmp_path: Path, context, host_walk) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile

    from ldog_tools.recording.replay import Player, ReplayOptions
    from msg_defs.runner import StopFlag

    states, commands = host_walk
    bag = _write_old_bag(tmp_path / "old", states, commands)
    node = rclpy.create_node("ldog_test_old_replay", context=context)
    try:
        got: list[bytes] = []
        node.create_subscription(TorqueCommand, T.torque_command, got.append, QoSProfile(depth=100), raw=True)
        player = Player(node, BagReader(bag), ReplayOptions(path=bag, topics=(T.torque_command,), rate=10.0))
        deadline = time.monotonic() + 10.0
        while player.publishers[T.torque_command].get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        player.play(StopFlag())
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        while len(got) < TICKS and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
    finally:
        node.destroy_node()
    received = [deserialize_message(data, TorqueCommand) for data in got]
    assert [m.tick for m in received] == list(range(TICKS))
    for msg, c in zip(received, commands, strict=True):
        np.testing.assert_array_equal(convert.torques_from_msg(msg), c.tau_ff)
