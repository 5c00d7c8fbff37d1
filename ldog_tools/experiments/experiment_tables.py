"""Tables from trial results: Table I (JSON, CSV, Markdown like the paper's, PNG heat map),
and the terrains, model-mismatch and push summaries.

Foothold error: each trial's mean and max 3-D distance of a foot from its planned
foothold at the planned touch-down (``ldog_tools.analysis.metrics``), over the steps taken before
the trial ended; a cell's mean is the mean of its trials' means, its max the largest.
"""

from __future__ import annotations

import csv
import functools
import json
import math
from collections import Counter
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from ldog_control.control_law import VARIANT_NAMES
from ldog_planner.node_keys import default_start_delay

TABLE1_COLUMNS = ("controller", "height_cm", "trials", "passes", "foothold_error_mm_mean", "foothold_error_mm_max")
TRIAL_COLUMNS = ("id", "experiment", "controller", "course", "height_cm", "model_error", "com_offset_x",
                 "push_impulse", "seed", "outcome", "passed", "distance_m", "sim_time_s", "speed_mm_s",
                 "foothold_error_mm_mean", "foothold_error_mm_max", "feedforward_share", "obstacle_first_contact",
                 "obstacle_first_contact_s", "fall_after_contact_s", "failure_mode", "fall_trace", "ticks", "wall_s")
MM_PER_M = 1000.0
UNKNOWN_FAILURE_MODE = "unknown (no contact record)"
"""A fall whose trial has no obstacle-contact record (a bag recorded without ``/ldog/obstacle_contacts``)."""
PASS_CMAP = "RdYlGn"


def _mean(values: Iterable[float | None]) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else None


def _max(values: Iterable[float | None]) -> float | None:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.max(v)) if v else None


@functools.cache
def _start_delay() -> float:
    return default_start_delay()


def trial_row(result: dict) -> dict:
    """One flat row per trial (``trials.csv``); speed = distance / (sim time - the plan's start delay)."""
    t, n = result["spec"]["trial"], result["numbers"]
    walk_time = (n.get("sim_time_s") or 0.0) - _start_delay()
    speed = MM_PER_M * n.get("distance_m", 0.0) / walk_time if walk_time > 0 else None
    row = {"id": result["id"], **t, "outcome": result["outcome"], "passed": result["passed"], "speed_mm_s": speed,
           "ticks": result["ticks"], "wall_s": result["wall_s"]}
    row["fall_trace"] = (n.get("fall_trace") or {}).get("text")
    return {k: row[k] if k in row else n.get(k) for k in TRIAL_COLUMNS}  # the rest from the trial's numbers


