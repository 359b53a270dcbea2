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
@pytest.mark.parametrize(("mode", "method"), [("sequential", "analytic"), ("auto", "xgboost")])
def test_factory_builds_what_the_command_line_asked(mode: str, method: str) -> None:
    build = default_pipeline_factory(
        Layout(), detector_model=str(default_model_path()), method=method, detector_mode=mode
    )
    with Recording(REC) as rec:
        processor, timeline = build(rec)
    det = processor.detector
    assert det.path == default_model_path()
    assert det.mode == (mode if mode != "auto" else ("parallel" if det.threads >= 2 else "batched"))
    assert processor.estimator.method == method
    assert timeline.history is False
    det.close()
