"""Swing trajectories above the convex hull of the known terrain (paper Sec. IV.B)."""

import numpy as np
import pytest

from ldog_planner.swing import SwingParams, swing_trajectory, upper_hull
from msg_defs.height_map import HeightMap

RES = 0.005
R_FOOT = 0.0103
PARAMS = SwingParams(clearance=0.02)
T0, T1 = 1.0, 1.5
SAMPLES = 600
TOL = 1e-6


def _map(kind: str) -> HeightMap:
    x = -0.1 + RES * np.arange(80)
    y = -0.05 + RES * np.arange(21)
    X, _ = np.meshgrid(x, y, indexing="ij")
    h = np.zeros_like(X)
    if kind == "step":
        h[X >= 0.05] = 0.05
    elif kind == "barrier":
        h[(X >= 0.03) & (X <= 0.045)] = 0.04
    elif kind == "log":
        h = np.sqrt(np.clip(0.03**2 - (X - 0.05) ** 2, 0, None))
    return HeightMap(-0.1, -0.05, RES, h)


def brute_hull(s: np.ndarray, h: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Upper hull value at q: max over all chords of the profile spanning q (O(n^2) reference)."""
    out = np.full(q.shape, -np.inf)
    for i in range(len(s)):
        for j in range(i, len(s)):
            span = (q >= s[i]) & (q <= s[j])
            if s[j] > s[i]:
                val = h[i] + (h[j] - h[i]) * (q - s[i]) / (s[j] - s[i])
            else:
                val = np.full(q.shape, max(h[i], h[j]))
            out = np.where(span, np.maximum(out, val), out)
    return out


@pytest.mark.parametrize("kind", ["flat", "step", "barrier", "log"])
def test_clears_hull_and_lands_softly(kind):
    hm = _map(kind)
    start = np.array([-0.02, 0.0, hm.height(-0.02, 0.0) + R_FOOT])
    target = np.array([0.10, 0.0, hm.height(0.10, 0.0) + R_FOOT])
    traj = swing_trajectory(hm, start, target, T0, T1, PARAMS, R_FOOT)
    assert traj.start == pytest.approx(T0) and traj.end == pytest.approx(T1)
    np.testing.assert_allclose(traj.evaluate(T0), start, atol=1e-12)
    np.testing.assert_allclose(traj.evaluate(T1), target, atol=1e-12)
    for t in (T0, T1):  # rest at lift-off and touch-down
        assert np.linalg.norm(traj.evaluate(t, 1)) < TOL and np.linalg.norm(traj.evaluate(t, 2)) < TOL
    assert np.linalg.norm(traj.evaluate(T1 - 0.01, 1)) < 0.05  # 10 ms before touch-down: < 5 cm/s
    t = np.linspace(T0, T1, SAMPLES)
    p = traj.evaluate(t)
    s = p[:, 0] - start[0]
    length = target[0] - start[0]
    prof_s = np.linspace(0, length, 200)
    prof_h = np.asarray(hm.height(start[0] + prof_s, np.zeros_like(prof_s)))
    hull = brute_hull(prof_s, prof_h, np.clip(s, 0, length))
    away = (s > R_FOOT) & (s < length - R_FOOT)
    gap = p[away, 2] - R_FOOT - hull[away]
    assert gap.min() >= PARAMS.clearance - 2e-3, gap.min()  # 2 mm: profile sampling vs the map's 5 mm cells
    terrain = np.asarray(hm.height(p[:, 0], p[:, 1]))
    assert np.all(p[:, 2] - R_FOOT >= terrain - 1e-9)  # never inside the terrain


def test_upper_hull_is_convex_and_above_profile():
    rng = np.random.default_rng(3)
    s = np.sort(rng.uniform(0, 1, 50))
    h = rng.uniform(0, 0.1, 50)
    hs, hh = upper_hull(s, h)
    slopes = np.diff(hh) / np.diff(hs)
    assert np.all(np.diff(slopes) < 0)  # concave from above: slopes strictly decrease
    assert np.all(np.interp(s, hs, hh) >= h - 1e-12)
    np.testing.assert_allclose(np.interp(s, hs, hh), brute_hull(s, h, s), atol=1e-12)
    assert hs[0] == s[0] and hs[-1] == s[-1]
