"""Both packages are discovered and build for a user with a ROS 2 (colcon) workspace."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
VENV_BIN = Path(sys.executable).parent
COLCON = VENV_BIN / "colcon"
BUILD_TIMEOUT = 600


def _colcon(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PATH=f"{VENV_BIN}{os.pathsep}{os.environ['PATH']}",
               AMENT_PREFIX_PATH=str(VENV_BIN.parent), CMAKE_PREFIX_PATH=str(VENV_BIN.parent),
               COLCON_HOME=str(cwd / ".colcon"))
    return subprocess.run([str(COLCON), *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=BUILD_TIMEOUT, check=False)


def test_package_manifests_are_ament_packages():
    from catkin_pkg.package import parse_package

    root = parse_package(ROOT / "package.xml")
    msgs = parse_package(ROOT / "msg_defs" / "package.xml")
    assert (root.name, root.get_build_type()) == ("ldog", "ament_python")
    assert (msgs.name, msgs.get_build_type()) == ("ldog_msgs", "ament_cmake")
    assert "rosidl_interface_packages" in [g.name for g in msgs.member_of_groups]
    assert (ROOT / "resource" / "ldog").is_file()
    assert "script_dir=$base/lib/ldog" in (ROOT / "setup.cfg").read_text()


def test_colcon_lists_both_packages():
    out = _colcon(["list", "--paths", str(ROOT), str(ROOT / "msg_defs")], ROOT.parent)
    assert out.returncode == 0, out.stderr
    names = sorted(line.split()[0] for line in out.stdout.splitlines() if line.strip())
    assert names == ["ldog", "ldog_msgs"]


def test_the_tf2_msgs_stand_in_is_not_a_workspace_package():
    """A colcon workspace with ROS 2 must build against the real tf2_msgs, never the venv's stand-in."""
    stand_in = ROOT / "msg_defs" / "fallback" / "tf2_msgs"
    for args in (["--base-paths", str(ROOT)], ["--base-paths", str(stand_in.parent)], ["--paths", str(stand_in)]):
        out = _colcon(["list", *args], ROOT.parent)
        assert out.returncode == 0, out.stderr
        names = [line.split()[0] for line in out.stdout.splitlines() if line.strip()]
        assert "tf2_msgs" not in names, args
    from tf2_msgs.msg import TFMessage  # the venv has one (the stand-in where PyPI has none)

    assert TFMessage.get_fields_and_field_types() == {"transforms": "sequence<geometry_msgs/TransformStamped>"}


@pytest.mark.slow
def test_colcon_builds_a_workspace_with_ros2_run_layout(tmp_path):
    src = tmp_path / "src" / "ldog"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", "build", "runs", ".git", "__pycache__",
                                                             "install", "log", ".pytest_cache"))
    out = _colcon(["build", "--paths", str(src), str(src / "msg_defs"),
                   "--cmake-args", f"-DPython3_EXECUTABLE={sys.executable}", "-DBUILD_TESTING=OFF"], tmp_path)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    install = tmp_path / "install"
    # ros2 run looks for executables in <prefix>/lib/<package>/
    for exe in ("ldog_sim", "ldog_controller", "ldog_planner", "ldog_record", "ldog_replay", "ldog_walk"):
        assert (install / "ldog" / "lib" / "ldog" / exe).is_file(), exe
    assert (install / "ldog" / "share" / "ldog" / "urdf" / "littledog.urdf").is_file()
    assert (install / "ldog" / "share" / "ldog" / "config" / "sim.yaml").is_file()
    assert (install / "ldog_msgs" / "share" / "ldog_msgs" / "msg" / "RobotState.msg").is_file()
    assert (install / "ldog" / "share" / "ament_index" / "resource_index" / "packages" / "ldog").is_file()
    # what `ros2 run ldog ldog_sim` does after `source install/setup.bash`: run the installed
    # script with the install prefixes on the paths; it must find its URDF and config there
    site = "lib/python3.11/site-packages"
    env = dict(os.environ, AMENT_PREFIX_PATH=f"{install / 'ldog'}{os.pathsep}{install / 'ldog_msgs'}",
               PYTHONPATH=f"{install / 'ldog' / site}{os.pathsep}{install / 'ldog_msgs' / site}")
    run = subprocess.run([sys.executable, str(install / "ldog" / "lib" / "ldog" / "ldog_sim"), "--ros-args",
                          "-p", "course:=moon"], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=BUILD_TIMEOUT, check=False)
    assert run.returncode == 2, run.stderr
    assert "course='moon' is not valid" in run.stderr
    import_check = subprocess.run([sys.executable, "-c", "import msg_defs.resources as r, ldog_msgs.msg as m; "
                                   "print(r.package_root(), m.__file__)"], cwd=tmp_path, env=env,
                                  capture_output=True, text=True, timeout=BUILD_TIMEOUT, check=False)
    assert str(install / "ldog" / "share" / "ldog") in import_check.stdout, import_check.stderr
    assert str(install / "ldog_msgs") in import_check.stdout


def test_venv_has_console_scripts():
    for exe in ("ldog_sim", "ldog_plan", "ldog_record"):
        assert (VENV_BIN / exe).is_file(), f"{exe} missing from the venv's bin/"
