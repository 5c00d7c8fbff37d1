"""Property-based fuzzing of every message handler: a clear MessageError or a sane value.

For each handler the property is: any input either raises ``MessageError`` (the project's
type, caught by the nodes) or converts to finite arrays of the contract's sizes. Where a
valid conversion is possible an independent reference is checked too: a state whose joints
arrive in another order equals the original after the handler reorders it; an accepted plan
driven through the controller gives finite torques within the effort limit.
"""

from __future__ import annotations

import array
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ldog_msgs.msg import HeightMap as HeightMapMsg

from ldog_common.plan_msg import plan_from_msg, plan_to_msg
from ldog_control.control_law import ControllerConfig
from ldog_control.controller import WholeBodyController
from ldog_planner.plan import make_plan
from ldog_tools.faults.fault_report import CaseTally
from msg_defs import contract, convert
from msg_defs.errors import MessageError
from msg_defs.height_map import HeightMap

pytestmark = pytest.mark.reliability
EXAMPLES = 60
EFFORT_LIMIT = 3.0
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture],
                derandomize=True)
"""Modest, reproducible example counts (derandomized: the same cases every run)."""
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
names = st.sampled_from([*contract.JOINT_NAMES, "tail", "", "lf_knee "])
_cases = CaseTally("MessageError")
"""handler -> tried, handled, refused with MessageError (a case that fails is tried, not handled)."""
_try, _tally = _cases.tried, _cases.handled


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    _cases.report()


# -- torque commands -----------------------------------------------------------------------
@FUZZ
@given(effort=st.one_of(st.lists(floats, min_size=0, max_size=16),
                       st.lists(st.floats(-10.0, 10.0), min_size=12, max_size=12)), joint_names=st.one_of(
    st.permutations(contract.JOINT_NAMES), st.lists(names, min_size=0, max_size=14)))
def test_torque_command_parsing(effort, joint_names):
    _try("torque command parsing")
    msg = convert.torque_command(0, 0.0, np.zeros(contract.NUM_JOINTS))
    msg.effort = convert.f64(effort)
    msg.joint_names = list(joint_names)
    refused, tau = _cases.attempt("torque command parsing", lambda: convert.torques_from_msg(msg), MessageError)
    if refused:
        return
    assert tau.shape == (contract.NUM_JOINTS,) and np.all(np.isfinite(tau))
    expected = dict(zip(joint_names, effort, strict=True))  # name -> value: the reference reordering
    assert tau.tolist() == [expected[n] for n in contract.JOINT_NAMES]
    _tally("torque command parsing", False)


# -- servo commands ------------------------------------------------------------------------
SERVO_ARRAYS = {"position": 12, "velocity": 12, "kp": 12, "kd": 12, "contact_forces_predicted": 12, "kf": 4}
GAINS = ("kp", "kd", "kf")


@FUZZ
@given(seed=st.integers(0, 2**16), field=st.sampled_from(sorted(SERVO_ARRAYS)),
       size_delta=st.sampled_from([0, 0, -1, 1, -12]), bad=st.one_of(st.none(), floats),
       joint_names=st.one_of(st.permutations(contract.JOINT_NAMES), st.lists(names, min_size=12, max_size=12)),
       foot_names=st.one_of(st.permutations(contract.FOOT_FRAMES),
                            st.lists(st.sampled_from([*contract.FOOT_FRAMES, "tail"]), min_size=4, max_size=4)))
