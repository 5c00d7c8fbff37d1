"""Walk metrics against geometry computed another way."""

from __future__ import annotations

import numpy as np
import pytest

from ldog_common.terrain import course_height_map
from ldog_planner.plan import make_plan
from ldog_tools.analysis.metrics import (
    LANDING_WINDOW,
    TOUCHDOWN_SETTLE,
    foothold_errors,
    landing_errors,
    plan_tracking_numbers,
    signed_distances_to_triangles,
    stability_margins,
)
from ldog_tools.bringup.batch import default_planner_params
from msg_defs import contract

EDGE_SAMPLES = 20001


def _reference_signed_distance(p: np.ndarray, tri: np.ndarray) -> float:
    """Sign from barycentric coordinates, magnitude from a dense sampling of the boundary."""
    T = np.array([tri[0] - tri[2], tri[1] - tri[2]]).T
    lam = np.linalg.solve(T, p - tri[2])
    inside = lam.min() >= 0 and lam.sum() <= 1
    s = np.linspace(0.0, 1.0, EDGE_SAMPLES)[:, None]
    boundary = np.vstack([tri[i] + s * (tri[(i + 1) % 3] - tri[i]) for i in range(3)])
    d = np.linalg.norm(boundary - p, axis=1).min()
    return d if inside else -d


def _scalar_signed_distance(p: np.ndarray, tri: np.ndarray) -> float:
    """One point, one triangle, edge by edge (the scalar form the vectorised code replaced)."""
    area2 = (tri[1, 0] - tri[0, 0]) * (tri[2, 1] - tri[0, 1]) - (tri[1, 1] - tri[0, 1]) * (tri[2, 0] - tri[0, 0])
    orient = 1.0 if area2 >= 0 else -1.0
    dists = []
    for i in range(3):
        a, b = tri[i], tri[(i + 1) % 3]
        edge = b - a
        normal = orient * np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)  # inward
        dists.append(float(normal @ (p - a)))
    inside = min(dists)
    if inside >= 0:
        return inside
    # outside: the true Euclidean distance to the triangle, negated
    best = np.inf
    for i in range(3):
        a, b = tri[i], tri[(i + 1) % 3]
        s = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(p - (a + s * (b - a)))))
    return -best


def test_signed_distance_to_triangle_matches_a_sampled_boundary(rng):
    for _ in range(40):
        tri = rng.uniform(-0.1, 0.1, (3, 2))
        p = rng.uniform(-0.15, 0.15, 2)
        d = signed_distances_to_triangles(p[None], tri[None])[0]
        assert d == pytest.approx(_reference_signed_distance(p, tri), abs=2e-5)


def test_vectorised_distances_equal_the_scalar_ones(rng):
    points, tris = rng.normal(size=(300, 2)), rng.normal(size=(300, 3, 2))
    ref = [_scalar_signed_distance(p, t) for p, t in zip(points, tris, strict=True)]
    np.testing.assert_allclose(signed_distances_to_triangles(points, tris), ref, atol=1e-14)


def test_stability_margins_equal_a_per_sample_evaluation(rng):
    plan = make_plan(course_height_map("steps"), (0.0, 0.0, 0.0), (0.6, 0.0), default_planner_params())
    ts = np.arange(-0.3, plan.duration + 0.3, 0.01)
    cog = np.c_[np.linspace(0.0, 0.6, ts.size), rng.normal(0.0, 0.02, ts.size), np.zeros(ts.size)]
    margins = stability_margins(plan, ts, cog)
    for k, t in enumerate(ts):
        stance = plan.sample(t).stance if 0.0 <= t <= plan.duration else None
        if stance is None or stance.sum() != 3:
            assert np.isnan(margins[k])
            continue
        tri = plan.footholds_at(t)[stance][:, :2]
        assert margins[k] == pytest.approx(_scalar_signed_distance(cog[k, :2], tri), abs=1e-14)
    assert np.isfinite(margins).sum() > ts.size / 3  # a crawl spends most of its time on three feet


def test_foothold_errors_survive_a_safe_stop_at_the_end():
    """A walk whose controller went to its safe stop reports plan time 0 from then on: the steps before
    are still evaluated, each against its own touch-down sample."""
    plan = make_plan(course_height_map("flat"), (0.0, 0.0, 0.0), (0.6, 0.0), default_planner_params())
    ts = np.arange(0.0, 10.0, 0.01)
    feet = np.array([plan.footholds_at(t) for t in ts]) + [0.001, 0.0, 0.0]  # 1 mm long everywhere
    stopped = np.concatenate([ts, np.zeros(50)])
    errs = foothold_errors(plan, stopped, np.concatenate([feet, np.repeat(feet[-1:], 50, axis=0)]))
    done = [s for s in plan.steps if s.t_touchdown + TOUCHDOWN_SETTLE <= ts[-1]]
    assert errs.error_3d.size == len(done) > 5
    np.testing.assert_allclose(errs.error_3d, 0.001, atol=1e-9)


def test_landing_errors_find_where_and_when_each_foot_is_first_loaded():
    """Feet that stand 2 mm long of every foothold and are loaded 35 ms after each planned touch-down,
    built from the plan's contacts shifted in time; the rh foot never loaded."""
    plan = make_plan(course_height_map("flat"), (0.0, 0.0, 0.0), (0.6, 0.0), default_planner_params())
    delay, dt = 0.035, 0.01
    ts = np.arange(-0.5, plan.duration + 0.5, dt)
    late = np.clip(ts - delay, 0.0, plan.duration)
    feet = np.array([plan.footholds_at(t) for t in late]) + [0.002, 0.0, 0.0]
    _, stance = plan.contacts_at(late)
    forces = np.zeros((ts.size, 4, 3))
    forces[..., 2] = np.where(stance, 6.0, 0.0)
    rh = contract.LEGS.index("rh")
    forces[:, rh, 2] = 0.0
    land = landing_errors(plan, ts, feet, forces, 0.5)
    inside = [s for s in plan.steps if s.t_touchdown + LANDING_WINDOW[0] >= ts[0]
              and s.t_touchdown + LANDING_WINDOW[1] <= ts[-1]]
    assert land.missed == sum(s.leg == "rh" for s in inside) > 0
    assert land.error_3d.size == len(inside) - land.missed > 5 and "rh" not in land.legs
    np.testing.assert_allclose(land.error_3d, 0.002, atol=1e-9)
    assert np.all(land.delay >= delay - 1e-9) and np.all(land.delay < delay + dt + 1e-9)
    numbers = plan_tracking_numbers(plan, ts, feet, np.zeros((ts.size, 3)), forces, 0.5)
    assert numbers["landing_error_mm_mean"] == pytest.approx(2.0)
    assert numbers["steps_not_landed"] == land.missed
    # the error at the planned touch-down time sees the stepping foot where it still hangs
    at_planned = foothold_errors(plan, ts, feet)
    assert at_planned.error_3d.max() > 0.01
