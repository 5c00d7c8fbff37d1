"""Property-based fuzzing of every message handler, with messages generated valid or invalid on purpose.

Each case is drawn valid (every array of the contract's size and finite, gains >= 0, names a
permutation of the contract's, a base quaternion within the norm tolerance) or with exactly one
defect of a known kind. A valid message must convert, and to the independent reference: values put
back in contract order by name, a quaternion renormalised, a height grid as sent. An invalid one must
be refused with ``MessageError`` (the project's type, caught by the nodes) whose message names what
is wrong. An accepted plan driven through the controller gives finite torques, each the law's or
clamped exactly at the effort limit. Each test ends with ``CaseTally.check``: every case handled,
every valid one accepted, every invalid one refused, and at least MIN_CASES of each kind generated.
"""

from __future__ import annotations

import array
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ldog_msgs.msg import HeightMap as HeightMapMsg
from test_fuzz_core import NON_FINITE, VALIDITY, clamped_joints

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
MIN_CASES = EXAMPLES // 5
"""Valid and invalid cases each test must have generated (and seen accepted, refused) at least."""
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True)
"""Modest, reproducible example counts (derandomized: the same cases every run)."""
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
non_finite = st.sampled_from(NON_FINITE)
BAD_NAMES = ("tail", "", "lf_knee ")
_cases = CaseTally("MessageError")


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    _cases.report()


def _fuzzed(name: str, cases, *args) -> None:
    """Run the hypothesis function ``cases`` (which tallies under ``name``), then check the counts."""
    _cases.reset(name)
    cases(*args)
    print(name, _cases.check(name, MIN_CASES, MIN_CASES))


def _refused_naming(name: str, call, words: str) -> None:
    """An invalid case: refused with a MessageError whose text contains ``words``."""
    exc = _cases.run(name, False, call, MessageError)
    assert words in str(exc), (words, str(exc))


def _bad_names(draw, names: list[str]) -> list[str]:
    """``names`` with one unknown, repeated or missing."""
    names = list(names)
    i = draw(st.integers(0, len(names) - 1))
    kind = draw(st.sampled_from(["unknown", "repeated", "missing"]))
    if kind == "unknown":
        names[i] = draw(st.sampled_from(BAD_NAMES))
    elif kind == "repeated":
        names[i] = names[(i + 1) % len(names)]
    else:
        del names[i]
    return names


def _resized(draw, values: np.ndarray) -> np.ndarray:
    """``values`` one longer, one shorter or emptied."""
    change = draw(st.sampled_from(["longer", "shorter", "empty"]))
    return np.r_[values, 0.0] if change == "longer" else values[:-1] if change == "shorter" else values[:0]


# -- torque commands -----------------------------------------------------------------------
TORQUE_DEFECTS = ("size", "non-finite", "joint names", "servo gains")


@st.composite
def _torque_case(draw):
    """(valid, defect, message, effort, joint names)."""
    valid = draw(VALIDITY)
    effort = np.array(draw(st.lists(finite, min_size=12, max_size=12)))
    names = list(draw(st.permutations(contract.JOINT_NAMES)))
    defect = "valid" if valid else draw(st.sampled_from(TORQUE_DEFECTS))
    msg = convert.torque_command(0, 0.0, np.zeros(contract.NUM_JOINTS))
    if defect == "size":
        effort = _resized(draw, effort)
    elif defect == "non-finite":
        effort[draw(st.integers(0, 11))] = draw(non_finite)
    elif defect == "joint names":
        names = _bad_names(draw, names)
    elif defect == "servo gains":  # a well-formed servo command with one K_P > 0: not a pure torque
        kp = np.zeros(contract.NUM_JOINTS)
        kp[draw(st.integers(0, 11))] = draw(st.floats(1e-3, 100.0))
        for field in convert.SERVO_JOINT_FIELDS:
            setattr(msg, field, convert.f64(kp if field == "kp" else np.zeros(contract.NUM_JOINTS)))
        msg.foot_names = list(contract.FOOT_FRAMES)
        msg.contact_forces_predicted = convert.f64(np.zeros(12))
        msg.kf = convert.f64(np.zeros(4))
    msg.effort = convert.f64(effort)
    msg.joint_names = names
    return valid, defect, msg, effort, names


TORQUE_WORDS = {"size": "effort has", "non-finite": "effort holds NaN/inf", "joint names": "joint names",
                "servo gains": "not a pure torque command"}


