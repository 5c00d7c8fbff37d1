"""The walk video (ldog_tools/analysis/video.py): options, frame timing, and videos of a short recorded walk.

The recorded-walk tests decode the MP4 files ffmpeg wrote and compare them with references taken
from the bag directly (its RobotState stamps and SimStatus ground truth), not from the renderer's
own bookkeeping: the frame count against sim time x fps, and, with the fixed camera, the robot's
pixels (where the frame differs from the same frame rendered without the robot) against the
projection of the recorded base position through the camera's matrices.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest

from msg_defs import contract
from msg_defs.errors import ConfigError
from msg_defs.resources import config_path, load_yaml

WALK_DURATION = 6.0
"""s of sim time of the recorded walk: long enough to walk ~0.1 m on flat ground."""
OBSTACLE_HEIGHT = 0.02
COMMAND_TIMEOUT = 30.0
"""s (wall) the sim waits for a command before its safe stop: on a loaded machine the default 1 s could stop
the walk, and the fixed-camera test needs it to walk."""
FIXED_FPS = 5.0
"""The fixed-camera test needs the motion, not every frame."""
ROBOT_PIXEL_DIFFERENCE = 40
"""A pixel belongs to the robot where a colour channel differs by more than this (of 255) from the
frame without the robot: well above the encoder's noise on identical content."""
MIN_ROBOT_PIXELS = 200
MOTION_RATIO_RANGE = (0.5, 2.0)
"""The robot's pixel centroid moves between these multiples of the base's projected displacement."""


# -- options and frame timing (no walk) ----------------------------------------------------------
@pytest.mark.parametrize(("kwargs", "named"), [
    ({"fps": 0.5}, ("video fps=0.5", "[1, 120]")),
    ({"fps": float("nan")}, ("video fps=nan", "finite")),
    ({"width": 641}, ("video width=641", "even")),
    ({"height": 10}, ("video height=10", "[64, 3840]")),
    ({"width": 640.0}, ("video width=640.0", "integer")),
    ({"camera": "drone"}, ("video camera='drone'", "chase, fixed")),
    ({"quality": 11}, ("video quality=11", "[0, 10]")),
])
def test_video_options_refuse_bad_values_naming_value_and_range(kwargs, named) -> None:
    from ldog_tools.analysis.video import VideoOptions

    with pytest.raises(ConfigError) as info:
        VideoOptions(**kwargs)
    assert all(part in str(info.value) for part in named), str(info.value)


def test_default_options_render_at_least_15_frames_per_sim_second() -> None:
    from ldog_tools.analysis.video import VideoOptions

    assert VideoOptions().fps >= 15


@pytest.mark.parametrize(("duration", "fps", "frames"), [(2.0, 15.0, 31), (2.05, 15.0, 31), (1.999, 15.0, 30),
                                                         (0.0, 15.0, 1), (10.0, 24.0, 241)])
def test_frame_count_is_one_frame_at_the_start_and_one_every_period(duration, fps, frames) -> None:
    from ldog_tools.analysis.video import frame_count

    assert frame_count(duration, fps) == frames


def test_each_frame_shows_the_last_sample_at_or_before_its_time() -> None:
    from ldog_tools.analysis.video import frame_samples

    t = np.array([10.0, 10.03, 10.06, 10.09, 10.2, 10.21])  # irregular samples
    times, index = frame_samples(t, 10.0)
    np.testing.assert_allclose(times, [10.0, 10.1, 10.2])
    assert index.tolist() == [0, 3, 4]


def test_scene_refuses_inconsistent_arrays() -> None:
    from ldog_common.terrain import load_course
    from ldog_tools.analysis.video import WalkScene

    course = load_course("flat")
    with pytest.raises(Exception, match="shape"):
        WalkScene(np.zeros(3), np.zeros((3, 7)), course)
    with pytest.raises(Exception, match="ascending"):
        WalkScene(np.array([0.0, 1.0, 0.5]), np.zeros((3, contract.NQ)), course)
    with pytest.raises(Exception, match="foothold"):
        WalkScene(np.zeros(1), np.zeros((1, contract.NQ)), course, footholds=np.zeros((2, 3)), foothold_legs=("lf",))


def test_renderer_core_does_not_import_rclpy() -> None:
    code = "import sys, ldog_tools.analysis.video; print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_report_help_prints_usage_and_renders_nothing(tmp_path: Path, capsys, monkeypatch) -> None:
    from ldog_tools.analysis.report import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "--no-video" in out and "--camera {chase,fixed}" in out and "--fps" in out
    assert not any(tmp_path.iterdir())


