"""The fall trace (``ldog_tools.analysis.fall_trace``) against geometry computed another way and synthetic walks."""

from __future__ import annotations

import numpy as np
import pytest

from ldog_common.geometry import convex_hull_2d, signed_distance_to_hull
from ldog_tools.analysis.fall_trace import MISMATCH_TIME, fall_trace, first_mismatch
from ldog_tools.analysis.metrics import signed_distances_to_triangles

SQUARE = np.array([[1.0, 1.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])  # unit square, vertices out of order


@pytest.mark.parametrize(("p", "expected"), [
    ((0.5, 0.25), 0.25),          # inside: distance to the nearest side
    ((0.5, 0.5), 0.5),
    ((2.0, 0.5), -1.0),           # outside a side
    ((2.0, 2.0), -np.sqrt(2.0)),  # outside a corner
    ((1.0, 0.5), 0.0),            # on a side
])
def test_margin_of_a_square(p, expected):
    assert signed_distance_to_hull(np.array(p), SQUARE) == pytest.approx(expected, abs=1e-12)


def test_margin_of_triangles_matches_the_metrics_implementation():
    rng = np.random.default_rng(7)
    tri = rng.uniform(-0.2, 0.2, size=(200, 3, 2))
    p = rng.uniform(-0.3, 0.3, size=(200, 2))
    ours = np.array([signed_distance_to_hull(p[k], tri[k]) for k in range(len(p))])
    np.testing.assert_allclose(ours, signed_distances_to_triangles(p, tri), atol=1e-12)


def test_hull_drops_an_inner_point_and_margins_of_fewer_feet():
    pts = np.vstack([SQUARE, [[0.5, 0.5]]])
    assert len(convex_hull_2d(pts)) == 4
    assert signed_distance_to_hull(np.array([0.5, 2.0]), SQUARE[[1, 2]]) == pytest.approx(-2.0)  # segment (0,0)-(1,0)
    assert signed_distance_to_hull(np.array([3.0, 4.0]), SQUARE[[1]]) == pytest.approx(-5.0)
    assert signed_distance_to_hull(np.array([0.0, 0.0]), np.zeros((0, 2))) == -np.inf


class _Plan:
    """A plan stub: every foot in stance except rf, which swings over [1.0, 1.3) s of plan time."""

    def contacts_at(self, ts):
        ts = np.asarray(ts, dtype=float)
        stance = np.ones((len(ts), 4), dtype=bool)
        stance[:, 2] = ~((ts >= 1.0) & (ts < 1.3))
        return np.zeros((len(ts), 4, 3)), stance

    def stance_at(self, t):
        return self.contacts_at(np.array([t]))[1][0]


def _walk(dt=0.01, n=300):
    t = np.arange(n) * dt
    feet = np.zeros((n, 4, 3))
    feet[:, :, :2] = [[0.1, 0.05], [-0.1, 0.05], [0.1, -0.05], [-0.1, -0.05]]  # lf lh rf rh
    com = np.zeros((n, 3))
    forces = np.zeros((n, 4, 3))
    forces[:, :, 2] = 6.0
    return t, feet, com, forces


def test_a_late_touchdown_is_the_first_mismatch_and_the_fall_state_is_reported():
    t, feet, com, forces = _walk()
    plan_t = t - 0.5  # the plan started at 0.5 s: rf swings over [1.5, 1.8) s of sim time
    forces[(t >= 1.5) & (t < 2.2), 2, 2] = 0.0  # rf unloaded until 2.2 s: 0.4 s late
    forces[(t >= 1.5) & (t < 1.5 + MISMATCH_TIME / 2), 0, 2] = 0.0  # lf drops out shorter than MISMATCH_TIME
    com[-1, :2] = [0.0, -0.2]  # at the fall the COM is 0.15 m outside the support
    forces[-1, 2:, 2] = 0.0  # and only the left feet are loaded
    trace = fall_trace(t, plan_t, _Plan(), feet, com, forces, [], contact_threshold=0.5)
    assert trace["first_mismatch"] == {"t": pytest.approx(1.8), "foot": "rf", "kind": "planned stance, unloaded"}
    assert trace["at_fall"]["sensed_stance"] == "SS--" and trace["at_fall"]["plan_stance"] == "SSSS"
    assert trace["at_fall"]["margin_mm"] == pytest.approx(-250.0)  # to the left feet's segment at y = 0.05
    assert trace["first_contact"] is None and "no unexpected contact" in trace["text"]


def test_a_struck_swing_foot_after_the_first_contact():
    t, feet, com, forces = _walk()
    plan_t = t - 0.5
    forces[(t >= 1.6) & (t < 1.8), 2, 2] = 6.0  # rf loaded during its swing from 1.6 s (struck the box)
    forces[(t >= 1.5) & (t < 1.6), 2, 2] = 0.0
    forces[(t >= 1.8) & (t < 1.9), 2, 2] = 6.0
    contacts = [(1.6, (("rf_foot", 0.0),))]
    trace = fall_trace(t, plan_t, _Plan(), feet, com, forces, contacts, contact_threshold=0.5)
    assert trace["first_contact"]["what"] == "rf foot on its side in swing"
    assert trace["at_first_contact"]["plan_stance"] == "SS-S"
    assert trace["first_mismatch"]["kind"] == "planned swing, loaded"
    assert trace["first_mismatch"]["t"] == pytest.approx(1.6)


def test_no_mismatch():
    t, _, _, forces = _walk()
    stance = np.ones((len(t), 4), dtype=bool)
    assert first_mismatch(t, stance, np.linalg.norm(forces, axis=2) > 0.5, 0) is None


def test_a_leg_on_the_terrain_before_the_obstacle_is_the_first_contact():
    """The first unexpected contact is the earlier one: a shank on the terrain at 1.55 s before the
    obstacle's first touch at 1.6 s; without it, the obstacle's."""
    t, feet, com, forces = _walk()
    plan_t = t - 0.5
    contacts = [(1.6, (("rf_foot", 0.0),))]
    legs = [(1.55, (("rf_lower_leg", 0.9),)), (1.56, (("rf_lower_leg", 0.9),))]
    trace = fall_trace(t, plan_t, _Plan(), feet, com, forces, contacts, 0.5, legs)
    assert trace["first_contact"] == {"t": pytest.approx(1.55), "what": "rf shank on the terrain in swing"}
    assert "contact 1.55 s: rf shank on the terrain in swing" in trace["text"]
    trunk = fall_trace(t, plan_t, _Plan(), feet, com, forces, [], 0.5, [(1.5, (("body", 1.0),))])
    assert trunk["first_contact"]["what"] == "trunk on the terrain"
    late = [(1.7, (("lh_upper_leg", 0.9),))]
    trace = fall_trace(t, plan_t, _Plan(), feet, com, forces, contacts, 0.5, late)
    assert trace["first_contact"]["what"] == "rf foot on its side in swing"