def test_servo_command_parsing(seed, field, size_delta, bad, joint_names, foot_names):
    _try("servo command parsing")
    rng = np.random.default_rng(seed)
    values = {"effort": rng.normal(0, 1, 12), **{k: rng.normal(0, 1, n) for k, n in SERVO_ARRAYS.items()}}
    for gain in GAINS:
        values[gain] = np.abs(values[gain])
    changed = values[field]
    if bad is not None:
        changed[rng.integers(changed.size)] = bad
    values[field] = changed[:max(0, changed.size + size_delta)] if size_delta <= 0 else \
        np.r_[changed, np.zeros(size_delta)]
    msg = convert.torque_command(0, 0.0, values["effort"])
    for name in SERVO_ARRAYS:
        setattr(msg, name, convert.f64(values[name]))
    msg.joint_names, msg.foot_names = list(joint_names), list(foot_names)
    refused, command = _cases.attempt("servo command parsing", lambda: convert.servo_command_from_msg(msg),
                                      MessageError)
    if refused:
        return
    command.validate()  # the contract's shapes, finite, gains >= 0
    # the reference reordering: by name, joint and foot arrays alike
    joint = [dict(zip(joint_names, values[k], strict=True)) for k in ("effort", "position", "velocity", "kp", "kd")]
    for got, expected in zip((command.tau_ff, command.q_ref, command.v_ref, command.kp, command.kd), joint,
                             strict=True):
        assert got.tolist() == [expected[n] for n in contract.JOINT_NAMES]
    rows = dict(zip(foot_names, values["contact_forces_predicted"].reshape(4, 3).tolist(), strict=True))
    assert command.f_hat.tolist() == [rows[f] for f in contract.FOOT_FRAMES]
    kf = dict(zip(foot_names, values["kf"], strict=True))
    assert command.kf.tolist() == [kf[f] for f in contract.FOOT_FRAMES]
    _tally("servo command parsing", False)


# -- robot states --------------------------------------------------------------------------
def _state_msg(rng: np.random.Generator):
    q = np.r_[rng.normal(0, 0.05, 3), [0, 0, 0, 1.0], rng.normal(0, 0.3, 12)]
    v = rng.normal(0, 0.5, 18)
    forces = rng.normal(0, 5, 12)
    return convert.robot_state_msg(7, 0.014, q, v, rng.normal(0, 1, 12), forces.reshape(4, 3), [True] * 4,
                                   [0, 0, 0, 1.0], np.zeros(3), np.zeros(3), np.zeros(3), [0, 0, 0, 1.0])


@FUZZ
@given(seed=st.integers(0, 2**16), field=st.sampled_from(["q", "v", "tau_measured", "foot_forces"]),
       size_delta=st.sampled_from([0, 0, -1, 1, -7]), bad=st.one_of(st.none(), floats),
       quat_scale=st.one_of(st.just(1.0), st.floats(0.0, 3.0)), shuffle=st.booleans(),
       foot_names=st.sampled_from(["ok", "reversed", "empty"]))
def test_state_from_msg(seed, field, size_delta, bad, quat_scale, shuffle, foot_names):
    _try("robot state parsing")
    rng = np.random.default_rng(seed)
    msg = _state_msg(rng)
    reference = convert.state_from_msg(msg)
    values = np.array(getattr(msg, field), dtype=float)
    if bad is not None:
        values[int(rng.integers(values.size))] = bad
    values = values[:values.size + size_delta] if size_delta < 0 else np.r_[values, np.zeros(size_delta)]
    setattr(msg, field, convert.f64(values))
    q = np.array(msg.q, dtype=float)
    if q.size >= 7:
        q[3:7] *= quat_scale
        msg.q = convert.f64(q)
    perm = rng.permutation(contract.NUM_JOINTS) if shuffle else np.arange(contract.NUM_JOINTS)
    if shuffle and np.array(msg.q).size == contract.NQ and np.array(msg.v).size == contract.NV \
            and np.array(msg.tau_measured).size == contract.NUM_JOINTS:
        msg.joint_names = [contract.JOINT_NAMES[i] for i in perm]
        msg.q = convert.f64(np.r_[np.array(msg.q)[:7], np.array(msg.q)[7:][perm]])
        msg.v = convert.f64(np.r_[np.array(msg.v)[:6], np.array(msg.v)[6:][perm]])
        msg.tau_measured = convert.f64(np.array(msg.tau_measured)[perm])
    if foot_names != "ok":
        msg.foot_names = list(reversed(msg.foot_names)) if foot_names == "reversed" else []
    refused, s = _cases.attempt("robot state parsing", lambda: convert.state_from_msg(msg), MessageError)
    if refused:
        return
    assert s.q.shape == (contract.NQ,) and s.v.shape == (contract.NV,) and s.foot_forces.shape == (4, 3)
    assert all(np.all(np.isfinite(a)) for a in (s.q, s.v, s.tau_measured, s.foot_forces))
    assert math.isclose(float(np.linalg.norm(s.q[3:7])), 1.0, abs_tol=1e-12)
    if bad is None and size_delta == 0 and quat_scale == 1.0:  # only the joint order differs
        np.testing.assert_array_equal(s.q[7:], reference.q[7:])
        np.testing.assert_array_equal(s.v, reference.v)
        np.testing.assert_array_equal(s.tau_measured, reference.tau_measured)
    _tally("robot state parsing", False)


