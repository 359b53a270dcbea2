"""Comparison sums and the panel's text: exact numbers from hand-built comparisons."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from stereoviz.pipeline.compare import Comparison, ObjectCheck
from stereoviz.types import Cylinder
from stereoviz.ui import comparison as cmp
from stereoviz.ui.panels import (
    comparison_html,
    format_progress,
    format_time_status,
    plot_payload,
    speed_from_label,
)


def cyl(x: float, label: str = "bottle") -> Cylinder:
    return Cylinder(np.array([x, 1.0, 0.0]), 0.1, 0.3, "odom", label)


def check(
    name: str, hit: bool, lidar_visible: bool, depth_err: float, pos_err: float
) -> ObjectCheck:
    return ObjectCheck(
        1,
        name,
        lidar_visible,
        3.0,
        hit,
        lidar_visible,
        position_error_m=pos_err if hit else math.nan,
        depth_error_m=depth_err if hit else math.nan,
    )


def view(cylinders: list, comparison: Comparison | None) -> SimpleNamespace:
    return SimpleNamespace(cylinders=cylinders, comparison=comparison)


FRAME_A = Comparison(
    both=[0],
    stereo_only=[1, 2],
    lidar_only=np.array([[4.0, -1.0]]),
    objects=[check("glass", True, False, -0.3, 0.1), check("bottle", True, True, 0.1, 0.05)],
)
FRAME_B = Comparison(
    both=[],
    stereo_only=[0],
    lidar_only=np.zeros((0, 2)),
    objects=[check("smoke", False, False, 0.0, 0.0)],
)


def test_blind_flags_and_rows() -> None:
    v = view([cyl(1.0), cyl(2.0, "glass"), cyl(3.0)], FRAME_A)
    assert cmp.lidar_blind_flags(v) == [False, True, True]
    assert cmp.lidar_blind_flags(view([cyl(1.0)], None)) == [False]
    rows = cmp.object_rows(v)
    assert [(r["label"], r["source"]) for r in rows] == [
        ("bottle", "both"),
        ("glass", "stereo_only"),
        ("bottle", "stereo_only"),
        ("cluster", "lidar_only"),
    ]
    assert rows[-1]["xy"] == (4.0, -1.0)
    assert cmp.frame_counts(v) == {
        "both": 1,
        "stereo_only": 2,
        "lidar_only": 1,
        "gt_in_view": 2,
        "gt_stereo_hits": 2,
        "gt_lidar_hits": 1,
        "gt_lidar_invisible_stereo_hits": 1,
    }
    assert cmp.frame_counts(view([], None)) is None


def test_recording_sums_and_ground_truth_summary() -> None:
    pers = {0: SimpleNamespace(comparison=FRAME_A), 1: SimpleNamespace(comparison=FRAME_B)}
    totals = cmp.recording_counts(pers)
    assert totals["both"] == 1 and totals["stereo_only"] == 3 and totals["lidar_only"] == 1
    assert totals["gt_in_view"] == 3 and totals["gt_stereo_hits"] == 2
    assert cmp.recording_counts({}) is None
    s = cmp.ground_truth_summary(pers)
    assert s["in_view"] == 3 and s["hits"] == 2 and s["misses"] == 1
    assert s["lidar_invisible"] == 2 and s["lidar_invisible_hits"] == 1 and s["lidar_hits"] == 1
    assert s["mean_depth_error_m"] == pytest.approx(0.2)  # mean of |−0.3| and |0.1|
    assert s["mean_position_error_m"] == pytest.approx(0.075)
    no_gt = {0: SimpleNamespace(comparison=Comparison([0], [], np.zeros((0, 2))))}
    assert cmp.ground_truth_summary(no_gt) is None


def test_plot_series() -> None:
    pers = {3: SimpleNamespace(comparison=FRAME_B), 1: SimpleNamespace(comparison=FRAME_A)}
    stamps = np.array([0, 100, 200, 300], dtype=np.int64) * 1_000_000
    x, ys = cmp.plot_series("counts", pers, stamps)
    np.testing.assert_allclose(x, [0.1, 0.3])
    np.testing.assert_array_equal(ys[0], [1, 0])  # both
    np.testing.assert_array_equal(ys[1], [2, 1])  # stereo only
    np.testing.assert_array_equal(ys[2], [1, 0])  # LiDAR only
    x, ys = cmp.plot_series("depth_error", pers, stamps)
    np.testing.assert_allclose(x, [0.1])  # frame 3 has no stereo hit
    np.testing.assert_allclose(ys[0], [0.2])
    data, series = plot_payload("counts", *cmp.plot_series("counts", {}, stamps))
    assert [len(a) for a in data] == [1, 1, 1, 1] and len(series) == 4


def test_comparison_html_highlights_and_escapes() -> None:
    v = view([cyl(1.0, "<b>x</b>"), cyl(2.0, "glass")], FRAME_A)
    html = comparison_html(
        cmp.frame_counts(v),
        {"both": 7, "stereo_only": 5, "lidar_only": 2},
        cmp.object_rows(v),
        cmp.ground_truth_rows(v),
        cmp.ground_truth_summary({0: SimpleNamespace(comparison=FRAME_A)}),
        highlight="#ff00ff",
    )
    assert "&lt;b&gt;x&lt;/b&gt;" in html and "<b>x</b>" not in html
    assert (
        "<tr style='color:#ff00ff;font-weight:600'><td>stereo only (LiDAR-invisible)</td>" in html
    )
    assert "<td style='text-align:center'>2</td><td style='text-align:center'>5</td>" in html
    assert "glass ⚠" in html and "-0.30" in html
    assert "stereo hit 2 of 2 objects in view (0 missed)" in html
    empty = comparison_html(None, None, [])
    assert empty.count("–") == 6


def test_status_lines() -> None:
    assert format_time_status(1.2345, 20.0, 12, 220, "processed") == (
        "**t = 1.234 s** / 20.00 s &nbsp;·&nbsp; frame 13 / 220 &nbsp;·&nbsp; processed"
    )
    assert format_time_status(0, 1, 0, 2, "processing").endswith("raw (processing…)")
    assert format_time_status(0, 1, 0, 2, "raw").endswith("raw data")
    assert format_progress(20, 20, 4.0, None, True) == "Processed 20 / 20 frames in 4.0 s."
    assert format_progress(5, 20, 2.0, None, True) == "Processing 5 / 20 frames (2.5 frames/s)…"
    assert format_progress(5, 20, 2.0, "ModelError: <missing>", True) == (
        "Processing stopped: ModelError: &lt;missing&gt;"
    )
    assert format_progress(0, 20, 0.0, None, False) == "Processing unavailable: raw data only."
    assert speed_from_label("0.25×") == 0.25 and speed_from_label("4×") == 4.0
    assert speed_from_label("100×") == 1.0
