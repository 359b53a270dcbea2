"""scripts/int8_exact.py: sessions run the QDQ graph unoptimised (exact integer arithmetic up to
float rounding), and the shipped model still finds a shipped frame's objects that way."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import onnxruntime as ort

from stereoviz.models.detector import Detector
from stereoviz.models.detector_eval import recording_images
from stereoviz.pipeline.detection_metrics import box_iou

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _benchmarks import REPO, load_script  # noqa: E402

DEFAULT = REPO / "recordings" / "default.mcap"


def _iou(a, b) -> float:
    return float(box_iou(np.asarray([a]), np.asarray([b]))[0, 0])


def test_sessions_run_unoptimised_and_find_the_same_objects(monkeypatch):
    mod = load_script("int8_exact")
    frame = next(iter(recording_images(DEFAULT, every=1, max_frames=1)))
    fused = Detector(mode="sequential")
    level = fused._sessions[0].get_session_options().graph_optimization_level
    assert level == ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    expected = [d for d in fused.detect(frame.image) if d.score > 0.5]

    monkeypatch.setattr(ort, "SessionOptions", mod.ExactSessionOptions)
    exact = Detector(mode="sequential")
    level = exact._sessions[0].get_session_options().graph_optimization_level
    assert level == ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    found = exact.detect(frame.image)
    assert expected, "the shipped model finds nothing confident on the first frame"
    # Each confident detection is there: same class, IoU > 0.5 (a second, overlapping box of an
    # object can fall either side of NMS's IoU 0.7 between the two runs).
    for d in expected:
        assert any(e.class_name == d.class_name and _iou(e.box, d.box) > 0.5 for e in found), d
