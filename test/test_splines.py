"""Splines (paper Sec. IV.B: quintic pieces, continuous acceleration): checked numerically."""

import numpy as np
import pytest

from ldog_common.splines import PiecewisePolynomial, hermite_quintic, quintic, quintic_through
from msg_defs.errors import ConfigError

RNG = np.random.default_rng(7)
FD_STEP = 1e-5


def _local(poly: PiecewisePolynomial, seg: int, tau: float, der: int) -> np.ndarray:
    """Evaluate one segment's own polynomial (no clamping, no segment search) — an independent path."""
    c = poly.coefficients[seg]
    p = np.polynomial.polynomial
    coeffs = [p.polyder(row, der) if der else row for row in c]
    return np.array([p.polyval(tau, row) for row in coeffs])


def test_quintic_boundary_conditions():
    b = RNG.normal(size=(6, 3))
    T = 0.73
    q = quintic(*b, t_start=1.0, duration=T)
    for t, (p, v, a) in ((1.0, b[:3]), (1.0 + T, b[3:])):
        np.testing.assert_allclose(q.evaluate(t), p, atol=1e-10)
        np.testing.assert_allclose(q.evaluate(t, 1), v, atol=1e-9)
        np.testing.assert_allclose(q.evaluate(t, 2), a, atol=1e-8)


def test_multi_knot_continuity_at_every_knot():
    times = np.cumsum(RNG.uniform(0.2, 1.0, size=9))
    pts = RNG.normal(size=(9, 2))
    poly = quintic_through(times, pts)
    np.testing.assert_allclose(poly.evaluate(times), pts, atol=1e-10)  # interpolates
    for seg in range(len(times) - 2):  # right end of seg == left end of seg + 1 for p, v, a
        for der in (0, 1, 2):
            left = _local(poly, seg, poly.durations[seg], der)
            right = _local(poly, seg + 1, 0.0, der)
            np.testing.assert_allclose(left, right, atol=1e-8, err_msg=f"knot {seg + 1} derivative {der}")
    np.testing.assert_allclose(poly.evaluate(times[[0, -1]], 1), 0.0, atol=1e-10)  # rest ends
    np.testing.assert_allclose(poly.evaluate(times[[0, -1]], 2), 0.0, atol=1e-9)


def test_derivatives_match_finite_differences():
    times = np.array([0.0, 0.4, 1.1, 1.5])
    poly = hermite_quintic(times, RNG.normal(size=(4, 3)), RNG.normal(size=(4, 3)), RNG.normal(size=(4, 3)))
    t = np.linspace(0.05, 1.45, 37)
    t = t[np.min(np.abs(t[:, None] - times[None, :]), axis=1) > 3 * FD_STEP]  # jerk jumps at knots
    fd1 = (poly.evaluate(t + FD_STEP) - poly.evaluate(t - FD_STEP)) / (2 * FD_STEP)
    fd2 = (poly.evaluate(t + FD_STEP, 1) - poly.evaluate(t - FD_STEP, 1)) / (2 * FD_STEP)
    np.testing.assert_allclose(poly.evaluate(t, 1), fd1, atol=1e-5)
    np.testing.assert_allclose(poly.evaluate(t, 2), fd2, atol=1e-4)
    # C2 across knots: second differences stay bounded (no jump in a) at knot +/- 1 ns
    for tk in times[1:-1]:
        np.testing.assert_allclose(poly.evaluate(tk - 1e-9, 2), poly.evaluate(tk + 1e-9, 2), atol=1e-5)


def test_clamping_roundtrip_and_split():
    poly = quintic_through([0.0, 1.0, 2.0], [[0.0], [1.0], [3.0]])
    np.testing.assert_allclose(poly.evaluate(-5.0), [0.0])
    np.testing.assert_allclose(poly.evaluate(9.0), [3.0])
    assert poly.evaluate(np.array([0.5, 1.5])).shape == (2, 1)
    back = PiecewisePolynomial.from_segments(poly.to_segments())
    t = np.linspace(0, 2, 21)
    np.testing.assert_allclose(back.evaluate(t), poly.evaluate(t))
    split = poly.split_at(np.array([0.3, 1.7]))
    assert len(split.t_start) == 4
    np.testing.assert_allclose(split.evaluate(t, 2), poly.evaluate(t, 2), atol=1e-9)


def test_invalid_segments_rejected():
    with pytest.raises(ConfigError):
        PiecewisePolynomial(np.array([0.0]), np.array([0.0]), np.zeros((1, 1, 6)))
    with pytest.raises(ConfigError):
        PiecewisePolynomial(np.array([0.0, 2.0]), np.array([1.0, 1.0]), np.zeros((2, 1, 6)))  # gap in time
    with pytest.raises(ConfigError):
        quintic_through([0.0, 0.0, 1.0], [[0.0], [1.0], [2.0]])
