"""Evaluation: per-bin metrics, box matching, target checks, the report, the plots, and a run on
a tiny recording written in code (see _truth_recording.py)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _truth_recording import RIG, write_truth_recording  # noqa: E402

from stereoviz.errors import ConfigError  # noqa: E402
from stereoviz.models.evaluation import (  # noqa: E402
    MethodSamples,
    bin_metrics,
    box_iou,
    check_targets,
    evaluate_recording,
    match_boxes,
    range_metrics,
    write_plots,
)
from stereoviz.models.regressor import DepthModel, SizeModel  # noqa: E402
from stereoviz.types import BoxAnnotation, Detection  # noqa: E402


def test_range_and_bin_metrics_by_hand():
    tz = np.array([0.5, 1.5, 1.8, 3.0, 8.0])
    ez = np.array([0.6, 1.4, 1.8, 3.3, 8.0])
    tw, ew = np.full(5, 0.1), np.array([0.1, 0.12, 0.06, 0.1, np.nan])
    th, eh = np.full(5, 0.3), np.array([0.3, 0.3, 0.3, 0.5, 0.3])
    bins = bin_metrics(tz, ez, tw, ew, th, eh)
    assert [b.count for b in bins] == [1, 2, 1, 0, 1]
    b = bins[1]  # 1-2 m: errors -0.1 and 0
    assert (b.lo, b.hi) == (1.0, 2.0)
    assert b.depth_mae == pytest.approx(0.05) and b.depth_mse == pytest.approx(0.005)
    assert b.depth_rel_mae == pytest.approx((0.1 / 1.5 + 0.0) / 2)
    assert b.width_mae == pytest.approx(0.03) and b.height_mae == pytest.approx(0.0)
    assert bins[2].depth_mae == pytest.approx(0.3) and bins[2].height_mae == pytest.approx(0.2)
    assert bins[3].count == 0 and math.isnan(bins[3].depth_mae)
    assert math.isnan(bins[4].width_mae)  # only a NaN width estimate there
    whole = range_metrics(tz, ez, tw, ew, th, eh, 0.0, 12.0)
    assert whole.count == 5 and whole.depth_mae == pytest.approx(0.5 / 5)
    assert whole.to_dict()["count"] == 5
    assert bins[3].to_dict()["depth_mae"] is None


def test_box_iou_and_matching():
    a = np.array([[0, 0, 10, 10], [20, 20, 30, 40]])
    b = np.array([[5, 0, 15, 10], [20, 20, 30, 40], [100, 100, 101, 101]])
    iou = box_iou(a, b)
    np.testing.assert_allclose(iou[0], [50 / 150, 0, 0])
    np.testing.assert_allclose(iou[1], [0, 1, 0])
    dets = [
        Detection(0, "bottle", 0.9, (1, 0, 11, 10)),  # IoU 9/11 with truth 0
        Detection(0, "bottle", 0.8, (0, 0, 10, 10)),  # IoU 1 with truth 0: takes it
        Detection(1, "jug", 0.7, (20, 20, 30, 40)),  # right place, wrong class
        Detection(0, "bottle", 0.6, (22, 22, 31, 41)),
    ]
    truth = [
        BoxAnnotation(1, "bottle", (0, 0, 10, 10)),
        BoxAnnotation(2, "bottle", (20, 20, 30, 40)),
    ]
    assert match_boxes(dets, truth) == {1: 0, 3: 1}
    assert match_boxes(dets, truth, iou_threshold=0.9) == {1: 0}
    assert match_boxes([], truth) == {} and match_boxes(dets, []) == {}


def samples(rows) -> MethodSamples:
    s = MethodSamples()
    for tz, ez, tw, ew, th, eh in rows:
        s.add(SimpleNamespace(depth_m=tz, width_m=tw, height_m=th, class_name="bottle"),
              SimpleNamespace(depth_m=ez, width_m=ew, height_m=eh, method="xgboost"))  # fmt: skip
    return s


def test_targets_pass_and_fail():
    truth = np.array([1.5, 1.6, 1.7, 3.0, 3.1, 3.2, 5.0, 5.1, 5.2, 8.0, 8.1, 8.2])
    good = samples([(z, z + 0.01, 0.1, 0.11, 0.3, 0.29) for z in truth])
    bad = samples([(z, z * 1.02 + 0.02, 0.1, 0.13, 0.3, 0.3) for z in truth])
    analytic = samples([(z, z * 1.05, 0.1, 0.1, 0.3, 0.3) for z in truth[:9]])
    analytic.add(
        SimpleNamespace(depth_m=8.0, width_m=0.1, height_m=0.3, class_name="jug"),
        SimpleNamespace(depth_m=8.0, width_m=0.1, height_m=0.3, method="analytic"),
    )
    checks = {(c.method, c.name): c for c in check_targets(
        {"analytic": analytic, "xgboost": good, "refined": bad})}  # fmt: skip
    g = checks[("xgboost", "depth MAE 0.5-4 m")]
    assert g.passed and g.value == pytest.approx(0.01) and g.limit == 0.02
    assert checks[("xgboost", "depth MAE/Z 4-10 m")].passed
    near, far = truth[truth < 4], truth[(truth >= 4) & (truth < 10)]
    r = checks[("refined", "depth MAE 0.5-4 m")]
    assert r.passed is False and r.value == pytest.approx(np.mean(0.02 * near + 0.02))
    rel = checks[("refined", "depth MAE/Z 4-10 m")]
    assert rel.value == pytest.approx(np.mean((0.02 * far + 0.02) / far)) and not rel.passed
    assert checks[("refined", "width MAE 0-4 m")].passed is False
    assert checks[("xgboost", "height MAE 0-4 m")].passed
    # 7-12 m has one analytic sample (under min_count 3), so three bins are compared; in each
    # both beat analytic's 5 % (refined: 2 % + 2 cm).
    beat = checks[("xgboost", "bins not better than analytic (of 3)")]
    assert beat.passed and beat.value == 0
    assert checks[("refined", "bins not better than analytic (of 3)")].passed
    empty = check_targets({"xgboost": MethodSamples()})
    assert all(c.passed is None for c in empty)


# --------------------------------------------------------------------------------------------
# On a recording
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def truth_recording(tmp_path_factory):
    return write_truth_recording(tmp_path_factory.mktemp("eval") / "truth.mcap", n_frames=3)


@pytest.fixture(scope="module")
def exact_models(tmp_path_factory):
    """Models of the recording's exact rig: Z = 20 / D, true sizes = pinhole sizes."""
    folder = tmp_path_factory.mktemp("models")
    z = np.linspace(0.5, 12, 400)
    DepthModel(RIG, num_rounds=50).fit(20.0 / z, z).save(folder / "depth_model.json")
    w_px, h_px = np.tile([4.0, 10.0, 40.0, 80.0], 100), np.tile([30.0, 15.0, 60.0, 5.0], 100)
    SizeModel(RIG, num_rounds=50).fit(z, w_px, h_px, w_px * z / 100, h_px * z / 100).save(
        folder / "size_model.json"
    )
    return folder


