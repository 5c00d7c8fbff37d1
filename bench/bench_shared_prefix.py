"""Table I trials of one controller and seed at several heights: one shared walk to the reveal, or each alone.

``ldog_tools.experiments.shared_prefix.run_trial_group`` walks the approach once and forks at the tick the
box enters the world; the trials alone (``run_trial``) walk it once each. Both give the same
numbers (``test_shared_prefix``); this prints the CPU time of both, measured side by side in
one run, alternating (the order swaps each round), with their ratio, and the control ticks
each way computes. CPU time is the parent's plus its waited-for children's (``os.times``).
Run: ``.venv/bin/python bench/bench_shared_prefix.py [rounds]``.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
from pathlib import Path

from ldog_tools.experiments.experiment_config import ExperimentConfig
from ldog_tools.experiments.experiment_trials import Trial, run_trial
from ldog_tools.experiments.shared_prefix import run_trial_group

CONTROLLER = "HG-PD"
"""Falls over every box within ~7 s: a short benchmark."""
HEIGHTS_CM = (1.0, 3.0, 5.0, 7.0)
DEFAULT_ROUNDS = 2


def _cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def main(rounds: int = DEFAULT_ROUNDS) -> None:
    cfg = ExperimentConfig.load()
    trials = [Trial("table1", CONTROLLER, 0, height_cm=h) for h in HEIGHTS_CM]
    times: dict[str, list[float]] = {"shared": [], "alone": []}
    ticks: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            order = ("shared", "alone") if r % 2 == 0 else ("alone", "shared")
            for way in order:
                out = Path(tmp) / f"{way}{r}"
                c0 = _cpu()
                if way == "shared":
                    results = list(run_trial_group(trials, cfg, out, bags=False).values())
                    prefix = results[0]["shared_prefix"]["ticks"] or 0
                    ticks[way] = sum(res["ticks"] for res in results) - (len(results) - 1) * prefix
                else:
                    results = [run_trial(t, cfg, out, bags=False) for t in trials]
                    ticks[way] = sum(res["ticks"] for res in results)
                times[way].append(_cpu() - c0)
    med = {way: statistics.median(v) for way, v in times.items()}
    print(f"{CONTROLLER}, seed 0, boxes {', '.join(f'{h:g}' for h in HEIGHTS_CM)} cm; {rounds} rounds, median CPU s")
    for way in ("alone", "shared"):
        print(f"{way:8s} {med[way]:7.2f} s  {ticks[way]:6d} ticks computed")
    print(f"alone / shared = {med['alone'] / med['shared']:.2f} (ticks: {ticks['alone'] / ticks['shared']:.2f})")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_ROUNDS)
