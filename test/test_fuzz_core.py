"""Property-based fuzzing of the core entry points, with cases generated valid or invalid on purpose.

Parameter classes: a mapping made valid (the defaults with a few keys set to another of the key's
names, the other boolean, or a number up to 10 % below its default, inside every range) must build a
config that holds those values; one made invalid (an unknown key, or one key the class reads set to a
value of the wrong type, NaN/inf or a negative number) must be refused with a ``ConfigError`` naming
the key. The planner: a start near the origin and a goal 0.2-0.5 m ahead on a map whose only hole is
far from the path must give a finite plan whose footholds rest on the ground and end at the goal; a
non-finite start or goal, a goal off the map, on a hole or at the start must be refused with a
``PlanningError``. The controller: any finite, physically plausible state (random joints within
±1 rad, random unit base orientation, random velocities and foot forces, time going backwards)
gives finite torques, each the law's unclamped torque or, beyond the URDF effort limit, exactly the
limit with its sign; a non-finite state is refused by the message handler first
(test_fuzz_messages.py) and, in the core itself, gets one damped tick in the safety state
``bad_state``. Each fuzz test ends with ``CaseTally.check``: every case handled, every valid one
accepted, every invalid one refused, and at least MIN_CASES of each kind generated.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ldog_common.terrain import course_names
from ldog_control.control_law import VARIANT_NAMES, ControllerConfig
from ldog_control.controller import WholeBodyController
from ldog_control.inverse_dynamics import FORCE_DISTRIBUTIONS, ID_METHODS
from ldog_planner.cog_planner import PAIR_MODES
from ldog_planner.plan import PlannerParams, make_plan
from ldog_sim.sim_config import CONTACT_MODELS, MODES, SimConfig
from ldog_tools.faults.fault_report import CaseTally, record_row
from msg_defs import contract, resources
from msg_defs.errors import ConfigError, LdogError, PlanningError
from msg_defs.height_map import HeightMap
from msg_defs.servo_command import SERVO_SETTINGS

pytestmark = pytest.mark.reliability
EFFORT_LIMIT = 3.0
"""URDF effort limit of every joint (N m)."""
EXAMPLES = 40
MIN_CASES = EXAMPLES // 5
"""Valid and invalid cases each test must have generated (and seen accepted, refused) at least."""
VALIDITY = st.sampled_from((True, False))
"""Drawn first: whether the case is made valid or invalid."""
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True)
_tally = CaseTally("project error")


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    _tally.report()


def _fuzzed(name: str, cases, *args, min_valid: int = MIN_CASES, min_invalid: int = MIN_CASES) -> None:
    """Run the hypothesis function ``cases`` (which tallies under ``name``), then check the counts."""
    _tally.reset(name)
    cases(*args)
    print(name, _tally.check(name, min_valid, min_invalid))


def clamped_joints(out, v: np.ndarray, config: ControllerConfig) -> tuple[int, int]:
    """Check one tick's torque against its unclamped value and the URDF limit.

    The unclamped value is the law's sum of terms or, in a safety state, the damping −kd q̇. A joint
    beyond ±effort_limit_scale × EFFORT_LIMIT must come out exactly at the limit with its sign, one
    within it unchanged. Returns (joints clamped, joints unchanged).
    """
    limit = config.effort_limit_scale * EFFORT_LIMIT
    if out.terms is None:
        raw = -config.damping_kd * v[contract.NV - contract.NUM_JOINTS:]
    else:
        t = out.terms
        raw = t.tau_feedforward + t.tau_p + t.tau_d + t.tau_force
    beyond = np.abs(raw) > limit
    np.testing.assert_array_equal(out.tau[beyond], np.sign(raw[beyond]) * limit)
    np.testing.assert_allclose(out.tau[~beyond], raw[~beyond], rtol=0.0, atol=1e-12)
    return int(beyond.sum()), int((~beyond).sum())


# -- parameter classes ---------------------------------------------------------------------
CHOICES: dict[str, tuple[str, ...]] = {
    "variant": VARIANT_NAMES, "servo": SERVO_SETTINGS, "id_method": ID_METHODS,
    "force_distribution": FORCE_DISTRIBUTIONS, "course": tuple(course_names()), "mode": MODES,
    "contact_model": CONTACT_MODELS, "pair_mode": PAIR_MODES}
"""String keys and the names each accepts."""
SIGNED_KEYS = frozenset({"start_x", "start_y", "start_yaw", "obstacle_x", "obstacle_y"})
"""Numeric keys that may be negative (positions and a yaw); every other numeric key is >= 0."""
FIXED_KEYS = frozenset({"control_period", "physics_period", "servo_period", "tf_period", "urdf"})
"""SimConfig keys valid cases leave at their defaults: the periods must stay whole multiples of one
another, and ``urdf`` names a file."""
UNKNOWN_KEYS = ("kp", "course_name", "Variant", "gain")
WRONG_TYPES = (None, [1.0], {"value": 1.0})
NON_FINITE = (math.nan, math.inf, -math.inf)


def _valid_value(key: str, default):
    """Values of ``key`` inside every range: its names, either boolean, or 0-10 % below its default."""
    if key in CHOICES:
        return st.sampled_from(CHOICES[key])
    if isinstance(default, bool):
        return st.booleans()
    if key in FIXED_KEYS or isinstance(default, str):
        return st.just(default)
    if isinstance(default, int):
        return st.integers(math.ceil(0.9 * default), default)
    below = st.floats(min(0.9 * default, default), max(0.9 * default, default))
    return st.one_of(below, st.just(int(default))) if default.is_integer() else below


def _invalid_value(key: str, default):
    """Values of ``key`` its class must refuse."""
    if key in CHOICES:
        return st.sampled_from(["moon", "", f"{CHOICES[key][0]} ", 1.0, *WRONG_TYPES])
    if isinstance(default, bool):
        return st.sampled_from([1, 0.0, "true", *WRONG_TYPES])
    if isinstance(default, str):
        return st.sampled_from([1.0, True, *WRONG_TYPES])
    bad = st.sampled_from([*NON_FINITE, "1.0", True, False, *WRONG_TYPES])
    if key in SIGNED_KEYS:
        return bad
    negative = st.integers(-10**6, -1) if isinstance(default, int) else st.floats(-1e6, -1e-3)
    return st.one_of(bad, negative)


def _params_case(data, defaults: dict, read_keys) -> tuple[bool, dict, str | None]:
    """(valid, params, the key made invalid or None): the defaults with 1-3 keys set to valid values,
    then, for an invalid case, one key of ``read_keys(params)`` set to an invalid value or an unknown key."""
    valid = data.draw(VALIDITY)
    params = dict(defaults)
    for key in data.draw(st.lists(st.sampled_from(sorted(params)), min_size=1, max_size=3, unique=True)):
        params[key] = data.draw(_valid_value(key, defaults[key]))
    if valid:
        return True, params, None
    if data.draw(st.integers(0, 4)) == 0:
        key = data.draw(st.sampled_from(UNKNOWN_KEYS))
        params[key] = 1.0
        return False, params, key
    key = data.draw(st.sampled_from(sorted(read_keys(params))))
    params[key] = data.draw(_invalid_value(key, defaults[key]))
    return False, params, key


def _from_params_case(cls, valid: bool, params: dict, named: str | None, value_of) -> None:
    """One case: a valid mapping builds a ``cls`` holding every value given (``value_of(config, key)``, None
    for a key the config does not read); an invalid one is refused with a ConfigError naming ``named``."""
    name = f"{cls.__name__}.from_params"
    got = _tally.run(name, valid, lambda: cls.from_params(params), ConfigError)
    if not valid:
        assert named in str(got), (named, str(got))
        return
    assert isinstance(got, cls)
    for key, value in params.items():
        held = value_of(got, key)
        assert held is None or held == value, (key, value, held)
    _tally.handled(name)


def _controller_value(config: ControllerConfig, key: str):
    """The value ``config`` holds for a from_params key: plain keys and the active setting's block."""
    inactive = [s for s in SERVO_SETTINGS if s != config.servo]
    if any(key.startswith(f"{s}_") for s in inactive):
        return None  # the other setting's block is checked, not held
    bare = key.removeprefix(f"{config.servo}_")
    for prefix, values in (("kp_", config.kp_hg), ("kd_", config.kd_hg)):
        if bare.startswith(prefix):
            return values[contract.JOINTS_PER_LEG.index(bare.removeprefix(prefix))]
    return config.variant.name if bare == "variant" else getattr(config, bare)


