"""Running a list of trials: shard selection, resume, worker processes, progress with ETA.

A trial whose result file exists with the same spec is kept and not run again; the
others run in ``jobs`` worker processes (in this process when ``jobs`` is 1). Each
worker writes its own result file, so an interrupted sweep loses at most the trials in
flight, and shards of one sweep can run on different machines (``--shard K/N``: every
N-th trial from the K-th, K counted from 0 as in a SLURM array ``--array=0-(N-1)``).
In-process trials that differ only in the obstacle's height run as one group, which walks
their common approach once (``shared_prefix``); a group is one job of the pool.
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from ldog_tools.experiments.experiment_config import ExperimentConfig
from ldog_tools.experiments.experiment_trials import Trial, load_result, result_path, same_spec, trial_spec
from ldog_tools.experiments.shared_prefix import run_trial_group, share_groups
from msg_defs.errors import ConfigError

SECONDS_PER_MINUTE = 60


@dataclass(frozen=True)
class Shard:
    index: int = 0
    count: int = 1

    @staticmethod
    def parse(text: str) -> Shard:
        """``"K/N"`` with 0 <= K < N."""
        try:
            k, n = (int(x) for x in text.split("/"))
        except ValueError:
            raise ConfigError(f"--shard {text!r} must be K/N with integers 0 <= K < N, e.g. 0/4") from None
        if not (n >= 1 and 0 <= k < n):
            raise ConfigError(f"--shard {text!r}: K must be in [0, {n - 1}] and N >= 1")
        return Shard(k, n)

    def select(self, trials: list[Trial]) -> list[Trial]:
        return [t for i, t in enumerate(trials) if i % self.count == self.index]


@dataclass
class RunSummary:
    """What a run did: results of every trial of the shard, and how many were computed or kept."""

    results: list[dict] = field(default_factory=list)
    computed: int = 0
    kept: int = 0
    failed: list[str] = field(default_factory=list)
    wall_s: float = 0.0


def _failed(group: list[Trial], exc: BaseException) -> dict[str, str]:
    """Every trial of ``group`` failed with ``exc``: trial id -> its error message."""
    return {t.trial_id: f"{type(exc).__name__}: {exc}" for t in group}


def _clock(seconds: float) -> str:
    m, s = divmod(round(seconds), SECONDS_PER_MINUTE)
    return f"{m}:{s:02d}"


class Progress:
    """One line per finished trial on ``stream`` (rewritten in place on a terminal), with an ETA."""

    def __init__(self, total: int, kept: int, jobs: int, stream: TextIO = sys.stderr) -> None:
        self.total, self.kept, self.jobs, self.stream = total, kept, jobs, stream
        self.done = 0
        self.t0 = time.perf_counter()
        self.tty = stream.isatty()

    def update(self, result: dict | None, trial: Trial) -> None:
        self.done += 1
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / self.done * (self.total - self.done)
        what = (f"{result['outcome']} {result['numbers'].get('distance_m', 0.0):.2f} m, {result['wall_s']:.1f} s"
                if result else "ERROR")
        line = (f"[{self.done}/{self.total} run, {self.kept} kept] {_clock(elapsed)} elapsed, ETA {_clock(eta)}; "
                f"{trial.trial_id}: {what}")
        self.stream.write(("\r\x1b[K" + line) if self.tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.done:
            self.stream.write("\n")


def run_trials(trials: list[Trial], cfg: ExperimentConfig, out: Path, jobs: int = 1, bags: bool = True,
               shard: Shard = Shard(), stream: TextIO = sys.stderr, runner: str = "inprocess") -> RunSummary:
    """Run the shard's unfinished trials; every trial's result (kept or new) in ``summary.results``."""
    t0 = time.perf_counter()
    summary = RunSummary()
    pending: list[Trial] = []
    by_id: dict[str, dict] = {}
    mine = shard.select(trials)
    for trial in mine:
        stored = load_result(result_path(out, trial))
        if same_spec(stored, trial_spec(trial, cfg)):
            by_id[trial.trial_id] = stored
            summary.kept += 1
        else:
            pending.append(trial)
    progress = Progress(len(pending), summary.kept, jobs, stream)

    def finish(trial: Trial, result: dict | None, error: str = "") -> None:
        if result is None:
            summary.failed.append(f"{trial.trial_id}: {error}")
        else:
            by_id[trial.trial_id] = result
            summary.computed += 1
        progress.update(result, trial)

    def finish_group(group: list[Trial], results: dict[str, dict | str]) -> None:
        for trial in group:
            got = results.get(trial.trial_id, "no result")
            finish(trial, got if isinstance(got, dict) else None, "" if isinstance(got, dict) else got)

    groups = share_groups(pending, cfg, runner)
    if jobs <= 1 or len(groups) <= 1:
        for group in groups:
            try:
                finish_group(group, run_trial_group(group, cfg, out, bags, runner))
            except Exception as exc:  # a broken trial must not stop the sweep; it is reported
                finish_group(group, _failed(group, exc))
    else:
        with ProcessPoolExecutor(max_workers=min(jobs, len(groups))) as pool:
            futures = {pool.submit(run_trial_group, g, cfg, out, bags, runner): g for g in groups}
            remaining = set(futures)
            while remaining:
                done, remaining = wait(remaining, return_when=FIRST_COMPLETED)
                for fut in done:
                    exc = fut.exception()
                    group = futures[fut]
                    finish_group(group, _failed(group, exc) if exc else fut.result())
    progress.close()
    summary.results = [by_id[t.trial_id] for t in mine if t.trial_id in by_id]
    summary.wall_s = time.perf_counter() - t0
    return summary


def load_results(dirs: list[Path]) -> list[dict]:
    """Every result file under ``DIR/trials`` of each directory (first one wins for a repeated id)."""
    from ldog_tools.experiments.experiment_trials import TRIALS_DIR

    seen: dict[str, dict] = {}
    for d in dirs:
        if not (d / TRIALS_DIR).is_dir():
            raise ConfigError(f"{d} holds no {TRIALS_DIR}/ folder of trial results")
        for path in sorted((d / TRIALS_DIR).glob("*.json")):
            result = load_result(path)
            if result is not None and "id" in result:
                seen.setdefault(result["id"], result)
    return list(seen.values())
