"""WalkPlan sampling, plan.json and the ldog_plan CLI on a synthetic map file."""

import json

import numpy as np
import pytest

from ldog_common.walk_plan import WalkPlan
from ldog_planner.cli import main
from ldog_planner.plan import make_plan
from msg_defs import contract
from msg_defs.height_map import HeightMap

RES = 0.01


def _map() -> HeightMap:
    x = -0.4 + RES * np.arange(140)
    X, _ = np.meshgrid(x, -0.3 + RES * np.arange(60), indexing="ij")
    h = np.where(X > 0.35, 0.02, 0.0)  # a 2 cm step
    return HeightMap(-0.4, -0.3, RES, h)


@pytest.fixture(scope="module")
def plan() -> WalkPlan:
    return make_plan(_map(), (0.0, 0.0, 0.0), (0.6, 0.0))


def test_sample_feet_and_body(plan):
    for step in plan.steps[:8]:
        i = contract.LEGS.index(step.leg)
        before, during, after = (plan.sample(t) for t in (step.t_liftoff - 1e-6, 0.5 * (step.t_liftoff
                                                         + step.t_touchdown), step.t_touchdown + 1e-6))
        np.testing.assert_allclose(before.p_W_feet[i], step.start, atol=1e-9)
        np.testing.assert_allclose(after.p_W_feet[i], step.target, atol=1e-9)
        assert before.stance[i] and after.stance[i] and not during.stance[i]
        assert during.stance.sum() == 3
        for s in (before, after):  # feet rest at the switches: acceleration continuous (0 on both sides)
            assert np.linalg.norm(s.a_W_feet[i]) < 1e-6
    ts = np.linspace(0, plan.duration, 400)
    samples = [plan.sample(t) for t in ts]
    body = np.array([s.p_W_body for s in samples])
    com = []
    for s in samples:  # body = COG - R(quat) com_B
        x, y, z, w = s.quat_WB
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        com.append(R @ plan.com_offset_B)
    np.testing.assert_allclose(body, plan.cog.evaluate(ts) - np.array(com), atol=1e-12)
    assert np.ptp([s.quat_WB[1] for s in samples]) > 1e-3  # the body pitches over the 2 cm step
    a = np.array([plan.sample(t).a_W_body for t in plan.cog.knots[1:-1]])
    a_left = np.array([plan.sample(t - 1e-7).a_W_body for t in plan.cog.knots[1:-1]])
    np.testing.assert_allclose(a, a_left, atol=1e-3)  # no acceleration jumps at knots


def test_json_roundtrip(plan):
    back = WalkPlan.from_json(plan.to_json())
    for t in np.linspace(0, plan.duration, 37):
        a, b = plan.sample(t), back.sample(t)
        np.testing.assert_allclose(a.p_W_feet, b.p_W_feet)
        np.testing.assert_allclose(a.a_W_body, b.a_W_body)
        np.testing.assert_allclose(a.quat_WB, b.quat_WB)
        np.testing.assert_allclose(a.alpha_W, b.alpha_W)


def test_cli_writes_plan_and_plot(tmp_path):
    map_file = tmp_path / "map.json"
    map_file.write_text(json.dumps(_map().to_dict()))
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    assert main(["--map", str(map_file), "--goal", "0.6", "0", "--vx", "0.05", "--out", str(out),
                 "--plot", str(png)]) == 0
    d = json.loads(out.read_text())
    for key in ("feet", "initial_footholds", "steps", "cog", "dco", "si", "so", "params"):
        assert key in d
    assert d["feet"] == list(contract.LEGS)
    assert set(d["initial_footholds"]) == set(contract.LEGS)
    assert {"leg", "t_liftoff", "t_touchdown", "from", "to"} <= set(d["steps"][0])
    assert [s["leg"] for s in d["steps"][:4]] == list(contract.SWING_ORDER)
    t = np.array(d["cog"]["t"])
    assert np.max(np.diff(t)) <= 0.01 + 1e-12 and len(d["cog"]["p"]) == len(t)
    assert d["params"]["v_x"] == 0.05 and len(d["dco"]) > 0
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    assert main(["--map", str(map_file), "--planner", "polygon", "--goal", "0.6", "0",
                 "--out", str(tmp_path / "poly.json")]) == 0


@pytest.mark.parametrize("argv, words", [
    (["--vx", "-1"], "--vx"),
    (["--vx", "0.9"], "--vx"),
    (["--step-length", "0"], "--step-length"),
    (["--planner", "spline"], "--planner"),
    (["--goal", "nan", "0"], "--goal"),
])
def test_cli_bad_input_exit_2(tmp_path, capsys, argv, words):
    map_file = tmp_path / "map.json"
    map_file.write_text(json.dumps(_map().to_dict()))
    out = tmp_path / "plan.json"
    assert main(["--map", str(map_file), "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err
    assert not out.exists() and list(tmp_path.iterdir()) == [map_file]


def test_cli_missing_args_and_bad_files(tmp_path, capsys):
    assert main(["--out", str(tmp_path / "p.json")]) == 2  # no --course / --map
    assert main(["--map", str(tmp_path / "missing.json"), "--out", str(tmp_path / "p.json")]) == 2
    assert main(["--course", "moon", "--out", str(tmp_path / "p.json")]) == 2
    assert not (tmp_path / "p.json").exists()
