"""``ldog_walk``: the whole system on one course, recorded, summarised and plotted.

Starts the recorder, ``ldog_sim``, ``ldog_planner`` and ``ldog_controller`` as separate
processes on a private ROS domain (or, with ``--composed``, as nodes of one process and
one executor, like ROS 2 composition), waits until each is ready (graph and topic
conditions with deadlines, never fixed sleeps), runs until the body reaches the goal,
the robot falls or the time limit passes, stops everything (SIGINT, then SIGTERM after a
grace period), and writes the report. Exit code 0 when the goal was reached.

``--servo host|onboard`` (default: config/controller.yaml's ``servo``) sets the controller's
servo setting and the simulator's ``control_period`` to that setting's
``<servo>_control_period`` (config/controller.yaml), so host and sim tick together.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from msg_defs import contract
from msg_defs.errors import ConfigError, LdogError, check_range
from msg_defs.params import parse_key_values
from msg_defs.resources import config_path, load_yaml
from msg_defs.servo_command import SERVO_SETTINGS

if TYPE_CHECKING:
    from msg_defs.runner import StopFlag

EXIT_OK, EXIT_NOT_REACHED, EXIT_CONFIG, EXIT_RUN_ERROR = 0, 1, 2, 3
EXIT_EPILOG = ("exit status: 0 the goal was reached; 1 the walk fell or ran out of time (a result: see "
               "result.json); 2 bad options; 3 the run failed (a node process died) or was interrupted")
READY_TIMEOUT = 60.0
"""Longest wait (wall s) for a process to become ready."""
WALL_TIMEOUT_FACTOR = 20.0
"""The whole run may take at most this many times its sim-time limit in wall time (plus READY_TIMEOUT)."""
DEFAULT_TIME_LIMIT = 60.0
POLL_TIMEOUT = 0.05
BAG_DIR = "bag"
SUBSCRIBERS_RECORDED = 2
"""Matched subscriptions the controller waits for on its command and diagnostics publishers."""
SUBSCRIBERS_UNRECORDED = 1
SIM_DURATION_MARGIN = 1.0
"""The sim runs this much longer (s) than the walk's limit, so the monitor, not a stopped sim, ends it."""
OPTION_OWNED_SIM_PARAMS = frozenset({"course", "seed", "mode", "gui", "obstacle_height", "obstacle_x",
                                     "obstacle_y", "duration"})
"""Simulator parameters that have their own option; ``sim_overrides`` may not set them."""
PERIOD_KEY = "control_period"
"""The sim parameter ``servo`` sets (``sim_overrides`` may only repeat the setting's value)."""


def controller_config(variant: str, servo: str | None = None):
    """The ControllerConfig of config/controller.yaml with ``variant`` and ``servo`` (None: the file's)."""
    from ldog_control.control_law import ControllerConfig
    from ldog_tools.bringup.batch import default_controller_params

    params = default_controller_params() | {"variant": variant}
    return ControllerConfig.from_params(params if servo is None else params | {"servo": servo})


