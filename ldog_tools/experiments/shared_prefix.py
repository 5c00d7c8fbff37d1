"""Trials that differ only in the obstacle's height share the walk up to its reveal.

With ``SimConfig.obstacle_reveal_distance`` > 0 the box enters the physics world only when a
robot link first comes that close to its reveal volume (its footprint up to 10 cm, whatever
its height), and until then nothing the simulator or controller computes depends on the
height. So the trials of one controller and seed at several heights are the same walk up to
that tick. ``run_trial_group`` walks it once; at the reveal it forks one child process per
height but the last (copy-on-write: the PyBullet world, controller and noise streams are
copied whole), each child sets its height, finishes its walk and writes its result file;
the children run one after another, then the parent finishes the last height. Every
trial's result is that of its own walk run alone (``test_shared_prefix`` checks the
numbers for equality). A walk that ends before the reveal (a fall on the approach) is the
result of every height. Without ``os.fork`` the trials run one by one.
"""

from __future__ import annotations

import gc
import json
import os
import sys
import time
import traceback
from pathlib import Path

from ldog_tools.experiments.experiment_config import ExperimentConfig
from ldog_tools.experiments.experiment_trials import (
    Trial,
    load_result,
    result_path,
    run_trial,
    same_spec,
    trial_spec,
    walk_inprocess,
    write_inprocess_result,
)

HEIGHT_KEYS = (("sim", "obstacle_height"), ("trial", "height_cm"))
"""The spec entries in which the trials of a group differ."""
CHILD_FAILED = 1


def group_key(spec: dict) -> str | None:
    """What trials must share to share a prefix (their spec but the height); None: it cannot be shared."""
    sim = spec["sim"]
    if not (sim["obstacle_reveal_distance"] > 0 and sim["obstacle_height"] > 0):
        return None
    rest = json.loads(json.dumps(spec))
    for section, key in HEIGHT_KEYS:
        del rest[section][key]
    return json.dumps(rest, sort_keys=True)


def share_groups(trials: list[Trial], cfg: ExperimentConfig, runner: str) -> list[list[Trial]]:
    """``trials`` in groups that can share a prefix (in-process runs only), in order of first appearance."""
    groups: dict[str, list[Trial]] = {}
    out: list[list[Trial]] = []
    for trial in trials:
        key = group_key(trial_spec(trial, cfg)) if runner == "inprocess" and hasattr(os, "fork") else None
        if key is None:
            out.append([trial])
        elif key in groups:
            groups[key].append(trial)
        else:
            groups[key] = [trial]
            out.append(groups[key])
    return out


class HeightBranches:
    """The ``on_reveal`` hook of a group's walk: forks a child per height but the last, one at a time."""

    def __init__(self, heights_m: list[float]) -> None:
        self.t0 = time.perf_counter()
        self.heights = heights_m
        self.index = len(heights_m) - 1
        """Which height this process walks on (the parent: the last)."""
        self.child = False
        self.prefix_wall = 0.0
        self.branch_start = 0.0
        self.exit_codes: dict[int, int] = {}

    def __call__(self, sim) -> None:
        self.prefix_wall = time.perf_counter() - self.t0
        gc.freeze()  # the children's collector then leaves the shared heap's pages alone (no copies)
        for i, height in enumerate(self.heights[:-1]):
            sys.stdout.flush()
            sys.stderr.flush()
            self.branch_start = time.perf_counter()
            pid = os.fork()
            if pid == 0:
                self.index, self.child = i, True
                sim.set_obstacle_height(height)
                return
            _, status = os.waitpid(pid, 0)
            self.exit_codes[i] = os.waitstatus_to_exitcode(status)
        gc.unfreeze()
        self.branch_start = time.perf_counter()
        sim.set_obstacle_height(self.heights[-1])

    def wall(self) -> float:
        """Wall time of this process's trial: the shared prefix plus its own branch."""
        if not self.prefix_wall:
            return time.perf_counter() - self.t0
        return self.prefix_wall + time.perf_counter() - self.branch_start


def run_trial_group(group: list[Trial], cfg: ExperimentConfig, out: Path, bags: bool,
                    runner: str = "inprocess") -> dict[str, dict | str]:
    """Run a ``share_groups`` group (a single trial: ``run_trial``); trial id -> its result, or an error."""
    if len(group) == 1:
        return {group[0].trial_id: run_trial(group[0], cfg, out, bags, runner)}
    specs = [trial_spec(t, cfg) for t in group]
    branches = HeightBranches([s["sim"]["obstacle_height"] for s in specs])
    try:
        rec = walk_inprocess(specs[-1], on_reveal=branches)
        i = branches.index
        extra = {"shared_prefix": {"trials": len(group), "ticks": rec.obstacle_revealed_tick}}
        write_inprocess_result(out, group[i], specs[i], rec, branches.wall(), bags, extra)
    except BaseException:
        if branches.child:
            traceback.print_exc()
            os._exit(CHILD_FAILED)
        raise
    if branches.child:
        os._exit(0)
    results: dict[str, dict | str] = {}
    for i, (trial, spec) in enumerate(zip(group, specs, strict=True)):
        if rec.obstacle_revealed_tick is None and i != len(group) - 1:  # ended before the reveal: one walk
            write_inprocess_result(out, trial, spec, rec, branches.wall(), bags,
                                   {"shared_prefix": {"trials": len(group), "ticks": None}})
        stored = load_result(result_path(out, trial))
        results[trial.trial_id] = stored if same_spec(stored, spec) else \
            f"its branch process exited with code {branches.exit_codes.get(i)}"
    return results

