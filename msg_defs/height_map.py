"""A terrain height map on a regular grid, the planner's only view of the terrain.

``heights[i, j]`` is the terrain height (m, world z) at x = x0 + i*res, y = y0 + j*res.
NaN marks unknown cells (holes); queries there return NaN. The simulator exports the
*perceived* map (without unperceived obstacles); the planner never sees more.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from msg_defs.errors import ConfigError


@dataclass(frozen=True)
class HeightMap:
    x0: float
    y0: float
    resolution: float
    heights: np.ndarray

    def __post_init__(self) -> None:
        h = np.asarray(self.heights, dtype=float)
        if h.ndim != 2 or min(h.shape) < 2:
            raise ConfigError(f"height map must be a 2-D grid of at least 2x2 cells, got shape {h.shape}")
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise ConfigError(f"height map resolution={self.resolution!r} must be > 0")
        object.__setattr__(self, "heights", h)

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape  # type: ignore[return-value]

    @property
    def x_max(self) -> float:
        return self.x0 + (self.shape[0] - 1) * self.resolution

    @property
    def y_max(self) -> float:
        return self.y0 + (self.shape[1] - 1) * self.resolution

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x_max and self.y0 <= y <= self.y_max

    def height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray | float:
        """Bilinear height at (x, y); NaN outside the map or next to a hole."""
        xs = np.asarray(x, dtype=float)
        ys = np.asarray(y, dtype=float)
        fx = (xs - self.x0) / self.resolution
        fy = (ys - self.y0) / self.resolution
        nx, ny = self.shape
        inside = (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)
        i = np.clip(np.floor(fx).astype(int), 0, nx - 2)
        j = np.clip(np.floor(fy).astype(int), 0, ny - 2)
        tx = np.clip(fx - i, 0.0, 1.0)
        ty = np.clip(fy - j, 0.0, 1.0)
        h = self.heights
        val = ((1 - tx) * (1 - ty) * h[i, j] + tx * (1 - ty) * h[i + 1, j]
               + (1 - tx) * ty * h[i, j + 1] + tx * ty * h[i + 1, j + 1])
        val = np.where(inside, val, np.nan)
        return float(val) if np.ndim(val) == 0 else val

    def cell_index(self, x: float, y: float) -> tuple[int, int]:
        """Nearest grid cell of (x, y)."""
        return (round((x - self.x0) / self.resolution), round((y - self.y0) / self.resolution))

    def to_dict(self) -> dict:
        return {"x0": self.x0, "y0": self.y0, "resolution": self.resolution,
                "heights": np.where(np.isfinite(self.heights), self.heights, None).tolist()}

    @staticmethod
    def from_dict(data: dict) -> HeightMap:
        try:
            grid = np.array(data["heights"], dtype=float)
            return HeightMap(float(data["x0"]), float(data["y0"]), float(data["resolution"]), grid)
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"height map data is malformed: {exc}") from exc
