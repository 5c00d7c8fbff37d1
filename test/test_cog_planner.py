"""Line-based COG planner (paper Sec. IV.B, Fig. 3) and the polygon baseline, on flat ground.

References are independent: the margin is measured with a point-to-edge routine written
here on the actual stance triangle of every swing.
"""

import itertools
from dataclasses import replace

import numpy as np
import pytest

from ldog_planner.cog_planner import CogParams, plan_cog_line
from ldog_planner.footholds import FootholdParams, plan_footholds
from ldog_planner.kinematics import leg_geometry
from ldog_planner.plan import start_feet
from ldog_planner.polygon_planner import plan_cog_polygon
from msg_defs.errors import ConfigError, PlanningError
from msg_defs.height_map import HeightMap

FLAT = HeightMap(-0.5, -0.5, 0.01, np.zeros((260, 100)))
GOAL = (1.0, 0.0)
MARGIN_TOL = 1e-4  # m: samples vs the analytic SI/SO points
SAMPLES_PER_SWING = 60
VX_SWEEP = (0.01, 0.02, 0.04, 0.06, 0.08)
NORMAL_STEPS = (0.08, 0.1)  # 0.06 m with v_x <= 0.02 (m >= 16 mm) already gives figure-eights
SHORT_STEP = 0.03
LARGE_MARGINS = (0.035, 0.04)  # m_s of config/planner.yaml and one above


def _footholds(step_length: float):
    geo = leg_geometry()
    return plan_footholds(FLAT, start_feet(FLAT, (0.0, 0.0, 0.0), geo), GOAL, geo,
                          FootholdParams(step_length=step_length)), geo


def triangle_margin(p: np.ndarray, tri: np.ndarray) -> float:
    """Signed distance of 2-D point p to the nearest edge of triangle tri (3, 2); > 0 inside."""
    a, b, c = tri
    best = np.inf
    for u, v, w in ((a, b, c), (b, c, a), (c, a, b)):
        e = v - u
        n = np.array([-e[1], e[0]]) / np.hypot(*e)
        if (w - u) @ n < 0:  # orient the normal towards the third vertex
            n = -n
        best = min(best, float((p - u) @ n))
    return best


def min_swing_margin(fplan, cplan) -> float:
    states = fplan.states()
    worst = np.inf
    for k, (t0, t1) in enumerate(cplan.swing_times):
        stance = [i for i in range(4) if i != fplan.legs[k]]
        tri = states[k, stance, :2]
        cog = cplan.cog.evaluate(np.linspace(t0, t1, SAMPLES_PER_SWING))[:, :2]
        worst = min(worst, min(triangle_margin(p, tri) for p in cog))
    return worst


def _steady_sway(cplan) -> float:
    t = np.linspace(0, cplan.cog.end, 4000)
    p = cplan.cog.evaluate(t)
    mid = (p[:, 0] > 0.25) & (p[:, 0] < 0.75)
    return float(np.ptp(p[mid, 1]))


@pytest.mark.parametrize("step_length", NORMAL_STEPS)
@pytest.mark.parametrize("planner", [plan_cog_line, plan_cog_polygon])
def test_cog_inside_support_triangle_with_margin(step_length, planner):
    fplan, geo = _footholds(step_length)
    for vx in VX_SWEEP:
        params = CogParams(v_x=vx)
        cplan = planner(fplan, params, geo)
        m = max(0.0, params.m_s - params.g * vx)
        assert cplan.margin == pytest.approx(m)
        assert min_swing_margin(fplan, cplan) >= m - MARGIN_TOL, (step_length, vx)
        assert len(cplan.swing_times) == len(fplan.legs)
        assert np.all(np.diff(cplan.swing_times.ravel()) >= -1e-12)  # one leg at a time, in order


@pytest.mark.parametrize("m_s", LARGE_MARGINS)
@pytest.mark.parametrize("step_length", (SHORT_STEP, *NORMAL_STEPS))
def test_line_planner_holds_large_margins(step_length, m_s):
    """m close to (or above) the double support inradius (31-35 mm at 8-10 cm steps): the midpoint
    split of step 7 alone left 3-10 mm short (m_s = 0.035: 23.8 mm for m = 27 mm); now every
    swing keeps m, measured on the actual stance triangle."""
    fplan, geo = _footholds(step_length)
    for vx in VX_SWEEP:
        params = CogParams(v_x=vx, m_s=m_s)
        cplan = plan_cog_line(fplan, params, geo)
        assert min_swing_margin(fplan, cplan) >= params.margin - MARGIN_TOL, (step_length, m_s, vx)
        assert np.all(np.diff(cplan.swing_times.ravel()) >= -1e-12)


