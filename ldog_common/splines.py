"""Piecewise polynomials, the wire representation of every planned trajectory (paper Sec. IV.B).

The paper joins its critical points with fifth-order splines so that accelerations are
continuous for the inverse-dynamics controller. A :class:`PiecewisePolynomial` is a list of
segments ``p(t) = sum_k c_k (t - t_start)^k`` on ``[t_start, t_start + duration]``; its
``coefficients`` array has shape ``(n_segments, dim, degree + 1)``, lowest order first —
exactly ``ldog_msgs/PolynomialSegment`` (coefficients row-major per segment).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from math import comb
from operator import mul

import numpy as np

from msg_defs.errors import ConfigError

QUINTIC_DEGREE = 5
MIN_DURATION = 1e-9
"""Shortest admissible segment (s); shorter segments are a planning bug."""
_MAX_ORDER = 16
_POWERS = np.arange(_MAX_ORDER, dtype=float)
_D1 = _POWERS.copy()
"""k: the factor of tau^(k-1) in the 1st derivative of c_k tau^k."""
_D2 = _POWERS * (_POWERS - 1)
"""k (k - 1): the factor of tau^(k-2) in the 2nd derivative."""


_BINOMIAL = np.array([[comb(k, j) for j in range(_MAX_ORDER)] for k in range(_MAX_ORDER)], dtype=float)
_EXPONENT = np.maximum(np.subtract.outer(np.arange(_MAX_ORDER), np.arange(_MAX_ORDER)), 0)


def _shift_matrices(delta: np.ndarray, n: int) -> np.ndarray:
    """M (m, n, n) with M[k, j] = C(k, j) delta^(k - j) for j <= k: c_shifted = c @ M."""
    d = np.asarray(delta, dtype=float).reshape(-1, 1, 1)
    return _BINOMIAL[:n, :n] * d ** _EXPONENT[:n, :n]


@dataclass(frozen=True)
class PiecewisePolynomial:
    """Segments of equal degree; evaluation is vectorised and clamped to the time span.

    Outside ``[t_start[0], end]`` the value and derivatives at the nearer end are returned.
    """

    t_start: np.ndarray
    durations: np.ndarray
    coefficients: np.ndarray
    _t_list: list = field(init=False, repr=False, compare=False)
    _dur_list: list = field(init=False, repr=False, compare=False)
    _coef_lists: list = field(init=False, repr=False, compare=False)
    """Per segment, the rows of c_j, j c_j and j (j − 1) c_j as lists (``evaluate3_lists``)."""

    def __post_init__(self) -> None:
        t0 = np.asarray(self.t_start, dtype=float).reshape(-1)
        dur = np.asarray(self.durations, dtype=float).reshape(-1)
        c = np.asarray(self.coefficients, dtype=float)
        if c.ndim != 3 or c.shape[0] != t0.size or dur.size != t0.size or t0.size == 0:
            raise ConfigError(f"polynomial needs n>=1 segments with coefficients (n, dim, deg+1); got "
                              f"t_start {t0.shape}, durations {dur.shape}, coefficients {c.shape}")
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(t0)) and np.all(dur > 0)):
            raise ConfigError("polynomial segments must be finite with positive durations")
        if t0.size > 1 and np.any(np.abs(t0[1:] - (t0[:-1] + dur[:-1])) > 1e-9 * max(1.0, float(t0[-1]))):
            raise ConfigError("polynomial segments must be contiguous in time")
        object.__setattr__(self, "t_start", t0)
        object.__setattr__(self, "durations", dur)
        object.__setattr__(self, "coefficients", c)
        object.__setattr__(self, "_t_list", t0.tolist())
        object.__setattr__(self, "_dur_list", dur.tolist())
        n = c.shape[2]
        object.__setattr__(self, "_coef_lists", [(seg.tolist(), (seg[:, 1:] * _D1[1:n]).tolist(),
                                                  (seg[:, 2:] * _D2[2:n]).tolist()) for seg in c])

    @property
    def dim(self) -> int:
        return int(self.coefficients.shape[1])

    @property
    def degree(self) -> int:
        return int(self.coefficients.shape[2] - 1)

    @property
    def start(self) -> float:
        return float(self.t_start[0])

    @property
    def end(self) -> float:
        return float(self.t_start[-1] + self.durations[-1])

    @property
    def knots(self) -> np.ndarray:
        return np.append(self.t_start, self.end)

    def evaluate3(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, 1st and 2nd derivative at one time ``t`` (the controller's per-tick path).

        The same numbers as ``evaluate(t, 0|1|2)`` with a fraction of the calls: one bisection,
        one power vector, three small dot products.
        """
        p, v, a = self.evaluate3_lists(t)
        return np.array(p), np.array(v), np.array(a)

    def evaluate3_lists(self, t: float) -> tuple[list[float], list[float], list[float]]:
        """``evaluate3`` as lists of floats: one bisection and the power sums in plain floats
        (on a quintic in 2-3 dimensions numpy's per-call cost would be most of the time)."""
        i = bisect.bisect_right(self._t_list, t) - 1
        i = 0 if i < 0 else i
        tau = t - self._t_list[i]
        dur = self._dur_list[i]
        tau = 0.0 if tau < 0.0 else dur if tau > dur else tau
        c0, c1, c2 = self._coef_lists[i]
        pw = [1.0]
        for _ in range(len(c0[0]) - 1):
            pw.append(pw[-1] * tau)
        # derivative rows are shorter than pw: map stops at the row's end (tau^0 ... tau^(len-1))
        return ([sum(map(mul, row, pw)) for row in c0], [sum(map(mul, row, pw)) for row in c1],
                [sum(map(mul, row, pw)) for row in c2])

    def evaluate(self, t: np.ndarray | float, derivative: int = 0) -> np.ndarray:
        """Value (or 1st/2nd derivative) at ``t``: shape (dim,) for scalar t, else (len(t), dim)."""
        if derivative not in (0, 1, 2):
            raise ConfigError(f"derivative={derivative!r} must be 0, 1 or 2")
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        idx = np.clip(np.searchsorted(self.t_start, ts, side="right") - 1, 0, self.t_start.size - 1)
        tau = np.clip(ts - self.t_start[idx], 0.0, self.durations[idx])
        c = self.coefficients[idx]  # (m, dim, n)
        n = c.shape[2]
        powers = np.arange(n)
        if derivative == 0:
            factors = np.ones(n)
            expo = powers
        elif derivative == 1:
            factors = powers.astype(float)
            expo = np.maximum(powers - 1, 0)
        else:
            factors = (powers * (powers - 1)).astype(float)
            expo = np.maximum(powers - 2, 0)
        basis = factors[None, :] * tau[:, None] ** expo[None, :]  # (m, n)
        out = np.einsum("mdn,mn->md", c, basis)
        return out[0] if np.ndim(t) == 0 else out

    def to_segments(self) -> list[dict]:
        """Wire/JSON form: ``[{t_start, duration, dimension, coefficients (row-major)}]``."""
        return [{"t_start": float(t0), "duration": float(d), "dimension": self.dim,
                 "coefficients": c.reshape(-1).tolist()}
                for t0, d, c in zip(self.t_start, self.durations, self.coefficients, strict=True)]

    @staticmethod
    def from_segments(segments: list[dict]) -> PiecewisePolynomial:
        try:
            dims = {int(s["dimension"]) for s in segments}
            if len(dims) != 1:
                raise ValueError(f"mixed dimensions {dims}")
            dim = dims.pop()
            coeffs = np.array([np.asarray(s["coefficients"], dtype=float).reshape(dim, -1) for s in segments])
            return PiecewisePolynomial(np.array([s["t_start"] for s in segments], dtype=float),
                                       np.array([s["duration"] for s in segments], dtype=float), coeffs)
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"polynomial segments are malformed: {exc}") from exc

    def split_at(self, times: np.ndarray) -> PiecewisePolynomial:
        """The same function with extra knots at ``times`` (used to merge per-axis profiles)."""
        cuts = np.unique(np.concatenate([self.knots, np.asarray(times, dtype=float)]))
        cuts = cuts[(cuts >= self.start) & (cuts <= self.end)]
        keep = np.concatenate([[True], np.diff(cuts) > MIN_DURATION])
        cuts = cuts[keep]
        cuts[-1] = self.end
        starts, durs = cuts[:-1], np.diff(cuts)
        i = np.clip(np.searchsorted(self.t_start, starts + MIN_DURATION, side="right") - 1, 0, self.t_start.size - 1)
        M = _shift_matrices(starts - self.t_start[i], self.coefficients.shape[-1])
        return PiecewisePolynomial(starts, durs, self.coefficients[i] @ M)


