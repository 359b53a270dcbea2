"""The viewer's detections panel: estimates, and the left detections without one with why."""

from __future__ import annotations

import numpy as np

from stereoviz.engine import Perception
from stereoviz.pipeline.compare import compare_frame
from stereoviz.types import Detection, ObjectEstimate
from stereoviz.ui.frame import ViewFrame, with_result
from stereoviz.ui.panels import detections_markdown

BOTTLE = Detection(0, "bottle", 0.9, (300.0, 200.0, 340.0, 280.0))
FALSE_BOX = Detection(10, "box", 0.5, (20.0, 396.0, 290.0, 480.0))
FLOOR = "under the floor: estimated 3.84 m away, its box's bottom edge meets the floor at 1.05 m"


def estimate() -> ObjectEstimate:
    return ObjectEstimate(
        "bottle", 0.9, 25.0, 4.0, 0.32, 0.64, BOTTLE.box, None, np.array([0.0, 0.0, 4.0])
    )


def test_markdown_lists_estimates_then_what_was_not_estimated():
    text = detections_markdown([estimate()], [(FALSE_BOX, FLOOR)])
    assert "| bottle | 0.90 | 4.00 m | 0.32 × 0.64 m |" in text
    assert text.endswith(f"- box 0.50: {FLOOR}")
    assert detections_markdown([]) == "_No stereo estimates in this frame._"
    only = detections_markdown([], [(FALSE_BOX, "no stereo partner")])
    assert only.startswith("_No stereo estimates") and only.endswith(
        "- box 0.50: no stereo partner"
    )


def test_with_result_pairs_each_unestimated_detection_with_its_reason():
    per = Perception(
        stamp_ns=1,
        left_detections=[BOTTLE, FALSE_BOX],
        right_detections=[],
        estimates=[estimate()],
        unmatched_left=[1],
        unmatched_right=[],
        cylinders=[],
        obstacle_points=np.zeros((0, 3), np.float32),
        obstacle_index=np.zeros(0, np.int64),
        lidar_points=np.zeros((0, 3), np.float32),
        lidar_origin=None,
        camera_origin=None,
        robot_pose=None,
        camera_pose=None,
        comparison=compare_frame([], np.zeros((0, 2))),
        notes=[],
        timings={},
        unmatched_reasons=[FLOOR],
    )
    view = with_result(ViewFrame(index=0, stamp_ns=1), per, {}, None)
    assert view.unestimated == ((FALSE_BOX, FLOOR),)
    assert view.estimates == (per.estimates[0],)
