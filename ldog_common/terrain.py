"""Terrain courses: one description, two consumers.

A course (``config/courses.yaml``) is a floor plane plus primitives (boxes, logs,
generated height fields). The same description builds the PyBullet world
(``ldog_sim.physics``) and the analytic height function that the *perceived* height map
is sampled from (the planner's, ``ldog_planner.cli`` and the sim node's ``/ldog/height_map``),
so it lives in the shared layer below both. Unperceived obstacles (paper Sec. V: 1-7 cm boxes the planner does
not know about) are added to the physics world only, never to the map.
``test_terrain.py`` checks the map against PyBullet ray casts of the built world.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from msg_defs.errors import ConfigError, check_range
from msg_defs.height_map import HeightMap
from msg_defs.resources import config_path, load_yaml

PRIMITIVE_KINDS = ("box", "log", "field")
FIELD_GENERATORS = ("ramp", "rocks", "round_rocks")
DEFAULT_MAP_RESOLUTION = 0.01
MAX_OBSTACLE_HEIGHT = 0.10
LOG_Y_HALF_SPAN = 0.6


@dataclass(frozen=True)
class Box:
    """An axis-aligned box from ``bottom`` up to ``top`` over a footprint centred at (x, y)."""

    x: float
    y: float
    sx: float
    sy: float
    top: float
    bottom: float

    def __post_init__(self) -> None:
        check_range("box sx", self.sx, 0.0, low_open=True)
        check_range("box sy", self.sy, 0.0, low_open=True)
        if not self.top > self.bottom:
            raise ConfigError(f"box top={self.top} must be above its bottom={self.bottom}")

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        inside = (np.abs(x - self.x) <= self.sx / 2) & (np.abs(y - self.y) <= self.sy / 2)
        return np.where(inside, self.top, -np.inf)

    def contains(self, x: float, y: float) -> bool:
        """Whether the point (x, y) lies over the footprint (edges included, as in ``height``)."""
        return abs(x - self.x) <= self.sx / 2 and abs(y - self.y) <= self.sy / 2


@dataclass(frozen=True)
class Log:
    """A cylinder lying across the path (axis along y) whose top is at ``top``."""

    x: float
    radius: float
    top: float
    y_half_span: float = LOG_Y_HALF_SPAN

    def __post_init__(self) -> None:
        check_range("log radius", self.radius, 0.0, low_open=True)

    @property
    def z_axis(self) -> float:
        return self.top - self.radius

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        dx2 = self.radius**2 - (x - self.x) ** 2
        on = (dx2 >= 0) & (np.abs(y) <= self.y_half_span)
        return np.where(on, self.z_axis + np.sqrt(np.clip(dx2, 0.0, None)), -np.inf)


@dataclass(frozen=True)
class Field:
    """A height field on a regular grid (over the floor), bilinear between samples."""

    grid: HeightMap

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        h = np.asarray(self.grid.height(x, y), dtype=float)
        return np.where(np.isfinite(h), h, -np.inf)


Primitive = Box | Log | Field


@dataclass(frozen=True)
class Obstacle:
    """An unperceived box obstacle: in the physics world, never in the height map."""

    x: float
    y: float
    height: float
    sx: float
    sy: float

    def __post_init__(self) -> None:
        check_range("obstacle height", self.height, 0.0, MAX_OBSTACLE_HEIGHT, low_open=True)
        check_range("obstacle sx", self.sx, 0.0, low_open=True)
        check_range("obstacle sy", self.sy, 0.0, low_open=True)


@dataclass(frozen=True)
class Course:
    name: str
    floor: float
    goal_x: float
    primitives: tuple[Primitive, ...]
    extent: tuple[float, float, float, float]  # x_min, x_max, y_min, y_max
    obstacles: tuple[Obstacle, ...] = field(default=())

    def height(self, x, y, perceived: bool = True) -> np.ndarray:
        """Terrain height at (x, y); with ``perceived=False`` the obstacles count too."""
        xs, ys = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        h = np.full(xs.shape, self.floor)
        for prim in self.primitives:
            h = np.maximum(h, prim.height(xs, ys))
        if not perceived:
            for box in self.obstacle_boxes:
                h = np.maximum(h, box.height(xs, ys))
        return h

    def height_at(self, x: float, y: float, perceived: bool = True) -> float:
        """``height`` at one point, for per-tick callers (the same numbers, without array set-up)."""
        h = self.floor
        for prim in self.primitives:
            h = max(h, float(prim.height(x, y)))
        if not perceived:
            for box in self.obstacle_boxes:
                if box.contains(x, y):
                    h = max(h, box.top)
        return h

    @cached_property
    def obstacle_boxes(self) -> tuple[Box, ...]:
        """The unperceived obstacles as boxes standing on the perceived terrain (built once)."""
        return tuple(self._standing_box(ob, ob.height) for ob in self.obstacles)

    @cached_property
    def obstacle_reveal_volumes(self) -> tuple[Box, ...]:
        """Each obstacle's footprint from the floor up to ``MAX_OBSTACLE_HEIGHT`` above the terrain: a volume
        that holds the obstacle whatever its height (``SimConfig.obstacle_reveal_distance``)."""
        return tuple(self._standing_box(ob, MAX_OBSTACLE_HEIGHT) for ob in self.obstacles)

    def _standing_box(self, ob: Obstacle, height: float) -> Box:
        """``ob``'s footprint from the floor up to ``height`` above the perceived terrain at its centre."""
        return Box(ob.x, ob.y, ob.sx, ob.sy, float(self.height(ob.x, ob.y)) + height, self.floor)

    def height_map(self, resolution: float = DEFAULT_MAP_RESOLUTION, perceived: bool = True) -> HeightMap:
        """The course sampled on a grid (the map handed to the planner when perceived)."""
        check_range("height map resolution", resolution, 0.0, 0.2, low_open=True)
        x_min, x_max, y_min, y_max = self.extent
        xs = np.arange(x_min, x_max + resolution / 2, resolution)
        ys = np.arange(y_min, y_max + resolution / 2, resolution)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        return HeightMap(float(xs[0]), float(ys[0]), resolution, self.height(gx, gy, perceived=perceived))

    def with_obstacles(self, obstacles: tuple[Obstacle, ...]) -> Course:
        return Course(self.name, self.floor, self.goal_x, self.primitives, self.extent, tuple(obstacles))