def quintic_coefficients(p0, v0, a0, p1, v1, a1, duration: float) -> np.ndarray:
    """Quintic with position/velocity/acceleration ``(p0, v0, a0)`` at 0 and ``(p1, v1, a1)`` at T.

    Returns (dim, 6), lowest order first (closed-form solution of the 6 boundary equations).
    """
    if not duration > 0:
        raise ConfigError(f"quintic duration={duration!r} must be > 0")
    return _quintic_coefficients(*(np.atleast_1d(np.asarray(x, dtype=float)) for x in (p0, v0, a0, p1, v1, a1)),
                                 float(duration))


def _quintic_coefficients(p0, v0, a0, p1, v1, a1, T) -> np.ndarray:
    """``quintic_coefficients`` for arrays (..., dim) and durations T broadcast to them: (..., dim, 6)."""
    h = p1 - p0
    c3 = (20 * h - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T**2) / (2 * T**3)
    c4 = (-30 * h + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4)
    c5 = (12 * h - 6 * (v1 + v0) * T + (a1 - a0) * T**2) / (2 * T**5)
    return np.stack([p0, v0, a0 / 2.0, c3, c4, c5], axis=-1)


def quintic(p0, v0, a0, p1, v1, a1, t_start: float, duration: float) -> PiecewisePolynomial:
    """A single quintic segment from boundary conditions at both ends."""
    c = quintic_coefficients(p0, v0, a0, p1, v1, a1, duration)
    return PiecewisePolynomial(np.array([t_start]), np.array([duration]), c[None])


