"""``ldog_report RUN_DIR``: plots and ``summary.md`` of a walk, computed from its bag only.

Plots: top view (footholds, support diagonals, planned vs actual COG), a knee joint's
desired vs actual angle with its motor command split into feed-forward and feedback
(paper Fig. 5; with the split the sim's servo applied, feed-forward, PD and force, when the
bag's SimStatus carries it), predicted vs measured vertical foot forces, base height and orientation.
Numbers: distance, time, fall, foothold error at touch-down, minimum stability margin,
missed ticks, messages recorded; the bring-up's ``result.json`` adds loop speed.
Video: ``walk.mp4`` (``ldog_tools.analysis.video``), unless ``--no-video``.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ldog_tools.recording.bag import BagError, BagReader
from msg_defs import contract, convert
from msg_defs.errors import LdogError, MessageError

KNEE_JOINT = "lf_knee"
PLOT_DPI = 110
BAG_DIR = "bag"
EXIT_OK, EXIT_VIDEO_FAILED, EXIT_ERROR = 0, 1, 2
"""``ldog_report``: all written; the report written but not its video; nothing written (bad run folder)."""


@dataclass
class RunData:
    """The arrays of one run (robot-state ticks; diagnostics aligned by tick)."""

    tick: np.ndarray
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    forces: np.ndarray
    truth_pos: np.ndarray
    truth_quat: np.ndarray
    truth_t: np.ndarray
    fallen: bool
    missed: int
    rejected: int
    diag: dict[str, np.ndarray] = field(default_factory=dict)
    servo: dict[str, np.ndarray] = field(default_factory=dict)
    """The servo's split per SimStatus tick: ``t`` (s) and SERVO_SPLIT's arrays (ticks × 12, N m);
    empty if the bag's SimStatus has none (recorded before the servo split was published)."""
    plan: object | None = None
    plan_start: float = 0.0
    plan_t: np.ndarray | None = None
    """The controller's plan time at each tick (diagnostics; ``t - plan_start`` where there are none)."""
    obstacle_contacts: list | None = None
    """(sim time, ((link, normal z), ...)) of each tick the robot touched an unperceived obstacle;
    None if the bag has no obstacle-contacts topic (recorded before it existed, or not recorded)."""
    counts: dict[str, int] = field(default_factory=dict)
    controller: str = ""
    """The controller variant its diagnostics name ("" if the bag has none)."""
    truncated: bool = False
    warnings: list[str] = field(default_factory=list)


DIAG_FIELDS = ("tau_total", "tau_feedforward", "tau_feedback_p", "tau_feedback_d", "tau_force", "q_desired")
SERVO_SPLIT = ("applied", "feedforward", "pd", "force")
"""Fields of ``convert.ServoSplit`` kept in ``RunData.servo``."""