def test_evaluate_with_true_boxes(truth_recording, exact_models):
    rep = evaluate_recording(truth_recording, model_dir=exact_models, boxes="gt")
    # Counted per frame: the bottle only (the book is 0.5 hidden on the right, the jug has no
    # right box). Its boxes give D = 5 px: analytic 20 / 5 = 4.0 m exactly, the truth.
    assert rep.frames == 3 and rep.objects == 3
    assert {m: len(s) for m, s in rep.samples.items()} == {"analytic": 3, "xgboost": 3,
                                                          "refined": 3}  # fmt: skip
    tz = rep.samples["analytic"].columns()[0]
    np.testing.assert_allclose(tz, 4.0, atol=1e-12)
    a = rep.overall()["analytic"]
    assert a.count == 3 and a.depth_mae == pytest.approx(0.0, abs=1e-9)
    assert a.width_mae == pytest.approx(4 * 4.0 / 100 - 0.08)  # pinhole 0.16 vs true 0.08
    assert a.height_mae == pytest.approx(abs(30 * 4.0 / 100 - 0.3))
    assert rep.overall()["xgboost"].depth_mae < 0.02
    # The images are flat: refinement finds nothing and keeps the pair's Eq. 1 depth.
    assert set(rep.samples["refined"].how) == {"xgboost"}
    assert rep.pairing == {"detected": 3, "paired": 3, "rate": 1.0, "accuracy": 1.0}
    assert rep.false_estimates == {"analytic": 0, "xgboost": 0, "refined": 0}
    classes = rep.per_class()
    assert list(classes) == ["bottle"] and classes["bottle"]["analytic"].count == 3
    text = rep.format()
    assert "boxes: GROUND TRUTH (--boxes gt)" in text and "detection: recall" not in text
    assert "bottle           3           0.00 %" in text
    assert "counted objects: 3 object-frames" in text
    assert "analytic       all      3     0.0000" in text
    doc = json.loads(json.dumps(rep.to_dict(), allow_nan=False, default=str))
    assert doc["overall"]["analytic"]["count"] == 3 and doc["coverage"]["xgboost"] == 1.0
    assert doc["bins"]["analytic"][0]["depth_mae"] is None
    assert doc["classes"]["bottle"]["xgboost"]["count"] == 3