# -- height maps ---------------------------------------------------------------------------
@FUZZ
@given(nx=st.integers(0, 6), ny=st.integers(0, 6), extra=st.sampled_from([0, 0, 1, -1]),
       resolution=st.one_of(st.floats(0.001, 0.1), floats), hole=st.one_of(st.none(), floats))
def test_height_map_from_msg(nx, ny, extra, resolution, hole):
    _try("height map parsing")
    msg = HeightMapMsg(x0=0.0, y0=0.0, resolution=0.01, nx=nx, ny=ny)
    heights = np.zeros(max(nx * ny + extra, 0), dtype=np.float32)
    if hole is not None and heights.size:
        with np.errstate(over="ignore"):
            heights[heights.size // 2] = hole
    msg.heights = array.array("f", heights.tobytes())  # as off the wire: no per-element checks
    msg.resolution = resolution
    refused, hmap = _cases.attempt("height map parsing", lambda: convert.height_map_from_msg(msg), MessageError)
    if refused:
        return
    assert isinstance(hmap, HeightMap) and hmap.shape == (nx, ny)
    assert np.all(np.isfinite(hmap.heights)) and hmap.resolution > 0 and math.isfinite(hmap.resolution)
    _tally("height map parsing", False)


# -- walk plans ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def plan_and_controller(robot):
    hm = HeightMap(-0.4, -0.3, 0.01, np.zeros((140, 60)))
    plan = make_plan(hm, (0.0, 0.0, 0.0), (0.3, 0.0))
    return plan, WholeBodyController(robot, ControllerConfig())


MUTATIONS = ("none", "empty_steps", "reverse_steps", "nan_cog", "inf_duration", "wrong_feet", "bad_json",
             "short_coefficients", "no_cog", "negative_duration_segment")


def _mutate(msg, mutation: str, value: float) -> None:
    if mutation == "empty_steps":
        msg.steps = []
    elif mutation == "reverse_steps":
        msg.steps = list(reversed(msg.steps))
    elif mutation == "nan_cog":
        seg = msg.cog[len(msg.cog) // 2]
        c = np.array(seg.coefficients)
        c[0] = value
        seg.coefficients = convert.f64(c)
    elif mutation == "inf_duration":
        msg.duration = math.inf
    elif mutation == "wrong_feet":
        msg.foot_names = list(reversed(msg.foot_names))
    elif mutation == "bad_json":
        msg.params_json = "{not json"
    elif mutation == "short_coefficients":
        msg.cog[0].coefficients = convert.f64(np.array(msg.cog[0].coefficients)[:-1])
    elif mutation == "no_cog":
        msg.cog = []
    elif mutation == "negative_duration_segment":
        msg.cog[0].duration = -abs(value) if math.isfinite(value) else -1.0


@FUZZ
@given(mutation=st.sampled_from(MUTATIONS), value=floats, t=st.floats(-1.0, 30.0))
def test_plan_from_msg_and_the_controller_on_what_it_accepts(plan_and_controller, robot, mutation, value, t):
    _try("walk plan parsing")
    plan, _ = plan_and_controller
    msg = plan_to_msg(plan, 0.0, 1)
    _mutate(msg, mutation, value)
    refused, parsed = _cases.attempt("walk plan parsing", lambda: plan_from_msg(msg), MessageError)
    if refused:
        return
    accepted, start = parsed
    core = WholeBodyController(robot, ControllerConfig())
    core.set_plan(accepted, start)
    q = robot.q_nominal.copy()
    for tick_t in (t, t + 0.002, t - 0.5):  # time may go backwards
        out = core.step(tick_t, q, np.zeros(contract.NV), np.tile([0.0, 0.0, 6.7], (4, 1)))
        assert np.all(np.isfinite(out.tau)) and np.abs(out.tau).max() <= EFFORT_LIMIT, (mutation, out.safety_state)
    _tally("walk plan parsing", False)
