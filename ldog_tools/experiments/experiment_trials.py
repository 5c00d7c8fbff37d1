"""One experiment trial: what it is (``Trial``), how it is run, and its result file.

A trial is fully defined by its ``Trial`` fields and ``config/experiments.yaml``; its
``spec`` (the simulator config, goal, time limit, push, model error) is stored in the
result file, so a re-run keeps a finished trial only if it would be run the same way.
Per-trial variation (obstacle position, start position, foot friction) is drawn from the
trial seed alone, so every controller and height sees the same draws for a given seed;
sensor noise is seeded by the simulator with the same seed.

Files (written atomically: a temporary file, then ``os.replace``):
``trials/<id>.json`` the result (its presence means "finished"), ``bags/<id>.npz`` the
trial's per-tick arrays (float32, compressed), unless bags are off. The code version is
recorded but not compared: after changing the controller, use a fresh output folder.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from ldog_common.robot_model import foot_positions, load_robot
from ldog_common.terrain import load_course
from ldog_sim.sim_config import DEFAULTS as SIM_DEFAULTS
from ldog_sim.sim_config import SimConfig
from ldog_tools.experiments.experiment_config import CM, ExperimentConfig
from ldog_tools.experiments.model_error import perturbed_robot
from msg_defs.resources import config_path, load_yaml

EXPERIMENTS = ("table1", "terrains", "mismatch", "push")
RUNNERS = ("inprocess", "composed", "processes")
"""How a trial runs: ``inprocess`` (``batch.run_walk``: the cores called directly, no ROS),
``composed`` (the ROS nodes in one process, ``ldog_walk --composed``) or ``processes``
(``ldog_walk``: each node its own process, on the trial's own ROS domain)."""
ROS_RUNNER_EXPERIMENTS = ("table1", "terrains")
"""Experiments the ROS runners can run: a perturbed controller model and a push exist in-process only."""
RUNS_DIR = "runs"
TRIALS_DIR = "trials"
BAGS_DIR = "bags"
VARIATION_STREAM = 20090101
"""Mixed with the trial seed so the variation draws are independent of the sim's noise stream."""
BAG_ARRAYS = ("q", "v", "tau", "tau_ff", "forces", "forces_predicted", "q_d")
PUSH_AXIS = np.array([0.0, 1.0, 0.0])
"""Pushes are lateral: +y in W (to the robot's left)."""
GIT_TIMEOUT = 5.0
PASS_OUTCOMES = ("goal",)
PUSH_PASS_OUTCOMES = ("goal", "time_limit")
"""A push trial passes if the robot is still up when its time limit (push + survive) ends."""


@dataclass(frozen=True)
class Trial:
    """One walk of an experiment; ``seed`` selects the variation draws and the sensor noise."""

    experiment: str
    controller: str
    seed: int
    course: str = "flat"
    height_cm: float = 0.0
    model_error: float = 0.0
    com_offset_x: float = 0.0
    push_impulse: float = 0.0

    @property
    def trial_id(self) -> str:
        """A file-name-safe unique name, e.g. ``table1_LG-FID_h3_s0``."""
        parts = [self.experiment, self.controller.replace("/", ""), self.course if self.experiment == "terrains"
                 else "", f"h{self.height_cm:g}" if self.experiment in ("table1", "mismatch") else "",
                 f"e{self.model_error:+g}_c{self.com_offset_x:+g}" if self.experiment == "mismatch" else "",
                 f"j{self.push_impulse:g}" if self.experiment == "push" else "", f"s{self.seed}"]
        return "_".join(p for p in parts if p)

    def passed(self, outcome: str) -> bool:
        return outcome in (PUSH_PASS_OUTCOMES if self.experiment == "push" else PASS_OUTCOMES)


@functools.cache
def code_version() -> str:
    """``git describe --always --dirty`` of the checkout, for the record ("" outside git)."""
    try:
        done = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=Path(__file__).parent,
                              capture_output=True, text=True, timeout=GIT_TIMEOUT, check=False)
    except (OSError, subprocess.SubprocessError):
        return ""
    return done.stdout.strip() if done.returncode == 0 else ""


def front_foot_offset() -> float:
    """Forward distance (m) of the front feet from the body origin in the nominal posture."""
    robot = load_robot()
    return float(foot_positions(robot, robot.data(), robot.q_nominal)[:, 0].max() - robot.q_nominal[0])


