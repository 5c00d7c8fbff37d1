"""Bad parameters and files given to the real entry points: one clear line, exit 2, nothing written.

Each case starts the real program (concurrently, to stay quick) and checks the exit code,
that the last line of stderr names the bad value and what is valid, that there is no
Python traceback, and that no output folder was left behind.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import ros_util

from ldog_tools.faults.fault_report import record_row

pytestmark = [pytest.mark.ros, pytest.mark.reliability, pytest.mark.slow]
EXIT_CONFIG = 2
TIMEOUT = 120.0


def _cases(tmp: Path) -> list[tuple[str, list[str], tuple[str, ...]]]:
    """(class, argv, texts the error line must contain)."""
    (tmp / "bad.yaml").write_text("ldog_sim:\n  ros__parameters:\n    course: [flat\n")
    (tmp / "wrong_type.yaml").write_text("ldog_sim:\n  ros__parameters:\n    control_period: fast\n")
    (tmp / "bad.urdf").write_text('<robot name="x"><link name="a"/><joint ')
    out = str(tmp / "walk_out")
    return [
        ("unknown course name", ["ldog_sim", "--ros-args", "-p", "course:=moon"], ("'moon'", "flat")),
        ("unknown course name", ["ldog_walk", "--course", "moon", "--out", out], ("'moon'", "round_rocks")),
        ("unknown controller name", ["ldog_controller", "--ros-args", "-p", "variant:=XX-PD"], ("'XX-PD'", "LG-F/ID")),
        ("unknown controller name", ["ldog_walk", "--controller", "XX", "--out", out], ("'XX'", "HG-PD")),
        ("out-of-range gain", ["ldog_controller", "--ros-args", "-p", "onboard_kp_knee:=-1.0"],
         ("kp_knee=-1.0", "[0, inf]")),
        ("out-of-range parameter", ["ldog_sim", "--ros-args", "-p", "safe_torque_limit:=9.0"],
         ("safe_torque_limit=9.0", "(0, 3]")),
        ("wrong parameter type", ["ldog_sim", "--ros-args", "-p", "control_period:=abc"], ("control_period", "float")),
        ("wrong parameter type", ["ldog_sim", "--ros-args", "--params-file", str(tmp / "wrong_type.yaml")],
         ("control_period", "'fast'")),
        ("malformed YAML", ["ldog_sim", "--ros-args", "--params-file", str(tmp / "bad.yaml")],
         ("params file", "bad.yaml")),
        ("malformed URDF", ["ldog_sim", "--ros-args", "-p", f"urdf:={tmp / 'bad.urdf'}"], ("bad.urdf", "valid URDF")),
        ("missing URDF", ["ldog_sim", "--ros-args", "-p", "urdf:=/nonexistent/littledog.urdf"],
         ("/nonexistent/littledog.urdf", "does not exist")),
        ("bad fault-relay option", ["ldog_fault_relay", "--drop", "1.5"], ("drop=1.5", "[0, 0.9]")),
    ]


def test_bad_parameters_and_files_exit_2_with_one_clear_line(tmp_path):
    domain = ros_util.fresh_domain_id()
    cases = _cases(tmp_path)
    procs = [subprocess.Popen([str(ros_util.VENV_BIN / argv[0]), *argv[1:]], env=ros_util.ros_env(domain),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _, argv, _ in cases]
    results = {}
    for (fault, argv, texts), p in zip(cases, procs, strict=True):
        _out, err = p.communicate(timeout=TIMEOUT)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        last = lines[-1] if lines else ""
        ok = (p.returncode == EXIT_CONFIG and last.startswith(f"{argv[0]}: error:") and "Traceback" not in err
              and all(t in last for t in texts))
        results.setdefault(fault, []).append(ok)
        assert ok, f"{' '.join(argv)}: exit {p.returncode}, last line {last!r}\n{err[-1500:]}"
    assert not (tmp_path / "walk_out").exists()  # nothing half-written
    for fault, oks in results.items():
        record_row(f"bad input: {fault}", len(oks), sum(oks))