def load_run(bag: Path) -> RunData:
    """Decode the topics the report needs; BagError if the bag cannot be read at all."""
    from ldog_common.plan_msg import plan_from_msg

    reader = BagReader(bag, require_metadata=False)
    types = reader.types
    state_rows, truth_rows, diag_rows, servo_rows = [], [], {}, []
    plan_times: dict[int, float] = {}  # the controller's plan clock by tick (it waits for late touch-downs)
    fallen, missed, rejected, plan, plan_start, variant = False, 0, 0, None, 0.0, ""
    fall_tick, fall_t = np.inf, np.inf  # the tick (and time) the sim declared the fall; inf: it did not
    contacts: dict[float, tuple] = {}  # by sim time
    skipped: list[str] = []
    wanted = [contract.TOPICS.robot_state, contract.TOPICS.sim_status, contract.TOPICS.controller_diagnostics,
              contract.TOPICS.obstacle_contacts, contract.TOPICS.plan]
    for m in reader.messages([t for t in wanted if t in types]):
        msg = reader.decode(m)
        if m.topic == contract.TOPICS.robot_state:
            ff = np.array(msg.foot_forces)
            state_rows.append((msg.tick, convert.seconds(msg.header.stamp), np.array(msg.q), np.array(msg.v),
                               ff.reshape(4, 3) if ff.size == 12 else np.zeros((4, 3))))
        elif m.topic == contract.TOPICS.sim_status:
            p, o = msg.base_pose_truth.position, msg.base_pose_truth.orientation
            truth_rows.append((convert.seconds(msg.header.stamp), (p.x, p.y, p.z), (o.x, o.y, o.z, o.w)))
            if msg.fallen and not fallen:
                fall_tick, fall_t = msg.tick, truth_rows[-1][0]
            fallen |= msg.fallen
            missed, rejected = msg.missed_commands, msg.rejected_commands
            try:
                split = convert.servo_split_from_msg(msg)
            except MessageError as exc:
                skipped.append(f"{m.topic} at tick {msg.tick}: servo split skipped: {exc}")
                split = None
            if split is not None:
                servo_rows.append((truth_rows[-1][0], *(getattr(split, f) for f in SERVO_SPLIT)))
        elif m.topic == contract.TOPICS.obstacle_contacts:
            if len(msg.links) != len(msg.normal_z):
                skipped.append(f"{m.topic} at tick {msg.tick}: {len(msg.links)} links but "
                               f"{len(msg.normal_z)} normals; message skipped")
                continue
            contacts[convert.seconds(msg.header.stamp)] = tuple(zip(msg.links, msg.normal_z, strict=True))
        elif m.topic == contract.TOPICS.controller_diagnostics:
            variant = variant or msg.variant
            plan_times[msg.tick] = msg.plan_time
            if len(msg.tau_feedforward) != len(contract.JOINT_NAMES):
                continue  # a safety-state tick (damping only): no terms to plot
            diag_rows[msg.tick] = (np.array(msg.stance, dtype=bool),
                                   np.array(msg.contact_forces_predicted).reshape(4, 3),
                                   *(np.array(getattr(msg, f)) for f in DIAG_FIELDS))
        else:
            plan, plan_start = plan_from_msg(msg)
    if not state_rows:
        raise BagError(f"{bag} holds no {contract.TOPICS.robot_state} messages")
    # keep the last state of each tick (tick 0 is repeated while the sim waits); a walk that fell ends at
    # the tick the fall was declared, however many ticks ran before its processes were stopped
    by_tick = {r[0]: r for r in state_rows if r[0] <= fall_tick}
    truth_rows = [r for r in truth_rows if r[0] <= fall_t]
    servo_rows = [r for r in servo_rows if r[0] <= fall_t]
    contacts = {t: c for t, c in contacts.items() if t <= fall_t}
    ticks = np.array(sorted(by_tick))
    rows = [by_tick[k] for k in ticks]
    diag = {}
    common = [k for k in ticks if k in diag_rows and k < fall_tick]  # the commands before the end
    if common:
        diag["tick"] = np.array(common)
        names = ("stance", "forces_predicted", *DIAG_FIELDS)
        for i, name in enumerate(names):
            diag[name] = np.array([diag_rows[k][i] for k in common])
    t = np.array([r[1] for r in rows])
    plan_t = np.array([plan_times.get(int(k), np.nan) for k in ticks])
    missing = np.isnan(plan_t)  # ticks without diagnostics: the plan's own clock
    plan_t[missing] = t[missing] - plan_start
    servo = {}
    if servo_rows:
        servo["t"] = np.array([r[0] for r in servo_rows])
        for i, name in enumerate(SERVO_SPLIT, start=1):
            servo[name] = np.array([r[i] for r in servo_rows])
    return RunData(
        tick=ticks, t=t, plan_t=plan_t, q=np.array([r[2] for r in rows]),
        v=np.array([r[3] for r in rows]), forces=np.array([r[4] for r in rows]),
        truth_pos=np.array([r[1] for r in truth_rows]).reshape(-1, 3),
        truth_quat=np.array([r[2] for r in truth_rows]).reshape(-1, 4),
        truth_t=np.array([r[0] for r in truth_rows]), fallen=fallen, missed=missed, rejected=rejected,
        diag=diag, servo=servo, plan=plan, plan_start=plan_start,
        obstacle_contacts=sorted(contacts.items()) if contract.TOPICS.obstacle_contacts in types else None,
        counts={k: v.count for k, v in reader.topics.items()}, controller=variant,
        truncated=reader.truncated, warnings=[*reader.warnings, *skipped])


@dataclass
class Report:
    summary_path: Path
    summary_lines: list[str]
    plots: list[Path]
    numbers: dict
    video: object | None = None
    """The ``video.VideoResult`` of ``walk.mp4``; None if no video was asked for or it failed."""
    video_error: str = ""


def _rpy(quat: np.ndarray) -> np.ndarray:
    x, y, z, w = quat.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.column_stack([roll, pitch, yaw])


