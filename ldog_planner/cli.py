"""``ldog_plan``: plan a crawl offline and write plan.json (and optionally a Fig.-3-like plot).

Bad input prints one line naming the value and the valid range on stderr and exits with 2;
a plan that cannot be made exits with 1. Output files are written whole or not at all.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from msg_defs.errors import ConfigError, PlanningError, check_range
from msg_defs.height_map import HeightMap
from msg_defs.resources import config_path, load_yaml

COURSES: tuple[str, ...] = ("flat", "steps", "gap", "slope", "barrier", "rocks", "round_rocks", "logs")
EXIT_BAD_INPUT = 2
EXIT_NO_PLAN = 1
DEFAULT_GOAL_DISTANCE = 1.0
"""Goal (m) straight ahead of the start when --goal is not given."""
DEFAULT_START = (0.0, 0.0, 0.0)
MAP_RESOLUTION = 0.01


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error message (exit code 2)."""

    def error(self, message: str):  # type: ignore[override]
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="ldog_plan", description=__doc__.splitlines()[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--course", help=f"named course: {', '.join(COURSES)}")
    src.add_argument("--map", type=Path, help="height map JSON (HeightMap.to_dict layout)")
    p.add_argument("--vx", type=float, help="average forward COG velocity v_x (m/s)")
    p.add_argument("--step-length", type=float, help="nominal step length (m)")
    p.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"), help="goal position (m)")
    p.add_argument("--start", type=float, nargs=3, metavar=("X", "Y", "YAW"), default=DEFAULT_START)
    p.add_argument("--planner", default="line", help="line (paper Sec. IV.B) or polygon (baseline)")
    p.add_argument("--out", type=Path, required=True, help="output plan.json")
    p.add_argument("--plot", type=Path, help="output picture (PNG)")
    return p


def _atomic_write(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _load_map(args) -> HeightMap:
    if args.map is not None:
        try:
            return HeightMap.from_dict(json.loads(args.map.read_text()))
        except (OSError, json.JSONDecodeError) as exc:
            raise ConfigError(f"--map {args.map}: cannot read a height map JSON: {exc}") from exc
    from msg_defs.errors import check_choice

    check_choice("--course", args.course, COURSES)
    from ldog_common.terrain import course_height_map

    return course_height_map(args.course, MAP_RESOLUTION)


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed one usage line
        return int(exc.code or 0)
    from ldog_planner.plan import PLANNERS, PlannerParams, make_plan

    try:
        from msg_defs.errors import check_choice

        check_choice("--planner", args.planner, PLANNERS)
        from ldog_planner.node_keys import planner_section

        params = planner_section(load_yaml(config_path("planner"))["ldog_planner"]["ros__parameters"])
        if args.vx is not None:
            params["v_x"] = check_range("--vx", args.vx, 0.0, 0.5, low_open=True)
        if args.step_length is not None:
            params["step_length"] = check_range("--step-length", args.step_length, 0.0, 0.2, low_open=True)
        planner_params = PlannerParams.from_params(params)
        hm = _load_map(args)
        goal = tuple(args.goal) if args.goal else (args.start[0] + DEFAULT_GOAL_DISTANCE, args.start[1])
        for name, v in zip(("--goal X", "--goal Y"), goal, strict=True):
            check_range(name, v)
    except ConfigError as exc:
        print(f"ldog_plan: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        plan = make_plan(hm, tuple(args.start), goal, planner_params, args.planner)
    except (PlanningError, ConfigError) as exc:
        print(f"ldog_plan: no plan: {exc}", file=sys.stderr)
        return EXIT_NO_PLAN
    text = plan.to_json()
    if args.plot is not None:  # the picture first: a failure leaves no plan.json behind
        from ldog_planner.plot import plot_plan

        _atomic_write(args.plot, lambda tmp: plot_plan(plan, tmp, hm))
    _atomic_write(args.out, lambda tmp: Path(tmp).write_text(text))
    print(f"ldog_plan: {plan.planner} plan with {len(plan.steps)} steps, {plan.duration:.2f} s -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