def test_evaluate_counts_objects_cut_by_the_border_on_request(tmp_path, exact_models):
    rec = write_truth_recording(tmp_path / "cut.mcap", n_frames=2, with_cut_object=True)
    rep = evaluate_recording(rec, model_dir=exact_models, boxes="gt", methods=("analytic",))
    assert rep.objects == 2 and not rep.include_truncated  # the bottle in each frame
    rep = evaluate_recording(
        rec, model_dir=exact_models, boxes="gt", methods=("analytic",), include_truncated=True
    )
    assert rep.objects == 4 and rep.to_dict()["include_truncated"] is True
    assert "cut by the border or not" in rep.format()
    tz, ez = rep.samples["analytic"].columns()[:2]
    # The cut box: 20 / 10 px = 2 m from its uncut column, its true depth.
    np.testing.assert_allclose(np.sort(ez), [2.0, 2.0, 4.0, 4.0])
    np.testing.assert_allclose(np.sort(tz), [2.0, 2.0, 4.0, 4.0], atol=1e-9)
    # The paper's Eq. 1 over both columns: 5 px, 4 m.
    plain = evaluate_recording(
        rec,
        model_dir=exact_models,
        boxes="gt",
        methods=("analytic",),
        include_truncated=True,
        estimator_options={"border_margin_px": None},
    )
    np.testing.assert_allclose(np.sort(plain.samples["analytic"].columns()[1]), [4.0] * 4)


def test_true_boxes_get_a_1_px_border_margin(monkeypatch, truth_recording, exact_models):
    import stereoviz.models.estimator as estimator_module

    seen = []

    class Spy(estimator_module.Estimator):
        def __init__(self, **kw):
            seen.append(kw.get("border_margin_px", "default"))
            super().__init__(**kw)

    monkeypatch.setattr(estimator_module, "Estimator", Spy)
    evaluate_recording(truth_recording, model_dir=exact_models, boxes="gt", max_frames=1)
    assert seen == [1.0, 1.0, 1.0]  # one per method: true boxes reach the border exactly
    seen.clear()
    evaluate_recording(
        truth_recording, model_dir=exact_models, detector=FakeDetector(), max_frames=1
    )
    assert seen == ["default"] * 3  # detector boxes: the estimator's own margin
    seen.clear()
    evaluate_recording(
        truth_recording,
        model_dir=exact_models,
        boxes="gt",
        max_frames=1,
        estimator_options={"border_margin_px": None},
    )
    assert seen == [None] * 3


