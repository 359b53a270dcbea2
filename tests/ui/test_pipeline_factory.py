"""The viewer's pipeline: the detector, models, method and detector mode the user asked for."""

from __future__ import annotations

from pathlib import Path

import pytest

from stereoviz.io.mcap_reader import Recording
from stereoviz.models.detector import default_model_path
from stereoviz.ui.layout import Layout
from stereoviz.ui.processing import default_pipeline_factory

REC = Path(__file__).resolve().parents[2] / "recordings" / "default.mcap"


@pytest.mark.skipif(not default_model_path().is_file(), reason="no shipped detector model")
@pytest.mark.parametrize(
    ("mode", "method", "imgsz", "input_size"),
    [("sequential", "analytic", (288, 384), (288, 384)), ("auto", "xgboost", None, (384, 512))],
)
def test_factory_builds_what_the_command_line_asked(
    mode: str, method: str, imgsz: tuple[int, int] | None, input_size: tuple[int, int]
) -> None:
    build = default_pipeline_factory(
        Layout(),
        detector_model=str(default_model_path()),
        method=method,
        detector_mode=mode,
        detector_imgsz=imgsz,
    )
    with Recording(REC) as rec:
        processor, timeline = build(rec)
    det = processor.detector
    assert det.path == default_model_path()
    assert det.mode == (mode if mode != "auto" else ("parallel" if det.threads >= 2 else "batched"))
    assert processor.estimator.method == method
    assert det.input_size == input_size  # (h, w); the shipped model's own is 384 x 512
    assert timeline.history is False
    det.close()