def test_too_large_margin_is_a_planning_error():
    """A margin no support triangle can hold (m = 98 mm) is refused, naming the step."""
    fplan, geo = _footholds(0.08)
    with pytest.raises(PlanningError, match=r"step \d+ \(\w\w swing\).*inscribed circle"):
        plan_cog_line(fplan, CogParams(v_x=0.01, m_s=0.1), geo)


@pytest.mark.parametrize("step_length", NORMAL_STEPS)
def test_cog_never_moves_back_for_normal_steps(step_length):
    for m_s, sweep in ((CogParams().m_s, VX_SWEEP), (LARGE_MARGINS[0], VX_SWEEP[1:])):
        fplan, geo = _footholds(step_length)
        for vx in sweep:
            cplan = plan_cog_line(fplan, CogParams(v_x=vx, m_s=m_s), geo)
            t = np.linspace(0, cplan.cog.end, 20000)
            assert cplan.cog.evaluate(t, 1)[:, 0].min() >= -1e-9, (m_s, vx)
            assert np.all(np.diff(cplan.cog.evaluate(t)[:, 0]) >= -1e-9)


def test_faster_is_straighter():
    """Fig. 3c: lateral sway amplitude falls monotonically as v_x rises (and v_y/v_x with it)."""
    fplan, geo = _footholds(0.08)
    sways = [_steady_sway(plan_cog_line(fplan, CogParams(v_x=vx), geo)) for vx in VX_SWEEP]
    assert all(a > b for a, b in itertools.pairwise(sways)), sways
    assert sways[0] > 0.02 and sways[-1] < 0.01, sways  # measured 0.030 -> 0.006 m


def test_short_steps_make_a_figure_eight():
    """Fig. 3d: very short steps force the COG to halt or move back. At m_s = 0.02 the COG halts
    (v = 0) between the hind and the front swing (the paper's spline went back, but 2 mm inside
    the margin); with m_s = 0.035 the double support triangle cannot hold m and the COG moves
    back in a four-leg shift: the figure-eight. Normal steps at the same speed never halt."""
    fplan, geo = _footholds(SHORT_STEP)

    def forward_speed(cplan, fp):
        t = np.linspace(0, cplan.cog.end, 20000)
        interior = (t > cplan.swing_times[0, 0]) & (t < cplan.swing_times[-1, 1])
        assert min_swing_margin(fp, cplan) >= cplan.margin - MARGIN_TOL
        return cplan.cog.evaluate(t, 1)[interior, 0]

    vx = forward_speed(plan_cog_line(fplan, CogParams(v_x=0.02), geo), fplan)
    assert vx.min() < 1e-6  # halts
    vx = forward_speed(plan_cog_line(fplan, CogParams(v_x=0.02, m_s=LARGE_MARGINS[0]), geo), fplan)
    assert vx.min() < -0.01  # measured about -0.019 m/s: it goes back
    fplan_n, _ = _footholds(0.08)
    vxn = forward_speed(plan_cog_line(fplan_n, CogParams(v_x=0.02), geo), fplan_n)
    assert vxn.min() > 0.002  # measured 0.0075 m/s: never halts


def test_dco_on_diagonal_and_si_so_on_shifted_lines():
    """Steps 1 and 5 recomputed by hand for the first steady pair."""
    fplan, geo = _footholds(0.08)
    params = CogParams(v_x=0.04)
    c = plan_cog_line(fplan, params, geo)
    st = fplan.states()
    j = 4  # pair index (steps 8, 9: LH then LF)
    lf, lh, rf, rh = 0, 1, 2, 3
    assert fplan.legs[2 * j] == lh and fplan.legs[2 * j + 1] == lf
    ih, cf = st[2 * j + 1, lh, :2], st[2 * j + 1, rf, :2]
    u = (cf - ih) / np.linalg.norm(cf - ih)
    n = np.array([-u[1], u[0]]) * np.sign(-u[1])  # forward-pointing normal
    dco = c.dco[j + 1, :2]
    assert abs((dco - ih) @ n) < 1e-12  # on IH'-CF

    def cross(p, q):  # intersection of IH'-CF with the line p-q
        A = np.column_stack([u, p - q])
        s = np.linalg.solve(A, p - ih)
        return ih + s[0] * u

    prev = cross(st[2 * j, lf, :2], st[2 * j, rh, :2])
    nxt = cross(st[2 * j + 3, lf, :2], st[2 * j + 3, rh, :2])
    np.testing.assert_allclose(dco, 0.5 * (prev + nxt), atol=1e-12)
    m = params.margin
    assert (c.so[j, :2] - ih) @ n == pytest.approx(-m, abs=1e-12)
    assert (c.si[j + 1, :2] - ih) @ n == pytest.approx(m, abs=1e-12)
    d = c.si[j + 1, :2] - c.so[j, :2]
    vy = params.v_x * (1 - params.g * params.v_x / params.m_s)
    assert d[1] / d[0] == pytest.approx(vy / params.v_x, rel=1e-9)  # direction (v_x, +v_y): left pair -> left


