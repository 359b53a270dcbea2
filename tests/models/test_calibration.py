"""Calibration data (CSV schema and validation, recordings with ground truth), the rig sources,
fitting both models, and the ``calibrate`` command — all inputs built in code."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _truth_recording import write_truth_recording  # noqa: E402

from stereoviz.cli import main
from stereoviz.errors import ConfigError, RecordingError
from stereoviz.models.calibration import (
    CalibrationSamples,
    fit_models,
    read_calibration_csv,
    read_rig,
    samples_from_recording,
)
from stereoviz.models.estimator import load_models
from stereoviz.models.ground_truth import is_truncated, object_truths
from stereoviz.pipeline.stereo import StereoRig
from stereoviz.pipeline.transforms import make_transform, quaternion_from_yaw
from stereoviz.types import GroundTruthObject

# A small rig: fx = 100 px, B = 0.2 m, so analytic Z = 20 / D.
RIG = StereoRig(fx=100.0, fy=100.0, cx=79.5, cy=59.5, baseline_m=0.2, width=160, height=120)
RIG_JSON = {"fx": 100, "fy": 100, "cx": 79.5, "cy": 59.5, "baseline_m": 0.2, "width": 160,
            "height": 120}  # fmt: skip
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def write_csv(tmp_path, text: str, name: str = "cal.csv", rig: dict | None = None):
    path = tmp_path / name
    path.write_text(text)
    if rig is not None:
        path.with_suffix(".json").write_text(json.dumps({"recorded_rig": rig}))
    return path


# --------------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------------


def test_csv_with_disparity_and_sizes(tmp_path):
    path = write_csv(
        tmp_path,
        "# collected on the bench, 2024-05-01\n"
        "depth_m,disparity_px,width_m,height_m,box_w_px,box_h_px,class_name,occlusion,truncated,"
        "note\n"
        "2.0,10.0,0.08,0.30,4,15,bottle,0.1,0,first\n"
        "\n"
        "# a comment between rows\n"
        "4.0,5.0,,,,,jug,,1,no size\n",
        rig=RIG_JSON,
    )
    s = read_calibration_csv(path)
    assert len(s) == 2 and s.rig == RIG and s.source == str(path)
    np.testing.assert_array_equal(s.depth_m, [2.0, 4.0])
    np.testing.assert_array_equal(s.disparity_px, [10.0, 5.0])
    np.testing.assert_array_equal(s.box_w_px[:1], [4.0])
    assert math.isnan(s.width_m[1]) and math.isnan(s.box_h_px[1])
    np.testing.assert_array_equal(s.occlusion, [0.1, 0.0])
    assert s.truncated.tolist() == [False, True] and s.class_name == ("bottle", "jug")
    assert s.has_sizes.tolist() == [True, False]


def test_csv_with_boxes_only(tmp_path):
    # Eq. 1 of the boxes: ((100 - 90) + (110 - 98)) / 2 = 11 px; box 10 x 40 px.
    path = write_csv(
        tmp_path,
        "left_x1,left_y1,left_x2,left_y2,right_x1,right_y1,right_x2,right_y2,depth_m,width_m,"
        "height_m,occlusion,occlusion_right\n"
        "100,20,110,60,90,20,98,60,1.8,0.2,0.8,0.1,0.4\n",
    )
    s = read_calibration_csv(path)
    assert s.disparity_px.tolist() == [11.0] and s.rig is None
    assert (s.box_w_px[0], s.box_h_px[0]) == (10.0, 40.0)
    assert s.occlusion.tolist() == [0.4]  # the worse of the two images


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", r"cal.csv: expected a CSV header row, found an empty file"),
        ("depth_m,disparity_px\n", r"cal.csv: expected data rows after the header, found none"),
        ("depth_m,width_m\n1,2\n", r"expected column\(s\) disparity_px \(or the boxes left_x1"),
        ("disparity_px\n3\n", r"expected column\(s\) depth_m; found disparity_px"),
        ("depth_m,disparity_px,width_m,height_m\n1,2,3,4\n", r"need the box size"),
        ("depth_m,disparity_px\n1,2\n2,x3\n", r"cal.csv:3: column 'disparity_px': expected a "
         r"number, found 'x3'"),
        ("# c\ndepth_m,disparity_px\n# c\n1,\n", r"cal.csv:4: column 'disparity_px': expected "
         r"a number, found nothing"),
        ("depth_m,disparity_px\nnan,2\n", r"cal.csv:2: column 'depth_m': expected a finite "
         r"number, found 'nan'"),
        ("depth_m,disparity_px\n-1,2\n", r"cal.csv:2: column 'depth_m': expected > 0 m, found -1"),
        ("depth_m,disparity_px\n1,3\n1,-2\n1,-3\n", r"cal.csv: 2 of 3 rows have a "
         r"non-positive disparity x_left - x_right \(first at line 3\): are left and right "
         r"swapped\?"),
        ("depth_m,disparity_px,occlusion\n1,2,1.5\n", r"cal.csv:2: column 'occlusion': expected "
         r"a fraction 0…1, found 1.5"),
        ("depth_m,disparity_px,truncated\n1,2,maybe\n", r"cal.csv:2: column 'truncated': "
         r"expected 0 or 1, found 'maybe'"),
        ("depth_m,disparity_px,width_m\n1,2\n", r"cal.csv:2: expected 3 cells \(one per header "
         r"column\), found 2"),
        ("depth_m,left_x1,left_y1,left_x2,left_y2,right_x1,right_y1,right_x2,right_y2\n"
         "1,10,0,5,9,1,0,4,9\n", r"cal.csv:2: columns 'left_x1'/'left_x2': expected x2 > x1, "
         r"found 10 and 5"),
    ],
)  # fmt: skip
def test_csv_errors_name_file_line_and_column(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match):
        read_calibration_csv(write_csv(tmp_path, text))


def test_csv_unreadable(tmp_path):
    with pytest.raises(ConfigError, match=r"missing.csv: cannot read the calibration CSV"):
        read_calibration_csv(tmp_path / "missing.csv")
    binary = tmp_path / "bin.csv"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(ConfigError, match=r"bin.csv: expected a UTF-8 text CSV"):
        read_calibration_csv(binary)


# --------------------------------------------------------------------------------------------
# Rig sources
# --------------------------------------------------------------------------------------------


def camera_yaml(name: str, tx: float) -> str:
    return (
        f"image_width: 160\nimage_height: 120\ncamera_name: {name}\n"
        "camera_matrix: {rows: 3, cols: 3, data: [100, 0, 79.5, 0, 100, 59.5, 0, 0, 1]}\n"
        f"projection_matrix: {{rows: 3, cols: 4, data: [100, 0, 79.5, {tx}, 0, 100, 59.5, 0, "
        "0, 0, 1, 0]}\n"
    )


def test_read_rig_from_json_and_camera_info_yaml(tmp_path):
    flat = tmp_path / "rig.json"
    flat.write_text(json.dumps(RIG_JSON))
    assert read_rig([flat]) == RIG
    left, right = tmp_path / "left.yaml", tmp_path / "right.yaml"
    left.write_text(camera_yaml("left", 0.0))
    right.write_text(camera_yaml("right", -20.0))
    assert read_rig([left, right]) == RIG
    with pytest.raises(
        ConfigError, match=r"left.yaml, .*left.yaml: CameraInfo 'left': expected P\[0, 3\]"
    ):
        read_rig([left, left])
    bad = tmp_path / "bad.json"
    bad.write_text('{"fx": 100}')
    with pytest.raises(ConfigError, match=r"bad.json: expected a rig object with fx, fy, cx"):
        read_rig([bad])
    with pytest.raises(ConfigError, match=r"rig: expected one .mcap recording, one .json"):
        read_rig([tmp_path / "a.txt"])
    broken = tmp_path / "broken.yaml"
    broken.write_text("image_width: 160\n")
    with pytest.raises(ConfigError, match=r"broken.yaml: expected a camera_info YAML"):
        read_rig([broken, right])


# --------------------------------------------------------------------------------------------
# Ground truth from a recording
# --------------------------------------------------------------------------------------------


def test_object_truths_cylinder_and_box():
    # Camera optical frame at odom (1.1, 0.1, 0.5), looking along odom +x.
    t_odom_cam = make_transform(np.array([1.1, 0.1, 0.5]), R_BODY_OPTICAL)
    objects = [
        GroundTruthObject(1, "bottle", "odom", np.array([5.1, 0.1, 0.5]), quaternion_from_yaw(0),
                          np.array([0.08, 0.08, 0.3]), "cylinder"),
        GroundTruthObject(2, "book", "odom", np.array([3.1, -0.9, 0.6]), quaternion_from_yaw(0),
                          np.array([0.2, 0.04, 0.25]), "box"),
    ]  # fmt: skip
    t = object_truths(objects, np.linalg.inv(t_odom_cam))
    assert t[1].depth_m == pytest.approx(4.0) and t[1].lateral_m == pytest.approx(0.0)
    assert (t[1].width_m, t[1].height_m) == (0.08, 0.3)
    # Book: seen along (2, -1): 0.2 |sin a| + 0.04 |cos a|, tan a = 1/2.
    assert t[2].depth_m == pytest.approx(2.0) and t[2].lateral_m == pytest.approx(1.0)
    assert t[2].width_m == pytest.approx(0.2 / math.sqrt(5) + 0.04 * 2 / math.sqrt(5))


def test_is_truncated():
    assert not is_truncated((2, 2, 100, 100), 160, 120)
    assert is_truncated((0, 10, 20, 30), 160, 120)
    assert is_truncated((100, 10, 160, 30), 160, 120)
    assert is_truncated((100, 10, 120, 119.5), 160, 120)


def test_samples_from_a_recording_with_ground_truth(tmp_path):
    path = write_truth_recording(tmp_path / "truth.mcap")
    s = samples_from_recording(path)
    assert s.rig == RIG and len(s) == 4  # 2 frames x the 2 objects with a right box
    np.testing.assert_allclose(s.disparity_px, [5, 10, 5, 10])
    np.testing.assert_allclose(s.depth_m, [4.0, 2.0, 4.0, 2.0], atol=1e-9)
    np.testing.assert_allclose(s.width_m[:2], [0.08, 0.2 / math.sqrt(5) + 0.08 / math.sqrt(5)])
    np.testing.assert_allclose(s.height_m[:2], [0.3, 0.25])
    np.testing.assert_allclose(s.box_w_px[:2], [4, 6])
    np.testing.assert_allclose(s.occlusion[:2], [0.0, 0.5], atol=1e-9)
    assert s.class_name[:2] == ("bottle", "book") and not s.truncated.any()
    one = samples_from_recording(path, every=2)
    assert len(one) == 2
    assert read_rig([path]) == RIG


def test_samples_of_a_truncated_object_have_their_uncut_columns_disparity(tmp_path):
    path = write_truth_recording(tmp_path / "cut.mcap", n_frames=1, with_cut_object=True)
    s = samples_from_recording(path)
    assert s.class_name == ("bottle", "book", "box")
    np.testing.assert_array_equal(s.truncated, [False, False, True])
    # The box's left column is 10 px apart; its right one is the border in both images.
    np.testing.assert_allclose(s.disparity_px, [5, 10, 10])
    np.testing.assert_allclose(s.depth_m, [4.0, 2.0, 2.0], atol=1e-9)


def test_recording_without_ground_truth(tmp_path):
    path = write_truth_recording(tmp_path / "plain.mcap", with_truth=False)
    with pytest.raises(RecordingError, match=r"plain.mcap: expected ground truth .* found "
                       r"gt_objects=none, gt_left_boxes=none, gt_right_boxes=none"):  # fmt: skip
        samples_from_recording(path)


# --------------------------------------------------------------------------------------------
# Fitting
# --------------------------------------------------------------------------------------------


def synthetic_samples(n: int = 1500, seed: int = 0) -> CalibrationSamples:
    """A rig whose real baseline is 3 % longer than its CameraInfo says, boxes 0.3 px noisy."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.5, 10.0, n)
    d = 1.03 * RIG.focal_baseline / z + rng.normal(0, 0.05, n)
    w, h = rng.uniform(0.05, 0.6, n), rng.uniform(0.1, 1.5, n)
    occ = np.where(np.arange(n) % 10 == 0, 0.6, 0.0)  # every 10th row heavily occluded
    trunc = np.arange(n) % 25 == 1
    names = tuple("bottle" if k % 2 else "jug" for k in range(n))
    return CalibrationSamples("synthetic", d, z, w * 100 / z, h * 100 / z, w, h, occ, trunc, names,
                              rig=RIG)  # fmt: skip


