"""The onnxruntime Detector on ONNX models built in code, and the ``stereoviz detect`` command."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import _cli  # noqa: E402
import _onnx_models as om  # noqa: E402

from stereoviz.errors import ConfigError, ModelError  # noqa: E402
from stereoviz.models import detector as detmod  # noqa: E402
from stereoviz.models.detector import Detector, load_names_file  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
FIXTURES = Path(__file__).resolve().parent / "fixtures"
GREY = 114 / 255  # letterbox padding as the network sees it

# Two anchors (cx, cy, w, h columns) and per-class weights for the colour model: class 0 reads
# the red channel's mean, class 1 the green one's.
ANCHORS = np.array([[32, 20], [32, 40], [20, 10], [20, 10]], dtype=np.float32)
WEIGHTS = np.array([[0.9, 0.5], [0.3, 0.8]], dtype=np.float32)


def solid(h: int, w: int, rgb: tuple[int, int, int]) -> np.ndarray:
    img = np.empty((h, w, 3), dtype=np.uint8)
    img[:] = rgb
    return img


@pytest.fixture
def colour_onnx(tmp_path: Path) -> Path:
    return om.colour_model(
        tmp_path / "colour.onnx", ANCHORS, WEIGHTS, metadata=om.ultralytics_metadata()
    )


# ------------------------------------------------------------------------------------------------
# Metadata and exact decoding
# ------------------------------------------------------------------------------------------------


def test_reads_ultralytics_metadata(tmp_path: Path):
    names = {0: "person", 1: "bicycle", 2: "car"}
    meta = om.ultralytics_metadata(names, imgsz=(96, 128), stride=32, batch=1)
    path = om.constant_model(
        tmp_path / "m.onnx", np.zeros((1, 7, 5), np.float32), input_hw=(96, 128), metadata=meta
    )
    det = Detector(path)
    assert det.names == names
    assert det.input_size == (96, 128)
    assert det.batch == 1 and det.task == "detect" and det.end2end is False
    assert det.stride == 32 and det.mode == ("parallel" if det.threads >= 2 else "sequential")
    assert Detector(path, threads=1).mode == "sequential"  # batch 1: no batched run possible
    assert det.metadata["author"] == "Ultralytics"


def test_constant_output_decodes_to_exact_image_boxes(tmp_path: Path):
    """A 48x64 image sits in the 64x64 input with 8 rows of padding above: boxes move up 8 px."""
    raw = np.zeros((1, 6, 4), np.float32)
    raw[0, :4, 0] = (32, 32, 20, 20)  # xyxy (22, 22, 42, 42) in the input
    raw[0, 4:, 0] = (0.1, 0.95)
    raw[0, :4, 1] = (10, 10, 30, 30)  # (-5, -5, 25, 25): clipped at the image edge
    raw[0, 4:, 1] = (0.5, 0.0)
    raw[0, :4, 2] = (33, 33, 20, 20)  # overlaps anchor 0, same class, lower score: suppressed
    raw[0, 4:, 2] = (0.0, 0.9)
    raw[0, :4, 3] = (60, 60, 4, 4)  # below conf
    raw[0, 4:, 3] = (0.2, 0.1)
    path = om.constant_model(tmp_path / "c.onnx", raw, metadata=om.ultralytics_metadata())
    dets = Detector(path).detect(solid(48, 64, (0, 0, 0)))
    assert [(d.class_id, d.class_name) for d in dets] == [(1, "car"), (0, "person")]
    assert dets[0].score == pytest.approx(0.95)
    assert dets[0].box == (22.0, 14.0, 42.0, 34.0)
    assert dets[1].box == (0.0, 0.0, 25.0, 17.0)


def test_scaled_image_boxes_map_back(tmp_path: Path):
    """A 96x128 image is halved into the 64x64 input (48x64 + 8 px padding): boxes double."""
    raw = np.zeros((1, 6, 1), np.float32)
    raw[0, :, 0] = (32, 32, 20, 20, 0.9, 0.0)
    path = om.constant_model(tmp_path / "c.onnx", raw, metadata=om.ultralytics_metadata())
    (d,) = Detector(path).detect(solid(96, 128, (0, 0, 0)))
    assert d.box == (44.0, 28.0, 84.0, 68.0)  # ((22, 22, 42, 42) - (0, 8)) * 2


def test_colour_model_scores_follow_image_and_padding(colour_onnx: Path):
    det = Detector(colour_onnx)
    red = solid(48, 64, (255, 0, 0))
    dets = det.detect(red)
    # Mean red over the letterboxed input: 3/4 image (1.0) + 1/4 padding (114/255).
    mean_r = 0.75 + 0.25 * GREY
    assert [round(d.score, 5) for d in dets] == [round(0.9 * mean_r, 5), round(0.5 * mean_r, 5)]
    assert [d.class_name for d in dets] == ["person", "person"]


@pytest.mark.parametrize("mode", ["batched", "sequential", "parallel"])
def test_pair_modes_give_the_same_detections(colour_onnx: Path, mode: str):
    red, green = solid(48, 64, (255, 0, 0)), solid(48, 64, (0, 255, 0))
    reference = (
        Detector(colour_onnx, mode="sequential").detect(red),
        Detector(colour_onnx, mode="sequential").detect(green),
    )
    det = Detector(colour_onnx, mode=mode, threads=2)
    left, right = det.detect_pair(red, green)
    assert (left, right) == reference
    assert [d.class_name for d in right] == ["car", "car"]
    assert set(det.timings) == {"preprocess_ms", "inference_ms", "postprocess_ms"}
    assert all(v >= 0 for v in det.timings.values())
    det.close()


@pytest.mark.parametrize("mode", ["batched", "sequential", "parallel"])
def test_prepared_pairs_detect_as_detect_pair(colour_onnx: Path, mode: str):
    red, green = solid(48, 64, (255, 0, 0)), solid(48, 64, (0, 255, 0))
    det = Detector(colour_onnx, mode=mode, threads=2)
    want_rg, want_gr = det.detect_pair(red, green), det.detect_pair(green, red)
    # Several prepared pairs waiting at once (as in process's read-ahead): each keeps its own
    # tensors, so running them later, in any order, gives each pair's own detections.
    first, second = det.prepare_pair(red, green), det.prepare_pair(green, red)
    assert all(not np.shares_memory(a, b) for a in first.tensors for b in second.tensors)
    assert len(first.tensors) == (1 if mode == "batched" else 2)
    assert first.shapes == ((48, 64), (48, 64)) and first.preprocess_ms >= 0
    assert det.detect_prepared(second) == want_gr
    assert det.detect_prepared(first) == want_rg
    assert det.timings["preprocess_ms"] == first.preprocess_ms
    det.close()


def test_float16_input_export(tmp_path: Path):
    path = om.colour_model(
        tmp_path / "half.onnx",
        ANCHORS,
        WEIGHTS,
        half_input=True,
        metadata=om.ultralytics_metadata(),
    )
    (d, _) = Detector(path).detect(solid(48, 64, (255, 0, 0)))
    # The tensor is rounded to float16 on the way in: 114/255 to 3 significant digits.
    assert d.score == pytest.approx(0.9 * (0.75 + 0.25 * GREY), rel=1e-3)
    assert d.box == (22.0, 14.0, 42.0, 34.0)


def test_auto_mode_runs_two_sessions_on_two_threads_else_batches(colour_onnx: Path):
    two = Detector(colour_onnx, threads=2)
    assert two.mode == "parallel" and len(two._sessions) == 2
    assert Detector(colour_onnx, threads=1).mode == "batched"  # one thread: one run of two


def test_static_batch_one_refuses_batched_mode(tmp_path: Path):
    path = om.colour_model(
        tmp_path / "b1.onnx", ANCHORS, WEIGHTS, batch=1, metadata=om.ultralytics_metadata()
    )
    with pytest.raises(ConfigError, match=r"mode 'batched' needs a dynamic batch.*batch 1"):
        Detector(path, mode="batched")
    assert Detector(path, threads=2).mode == "parallel"
    det = Detector(path, threads=1)
    assert det.batch == 1 and det.mode == "sequential"
    left, right = det.detect_pair(solid(48, 64, (255, 0, 0)), solid(48, 64, (0, 255, 0)))
    assert left[0].class_name == "person" and right[0].class_name == "car"


def test_static_batch_two_pads_a_single_image(tmp_path: Path):
    path = om.colour_model(
        tmp_path / "b2.onnx", ANCHORS, WEIGHTS, batch=2, metadata=om.ultralytics_metadata(batch=2)
    )
    det = Detector(path, threads=2)
    assert det.batch == 2 and det.mode == "batched"  # two sessions would pad each image to 2
    (d, _) = det.detect(solid(48, 64, (255, 0, 0)))
    assert d.score == pytest.approx(0.9 * (0.75 + 0.25 * GREY), rel=1e-5)
    three = det.detect_images([solid(48, 64, (255, 0, 0))] * 2 + [solid(48, 64, (0, 255, 0))])
    assert [r[0].class_name for r in three] == ["person", "person", "car"]


def test_dynamic_shape_export_uses_minimum_rectangle(tmp_path: Path):
    """Free h/w (Ultralytics dynamic=True): a 32x64 image needs no padding at imgsz 64."""
    path = om.colour_model(
        tmp_path / "dyn.onnx",
        ANCHORS,
        WEIGHTS,
        input_hw=("height", "width"),
        metadata=om.ultralytics_metadata(dynamic=True),
    )
    det = Detector(path)
    assert det.dynamic_shape and det.input_size == (64, 64)
    dets = det.detect(solid(32, 64, (255, 0, 0)))
    assert dets[0].score == pytest.approx(0.9)  # no grey rows in the mean
    # Anchor 0, (22, 22, 42, 42) in the 32x64 input, maps 1:1 and is clipped at y = 32.
    assert dets[0].box == (22.0, 22.0, 42.0, 32.0)
    # 48 rows pad to 64 (the next multiple of 32), 8 above and 8 below, as a static export.
    assert det.detect(solid(48, 64, (255, 0, 0)))[0].box == (22.0, 14.0, 42.0, 34.0)
    # imgsz is rounded up to the stride, as Ultralytics' check_imgsz does.
    assert Detector(path, imgsz=(100, 70)).input_size == (128, 96)
    # Different sizes in one batch: Ultralytics falls back to the full square.
    a, b = det.detect_images([solid(48, 64, (255, 0, 0)), solid(64, 48, (255, 0, 0))])
    assert a[0].score == pytest.approx(0.9 * (0.75 + 0.25 * GREY), rel=1e-5)


def test_fixed_input_refuses_another_imgsz(colour_onnx: Path):
    with pytest.raises(ConfigError, match=r"input is fixed at 64x64 .*imgsz 320"):
        Detector(colour_onnx, imgsz=320)


def test_end2end_model(tmp_path: Path):
    rows = np.array(
        [[1, 10, 30, 40, 0.9, 1], [0, 0, 10, 10, 0.3, 0], [0, 0, 0, 0, 0.0, 0]], np.float32
    )
    path = om.end2end_model(
        tmp_path / "e2e.onnx", rows, metadata=om.ultralytics_metadata(end2end=True)
    )
    det = Detector(path)
    assert det.end2end and det.batch == "dynamic"
    left, right = det.detect_pair(solid(48, 64, (1, 2, 3)), solid(64, 64, (1, 2, 3)))
    assert [(d.class_name, d.box) for d in left] == [
        ("car", (1.0, 2.0, 30.0, 32.0)),
        ("person", (0.0, 0.0, 10.0, 2.0)),
    ]
    assert right[0].box == (1.0, 10.0, 30.0, 40.0)
    assert len(Detector(path, conf=0.5).detect(solid(64, 64, (0, 0, 0)))) == 1


def test_end2end_from_nms_export_args_and_foreign_shape(tmp_path: Path):
    rows = np.array([[1, 2, 3, 4, 0.9, 0]], np.float32)
    meta = om.ultralytics_metadata(nms=True)  # end2end False but exported with nms=True
    assert Detector(om.end2end_model(tmp_path / "n.onnx", rows, metadata=meta)).end2end
    # No metadata at all: Ultralytics' own rule, last dim 6 means end-to-end.
    foreign = Detector(om.end2end_model(tmp_path / "f.onnx", rows))
    assert foreign.end2end and foreign.names == {} and foreign.input_size == (64, 64)
    assert foreign.detect(solid(64, 64, (0, 0, 0)))[0].class_name == "class0"


def test_no_metadata_names_default_to_class_ids(tmp_path: Path):
    raw = np.zeros((1, 7, 20), np.float32)
    raw[0, :, 0] = (10, 10, 4, 4, 0.0, 0.0, 0.8)
    det = Detector(om.constant_model(tmp_path / "n.onnx", raw))
    assert det.names == {0: "class0", 1: "class1", 2: "class2"}
    assert det.input_size == (64, 64) and det.stride == 32
    assert det.detect(solid(64, 64, (0, 0, 0)))[0].class_name == "class2"


def test_names_override_and_mismatch(colour_onnx: Path, tmp_path: Path):
    assert Detector(colour_onnx, names=["cone", "box"]).names == {0: "cone", 1: "box"}
    assert Detector(colour_onnx, names={1: "b", 0: "a"}).names == {0: "a", 1: "b"}
    with pytest.raises(ModelError, match=r"has 2 class rows but there are 3 class names"):
        Detector(colour_onnx, names=["a", "b", "c"])
    with pytest.raises(ConfigError, match=r"class ids must run 0..1, found \[0, 2\]"):
        Detector(colour_onnx, names={0: "a", 2: "b"})


def test_symbolic_class_rows_are_checked_at_run_time():
    """Ultralytics' dynamic export without onnxslim declares ('batch', '…dim_1', 'anchors'):
    nc comes from the names and is checked against the first output."""
    path = FIXTURES / "ultralytics_tiny_dynamic.onnx"
    det = Detector(path)
    assert det.names == {0: "red", 1: "green", 2: "blue"}
    with pytest.raises(ModelError, match=r"output \(1, 7, \d+\) does not have 4 \+ 2 rows"):
        Detector(path, names=["a", "b"]).detect(solid(48, 64, (255, 0, 0)))


def test_grey_and_rgba_inputs(colour_onnx: Path):
    det = Detector(colour_onnx)
    grey = np.full((48, 64), 255, np.uint8)
    assert det.detect(grey) == det.detect(solid(48, 64, (255, 255, 255)))
    rgba = np.dstack([solid(48, 64, (255, 0, 0)), np.zeros((48, 64), np.uint8)])
    assert det.detect(rgba) == det.detect(solid(48, 64, (255, 0, 0)))
    with pytest.raises(ValueError, match="must be a uint8 image, found float32"):
        det.detect(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ValueError, match=r"found \(4, 4, 2\)"):
        det.detect(np.zeros((4, 4, 2), np.uint8))


def test_threshold_arguments_are_checked(colour_onnx: Path):
    with pytest.raises(ConfigError, match=r"conf must be in \[0, 1\], found 2"):
        Detector(colour_onnx, conf=2)
    with pytest.raises(ConfigError, match=r"iou must be in \[0, 1\], found -1"):
        Detector(colour_onnx, iou=-1)
    with pytest.raises(ConfigError, match="max_det must be >= 1, found 0"):
        Detector(colour_onnx, max_det=0)
    with pytest.raises(
        ConfigError, match="mode must be one of auto, batched, sequential, parallel, found 'fast'"
    ):
        Detector(colour_onnx, mode="fast")  # type: ignore[arg-type]


def test_classes_filter_and_max_det(colour_onnx: Path):
    img = solid(48, 64, (255, 255, 0))  # red and green: both classes score
    assert {d.class_id for d in Detector(colour_onnx, classes=[1]).detect(img)} == {1}
    assert len(Detector(colour_onnx, max_det=1).detect(img)) == 1


# ------------------------------------------------------------------------------------------------
# Bad model files
# ------------------------------------------------------------------------------------------------


def test_missing_and_not_onnx_files(tmp_path: Path):
    with pytest.raises(ModelError, match=r"detector model .*nope.onnx not found"):
        Detector(tmp_path / "nope.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"this is not a protobuf \x00\x01\x02")
    with pytest.raises(ModelError, match=r"junk.onnx: not a loadable ONNX model \("):
        Detector(junk)


def test_missing_shipped_model_says_how_to_pass_one(tmp_path: Path, monkeypatch):
    monkeypatch.setattr(detmod, "default_model_path", lambda: tmp_path / "detector.onnx")
    with pytest.raises(ModelError, match=r"no shipped detector at .*pass your own .*--model"):
        Detector()


def test_segmentation_export_is_rejected(tmp_path: Path):
    path = om.constant_model(
        tmp_path / "seg.onnx",
        np.zeros((1, 38, 84), np.float32),
        outputs=2,
        metadata=om.ultralytics_metadata(),
    )
    with pytest.raises(
        ModelError,
        match=r"expected one output, found 2: output0 \(1, 38, 84\), "
        r"output1 \(1, 32, 16, 16\) \(two outputs is a "
        r"segmentation export\); supported: Ultralytics detect",
    ):
        Detector(path)


@pytest.mark.parametrize("task", ["pose", "segment", "obb", "classify"])
def test_other_tasks_are_rejected(tmp_path: Path, task: str):
    path = om.constant_model(
        tmp_path / "p.onnx",
        np.zeros((1, 56, 84), np.float32),
        metadata=om.ultralytics_metadata(task=task),
    )
    with pytest.raises(ModelError, match=rf"metadata task is '{task}', not 'detect'; supported:"):
        Detector(path)


def test_wrong_output_rank_is_rejected(tmp_path: Path):
    path = om.constant_model(tmp_path / "r.onnx", np.zeros((1, 84), np.float32))
    with pytest.raises(ModelError, match=r"expected a rank-3 output, found output0 \(1, 84\)"):
        Detector(path)


def test_yolov5_layout_is_named(tmp_path: Path):
    names = {i: f"c{i}" for i in range(3)}
    path = om.constant_model(
        tmp_path / "v5.onnx",
        np.zeros((1, 50, 8), np.float32),
        metadata=om.ultralytics_metadata(names),
    )
    with pytest.raises(
        ModelError,
        match=r"has 46 class rows but there are 3 class names "
        r"\(a YOLOv5-style \(B, A, 5\+nc\)",
    ):
        Detector(path)


def test_transposed_output_without_metadata(tmp_path: Path):
    path = om.constant_model(tmp_path / "t.onnx", np.zeros((1, 100, 7), np.float32))
    with pytest.raises(ModelError, match=r"\(1, 100, 7\) looks like \(B, A, C\)"):
        Detector(path)


def test_end2end_metadata_with_wrong_shape(tmp_path: Path):
    path = om.constant_model(
        tmp_path / "e.onnx",
        np.zeros((1, 6, 84), np.float32),
        metadata=om.ultralytics_metadata(end2end=True),
    )
    with pytest.raises(
        ModelError,
        match=r"end-to-end output must be \(B, N, 6\), found "
        r"\(1, 6, 84\)",
    ):
        Detector(path)


def test_bad_metadata_value(tmp_path: Path):
    meta = om.ultralytics_metadata()
    meta["names"] = "{0: 'a', "
    path = om.constant_model(tmp_path / "m.onnx", np.zeros((1, 6, 3), np.float32), metadata=meta)
    with pytest.raises(ModelError, match=r"metadata 'names' is not a Python literal"):
        Detector(path)


# ------------------------------------------------------------------------------------------------
# Names files
# ------------------------------------------------------------------------------------------------


def test_load_names_file_formats(tmp_path: Path):
    (tmp_path / "data.yaml").write_text("path: .\ntrain: a\nnames:\n  0: cone\n  1: person\n")
    assert load_names_file(tmp_path / "data.yaml") == {0: "cone", 1: "person"}
    (tmp_path / "list.yml").write_text("names: [cone, person, chair]\n")
    assert load_names_file(tmp_path / "list.yml") == {0: "cone", 1: "person", 2: "chair"}
    (tmp_path / "bare.yaml").write_text("- a\n- b\n")
    assert load_names_file(tmp_path / "bare.yaml") == {0: "a", 1: "b"}
    (tmp_path / "coco.names").write_text("person\nbicycle\n\ncar\n")
    assert load_names_file(tmp_path / "coco.names") == {0: "person", 1: "bicycle", 2: "car"}


def test_load_names_file_errors(tmp_path: Path):
    with pytest.raises(ConfigError, match=r"names file .*none.txt: cannot read it"):
        load_names_file(tmp_path / "none.txt")
    (tmp_path / "empty.txt").write_text("\n\n")
    with pytest.raises(ConfigError, match="expected one class name a line, found none"):
        load_names_file(tmp_path / "empty.txt")
    (tmp_path / "bad.yaml").write_text("names: [a, b\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: not valid YAML"):
        load_names_file(tmp_path / "bad.yaml")
    (tmp_path / "scalar.yaml").write_text("names: 3\n")
    with pytest.raises(ConfigError, match="expected a 'names' mapping or list, found int"):
        load_names_file(tmp_path / "scalar.yaml")
    (tmp_path / "gap.yaml").write_text("names: {0: a, 5: b}\n")
    with pytest.raises(ConfigError, match=r"class ids must run 0..1, found \[0, 5\]"):
        load_names_file(tmp_path / "gap.yaml")


# ------------------------------------------------------------------------------------------------
# The command
# ------------------------------------------------------------------------------------------------


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return _cli.run_cli(*args, timeout=120, cwd=REPO)


def test_cli_detect_json_and_text(colour_onnx: Path, tmp_path: Path):
    red = tmp_path / "red.png"
    cv2.imwrite(str(red), solid(48, 64, (0, 0, 255)))  # BGR on disk: this is red
    green = tmp_path / "green.png"
    cv2.imwrite(str(green), solid(96, 128, (0, 255, 0)))
    proc = run_cli("detect", "--model", str(colour_onnx), str(red), str(green), "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    mean = 0.75 + 0.25 * GREY
    assert doc == [
        [
            {
                "class": "person",
                "class_id": 0,
                "score": round(0.9 * mean, 5),
                "box": [22.0, 14.0, 42.0, 34.0],
            },
            {
                "class": "person",
                "class_id": 0,
                "score": round(0.5 * mean, 5),
                "box": [15.0, 27.0, 25.0, 37.0],
            },
        ],
        [
            {
                "class": "car",
                "class_id": 1,
                "score": round(0.8 * mean, 5),
                "box": [30.0, 54.0, 50.0, 74.0],
            },
            {
                "class": "car",
                "class_id": 1,
                "score": round(0.3 * mean, 5),
                "box": [44.0, 28.0, 84.0, 68.0],
            },
        ],
    ]
    names = tmp_path / "names.txt"
    names.write_text("cone\nbarrel\n")
    proc = run_cli(
        "detect", "--model", str(colour_onnx), str(red), "--conf", "0.5", "--names", str(names)
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[1] == f"{red} (64x48): 1 detection"
    assert lines[2].split() == ["cone", f"{0.9 * mean:.3f}", "22.0", "14.0", "42.0", "34.0"]


def test_cli_errors_are_one_line(colour_onnx: Path, tmp_path: Path):
    proc = run_cli("detect", "--model", str(colour_onnx), str(tmp_path / "missing.png"))
    assert proc.returncode == 1
    assert proc.stderr.strip() == f"stereoviz: error: image {tmp_path / 'missing.png'} not found"
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    proc = run_cli("detect", "--model", str(colour_onnx), str(bad))
    assert proc.returncode == 1 and "OpenCV cannot decode it" in proc.stderr
    proc = run_cli("detect", "--model", str(tmp_path / "none.onnx"), str(bad))
    assert proc.returncode == 1 and "none.onnx not found" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


# ------------------------------------------------------------------------------------------------
# Against Ultralytics' own predictor (fixture recorded by make_ultralytics_fixture.py)
# ------------------------------------------------------------------------------------------------


def _ultralytics_cases() -> list[dict]:
    doc = json.loads((FIXTURES / "ultralytics_predict.json").read_text())
    return [dict(case, recipes=doc["recipes"], names=doc["names"]) for case in doc["cases"]]


@pytest.mark.parametrize(
    "case", _ultralytics_cases(), ids=lambda c: f"{c['model'][16:-5]}-conf{c['conf']}"
)
def test_matches_ultralytics_predict(case: dict):
    """Same ONNX, same images: Ultralytics' boxes within 1 px and scores within 1e-3."""
    from make_ultralytics_fixture import draw

    imgsz = case["imgsz"] if isinstance(case["imgsz"], int) else tuple(case["imgsz"])
    det = Detector(FIXTURES / case["model"], conf=case["conf"], iou=case["iou"], imgsz=imgsz)
    assert det.names == {int(k): v for k, v in case["names"].items()}
    assert det.dynamic_shape == case["model"].endswith("dynamic.onnx")
    total = 0
    for recipe, expected in zip(case["recipes"], case["detections"], strict=True):
        ours = det.detect(draw(recipe))
        assert len(ours) == len(expected), recipe["size"]
        for d, e in zip(ours, expected, strict=True):
            assert d.class_id == e["class_id"]
            assert d.score == pytest.approx(e["score"], abs=1e-3)
            np.testing.assert_allclose(d.box, e["box"], atol=1.0)
        total += len(ours)
    assert total == sum(len(e) for e in case["detections"])