def test_params_validation_and_from_params():
    with pytest.raises(ConfigError, match="v_x"):
        CogParams(v_x=-0.1)
    with pytest.raises(ConfigError, match="m_s"):
        CogParams.from_params({"m_s": 0.0})
    p = CogParams.from_params({"v_x": 0.05, "g": 0.1, "unrelated": 1})
    assert p.margin == pytest.approx(0.015) and p.v_y == pytest.approx(0.05 * (1 - 0.1 * 0.05 / 0.02))
    assert CogParams(v_x=0.2).v_y == 0.0 and CogParams(v_x=0.2).margin == 0.0
    with pytest.raises(ConfigError, match=r"pair_mode='x'.*paper, deep"):
        CogParams(pair_mode="x")


@pytest.mark.parametrize("v_x", (0.02, 0.06))
def test_deep_pairs_hold_the_baseline_margin_and_keep_moving(v_x):
    """pair_mode deep: every swing keeps the double support triangle's inscribed radius, which the
    baseline reaches by standing at its Chebyshev centre, yet the COG moves in the swings (shorter walk)."""
    fplan, geo = _footholds(0.08)
    params = CogParams(v_x=v_x, m_s=LARGE_MARGINS[0])
    deep = plan_cog_line(fplan, replace(params, pair_mode="deep"), geo)
    paper, poly = plan_cog_line(fplan, params, geo), plan_cog_polygon(fplan, params, geo)
    m_deep, m_paper, m_poly = (min_swing_margin(fplan, c) for c in (deep, paper, poly))
    assert m_deep >= max(m_poly, m_paper) - MARGIN_TOL, (m_deep, m_poly, m_paper)  # paper: m = m_s - g v_x
    assert deep.cog.end < poly.cog.end
    moved = [np.linalg.norm(np.diff(deep.cog.evaluate(np.linspace(t0, t1, 5))[:, :2], axis=0), axis=1).sum()
             for t0, t1 in deep.swing_times]
    assert np.median(moved) > 2e-3  # the COG travels during a typical swing (the baseline stands still)


ZMP_H = 0.16  # m: CogParams.body_height, the height the bound uses
ZMP_FD_STEP = 1e-3  # s: finite-difference step of the acceleration reference
ZMP_TOL = 1e-3  # m: finite differences and sampling between the planner's samples


def _zmp_shift_fd(cog, height: float) -> float:
    """Largest a h / g along ``cog``, the acceleration by central differences of its positions."""
    t = np.arange(cog.start + ZMP_FD_STEP, cog.end - ZMP_FD_STEP, ZMP_FD_STEP)
    p = cog.evaluate(np.concatenate([t - ZMP_FD_STEP, t, t + ZMP_FD_STEP]))[:, :2].reshape(3, t.size, 2)
    acc = (p[0] - 2.0 * p[1] + p[2]) / ZMP_FD_STEP**2
    return float(np.max(np.linalg.norm(acc, axis=1))) * height / 9.81


def test_zmp_bound_stretches_the_fast_shifts_at_a_gap():
    """At the `gap` course's edge the DCOs stall while the COG still crosses between support sides: the
    paper's pair times alone move the ZMP (a h / g) by centimetres; with ``max_zmp_shift`` every
    segment keeps it within the bound, and the swings still keep the design margin."""
    from ldog_common.terrain import course_height_map

    hm = course_height_map("gap")
    geo = leg_geometry()
    fparams = FootholdParams(search_half_length=0.16)
    fplan = plan_footholds(hm, start_feet(hm, (0.0, 0.0, 0.0), geo), (1.4, 0.0), geo, fparams,
                           margin=CogParams(m_s=0.035).margin)
    bound = CogParams(m_s=0.035).max_zmp_shift
    free = plan_cog_line(fplan, CogParams(m_s=0.035, max_zmp_shift=0.1), geo)
    bounded = plan_cog_line(fplan, CogParams(m_s=0.035), geo)
    assert _zmp_shift_fd(free.cog, ZMP_H) > 3 * bound
    assert _zmp_shift_fd(bounded.cog, ZMP_H) < bound + ZMP_TOL
    assert min_swing_margin(fplan, bounded) >= bounded.margin - MARGIN_TOL
    assert bounded.cog.end > free.cog.end


def test_zmp_bound_leaves_a_steady_crawl_unchanged():
    fplan, geo = _footholds(0.08)
    free = plan_cog_line(fplan, CogParams(m_s=0.035, max_zmp_shift=0.1), geo)
    bounded = plan_cog_line(fplan, CogParams(m_s=0.035), geo)
    np.testing.assert_array_equal(free.cog.coefficients, bounded.cog.coefficients)
    np.testing.assert_array_equal(free.swing_times, bounded.swing_times)