def test_fit_models_reports_cv_and_exclusions(tmp_path):
    s = synthetic_samples()
    s.disparity_px[2] = -1.0  # a jug whose boxes came out crossed
    res = fit_models(s, folds=4, num_rounds=80)
    assert res.excluded == {"non-positive disparity": 1, "occluded > 0.3": 150, "truncated": 60}
    assert res.n_rows == 1500 and res.n_depth == res.n_size == 1289
    # Occluded rows (every 10th) are all jugs; truncated ones split 30 / 30.
    assert res.per_class == {"bottle": 720, "jug": 569}
    assert res.depth_cv.mae.shape == (4, 1) and res.size_cv.mae.shape == (4, 2)
    # The 3 % bias is learned away: held-out MAE well under analytic fx*B/D's.
    analytic_mae = np.mean(np.abs(RIG.focal_baseline / s.disparity_px - s.depth_m))
    assert res.depth_cv.mean_mae[0] < 0.5 * analytic_mae
    table = res.format()
    assert "rows: 1500 read, 1289 used for depth, 1289 for size" in table
    assert "(left out: 1 non-positive disparity, 150 occluded > 0.3, 60 truncated)" in table
    assert "depth model, 4-fold cross-validation (metres):" in table
    paths = res.save(tmp_path / "models")
    assert [p.name for p in paths] == ["depth_model.json", "size_model.json"]
    depth, size = load_models(tmp_path / "models", rig=RIG)
    assert depth.predict([RIG.focal_baseline * 1.03 / 5.0])[0] == pytest.approx(5.0, rel=0.02)
    assert size is not None and size.metadata["cross_validation"]["targets"] == [
        "width_m",
        "height_m",
    ]
    assert res.to_dict()["depth_cv"]["fold_sizes"] == list(res.depth_cv.fold_sizes)


