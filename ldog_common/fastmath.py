"""Small-vector helpers in plain floats for per-tick code (numpy's per-call cost, ~1-30 µs, is many
times the arithmetic on 3- and 4-vectors)."""

from __future__ import annotations

import math


def cross3(a, b) -> list[float]:
    """a × b for two 3-sequences, as a list of floats."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return [a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0]


def unit_quaternion(quat_xyzw) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) divided by its norm, as floats."""
    x, y, z, w = map(float, quat_xyzw)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return x / n, y / n, z / n, w / n


def rotation_rows(x: float, y: float, z: float, w: float) -> tuple[tuple[float, float, float], ...]:
    """Rows of the rotation matrix of the unit quaternion (x, y, z, w), in floats."""
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
            (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
            (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))


def times(R, x) -> list[float]:
    """R x for R given as three rows (nested sequences) and a 3-sequence, in floats."""
    x0, x1, x2 = x
    return [r[0] * x0 + r[1] * x1 + r[2] * x2 for r in R]


def tilt_angle(cos_tilt: float) -> float:
    """The angle (rad) between the body's z axis and W's from its cosine, R_WB[2][2] (clamped)."""
    return math.acos(min(1.0, max(-1.0, cos_tilt)))


def transpose_times(R, x) -> list[float]:
    """Rᵀ x for R given as three rows (nested sequences) and a 3-sequence, in floats."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
    x0, x1, x2 = x
    return [r00 * x0 + r10 * x1 + r20 * x2, r01 * x0 + r11 * x1 + r21 * x2, r02 * x0 + r12 * x1 + r22 * x2]