def hermite_quintic(times, P, V, A) -> PiecewisePolynomial:
    """Quintic segments through knots ``times`` (n,) with given P, V, A (n, dim) at each knot.

    Adjacent segments share the knot's p, v, a, so the result is C2 by construction.
    """
    times = np.asarray(times, dtype=float)
    P, V, A = (np.asarray(x, dtype=float).reshape(times.size, -1) for x in (P, V, A))
    dt = np.diff(times)
    if times.size < 2 or np.any(dt <= MIN_DURATION):
        raise ConfigError(f"knot times must be strictly increasing (>= 2 knots), got {times}")
    coeffs = _quintic_coefficients(P[:-1], V[:-1], A[:-1], P[1:], V[1:], A[1:], dt[:, None])
    return PiecewisePolynomial(times[:-1], dt, coeffs)


def knot_derivatives(times, P, v_ends=None, a_ends=None) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations at the knots of a curve through ``P`` (n, dim).

    [choice] Interior velocities: the non-uniform three-point (parabola) derivative;
    accelerations: the same derivative of those velocities. End values are given
    (default rest: zero velocity and acceleration).
    """
    t = np.asarray(times, dtype=float)
    if t.size < 2 or np.any(np.diff(t) <= MIN_DURATION):
        raise ConfigError(f"knot times must be strictly increasing (>= 2 knots), got {t}")
    P = np.asarray(P, dtype=float).reshape(t.size, -1)
    dim = P.shape[1]

    def deriv(Y: np.ndarray) -> np.ndarray:
        D = np.zeros_like(Y)
        if t.size > 2:
            h0 = (t[1:-1] - t[:-2])[:, None]
            h1 = (t[2:] - t[1:-1])[:, None]
            D[1:-1] = (h0 / (h1 * (h0 + h1))) * (Y[2:] - Y[1:-1]) + (h1 / (h0 * (h0 + h1))) * (Y[1:-1] - Y[:-2])
        return D

    V = deriv(P)
    v_ends = np.zeros((2, dim)) if v_ends is None else np.asarray(v_ends, dtype=float).reshape(2, dim)
    a_ends = np.zeros((2, dim)) if a_ends is None else np.asarray(a_ends, dtype=float).reshape(2, dim)
    V[0], V[-1] = v_ends
    A = deriv(V)
    A[0], A[-1] = a_ends
    return V, A


def quintic_through(times, P, v_ends=None, a_ends=None) -> PiecewisePolynomial:
    """Multi-knot quintic through the points ``P`` at ``times`` with continuous p, v and a."""
    V, A = knot_derivatives(times, P, v_ends, a_ends)
    return hermite_quintic(times, P, V, A)


def concatenate(polys: list[PiecewisePolynomial]) -> PiecewisePolynomial:
    """Join contiguous piecewise polynomials of equal dimension and degree."""
    return PiecewisePolynomial(np.concatenate([p.t_start for p in polys]),
                               np.concatenate([p.durations for p in polys]),
                               np.concatenate([p.coefficients for p in polys]))


def stack(polys: list[PiecewisePolynomial]) -> PiecewisePolynomial:
    """Stack per-axis polynomials on the same time span into one of summed dimension."""
    knots = np.unique(np.concatenate([p.knots for p in polys]))
    split = [p.split_at(knots) for p in polys]
    deg = max(p.degree for p in split)
    coeffs = [np.pad(p.coefficients, ((0, 0), (0, 0), (0, deg - p.degree))) for p in split]
    return PiecewisePolynomial(split[0].t_start, split[0].durations, np.concatenate(coeffs, axis=1))


def constant(value, t_start: float, duration: float, degree: int = QUINTIC_DEGREE) -> PiecewisePolynomial:
    """A constant function (padded to ``degree``)."""
    v = np.atleast_1d(np.asarray(value, dtype=float))
    c = np.zeros((1, v.size, degree + 1))
    c[0, :, 0] = v
    return PiecewisePolynomial(np.array([t_start]), np.array([duration]), c)
