"""``ldog_experiment``: the paper's Sec. V experiments, in-process, resumable, in parallel.

Subcommands: ``table1`` (12 controllers x unperceived obstacle heights, Table I),
``terrains`` (the realistic courses), ``mismatch`` (controller model with mass/inertia
and COM errors), ``push`` (lateral pushes), ``tracking`` (Fig. 5), ``merge`` (join the
result folders of shards). Settings: ``config/experiments.yaml``; docs/results.md "Experiments with servo: host".
``--video TRIAL_ID`` renders that trial's walk to ``OUT/videos/TRIAL_ID.mp4`` after the sweep.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
from dataclasses import replace
from pathlib import Path

from ldog_control.control_law import VARIANT_NAMES
from ldog_tools.experiments import experiment_tables as tables
from ldog_tools.experiments.experiment_config import ExperimentConfig, check_controllers, check_count, check_heights
from ldog_tools.experiments.experiment_runner import RunSummary, Shard, load_results, run_trials
from ldog_tools.experiments.experiment_trials import EXPERIMENTS, RUNNERS, TRIALS_DIR, Trial, check_runner
from msg_defs.errors import ConfigError, LdogError
from msg_defs.params import parse_key_values
from msg_defs.servo_command import SERVO_SETTINGS

DEFAULT_OUT = Path("runs") / "experiments"
VIDEOS_DIR = "videos"
ROS_BAG_RUNNERS = ("composed", "processes")
"""Runners whose trials keep an MCAP bag (runs/<id>/bag) the video is rendered from."""
EXIT_TRIAL_ERROR = 1
EXIT_BAD_INPUT = 2
QUICK_TRIALS = 1
QUICK_AXIS = 2
"""``--quick`` outside table1: the first this-many entries of each swept axis (every this-many-th
model-error level, so that the extremes and 0 stay), one trial."""
VIDEO_IDS_SHOWN = 5
"""An unknown ``--video`` id is answered with this many of the sweep's trial ids."""


def _list(text: str, name: str, cast=str) -> tuple:
    try:
        items = tuple(cast(x.strip()) for x in text.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"{name} {text!r} must be a comma-separated list") from None
    if not items:
        raise ConfigError(f"{name} {text!r} is empty")
    return items


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0,1,2"`` or ``"0-9"`` (inclusive) or a mix, e.g. ``"0-2,7"``."""
    seeds: list[int] = []
    for part in _list(text, "--seeds"):
        lo, _, hi = part.partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise ConfigError(f"--seeds {text!r}: {part!r} is not an integer or a range A-B") from None
        if a < 0 or b < a:
            raise ConfigError(f"--seeds {text!r}: {part!r} must be >= 0 and ascending")
        seeds.extend(range(a, b + 1))
    return tuple(dict.fromkeys(seeds))


def parse_controllers(text: str) -> tuple[str, ...]:
    return VARIANT_NAMES if text == "all" else check_controllers("--controllers", _list(text, "--controllers"))


def _seeds(args: argparse.Namespace, default_trials: int, first: int = 0) -> tuple[int, ...]:
    if args.seeds and args.trials is not None:
        raise ConfigError("give --trials or --seeds, not both")
    if args.seeds:
        return parse_seeds(args.seeds)
    n = check_count("--trials", QUICK_TRIALS if args.quick else args.trials or default_trials)
    return tuple(range(first, first + n))


def _pick(args: argparse.Namespace, default: tuple) -> tuple:
    return default[:QUICK_AXIS] if args.quick else default