def _ramp(spec: dict, extent, res: float, floor: float) -> np.ndarray:
    xs, _ = _grid_axes(extent, res)
    x0, x1, x2, x3, top = (float(spec[k]) for k in ("x_start", "x_top", "x_end", "x_down", "top"))
    if not x0 < x1 <= x2 < x3:
        raise ConfigError(f"ramp needs x_start < x_top <= x_end < x_down, got {x0}, {x1}, {x2}, {x3}")
    prof = np.interp(xs, [x0, x1, x2, x3], [floor, floor + top, floor + top, floor])
    return prof


def _grid_axes(extent, res: float) -> tuple[np.ndarray, np.ndarray]:
    x_min, x_max, y_min, y_max = extent
    return np.arange(x_min, x_max + res / 2, res), np.arange(y_min, y_max + res / 2, res)


def _field(spec: dict, extent, res: float, floor: float) -> Field:
    gen = spec.get("generator")
    if gen not in FIELD_GENERATORS:
        raise ConfigError(f"field generator={gen!r} is not valid; choose one of: {', '.join(FIELD_GENERATORS)}")
    xs, ys = _grid_axes(extent, res)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    if gen == "ramp":
        h = np.repeat(_ramp(spec, extent, res, floor)[:, None], len(ys), axis=1)
    else:
        rng = np.random.default_rng(int(spec.get("seed", 0)))
        x0, x1 = float(spec["x_start"]), float(spec["x_end"])
        amp = float(spec["amplitude"])
        region = (gx >= x0) & (gx <= x1)
        if gen == "rocks":
            cell = float(spec["cell"])
            ix = np.floor((gx - x0) / cell).astype(int)
            iy = np.floor((gy - ys[0]) / cell).astype(int)
            slabs = rng.uniform(0.0, amp, size=(ix.max() + 2, iy.max() + 2))
            h = slabs[np.clip(ix, 0, None), np.clip(iy, 0, None)]
            fx = np.mod(gx - x0, cell)
            fy = np.mod(gy - ys[0], cell)
            w = float(spec["crack_width"])
            crack = (fx < w / 2) | (fx > cell - w / 2) | (fy < w / 2) | (fy > cell - w / 2)
            # slabs stand on a base as thick as the cracks are deep, so cracks reach the floor
            h = np.where(crack, 0.0, h + float(spec["crack_depth"]))
        else:
            h = np.zeros_like(gx)
            r = float(spec["radius"])
            for _ in range(int(spec["count"])):
                cx, cy = rng.uniform(x0, x1), rng.uniform(ys[0], ys[-1])
                a = rng.uniform(0.4 * amp, amp)
                h = np.maximum(h, a * np.exp(-((gx - cx) ** 2 + (gy - cy) ** 2) / (2 * r * r)))
        h = floor + np.where(region, h, 0.0)
    return Field(HeightMap(float(xs[0]), float(ys[0]), res, h))


def _primitive(spec: dict, floor: float, extent, res: float) -> Primitive:
    kind = spec.get("kind")
    if kind not in PRIMITIVE_KINDS:
        raise ConfigError(f"primitive kind={kind!r} is not valid; choose one of: {', '.join(PRIMITIVE_KINDS)}")
    try:
        if kind == "box":
            return Box(float(spec["x"]), float(spec["y"]), float(spec["sx"]), float(spec["sy"]),
                       float(spec["top"]), float(spec.get("bottom", floor)))
        if kind == "log":
            return Log(float(spec["x"]), float(spec["radius"]), float(spec["top"]))
        return _field(spec, extent, res, floor)
    except KeyError as exc:
        raise ConfigError(f"{kind} primitive {spec} lacks the key {exc}") from exc


def course_names() -> tuple[str, ...]:
    return tuple(load_yaml(config_path("courses"))["courses"].keys())


def load_course(name: str, obstacles: tuple[Obstacle, ...] = ()) -> Course:
    """The named course of ``config/courses.yaml``; ConfigError lists the valid names."""
    data = load_yaml(config_path("courses"))
    courses = data["courses"]
    if name not in courses:
        raise ConfigError(f"course={name!r} is not valid; choose one of: {', '.join(courses)}")
    spec = courses[name]
    e = data["extent"]
    extent = (float(e["x_min"]), float(e["x_max"]), float(e["y_min"]), float(e["y_max"]))
    floor = float(spec.get("floor", 0.0))
    res = float(data.get("field_resolution", DEFAULT_MAP_RESOLUTION))
    prims = tuple(_primitive(p, floor, extent, res) for p in spec.get("primitives", []))
    return Course(name, floor, float(spec["goal_x"]), prims, extent, tuple(obstacles))


def obstacle(x: float, y: float, height: float) -> Obstacle:
    """An unperceived obstacle with the configured footprint."""
    fp = load_yaml(config_path("courses"))["obstacle_footprint"]
    return Obstacle(float(x), float(y), float(height), float(fp["sx"]), float(fp["sy"]))


def course_height_map(name: str, resolution: float = DEFAULT_MAP_RESOLUTION) -> HeightMap:
    """The perceived height map of a named course (what the planner gets)."""
    return load_course(name).height_map(resolution)
