"""Video of a walk (``runs/<t>/walk.mp4``), rendered from what the run recorded.

No ROS, no display, no GPU: a private PyBullet client in DIRECT mode with its software
renderer (``ER_TINY_RENDERER``) holds the course (a checkerboard floor; the primitives and the
unperceived obstacle built by the simulator's own ``add_primitive``), the planned footholds as small
spheres and the robot's URDF. Each frame poses the robot at the recorded ground truth
(base pose X_WB, joint angles) of the last sample at or before the frame's sim time, points
the camera (``chase``: behind and to the right of the body, following it through a low-pass
filter so the gait's sway does not shake the picture; ``fixed``: a side view of the whole walk),
renders, writes the sim time and the controller's name on it with Pillow, and hands it to
ffmpeg (``imageio-ffmpeg``: H.264, yuv420p, so browsers play it).

``WalkScene`` is what the renderer needs; ``scene_from_run`` builds it from a recorded run
(``report.load_run`` of the bag, and the bring-up's ``result.json`` next to it for the course and
the obstacle's ground truth), ``scene_from_record`` from an in-process walk (``batch.WalkRecord``).
Frame k shows sim time t_0 + k / fps, for k = 0 .. floor((t_end - t_0) fps).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from ldog_common.terrain import Box, Course, Field, load_course
from msg_defs import contract
from msg_defs.errors import ConfigError, LdogError, check_choice, check_range

VIDEO_FILE = "walk.mp4"
CAMERAS = ("chase", "fixed")
DEFAULT_FPS = 15.0
FPS_RANGE = (1.0, 120.0)
DEFAULT_WIDTH, DEFAULT_HEIGHT = 640, 360
SIZE_RANGE = (64, 3840)
"""Pixels; both sides even (yuv420p halves the chroma planes)."""
DEFAULT_QUALITY = 6
QUALITY_RANGE = (0, 10)
"""imageio-ffmpeg's quality scale (10: best, largest file)."""
MACRO_BLOCK = 2
"""ffmpeg would otherwise scale the frames to multiples of 16 pixels; yuv420p needs only even sides."""
FRAME_TIME_TOLERANCE = 1e-9
"""s: a frame at the last sample's time is still inside the run despite rounding."""

FIELD_OF_VIEW_DEG = 50.0
"""Vertical field of view of the camera."""
NEAR_PLANE, FAR_PLANE = 0.02, 20.0
"""m: the camera's clipping distances."""
UP_W = (0.0, 0.0, 1.0)
CHASE_OFFSET_W = (-0.40, -0.75, 0.35)
"""m: the chasing camera's eye relative to the (filtered) body origin, in W: behind, to the right, above."""
CHASE_SMOOTHING_TIME = 0.4
"""s: time constant of the first-order filter the chasing camera's target follows the body through."""
FIXED_ELEVATION_DEG = 20.0
"""The fixed camera looks along +y (world +x to the image's right) from this far above the horizontal."""
FIXED_MARGIN = 0.35
"""m: the fixed camera shows this much beyond the walked path at each end."""
FIXED_MIN_DISTANCE = 0.8
"""m: the fixed camera's least distance from the walk's midpoint."""
LIGHT_DIRECTION_W = (0.4, -0.6, 1.0)
"""Direction towards the light, in W."""

CHECKER_SIZE = 0.1
"""m: the floor is a checkerboard of squares this large, so that the motion over a flat floor shows."""
CHECKER_SHADES = ((168, 156, 142), (140, 128, 116))
"""RGB of the floor's light and dark squares (around the simulator's TERRAIN_COLOR)."""
CHECKER_TEXELS = 8
"""Texture pixels per square (the renderer samples the nearest one, so the edges stay sharp)."""
FOOTHOLD_RADIUS = 0.008
"""m: radius of the sphere that marks a planned foothold (the foot itself: 0.0125 m in config/robot.yaml)."""
LEG_COLORS = {"lf": (0.95, 0.75, 0.10, 1.0), "rf": (0.10, 0.75, 0.95, 1.0),
              "lh": (0.95, 0.45, 0.85, 1.0), "rh": (0.35, 0.85, 0.35, 1.0)}