def build_trials(cmd: str, args: argparse.Namespace, cfg: ExperimentConfig) -> list[Trial]:
    """The trial list of a subcommand (its order defines the shards)."""
    if cmd == "table1":
        s = cfg.table1
        heights = cfg.quick.heights_cm if args.quick else s.heights_cm
        ctrls = cfg.quick.controllers if args.quick else VARIANT_NAMES
        if args.heights:
            heights = check_heights("--heights", _list(args.heights, "--heights", float))
        ctrls = parse_controllers(args.controllers) if args.controllers else ctrls
        seeds = _seeds(args, cfg.quick.trials if args.quick else s.trials, s.first_seed)
        return [Trial("table1", c, seed, height_cm=float(h)) for c in ctrls for h in heights for seed in seeds]
    s = getattr(cfg, cmd)
    ctrls = parse_controllers(args.controllers) if args.controllers else _pick(args, s.controllers)
    seeds = _seeds(args, s.trials)
    if cmd == "terrains":
        return [Trial(cmd, c, seed, course=k) for c in ctrls for k in _pick(args, s.courses) for seed in seeds]
    if cmd == "mismatch":
        levels = s.levels[::QUICK_AXIS] if args.quick else s.levels
        return [Trial(cmd, c, seed, height_cm=float(s.height_cm), model_error=float(e), com_offset_x=float(d))
                for c in ctrls for e in levels for d in _pick(args, s.com_offsets_x) for seed in seeds]
    return [Trial(cmd, c, seed, push_impulse=float(j)) for c in ctrls for j in _pick(args, s.impulses)
            for seed in seeds]


def write_tables(experiment: str, results: list[dict], out: Path) -> list[Path]:
    """Every table of one experiment from its results; the files written."""
    rows = [tables.trial_row(r) for r in results if r["spec"]["trial"]["experiment"] == experiment]
    if not rows:
        return []
    tables.write_trials_csv(rows, out, f"{experiment}_trials")
    getattr(tables, experiment)(rows, out)
    return [out / f"{experiment}.md"]


def _report(cmd: str, summary: RunSummary, out: Path, shard: Shard) -> int:
    walls = [r["wall_s"] for r in summary.results]
    print(f"{cmd}: {len(summary.results)} trials ({summary.computed} computed, {summary.kept} kept, "
          f"{len(summary.failed)} failed) in {summary.wall_s:.1f} s wall"
          + (f"; per trial median {statistics.median(walls):.1f} s, max {max(walls):.1f} s" if walls else ""))
    for line in summary.failed:
        print(f"trial failed: {line}", file=sys.stderr)
    if shard.count > 1:
        print(f"shard {shard.index}/{shard.count} done; join the shards with: ldog_experiment merge DIR... --out OUT")
        return EXIT_TRIAL_ERROR if summary.failed else 0
    for md in write_tables(cmd, summary.results, out):
        print(md.read_text())
    return EXIT_TRIAL_ERROR if summary.failed else 0


def _video_trial(trial_id: str, trials: list[Trial]) -> Trial:
    """The trial named ``trial_id`` in ``trials``; ConfigError naming some valid ids otherwise."""
    for trial in trials:
        if trial.trial_id == trial_id:
            return trial
    shown = ", ".join(t.trial_id for t in trials[:VIDEO_IDS_SHOWN])
    more = f" and {len(trials) - VIDEO_IDS_SHOWN} more" if len(trials) > VIDEO_IDS_SHOWN else ""
    raise ConfigError(f"--video {trial_id!r} is not a trial of this sweep; its trials: {shown}{more}")


def render_trial_video(trial: Trial, result: dict, cfg: ExperimentConfig, out: Path, options=None):
    """``out/videos/<id>.mp4`` of a finished trial (a ``video.VideoResult``): from its MCAP bag when a ROS
    runner kept one; an in-process trial's arrays (bags/<id>.npz) hold no plan and only the measured
    state, so that trial is run again in process (deterministic: the same spec, the same walk)."""
    from ldog_sim.sim_config import SimConfig
    from ldog_tools.analysis import video
    from ldog_tools.experiments.experiment_trials import trial_spec, walk_inprocess

    options = options or video.VideoOptions()
    dest = out / VIDEOS_DIR / f"{trial.trial_id}.mp4"
    if result.get("runner") in ROS_BAG_RUNNERS and result.get("bag"):
        from ldog_tools.analysis.report import load_run

        bag = out / result["bag"]
        return video.render_video(video.scene_from_run(load_run(bag), bag.parent), dest, options)
    spec = trial_spec(trial, cfg)
    rec = walk_inprocess(spec)
    if rec.outcome != result.get("outcome") or len(rec.t) != result.get("ticks"):
        print(f"ldog_experiment: warning: the re-run of {trial.trial_id} ended {rec.outcome} after {len(rec.t)} "
              f"ticks, the stored result {result.get('outcome')} after {result.get('ticks')}", file=sys.stderr)
    scene = video.scene_from_record(rec, SimConfig(**spec["sim"]), trial.controller, spec.get("servo"))
    return video.render_video(scene, dest, options)