# ------------------------------------------------------------------------------------------------
# Training (Ultralytics is an optional extra: only the checks before it are tested here)
# ------------------------------------------------------------------------------------------------


def write_yolo_dataset(root: Path, extra: str = "") -> Path:
    for split in ("train", "val"):
        (root / "images" / split).mkdir(parents=True)
        (root / "labels" / split).mkdir(parents=True)
    data = root / "data.yaml"
    data.write_text(
        f"path: {root}\ntrain: images/train\nval: images/val\nnames:\n  0: cone\n{extra}"
    )
    return data


def test_check_dataset(tmp_path: Path):
    from stereoviz.models.train_detector import check_dataset

    assert check_dataset(write_yolo_dataset(tmp_path / "ok"))["names"] == {0: "cone"}
    with pytest.raises(ConfigError, match=r"dataset .*nope.yaml not found"):
        check_dataset(tmp_path / "nope.yaml")
    (tmp_path / "keys.yaml").write_text("train: a\nnames: [x]\n")
    with pytest.raises(ConfigError, match=r"keys.yaml: missing 'val'"):
        check_dataset(tmp_path / "keys.yaml")
    dl = write_yolo_dataset(tmp_path / "dl", "download: https://example.com/d.zip\n")
    with pytest.raises(ConfigError, match="has a 'download' entry; stereoviz trains offline"):
        check_dataset(dl)
    gone = write_yolo_dataset(tmp_path / "gone")
    (tmp_path / "gone" / "images" / "val").rmdir()
    with pytest.raises(ConfigError, match=r"val path .*gone/images/val does not exist"):
        check_dataset(gone)