def compute_numbers(run: RunData) -> dict:
    from ldog_common.robot_model import load_robot
    from ldog_sim.sim_config import SimConfig
    from ldog_tools.analysis.fall_trace import fall_trace
    from ldog_tools.analysis.metrics import feedforward_share, kinematics, plan_tracking_numbers
    from ldog_tools.analysis.obstacle_contacts import obstacle_numbers

    robot = load_robot()
    feet, com = kinematics(robot, run.q)
    out = {
        "distance_m": float(run.truth_pos[-1, 0] - run.truth_pos[0, 0]) if len(run.truth_pos) else 0.0,
        "sim_time_s": float(run.t[-1] - run.t[0]),
        "fell": bool(run.fallen), "missed_ticks": int(run.missed), "rejected_commands": int(run.rejected),
        "messages": int(sum(run.counts.values())), "bag_truncated": run.truncated,
    }
    plan_t = run.t - run.plan_start if run.plan_t is None else run.plan_t
    if run.plan is not None:
        out.update(plan_tracking_numbers(run.plan, plan_t, feet, com, run.forces, SimConfig().contact_threshold))
    if len(run.t) and run.obstacle_contacts is not None:
        out.update(obstacle_numbers(run.obstacle_contacts, run.plan, run.t, plan_t, run.fallen, float(run.t[-1])))
    if run.fallen and len(run.t):
        out["fall_trace"] = fall_trace(run.t, plan_t, run.plan, feet, com, run.forces, run.obstacle_contacts or [],
                                       SimConfig().contact_threshold)
    if "tau_feedforward" in run.diag:
        d = run.diag
        out["feedforward_share"] = feedforward_share(d["tau_feedforward"],
                                                     d["tau_feedback_p"] + d["tau_feedback_d"] + d["tau_force"])
    return out, feet, com


