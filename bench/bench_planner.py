"""Planning time of a 50-step crawl: line-based COG planner vs the polygon baseline (paper Sec. IV.B).

Both COG planners get the same footholds (flat ground) and the planner parameters of
``config/planner.yaml`` (m_s, g, timing) with v_x varied; the line planner runs in both pair
modes: ``paper`` (the default: the paper's steps 1-7, adapted only where step 7 fails; margin
= the design margin m = m_s - g v_x) and ``deep`` (every pair's swings keep the double support
triangle's inscribed radius, the most any planner can hold at the hind-to-front switch: the
baseline's margin). Timings are medians of REPEATS runs, wall clock (``perf_counter``) and CPU
(``process_time``), in one process, the planners interleaved; the machine is shared, so single
numbers are noisy. The minimum stability margin is measured independently: the distance of the
sampled COG to the edges of each swing's support triangle. Prints figures and ratios; no asserts.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ldog_planner.cog_planner import plan_cog_line
from ldog_planner.footholds import plan_footholds
from ldog_planner.kinematics import leg_geometry
from ldog_planner.node_keys import planner_section
from ldog_planner.plan import PlannerParams, make_plan, start_feet
from ldog_planner.polygon_planner import plan_cog_polygon
from msg_defs.height_map import HeightMap
from msg_defs.resources import config_path, load_yaml

N_STEPS = 50
REPEATS = 21
SAMPLES_PER_SWING = 40
RES = 0.01
SPEEDS = (0.02, 0.04, 0.06)
TIME_GOAL = 0.020  # s: line-based planning time goal
RATIO_GOAL = 10.0  # polygon / line planning time goal


def _min_margin(fplan, cplan, n_steps: int) -> float:
    states = fplan.states()
    worst = np.inf
    for k, (t0, t1) in enumerate(cplan.swing_times[:n_steps]):
        tri = np.delete(states[k], fplan.legs[k], axis=0)[:, :2]
        p = cplan.cog.evaluate(np.linspace(t0, t1, SAMPLES_PER_SWING))[:, :2]
        for u, v, w in ((tri[0], tri[1], tri[2]), (tri[1], tri[2], tri[0]), (tri[2], tri[0], tri[1])):
            e = v - u
            n = np.array([-e[1], e[0]]) / np.hypot(*e)
            n = n if (w - u) @ n > 0 else -n
            worst = min(worst, float(np.min((p - u) @ n)))
    return worst


def _median_times(fns: dict, repeats: int = REPEATS) -> dict:
    """Median (wall, cpu) seconds of each callable, the callables interleaved in every round."""
    wall = {k: [] for k in fns}
    cpu = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            w0, c0 = time.perf_counter(), time.process_time()
            fn()
            wall[k].append(time.perf_counter() - w0)
            cpu[k].append(time.process_time() - c0)
    return {k: (float(np.median(wall[k])), float(np.median(cpu[k]))) for k in fns}


def main() -> None:
    geo = leg_geometry()
    params = PlannerParams.from_params(planner_section(dict(load_yaml(config_path("planner"))["ldog_planner"]
                                                            ["ros__parameters"])))
    L = params.footholds.step_length
    length = L * (N_STEPS / 4 + 2)
    hm = HeightMap(-0.5, -0.4, RES, np.zeros((int((length + 1.0) / RES), int(0.8 / RES))))
    feet0 = start_feet(hm, (0.0, 0.0, 0.0), geo)
    goal = (length - L, 0.0)
    fplan = plan_footholds(hm, feet0, goal, geo, params.footholds, body=params.body, margin=params.cog.margin)
    n = fplan.legs.size
    t_foot = _median_times({"f": lambda: plan_footholds(hm, feet0, goal, geo, params.footholds, body=params.body,
                                                        margin=params.cog.margin)}, 5)["f"]
    print(f"footholds: {n} steps (>= {N_STEPS}), search {t_foot[0] * 1e3:.1f} ms wall / {t_foot[1] * 1e3:.1f} ms "
          f"CPU (median of 5); m_s = {params.cog.m_s}, g = {params.cog.g} (config/planner.yaml)")
    print(f"{'v_x':>5} {'planner':>12} {'wall ms':>8} {'CPU ms':>7} {'min margin mm':>14} {'design m mm':>12} "
          f"{'duration s':>11}")
    for vx in SPEEDS:
        cases = {"line": (plan_cog_line, "paper"), "line (deep)": (plan_cog_line, "deep"),
                 "polygon": (plan_cog_polygon, "paper")}
        cp = {k: replace(params.cog, v_x=vx, pair_mode=mode) for k, (_, mode) in cases.items()}
        times = _median_times({k: (lambda fn=fn, p=cp[k]: fn(fplan, p, geo)) for k, (fn, _) in cases.items()})
        margin = {}
        for k, (fn, _) in cases.items():
            c = fn(fplan, cp[k], geo)
            margin[k] = _min_margin(fplan, c, n)
            print(f"{vx:5.2f} {k:>12} {times[k][0] * 1e3:8.2f} {times[k][1] * 1e3:7.2f} {margin[k] * 1e3:14.3f} "
                  f"{cp[k].margin * 1e3:12.1f} {c.cog.end:11.1f}")
        for k in ("line", "line (deep)"):
            ratio = times["polygon"][0] / times[k][0]
            met = (times[k][0] < TIME_GOAL and ratio >= RATIO_GOAL and margin[k] >= margin["polygon"])
            print(f"{'':5} {k:>12}: polygon/line = {ratio:.1f}x wall ({times['polygon'][1] / times[k][1]:.1f}x CPU), "
                  f"margin line - polygon = {(margin[k] - margin['polygon']) * 1e3:+.3f} mm; goal (< 20 ms, >= 10x, "
                  f"margin >= polygon) {'met' if met else 'NOT met'}")
    t_full = _median_times({"p": lambda: make_plan(hm, (0.0, 0.0, 0.0), goal, params)}, 5)["p"]
    print(f"full make_plan, {n} steps (footholds + line COG + swings + body pose + reach check): "
          f"{t_full[0] * 1e3:.0f} ms wall / {t_full[1] * 1e3:.0f} ms CPU (median of 5)")


if __name__ == "__main__":
    main()
