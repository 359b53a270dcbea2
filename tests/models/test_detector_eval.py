"""The detector evaluation on a tiny recording and a tiny YOLO dataset written here: a real
ONNX detector (end-to-end export with fixed rows) and scripted stand-in detectors."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _onnx_models as om  # noqa: E402
from _truth_recording import write_truth_recording  # noqa: E402

from stereoviz.cli import main  # noqa: E402
from stereoviz.errors import ConfigError, RecordingError  # noqa: E402
from stereoviz.io import ros_encode as enc  # noqa: E402
from stereoviz.io.mcap_writer import RecordingWriter  # noqa: E402
from stereoviz.models.detector import Detector  # noqa: E402
from stereoviz.models.detector_eval import (  # noqa: E402
    _label_path,
    evaluate_detector,
    recording_images,
    source_kind,
    yolo_dataset_images,
)
from stereoviz.pipeline.transforms import quaternion_from_yaw  # noqa: E402
from stereoviz.types import (  # noqa: E402
    BoxAnnotation,
    CameraInfo,
    Detection,
    GroundTruthObject,
    ImageFrame,
)

PERFECT = 0.995  # Ultralytics' AP of a perfect class (see tests/pipeline)
T0 = 1_700_000_000_000_000_000
NAMES = {0: "bottle", 1: "book", 2: "smoke", 3: "jug", 4: "glass"}

# Every image of the recording holds the same true boxes (left = right: objects far away).
BOTTLE = (70.0, 40.0, 74.0, 70.0)  # 30 px tall
BOOK = (120.0, 45.0, 126.0, 60.0)  # 15 px tall
SMOKE = (20.0, 20.0, 60.0, 50.0)  # LiDAR-invisible, 30 px tall
JUG = (100.0, 80.0, 130.0, 110.0)  # 80 % hidden: an ignore region
GLASS = (140.0, 10.0, 142.0, 30.0)  # 2 px wide: an ignore region
TRUTH = [
    BoxAnnotation(1, "bottle", BOTTLE, 0.0),
    BoxAnnotation(2, "book", BOOK, 0.1),
    BoxAnnotation(3, "smoke", SMOKE, 0.0),
    BoxAnnotation(4, "jug", JUG, 0.8),
    BoxAnnotation(5, "glass", GLASS, 0.0),
]


def write_recording(path: Path, n_frames: int = 2) -> Path:
    """A 160 x 120 stereo recording with the boxes of ``TRUTH`` in both images of each frame."""
    k = np.array([[100, 0, 79.5], [0, 100, 59.5], [0, 0, 1.0]])
    p = np.array([[100, 0, 79.5, 0], [0, 100, 59.5, 0], [0, 0, 1.0, 0]])
    pr = p.copy()
    pr[0, 3] = -20.0
    objects = [
        GroundTruthObject(i + 1, b.class_name, "odom", np.array([5.0, 0.0, 0.3]),
                          quaternion_from_yaw(0), np.array([0.1, 0.1, 0.3]), "cylinder",
                          lidar_visible=b.class_name != "smoke")
        for i, b in enumerate(TRUTH)
    ]  # fmt: skip
    img = np.full((120, 160, 3), 90, dtype=np.uint8)
    with RecordingWriter(path) as w:
        w.write("/ground_truth/objects", enc.MARKER_ARRAY,
                enc.encode_ground_truth_markers(objects, T0), T0)  # fmt: skip
        for n in range(n_frames):
            t = T0 + n * 100_000_000
            for side, proj in (("left", p), ("right", pr)):
                frame = f"camera_{side}_optical"
                w.write_value(f"/stereo/{side}/image_raw", ImageFrame(t, frame, "rgb8", img), t)
                info = CameraInfo(t, frame, 160, 120, "plumb_bob", np.zeros(5), k, np.eye(3), proj)
                w.write_value(f"/stereo/{side}/camera_info", info, t)
                w.write(f"/ground_truth/{side}/boxes", enc.DETECTION2D_ARRAY,
                        enc.encode_box_annotations(TRUTH, t, frame), t)  # fmt: skip
    return path


def to_input(box):
    """A 160 x 120 image box in the 64 x 64 letterboxed input: scale 0.4, 8 px top padding."""
    x1, y1, x2, y2 = box
    return [x1 * 0.4, y1 * 0.4 + 8, x2 * 0.4, y2 * 0.4 + 8]


ROWS = np.array(
    [
        [*to_input(BOTTLE), 0.9, 0],
        [*to_input(SMOKE), 0.6, 2],
        [*to_input(BOOK), 0.2, 1],  # found, but below the 0.25 of the recall figures
        [*to_input(JUG), 0.5, 3],  # on the ignore region: dropped
        [*to_input((0.0, 90.0, 10.0, 118.0)), 0.3, 0],  # a false bottle
    ],
    dtype=np.float32,
)


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    return write_recording(tmp_path_factory.mktemp("deteval") / "truth.mcap")


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    meta = om.ultralytics_metadata(NAMES, end2end=True)
    return om.end2end_model(tmp_path_factory.mktemp("deteval") / "e2e.onnx", ROWS, metadata=meta)


class Scripted:
    """A stand-in detector: returns the next scripted list for each image it is given."""

    def __init__(self, outputs, names=None, conf=0.001):
        self.outputs, self.names, self.conf = list(outputs), names or {}, conf
        self.calls: list[int] = []

    def detect_images(self, images):
        self.calls.append(len(images))
        return [self.outputs.pop(0) for _ in images]


# --------------------------------------------------------------------------------------------
# Recordings
# --------------------------------------------------------------------------------------------


def test_recording_images_flags_ignore_regions_and_lidar_invisible(recording):
    items = list(recording_images(recording))
    assert len(items) == 4  # 2 frames x left, right
    assert [it.source.split()[-1] for it in items] == ["left", "right"] * 2
    first = items[0]
    assert first.image.shape == (120, 160, 3) and first.image.dtype == np.uint8
    assert [b.class_name for b in first.truth] == ["bottle", "book", "smoke", "jug", "glass"]
    assert first.ignore == (False, False, False, True, True)
    assert first.lidar_invisible == (False, False, True, False, False)
    assert list(recording_images(recording, max_occlusion=0.9))[0].ignore[3] is False
    assert len(list(recording_images(recording, every=2))) == 2
    assert len(list(recording_images(recording, max_frames=1))) == 2


def test_real_detector_on_a_recording(recording, model):
    det = Detector(model, conf=0.001)
    report = evaluate_detector([recording], detector=det)
    m = report.metrics
    by = m.by_name()
    assert (m.images, m.truths, m.ignored) == (4, 12, 8)
    assert set(by) == {"bottle", "book", "smoke", "jug", "glass"}
    # Bottle: 4 true positives at 0.9 ahead of 4 false ones at 0.3.
    assert by["bottle"].ap50 == pytest.approx(PERFECT)
    assert (by["bottle"].detections, by["bottle"].tp, by["bottle"].precision) == (8, 4, 0.5)
    assert by["smoke"].ap50 == pytest.approx(PERFECT) and by["smoke"].recall_tall == 1.0
    # Book: found at 0.2, so in AP but not in recall at 0.25; 15 px tall, not "tall".
    assert by["book"].ap50 == pytest.approx(PERFECT)
    assert (by["book"].recall, by["book"].truths_tall) == (0.0, 0)
    assert math.isnan(by["book"].recall_tall)
    # Jug and glass: only ignore regions; the jug detection is dropped.
    assert (by["jug"].truths, by["jug"].ignored, by["jug"].detections) == (0, 4, 0)
    assert m.map50 == pytest.approx(PERFECT) and m.map50_95 == pytest.approx(PERFECT)
    assert (m.detections, m.tp) == (12, 8) and m.precision == pytest.approx(8 / 12)
    assert (m.recall, m.recall_tall, m.truths_tall) == (pytest.approx(8 / 12), 1.0, 8)
    assert report.lidar_invisible == (4, 4)
    assert report.passed()
    assert [(t.name, t.passed) for t in report.targets()] == [
        ("mAP50, all classes", True),
        ("recall >= 20 px, all objects", True),
        ("recall >= 20 px, LiDAR-invisible", True),
        ("recall >= 20 px, bottle", True),
        ("recall >= 20 px, smoke", True),
    ]
    s = report.sources[0]
    assert (s.kind, s.images, s.truths, s.ignored) == ("recording", 4, 12, 8)


def test_stereo_pairs_go_to_the_detector_together(recording):
    empty = Scripted([[]] * 4)
    report = evaluate_detector([recording], detector=empty)
    assert empty.calls == [2, 2]
    assert report.metrics.map50 == 0.0 and report.metrics.recall_tall == 0.0
    assert not report.passed()
    assert report.lidar_invisible == (0, 4)


def test_recording_without_ground_truth_is_an_error(tmp_path):
    path = write_truth_recording(tmp_path / "plain.mcap", with_truth=False)
    with pytest.raises(RecordingError, match=r"plain.mcap: expected true boxes of both cameras"):
        evaluate_detector([path], detector=Scripted([]))


def test_recording_without_object_truth_has_no_lidar_line(tmp_path):
    path = write_truth_recording(tmp_path / "t.mcap")
    # write_truth_recording's objects are LiDAR-visible: flagged, but none invisible.
    report = evaluate_detector([path], detector=Scripted([[]] * 4))
    assert report.lidar_invisible == (0, 0)
    lidar = [t for t in report.targets() if "LiDAR" in t.name][0]
    assert lidar.passed is None


# --------------------------------------------------------------------------------------------
# YOLO datasets
# --------------------------------------------------------------------------------------------


def write_dataset(root: Path) -> Path:
    (root / "images" / "val").mkdir(parents=True)
    (root / "labels" / "val").mkdir(parents=True)
    for name in ("a", "b"):
        cv2.imwrite(str(root / "images" / "val" / f"{name}.png"), np.zeros((80, 100, 3), np.uint8))
    # a: a 20 x 20 box of class 0, and a polygon of class 1 (bounds 10..30 x 8..32); b: none.
    (root / "labels" / "val" / "a.txt").write_text(
        "0 0.5 0.5 0.2 0.25\n\n1 0.1 0.1 0.3 0.1 0.3 0.4\n"
    )
    (root / "data.yaml").write_text("path: .\ntrain: images/val\nval: images/val\nnames: [a, b]\n")
    return root / "data.yaml"


def test_yolo_dataset_images(tmp_path):
    yaml_path = write_dataset(tmp_path)
    items = list(yolo_dataset_images(tmp_path))
    assert [Path(it.source).name for it in items] == ["a.png", "b.png"]
    assert [(b.class_name, b.box) for b in items[0].truth] == [
        ("a", pytest.approx((40.0, 30.0, 60.0, 50.0))),
        ("b", pytest.approx((10.0, 8.0, 30.0, 32.0))),
    ]
    assert items[1].truth == () and items[0].ignore == (False, False)
    assert items[0].lidar_invisible is None
    assert len(list(yolo_dataset_images(yaml_path))) == 2


def test_dataset_scored_with_a_stand_in_detector(tmp_path):
    yaml_path = write_dataset(tmp_path)
    det = Scripted(
        [
            [Detection(0, "a", 0.9, (40, 30, 60, 50)), Detection(1, "b", 0.8, (10, 8, 30, 32))],
            [Detection(0, "a", 0.7, (0, 0, 10, 10))],
        ],
        names={0: "a", 1: "b"},
    )
    report = evaluate_detector([yaml_path], detector=det)
    m = report.metrics
    assert det.calls == [1, 1]
    assert [(c.name, c.truths, c.truths_tall) for c in m.classes] == [("a", 1, 1), ("b", 1, 1)]
    assert m.map50 == pytest.approx(PERFECT)
    assert (m.precision, m.recall_tall) == (pytest.approx(2 / 3), 1.0)
    assert report.lidar_invisible is None
    assert report.sources[0].kind == "dataset"


def test_several_sources_get_their_own_figures_beside_the_pooled_ones(recording, tmp_path):
    yaml_path = write_dataset(tmp_path)
    found = [Detection(0, "bottle", 0.9, BOTTLE), Detection(2, "smoke", 0.8, SMOKE),
             Detection(1, "book", 0.7, BOOK)]  # fmt: skip
    det = Scripted([found] * 4 + [[], []], names={0: "bottle", 1: "book", 2: "smoke"})
    report = evaluate_detector([recording, yaml_path], detector=det)
    rec, data = report.sources
    assert (rec.map50, rec.truths_tall, rec.recall_tall) == (pytest.approx(PERFECT), 8, 1.0)
    assert rec.lidar_invisible_recall == 1.0
    assert (data.map50, data.truths_tall, data.recall_tall) == (0.0, 2, 0.0)
    assert data.lidar_invisible_recall is None  # a dataset does not say what the LiDAR sees
    m = report.metrics  # pooled: bottle, book, smoke perfect; a and b missed
    assert m.map50 == pytest.approx(3 * PERFECT / 5)
    assert (m.truths_tall, m.recall_tall) == (10, 0.8)
    assert report.lidar_invisible == (4, 4)
    text = report.format()
    rows = {x.split()[0]: x.split()[1:] for x in text.splitlines() if x.split()}
    assert rows["source"] == [
        "images",
        "GT>=20px",
        "mAP50",
        "R@0.25",
        "(>=20px)",
        "R",
        "LiDAR-invisible",
    ]
    assert rows[str(recording)] == ["4", "8", "0.995", "1.000", "1.000"]
    assert rows[str(yaml_path)] == ["2", "2", "0.000", "0.000"]
    md = report.to_markdown()
    assert f"| {recording} | 4 | 8 | 0.995 | 1.000 | 1.000 |" in md
    assert f"| {yaml_path} | 2 | 2 | 0.000 | 0.000 |  |" in md
    doc = json.loads(json.dumps(report.to_dict(), allow_nan=False))
    assert doc["sources"][1]["lidar_invisible_recall"] is None
    assert doc["sources"][0]["recall_tall"] == 1.0
    # One source: no per-source table, and its summary carries no figures of its own.
    single = evaluate_detector([recording], detector=Scripted([found] * 4))
    assert single.sources[0].map50 is None
    assert "source" not in {x.split()[0] for x in single.format().splitlines() if x.split()}


def test_label_path_is_ultralytics_img2label():
    assert _label_path(Path("/d/images/val/x.jpg")) == Path("/d/labels/val/x.txt")
    assert _label_path(Path("/images/d/images/x.png")) == Path("/images/d/labels/x.txt")


def test_bad_labels_name_the_line(tmp_path):
    write_dataset(tmp_path)
    (tmp_path / "labels" / "val" / "a.txt").write_text("0 0.5 0.5 0.2 0.25\n7 0.5 0.5 0.1 0.1\n")
    with pytest.raises(ConfigError, match=r"a.txt:2: class 7 is not in the dataset's names"):
        list(yolo_dataset_images(tmp_path))
    (tmp_path / "labels" / "val" / "a.txt").write_text("0 0.5 0.5 0.2\n")
    with pytest.raises(ConfigError, match=r"a.txt:1: expected 'class cx cy w h' \(5 numbers\)"):
        list(yolo_dataset_images(tmp_path))
    (tmp_path / "labels" / "val" / "a.txt").write_text("0 0.5 x 0.2 0.2\n")
    with pytest.raises(ConfigError, match=r"a.txt:1: expected numbers"):
        list(yolo_dataset_images(tmp_path))


def test_dataset_without_the_split(tmp_path):
    write_dataset(tmp_path)
    with pytest.raises(ConfigError, match=r"data.yaml: no 'test' split"):
        list(yolo_dataset_images(tmp_path, split="test"))


# --------------------------------------------------------------------------------------------
# Sources and settings
# --------------------------------------------------------------------------------------------


def test_source_kind(tmp_path, recording):
    assert source_kind(recording) == "recording"
    assert source_kind(write_dataset(tmp_path / "ds")) == "dataset"
    assert source_kind(tmp_path / "ds") == "dataset"
    with pytest.raises(ConfigError, match=r"nope.mcap: not found"):
        source_kind(tmp_path / "nope.mcap")
    with pytest.raises(ConfigError, match=r"must hold a YOLO data.yaml"):
        source_kind(tmp_path)
    (tmp_path / "x.bag").write_bytes(b"")
    with pytest.raises(ConfigError, match=r"x.bag: expected a .mcap recording.*found a .bag file"):
        source_kind(tmp_path / "x.bag")


def test_settings_are_checked(recording):
    with pytest.raises(ConfigError, match=r"conf 0.25 is below the detector's own threshold 0.3"):
        evaluate_detector([recording], detector=Scripted([], conf=0.3))
    with pytest.raises(ConfigError, match=r"matching: expected one of ultralytics, coco"):
        evaluate_detector([recording], detector=Scripted([]), method="voc")
    with pytest.raises(ConfigError, match=r"at least one source"):
        evaluate_detector([], detector=Scripted([]))


# --------------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------------


def test_command_prints_the_table_and_writes_markdown(recording, model, tmp_path, capsys):
    out = tmp_path / "report.md"
    assert main(["evaluate-detector", str(recording), "--model", str(model), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    header = next(x for x in lines if x.startswith("class"))
    assert header.split() == ["class", "GT", "GT>=20px", "ignored", "AP50", "AP50-95", "R@0.25",
                              "(>=20px)", "R@0.25", "P@0.25"]  # fmt: skip
    row = {x.split()[0]: x.split() for x in lines if x.split() and x.split()[0] in NAMES.values()}
    assert row["bottle"][1:] == ["4", "4", "0", "0.995", "0.995", "1.000", "1.000", "0.500"]
    assert row["book"][1:] == ["4", "0", "0", "0.995", "0.995", "-", "0.000", "-"]
    assert row["jug"][1:] == ["0", "0", "4", "-", "-", "-", "-", "-"]
    all_row = next(x for x in lines if x.startswith("all ")).split()
    assert all_row[1:] == ["12", "8", "8", "0.995", "0.995", "1.000", "0.667", "0.667"]
    assert "PASS  mAP50, all classes" in text and "MISS" not in text
    md = out.read_text()
    assert "| class | GT |" in md and "| **all** | **12** | **8** | **8** | **0.995** |" in md


def test_command_json_and_strict(recording, tmp_path, capsys):
    meta = om.ultralytics_metadata(NAMES, end2end=True)
    rows = ROWS[[4]]  # only the false bottle
    weak = om.end2end_model(tmp_path / "weak.onnx", rows, metadata=meta)
    assert main(["evaluate-detector", str(recording), "--model", str(weak), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["metrics"]["map50"] == 0.0 and doc["passed"] is False
    assert doc["lidar_invisible"] == {"matched": 0, "total": 4}
    by = {c["name"]: c for c in doc["metrics"]["classes"]}
    assert by["bottle"]["precision"] == 0.0 and by["smoke"]["recall_tall"] == 0.0
    assert by["book"]["recall_tall"] is None
    assert main(["evaluate-detector", str(recording), "--model", str(weak), "--strict"]) == 3
    assert "MISS  mAP50, all classes" in capsys.readouterr().out


def test_command_errors_are_one_line(tmp_path, capsys):
    assert main(["evaluate-detector", str(tmp_path / "missing.mcap")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("stereoviz: error: ") and "missing.mcap: not found" in err
    assert main(["evaluate-detector", str(tmp_path), "--every", "0"]) == 1
    assert "--every: expected at least 1, found 0" in capsys.readouterr().err