def _plots(run: RunData, feet: np.ndarray, com: np.ndarray, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    # top view
    fig, ax = plt.subplots(figsize=(12, 3.6))
    if run.plan is not None:
        from ldog_planner.markers import diagonal_segments

        segs = diagonal_segments(run.plan)
        for a, b in zip(segs[0::2], segs[1::2], strict=True):
            ax.plot([a[0], b[0]], [a[1], b[1]], color="0.8", lw=0.6)
        targets = np.array([s.target for s in run.plan.steps] or np.zeros((0, 3)))
        ax.plot(*run.plan.initial_footholds[:, :2].T, "s", color="tab:blue", ms=4, label="start footholds")
        if len(targets):
            ax.plot(targets[:, 0], targets[:, 1], "o", color="tab:blue", ms=4, mfc="none", label="planned footholds")
        ts = np.linspace(0, run.plan.duration, 400)
        cog = run.plan.cog.evaluate(ts)
        ax.plot(cog[:, 0], cog[:, 1], color="tab:orange", label="planned COG")
        for name, pts, mk in (("DCO", run.plan.dco, "x"), ("SI", run.plan.si, "^"), ("SO", run.plan.so, "v")):
            if len(pts):
                ax.plot(pts[:, 0], pts[:, 1], mk, ms=4, label=name)
    ax.plot(com[:, 0], com[:, 1], color="k", lw=1, label="actual COG")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, ncol=7, loc="upper center", bbox_to_anchor=(0.5, -0.6))  # below: the walk fills the axes
    ax.set_title("Top view (equal axes)")
    paths.append(_save(fig, out_dir / "top_view.png"))
    # knee tracking and command split (paper Fig. 5)
    j = contract.JOINT_NAMES.index(KNEE_JOINT)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    a1.plot(run.t, run.q[:, 7 + j], label="actual")
    if "q_desired" in run.diag:
        td = run.diag["tick"] * (run.t[1] - run.t[0] if len(run.t) > 1 else 0.002)
        a1.plot(td, run.diag["q_desired"][:, j], "--", label="desired")
        a2.plot(td, run.diag["tau_total"][:, j], color="k", lw=0.8, label="total")
        a2.plot(td, run.diag["tau_feedforward"][:, j], label="feed-forward (ID)")
        fb = run.diag["tau_feedback_p"][:, j] + run.diag["tau_feedback_d"][:, j] + run.diag["tau_force"][:, j]
        a2.plot(td, fb, label="feedback (PD + force)")
    if run.servo:
        sv = run.servo
        a2.plot(sv["t"], sv["applied"][:, j], color="0.4", lw=0.8, ls=":", label="servo: applied")
        for name, label in (("feedforward", "servo: feed-forward"), ("pd", "servo: PD"), ("force", "servo: force")):
            a2.plot(sv["t"], sv[name][:, j], lw=0.8, ls="--", label=label)
    a1.set_ylabel(f"{KNEE_JOINT} (rad)")
    a1.legend(fontsize=8)
    a2.set_ylabel("command (N m)")
    a2.set_xlabel("t (s)")
    if a2.get_legend_handles_labels()[0]:  # a bag without diagnostics or servo split has nothing to plot here
        a2.legend(fontsize=8)
    paths.append(_save(fig, out_dir / "knee_tracking.png"))
    # forces
    fig, axs = plt.subplots(4, 1, figsize=(9, 7), sharex=True)
    for i, leg in enumerate(contract.LEGS):
        axs[i].plot(run.t, run.forces[:, i, 2], lw=0.8, label="measured")
        if "forces_predicted" in run.diag:
            td = run.diag["tick"] * (run.t[1] - run.t[0] if len(run.t) > 1 else 0.002)
            axs[i].plot(td, run.diag["forces_predicted"][:, i, 2], lw=0.8, label="predicted (eq. 7)")
        axs[i].set_ylabel(f"{leg} F_z (N)")
    axs[0].legend(fontsize=8)
    axs[-1].set_xlabel("t (s)")
    paths.append(_save(fig, out_dir / "foot_forces.png"))
    # base
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    if len(run.truth_t):
        a1.plot(run.truth_t, run.truth_pos[:, 2])
        rpy = _rpy(run.truth_quat)
        for k, name in enumerate(("roll", "pitch", "yaw")):
            a2.plot(run.truth_t, rpy[:, k], label=name)
    a1.set_ylabel("base height (m)")
    a2.set_ylabel("orientation (rad)")
    a2.set_xlabel("t (s)")
    a2.legend(fontsize=8)
    paths.append(_save(fig, out_dir / "base.png"))
    return paths


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=PLOT_DPI)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def _fmt(v) -> str:
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def write_report(run_dir: Path, video=None) -> Report:
    """Plots and summary.md of ``run_dir`` (with ``bag/``, optionally ``result.json``); with ``video``
    (``video.VideoOptions``) also ``walk.mp4``, whose failure is reported, not raised."""
    run_dir = Path(run_dir)
    bag = run_dir / BAG_DIR if (run_dir / BAG_DIR).is_dir() else run_dir
    run = load_run(bag)
    numbers, feet, com = compute_numbers(run)
    result_file = run_dir / "result.json"
    if result_file.is_file():
        res = json.loads(result_file.read_text())
        numbers.update({k: res[k] for k in ("outcome", "ticks_per_second", "real_time_factor", "wall_time")
                        if k in res})
        rs = res.get("record_stats", {})
        numbers["messages_dropped"] = rs.get("dropped", "n/a")
    plots = _plots(run, feet, com, run_dir)
    rendered, video_error = None, ""
    if video is not None:
        from ldog_tools.analysis.video import render_run

        try:
            rendered = render_run(run_dir, video, run=run)
        except (LdogError, OSError) as exc:  # ffmpeg's failures arrive as OSError
            video_error = f"{type(exc).__name__}: {exc}"
    shown = {k: (v["text"] if k == "fall_trace" else v) for k, v in numbers.items()}  # the trace as its line
    lines = [f"{k:28s} {_fmt(v)}" for k, v in shown.items()]
    md = ["# ldog walk summary", "", f"Bag: `{bag}`", "", "| quantity | value |", "|---|---|"]
    md += [f"| {k} | {_fmt(v)} |" for k, v in shown.items()]
    if rendered is not None:
        md += ["", f"Video: [{rendered.path.name}]({rendered.path.name}) ({rendered.frames} frames)"]
        md += [f"- {w}" for w in rendered.warnings]
    elif video_error:
        md += ["", f"Video failed: {video_error}"]
    md += ["", *[f"![{p.stem}]({p.name})" for p in plots]]
    if run.warnings:
        md += ["", "Bag warnings:", *[f"- {w}" for w in run.warnings]]
    path = run_dir / "summary.md"
    path.write_text("\n".join(md) + "\n")
    (run_dir / "summary.json").write_text(json.dumps(numbers, indent=2))
    return Report(path, lines, plots, numbers, rendered, video_error)


def video_lines(report: Report) -> list[str]:
    """What the command-line tools print about the report's video."""
    v = report.video
    if v is not None:
        return [f"video              {v.path} ({v.frames} frames, {v.wall_time:.0f} s to render, "
                f"{v.seconds_per_sim_second:.2f} s per sim second)", *[f"video note         {w}" for w in v.warnings]]
    return [f"video failed       {report.video_error}"] if report.video_error else []


def main(argv: list[str] | None = None) -> int:
    from ldog_tools.analysis.video import VIDEO_FILE, add_video_arguments, options_from_args

    ap = argparse.ArgumentParser(prog="ldog_report", description="Plots, summary and video of a recorded walk.")
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--no-video", action="store_true", help=f"do not render {VIDEO_FILE}")
    add_video_arguments(ap)
    a = ap.parse_args(argv)
    try:
        video = None if a.no_video else options_from_args(a)
        report = write_report(a.run_dir, video)
    except LdogError as exc:
        print(f"ldog_report: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    print("\n".join([*report.summary_lines, *video_lines(report)]))
    print(f"wrote {report.summary_path} and {len(report.plots)} plots")
    return EXIT_VIDEO_FAILED if report.video_error else EXIT_OK