class FakeDetector:
    """Left: the bottle 1 px off (IoU 0.6), the book, and a phantom; right: the bottle only."""

    path = "fake.onnx"

    def detect_pair(self, left_rgb, right_rgb):
        assert left_rgb.shape == (120, 160, 3)
        left = [
            Detection(0, "bottle", 0.9, (71, 40, 75, 70)),
            Detection(1, "book", 0.8, (120, 45, 126, 60)),
            Detection(2, "glass", 0.5, (10, 10, 14, 20)),
        ]
        return left, [Detection(0, "bottle", 0.9, (65, 40, 69, 70))]


def test_evaluate_with_a_detector(truth_recording, exact_models):
    rep = evaluate_recording(
        truth_recording, model_dir=exact_models, detector=FakeDetector(), methods=("analytic",)
    )
    d = rep.detection
    assert (d["found_left"], d["found_right"]) == (3, 3)
    assert d["recall_left"] == 1.0 and d["precision_left"] == pytest.approx(2 / 3)
    assert d["precision_right"] == 1.0 and rep.detector == "fake.onnx"
    (s,) = rep.samples.values()
    # D = ((71 - 65) + (75 - 69)) / 2 = 6 px: 20 / 6 m for a bottle 4 m away.
    tz, ez = s.columns()[:2]
    np.testing.assert_allclose(ez, 20 / 6)
    np.testing.assert_allclose(tz, 4.0, atol=1e-12)
    assert rep.pairing["rate"] == 1.0 and rep.false_estimates == {"analytic": 0}
    assert "detection: recall left 100.0 % (3/3)" in rep.format()


def test_evaluate_errors(truth_recording, exact_models):
    with pytest.raises(ConfigError, match=r"boxes: expected 'detector' or 'gt', got 'yolo'"):
        evaluate_recording(truth_recording, model_dir=exact_models, boxes="yolo")
    with pytest.raises(ConfigError, match=r"methods: expected some of"):
        evaluate_recording(truth_recording, model_dir=exact_models, methods=("paper",))


def test_plots(truth_recording, exact_models, tmp_path):
    rep = evaluate_recording(truth_recording, model_dir=exact_models, boxes="gt")
    paths = write_plots(rep, tmp_path / "plots")
    assert [p.name for p in paths] == ["depth.png", "size_error.png"]
    depth = cv2.imread(str(paths[0]))
    size = cv2.imread(str(paths[1]))
    assert depth.shape == (480, 3 * 520, 3) and size.shape == (2 * 480, 3 * 520, 3)
    # The analytic panel holds its (red) points: RGB (214, 39, 40) → BGR.
    red = np.all(np.abs(depth[:, :520].astype(int) - [40, 39, 214]) < 30, axis=2)
    assert red.sum() > 20


def test_format_with_a_class_only_one_method_estimated() -> None:
    """Refinement can estimate an object the box methods could not pair: the per-class table
    then shows '-' for the methods without it instead of failing."""
    from types import SimpleNamespace

    from stereoviz.models.evaluation import EvaluationReport

    def sample(cls: str, z: float) -> tuple[SimpleNamespace, SimpleNamespace]:
        truth = SimpleNamespace(depth_m=z, width_m=0.1, height_m=0.3, class_name=cls)
        est = SimpleNamespace(depth_m=z * 1.02, width_m=0.11, height_m=0.31, method="x")
        return truth, est

    by_method = {m: MethodSamples() for m in ("analytic", "xgboost", "refined")}
    for m in by_method:
        by_method[m].add(*sample("bottle", 2.0))
    by_method["refined"].add(*sample("jug", 3.0))
    report = EvaluationReport(
        source="x.mcap", boxes="gt", detector=None, models="m", frames=1, objects=2,
        max_occlusion=0.3, samples=by_method, detection={},
        pairing={"rate": 1.0, "paired": 2, "detected": 2, "accuracy": 1.0}, false_estimates={},
    )  # fmt: skip
    text = report.format()
    jug = next(line for line in text.splitlines() if line.startswith("jug"))
    assert jug.split()[2:4] == ["-", "-"]  # no analytic, no xgboost estimate of the jug
    assert "2.00 %" in jug  # refined: 3.06 m for 3.0 m
