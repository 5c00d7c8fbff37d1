"""Planning time of a 50-step crawl: line-based COG planner vs the polygon baseline (paper Sec. IV.B).

Both COG planners get the same footholds (flat ground); the foothold search and the full
``make_plan`` are timed separately. The minimum stability margin is measured independently:
the distance of the sampled COG to the edges of each swing's support triangle.
Prints figures and ratios; no asserts.
"""

from __future__ import annotations

import time

import numpy as np

from ldog_planner.cog_planner import CogParams, plan_cog_line
from ldog_planner.footholds import FootholdParams, plan_footholds
from ldog_planner.kinematics import leg_geometry
from ldog_planner.plan import make_plan, start_feet
from ldog_planner.polygon_planner import plan_cog_polygon
from msg_defs.height_map import HeightMap

N_STEPS = 50
REPEATS = 15
SAMPLES_PER_SWING = 40
RES = 0.01
STEP_LENGTH = 0.08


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


def _median_time(fn, repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    geo = leg_geometry()
    length = STEP_LENGTH * (N_STEPS / 4 + 2)
    hm = HeightMap(-0.5, -0.4, RES, np.zeros((int((length + 1.0) / RES), int(0.8 / RES))))
    fparams = FootholdParams(step_length=STEP_LENGTH)
    feet0 = start_feet(hm, (0.0, 0.0, 0.0), geo)
    goal = (length - STEP_LENGTH, 0.0)
    fplan = plan_footholds(hm, feet0, goal, geo, fparams)
    n = fplan.legs.size
    t_foot = _median_time(lambda: plan_footholds(hm, feet0, goal, geo, fparams), 5)
    print(f"footholds: {n} steps (>= {N_STEPS}), search {t_foot * 1e3:.1f} ms (median of 5)")
    print(f"{'v_x':>6} {'planner':>8} {'time ms':>9} {'min margin mm':>14} {'design m mm':>12} {'duration s':>11}")
    for vx in (0.02, 0.04, 0.06):
        params = CogParams(v_x=vx)
        res = {}
        for name, fn in (("line", plan_cog_line), ("polygon", plan_cog_polygon)):
            t = _median_time(lambda fn=fn, params=params: fn(fplan, params, geo))
            c = fn(fplan, params, geo)
            res[name] = (t, _min_margin(fplan, c, n))
            print(f"{vx:6.2f} {name:>8} {t * 1e3:9.2f} {res[name][1] * 1e3:14.2f} {params.margin * 1e3:12.1f} "
                  f"{c.cog.end:11.1f}")
        print(f"{'':6} speed-up polygon/line = {res['polygon'][0] / res['line'][0]:.1f}x, margin line - polygon = "
              f"{(res['line'][1] - res['polygon'][1]) * 1e3:+.2f} mm")
    t_full = _median_time(lambda: make_plan(hm, (0.0, 0.0, 0.0), goal, planner="line"), 3)
    print(f"full make_plan (footholds + line COG + swings + reach check): {t_full * 1e3:.0f} ms (median of 3)")


if __name__ == "__main__":
    main()