def _controller_read_keys(params: dict) -> list[str]:
    """The keys ControllerConfig.from_params checks: all, the inactive servo setting's block included."""
    return list(params)


@FUZZ
@given(data=st.data())
def _controller_config_cases(data):
    from ldog_control.node_keys import controller_section

    defaults = controller_section(resources.node_parameters("controller", "ldog_controller"))
    valid, params, key = _params_case(data, defaults, _controller_read_keys)
    block = next((s for s in SERVO_SETTINGS if key and key.startswith(f"{s}_")), None)
    named = key.removeprefix(f"{block}_") if block else key  # a block key: its bare name
    _from_params_case(ControllerConfig, valid, params, named, _controller_value)


def test_controller_config_from_params():
    _fuzzed("ControllerConfig.from_params", _controller_config_cases)


@FUZZ
@given(data=st.data())
def _sim_config_cases(data):
    from ldog_sim.safe_stop import KEYS

    defaults = {k: v for k, v in resources.node_parameters("sim", "ldog_sim").items() if k not in KEYS}
    valid, params, key = _params_case(data, defaults, list)
    _from_params_case(SimConfig, valid, params, key, getattr)


def test_sim_config_from_params():
    _fuzzed("SimConfig.from_params", _sim_config_cases)


@FUZZ
@given(data=st.data())
def _planner_params_cases(data):
    valid, params, key = _params_case(data, PlannerParams().to_dict(), list)
    _from_params_case(PlannerParams, valid, params, key, lambda config, k: config.to_dict()[k])