def trial_spec(trial: Trial, cfg: ExperimentConfig) -> dict:
    """Everything ``run_walk`` gets for this trial, as plain JSON-able values."""
    geo, var = cfg.trial, cfg.variation
    rng = np.random.default_rng([VARIATION_STREAM, trial.seed])
    jitter = {k: float(rng.uniform(-1.0, 1.0) * getattr(var, f"{k}_jitter"))
              for k in ("obstacle_x", "obstacle_y", "start_x", "start_y", "friction")}
    jitter["start_yaw"] = float(rng.uniform(-1.0, 1.0) * var.start_yaw_jitter)  # drawn after the others:
    # the same seed keeps the draws it gave before start_yaw_jitter existed
    sim = replace(SIM_DEFAULTS, control_period=servo_control_period(geo.servo), **cfg.sim.overrides())
    sim = replace(sim, course=trial.course, seed=trial.seed,
                  foot_friction=SIM_DEFAULTS.foot_friction + jitter["friction"],
                  noise_joint_angle=var.noise_joint_angle, noise_joint_velocity=var.noise_joint_velocity,
                  noise_foot_force=var.noise_foot_force, noise_mocap_position=var.noise_mocap_position,
                  start_y=jitter["start_y"], start_yaw=jitter["start_yaw"])
    goal, time_limit, push = None, None, None
    if trial.experiment in ("table1", "mismatch"):
        near_edge = geo.obstacle_x - float(load_yaml(config_path("courses"))["obstacle_footprint"]["sx"]) / 2
        sim = replace(sim, obstacle_height=trial.height_cm * CM, obstacle_x=geo.obstacle_x + jitter["obstacle_x"],
                      obstacle_reveal_distance=geo.obstacle_reveal_distance,
                      obstacle_y=geo.obstacle_y + jitter["obstacle_y"],
                      start_x=near_edge - geo.approach - front_foot_offset() + jitter["start_x"])
        goal = [geo.goal_x, 0.0]
    else:
        sim = replace(sim, start_x=jitter["start_x"])
        goal = [load_course(trial.course).goal_x, 0.0]
    if trial.experiment == "push":
        p = cfg.push
        if trial.push_impulse > 0:
            push = [p.time, (PUSH_AXIS * trial.push_impulse / p.duration).tolist(), p.duration]
        time_limit = p.time + p.survive
    planner = cfg.table1.planner_overrides() if trial.experiment == "table1" else {}
    return {"trial": asdict(trial), "sim": asdict(sim), "planner": planner, "goal": goal, "time_limit": time_limit,
            "push": push, "servo": geo.servo,
            "model_error": {"scale_error": trial.model_error, "com_offset_B": [trial.com_offset_x, 0.0, 0.0]}}


def servo_control_period(servo: str) -> float:
    """The host tick (s) of a servo setting: config/controller.yaml's ``<servo>_control_period``."""
    from ldog_control.control_law import ControllerConfig
    from ldog_tools.bringup.batch import default_controller_params

    return ControllerConfig.from_params(default_controller_params() | {"servo": servo}).control_period


