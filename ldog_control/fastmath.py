"""Small-vector helpers for per-tick code (numpy's general routines cost ~10-200 µs per call here)."""

from __future__ import annotations

import math

import numpy as np


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b for 3-vectors, the same numbers as ``numpy.cross``."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def inv3(m) -> tuple[list[list[float]], float]:
    """(inverse, determinant) of a 3×3 matrix given as nested lists, by the adjugate.

    A singular matrix (det exactly 0) gives NaN entries; callers check the determinant first.
    """
    (a, b, c), (d, e, f), (g, h, i) = m
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g  # cofactors of the first row
    det = a * A + b * B + c * C
    if det == 0.0:
        return [[math.nan] * 3 for _ in range(3)], 0.0
    s = 1.0 / det
    return [[A * s, (c * h - b * i) * s, (b * f - c * e) * s],
            [B * s, (a * i - c * g) * s, (c * d - a * f) * s],
            [C * s, (b * g - a * h) * s, (a * e - b * d) * s]], det


def mat3_vec(m: list[list[float]], x) -> list[float]:
    """m x for a 3×3 nested list and a 3-sequence, in floats."""
    x0, x1, x2 = x
    return [r[0] * x0 + r[1] * x1 + r[2] * x2 for r in m]