@FUZZ
@given(case=_torque_case())
def _torque_cases(case):
    valid, defect, msg, effort, names = case
    name = "torque command parsing"
    if not valid:
        _refused_naming(name, lambda: convert.torques_from_msg(msg), TORQUE_WORDS[defect])
        return
    tau = _cases.run(name, True, lambda: convert.torques_from_msg(msg), MessageError)
    expected = dict(zip(names, effort.tolist(), strict=True))  # name -> value: the reference reordering
    assert tau.tolist() == [expected[n] for n in contract.JOINT_NAMES]
    _cases.handled(name)


def test_torque_command_parsing():
    _fuzzed("torque command parsing", _torque_cases)


# -- servo commands ------------------------------------------------------------------------
SERVO_ARRAYS = {"effort": 12, "position": 12, "velocity": 12, "kp": 12, "kd": 12, "contact_forces_predicted": 12,
                "kf": 4}
GAINS = ("kp", "kd", "kf")
SERVO_DEFECTS = ("size", "non-finite", "negative gain", "joint names", "foot names")


@st.composite
def _servo_case(draw):
    """(valid, defect, field, message, values, joint names, foot names)."""
    valid = draw(VALIDITY)
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    values = {k: rng.normal(0, 1, n) for k, n in SERVO_ARRAYS.items()}
    for gain in GAINS:
        values[gain] = np.abs(values[gain])
    joint_names = list(draw(st.permutations(contract.JOINT_NAMES)))
    foot_names = list(draw(st.permutations(contract.FOOT_FRAMES)))
    defect = "valid" if valid else draw(st.sampled_from(SERVO_DEFECTS))
    field = draw(st.sampled_from(GAINS if defect == "negative gain" else sorted(SERVO_ARRAYS)))
    sent = dict(values)
    if defect == "size":
        sent[field] = _resized(draw, values[field])
    elif defect == "non-finite":
        sent[field] = values[field].copy()
        sent[field][draw(st.integers(0, values[field].size - 1))] = draw(non_finite)
    elif defect == "negative gain":
        sent[field] = values[field].copy()
        sent[field][draw(st.integers(0, values[field].size - 1))] = -draw(st.floats(1e-9, 100.0))
    elif defect == "joint names":
        joint_names = _bad_names(draw, joint_names)
    elif defect == "foot names":
        foot_names = _bad_names(draw, foot_names)
    msg = convert.torque_command(0, 0.0, np.zeros(contract.NUM_JOINTS))
    for name in SERVO_ARRAYS:
        setattr(msg, name, convert.f64(sent[name]))
    msg.joint_names, msg.foot_names = joint_names, foot_names
    return valid, defect, field, msg, values, joint_names, foot_names


@FUZZ
@given(case=_servo_case())
def _servo_cases(case):
    valid, defect, field, msg, values, joint_names, foot_names = case
    name = "servo command parsing"
    if not valid:
        words = {"size": f"{field} has", "non-finite": f"{field} holds NaN/inf",
                 "negative gain": f"{field} must be >= 0", "joint names": "joint names",
                 "foot names": "foot names"}[defect]
        _refused_naming(name, lambda: convert.servo_command_from_msg(msg), words)
        return
    command = _cases.run(name, True, lambda: convert.servo_command_from_msg(msg), MessageError)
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
    _cases.handled(name)


def test_servo_command_parsing():
    _fuzzed("servo command parsing", _servo_cases)


# -- robot states --------------------------------------------------------------------------
STATE_ARRAYS = ("q", "v", "tau_measured", "foot_forces")
STATE_DEFECTS = ("size", "non-finite", "quaternion norm", "foot names", "joint names")
QUAT_TOLERANCE = convert.QUAT_NORM_TOLERANCE