"""Colour of each leg's planned footholds."""

TEXT_HEIGHT_FRACTION = 0.05
"""Overlay text height as a fraction of the frame height."""
TEXT_MARGIN_FRACTION = 0.02
TEXT_COLOR = (255, 255, 255)
TEXT_OUTLINE_COLOR = (0, 0, 0)
TEXT_OUTLINE_FRACTION = 0.12
"""Outline width as a fraction of the text height: legible on the white sky and the floor alike."""

PROGRESS_BAR_WIDTH = 30
"""Characters of the progress bar."""
PROGRESS_LOG_STEP = 0.1
"""Off a terminal, the progress is written once per this fraction of the frames (no carriage returns in logs)."""


@dataclass(frozen=True)
class VideoOptions:
    """How to render: frame rate (frames per second of sim time), size (pixels), camera and encoder."""

    fps: float = DEFAULT_FPS
    width: int = DEFAULT_WIDTH
    height: int = DEFAULT_HEIGHT
    camera: str = "chase"
    shadows: bool = False
    """Shadows (the software renderer takes 2-4x the time per frame: bench/bench_render.py)."""
    show_robot: bool = True
    """False: the course, obstacle and footholds only (a background, e.g. to find the robot's pixels)."""
    quality: int = DEFAULT_QUALITY
    progress: bool = True
    """A progress bar on stderr while rendering."""

    def __post_init__(self) -> None:
        check_range("video fps", self.fps, *FPS_RANGE)
        for name in ("width", "height"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ConfigError(f"video {name}={value!r} must be an integer number of pixels")
            check_range(f"video {name}", value, *SIZE_RANGE)
            if value % 2:
                raise ConfigError(f"video {name}={value} must be even (H.264 in yuv420p halves the colour planes)")
        check_choice("video camera", self.camera, CAMERAS)
        if not isinstance(self.quality, int) or isinstance(self.quality, bool):
            raise ConfigError(f"video quality={self.quality!r} must be an integer in {list(QUALITY_RANGE)}")
        check_range("video quality", self.quality, *QUALITY_RANGE)


@dataclass(frozen=True)
class WalkScene:
    """What a video shows: samples of the robot's ground truth, the course and the plan's footholds.

    ``q`` (N, 19): pinocchio configurations at the sim times ``t`` (N,), ascending: X_WB (position m,
    quaternion x y z w) and the joint angles in the contract order. ``terrain``: floor and primitives
    (its own obstacles are not drawn); ``obstacles``: the unperceived boxes, ground truth in W.
    ``footholds`` (K, 3): planned p_W_foot, of the legs ``foothold_legs``.
    """

    t: np.ndarray
    q: np.ndarray
    terrain: Course
    obstacles: tuple[Box, ...] = ()
    footholds: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    foothold_legs: tuple[str, ...] = ()
    controller: str = ""
    label: str = ""
    """Further text for the overlay, e.g. the course's name."""
    warnings: tuple[str, ...] = ()
    """What the scene had to guess (e.g. a run without a record of its obstacle)."""

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float).reshape(-1)
        q = np.asarray(self.q, dtype=float)
        if not len(t):
            raise LdogError("a walk video needs at least one sample of the robot's state")
        if q.shape != (len(t), contract.NQ):
            raise LdogError(f"scene q has shape {q.shape}; expected ({len(t)}, {contract.NQ}) for {len(t)} times")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise LdogError("scene times and configurations must be finite")
        if np.any(np.diff(t) < 0):
            raise LdogError("scene times must be ascending")
        feet = np.asarray(self.footholds, dtype=float).reshape(-1, 3)
        if len(feet) != len(self.foothold_legs):
            raise LdogError(f"{len(feet)} footholds but {len(self.foothold_legs)} foothold legs")
        for leg in self.foothold_legs:
            check_choice("foothold leg", leg, contract.LEGS)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "footholds", feet)
        object.__setattr__(self, "foothold_legs", tuple(self.foothold_legs))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def frame_count(duration: float, fps: float) -> int:
    """Frames of a video of ``duration`` s of sim time: one at t_0, then one every 1/fps s up to the end."""
    return math.floor((duration + FRAME_TIME_TOLERANCE) * fps) + 1


