"""The vectorised comparison against the per-object code it replaced (copied below as the
reference): identical results, bit for bit, on a few hundred random scenes."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from scipy import ndimage

from stereoviz.pipeline.compare import (
    Comparison,
    ObjectCheck,
    ViewCone,
    compare_frame,
    lidar_clusters,
)
from stereoviz.types import Cylinder, GroundTruthObject, ObjectEstimate

# --------------------------------------------------------------------------------------------
# The reference: stereoviz/pipeline/compare.py before the vectorisation (issue #6)
# --------------------------------------------------------------------------------------------


def ref_contains(view: ViewCone, xy: np.ndarray) -> np.ndarray:
    d = np.asarray(xy, dtype=np.float64).reshape(-1, 2) - np.asarray(view.origin)[:2]
    rng = np.hypot(d[:, 0], d[:, 1])
    bearing = np.arctan2(d[:, 1], d[:, 0]) - view.yaw
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    return (rng <= view.max_range) & (np.abs(bearing) <= view.half_fov)


def ref_lidar_clusters(xy, *, cell_m=0.1, max_extent_m=1.0):
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)] if len(p) else p
    if len(p) == 0:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    lo = p.min(axis=0)
    cells = np.floor((p - lo) / cell_m).astype(np.int64)
    cells += 1
    shape = tuple(cells.max(axis=0) + 2)
    raster = np.zeros(shape, dtype=bool)
    raster[cells[:, 0], cells[:, 1]] = True
    raster = ndimage.binary_dilation(raster, structure=np.ones((3, 3), dtype=bool))
    lab, n = ndimage.label(raster, structure=np.ones((3, 3), dtype=bool))
    point_lab = lab[cells[:, 0], cells[:, 1]] - 1
    centres = []
    keep_label = np.full(n, -1, dtype=np.int64)
    for k in range(n):
        members = p[point_lab == k]
        extent = members.max(axis=0) - members.min(axis=0)
        if float(extent.max()) <= max_extent_m:
            keep_label[k] = len(centres)
            centres.append(members.mean(axis=0))
    labels = keep_label[point_lab]
    return (np.array(centres).reshape(-1, 2), labels)


def ref_compare_frame(
    cylinders: Sequence[Cylinder],
    lidar_xy,
    *,
    view=None,
    estimates=None,
    ground_truth=(),
    camera_from_fixed=None,
    margin_m=0.15,
    gt_match_m=0.35,
) -> Comparison:
    lidar = np.asarray(lidar_xy, dtype=np.float64).reshape(-1, 2)
    lidar = lidar[np.isfinite(lidar).all(axis=1)]
    if cylinders:
        cxy = np.array([np.asarray(c.center, dtype=np.float64)[:2] for c in cylinders])
        rad = np.array([c.radius for c in cylinders], dtype=np.float64)
    else:
        cxy, rad = np.zeros((0, 2)), np.zeros(0)
    both, stereo_only = [], []
    if len(cxy):
        if len(lidar):
            d = np.linalg.norm(cxy[:, None, :] - lidar[None, :, :], axis=2)
            seen = (d <= (rad + margin_m)[:, None]).any(axis=1)
        else:
            seen = np.zeros(len(cxy), dtype=bool)
        both = np.flatnonzero(seen).tolist()
        stereo_only = np.flatnonzero(~seen).tolist()
    in_view = lidar if view is None else lidar[ref_contains(view, lidar)]
    centres, _ = ref_lidar_clusters(in_view)
    if len(centres) and len(cxy):
        d = np.linalg.norm(centres[:, None, :] - cxy[None, :, :], axis=2)
        explained = (d <= (rad + 2 * margin_m)[None, :]).any(axis=1)
        centres = centres[~explained]
    checks = []
    for obj in ground_truth:
        pos = np.asarray(obj.position, dtype=np.float64)
        if view is not None and not bool(ref_contains(view, pos[:2])[0]):
            continue
        foot = 0.5 * float(max(obj.size[0], obj.size[1]))
        true_depth = math.nan
        if camera_from_fixed is not None:
            true_depth = float((camera_from_fixed @ np.append(pos, 1.0))[2])
        lidar_hit = bool(
            len(lidar) and (np.linalg.norm(lidar - pos[:2], axis=1) <= foot + 0.05).any()
        )
        row = dict(
            object_id=obj.object_id,
            class_name=obj.class_name,
            lidar_visible=obj.lidar_visible,
            true_depth_m=true_depth,
            lidar_hit=lidar_hit,
            stereo_hit=False,
        )
        if len(cxy):
            dist = np.linalg.norm(cxy - pos[:2], axis=1)
            k = int(np.argmin(dist))
            if dist[k] <= max(gt_match_m, foot + rad[k]):
                row.update(stereo_hit=True, position_error_m=float(dist[k]))
                if estimates is not None and k < len(estimates):
                    est = estimates[k]
                    row.update(
                        depth_error_m=est.depth_m - true_depth,
                        width_error_m=est.width_m - float(max(obj.size[0], obj.size[1])),
                        height_error_m=est.height_m - float(obj.size[2]),
                    )
        checks.append(ObjectCheck(**row))
    return Comparison(both=both, stereo_only=stereo_only, lidar_only=centres, objects=checks)


# --------------------------------------------------------------------------------------------
# Random scenes
# --------------------------------------------------------------------------------------------


def _scene(rng: np.random.Generator):
    """Cylinders, a LiDAR scan (object arcs, walls, clutter, NaN rows), ground truth near and
    away from the cylinders, a view cone (or none), a camera transform (or none)."""
    n_cyl = int(rng.integers(0, 7))
    centres = rng.uniform(-6, 6, (n_cyl, 2))
    cylinders = [
        Cylinder(center=np.array([x, y, 0.0]), radius=float(rng.uniform(0.03, 0.6)), height=1.0)
        for x, y in centres
    ]
    parts = [np.zeros((0, 2))]
    for c in cylinders:
        if rng.random() < 0.6:  # LiDAR sees it (or something near it)
            a = rng.uniform(0, 2 * np.pi, int(rng.integers(3, 30)))
            r = c.radius + rng.uniform(-0.05, 0.25)
            parts.append(c.center[:2] + r * np.stack([np.cos(a), np.sin(a)], 1))
    for _ in range(int(rng.integers(0, 6))):  # LiDAR-only objects: compact clusters
        parts.append(rng.uniform(-6, 6, 2) + rng.normal(0, rng.uniform(0.02, 0.3), (12, 2)))
    for _ in range(int(rng.integers(0, 3))):  # walls
        a, b = rng.uniform(-8, 8, 2), rng.uniform(-8, 8, 2)
        t = np.linspace(0, 1, int(rng.integers(20, 200)))[:, None]
        parts.append(a + t * (b - a))
    parts.append(rng.uniform(-8, 8, (int(rng.integers(0, 40)), 2)))  # clutter
    lidar = np.concatenate(parts)
    if len(lidar) and rng.random() < 0.3:
        lidar[rng.integers(0, len(lidar), 3)] = [np.nan, np.inf][int(rng.integers(0, 2))]
    truth = []
    for i in range(int(rng.integers(0, 25))):
        if cylinders and rng.random() < 0.5:
            pos = cylinders[int(rng.integers(0, n_cyl))].center[:2] + rng.normal(0, 0.3, 2)
        else:
            pos = rng.uniform(-7, 7, 2)
        size = rng.uniform(0.02, 1.2, 3)
        if rng.random() < 0.2:
            size[1] = size[0]  # ties in max(size x, size y)
        truth.append(
            GroundTruthObject(
                object_id=i, class_name=f"c{i % 3}", frame_id="odom",
                position=np.array([pos[0], pos[1], rng.uniform(0, 1)]),
                orientation=np.array([0, 0, 0, 1.0]), size=size,
                lidar_visible=bool(rng.random() < 0.7),
            )
        )  # fmt: skip
    view = None
    if rng.random() < 0.8:
        view = ViewCone(
            origin=rng.uniform(-2, 2, 2),
            yaw=float(rng.uniform(-np.pi, np.pi)),
            half_fov=float(rng.uniform(0.3, 1.2)),
            max_range=float(rng.uniform(2, 9)),
        )
    camera = None
    if rng.random() < 0.8:
        q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        camera = np.eye(4)
        camera[:3, :3], camera[:3, 3] = q, rng.normal(size=3)
    estimates = None
    if rng.random() < 0.8:
        estimates = [
            ObjectEstimate(
                class_name="x", score=0.9, disparity_px=10.0, depth_m=float(rng.uniform(0.5, 9)),
                width_m=2 * c.radius, height_m=float(rng.uniform(0.1, 2)), left_box=(0, 0, 1, 1),
                right_box=None, position_camera=np.zeros(3), position_odom=c.center,
            )
            for c in cylinders[: int(rng.integers(0, n_cyl + 1))]  # sometimes fewer
        ]  # fmt: skip
    return (
        cylinders,
        lidar,
        dict(view=view, estimates=estimates, ground_truth=truth, camera_from_fixed=camera),
    )


def assert_same(a: Comparison, b: Comparison) -> None:
    assert a.both == b.both and a.stereo_only == b.stereo_only
    assert a.lidar_only.shape == b.lidar_only.shape
    np.testing.assert_array_equal(a.lidar_only, b.lidar_only)
    # repr of a dataclass shows every float to the last bit (NaN included)
    assert [repr(o) for o in a.objects] == [repr(o) for o in b.objects]
    assert a.counts == b.counts


@pytest.mark.parametrize("seed", range(4))
def test_compare_frame_equals_the_reference(seed):
    rng = np.random.default_rng(seed)
    checked = hits = 0
    for _ in range(100):
        cylinders, lidar, kw = _scene(rng)
        got, want = compare_frame(cylinders, lidar, **kw), ref_compare_frame(cylinders, lidar, **kw)
        assert_same(got, want)
        checked += len(want.objects)
        hits += sum(o.stereo_hit for o in want.objects)
    assert checked > 100 and hits > 10  # the scenes exercise the object checks


def test_compare_frame_edge_cases_equal_the_reference():
    rng = np.random.default_rng(11)
    cylinders, lidar, kw = _scene(rng)
    while not cylinders or not kw["ground_truth"]:
        cylinders, lidar, kw = _scene(rng)
    empty_view = ViewCone(origin=np.zeros(2), yaw=0.0, half_fov=0.0, max_range=0.0)
    cases = [
        ([], lidar, kw),
        (cylinders, np.zeros((0, 2)), kw),
        (cylinders, np.full((5, 2), np.nan), kw),
        ([], np.zeros((0, 2)), kw),
        (cylinders, lidar, {**kw, "view": None, "camera_from_fixed": None, "estimates": None}),
        (cylinders, lidar, {**kw, "view": empty_view}),
        (cylinders, lidar, {**kw, "ground_truth": []}),
    ]
    for cyl, scan, options in cases:
        assert_same(compare_frame(cyl, scan, **options), ref_compare_frame(cyl, scan, **options))


def test_lidar_clusters_equal_the_reference():
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(0, 400))
        centres = rng.uniform(-5, 5, (int(rng.integers(1, 15)), 2))
        spread = rng.uniform(0.01, 0.8, len(centres))[:, None]
        pick = rng.integers(0, len(centres), n)
        xy = centres[pick] + rng.normal(size=(n, 2)) * spread[pick]
        if n and rng.random() < 0.3:
            xy[rng.integers(0, n)] = np.nan
        cell, extent = float(rng.choice([0.05, 0.1, 0.2])), float(rng.uniform(0.2, 2.0))
        got = lidar_clusters(xy, cell_m=cell, max_extent_m=extent)
        want = ref_lidar_clusters(xy, cell_m=cell, max_extent_m=extent)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        assert got[0].shape == want[0].shape and got[1].dtype == want[1].dtype