def test_planner_params_from_params():
    _fuzzed("PlannerParams.from_params", _planner_params_cases)


# -- the planner ---------------------------------------------------------------------------
MAP_ORIGIN, MAP_RESOLUTION, MAP_CELLS = (-0.4, -0.3), 0.01, (140, 60)
FAR_CELL = (135, 2)
"""(x 0.95, y -0.28) m: a cell no walk from near the origin to a goal 0.2-0.5 m ahead comes near."""
HALF_STEP = 0.5 * PlannerParams().footholds.step_length
PLAN_INVALID = ("goal not finite", "start not finite", "goal off the map", "goal on a hole", "goal at the start")


@st.composite
def _plan_case(draw) -> tuple[bool, str, tuple, tuple, np.ndarray]:
    """(valid, kind, start pose, goal, heights)."""
    valid = draw(VALIDITY)
    heights = np.zeros(MAP_CELLS)
    start = (draw(st.floats(-0.02, 0.02)), draw(st.floats(-0.02, 0.02)), draw(st.floats(-0.3, 0.3)))
    goal = (draw(st.floats(0.2, 0.5)), draw(st.floats(-0.05, 0.05)))
    hole = draw(st.sampled_from([None, math.nan, math.inf, 0.5]))
    if hole is not None:
        heights[FAR_CELL] = hole
    if valid:
        return True, "valid", start, goal, heights
    kind = draw(st.sampled_from(PLAN_INVALID))
    bad = st.sampled_from(NON_FINITE)
    if kind == "goal not finite":
        goal = (draw(bad), goal[1]) if draw(st.booleans()) else (goal[0], draw(bad))
    elif kind == "start not finite":
        index = draw(st.integers(0, 2))
        start = tuple(draw(bad) if i == index else c for i, c in enumerate(start))
    elif kind == "goal off the map":  # the map spans x -0.4..0.99, y -0.3..0.29 m
        side = draw(st.integers(0, 3))
        off = (draw(st.floats(1.0, 1e3)), draw(st.floats(0.3, 1e3)), draw(st.floats(-1e3, -0.31)),
               draw(st.floats(-1e3, -0.41)))[side]
        goal = (off, goal[1]) if side in (0, 3) else (goal[0], off)
    elif kind == "goal on a hole":
        cell = (round((goal[0] - MAP_ORIGIN[0]) / MAP_RESOLUTION), round((goal[1] - MAP_ORIGIN[1]) / MAP_RESOLUTION))
        heights[cell] = draw(bad)
    else:
        goal = (start[0] + draw(st.floats(0.0, 0.9 * HALF_STEP)), start[1])
    return False, kind, start, goal, heights


@FUZZ
@given(case=_plan_case())
def _make_plan_cases(robot, case):
    valid, _kind, start, goal, heights = case
    name = "planner make_plan"
    hmap = HeightMap(*MAP_ORIGIN, MAP_RESOLUTION, heights)
    plan = _tally.run(name, valid, lambda: make_plan(hmap, start, goal), PlanningError)
    if not valid:
        return
    assert np.all(np.isfinite(plan.cog.coefficients)) and np.isfinite(plan.duration)
    for step in plan.steps:
        assert step.t_touchdown >= step.t_liftoff
    # the map is flat where the robot walks: every foothold is a foot sphere's centre resting on it
    np.testing.assert_allclose([step.target[2] for step in plan.steps], robot.foot_radius, atol=1e-9)
    last = {step.leg: step.target for step in plan.steps}
    final = np.mean([last.get(leg, plan.initial_footholds[i]) for i, leg in enumerate(contract.LEGS)], axis=0)
    assert np.linalg.norm(final[:2] - goal) <= contract.GOAL_TOLERANCE, (final, goal)
    _tally.handled(name)