@dataclass(frozen=True)
class WalkOptions:
    course: str = "flat"
    goal_x: float | None = None
    goal_y: float = 0.0
    controller: str = "LG-F/ID"
    obstacle_height: float = 0.0
    obstacle_x: float | None = None
    obstacle_y: float | None = None
    seed: int = 0
    mode: str = "lockstep"
    gui: bool = False
    composed: bool = False
    out: Path = field(default_factory=lambda: Path("runs") / time.strftime("%Y%m%d-%H%M%S"))
    duration: float = DEFAULT_TIME_LIMIT
    domain_id: int | None = None
    record: bool = True
    report: bool = True
    video: bool = True
    """With the report (``ldog_walk``'s end), also render ``walk.mp4`` (``ldog_tools.analysis.video``)."""
    sim_overrides: dict = field(default_factory=dict)
    """Further ``ldog_sim`` parameters (config/sim.yaml keys), e.g. {"joint_damping": 0.02}."""
    planner_overrides: dict = field(default_factory=dict)
    """Planner parameters (config/planner.yaml keys of PlannerParams), e.g. {"clearance": 0.08}."""
    servo: str | None = None
    """The controller's servo setting (``host``/``onboard``); None: config/controller.yaml's ``servo``."""
    foxglove_port: int | None = None
    """Serve the live walk to Foxglove (``ldog_foxglove``) on this WebSocket port; None: no live view."""

    def __post_init__(self) -> None:
        from ldog_common.terrain import course_names
        from ldog_control.control_law import VARIANT_NAMES
        from ldog_sim.sim_config import MODES
        from msg_defs.errors import check_choice

        check_choice("course", self.course, course_names())
        check_choice("controller", self.controller, VARIANT_NAMES)
        check_choice("mode", self.mode, MODES)
        if self.servo is not None:
            check_choice("servo", self.servo, SERVO_SETTINGS)
        object.__setattr__(self, "servo", controller_config(self.controller, self.servo).servo)
        given = self.sim_overrides.get(PERIOD_KEY)
        if given is not None and given != self.control_period:
            raise ConfigError(f"sim parameter {PERIOD_KEY}={given} s differs from the servo setting "
                              f"{self.servo}'s {self.servo}_{PERIOD_KEY}={self.control_period} s "
                              f"(config/controller.yaml); choose the setting with --servo")
        check_range("obstacle_height", self.obstacle_height, 0.0, 0.10)
        if self.foxglove_port is not None:
            from ldog_tools.bringup.foxglove_bridge import MAX_PORT

            check_range("foxglove_port", self.foxglove_port, 0, MAX_PORT)
        check_range("duration", self.duration, 0.0, 3600.0, low_open=True)
        if self.domain_id is not None and not 0 <= self.domain_id <= 101:
            raise ConfigError(f"domain_id={self.domain_id} is out of range [0, 101]")
        owned = sorted(OPTION_OWNED_SIM_PARAMS & set(self.sim_overrides))
        if owned:
            raise ConfigError(f"simulator parameters {owned} have their own options (--course, --seed, "
                              "--mode, --gui, --obstacle-*, --duration); do not pass them as --sim-param")
        from ldog_sim.sim_config import SimConfig

        SimConfig.from_params(self.sim_params())  # names the bad key or value (type, range)
        if self.planner_overrides:  # the same for the planner's
            from ldog_planner.node_keys import planner_params_with

            planner_params_with(self.planner_overrides)

    @property
    def control_period(self) -> float:
        """The host tick (s) of the servo setting, for the controller and the sim alike."""
        return controller_config(self.controller, self.servo).control_period

    @property
    def goal(self) -> tuple[float, float]:
        if self.goal_x is not None:
            return self.goal_x, self.goal_y
        courses = load_yaml(config_path("courses"))["courses"]
        return float(courses[self.course]["goal_x"]), self.goal_y

    def sim_params(self) -> dict:
        params = {"course": self.course, "seed": self.seed, "mode": self.mode, "gui": self.gui,
                  "obstacle_height": float(self.obstacle_height),
                  "duration": float(self.duration + SIM_DURATION_MARGIN), PERIOD_KEY: self.control_period}
        if self.obstacle_x is not None:
            params["obstacle_x"] = float(self.obstacle_x)
        if self.obstacle_y is not None:
            params["obstacle_y"] = float(self.obstacle_y)
        return params | dict(self.sim_overrides)

    def planner_params(self) -> dict:
        gx, gy = self.goal
        return {"goal_x": float(gx), "goal_y": float(gy)} | dict(self.planner_overrides)

    def controller_params(self) -> dict:
        # the sim and the recorder take the commands, the monitor and the recorder the diagnostics
        return {"variant": self.controller, "servo": self.servo, "wait_for_plan": True,
                "wait_for_subscribers": SUBSCRIBERS_RECORDED if self.record else SUBSCRIBERS_UNRECORDED}


@dataclass
class WalkResult:
    outcome: str
    distance: float
    sim_time: float
    wall_time: float
    ticks: int
    ticks_per_second: float
    real_time_factor: float
    missed_ticks: int
    rejected_commands: int
    final_position: tuple[float, float, float]
    composed: bool
    domain_id: int
    record_stats: dict = field(default_factory=dict)
    error: str = ""

    @property
    def success(self) -> bool:
        return self.outcome == "goal"


def _result(monitor, outcome: str, wall: float, composed: bool, domain: int, error: str = "") -> WalkResult:
    p = monitor.progress
    rtf = p.ticks_per_second * monitor.control_period  # while walking: start-up and shut-down excluded
    return WalkResult(outcome, p.distance, p.sim_time, wall, p.tick, p.ticks_per_second, rtf, p.missed,
                      p.rejected, (p.x, p.y, p.z), composed, domain, error=error)