def test_train_without_ultralytics_says_how_to_install(tmp_path: Path, monkeypatch):
    import importlib.util

    from stereoviz.models import train_detector as td

    real = importlib.util.find_spec
    monkeypatch.setattr(
        td.importlib.util, "find_spec", lambda name: None if name == "ultralytics" else real(name)
    )
    data = write_yolo_dataset(tmp_path / "d")
    with pytest.raises(ModelError, match=r"optional Ultralytics package \(AGPL-3.0\).*pip install"):
        td.train_detector(data, tmp_path / "out.onnx", epochs=1)
    with pytest.raises(ConfigError, match=r"output .*out.pt: expected a .onnx path"):
        td.train_detector(data, tmp_path / "out.pt")
    with pytest.raises(ConfigError, match=r"model .*gone.onnx: not found"):
        td.train_detector(data, tmp_path / "out.onnx", model=str(tmp_path / "gone.onnx"))


def test_commands_import_nothing_heavy():
    code = (
        "import sys, stereoviz.commands.detect, stereoviz.commands.train_detector;"
        "heavy = {'numpy', 'cv2', 'onnxruntime', 'ultralytics', 'torch'} & set(sys.modules);"
        "print(sorted(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert out.stdout.strip() == "[]", out.stderr


@pytest.mark.parametrize(
    ("model", "pretrained"), [("yolov8n.yaml", False), ("last.pt", True), ("shipped.onnx", True)]
)
def test_train_detector_keeps_checkpoint_weights_only_for_a_pt(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, model: str, pretrained: bool
):
    """A yaml trains from fresh weights; a .pt continues from its weights (Ultralytics 8.4
    drops a checkpoint's weights when ``pretrained`` is False); an ONNX export is rebuilt into
    a .pt first and continues from that."""
    import importlib.util
    import types

    from stereoviz.models import train_detector as td

    calls: dict[str, object] = {}
    run = tmp_path / "run"
    (run / "weights").mkdir(parents=True)
    (run / "weights" / "best.pt").write_bytes(b"w")
    exported = tmp_path / "best.onnx"
    exported.write_bytes(b"onnx")

    class FakeYOLO:
        names = {0: "cone"}

        def __init__(self, path: str, task: str) -> None:
            calls.setdefault("loaded", []).append(path)  # type: ignore[union-attr]

        def train(self, **kw: object) -> None:
            calls["train"] = kw
            self.trainer = types.SimpleNamespace(
                save_dir=str(run), best=str(run / "weights" / "best.pt"), last="", metrics={}
            )

        def export(self, **kw: object) -> str:
            calls["export"] = kw
            return str(exported)

    fake = types.ModuleType("ultralytics")
    fake.YOLO = FakeYOLO  # type: ignore[attr-defined]
    utils = types.ModuleType("ultralytics.utils")
    utils.SETTINGS = {}  # type: ignore[attr-defined]
    torch_utils = types.ModuleType("ultralytics.utils.torch_utils")
    torch_utils.NUM_THREADS = 0  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "ultralytics", fake)
    monkeypatch.setitem(sys.modules, "ultralytics.utils", utils)
    monkeypatch.setitem(sys.modules, "ultralytics.utils.torch_utils", torch_utils)
    real = importlib.util.find_spec
    monkeypatch.setattr(
        td.importlib.util, "find_spec", lambda n: object() if n == "ultralytics" else real(n)
    )
    monkeypatch.setattr(td, "_offline_environment", lambda config_dir: None)  # needs matplotlib
    rebuilt = tmp_path / "p" / "train.from-onnx.pt"

    def fake_rebuild(onnx_path: object, output: Path, data_yaml: object, **kw: object) -> Path:
        calls["rebuilt"] = (onnx_path, output, kw)
        return output

    monkeypatch.setattr(td, "checkpoint_from_onnx", fake_rebuild)
    if model.endswith(".onnx"):
        model = str(tmp_path / model)
        Path(model).write_bytes(b"onnx")
    data = write_yolo_dataset(tmp_path / "d")
    res = td.train_detector(
        data, tmp_path / "out.onnx", model=model, epochs=1, project=tmp_path / "p",
        export_imgsz=(288, 384),
    )  # fmt: skip
    train = calls["train"]
    assert isinstance(train, dict)
    assert train["pretrained"] is pretrained
    if model.endswith(".onnx"):
        assert calls["rebuilt"] == (model, rebuilt, {"arch": "yolov8n.yaml", "imgsz": 640})
        assert calls["loaded"] == [str(rebuilt), str(run / "weights" / "best.pt")]
    else:
        assert "rebuilt" not in calls
        assert calls["loaded"] == [model, str(run / "weights" / "best.pt")]
    assert calls["export"]["imgsz"] == (288, 384)  # type: ignore[index]
    assert res.onnx.read_bytes() == b"onnx" and res.names == {0: "cone"}
    # CPU training gets every available core, not Ultralytics' cpu_count() - 1.
    assert torch_utils.NUM_THREADS == td.available_cores()  # type: ignore[attr-defined]
    td.train_detector(data, tmp_path / "out.onnx", model=model, epochs=1, threads=3)
    assert torch_utils.NUM_THREADS == 3  # type: ignore[attr-defined]
    torch_utils.NUM_THREADS = 0  # type: ignore[attr-defined]
    td.train_detector(data, tmp_path / "out.onnx", model=model, epochs=1, device="0")
    assert torch_utils.NUM_THREADS == 0  # a GPU run leaves the CPU threads alone


def test_training_threads():
    from stereoviz.models import train_detector as td

    assert td.training_threads(None) == td.available_cores() >= 1
    assert td.training_threads(5) == 5
    with pytest.raises(ConfigError, match=r"threads: expected >= 1, found 0"):
        td.training_threads(0)