def frame_samples(t: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(frame times, index of the sample each frame shows: the last one at or before its time)."""
    times = t[0] + np.arange(frame_count(float(t[-1] - t[0]), fps)) / fps
    index = np.clip(np.searchsorted(t, times + FRAME_TIME_TOLERANCE, side="right") - 1, 0, len(t) - 1)
    return times, index


def chase_targets(p_W_B: np.ndarray, fps: float, tau: float = CHASE_SMOOTHING_TIME) -> np.ndarray:
    """The body origin of each frame through a first-order low-pass filter (time constant ``tau`` s)."""
    alpha = 1.0 - math.exp(-1.0 / (fps * tau))
    out = np.empty_like(p_W_B)
    state = p_W_B[0].copy()
    for k, p in enumerate(p_W_B):
        state += alpha * (p - state)
        out[k] = state
    return out


def fixed_eye_target(p_W_B: np.ndarray, aspect: float) -> tuple[np.ndarray, np.ndarray]:
    """A side view of the whole walk: (eye, target) in W, the target at the middle of the walked path."""
    lo, hi = p_W_B.min(axis=0), p_W_B.max(axis=0)
    target = (lo + hi) / 2
    half_fov_h = math.atan(math.tan(math.radians(FIELD_OF_VIEW_DEG) / 2) * aspect)
    distance = max(FIXED_MIN_DISTANCE, ((hi[0] - lo[0]) / 2 + FIXED_MARGIN) / math.tan(half_fov_h))
    el = math.radians(FIXED_ELEVATION_DEG)
    return target + distance * np.array([0.0, -math.cos(el), math.sin(el)]), target


class _ProgressBar:
    """``[#####.....]  45%  430/966 frames, 12 s`` on ``stream``: redrawn in place on a terminal,
    otherwise one line per ``PROGRESS_LOG_STEP`` of the frames."""

    def __init__(self, total: int, what: str, stream: TextIO | None) -> None:
        self.total, self.what, self.stream = total, what, stream
        self.tty = stream is not None and stream.isatty()
        self.t0 = time.perf_counter()
        self.next_log = 0.0

    def update(self, done: int) -> None:
        if self.stream is None:
            return
        frac = done / self.total
        if not self.tty and frac < self.next_log and done < self.total:
            return
        self.next_log = frac + PROGRESS_LOG_STEP
        filled = round(frac * PROGRESS_BAR_WIDTH)
        line = (f"{self.what} [{'#' * filled}{'.' * (PROGRESS_BAR_WIDTH - filled)}] {frac:4.0%} "
                f"{done}/{self.total} frames, {time.perf_counter() - self.t0:.0f} s")
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        if self.tty and done == self.total:
            self.stream.write("\n")
        self.stream.flush()


class SceneRenderer:
    """The scene in a private PyBullet client; ``frame(k)`` renders frame k as (height, width, 3) uint8."""

    def __init__(self, scene: WalkScene, options: VideoOptions = VideoOptions()) -> None:
        import pybullet as pb

        from ldog_sim.physics import OBSTACLE_COLOR, TERRAIN_COLOR, add_primitive

        self.pb, self.scene, self.options = pb, scene, options
        self.times, self.index = frame_samples(scene.t, options.fps)
        self.client = pb.connect(pb.DIRECT)
        try:
            self._add_floor(scene.terrain)
            for prim in scene.terrain.primitives:
                add_primitive(self.client, prim, TERRAIN_COLOR)
            for box in scene.obstacles:
                add_primitive(self.client, box, OBSTACLE_COLOR)
            self._add_footholds()
            self.robot = self._load_robot() if options.show_robot else None
            aspect = options.width / options.height
            self.projection = pb.computeProjectionMatrixFOV(FIELD_OF_VIEW_DEG, aspect, NEAR_PLANE, FAR_PLANE)
            p_W_B = scene.q[self.index, :3]
            if options.camera == "chase":
                targets = chase_targets(p_W_B, options.fps)
                self._views = [pb.computeViewMatrix((tg + CHASE_OFFSET_W).tolist(), tg.tolist(), UP_W)
                               for tg in targets]
            else:
                eye, target = fixed_eye_target(scene.q[:, :3], aspect)
                self._views = [pb.computeViewMatrix(eye.tolist(), target.tolist(), UP_W)] * len(self.times)
            self._font = _font(options.height)
        except BaseException:
            self.close()
            raise

    # -- world ---------------------------------------------------------------------------------
    def _call(self, fn, *args, **kwargs):
        return fn(*args, physicsClientId=self.client, **kwargs)

    def _add_floor(self, course: Course) -> None:
        """The floor slab's top face as a checkerboard: one textured quad whose texture coordinates are
        world x, y in units of two squares (the 2 x 2 squares of the texture repeat across it)."""
        import tempfile

        from PIL import Image

        pb = self.pb
        from ldog_sim.physics import floor_box

        slab = floor_box(course)
        x0, x1, y0, y1 = slab.x - slab.sx / 2, slab.x + slab.sx / 2, slab.y - slab.sy / 2, slab.y + slab.sy / 2
        corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        shape = self._call(pb.createVisualShape, pb.GEOM_MESH, vertices=[[x, y, slab.top] for x, y in corners],
                           indices=[0, 1, 2, 0, 2, 3], normals=[list(UP_W)] * len(corners),
                           uvs=[[x / (2 * CHECKER_SIZE), y / (2 * CHECKER_SIZE)] for x, y in corners])
        body = self._call(pb.createMultiBody, baseMass=0.0, baseVisualShapeIndex=shape)
        light, dark = (np.array(c, dtype=np.uint8) for c in CHECKER_SHADES)
        pattern = np.array([[light, dark], [dark, light]])
        texture = np.repeat(np.repeat(pattern, CHECKER_TEXELS, axis=0), CHECKER_TEXELS, axis=1)
        with tempfile.TemporaryDirectory() as tmp:  # PyBullet loads textures from files only
            file = Path(tmp) / "checker.png"
            Image.fromarray(texture).save(file)
            tex = self._call(pb.loadTexture, str(file))
        self._call(pb.changeVisualShape, body, -1, textureUniqueId=tex, rgbaColor=[1.0, 1.0, 1.0, 1.0])

    def _add_footholds(self) -> None:
        pb = self.pb
        for leg, color in LEG_COLORS.items():
            mine = [p.tolist() for p, lg in zip(self.scene.footholds, self.scene.foothold_legs, strict=True)
                    if lg == leg]
            if mine:
                shape = self._call(pb.createVisualShape, pb.GEOM_SPHERE, radius=FOOTHOLD_RADIUS, rgbaColor=color)
                for p in mine:  # visual only: nothing collides in this world
                    self._call(pb.createMultiBody, baseMass=0.0, baseVisualShapeIndex=shape, basePosition=p)

    def _load_robot(self) -> int:
        from msg_defs.resources import urdf_path

        pb = self.pb
        body = self._call(pb.loadURDF, str(urdf_path()))
        joints = range(self._call(pb.getNumJoints, body))
        by_name = {self._call(pb.getJointInfo, body, j)[1].decode(): j for j in joints}
        missing = [n for n in contract.JOINT_NAMES if n not in by_name]
        if missing:
            raise LdogError(f"the URDF {urdf_path()} lacks the joints {missing}")
        self._joint_ids = [by_name[n] for n in contract.JOINT_NAMES]
        self._r_B_com = np.asarray(self._call(pb.getDynamicsInfo, body, -1)[3])
        return body

    def _pose_robot(self, q: np.ndarray) -> None:
        from ldog_sim.conversions import pin_to_bullet

        base, joints, _ = pin_to_bullet(q, np.zeros(contract.NV), self._r_B_com)
        self._call(self.pb.resetBasePositionAndOrientation, self.robot, base.p_W_com.tolist(), base.quat_WB.tolist())
        for jid, angle in zip(self._joint_ids, joints, strict=True):
            self._call(self.pb.resetJointState, self.robot, jid, float(angle))

    # -- frames --------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.times)

    def view_matrix(self, k: int) -> tuple[float, ...]:
        """Frame k's view matrix (OpenGL, column-major 16 floats, as PyBullet gives it)."""
        return self._views[k]

    def raw_frame(self, k: int) -> np.ndarray:
        """Frame k without the text overlay, (height, width, 3) uint8."""
        pb, o = self.pb, self.options
        if self.robot is not None:
            self._pose_robot(self.scene.q[self.index[k]])
        _, _, rgba, _, _ = self._call(pb.getCameraImage, o.width, o.height, self._views[k], self.projection,
                                      renderer=pb.ER_TINY_RENDERER, shadow=int(o.shadows),
                                      lightDirection=list(LIGHT_DIRECTION_W), flags=pb.ER_NO_SEGMENTATION_MASK)
        return np.asarray(rgba, dtype=np.uint8).reshape(o.height, o.width, 4)[:, :, :3]

    def frame(self, k: int) -> np.ndarray:
        """Frame k with the sim time, the controller's name and the label written on it."""
        return self.overlay(self.raw_frame(k), self.times[k] - self.scene.t[0])

    def overlay(self, image: np.ndarray, t: float) -> np.ndarray:
        from PIL import Image, ImageDraw

        img = Image.fromarray(image)
        draw = ImageDraw.Draw(img)
        size = self._font.size
        margin = round(TEXT_MARGIN_FRACTION * self.options.height)
        stroke = max(1, round(TEXT_OUTLINE_FRACTION * size))
        style = {"font": self._font, "fill": TEXT_COLOR, "stroke_width": stroke, "stroke_fill": TEXT_OUTLINE_COLOR}
        draw.text((margin, margin), f"t = {t:6.2f} s", **style)
        if self.scene.controller:
            draw.text((margin, margin + round(1.3 * size)), self.scene.controller, **style)
        if self.scene.label:
            draw.text((self.options.width - margin, margin), self.scene.label, anchor="ra", **style)
        return np.asarray(img)

    def close(self) -> None:
        if self.client >= 0 and self.pb.isConnected(physicsClientId=self.client):
            self.pb.disconnect(physicsClientId=self.client)
        self.client = -1

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _font(frame_height: int):
    from PIL import ImageFont

    return ImageFont.load_default(size=max(1, round(TEXT_HEIGHT_FRACTION * frame_height)))


@dataclass(frozen=True)
class VideoResult:
    path: Path
    frames: int
    sim_time: float
    wall_time: float
    warnings: tuple[str, ...] = ()

    @property
    def seconds_per_sim_second(self) -> float:
        return self.wall_time / self.sim_time if self.sim_time > 0 else float("nan")


def render_video(scene: WalkScene, path: Path, options: VideoOptions = VideoOptions(),
                 stream: TextIO | None = None) -> VideoResult:
    """Render ``scene`` to the MP4 file ``path`` (written next to it first, then renamed into place);
    the progress bar goes to ``stream`` (default: stderr) unless ``options.progress`` is off."""
    import imageio_ffmpeg

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.stem}.partial{path.suffix}")  # ffmpeg picks the container by the suffix
    t0 = time.perf_counter()
    with SceneRenderer(scene, options) as renderer:
        bar = _ProgressBar(len(renderer), f"video {path.name}",
                           (stream or sys.stderr) if options.progress else None)
        writer = imageio_ffmpeg.write_frames(str(partial), (options.width, options.height), fps=options.fps,
                                             codec="libx264", pix_fmt_out="yuv420p", quality=options.quality,
                                             macro_block_size=MACRO_BLOCK, ffmpeg_log_level="error",
                                             output_params=["-movflags", "+faststart"])
        try:
            writer.send(None)  # starts ffmpeg
            for k in range(len(renderer)):
                writer.send(np.ascontiguousarray(renderer.frame(k)).tobytes())
                bar.update(k + 1)
            writer.close()
            os.replace(partial, path)
        finally:
            writer.close()
            partial.unlink(missing_ok=True)
        frames = len(renderer)
    return VideoResult(path, frames, scene.duration, time.perf_counter() - t0, scene.warnings)


# -- scenes --------------------------------------------------------------------------------------
def plan_footholds(plan) -> tuple[np.ndarray, tuple[str, ...]]:
    """A WalkPlan's start footholds and every step's target: (K, 3) p_W_foot and their legs."""
    if plan is None:
        return np.zeros((0, 3)), ()
    feet = [*np.asarray(plan.initial_footholds, dtype=float), *(s.target for s in plan.steps)]
    return np.array(feet).reshape(-1, 3), (*contract.LEGS, *(s.leg for s in plan.steps))


def controller_label(controller: str, servo: str | None) -> str:
    return f"{controller} (servo {servo})" if controller and servo else controller


def _height_map_course(hmap, name: str) -> Course:
    """A course that is the recorded height map: its lowest cell the floor, the map one height field over it."""
    heights = np.where(np.isfinite(hmap.heights), hmap.heights, np.nanmin(hmap.heights))
    grid = type(hmap)(hmap.x0, hmap.y0, hmap.resolution, heights)
    extent = (grid.x0, grid.x_max, grid.y0, grid.y_max)
    return Course(name, float(heights.min()), grid.x_max, (Field(grid),), extent)


def _recorded_height_map(bag: Path):
    """The last /ldog/height_map of ``bag`` (a msg_defs HeightMap), or None if it has none."""
    from ldog_tools.recording.bag import BagReader
    from msg_defs import convert

    reader = BagReader(bag, require_metadata=False)
    topic = contract.TOPICS.height_map
    if topic not in reader.types:
        return None
    last = None
    for m in reader.messages([topic]):
        last = reader.decode(m)
    return None if last is None else convert.height_map_from_msg(last)


def _recorded_obstacles(result: dict, warnings: list[str]) -> tuple[Box, ...]:
    """The unperceived obstacles of a run: ``result.json``'s ground truth, else rebuilt from its options."""
    if "obstacle_boxes" in result:
        return tuple(Box(**b) for b in result["obstacle_boxes"])
    opts = result.get("options")
    if not opts:
        warnings.append("no result.json with the run's options: the unperceived obstacle is not shown")
        return ()
    from ldog_sim.physics import course_of
    from ldog_sim.sim_config import SimConfig

    params = {"course": opts["course"], "obstacle_height": float(opts.get("obstacle_height", 0.0))}
    params |= {k: float(opts[k]) for k in ("obstacle_x", "obstacle_y") if opts.get(k) is not None}
    boxes = course_of(SimConfig.from_params(params)).obstacle_boxes
    if boxes:
        warnings.append("result.json has no obstacle_boxes (an older run): the obstacle is rebuilt from its "
                        "options and today's config/sim.yaml and config/courses.yaml")
    return boxes


def scene_from_run(run, run_dir: Path) -> WalkScene:
    """The scene of a recorded run: ``run`` is ``report.load_run`` of its bag, ``run_dir`` holds the bag and,
    from ``ldog_walk``, ``result.json`` (course name, options, obstacle ground truth).

    The base pose is the sim's ground truth (SimStatus) of each robot-state tick, the joint angles the
    robot state's (the sim's joint encoders; equal to the truth unless the run configured their noise or
    latency). Without ``result.json`` the terrain is the bag's height map (the planner's view)."""
    from ldog_tools.analysis.report import BAG_DIR

    run_dir = Path(run_dir)
    warnings: list[str] = []
    result_file = run_dir / "result.json"
    result = json.loads(result_file.read_text()) if result_file.is_file() else {}
    opts = result.get("options", {})
    q = np.array(run.q, dtype=float)
    if len(run.truth_t):
        i = np.clip(np.searchsorted(run.truth_t, run.t, side="right") - 1, 0, len(run.truth_t) - 1)
        q[:, 0:3], q[:, 3:7] = run.truth_pos[i], run.truth_quat[i]
    else:
        warnings.append("the bag has no SimStatus ground truth: the base pose is the measured one")
    if opts.get("course"):
        terrain, label = load_course(opts["course"]), opts["course"]
    else:
        bag = run_dir / BAG_DIR if (run_dir / BAG_DIR).is_dir() else run_dir
        hmap = _recorded_height_map(bag)
        if hmap is None:
            warnings.append("neither result.json nor a height map in the bag: the terrain is drawn flat")
            terrain, label = load_course("flat"), ""
        else:
            warnings.append("no result.json: the terrain is the bag's height map (the planner's view)")
            terrain, label = _height_map_course(hmap, "recorded height map"), ""
    feet, legs = plan_footholds(run.plan)
    controller = getattr(run, "controller", "") or opts.get("controller", "")
    return WalkScene(run.t, q, terrain, _recorded_obstacles(result, warnings), feet, legs,
                     controller_label(controller, opts.get("servo")), label, tuple(warnings))


def scene_from_record(rec, sim_config, controller: str, servo: str | None = None) -> WalkScene:
    """The scene of an in-process walk (``batch.WalkRecord``, whose ``q`` is the ground truth) of ``sim_config``."""
    from ldog_sim.physics import course_of

    course = course_of(sim_config)
    feet, legs = plan_footholds(rec.plan)
    return WalkScene(rec.t, rec.q, course, course.obstacle_boxes, feet, legs, controller_label(controller, servo),
                     sim_config.course)


def render_run(run_dir: Path, options: VideoOptions = VideoOptions(), run=None,
               stream: TextIO | None = None) -> VideoResult:
    """``run_dir/walk.mp4`` of a recorded run (``run``: its ``report.load_run``, if the caller has it)."""
    from ldog_tools.analysis.report import BAG_DIR, load_run

    run_dir = Path(run_dir)
    if run is None:
        run = load_run(run_dir / BAG_DIR if (run_dir / BAG_DIR).is_dir() else run_dir)
    return render_video(scene_from_run(run, run_dir), run_dir / VIDEO_FILE, options, stream)


def add_video_arguments(ap) -> None:
    """The video options of the command-line tools (``options_from_args`` reads them back)."""
    g = ap.add_argument_group("video")
    g.add_argument("--fps", type=float, default=DEFAULT_FPS, help="frames per second of sim time (default %(default)s)")
    g.add_argument("--width", type=int, default=DEFAULT_WIDTH, help="pixels, even (default %(default)s)")
    g.add_argument("--height", type=int, default=DEFAULT_HEIGHT, help="pixels, even (default %(default)s)")
    g.add_argument("--camera", choices=CAMERAS, default="chase",
                   help="chase: follows the body; fixed: a side view of the whole walk (default %(default)s)")
    g.add_argument("--shadows", action="store_true", help="render shadows (2-4x the time per frame)")


def options_from_args(a) -> VideoOptions:
    return VideoOptions(fps=a.fps, width=a.width, height=a.height, camera=a.camera, shadows=a.shadows)