class _Graph:
    """Graph and topic conditions, checked from the monitor's node.

    SIGINT/SIGTERM set ``stop`` (``msg_defs.runner.StopFlag``, not rclpy's handler, which can
    break out of the executor's wait with an error of its own); the next wait turn ends the walk
    as ``KeyboardInterrupt``, which the runners report as "interrupted"."""

    def __init__(self, monitor, executor, stop) -> None:
        self.monitor, self.executor, self.stop = monitor, executor, stop

    def spin(self) -> None:
        try:
            self.executor.spin_once(timeout_sec=POLL_TIMEOUT)
        except RuntimeError:
            if self.stop.signal is None:
                raise
        if self.stop.signal is not None:
            raise KeyboardInterrupt

    def subscribed(self, node_name: str, topics) -> bool:
        node = self.monitor
        return all(any(info.node_name == node_name for info in node.get_subscriptions_info_by_topic(t))
                   for t in topics)

    def wait(self, condition, what: str, procs=(), timeout: float = READY_TIMEOUT) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            for p in procs:
                if p.poll() is not None:
                    raise LdogError(f"{p.name} exited with code {p.poll()} while waiting for {what}; "
                                    f"its log ({p.log_path}) ends with:\n{p.log(2000)}")
            if time.monotonic() > deadline:
                raise LdogError(f"timed out after {timeout:.0f} s waiting for {what}")
            self.spin()


def _await_end(graph: _Graph, monitor, opts: WalkOptions, procs=()) -> tuple[str, float]:
    """Wait until the monitor ends the walk: (outcome, wall seconds the walk took)."""
    t0 = time.monotonic()
    graph.wait(lambda: monitor.done, "the end of the walk", procs,
               timeout=READY_TIMEOUT + WALL_TIMEOUT_FACTOR * opts.duration)
    return monitor.outcome, time.monotonic() - t0


def _record_argv(bag: Path) -> list[str]:
    argv = ["ldog_record", "--out", str(bag)]
    for topic, type_spec in expected_topics().items():
        argv += ["--expect", f"{topic}={type_spec}"]
    return argv


def _foxglove_argv(port: int) -> list[str]:
    from ldog_tools.bringup.foxglove_bridge import NODE_NAME

    return [NODE_NAME, "--port", str(port)]


def expected_topics() -> dict[str, str]:
    """Every contract topic for the recorder to subscribe to before its publisher starts."""
    from ldog_tools.recording.record import LATCHED_SUFFIX

    return {t: ty + (LATCHED_SUFFIX if t in contract.LATCHED_TOPICS else "") for t, ty in contract.TOPIC_TYPES.items()}


def run_separate(opts: WalkOptions, domain: int, stop: StopFlag) -> WalkResult:
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from ldog_tools.bringup.monitor import WalkMonitor
    from ldog_tools.bringup.processes import NodeProcess, ros_args

    logs = opts.out / "logs"
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    monitor = WalkMonitor(opts.goal[0], opts.duration, opts.control_period, context=ctx)
    executor = EventsExecutor(context=ctx)
    executor.add_node(monitor)
    graph = _Graph(monitor, executor, stop)
    procs: list = []
    outcome, error, wall = "error", "", 0.0
    try:
        if opts.record:
            procs.append(NodeProcess("record", _record_argv(opts.out / BAG_DIR), domain, logs))
            graph.wait(lambda: graph.subscribed("ldog_record", contract.TOPIC_TYPES), "the recorder", procs)
        if opts.foxglove_port is not None:
            from ldog_tools.bringup import foxglove_bridge

            procs.append(NodeProcess("foxglove", _foxglove_argv(opts.foxglove_port), domain, logs))
            graph.wait(lambda: graph.subscribed(foxglove_bridge.NODE_NAME, foxglove_bridge.VIEW_TOPICS),
                       "the Foxglove bridge", procs)
        procs.append(NodeProcess("sim", ["ldog_sim", *ros_args(opts.sim_params())], domain, logs))
        graph.wait(lambda: monitor.progress.start_x is not None, "the simulator's first state", procs)
        procs.append(NodeProcess("planner", ["ldog_planner", *ros_args(opts.planner_params())], domain, logs))
        graph.wait(lambda: monitor.progress.plan_id > 0, "the walk plan", procs)
        procs.append(NodeProcess("controller", ["ldog_controller", *ros_args(opts.controller_params())],
                                 domain, logs))
        outcome, wall = _await_end(graph, monitor, opts, procs)
    except KeyboardInterrupt:
        outcome = "interrupted"
    except LdogError as exc:
        error = str(exc)
    finally:  # also on an unexpected error: no node process outlives the walk
        # the sim first (it is the clock: nothing steps after the walk's end, and in real time a sim left
        # running without its controller would count missed ticks), then controller, planner, the Foxglove
        # bridge, and the recorder last
        for p in sorted(reversed(procs), key=lambda proc: proc.name != "sim"):
            p.stop()
    result = _result(monitor, outcome, wall, False, domain, error)
    executor.shutdown()
    monitor.destroy_node()
    rclpy.try_shutdown(context=ctx)
    return result


