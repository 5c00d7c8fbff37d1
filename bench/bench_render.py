"""Cost of the walk video (ldog_tools/analysis/video.py): seconds of rendering per second of sim time.

The scene is an in-process walk (``batch.run_walk``, WALK_TIME s of sim time on the ``logs`` course
with its unperceived box: terrain, obstacle, footholds and robot all in view). Per case, the median
over the walk's frames of the time to pose the robot and render one frame with PyBullet's software
renderer (``ER_TINY_RENDERER``, DIRECT mode, no display), and of the text overlay; then the whole
``render_video`` (posing, rendering, overlay and H.264 encoding by ffmpeg) of the default case, as
wall seconds per sim second at the default frame rate. Wall clock (``perf_counter``) on a shared
machine: single figures are noisy. Prints figures and ratios; no asserts.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ldog_sim.sim_config import SimConfig
from ldog_tools.analysis.video import SceneRenderer, VideoOptions, render_video, scene_from_record
from ldog_tools.bringup.batch import run_walk

WALK_TIME = 6.0
"""s of sim time of the benchmark walk."""
COURSE = "logs"
OBSTACLE_HEIGHT = 0.02
CONTROLLER = "LG-F/ID"
DEMO_SIM_TIME = 90.0
"""s: ``make demo``'s time limit (DEMO_TIME), for the projected render time of a whole demo walk."""
SMALL_SIZE = (320, 180)
CASES = {
    "chase 640x360": {},
    "fixed 640x360": {"camera": "fixed"},
    "chase 640x360 shadows": {"shadows": True},
    f"chase {SMALL_SIZE[0]}x{SMALL_SIZE[1]}": {"width": SMALL_SIZE[0], "height": SMALL_SIZE[1]},
}
"""VideoOptions of each case; the first is the default."""


def _frame_times(scene, options: VideoOptions) -> tuple[float, float]:
    """Median seconds per frame of (pose + render, overlay) over the scene's frames."""
    render, overlay = [], []
    with SceneRenderer(scene, options) as r:
        for k in range(len(r)):
            t0 = time.perf_counter()
            img = r.raw_frame(k)
            t1 = time.perf_counter()
            r.overlay(img, float(r.times[k]))
            render.append(t1 - t0)
            overlay.append(time.perf_counter() - t1)
    return float(np.median(render)), float(np.median(overlay))


def main() -> None:
    sim = SimConfig(course=COURSE, obstacle_height=OBSTACLE_HEIGHT)
    rec = run_walk(sim, CONTROLLER, time_limit=WALK_TIME)
    scene = scene_from_record(rec, sim, CONTROLLER)
    base = VideoOptions(progress=False)
    print(f"scene: {COURSE}, {scene.duration:.1f} s sim time, {len(scene.footholds)} footholds, "
          f"{base.fps:g} frames per sim second")
    print(f"{'case':>24} {'render ms':>10} {'overlay ms':>11} {'render s per sim s':>19} {'vs default':>11}")
    first = None
    for name, kwargs in CASES.items():
        opts = replace(base, **kwargs)
        render, overlay = _frame_times(scene, opts)
        per_sim = (render + overlay) * opts.fps
        first = first or per_sim
        print(f"{name:>24} {render * 1e3:10.1f} {overlay * 1e3:11.1f} {per_sim:19.2f} {per_sim / first:10.2f}x")
    with tempfile.TemporaryDirectory() as tmp:
        result = render_video(scene, Path(tmp) / "bench.mp4", base)
        size = result.path.stat().st_size
    whole = result.seconds_per_sim_second
    print(f"render_video (default, with H.264 encoding): {result.frames} frames in {result.wall_time:.1f} s wall = "
          f"{whole:.2f} s per sim s ({whole / first:.2f}x the frames alone), {size / 1e3 / scene.duration:.0f} kB "
          f"per sim s; a {DEMO_SIM_TIME:.0f} s make-demo walk: ~{whole * DEMO_SIM_TIME:.0f} s")


if __name__ == "__main__":
    main()