def test_make_plan(robot):
    _fuzzed("planner make_plan", _make_plan_cases, robot)


# -- the controller ------------------------------------------------------------------------
def _random_state(rng: np.random.Generator, robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = robot.q_nominal.copy()
    q[:3] += rng.normal(0, 0.02, 3)
    axis = rng.normal(size=3)
    angle = rng.uniform(0, 0.6)
    q[3:6] = np.sin(angle / 2) * axis / np.linalg.norm(axis)
    q[6] = np.cos(angle / 2)
    q[7:] += rng.uniform(-1.0, 1.0, contract.NUM_JOINTS)
    v = rng.normal(0, 2.0, contract.NV)
    forces = rng.normal([0, 0, 6.7], 5.0, (4, 3))
    return q, v, forces


_clamp_counts = {"clamped": 0, "unchanged": 0}


@FUZZ
@given(seed=st.integers(0, 2**16), times=st.lists(st.floats(-5.0, 60.0), min_size=1, max_size=4),
       variant=st.sampled_from(["LG-F/ID", "HG-PD", "MG-ID", "LG-F"]), stand_first=st.booleans())
def _controller_step_cases(robot, seed, times, variant, stand_first):
    """``stand_first``: one tick at the nominal stand first, which becomes the hold target the law then
    tracks from the random states (joint errors up to 1 rad); else the first random state is the target
    (often untrackable: the safety state's damping)."""
    name = "controller step (finite states, time backwards)"
    rng = np.random.default_rng(seed)
    config = ControllerConfig.from_params({"variant": variant})
    core = WholeBodyController(robot, config)
    states = [_random_state(rng, robot) for _ in times]

    def ticks():
        if stand_first:
            core.step(min(times) - 0.01, robot.q_nominal.copy(), np.zeros(contract.NV), np.tile([0, 0, 6.7], (4, 1)))
        return [core.step(t, *state) for t, state in zip(times, states, strict=True)]

    outs = _tally.run(name, True, ticks, LdogError)
    for t, (_, v, _), out in zip(times, states, outs, strict=True):
        assert np.all(np.isfinite(out.tau)), (variant, t, out.safety_state)
        clamped, unchanged = clamped_joints(out, v, config)
        _clamp_counts["clamped"] += clamped
        _clamp_counts["unchanged"] += unchanged
    _tally.handled(name)


def test_controller_step_on_plausible_states(robot):
    for key in _clamp_counts:
        _clamp_counts[key] = 0
    _fuzzed("controller step (finite states, time backwards)", _controller_step_cases, robot, min_invalid=0)
    # tracking joint errors up to 1 rad at the class default K_P (8 N m/rad for HG, 1/2 and 1/6 of it for
    # MG and LG) needs more than the limit on some joints and less on others: both branches were taken
    print(_clamp_counts)
    assert _clamp_counts["clamped"] > 0 and _clamp_counts["unchanged"] > 0, _clamp_counts


BAD_TICK_JOINT_RATES = np.linspace(-100.0, 100.0, contract.NUM_JOINTS)
"""rad/s on the non-finite tick: at the damping's kd, the six fastest joints need more than the limit."""


@pytest.mark.parametrize("field", ["q", "v", "forces"])
def test_controller_step_on_non_finite_states_is_a_safe_fallback(robot, field):
    q, v, forces = robot.q_nominal.copy(), np.zeros(contract.NV), np.tile([0.0, 0.0, 6.7], (4, 1))
    config = ControllerConfig()
    core = WholeBodyController(robot, config)
    core.step(0.0, q, v, forces)  # a good tick first, as in a run
    v[6:] = BAD_TICK_JOINT_RATES
    {"q": q[7:], "v": v, "forces": forces}[field][..., 0] = np.nan
    out = core.step(0.002, q, v, forces)
    assert out.safety_state == "bad_state" and out.terms is None
    # damping of the finite joint rates (the NaN is a base rate, a joint angle or a force), clamped
    clamped, unchanged = clamped_joints(out, v, config)
    expected = int(np.count_nonzero(config.damping_kd * np.abs(BAD_TICK_JOINT_RATES) > EFFORT_LIMIT))
    assert (clamped, unchanged) == (expected, contract.NUM_JOINTS - expected) and 0 < expected < contract.NUM_JOINTS
    record_row("fuzz: controller step (NaN state, core)", 1, 1, note=f"NaN {field}: damped tick, bad_state")
    good = core.step(0.004, robot.q_nominal.copy(), np.zeros(contract.NV), np.tile([0.0, 0.0, 6.7], (4, 1)))
    assert good.safety_state == "ok"  # not latched: the next good state is tracked again