def run_composed(opts: WalkOptions, domain: int, stop: StopFlag) -> WalkResult:
    """All nodes in this process on one executor (lockstep stays exact: the same messages flow)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from ldog_control.node import ControllerNode
    from ldog_planner.node import PlannerNode
    from ldog_sim.node import SimNode
    from ldog_tools.bringup.monitor import WalkMonitor
    from ldog_tools.recording.record import Recorder, RecordOptions

    def overrides(params: dict) -> list:
        return [Parameter(k, value=v) for k, v in params.items()]

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    nodes, recorder, outcome, error, wall = [], None, "error", "", 0.0
    monitor = WalkMonitor(opts.goal[0], opts.duration, opts.control_period, context=ctx)
    executor = EventsExecutor(context=ctx)
    executor.add_node(monitor)
    graph = _Graph(monitor, executor, stop)
    try:
        if opts.record:
            rec_node = rclpy.create_node("ldog_record", context=ctx)
            recorder = Recorder(rec_node, RecordOptions(out=opts.out / BAG_DIR,
                                                        expect=expected_topics()))
            nodes.append(rec_node)
            executor.add_node(rec_node)
        if opts.foxglove_port is not None:
            from ldog_tools.bringup.foxglove_bridge import FoxgloveBridge

            bridge = FoxgloveBridge(port=opts.foxglove_port, context=ctx)
            nodes.append(bridge)
            executor.add_node(bridge)
        for make, params in ((SimNode, opts.sim_params()), (PlannerNode, opts.planner_params())):
            node = make(context=ctx, parameter_overrides=overrides(params))
            nodes.append(node)
            executor.add_node(node)
        graph.wait(lambda: monitor.progress.plan_id > 0, "the walk plan")
        ctrl = ControllerNode(context=ctx, parameter_overrides=overrides(opts.controller_params()))
        nodes.append(ctrl)
        executor.add_node(ctrl)
        outcome, wall = _await_end(graph, monitor, opts)
    except KeyboardInterrupt:
        outcome = "interrupted"
    except LdogError as exc:
        error = str(exc)
    result = _result(monitor, outcome, wall, True, domain, error)
    for node in reversed(nodes):
        close = getattr(node, "close", None)
        if close is not None:
            close()
    if recorder is not None:
        result.record_stats = recorder.close().as_dict()
    for node in [*nodes, monitor]:
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=ctx)
    return result


def _check_out_dir(out: Path) -> None:
    if out.exists() and any(out.iterdir()):
        raise ConfigError(f"--out {out} exists and is not empty; give a new directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"--out {out} is not writable: {exc}") from exc


def obstacle_boxes(opts: WalkOptions) -> list[dict]:
    """Ground truth of the unperceived obstacles the sim builds for ``opts`` (``terrain.Box`` fields, m, W):
    the bag has none of it (the planner must not see it), the video draws it from ``result.json``."""
    from ldog_sim.physics import course_of
    from ldog_sim.sim_config import SimConfig

    return [asdict(box) for box in course_of(SimConfig.from_params(opts.sim_params())).obstacle_boxes]


def walk(opts: WalkOptions) -> WalkResult:
    """Run one walk and write ``result.json`` (and the report) into ``opts.out``."""
    from ldog_tools.bringup.processes import private_domain_id
    from msg_defs.runner import StopFlag

    _check_out_dir(opts.out)
    domain = opts.domain_id if opts.domain_id is not None else private_domain_id()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with StopFlag() as stop:  # SIGINT/SIGTERM end the walk as "interrupted" (_Graph); restored after it
        result = (run_composed if opts.composed else run_separate)(opts, domain, stop)
    stats_file = opts.out / BAG_DIR / "record_stats.json"
    if not result.record_stats and stats_file.is_file():
        result.record_stats = json.loads(stats_file.read_text())
    record = asdict(result)
    record["options"] = {k: str(v) if isinstance(v, Path) else v for k, v in asdict(opts).items()}
    record["obstacle_boxes"] = obstacle_boxes(opts)
    (opts.out / "result.json").write_text(json.dumps(record, indent=2))
    return result


def parse_args(argv: list[str] | None) -> WalkOptions:
    from ldog_tools.bringup import foxglove_bridge

    ap = argparse.ArgumentParser(prog="ldog_walk", description=__doc__.split("\n\n")[0], epilog=EXIT_EPILOG)
    ap.add_argument("--course", default="flat")
    ap.add_argument("--goal", nargs="+", type=float, metavar=("X", "Y"), help="goal (m, course frame)")
    ap.add_argument("--controller", default="LG-F/ID", help="variant, e.g. LG-F/ID, HG-PD")
    ap.add_argument("--servo", choices=SERVO_SETTINGS, default=None,
                    help="onboard: the controller sends references, gains and feed-forward every "
                         "onboard_control_period and the sim's servo closes the loops; host: it sends the whole "
                         "torque every host_control_period (default: config/controller.yaml servo)")
    ap.add_argument("--obstacle-height", type=float, default=0.0, help="unperceived obstacle height (m)")
    ap.add_argument("--obstacle-x", type=float)
    ap.add_argument("--obstacle-y", type=float)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"))
    ap.add_argument("--gui", action="store_true")
    ap.add_argument("--composed", action="store_true", help="all nodes in one process")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--duration", type=float, default=DEFAULT_TIME_LIMIT, help="sim-time limit (s)")
    ap.add_argument("--domain-id", type=int)
    ap.add_argument("--no-record", action="store_true")
    ap.add_argument("--no-report", action="store_true")
    ap.add_argument("--no-video", action="store_true", help="report without the video walk.mp4 (minutes of rendering)")
    ap.add_argument("--foxglove", type=int, nargs="?", const=foxglove_bridge.DEFAULT_PORT, default=None,
                    metavar="PORT", help=f"watch the walk live in Foxglove: serve it on "
                                         f"ws://{foxglove_bridge.DEFAULT_HOST}:PORT (default "
                                         f"{foxglove_bridge.DEFAULT_PORT}; ldog_foxglove)")
    ap.add_argument("--sim-param", action="append", default=[], metavar="KEY=VALUE",
                    help="a further ldog_sim parameter (config/sim.yaml), e.g. joint_damping=0.02; repeatable")
    a = ap.parse_args(argv)
    if a.goal is not None and len(a.goal) not in (1, 2):
        raise ConfigError(f"--goal takes X [Y], got {a.goal}")
    kwargs = {}
    if a.out is not None:
        kwargs["out"] = a.out
    return WalkOptions(course=a.course, goal_x=None if a.goal is None else a.goal[0],
                       goal_y=0.0 if a.goal is None or len(a.goal) < 2 else a.goal[1], controller=a.controller,
                       obstacle_height=a.obstacle_height, obstacle_x=a.obstacle_x, obstacle_y=a.obstacle_y,
                       seed=a.seed, mode=a.mode, gui=a.gui, composed=a.composed, duration=a.duration,
                       domain_id=a.domain_id, record=not a.no_record, report=not a.no_report, video=not a.no_video,
                       sim_overrides=parse_key_values(a.sim_param, "--sim-param"), servo=a.servo,
                       foxglove_port=a.foxglove, **kwargs)


def summary_lines(result: WalkResult) -> list[str]:
    rs = result.record_stats
    return [
        f"outcome            {result.outcome}{' (' + result.error + ')' if result.error else ''}",
        f"distance walked    {result.distance:.3f} m in {result.sim_time:.2f} s sim time",
        f"final position     ({result.final_position[0]:.3f}, {result.final_position[1]:.3f}, "
        f"{result.final_position[2]:.3f}) m",
        f"control ticks/s    {result.ticks_per_second:.0f} (real-time factor {result.real_time_factor:.2f})",
        f"missed ticks       {result.missed_ticks}; rejected commands {result.rejected_commands}",
        f"messages recorded  {rs.get('written', 'n/a')}; dropped {rs.get('dropped', 'n/a')}; "
        f"lost {rs.get('lost', 'n/a')}",
        f"mode               {'composed (one process)' if result.composed else 'separate processes'}, "
        f"ROS_DOMAIN_ID {result.domain_id}",
    ]


def main(argv: list[str] | None = None) -> int:
    try:
        opts = parse_args(argv)
        result = walk(opts)
    except LdogError as exc:
        print(f"ldog_walk: error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    print("\n".join(summary_lines(result)))
    if opts.report and opts.record and (opts.out / BAG_DIR).is_dir():
        from ldog_tools.analysis.report import video_lines, write_report
        from ldog_tools.analysis.video import VideoOptions

        try:
            report = write_report(opts.out, VideoOptions() if opts.video else None)
            print("\n".join([*report.summary_lines, *video_lines(report)]))
            print(f"report             {report.summary_path}")
        except LdogError as exc:
            print(f"ldog_walk: report failed: {exc}", file=sys.stderr)
    print(f"output             {opts.out}")
    if result.success:
        return EXIT_OK
    return EXIT_NOT_REACHED if result.outcome in ("fell", "time_limit") else EXIT_RUN_ERROR
