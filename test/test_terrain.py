"""Courses: the analytic heights match PyBullet ray casts; obstacles stay out of the map."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from ldog_common.terrain import Box, course_height_map, course_names, load_course
from ldog_sim.physics import LittleDogSim
from ldog_sim.sim_config import SimConfig
from msg_defs.errors import ConfigError

N_RAYS = 400
EDGE_MARGIN = 0.006  # stay off vertical faces, where a ray and a sample may fall either side
HEIGHT_TOL = 2e-3  # m; height fields are bilinear in the map, triangulated in PyBullet


def _ray_heights(sim: LittleDogSim, xy: np.ndarray) -> np.ndarray:
    starts = [[x, y, 1.0] for x, y in xy]
    ends = [[x, y, -1.0] for x, y in xy]
    pb.resetBasePositionAndOrientation(sim.body, [0, 0, 5.0], [0, 0, 0, 1], physicsClientId=sim.client)
    hits = pb.rayTestBatch(starts, ends, physicsClientId=sim.client)
    return np.array([h[3][2] if h[0] >= 0 else np.nan for h in hits])


def _near_box_edge(course, x, y) -> bool:
    for p in course.primitives:
        if isinstance(p, Box):
            dx = abs(abs(x - p.x) - p.sx / 2)
            dy = abs(abs(y - p.y) - p.sy / 2)
            if dx < EDGE_MARGIN or dy < EDGE_MARGIN:
                return True
    return False


@pytest.mark.parametrize("name", ["flat", "steps", "gap", "barrier", "slope", "logs", "round_rocks"])
def test_analytic_heights_match_ray_casts(name, rng):
    with LittleDogSim(SimConfig(course=name)) as sim:
        x_min, x_max, y_min, y_max = sim.course.extent
        xy = np.column_stack([rng.uniform(x_min + 0.05, x_max - 0.05, N_RAYS),
                              rng.uniform(y_min + 0.05, y_max - 0.05, N_RAYS)])
        xy = np.array([p for p in xy if not _near_box_edge(sim.course, *p)])
        ray = _ray_heights(sim, xy)
        ana = sim.course.height(xy[:, 0], xy[:, 1])
    np.testing.assert_allclose(ray, ana, atol=HEIGHT_TOL)


def test_rock_cracks_are_in_the_world_and_the_map(rng):
    with LittleDogSim(SimConfig(course="rocks")) as sim:
        xy = np.column_stack([rng.uniform(0.4, 1.5, N_RAYS), rng.uniform(-0.4, 0.4, N_RAYS)])
        ray = _ray_heights(sim, xy)
        ana = sim.course.height(xy[:, 0], xy[:, 1])
    close = np.abs(ray - ana) < HEIGHT_TOL
    # cracks are one grid cell wide, so rays near a crack wall may disagree; most must match
    assert close.mean() > 0.85, f"only {close.mean():.0%} of rays match the rock map"
    assert ana.min() < 0.005 and ana.max() > 0.04  # cracks reach the floor, slabs stand 3-5 cm


def test_unperceived_obstacle_is_in_the_world_not_in_the_map():
    cfg = SimConfig(obstacle_height=0.04, obstacle_x=0.5, obstacle_y=0.0)
    with LittleDogSim(cfg) as sim:
        ray = _ray_heights(sim, np.array([[0.5, 0.0], [0.5, 0.2]]))
        hmap = sim.perceived_height_map()
    np.testing.assert_allclose(ray, [0.04, 0.0], atol=1e-4)
    assert hmap.height(0.5, 0.0) == pytest.approx(0.0)


def test_step_course_is_at_least_10cm_and_gap_at_least_15cm():
    steps = course_height_map("steps")
    assert np.nanmax(steps.heights) >= 0.10
    gap = load_course("gap")
    xs = np.arange(0.0, 1.5, 0.001)
    low = xs[gap.height(xs, np.zeros_like(xs)) < -0.1]
    assert low.max() - low.min() >= 0.15


def test_unknown_course_lists_the_valid_ones():
    with pytest.raises(ConfigError) as err:
        load_course("moon")
    for name in course_names():
        assert name in str(err.value)


@pytest.mark.parametrize("name", course_names())
def test_scalar_height_equals_the_vectorised_one(name, rng):
    """``Course.height_at`` (the sim's per-tick fall test) gives ``height``'s numbers, obstacle edges included."""
    from ldog_common.terrain import obstacle

    course = load_course(name, (obstacle(0.45, 0.06, 0.03),))
    box = course.obstacle_boxes[0]
    edges = [(box.x + sx * box.sx / 2, box.y + sy * box.sy / 2) for sx in (-1, 0, 1) for sy in (-1, 0, 1)]
    x_min, x_max, y_min, y_max = course.extent
    points = [*edges, *zip(rng.uniform(x_min, x_max, 200), rng.uniform(y_min, y_max, 200), strict=True)]
    for x, y in points:
        for perceived in (True, False):
            assert course.height_at(float(x), float(y), perceived) == float(course.height(x, y, perceived))
    assert course.height_at(box.x, box.y, perceived=False) == box.top > course.height_at(box.x, box.y)
