"""The pure cores of the fault handling: the sim's safe-stop torque, the fault injector, the report table."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ldog_sim.safe_stop import SafeStopParams, ramp_weight, safe_torques
from ldog_tools.faults import fault_report
from ldog_tools.faults.fault_inject import FaultInjector, FaultSpec
from msg_defs.errors import ConfigError, MessageError

pytestmark = pytest.mark.reliability
DT = 0.002
joint_values = st.lists(st.floats(-3.0, 3.0), min_size=12, max_size=12).map(np.array)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(held=joint_values, v0=st.lists(st.floats(-30, 30), min_size=12, max_size=12).map(np.array),
       dv=st.lists(st.floats(-5, 5), min_size=12, max_size=12).map(np.array), ticks=st.integers(0, 60),
       ramp=st.sampled_from([0.0, 0.01, 0.05, 0.2]))
def test_safe_torque_is_continuous_bounded_and_limited(held, v0, dv, ticks, ramp):
    p = SafeStopParams(safe_ramp_time=ramp)
    s0, s1 = ticks * DT, (ticks + 1) * DT
    tau0, tau1 = safe_torques(held, v0, s0, p), safe_torques(held, v0 + dv, s1, p)
    if ticks == 0 and ramp > 0:
        np.testing.assert_array_equal(tau0, held)  # no jump at the moment the controller is lost
    # per-tick change: the fade's share plus the damping's own change (module docstring's bound)
    fade = abs(ramp_weight(s1, ramp) - ramp_weight(s0, ramp))
    bound = fade * (np.abs(held).max() + p.safe_torque_limit) + p.safe_damping_kd * np.abs(dv).max() + 1e-12
    assert np.abs(tau1 - tau0).max() <= bound
    if s0 >= ramp:
        assert np.abs(tau0).max() <= p.safe_torque_limit
        np.testing.assert_allclose(tau0, np.clip(-p.safe_damping_kd * v0, -p.safe_torque_limit,
                                                 p.safe_torque_limit))


def test_safe_torque_refuses_wrong_sizes_and_never_returns_nan():
    p = SafeStopParams()
    with pytest.raises(MessageError, match="12 joint values"):
        safe_torques(np.zeros(11), np.zeros(12), 0.0, p)
    v = np.full(12, np.nan)
    assert np.all(np.isfinite(safe_torques(np.full(12, np.inf), v, 0.01, p)))
    with pytest.raises(ConfigError, match=r"safe_torque_limit=4.0 is out of range \(0, 3\]"):
        SafeStopParams(safe_torque_limit=4.0)


def test_injector_drop_rate_delays_and_reproducibility():
    spec = FaultSpec(drop=0.15, delay_min=1, delay_max=5, seed=3)
    n = 4000
    runs = []
    for _ in range(2):
        link = FaultInjector(spec, DT)
        out, released_at = [], {}
        for i in range(n):
            now = i * DT
            for item in link.offer(i, now):
                released_at[item] = now
                out.append(item)
        for item in link.due(n * DT + 1.0):
            released_at[item] = n * DT
            out.append(item)
        runs.append((out, link.stats.as_dict()))
    (out, stats), (out2, stats2) = runs
    assert out == out2 and stats == stats2  # the same spec and offers: the same faults
    # binomial: 4000 draws at p = 0.15 -> sd 22.6; 5 sd either side
    assert abs(stats["dropped"] - 0.15 * n) < 5 * np.sqrt(n * 0.15 * 0.85)
    assert stats["delivered"] + stats["dropped"] == n == stats["offered"]
    delays = [round((released_at[i] - i * DT) / DT) for i in out if released_at[i] < n * DT]
    assert min(delays) >= 1 and max(delays) <= 5
    assert out != sorted(out)  # random delays reorder, as a network may


def test_injector_validation():
    with pytest.raises(ConfigError, match=r"drop=0.95 is out of range \[0, 0.9\]"):
        FaultSpec(drop=0.95)
    with pytest.raises(ConfigError, match="delay range"):
        FaultSpec(delay_min=3, delay_max=2)
    with pytest.raises(ConfigError, match="integer"):
        FaultSpec(delay_max=1.5)
    assert FaultInjector(FaultSpec(), DT).offer("m", 0.0) == ["m"]  # no faults: passed on at once


def test_report_table_sums_by_class(tmp_path, monkeypatch, capsys):
    log = tmp_path / "rel.jsonl"
    monkeypatch.setenv(fault_report.ENV_VAR, str(log))
    fault_report.record_row("a", 2, 2, 1, "x")
    fault_report.record_row("a", 3, 2, 0, "y")
    fault_report.record_row("b", 1, 1)
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(rows) == 3
    assert fault_report.main([str(log)]) == 0
    text = capsys.readouterr().out
    assert "| a | 5 | 4 | 1 | x; y |" in text and "| **total** | 6 | 5 | 1 | |" in text
    assert "1 class(es) with unhandled cases: a" in text
    monkeypatch.delenv(fault_report.ENV_VAR)
    fault_report.record_row("c", 1, 1)  # no log configured: nothing written
    assert len(log.read_text().splitlines()) == 3


def _tally_of(handler, cases) -> fault_report.CaseTally:
    """A tally of ``handler`` over ``cases`` ((valid, value) pairs), as a fuzz test keeps it."""
    tally = fault_report.CaseTally("ConfigError")
    tally.reset("h")
    for valid, value in cases:
        got = tally.run("h", valid, lambda v=value: handler(v), ConfigError)
        if valid:
            assert got == value
            tally.handled("h")
    return tally


def _strict_handler(value: float) -> float:
    if value < 0:
        raise ConfigError(f"value={value} must be >= 0")
    return value


def test_case_tally_fails_a_handler_that_refuses_accepts_or_is_not_run(tmp_path, monkeypatch):
    cases = [(True, 1.0), (False, -1.0), (True, 2.0), (False, -3.0)]
    counts = _tally_of(_strict_handler, cases).check("h", min_valid=2, min_invalid=2)
    assert (counts.tried, counts.valid, counts.accepted, counts.refused, counts.handled) == (4, 2, 2, 2, 4)

    def refuse_all(value):
        raise ConfigError("refused")

    def refuse_silently(value):
        raise ConfigError()

    with pytest.raises(AssertionError, match="a valid case was refused"):
        _tally_of(refuse_all, cases)
    with pytest.raises(AssertionError, match="an invalid case was accepted"):
        _tally_of(lambda value: value, cases)
    with pytest.raises(AssertionError, match="without a message"):
        _tally_of(refuse_silently, [(False, -1.0)])
    never_run = fault_report.CaseTally("ConfigError")
    with pytest.raises(AssertionError, match="0 valid cases generated, fewer than 1"):
        never_run.check("h", min_valid=1, min_invalid=1)
    one_sided = _tally_of(_strict_handler, [(True, 1.0)] * 3)
    with pytest.raises(AssertionError, match="0 invalid cases generated, fewer than 1"):
        one_sided.check("h", min_valid=1, min_invalid=1)
    unchecked = fault_report.CaseTally("ConfigError")
    unchecked.run("h", True, lambda: 1.0, ConfigError)  # accepted, but the caller's checks never passed
    with pytest.raises(AssertionError, match="1 of 1 cases not handled"):
        unchecked.check("h", min_valid=1, min_invalid=0)
    log = tmp_path / "rel.jsonl"
    monkeypatch.setenv(fault_report.ENV_VAR, str(log))
    _tally_of(_strict_handler, cases).report()
    (row,) = [json.loads(line) for line in log.read_text().splitlines()]
    assert row == {"fault": "fuzz: h", "tried": 4, "handled": 4, "lost": 0,
                   "note": "2 valid: 2 accepted; 2 invalid: 2 refused (ConfigError)"}