def test_fit_models_filters_and_errors():
    s = synthetic_samples(200)
    only = fit_models(s, classes=["jug"], max_occlusion=1.0, include_truncated=True,
                      folds=2, num_rounds=10)  # fmt: skip
    assert only.n_depth == 100 and only.excluded == {"other classes": 100}
    no_size = CalibrationSamples("nosize", s.disparity_px, s.depth_m, s.box_w_px, s.box_h_px,
                                 np.full(200, np.nan), np.full(200, np.nan), s.occlusion,
                                 s.truncated, s.class_name)  # fmt: skip
    res = fit_models(no_size, RIG, folds=2, num_rounds=10)
    assert res.size_model is None and res.n_size == 0
    assert "size model: not fitted" in res.format()
    with pytest.raises(ConfigError, match=r"nosize: no rig: expected a sidecar .json"):
        fit_models(no_size)
    with pytest.raises(ConfigError, match=r"expected at least 10 usable rows .* found 0 of 200"):
        fit_models(s, classes=["glass"])
    with pytest.raises(ConfigError, match=r"max occlusion: expected a fraction 0…1, got 2"):
        fit_models(s, max_occlusion=2)
    other = CalibrationSamples("other", *(getattr(s, k) for k in (
        "disparity_px", "depth_m", "box_w_px", "box_h_px", "width_m", "height_m", "occlusion",
        "truncated", "class_name")), rig=StereoRig(200, 200, 80, 60, 0.1, 160, 120))  # fmt: skip
    with pytest.raises(ConfigError, match=r"expected every data source to come from one rig"):
        CalibrationSamples.concatenate([s, other])
    both = CalibrationSamples.concatenate([s, s])
    assert len(both) == 400 and both.rig == RIG


