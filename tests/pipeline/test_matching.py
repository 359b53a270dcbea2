"""Left/right detection pairing: gates, global assignment, and reported leftovers."""

from __future__ import annotations

import pytest

from stereoviz.pipeline.matching import pair_detections
from stereoviz.types import Detection


def det(cx: float, cy: float, w: float = 40, h: float = 80, cls: int = 0, name: str = "person"):
    return Detection(cls, name, 0.9, (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2))


def test_pairs_two_objects_by_class_and_row():
    left = [det(300, 200), det(100, 150, cls=1, name="chair")]
    right = [det(80, 150, cls=1, name="chair"), det(290, 201)]
    m = pair_detections(left, right)
    assert m.pairs == [(0, 1), (1, 0)]
    assert m.unmatched_left == [] and m.unmatched_right == []
    # cost: row offset 1 px / 8 px tolerance; sizes equal.
    assert m.costs == pytest.approx([0.125, 0.0])


def test_distractor_of_same_class_on_other_rows_is_not_taken():
    left = [det(300, 200)]
    # The distractor has the smaller disparity and comes first, but sits 30 px lower.
    right = [det(295, 230), det(280, 202)]
    m = pair_detections(left, right)
    assert m.pairs == [(0, 1)]
    assert m.unmatched_right == [0]
    assert m.reasons_right == ["no same-class box on the same rows (row tolerance)"]


def test_global_assignment_beats_greedy_order():
    # L0 fits R0 best (cost 0.1) but also R1 (0.2); L1 fits only R0 (0.3). Greedy in left
    # order would give L0-R0 and strand L1; the global optimum pairs both.
    left = [det(320, 100), det(250, 98.4)]
    right = [det(200, 100.8), det(300, 101.6)]
    m = pair_detections(left, right)
    assert m.pairs == [(0, 1), (1, 0)]
    assert m.costs == pytest.approx([0.2, 0.3])
    assert m.unmatched_left == [] and m.unmatched_right == []


def test_gates_and_reasons():
    left = [
        det(300, 200, cls=2, name="dog"),  # no dog on the right
        det(100, 100),  # right person is to its right: negative disparity
        det(400, 300, w=40),  # right box at the right place but twice as wide
    ]
    right = [det(150, 100), det(390, 300, w=80)]
    m = pair_detections(left, right)
    assert m.pairs == []
    assert m.unmatched_left == [0, 1, 2]
    assert m.reasons_left == [
        "no box of the same class in the other image",
        "no same-class box at a plausible disparity",
        "no same-class box of similar size",
    ]
    assert m.unmatched_right == [0, 1]


def test_disparity_range_gate():
    left, right = [det(300, 200)], [det(250, 200)]  # D = 50
    assert pair_detections(left, right, max_disparity_px=60).pairs == [(0, 0)]
    assert pair_detections(left, right, max_disparity_px=40).pairs == []
    assert pair_detections(left, right, min_disparity_px=55, max_disparity_px=90).pairs == []


def test_size_tolerance_is_a_ratio_both_ways():
    left = [det(300, 200, w=40, h=80)]
    assert pair_detections(left, [det(290, 200, w=52, h=80)]).pairs == [(0, 0)]  # 1.30x
    assert pair_detections(left, [det(290, 200, w=53, h=80)]).pairs == []  # 1.325x
    assert pair_detections(left, [det(290, 200, w=40, h=80 / 1.3)]).pairs == [(0, 0)]


def test_one_to_one_with_more_right_than_left_boxes():
    left = [det(300, 200)]
    right = [det(290, 200), det(291, 201), det(289, 199)]
    m = pair_detections(left, right)
    assert m.pairs == [(0, 0)]
    assert m.unmatched_right == [1, 2]
    assert m.reasons_right == ["its feasible partners were assigned to better-fitting boxes"] * 2


def test_empty_sides():
    m = pair_detections([], [det(1, 1)])
    assert (m.pairs, m.unmatched_left, m.unmatched_right) == ([], [], [0])
    m = pair_detections([det(1, 1), det(5, 5)], [])
    assert m.unmatched_left == [0, 1]
    assert m.reasons_left == ["no detections in the right image"] * 2


def test_parameter_validation():
    with pytest.raises(ValueError, match="tolerances: expected > 0"):
        pair_detections([], [], row_tolerance_px=0)
    with pytest.raises(ValueError, match=r"disparity range: expected min < max, got \[5, 5\]"):
        pair_detections([], [], min_disparity_px=5, max_disparity_px=5)


def box_det(box, cls: int = 0, name: str = "glass_pane"):
    return Detection(cls, name, 0.9, tuple(float(v) for v in box))


def test_border_cut_pairs_use_the_uncut_column_and_skip_the_width_gate():
    # A pane 60 px of disparity away, cut by the right border: its left box is 140 px wide,
    # the right one 200 px (the right camera sees more of it). Without the border, the centre
    # column shift (30 px) passes the disparity gate, but the widths (ratio 1.43) do not.
    left = [box_det((500, 100, 640, 400))]
    right = [box_det((440, 101, 640, 401))]
    plain = pair_detections(left, right, min_disparity_px=40, max_disparity_px=100)
    assert plain.pairs == []
    assert plain.reasons_left == ["no same-class box at a plausible disparity"]
    m = pair_detections(left, right, min_disparity_px=40, max_disparity_px=100, image_width=640)
    assert m.pairs == [(0, 0)]
    assert m.costs == pytest.approx([1 / 8])  # 1 px row offset, widths not compared


def test_border_cut_on_both_sides_pairs_with_nothing():
    left = [box_det((0, 0, 640, 480)), box_det((300, 200, 340, 280))]
    right = [box_det((0, 2, 640, 478)), box_det((290, 200, 330, 280))]
    m = pair_detections(left, right, image_width=640)
    assert m.pairs == [(1, 1)]
    assert m.unmatched_left == [0] and m.unmatched_right == [0]
    assert m.reasons_left == ["cut by both image borders: its box gives no disparity"]
    # Without the border: the same pairs, but the reason only names a failed gate.
    plain = pair_detections(left, right)
    assert plain.pairs == [(1, 1)]
    assert plain.reasons_left == ["no same-class box of similar size"]