def test_walk_no_video_option_reaches_the_walk_options() -> None:
    from ldog_tools.bringup.walk import parse_args

    assert parse_args([]).video and not parse_args(["--no-video"]).video


def test_experiment_video_of_an_unknown_trial_is_refused_before_any_walk(tmp_path: Path, capsys) -> None:
    from ldog_tools.experiments.experiment import main

    out = tmp_path / "exp"
    assert main(["table1", "--heights", "1", "--controllers", "HG-PD", "--seeds", "0", "--out", str(out),
                 "--video", "table1_HG-PD_h9_s0"]) == 2
    err = capsys.readouterr().err
    assert "table1_HG-PD_h9_s0" in err and "table1_HG-PD_h1_s0" in err
    assert not out.exists()


# -- a short recorded walk -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def recorded_walk(tmp_path_factory) -> Path:
    """A recorded composed walk of WALK_DURATION s on flat ground with an unperceived box (no report)."""
    from ldog_tools.bringup.walk import WalkOptions, walk

    out = tmp_path_factory.mktemp("video_walk") / "run"
    walk(WalkOptions(course="flat", duration=WALK_DURATION, obstacle_height=OBSTACLE_HEIGHT, composed=True, out=out,
                     report=False, video=False, sim_overrides={"command_timeout": COMMAND_TIMEOUT}))
    return out