def aggregate(rows: list[dict], keys: tuple[str, ...]) -> list[dict]:
    """Group trial rows by ``keys``: trials, passes, foothold errors, distance, speed, median wall time."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    out = []
    for key, g in groups.items():
        out.append({**dict(zip(keys, key, strict=True)), "trials": len(g), "passes": sum(bool(r["passed"]) for r in g),
                    "foothold_error_mm_mean": _mean(r["foothold_error_mm_mean"] for r in g),
                    "foothold_error_mm_max": _max(r["foothold_error_mm_max"] for r in g),
                    "distance_m_mean": _mean(r["distance_m"] for r in g),
                    "speed_mm_s_mean": _mean(r["speed_mm_s"] for r in g),
                    "wall_s_median": float(np.median([r["wall_s"] for r in g]))})
    return out


def _order(names: Iterable[str]) -> list[str]:
    present = set(names)
    return [v for v in VARIANT_NAMES if v in present]


def write_records(out: Path, name: str, records: list[dict], columns: tuple[str, ...]) -> None:
    """``name.json`` (a list of records with ``columns``) and ``name.csv`` (same columns)."""
    out.mkdir(parents=True, exist_ok=True)
    rows = [{c: r.get(c) for c in columns} for r in records]
    (out / f"{name}.json").write_text(json.dumps(rows, indent=1) + "\n")
    with open(out / f"{name}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(columns))
        w.writeheader()
        w.writerows(rows)


def _fmt(x: float | None, digits: int = 1) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def _pass_cell(rec: dict | None) -> str:
    if rec is None:
        return ""
    if rec["trials"] == 1:
        return "P" if rec["passes"] else "F"
    return f"{rec['passes']}/{rec['trials']}"


def markdown_grid(title: str, row_label: str, rows: list, cols: list[str], cell: Callable[[object, str], str],
                  name: Callable[[object], str] = str,
                  footer: tuple[tuple[str, Callable[[str], str]], ...] = ()) -> str:
    """A Markdown table: one row per key in ``rows`` (labelled ``name(key)``), one column per controller."""
    lines = [f"**{title}**", "", "| " + " | ".join([row_label, *cols]) + " |", "|" + "---|" * (len(cols) + 1)]
    lines += ["| " + " | ".join([name(r), *(cell(r, c) for c in cols)]) + " |" for r in rows]
    lines += ["| " + " | ".join([label, *(fn(c) for c in cols)]) + " |" for label, fn in footer]
    return "\n".join(lines) + "\n"


def table1(rows: list[dict], out: Path) -> list[dict]:
    """Write table1.{json,csv,md,png} from Table I trial rows; the records."""
    records = aggregate(rows, ("controller", "height_cm"))
    cols = _order(r["controller"] for r in records)
    heights = sorted({r["height_cm"] for r in records})
    records.sort(key=lambda r: (cols.index(r["controller"]), r["height_cm"]))
    write_records(out, "table1", records, TABLE1_COLUMNS)
    cell = {(r["height_cm"], r["controller"]): r for r in records}
    per_controller = {c: [r for r in rows if r["controller"] == c] for c in cols}
    md = markdown_grid(
        "Table I (simulation): pass (P) / fail (F), or passes/trials, per unperceived obstacle height",
        "obstacle", heights, cols, lambda h, c: _pass_cell(cell.get((h, c))), lambda h: f"{h:g} cm",
        (("avg. foothold error (mm)", lambda c: _fmt(_mean(r["foothold_error_mm_mean"] for r in per_controller[c]))),
         ("max. foothold error (mm)", lambda c: _fmt(_max(r["foothold_error_mm_max"] for r in per_controller[c])))))
    md += "\n" + markdown_grid(
        "Mean distance walked (m) before the goal, a fall or the time limit (numbers where the paper has P/F)",
        "obstacle", heights, cols, lambda h, c: _fmt((cell.get((h, c)) or {}).get("distance_m_mean"), 3),
        lambda h: f"{h:g} cm")
    md += "\n" + failure_modes_md(rows, cols)
    (out / "table1.md").write_text(md)
    write_falls_md(rows, out, "table1")
    _heat_map(out / "table1.png", heights, cols, cell)
    return records


def write_falls_md(rows: list[dict], out: Path, name: str) -> None:
    """``name_falls.md``: each fallen trial with its trace (``ldog_tools.analysis.fall_trace``)."""
    falls = sorted((r for r in rows if r["outcome"] == "fell"), key=lambda r: r["id"])
    lines = [f"**Falls ({len(falls)} of {len(rows)} trials): first unexpected contact (the obstacle, or the "
             "terrain by a leg or the trunk), first plan/sensor mismatch, the declared fall; stance in leg "
             "order lf lh rf rh, margin of the COM to the sensed support polygon**", ""]
    lines += [f"- `{r['id']}` ({_fmt(r['distance_m'], 2)} m): {r['fall_trace'] or 'no trace recorded'}"
              for r in falls]
    (out / f"{name}_falls.md").write_text("\n".join(lines) + "\n")


def _failure_mode(row: dict) -> str:
    return row["failure_mode"] or UNKNOWN_FAILURE_MODE


def failure_modes_md(rows: list[dict], cols: list[str]) -> str:
    """Falls with an obstacle, per controller, by where the robot first touched it (``obstacle_contacts``)."""
    falls = [r for r in rows if r["height_cm"] and r["outcome"] == "fell"]
    if not falls:
        return ""
    counts = Counter((_failure_mode(r), r["controller"]) for r in falls)
    totals = Counter(_failure_mode(r) for r in falls)

    def median_fall(c: str) -> str:
        after = [r["fall_after_contact_s"] for r in falls
                 if r["controller"] == c and r["fall_after_contact_s"] is not None]
        return _fmt(float(np.median(after)), 2) if after else "–"

    return markdown_grid("Falls over an obstacle by the robot's first contact with it (link, face, that leg's "
                         "planned phase)", "first contact", [m for m, _ in totals.most_common()], cols,
                         lambda m, c: str(counts[(m, c)] or ""),
                         footer=(("median s from it to the fall", median_fall),))


def _heat_map(path: Path, heights: list[float], cols: list[str], cell: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rate = np.full((len(heights), len(cols)), np.nan)
    for i, h in enumerate(heights):
        for j, c in enumerate(cols):
            if (rec := cell.get((h, c))) is not None:
                rate[i, j] = rec["passes"] / rec["trials"]
    fig, ax = plt.subplots(figsize=(2.5 + 0.8 * len(cols), 2.0 + 0.5 * len(heights)))
    im = ax.imshow(rate, cmap=PASS_CMAP, vmin=0.0, vmax=1.0, aspect="auto")
    for i, h in enumerate(heights):
        for j, c in enumerate(cols):
            ax.text(j, i, _pass_cell(cell.get((h, c))), ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(cols)), cols, rotation=45, ha="right")
    ax.set_yticks(range(len(heights)), [f"{h:g} cm" for h in heights])
    ax.set_xlabel("controller")
    ax.set_ylabel("unperceived obstacle height")
    fig.colorbar(im, ax=ax, label="pass rate")
    ax.set_title("Table I: pass rate")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _summary_grid(rows: list[dict], out: Path, name: str, row_keys: tuple[str, ...], title: str,
                  cell_text: Callable[[dict], str], row_name: Callable[[tuple], str]) -> list[dict]:
    """``name.{json,csv,md}``: one record per controller and ``row_keys`` value, rows sorted by those values."""
    records = aggregate(rows, ("controller", *row_keys))
    cols = _order(r["controller"] for r in records)
    keys = sorted({tuple(r[k] for k in row_keys) for r in records})
    cell = {(tuple(r[k] for k in row_keys), r["controller"]): r for r in records}
    write_records(out, name, records, ("controller", *row_keys, "trials", "passes", "foothold_error_mm_mean",
                                       "foothold_error_mm_max", "distance_m_mean", "speed_mm_s_mean", "wall_s_median"))
    md = markdown_grid(title, "/".join(row_keys), keys, cols,
                       lambda k, c: cell_text(cell[(k, c)]) if (k, c) in cell else "", row_name)
    (out / f"{name}.md").write_text(md)
    return records


def _walk_cell(rec: dict) -> str:
    return (f"{rec['passes']}/{rec['trials']}, {_fmt(rec['distance_m_mean'], 2)} m, "
            f"{_fmt(rec['speed_mm_s_mean'])} mm/s, {_fmt(rec['foothold_error_mm_mean'])} mm")


def terrains(rows: list[dict], out: Path) -> list[dict]:
    write_falls_md(rows, out, "terrains")
    return _summary_grid(rows, out, "terrains", ("course",),
                         "Realistic terrains: passes/trials, distance, speed, mean foothold error", _walk_cell,
                         lambda k: k[0])


def mismatch(rows: list[dict], out: Path) -> list[dict]:
    return _summary_grid(rows, out, "mismatch", ("model_error", "com_offset_x"),
                         "Controller model error (sim keeps the true robot): passes/trials, distance, speed, "
                         "mean foothold error", _walk_cell,
                         lambda k: f"mass/inertia {k[0]:+.0%}, trunk COM {MM_PER_M * k[1]:+.0f} mm")


def push(rows: list[dict], out: Path) -> dict[str, float | None]:
    """Write push.{json,csv,md}; the largest impulse (N s) each controller survived with every smaller one.

    Impulse 0 (no push) is the baseline: a controller that falls without a push survived none.
    """
    records = _summary_grid(rows, out, "push", ("push_impulse",),
                            "Lateral push during a walk: survived/trials (0 N s: no push)",
                            lambda r: f"{r['passes']}/{r['trials']}", lambda k: f"{k[0]:g} N s")
    best: dict[str, float | None] = {}
    for c in _order(r["controller"] for r in records):
        best[c] = None
        for r in sorted((r for r in records if r["controller"] == c), key=lambda r: r["push_impulse"]):
            if r["passes"] < r["trials"]:
                break
            best[c] = r["push_impulse"]
    (out / "push_largest.json").write_text(json.dumps(best, indent=1) + "\n")
    with open(out / "push.md", "a") as f:
        f.write("| largest survived | " + " | ".join(_fmt(best[c], 2) for c in best) + " |\n")
    return best


def write_trials_csv(rows: list[dict], out: Path, name: str = "trials") -> None:
    write_records(out, name, rows, TRIAL_COLUMNS)