# --------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------


def test_calibrate_command_on_a_csv(tmp_path, capsys):
    s = synthetic_samples(300, seed=4)
    lines = ["depth_m,disparity_px,box_w_px,box_h_px,width_m,height_m,class_name,occlusion"]
    for k in range(len(s)):
        lines.append(
            f"{s.depth_m[k]:.4f},{s.disparity_px[k]:.3f},{s.box_w_px[k]:.1f},{s.box_h_px[k]:.1f},"
            f"{s.width_m[k]:.4f},{s.height_m[k]:.4f},{s.class_name[k]},{s.occlusion[k]:.2f}"
        )
    csv_path = write_csv(tmp_path, "\n".join(lines) + "\n", rig=RIG_JSON)
    out = tmp_path / "mymodels"
    assert main(["calibrate", str(csv_path), "-o", str(out), "--rounds", "30"]) == 0
    text = capsys.readouterr().out
    assert "rows: 300 read, 270 used for depth, 270 for size (left out: 30 occluded > 0.3)" in text
    assert "MAE depth_m" in text and "MAE width_m" in text and "mean    270" in text
    assert f"wrote {out / 'depth_model.json'}, {out / 'size_model.json'}" in text
    depth, _ = load_models(out, rig=RIG)
    assert depth.num_rounds == 30
    assert main(["calibrate", str(csv_path), "-o", str(out), "--json", "--rounds", "5",
                 "--folds", "3"]) == 0  # fmt: skip
    doc = json.loads(capsys.readouterr().out)
    assert doc["depth_rows"] == 270 and len(doc["depth_cv"]["fold_sizes"]) == 3


def test_calibrate_command_errors(tmp_path, capsys):
    csv_path = write_csv(tmp_path, "depth_m,disparity_px\n" + "1,20\n" * 20)
    assert main(["calibrate", str(csv_path), "-o", str(tmp_path / "m")]) == 1
    assert "cal.csv: no rig: expected a sidecar .json" in capsys.readouterr().err
    assert main(["calibrate", str(tmp_path / "data.txt"), "-o", str(tmp_path / "m")]) == 1
    assert "data.txt: expected a .csv table or an .mcap recording; found no such file" in (
        capsys.readouterr().err
    )
    rig = tmp_path / "rig.json"
    rig.write_text(json.dumps({**RIG_JSON, "fx": 300}))
    csv2 = write_csv(tmp_path, "depth_m,disparity_px\n" + "1,20\n" * 20, "c2.csv", rig=RIG_JSON)
    assert main(["calibrate", str(csv2), "-o", str(tmp_path / "m"), "--rig", str(rig)]) == 1
    assert "disagrees with the rig of" in capsys.readouterr().err
