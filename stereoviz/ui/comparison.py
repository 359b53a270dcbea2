"""LiDAR against stereo for the comparison panel, the scene highlights and the plot.

Per frame the engine's :class:`~stereoviz.pipeline.compare.Comparison` says which cylinders the
LiDAR also sees (``both``), which it does not (``stereo_only``: the LiDAR-invisible obstacles),
where compact LiDAR clusters stand that no cylinder explains (``lidar_only``), and, with ground
truth, what each source made of every true object in view. This module sums that over the
processed frames and shapes it for display. Pure numpy; positions are (x, y) m in ``odom``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

COUNT_KEYS: tuple[str, ...] = ("both", "stereo_only", "lidar_only")
GT_KEYS: tuple[str, ...] = (
    "gt_in_view",
    "gt_stereo_hits",
    "gt_lidar_hits",
    "gt_lidar_invisible_stereo_hits",
)


def lidar_blind_flags(view: Any) -> list[bool]:
    """Per cylinder of ``view``: True when the LiDAR does not see it (``stereo_only``)."""
    cmp = view.comparison
    if cmp is None:
        return [False] * len(view.cylinders)
    blind = set(cmp.stereo_only)
    return [k in blind for k in range(len(view.cylinders))]


def lidar_only_centres(view: Any) -> np.ndarray:
    """(K, 2) centres of the LiDAR clusters in view that no stereo cylinder explains."""
    cmp = view.comparison
    if cmp is None:
        return np.zeros((0, 2))
    return np.asarray(cmp.lidar_only, dtype=np.float64).reshape(-1, 2)


def frame_counts(view: Any) -> dict[str, int] | None:
    """both / stereo_only / lidar_only (and the ground-truth counts) of one processed frame."""
    return None if view.comparison is None else dict(view.comparison.counts)


def recording_counts(perceptions: Mapping[int, Any]) -> dict[str, int] | None:
    """The per-frame counts summed over every processed frame (None before the first)."""
    if not perceptions:
        return None
    total = dict.fromkeys(COUNT_KEYS, 0)
    for per in perceptions.values():
        for k, v in per.comparison.counts.items():
            total[k] = total.get(k, 0) + int(v)
    return total


def object_rows(view: Any) -> list[dict[str, Any]]:
    """One row per obstacle of the frame: every cylinder (``both`` or ``stereo_only``) and
    every unexplained LiDAR cluster (``lidar_only``), with its floor position."""
    rows = []
    flags = lidar_blind_flags(view)
    for k, c in enumerate(view.cylinders):
        center = np.asarray(c.center, dtype=np.float64)
        rows.append(
            {
                "label": c.label or "object",
                "source": "stereo_only" if flags[k] else "both",
                "xy": (float(center[0]), float(center[1])),
            }
        )
    for xy in lidar_only_centres(view):
        rows.append(
            {"label": "cluster", "source": "lidar_only", "xy": (float(xy[0]), float(xy[1]))}
        )
    return rows


def ground_truth_rows(view: Any) -> list[dict[str, Any]]:
    """One row per true object in view: class, whether each source saw it, the estimate's
    errors (m; NaN when stereo missed it)."""
    if view.comparison is None:
        return []
    return [
        {
            "label": o.class_name,
            "lidar_visible": bool(o.lidar_visible),
            "stereo_hit": bool(o.stereo_hit),
            "lidar_hit": bool(o.lidar_hit),
            "true_depth_m": float(o.true_depth_m),
            "depth_error_m": float(o.depth_error_m),
            "position_error_m": float(o.position_error_m),
        }
        for o in view.comparison.objects
    ]


def ground_truth_summary(perceptions: Mapping[int, Any]) -> dict[str, Any] | None:
    """Over the processed frames: true objects in view (object × frame), stereo hits and
    misses, LiDAR hits, LiDAR-invisible objects stereo caught, and the mean |depth error| and
    position error (m) of the hits. None without ground truth."""
    checks = [o for per in perceptions.values() for o in per.comparison.objects]
    if not checks:
        return None
    hits = [o for o in checks if o.stereo_hit]
    depth = [abs(o.depth_error_m) for o in hits if math.isfinite(o.depth_error_m)]
    pos = [o.position_error_m for o in hits if math.isfinite(o.position_error_m)]
    return {
        "in_view": len(checks),
        "hits": len(hits),
        "misses": len(checks) - len(hits),
        "lidar_hits": sum(o.lidar_hit for o in checks),
        "lidar_invisible_hits": sum(o.stereo_hit and not o.lidar_visible for o in checks),
        "lidar_invisible": sum(not o.lidar_visible for o in checks),
        "mean_depth_error_m": float(np.mean(depth)) if depth else math.nan,
        "mean_position_error_m": float(np.mean(pos)) if pos else math.nan,
    }


def plot_series(
    key: str, perceptions: Mapping[int, Any], stamps: np.ndarray
) -> tuple[np.ndarray, list[np.ndarray]]:
    """x (s since the first frame) and the y series of plot ``key`` over processed frames:
    ``counts`` → both, stereo only, LiDAR only per frame; ``depth_error`` → mean |depth error|
    (m) of the frame's ground-truth hits (frames without a hit are left out)."""
    idx = sorted(perceptions)
    if not idx or len(stamps) == 0:
        return np.zeros(0), []
    if key == "depth_error":
        xs, ys = [], []
        for i in idx:
            errs = [
                abs(o.depth_error_m)
                for o in perceptions[i].comparison.objects
                if o.stereo_hit and math.isfinite(o.depth_error_m)
            ]
            if errs:
                xs.append((stamps[i] - stamps[0]) / 1e9)
                ys.append(float(np.mean(errs)))
        return np.array(xs, dtype=np.float64), [np.array(ys, dtype=np.float64)]
    x = ((stamps[idx] - stamps[0]) / 1e9).astype(np.float64)
    cols: list[list[float]] = [[], [], []]
    for i in idx:
        counts = perceptions[i].comparison.counts
        for col, k in zip(cols, COUNT_KEYS, strict=True):
            col.append(float(counts.get(k, 0)))
    return x, [np.array(c) for c in cols]


def fmt_m(v: float) -> str:
    """A length in metres for a table cell ('–' for NaN)."""
    return f"{v:+.2f}" if isinstance(v, float) and math.isfinite(v) else "–"
