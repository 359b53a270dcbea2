"""Pair left and right detections of the same object in a rectified stereo pair.

A left box i and a right box j can be the same object only if every gate holds:

- same ``class_id``;
- their centre rows agree within ``row_tolerance_px`` (rectified: same scene row, same image row);
- the Eq. 1 disparity ``x_left - x_right`` lies in ``[min_disparity_px, max_disparity_px]``
  (positive: the object is in front of the rig; bounded: a plausible depth range);
- widths and heights agree within a factor ``1 + size_ratio_tolerance``.

With ``image_width`` given, the image's left and right borders are taken into account: a box
column cut by the border (:func:`~stereoviz.pipeline.stereo.border_cut_sides`, in either image)
is where the image ends, not the object, so the disparity gate uses the other column's offset
(:func:`~stereoviz.pipeline.stereo.edge_disparities`) and the width gate is skipped (the two
images see different parts of a cut object); a box cut by both borders has no box disparity and
pairs with nothing.

Among feasible pairs a cost (row offset and size mismatch, each relative to its tolerance) is
minimised by one global one-to-one assignment (``scipy.optimize.linear_sum_assignment``), so a
distractor of the same class cannot steal a box just by coming first. Boxes left over are
reported with the reason they found no partner.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from stereoviz.pipeline.stereo import (
    DEFAULT_BORDER_MARGIN_PX,
    border_cut_sides,
    disparity_of_columns,
)
from stereoviz.types import Detection

__all__ = ["MatchResult", "pair_detections"]

# Any infeasible cost exceeds the sum of all feasible ones, so the solver maximises the number
# of feasible pairs first and only then minimises their cost.
_INFEASIBLE = 1e6


@dataclass(frozen=True)
class MatchResult:
    """Outcome of :func:`pair_detections`.

    ``pairs``: (left index, right index), sorted by left index. ``unmatched_left`` /
    ``unmatched_right``: indices with no partner, sorted. ``reasons_left`` / ``reasons_right``:
    one short sentence per unmatched index (same order), naming the gate that failed.
    ``costs``: the assignment cost of each pair (same order as ``pairs``; 0 is a perfect match).
    """

    pairs: list[tuple[int, int]]
    unmatched_left: list[int]
    unmatched_right: list[int]
    reasons_left: list[str] = field(default_factory=list)
    reasons_right: list[str] = field(default_factory=list)
    costs: list[float] = field(default_factory=list)


def _boxes(dets: Sequence[Detection]) -> np.ndarray:
    if not dets:
        return np.zeros((0, 4))
    return np.asarray([d.box for d in dets], dtype=np.float64).reshape(-1, 4)


def _reasons(
    ok_class: np.ndarray, ok_row: np.ndarray, ok_disp: np.ndarray, ok_size: np.ndarray, axis: int
) -> list[str]:
    """Per row (axis=1) or column (axis=0) of the gate matrices: the first gate no candidate
    passes, or that every feasible partner went to a better pair."""
    steps = [
        (ok_class, "no box of the same class in the other image"),
        (ok_class & ok_row, "no same-class box on the same rows (row tolerance)"),
        (ok_class & ok_row & ok_disp, "no same-class box at a plausible disparity"),
        (ok_class & ok_row & ok_disp & ok_size, "no same-class box of similar size"),
    ]
    any_ok = [m.any(axis=axis) for m, _ in steps]
    n = ok_class.shape[1 - axis]
    out = []
    for i in range(n):
        for ok, (_, why) in zip(any_ok, steps, strict=True):
            if not ok[i]:
                out.append(why)
                break
        else:
            out.append("its feasible partners were assigned to better-fitting boxes")
    return out


def pair_detections(
    left: Sequence[Detection],
    right: Sequence[Detection],
    *,
    row_tolerance_px: float = 8.0,
    min_disparity_px: float = 0.5,
    max_disparity_px: float = 400.0,
    size_ratio_tolerance: float = 0.3,
    image_width: float | None = None,
    border_margin_px: float = DEFAULT_BORDER_MARGIN_PX,
) -> MatchResult:
    """Pair the detections of a rectified left and right image of one instant.

    ``left``, ``right``: detections of each image (boxes (x1, y1, x2, y2) pixels).
    ``row_tolerance_px``: largest centre-row difference; ``min/max_disparity_px``: the Eq. 1
    disparity range (from the rig's depth range: ``fx*B/Z_max`` … ``fx*B/Z_min``);
    ``size_ratio_tolerance``: largest relative width/height mismatch (0.3: within 30 %).
    ``image_width`` (pixels): take box columns within ``border_margin_px`` of the left or right
    border as cut (module docstring); None: every column is the object's (the paper's Eq. 1).
    Everything is vectorised over the (len(left), len(right)) candidate matrix.
    """
    if row_tolerance_px <= 0 or size_ratio_tolerance <= 0:
        raise ValueError(
            f"tolerances: expected > 0, got row {row_tolerance_px}, size {size_ratio_tolerance}"
        )
    if not min_disparity_px < max_disparity_px:
        raise ValueError(
            f"disparity range: expected min < max, got [{min_disparity_px}, {max_disparity_px}]"
        )
    n, m = len(left), len(right)
    if n == 0 or m == 0:
        return MatchResult(
            pairs=[],
            unmatched_left=list(range(n)),
            unmatched_right=list(range(m)),
            reasons_left=["no detections in the right image"] * n,
            reasons_right=["no detections in the left image"] * m,
        )
    lb, rb = _boxes(left), _boxes(right)
    lc = np.array([d.class_id for d in left])
    rc = np.array([d.class_id for d in right])

    ok_class = lc[:, None] == rc[None, :]
    dy = np.abs((lb[:, None, 1] + lb[:, None, 3]) - (rb[None, :, 1] + rb[None, :, 3])) / 2
    ok_row = dy <= row_tolerance_px
    dx1 = lb[:, None, 0] - rb[None, :, 0]
    dx2 = lb[:, None, 2] - rb[None, :, 2]
    if image_width is None:
        cut1 = cut2 = np.zeros((n, m), dtype=bool)
    else:
        lcut = border_cut_sides(lb, image_width, border_margin_px)
        rcut = border_cut_sides(rb, image_width, border_margin_px)
        cut1 = lcut[:, None, 0] | rcut[None, :, 0]
        cut2 = lcut[:, None, 1] | rcut[None, :, 1]
    # Eq. 1 (the shift of the centre column), or the uncut column's shift; NaN fails the gate.
    disp = disparity_of_columns(dx1, dx2, cut1, cut2)
    ok_disp = (disp >= min_disparity_px) & (disp <= max_disparity_px)
    eps = 1e-9
    lw = np.maximum(lb[:, 2] - lb[:, 0], eps)
    lh = np.maximum(lb[:, 3] - lb[:, 1], eps)
    rw = np.maximum(rb[:, 2] - rb[:, 0], eps)
    rh = np.maximum(rb[:, 3] - rb[:, 1], eps)
    # A cut object's two boxes cover different parts of it: their widths are not compared.
    log_w = np.where(cut1 | cut2, 0.0, np.abs(np.log(lw[:, None] / rw[None, :])))
    log_h = np.abs(np.log(lh[:, None] / rh[None, :]))
    log_tol = np.log1p(size_ratio_tolerance)
    ok_size = (log_w <= log_tol + 1e-12) & (log_h <= log_tol + 1e-12)

    feasible = ok_class & ok_row & ok_disp & ok_size
    cost = dy / row_tolerance_px + (log_w + log_h) / (2 * log_tol)
    cost = np.where(feasible, cost, _INFEASIBLE)
    rows, cols = linear_sum_assignment(cost)
    keep = feasible[rows, cols]
    pairs = sorted(zip(rows[keep].tolist(), cols[keep].tolist(), strict=True))
    matched_l = {i for i, _ in pairs}
    matched_r = {j for _, j in pairs}
    unmatched_l = [i for i in range(n) if i not in matched_l]
    unmatched_r = [j for j in range(m) if j not in matched_r]
    why_l = _reasons(ok_class, ok_row, ok_disp, ok_size, axis=1)
    if image_width is not None:
        for i in np.flatnonzero(lcut.all(axis=1)):
            if i in matched_l:
                continue
            why_l[i] = "cut by both image borders: its box gives no disparity"
    why_r = _reasons(ok_class, ok_row, ok_disp, ok_size, axis=0)
    return MatchResult(
        pairs=pairs,
        unmatched_left=unmatched_l,
        unmatched_right=unmatched_r,
        reasons_left=[why_l[i] for i in unmatched_l],
        reasons_right=[why_r[j] for j in unmatched_r],
        costs=[float(cost[i, j]) for i, j in pairs],
    )
