"""Property-based fuzzing of the core entry points.

Parameter classes: any mapping of known keys to values of any type gives a valid config or a
``ConfigError`` (never a TypeError or a crash deep inside). The planner: any start, goal and
height map gives a plan with finite splines or an ``LdogError``. The controller: any finite,
physically plausible state (random joints within ±1 rad, random unit base orientation, random
velocities and foot forces, time going backwards) gives finite torques within the effort
limit; a non-finite state is refused by the message handler first (test_fuzz_messages.py) and,
in the core itself, gets one damped tick in the safety state ``bad_state``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ldog_control.control_law import ControllerConfig
from ldog_control.controller import WholeBodyController
from ldog_planner.plan import PlannerParams, make_plan
from ldog_sim.sim_config import SimConfig
from ldog_tools.faults.fault_report import CaseTally, record_row
from msg_defs import contract, resources
from msg_defs.errors import ConfigError, LdogError
from msg_defs.height_map import HeightMap

pytestmark = pytest.mark.reliability
EFFORT_LIMIT = 3.0
FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture],
                derandomize=True)
anything = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                     st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                     st.lists(st.integers(), max_size=3))
_tally = CaseTally("project error")
_try, _done = _tally.tried, _tally.handled


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    _tally.report()


def _from_params_case(cls, params: dict) -> None:
    """One fuzzed mapping: ``cls.from_params`` refuses it with a ConfigError or builds a ``cls``."""
    name = f"{cls.__name__}.from_params"
    _try(name)  # after the draws: hypothesis may abort a case while drawing
    refused, config = _tally.attempt(name, lambda: cls.from_params(params), ConfigError)
    if not refused:
        assert isinstance(config, cls)
        _done(name, False)


def _defaults(file: str, node: str) -> dict:
    return resources.node_parameters(file, node)


def _fuzz_params(defaults: dict, data) -> dict:
    """The defaults with a few keys replaced by values of any type (or an unknown key added)."""
    params = dict(defaults)
    typed = data.draw(st.booleans())  # half the cases keep each value's type (and are often valid)
    for key in data.draw(st.lists(st.sampled_from(sorted(params)), min_size=1, max_size=3, unique=True)):
        default = params[key]
        plausible = st.floats(0.0, 2.0 * abs(default) + 1e-3) if isinstance(default, float) else st.just(default)
        params[key] = data.draw(plausible if typed else anything)
    if not typed and data.draw(st.booleans()):
        params[data.draw(st.sampled_from(["kp", "course_name", "Variant", "gain"]))] = 1.0
    return params


@FUZZ
@given(data=st.data())
def test_controller_config_from_params(data):
    from ldog_control.node_keys import controller_section

    params = _fuzz_params(controller_section(_defaults("controller", "ldog_controller")), data)
    _from_params_case(ControllerConfig, params)


@FUZZ
@given(data=st.data())
def test_sim_config_from_params(data):
    from ldog_sim.safe_stop import KEYS

    defaults = {k: v for k, v in _defaults("sim", "ldog_sim").items() if k not in KEYS}
    params = _fuzz_params(defaults, data)
    _from_params_case(SimConfig, params)


@FUZZ
@given(data=st.data())
def test_planner_params_from_params(data):
    params = _fuzz_params(PlannerParams().to_dict(), data)
    _from_params_case(PlannerParams, params)


coordinate = st.one_of(st.floats(0.0, 0.4), st.sampled_from([np.nan, np.inf, -np.inf, 100.0]))


@settings(max_examples=20, deadline=None, derandomize=True)
@given(goal=st.one_of(st.tuples(st.floats(0.2, 0.5), st.floats(-0.05, 0.05)), st.tuples(coordinate, coordinate)),
       start=st.one_of(st.just((0.0, 0.0, 0.0)), st.tuples(coordinate, coordinate, st.floats(-0.3, 0.3))),
       hole=st.sampled_from([None, np.nan, np.inf, 0.5]))
def test_make_plan(goal, start, hole):
    _try("planner make_plan")
    heights = np.zeros((140, 60))
    if hole is not None:
        heights[60, 30] = hole
    refused, plan = _tally.attempt(
        "planner make_plan", lambda: make_plan(HeightMap(-0.4, -0.3, 0.01, heights), start, (goal[0], goal[1])),
        LdogError)
    if refused:
        return
    assert np.all(np.isfinite(plan.cog.coefficients)) and np.isfinite(plan.duration)
    for step in plan.steps:
        assert np.all(np.isfinite(step.target)) and step.t_touchdown >= step.t_liftoff
    _done("planner make_plan", False)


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


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**16), times=st.lists(st.floats(-5.0, 60.0), min_size=1, max_size=4),
       variant=st.sampled_from(["LG-F/ID", "HG-PD", "MG-ID", "LG-F"]))
def test_controller_step_on_plausible_states(robot, seed, times, variant):
    _try("controller step (finite states, time backwards)")
    rng = np.random.default_rng(seed)
    core = WholeBodyController(robot, ControllerConfig.from_params({"variant": variant}))
    for t in times:
        out = core.step(t, *_random_state(rng, robot))
        assert np.all(np.isfinite(out.tau)), (variant, t, out.safety_state)
        assert np.abs(out.tau).max() <= EFFORT_LIMIT
    _done("controller step (finite states, time backwards)", False)


@pytest.mark.parametrize("field", ["q", "v", "forces"])
def test_controller_step_on_non_finite_states_is_a_safe_fallback(robot, field):
    q, v, forces = robot.q_nominal.copy(), np.zeros(contract.NV), np.tile([0.0, 0.0, 6.7], (4, 1))
    core = WholeBodyController(robot, ControllerConfig())
    core.step(0.0, q, v, forces)  # a good tick first, as in a run
    {"q": q[7:], "v": v, "forces": forces}[field][..., 0] = np.nan
    out = core.step(0.002, q, v, forces)
    assert np.all(np.isfinite(out.tau)) and np.abs(out.tau).max() <= EFFORT_LIMIT and out.safety_state == "bad_state"
    record_row("fuzz: controller step (NaN state, core)", 1, 1, note=f"NaN {field}: damped tick, bad_state")
    good = core.step(0.004, robot.q_nominal.copy(), np.zeros(contract.NV), np.tile([0.0, 0.0, 6.7], (4, 1)))
    assert good.safety_state == "ok"  # not latched: the next good state is tracked again