def _atomic_write(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def result_path(out: Path, trial: Trial) -> Path:
    return out / TRIALS_DIR / f"{trial.trial_id}.json"


def load_result(path: Path) -> dict | None:
    """A finished trial's result, or None if the file is missing or unreadable (then it is re-run)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def same_spec(stored: dict | None, spec: dict) -> bool:
    """Whether a stored result was run as ``spec`` says (compared as JSON, as it is stored)."""
    return stored is not None and stored.get("spec") == json.loads(json.dumps(spec))


def _finite(x):
    """JSON has no NaN: non-finite floats become null."""
    if isinstance(x, float) and not np.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    return x


def check_runner(runner: str, experiment: str) -> str:
    """``runner`` if it can run ``experiment``; ConfigError naming the valid choices otherwise."""
    from msg_defs.errors import ConfigError, check_choice

    check_choice("runner", runner, RUNNERS)
    if runner != "inprocess" and experiment not in ROS_RUNNER_EXPERIMENTS:
        raise ConfigError(f"runner {runner!r} runs only {', '.join(ROS_RUNNER_EXPERIMENTS)}; "
                          f"{experiment} needs runner 'inprocess'")
    return runner


def _write_result(out: Path, trial: Trial, result: dict) -> dict:
    text = json.dumps(result, indent=1).encode()
    _atomic_write(result_path(out, trial), lambda f: f.write(text))
    return result


def run_trial_ros(trial: Trial, cfg: ExperimentConfig, out: Path, composed: bool) -> dict:
    """Run one trial through ``ldog_walk`` (ROS nodes, recorded to MCAP); its numbers come from the bag."""
    from ldog_planner.node_keys import default_start_delay
    from ldog_sim.physics import LittleDogSim
    from ldog_tools.analysis.report import compute_numbers, load_run
    from ldog_tools.bringup.batch import initial_plan, plan_time_limit, planner_params_with
    from ldog_tools.bringup.walk import BAG_DIR, OPTION_OWNED_SIM_PARAMS, WalkOptions, walk

    spec = trial_spec(trial, cfg)
    sim = SimConfig(**spec["sim"])
    time_limit = spec["time_limit"]
    if time_limit is None:  # as batch.run_walk: the plan's end plus a margin
        robot = load_robot()
        probe = LittleDogSim(sim, robot)
        try:
            plan = initial_plan(probe, probe.reset().q, tuple(spec["goal"]), robot,
                                planner_params_with(spec["planner"]))
        finally:
            probe.close()
        time_limit = plan_time_limit(plan, default_start_delay())
    overrides = {k: v for k, v in spec["sim"].items()
                 if k not in OPTION_OWNED_SIM_PARAMS and v != getattr(SIM_DEFAULTS, k)}
    run_dir = out / RUNS_DIR / trial.trial_id
    if run_dir.exists():  # an interrupted earlier attempt: its bag is not this trial's result
        import shutil

        shutil.rmtree(run_dir)
    opts = WalkOptions(course=sim.course, goal_x=spec["goal"][0], goal_y=spec["goal"][1],
                       controller=trial.controller, obstacle_height=sim.obstacle_height,
                       obstacle_x=sim.obstacle_x, obstacle_y=sim.obstacle_y, seed=sim.seed, composed=composed,
                       out=run_dir, duration=float(time_limit), report=False, sim_overrides=overrides,
                       planner_overrides=spec["planner"], servo=spec.get("servo"))
    t0 = time.perf_counter()
    res = walk(opts)
    wall = time.perf_counter() - t0
    numbers, _, _ = compute_numbers(load_run(run_dir / BAG_DIR))
    numbers["outcome"] = res.outcome
    result = {"id": trial.trial_id, "spec": spec, "outcome": res.outcome, "passed": trial.passed(res.outcome),
              "error": res.error, "numbers": _finite(numbers), "ticks": res.ticks, "wall_s": wall,
              "bag": str((run_dir / BAG_DIR).relative_to(out)), "code": code_version(),
              "runner": "composed" if composed else "processes", "ticks_per_second": res.ticks_per_second}
    return _write_result(out, trial, result)


def run_trial(trial: Trial, cfg: ExperimentConfig, out: Path, bags: bool, runner: str = "inprocess") -> dict:
    """Run one trial, write its bag and result file; the result."""
    if check_runner(runner, trial.experiment) != "inprocess":
        return run_trial_ros(trial, cfg, out, composed=runner == "composed")
    spec = trial_spec(trial, cfg)
    t0 = time.perf_counter()
    rec = walk_inprocess(spec)
    return write_inprocess_result(out, trial, spec, rec, time.perf_counter() - t0, bags)


def walk_inprocess(spec: dict, on_reveal=None):
    """``batch.run_walk`` as ``spec`` (a ``trial_spec``) says; ``on_reveal`` as there."""
    from ldog_tools.bringup.batch import planner_params_with, run_walk

    me = spec["model_error"]
    controller_robot = None
    if me["scale_error"] or any(me["com_offset_B"]):
        controller_robot = perturbed_robot(load_robot(), me["scale_error"], me["com_offset_B"])
    push = spec["push"]
    overrides = {"servo": spec["servo"]} if "servo" in spec else None
    return run_walk(SimConfig(**spec["sim"]), spec["trial"]["controller"], goal=tuple(spec["goal"]),
                    controller_overrides=overrides,
                    time_limit=spec["time_limit"], controller_robot=controller_robot,
                    planner_params=planner_params_with(spec["planner"]),
                    push=None if push is None else (push[0], np.asarray(push[1]), push[2]), on_reveal=on_reveal)


def write_inprocess_result(out: Path, trial: Trial, spec: dict, rec, wall: float, bags: bool,
                           extra: dict | None = None) -> dict:
    """Write an in-process walk's bag (unless ``bags`` is off) and result file; the result."""
    bag = ""
    if bags and len(rec.t):
        bag_file = out / BAGS_DIR / f"{trial.trial_id}.npz"
        arrays = {k: np.asarray(getattr(rec, k), dtype=np.float32) for k in BAG_ARRAYS}

        def write_bag(f):
            np.savez_compressed(f, t=rec.t, plan_start=np.float64(rec.plan_start), **arrays)

        _atomic_write(bag_file, write_bag)
        bag = str(bag_file.relative_to(out))
    result = {"id": trial.trial_id, "spec": spec, "outcome": rec.outcome, "passed": trial.passed(rec.outcome),
              "error": rec.error, "numbers": _finite(rec.numbers), "ticks": len(rec.t), "wall_s": wall, "bag": bag,
              "code": code_version(), "runner": "inprocess", "obstacle_revealed_tick": rec.obstacle_revealed_tick,
              **(extra or {})}
    return _write_result(out, trial, result)