def cmd_run(cmd: str, args: argparse.Namespace, cfg: ExperimentConfig) -> int:
    trials = build_trials(cmd, args, cfg)
    shard = Shard.parse(args.shard) if args.shard else Shard()
    jobs = check_count("--jobs", args.jobs, 1, 1024)
    runner = check_runner(args.runner, cmd)
    wanted = _video_trial(args.video, shard.select(trials)) if args.video else None
    summary = run_trials(trials, cfg, args.out, jobs=jobs, bags=not args.no_bags, shard=shard, runner=runner)
    code = _report(cmd, summary, args.out, shard)
    if wanted is not None:
        result = next((r for r in summary.results if r["id"] == wanted.trial_id), None)
        if result is None:
            print(f"ldog_experiment: no video: trial {wanted.trial_id} has no result", file=sys.stderr)
            return EXIT_TRIAL_ERROR
        rendered = render_trial_video(wanted, result, cfg, args.out)
        print(f"video: {rendered.path} ({rendered.frames} frames, {rendered.wall_time:.0f} s to render)")
    return code


def cmd_tracking(args: argparse.Namespace, cfg: ExperimentConfig) -> int:
    from ldog_tools.experiments.experiment_tracking import load_bag, write_tracking
    from ldog_tools.experiments.experiment_trials import run_trial

    s = cfg.tracking
    joint = args.joint or s.joint
    if args.bag:
        arrays, title = load_bag(Path(args.bag)), f"{Path(args.bag).stem}: {joint}"
    else:
        controller = args.controller or s.controller
        check_controllers("--controller", (controller,))
        trial = Trial("table1", controller, args.seed, height_cm=float(s.height_cm))
        result = run_trial(trial, cfg, args.out, bags=True)
        arrays, title = load_bag(args.out / result["bag"]), f"{controller}, {result['outcome']}: {joint}"
    numbers = write_tracking(arrays, joint, args.out, title)
    print(f"tracking: feed-forward share {numbers['feedforward_share']:.3f} (all joints), "
          f"{numbers['feedforward_share_joint']:.3f} ({joint}); {joint} RMS error "
          f"{numbers['tracking_error_rms_rad']:.4f} rad; wrote {args.out / 'tracking.png'}")
    return 0