@st.composite
def _state_case(draw):
    """(valid, defect, field, message, reference arrays in contract order)."""
    valid = draw(VALIDITY)
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    quat = rng.normal(size=4)
    ref = {"q": np.r_[rng.normal(0, 0.05, 3), quat / np.linalg.norm(quat), rng.normal(0, 0.3, 12)],
           "v": rng.normal(0, 0.5, 18), "tau_measured": rng.normal(0, 1, 12), "foot_forces": rng.normal(0, 5, 12)}
    defect = "valid" if valid else draw(st.sampled_from(STATE_DEFECTS))
    field = draw(st.sampled_from(STATE_ARRAYS))
    scale = draw(st.floats(1.0 - 0.9 * QUAT_TOLERANCE, 1.0 + 0.9 * QUAT_TOLERANCE))  # accepted, renormalised
    if defect == "quaternion norm":
        scale = draw(st.one_of(st.floats(0.0, 1.0 - 1.1 * QUAT_TOLERANCE), st.floats(1.0 + 1.1 * QUAT_TOLERANCE, 3.0)))
    perm = rng.permutation(contract.NUM_JOINTS) if draw(st.booleans()) else np.arange(contract.NUM_JOINTS)
    sent = {"q": np.r_[ref["q"][:3], scale * ref["q"][3:7], ref["q"][7:][perm]],
            "v": np.r_[ref["v"][:6], ref["v"][6:][perm]], "tau_measured": ref["tau_measured"][perm],
            "foot_forces": ref["foot_forces"]}
    joint_names = [contract.JOINT_NAMES[i] for i in perm]
    foot_names = list(contract.FOOT_FRAMES)
    if defect == "size":
        sent[field] = _resized(draw, sent[field])
    elif defect == "non-finite":
        sent[field] = sent[field].copy()
        sent[field][draw(st.integers(0, sent[field].size - 1))] = draw(non_finite)
    elif defect == "foot names":  # the state's feet are read in contract order only
        foot_names = draw(st.sampled_from([list(reversed(foot_names)), [], foot_names[:3], [*foot_names[:3], "tail"]]))
    elif defect == "joint names":
        joint_names = _bad_names(draw, joint_names)
    msg = convert.robot_state_msg(7, 0.014, ref["q"], ref["v"], ref["tau_measured"], ref["foot_forces"].reshape(4, 3),
                                  [True, False, True, True], [0, 0, 0, 1.0], np.zeros(3), np.zeros(3), np.zeros(3),
                                  [0, 0, 0, 1.0])
    for name in STATE_ARRAYS:
        setattr(msg, name, convert.f64(sent[name]))
    msg.joint_names, msg.foot_names = joint_names, foot_names
    return valid, defect, field, msg, ref


@FUZZ
@given(case=_state_case())
def _state_cases(case):
    valid, defect, field, msg, ref = case
    name = "robot state parsing"
    if not valid:
        words = {"size": f"{field} has", "non-finite": f"{field} holds NaN/inf", "quaternion norm": "quaternion",
                 "foot names": "foot_names", "joint names": "joint names"}[defect]
        _refused_naming(name, lambda: convert.state_from_msg(msg), words)
        return
    s = _cases.run(name, True, lambda: convert.state_from_msg(msg), MessageError)
    np.testing.assert_array_equal(s.q[:3], ref["q"][:3])
    np.testing.assert_allclose(s.q[3:7], ref["q"][3:7], rtol=0.0, atol=1e-15)  # the unit quaternion sent, scaled
    np.testing.assert_array_equal(s.q[7:], ref["q"][7:])  # back in contract order by name
    np.testing.assert_array_equal(s.v, ref["v"])
    np.testing.assert_array_equal(s.tau_measured, ref["tau_measured"])
    np.testing.assert_array_equal(s.foot_forces, ref["foot_forces"].reshape(4, 3))
    assert s.contact.tolist() == [True, False, True, True] and (s.tick, s.t) == (7, 0.014)
    _cases.handled(name)


def test_state_from_msg():
    _fuzzed("robot state parsing", _state_cases)


# -- height maps ---------------------------------------------------------------------------
HEIGHT_MAP_DEFECTS = ("size", "hole", "resolution", "origin", "too small")
HEIGHT_MAP_WORDS = {"size": "heights, expected", "hole": "NaN/inf", "resolution": "resolution", "origin": "origin",
                    "too small": "at least 2x2"}


