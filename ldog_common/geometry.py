"""Planar geometry of support triangles and polygons (ground-plane xy, m).

The COG planner (paper Sec. IV.B) keeps the COG inside support triangles with a stability
margin: the signed distance to the nearest edge, > 0 inside. The foothold search samples
triangles shrunk by that margin about their incentre; the analysis tools measure the
margin the robot kept, to the planned triangles or to the hull of the feet the sensors call
stance. All of them use these functions. Arrays broadcast over leading dimensions where a
docstring says (..., 3, 2); edge i of a triangle runs from vertex i to vertex i + 1.
"""

from __future__ import annotations

import numpy as np

PARALLEL_EPS = 1e-9
"""Guard (m, m²) of divisions by a length or a squared length: below it a segment is a point."""


def cross2(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """z-component of the cross product of 2-D vectors (..., 2)."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def ccw(tri: np.ndarray) -> np.ndarray:
    """The triangle's 2-D vertices (3, 2) in counter-clockwise order."""
    t = np.asarray(tri, dtype=float)[:, :2]
    return t if cross2(t[1] - t[0], t[2] - t[0]) > 0 else t[::-1]


def line_normals(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Unit normals (..., 2) of the lines a-b (..., 2), each pointing to the side of w."""
    u = b - a
    n = np.stack([-u[..., 1], u[..., 0]], axis=-1) / np.linalg.norm(u, axis=-1)[..., None]
    n *= np.sign(np.sum((w - a) * n, axis=-1))[..., None]
    return n


def edge_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Signed distance of points p to the lines a-b (rows, 2-D), > 0 on the side of w."""
    return np.sum((p - a) * line_normals(a, b, w), axis=-1)


def edge_planes(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inward unit normals n (..., 3, 2) and offsets c (..., 3) of the edges of triangles tri (..., 3, 2):
    a point x is inside iff n . x >= c for all three edges."""
    a = tri
    n = line_normals(a, np.roll(tri, -1, axis=-2), np.roll(tri, -2, axis=-2))
    return n, np.sum(a * n, axis=-1)


def triangle_margin(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Signed distance (n,) of points p (n, 2) to the nearest edge line of triangles tri (n, 3, 2); > 0 inside."""
    n, c = edge_planes(tri)
    return np.min(np.einsum("nd,ned->ne", p, n) - c, axis=-1)


def closest_in_triangle(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """The points of the (solid) triangles tri (n, 3, 2) closest to the points p (n, 2)."""
    best = p.copy()
    best_d = np.full(p.shape[0], np.inf)
    for i, k in ((0, 1), (1, 2), (2, 0)):
        u = tri[:, k] - tri[:, i]
        s = np.clip(np.sum((p - tri[:, i]) * u, axis=1) / np.maximum(np.sum(u * u, axis=1), PARALLEL_EPS), 0.0, 1.0)
        q = tri[:, i] + s[:, None] * u
        dist = np.linalg.norm(p - q, axis=1)
        closer = dist < best_d
        best[closer], best_d[closer] = q[closer], dist[closer]
    inside = triangle_margin(p, tri) >= 0.0
    best[inside] = p[inside]
    return best


def incircle(tri: np.ndarray, min_perimeter: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Centres (..., 2) and radii (...) of the circles inscribed in triangles tri (..., 3, 2).

    Incentre = side-length-weighted mean of the vertices, radius = 2 area / perimeter; the
    perimeter is taken at least ``min_perimeter`` (a degenerate triangle: radius 0, no NaN)."""
    side = np.stack([np.linalg.norm(tri[..., (i + 1) % 3, :] - tri[..., (i + 2) % 3, :], axis=-1)
                     for i in range(3)], axis=-1)
    perimeter = np.sum(side, axis=-1)
    if min_perimeter > 0.0:
        perimeter = np.maximum(perimeter, min_perimeter)
    u, v = tri[..., 1, :] - tri[..., 0, :], tri[..., 2, :] - tri[..., 0, :]
    return np.einsum("...i,...ij->...j", side, tri) / perimeter[..., None], np.abs(cross2(u, v)) / perimeter


def signed_distances_to_triangles(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Signed distances (m) of 2-D points p (n, 2) to triangles ``tri`` (n, 3, 2): > 0 inside (the
    distance to the nearest edge), < 0 outside (the Euclidean distance to the triangle, negated)."""
    a = tri
    edge = np.roll(tri, -1, axis=1) - a  # (n, 3, 2): edge i from vertex i to vertex i+1
    orient = np.where(cross2(edge[:, 0], tri[:, 2] - tri[:, 0]) >= 0, 1.0, -1.0)[:, None]
    rel = p[:, None, :] - a  # (n, 3, 2)
    length = np.linalg.norm(edge, axis=2)
    inside = (orient * cross2(edge, rel) / length).min(axis=1)
    s = np.clip(np.einsum("nij,nij->ni", rel, edge) / length**2, 0.0, 1.0)
    outside = np.linalg.norm(rel - s[:, :, None] * edge, axis=2).min(axis=1)
    return np.where(inside >= 0, inside, -outside)


def convex_hull_2d(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (m, 2) of 2-D points (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.asarray(points, dtype=float)))
    if len(pts) <= 2:
        return np.array(pts)

    def half(seq):
        out: list = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0.0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def signed_distance_to_hull(p_xy: np.ndarray, points_xy: np.ndarray) -> float:
    """Signed distance (m) of ``p_xy`` to the convex hull of ``points_xy`` (> 0 inside); with fewer
    than three points the hull has no inside: minus the distance to the point or segment."""
    p = np.asarray(p_xy, dtype=float)
    hull = convex_hull_2d(points_xy) if len(points_xy) else np.zeros((0, 2))
    if len(hull) == 0:
        return float("-inf")
    if len(hull) == 1:
        return -float(np.linalg.norm(p - hull[0]))
    a = hull
    e = np.roll(hull, -1, axis=0) - a
    length = np.linalg.norm(e, axis=1)
    rel = p - a
    s = np.clip(np.einsum("ij,ij->i", rel, e) / length ** 2, 0.0, 1.0)
    dist = float(np.linalg.norm(rel - s[:, None] * e, axis=1).min())
    if len(hull) == 2:
        return -dist
    inside = bool(np.all(cross2(e, rel) >= 0.0))
    return dist if inside else -dist