def _bag_truth(run_dir: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(RobotState stamps, SimStatus stamps, SimStatus base positions) read from the bag directly."""
    from ldog_tools.recording.bag import BagReader

    reader = BagReader(run_dir / "bag")
    state_t, truth_t, truth_p = [], [], []
    for m in reader.messages([contract.TOPICS.robot_state, contract.TOPICS.sim_status]):
        msg = reader.decode(m)
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if m.topic == contract.TOPICS.robot_state:
            state_t.append(stamp)
        else:
            p = msg.base_pose_truth.position
            truth_t.append(stamp)
            truth_p.append((p.x, p.y, p.z))
    return np.array(state_t), np.array(truth_t), np.array(truth_p)


def _decode(path: Path) -> tuple[dict, np.ndarray]:
    frames = imageio_ffmpeg.read_frames(str(path))
    meta = next(frames)
    w, h = meta["size"]
    return meta, np.array([np.frombuffer(f, dtype=np.uint8).reshape(h, w, 3) for f in frames])


@pytest.mark.slow
def test_walk_records_the_obstacle_ground_truth_the_config_defines(recorded_walk: Path) -> None:
    sim = load_yaml(config_path("sim"))["ldog_sim"]["ros__parameters"]
    footprint = load_yaml(config_path("courses"))["obstacle_footprint"]
    boxes = json.loads((recorded_walk / "result.json").read_text())["obstacle_boxes"]
    assert boxes == [pytest.approx({"x": sim["obstacle_x"], "y": sim["obstacle_y"], "sx": footprint["sx"],
                                    "sy": footprint["sy"], "top": OBSTACLE_HEIGHT, "bottom": 0.0})]


@pytest.mark.slow
def test_report_renders_an_h264_video_with_a_frame_per_period_of_sim_time(recorded_walk: Path) -> None:
    from ldog_tools.analysis.report import main, write_report
    from ldog_tools.analysis.video import VIDEO_FILE, VideoOptions

    write_report(recorded_walk)  # the library call renders no video unless asked
    assert not (recorded_walk / VIDEO_FILE).exists()
    assert main([str(recorded_walk)]) == 0
    meta, frames = _decode(recorded_walk / VIDEO_FILE)
    state_t, _, _ = _bag_truth(recorded_walk)
    fps = VideoOptions().fps
    assert abs(len(frames) - (state_t.max() - state_t.min()) * fps) <= 1
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert meta["size"] == (VideoOptions().width, VideoOptions().height) and meta["fps"] == fps
    assert "walk.mp4" in (recorded_walk / "summary.md").read_text()


def _project(point_W: np.ndarray, view: tuple, projection: tuple, width: int, height: int) -> np.ndarray:
    """Pixel (u right, v down) of a point in W through OpenGL column-major matrices (as PyBullet gives them)."""
    V = np.array(view).reshape(4, 4).T
    P = np.array(projection).reshape(4, 4).T
    clip = P @ V @ np.append(point_W, 1.0)
    ndc = clip[:3] / clip[3]
    return np.array([(ndc[0] + 1) / 2 * width, (1 - ndc[1]) / 2 * height])


@pytest.mark.slow
def test_fixed_camera_sees_the_robot_move_along_world_x(recorded_walk: Path, tmp_path: Path) -> None:
    from ldog_tools.analysis.report import load_run
    from ldog_tools.analysis.video import SceneRenderer, VideoOptions, render_video, scene_from_run

    scene = scene_from_run(load_run(recorded_walk / "bag"), recorded_walk)
    opts = VideoOptions(fps=FIXED_FPS, camera="fixed", progress=False)
    empty = VideoOptions(fps=FIXED_FPS, camera="fixed", progress=False, show_robot=False)
    _, with_robot = _decode(render_video(scene, tmp_path / "robot.mp4", opts).path)
    _, without = _decode(render_video(scene, tmp_path / "empty.mp4", empty).path)
    assert with_robot.shape == without.shape, (with_robot.shape, without.shape)
    with SceneRenderer(scene, opts) as r:
        view, projection = r.view_matrix(0), r.projection
        assert r.view_matrix(len(r) - 1) == view  # fixed: one camera for the whole walk
    state_t, truth_t, truth_p = _bag_truth(recorded_walk)
    t0 = state_t.min()

    def base_at(t: float) -> np.ndarray:
        return truth_p[np.searchsorted(truth_t, t, side="right") - 1]

    centroids = []
    for k, (a, b) in enumerate(zip(with_robot, without, strict=True)):
        mask = np.abs(a.astype(int) - b.astype(int)).max(axis=2) > ROBOT_PIXEL_DIFFERENCE
        assert mask.sum() >= MIN_ROBOT_PIXELS, f"frame {k}: only {mask.sum()} robot pixels"
        v, u = np.nonzero(mask)
        centroids.append((u.mean(), v.mean()))
    moved = np.array(centroids[-1]) - np.array(centroids[0])
    t_last = t0 + (len(centroids) - 1) / FIXED_FPS
    p0, p1 = base_at(t0), base_at(t_last)
    assert p1[0] - p0[0] > 0.05, "the recorded walk must move forward for this test to mean anything"
    expected = (_project(p1, view, projection, opts.width, opts.height)
                - _project(p0, view, projection, opts.width, opts.height))
    x_dir = (_project(p0 + [1.0, 0.0, 0.0], view, projection, opts.width, opts.height)
             - _project(p0, view, projection, opts.width, opts.height))
    cosine = moved @ x_dir / (np.linalg.norm(moved) * np.linalg.norm(x_dir))
    assert cosine > 0.9, (moved, x_dir, p0, p1)  # along the image of +x
    ratio = np.linalg.norm(moved) / np.linalg.norm(expected)
    assert MOTION_RATIO_RANGE[0] < ratio < MOTION_RATIO_RANGE[1], (moved, expected, p0, p1)


@pytest.mark.slow
def test_experiment_video_of_an_inprocess_trial_reruns_it_and_renders_its_walk(tmp_path: Path, capsys) -> None:
    import io

    from ldog_tools.analysis.video import VideoOptions
    from ldog_tools.experiments.experiment import VIDEOS_DIR, render_trial_video
    from ldog_tools.experiments.experiment_config import ExperimentConfig
    from ldog_tools.experiments.experiment_runner import run_trials
    from ldog_tools.experiments.experiment_trials import Trial

    cfg = ExperimentConfig.load(None)
    trial = Trial("table1", "HG-PD", 0, height_cm=1.0)
    result = run_trials([trial], cfg, tmp_path, stream=io.StringIO()).results[0]
    assert result["runner"] == "inprocess"  # its arrays hold no plan: the video re-runs the trial
    small = VideoOptions(fps=2.0, width=160, height=90, progress=False)  # the timing, not the picture
    rendered = render_trial_video(trial, result, cfg, tmp_path, small)
    assert rendered.path == tmp_path / VIDEOS_DIR / f"{trial.trial_id}.mp4"
    meta, frames = _decode(rendered.path)
    assert meta["size"] == (small.width, small.height)
    assert abs(len(frames) - result["numbers"]["sim_time_s"] * small.fps) <= 1
    assert "warning" not in capsys.readouterr().err  # the re-run walked as the stored trial did