@st.composite
def _height_map_case(draw):
    """(valid, defect, message, heights (float32 as sent), nx, ny)."""
    valid = draw(VALIDITY)
    defect = "valid" if valid else draw(st.sampled_from(HEIGHT_MAP_DEFECTS))
    nx, ny = draw(st.integers(2, 6)), draw(st.integers(2, 6))
    if defect == "too small":
        nx, ny = draw(st.sampled_from([(draw(st.integers(0, 1)), ny), (nx, draw(st.integers(0, 1)))]))
    heights = np.array(draw(st.lists(st.floats(-1.0, 1.0, width=32), min_size=nx * ny, max_size=nx * ny)),
                       dtype=np.float32)
    resolution, x0, y0 = draw(st.floats(0.001, 0.1)), draw(st.floats(-10.0, 10.0)), draw(st.floats(-10.0, 10.0))
    if defect == "size":
        heights = np.r_[heights, np.float32(0.0)] if draw(st.booleans()) else heights[:-1]
    elif defect == "hole":
        heights[draw(st.integers(0, heights.size - 1))] = draw(non_finite)
    elif defect == "resolution":
        resolution = draw(st.sampled_from([0.0, -0.01, *NON_FINITE]))
    elif defect == "origin":
        x0, y0 = (draw(non_finite), y0) if draw(st.booleans()) else (x0, draw(non_finite))
    msg = HeightMapMsg(x0=x0, y0=y0, resolution=resolution, nx=nx, ny=ny)
    msg.heights = array.array("f", heights.tobytes())  # as off the wire: no per-element checks
    return valid, defect, msg, heights, nx, ny


@FUZZ
@given(case=_height_map_case())
def _height_map_cases(case):
    valid, defect, msg, heights, nx, ny = case
    name = "height map parsing"
    if not valid:
        _refused_naming(name, lambda: convert.height_map_from_msg(msg), HEIGHT_MAP_WORDS[defect])
        return
    hmap = _cases.run(name, True, lambda: convert.height_map_from_msg(msg), MessageError)
    assert isinstance(hmap, HeightMap) and hmap.shape == (nx, ny)
    np.testing.assert_array_equal(hmap.heights, heights.astype(float).reshape(nx, ny))  # row i is x0 + i res
    assert (hmap.x0, hmap.y0, hmap.resolution) == (msg.x0, msg.y0, msg.resolution)
    _cases.handled(name)


def test_height_map_from_msg():
    _fuzzed("height map parsing", _height_map_cases)


# -- walk plans ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def plan():
    hm = HeightMap(-0.4, -0.3, 0.01, np.zeros((140, 60)))
    return make_plan(hm, (0.0, 0.0, 0.0), (0.3, 0.0))


VALID_MUTATIONS = ("none", "empty_steps", "finite_cog_coefficient")
"""A plan without steps stands on its COG spline; any finite COG coefficient is a well-formed spline."""
INVALID_MUTATIONS = ("reverse_steps", "non_finite_cog_coefficient", "inf_duration", "wrong_feet", "bad_json",
                     "short_coefficients", "no_cog", "negative_duration_segment")


def _mutate(msg, mutation: str, value: float) -> None:
    if mutation == "empty_steps":
        msg.steps = []
    elif mutation == "reverse_steps":
        msg.steps = list(reversed(msg.steps))
    elif mutation in ("finite_cog_coefficient", "non_finite_cog_coefficient"):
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
        msg.cog[0].duration = -abs(value) if math.isfinite(value) and value else -1.0


@st.composite
def _plan_case(draw):
    """(valid, mutation, value)."""
    valid = draw(VALIDITY)
    mutation = draw(st.sampled_from(VALID_MUTATIONS if valid else INVALID_MUTATIONS))
    return valid, mutation, draw(non_finite if mutation == "non_finite_cog_coefficient" else finite)


@FUZZ
@given(case=_plan_case(), t=st.floats(-1.0, 30.0))
def _plan_cases(plan, robot, case, t):
    valid, mutation, value = case
    name = "walk plan parsing"
    msg = plan_to_msg(plan, 0.0, 1)
    _mutate(msg, mutation, value)
    if not valid:
        _refused_naming(name, lambda: plan_from_msg(msg), "walk plan 1 ")
        return
    accepted, start = _cases.run(name, True, lambda: plan_from_msg(msg), MessageError)
    assert len(accepted.steps) == (0 if mutation == "empty_steps" else len(plan.steps)) and start == 0.0
    config = ControllerConfig()
    core = WholeBodyController(robot, config)
    core.set_plan(accepted, start)
    q, v = robot.q_nominal.copy(), np.zeros(contract.NV)
    for tick_t in (t, t + 0.002, t - 0.5):  # time may go backwards
        out = core.step(tick_t, q, v, np.tile([0.0, 0.0, 6.7], (4, 1)))
        assert np.all(np.isfinite(out.tau)), (mutation, out.safety_state)
        clamped_joints(out, v, config)
    _cases.handled(name)


def test_plan_from_msg_and_the_controller_on_what_it_accepts(plan, robot):
    _fuzzed("walk plan parsing", _plan_cases, plan, robot)