def cmd_merge(args: argparse.Namespace) -> int:
    dirs = [Path(d) for d in args.dirs]
    results = load_results(dirs)
    dest = args.out / TRIALS_DIR
    dest.mkdir(parents=True, exist_ok=True)
    for d in dirs:
        for path in sorted((d / TRIALS_DIR).glob("*.json")):
            if not (dest / path.name).exists() and path.resolve() != (dest / path.name).resolve():
                shutil.copy2(path, dest / path.name)
    kinds = sorted({r["spec"]["trial"]["experiment"] for r in results})
    print(f"merge: {len(results)} trials from {len(dirs)} folders ({', '.join(kinds) or 'none'}) into {args.out}")
    for kind in kinds:
        for md in write_tables(kind, results, args.out):
            print(md.read_text())
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ldog_experiment", description=__doc__.splitlines()[0])
    p.add_argument("--config", help="experiment settings (default config/experiments.yaml)")
    sub = p.add_subparsers(dest="cmd", required=True)
    for cmd in EXPERIMENTS:
        s = sub.add_parser(cmd, help=f"run the {cmd} experiment")
        if cmd == "table1":
            s.add_argument("--heights", help="unperceived obstacle heights in cm, e.g. 1,2,3 (default 1..7)")
            s.add_argument("--swing-clearance", type=float, metavar="M",
                           help="swing clearance of the walks, m (default: experiments.yaml table1.swing_clearance)")
        s.add_argument("--controllers", help="all, or a comma-separated list such as HG-PD,LG-F/ID")
        s.add_argument("--trials", type=int, help="trials (seeds 0..N-1) per cell")
        s.add_argument("--seeds", help="explicit seeds instead of --trials: 0,1,2 or 0-9")
        s.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes (default: cores)")
        s.add_argument("--out", type=Path, default=DEFAULT_OUT / cmd, help="result folder (default %(default)s)")
        s.add_argument("--shard", help="K/N: run every N-th trial from the K-th (K from 0), for job arrays")
        s.add_argument("--no-bags", action="store_true", help="do not keep each trial's arrays (bags/*.npz)")
        s.add_argument("--quick", action="store_true", help="the small preset (table1: 3 controllers x 3 heights)")
        s.add_argument("--sim-param", action="append", default=[], metavar="KEY=VALUE",
                       help="a further config/sim.yaml key for every trial, e.g. joint_damping=0.02 (repeatable)")
        s.add_argument("--servo", choices=SERVO_SETTINGS,
                       help="servo setting of every trial: onboard (100 Hz host, the sim's servo) or host "
                            "(torque every 2 ms); default experiments.yaml trial.servo")
        s.add_argument("--video", metavar="TRIAL_ID",
                       help=f"after the sweep, render this trial's walk to OUT/{VIDEOS_DIR}/TRIAL_ID.mp4 "
                            "(ids as in OUT/trials/, e.g. table1_LG-FID_h3_s0)")
        s.add_argument("--runner", default="inprocess", choices=RUNNERS,
                       help="inprocess (no ROS, fastest), composed (ROS nodes in one process) or processes "
                            "(each node its own process, own ROS_DOMAIN_ID); the ROS runners record MCAP bags")
    t = sub.add_parser("tracking", help="Fig. 5: knee desired vs actual, command feed-forward vs feedback")
    t.add_argument("--bag", help="an experiment bag (.npz) to plot instead of running a walk")
    t.add_argument("--controller", help="controller of the walk (default from the config)")
    t.add_argument("--joint", help="joint to plot, e.g. lf_knee")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--servo", choices=SERVO_SETTINGS, help="servo setting (default experiments.yaml trial.servo)")
    t.add_argument("--out", type=Path, default=DEFAULT_OUT / "tracking")
    m = sub.add_parser("merge", help="join result folders (shards) and write their tables")
    m.add_argument("dirs", nargs="+", help="result folders (each with trials/)")
    m.add_argument("--out", type=Path, required=True)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        cfg = ExperimentConfig.load(args.config)
        if getattr(args, "sim_param", None):
            cfg = replace(cfg, sim=cfg.sim.with_params(parse_key_values(args.sim_param, "--sim-param")))
        if getattr(args, "servo", None) is not None:
            cfg = replace(cfg, trial=replace(cfg.trial, servo=args.servo))
        if getattr(args, "swing_clearance", None) is not None:
            cfg = replace(cfg, table1=replace(cfg.table1, swing_clearance=args.swing_clearance))
        if args.cmd == "merge":
            return cmd_merge(args)
        if args.cmd == "tracking":
            return cmd_tracking(args, cfg)
        return cmd_run(args.cmd, args, cfg)
    except LdogError as exc:
        print(f"ldog_experiment: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("\nldog_experiment: interrupted; finished trials are kept, re-run to resume", file=sys.stderr)
        return EXIT_TRIAL_ERROR


if __name__ == "__main__":
    sys.exit(main())
