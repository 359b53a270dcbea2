"""The real ``stereoviz evaluate`` and ``stereoviz calibrate`` commands on a small recording the
simulator renders here (three frames of a tiny room, the shipped rig with its default
calibration error), scored with the shipped depth/size models."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _cli import run_cli  # noqa: E402

from stereoviz.models.detector import default_model_path  # noqa: E402

WORLD = {
    "name": "evaluate_test",
    "seed": 4,
    "room": {"size": [12, 8], "height": 2.8},
    "floor": {"material": "wood", "color": [0.55, 0.4, 0.25]},
    "wall_material": {"material": "paint", "color": [0.82, 0.8, 0.74]},
    "lighting": {
        "ambient": 0.4,
        "lights": [{"type": "point", "position": [1.5, 0.0, 2.5], "intensity": 0.8}],
    },
    # Five objects 2.0-3.0 m from the cameras (the robot starts at x = -0.5, its cameras
    # 0.1 m ahead of it), apart in the image and fully in view.
    "objects": [
        {"class": "bottle", "position": [1.6, 0.45], "size": [0.08, 0.3]},
        {"class": "jug", "position": [1.8, -0.5], "size": [0.15, 0.22]},
        {"class": "book", "position": [2.1, 0.95], "size": [0.17, 0.03, 0.24],
         "variant": "standing", "yaw": 1.57},
        {"class": "bottle", "position": [2.35, -0.05], "size": [0.07, 0.28]},
        {"class": "jug", "position": [2.6, -1.0], "size": [0.14, 0.24]},
    ],
    "path": {"waypoints": [[-0.5, 0.0], [1.0, 0.0]], "at_end": "stop", "speed": 0.5},
}  # fmt: skip


@pytest.fixture(scope="module")
def small_recording(tmp_path_factory) -> Path:
    from stereoviz.sim.simulate import SimulationConfig, simulate_recording
    from stereoviz.sim.worlds import parse_world

    path = tmp_path_factory.mktemp("evaluate") / "small.mcap"
    simulate_recording(parse_world(WORLD, "<test>"), path, SimulationConfig(duration_s=0.3))
    return path


@pytest.mark.slow
def test_evaluate_true_boxes_meets_the_targets(small_recording, tmp_path):
    plots = tmp_path / "plots"
    res = run_cli("evaluate", str(small_recording), "--boxes", "gt", "--json", "-o", str(plots))
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["boxes"] == "gt" and doc["frames"] == 3
    assert doc["objects"] == 15  # five objects, fully visible, in three frames
    assert doc["pairing"]["rate"] == 1.0 and doc["pairing"]["accuracy"] == 1.0
    assert doc["coverage"] == {"analytic": 1.0, "xgboost": 1.0, "refined": 1.0}
    targets = {(t["method"], t["name"].split(" (")[0]): t for t in doc["targets"]}
    for method in ("xgboost", "refined"):
        for name in ("width MAE 0-4 m", "height MAE 0-4 m", "bins not better than analytic"):
            assert targets[(method, name)]["passed"], targets[(method, name)]
    # Depth within 0.5-4 m: the 2 cm for the refined method.
    assert targets[("refined", "depth MAE 0.5-4 m")]["passed"], targets
    # The recording's calibration error shows in analytic fx*B/D (CameraInfo says 0.200 m,
    # the rig has 0.206 m): the learned models remove most of it.
    overall = doc["overall"]
    assert overall["analytic"]["depth_mae"] > 2 * overall["xgboost"]["depth_mae"]
    assert sorted(p.name for p in plots.iterdir()) == ["depth.png", "size_error.png"]
    assert doc["plots"] == [str(plots / "depth.png"), str(plots / "size_error.png")]


@pytest.mark.slow
def test_evaluate_text_report_and_calibrate_from_the_recording(small_recording, tmp_path):
    res = run_cli("evaluate", str(small_recording), "--boxes", "gt", "--no-plots")
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "boxes: GROUND TRUTH (--boxes gt)" in out
    assert "counted objects: 15 object-frames" in out
    for method in ("analytic", "xgboost", "refined"):
        assert f"{method:<9} {'all':>8} {15:6d}" in out
    assert "targets:" in out and "plots:" not in out
    # The same recording as calibration data: one row per object and frame.
    models = tmp_path / "models"
    cal = run_cli("calibrate", str(small_recording), "-o", str(models), "--folds", "3")
    assert cal.returncode == 0, cal.stderr
    assert "rows: 15 read, 15 used for depth, 15 for size" in cal.stdout
    assert "rig: 640x480 px, fx 460 px, fy 460 px, baseline 0.2 m" in cal.stdout
    assert (models / "depth_model.json").is_file() and (models / "size_model.json").is_file()
    again = run_cli("evaluate", str(small_recording), "--boxes", "gt", "--models", str(models),
                    "--no-plots", "--json")  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["models"] == str(models)


def test_evaluate_errors(tmp_path):
    res = run_cli("evaluate", str(tmp_path / "none.mcap"), "--boxes", "gt")
    assert res.returncode == 1 and "none.mcap" in res.stderr and "Traceback" not in res.stderr
    res = run_cli("evaluate", "x.mcap", "--boxes", "gt", "--detector", "m.onnx")
    assert res.returncode == 1
    assert "--detector: only used with --boxes detector" in res.stderr
    res = run_cli("evaluate", "x.mcap", "--every", "0")
    assert res.returncode == 1 and "--every: expected at least 1, found 0" in res.stderr


@pytest.mark.slow
@pytest.mark.skipif(
    not default_model_path().is_file(),
    reason=f"the shipped detector {default_model_path()} is not there (not trained yet)",
)
def test_evaluate_through_the_detector(small_recording, tmp_path):
    res = run_cli("evaluate", str(small_recording), "--json", "--no-plots")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["boxes"] == "detector" and doc["detector"] == str(default_model_path())
    det = doc["detection"]
    # The shipped model's held-out recall is ~0.45 (docs/detector.md), and this recording has
    # only a handful of objects: it must find some in both images.
    assert det["recall_left"] > 0 and det["recall_right"] > 0
    assert 0 < det["precision_left"] <= 1
    assert doc["pairing"]["rate"] > 0
    # Whatever the detector finds is estimated (the method comparison on this handful of
    # objects is noise; tests with the true boxes compare the methods).
    overall = doc["overall"]
    assert overall["xgboost"]["count"] > 0
    assert overall["xgboost"]["depth_mae"] < 0.1
