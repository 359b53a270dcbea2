"""Pinhole geometry: boxes and depths to 3-D object positions in the camera and fixed frames.

The camera frame is the rectified left camera's optical frame (REP 103: x right, y down,
z forward, metres); pixel (u, v) at depth Z back-projects to
``((u - cx) Z / fx, (v - cy) Z / fy, Z)``. The fixed frame (``odom``) has z up and the floor at
``z = floor_z``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from stereoviz.pipeline.stereo import StereoRig
from stereoviz.pipeline.transforms import transform_points
from stereoviz.types import Detection, ObjectEstimate

__all__ = [
    "backproject",
    "box_centers",
    "estimate_objects",
    "floor_contact",
    "floor_depth_factor",
    "object_centers_camera",
    "pinhole_size",
]


def backproject(
    u: float | np.ndarray,
    v: float | np.ndarray,
    depth: float | np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
) -> np.ndarray:
    """Points in the camera optical frame from pixel coordinates and depths.

    ``u``, ``v``: pixels (scalars or (N,)); ``depth``: Z in metres along the optical axis.
    Returns (3,) float64 for scalar input, else (N, 3).
    """
    u, v, z = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (u, v, depth)))
    out = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=-1)
    return out


def box_centers(boxes: np.ndarray) -> np.ndarray:
    """(N, 2) float64 (u, v) centres of (N, 4) (x1, y1, x2, y2) pixel boxes."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.stack([(b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2], axis=1)


def object_centers_camera(boxes: np.ndarray, depths: np.ndarray, rig: StereoRig) -> np.ndarray:
    """(N, 3) float64 object centres in the left optical frame: each box centre back-projected
    at its depth. ``boxes``: (N, 4) left-image pixels; ``depths``: (N,) metres."""
    uv = box_centers(boxes)
    z = np.asarray(depths, dtype=np.float64).reshape(-1)
    return backproject(uv[:, 0], uv[:, 1], z, rig.fx, rig.fy, rig.cx, rig.cy).reshape(-1, 3)


def pinhole_size(
    depths: np.ndarray, widths_px: np.ndarray, heights_px: np.ndarray, rig: StereoRig
) -> tuple[np.ndarray, np.ndarray]:
    """Metric (width, height) of boxes seen at ``depths``: ``w_px * Z / fx``, ``h_px * Z / fy``.
    All (N,); returns two (N,) float64 arrays in metres."""
    z = np.asarray(depths, dtype=np.float64)
    return (
        np.asarray(widths_px, dtype=np.float64) * z / rig.fx,
        np.asarray(heights_px, dtype=np.float64) * z / rig.fy,
    )


def floor_contact(centers: np.ndarray, floor_z: float = 0.0) -> np.ndarray:
    """Floor-contact points under object centres given in a z-up frame: ``(x, y, floor_z)``.
    ``centers``: (3,) or (N, 3) metres; returns the same shape, float64."""
    out = np.array(centers, dtype=np.float64)
    out[..., 2] = floor_z
    return out


def floor_depth_factor(
    boxes: np.ndarray,
    depths: np.ndarray,
    widths_m: np.ndarray,
    rig: StereoRig,
    fixed_from_camera: np.ndarray,
    floor_z: float = 0.0,
) -> np.ndarray:
    """How far behind the floor each object would stand: (N,) float64.

    The ray through the middle of a box's bottom edge (left-image pixels, ``boxes`` (N, 4))
    meets the floor (``z = floor_z`` of the fixed frame; ``fixed_from_camera``: (4, 4)
    ``T_fixed_camera``) at depth ``Z_floor`` along the optical axis. An object standing on the
    floor has its front at or before that point (before it when the image's bottom border cuts
    the box); the front of an estimate at centre depth ``Z`` and width ``w`` is at ``Z - w/2``.
    Returns ``(Z - w/2) / Z_floor``: about 1 for a floor-standing object whose box ends at its
    foot, below 1 for one cut by the bottom border or standing on something, and above 1 by
    the factor its depth exceeds what its box's row allows (2: the box's bottom edge would lie
    a camera height below the floor, for a level camera). NaN where the ray does not descend
    (a bottom edge at or above the horizon constrains nothing).
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    z = np.asarray(depths, dtype=np.float64).reshape(-1)
    w = np.asarray(widths_m, dtype=np.float64).reshape(-1)
    t = np.asarray(fixed_from_camera, dtype=np.float64)
    # Ray directions at unit optical depth, in the fixed frame.
    rays = np.stack(
        [((b[:, 0] + b[:, 2]) / 2 - rig.cx) / rig.fx, (b[:, 3] - rig.cy) / rig.fy, np.ones(len(b))],
        axis=1,
    )
    dz = rays @ t[2, :3]  # height change per metre of optical depth
    height = t[2, 3] - floor_z  # of the camera above the floor
    descends = (dz < 0) & (height > 0)
    z_floor = height / -np.where(descends, dz, -1.0)  # where the ray reaches the floor
    return np.where(descends, (z - w / 2) / z_floor, np.nan)


def estimate_objects(
    detections: Sequence[Detection],
    right_boxes: Sequence[tuple[float, float, float, float] | None],
    disparities: np.ndarray,
    depths: np.ndarray,
    widths_m: np.ndarray,
    heights_m: np.ndarray,
    rig: StereoRig,
    *,
    fixed_from_camera: np.ndarray | None = None,
    methods: str | Sequence[str] = "xgboost",
) -> list[ObjectEstimate]:
    """Assemble :class:`~stereoviz.types.ObjectEstimate` values, one per left detection given.

    ``detections``: the left-image detections (N); ``right_boxes``: their right partners or
    None (left-only estimates); ``disparities``, ``depths`` (metres, object centre along the
    optical axis), ``widths_m``, ``heights_m``: (N,). ``fixed_from_camera``: (4, 4)
    ``T_odom_camera`` (from :class:`~stereoviz.pipeline.transforms.TfBuffer`), or None when TF
    is unavailable (``position_odom`` then stays None). ``methods``: one name for all, or (N,).
    Rows whose depth or size is not finite and positive are skipped; the caller reports them.
    """
    n = len(detections)
    arrays = [
        np.asarray(a, dtype=np.float64).reshape(-1)
        for a in (disparities, depths, widths_m, heights_m)
    ]
    if len(right_boxes) != n or any(len(a) != n for a in arrays):
        raise ValueError(
            f"estimate_objects: expected {n} values per input, got right_boxes "
            f"{len(right_boxes)}, arrays {[len(a) for a in arrays]}"
        )
    disp, z, wid, hei = arrays
    names = [methods] * n if isinstance(methods, str) else list(methods)
    if len(names) != n:
        raise ValueError(f"estimate_objects: expected {n} method names, got {len(names)}")
    if n == 0:
        return []
    boxes = np.asarray([d.box for d in detections], dtype=np.float64)
    cam = object_centers_camera(boxes, z, rig)
    fixed = None if fixed_from_camera is None else transform_points(fixed_from_camera, cam)
    ok = np.isfinite(z) & (z > 0) & np.isfinite(wid) & (wid > 0) & np.isfinite(hei) & (hei > 0)
    out = []
    for i in np.flatnonzero(ok).tolist():
        det = detections[i]
        rbox = right_boxes[i]
        out.append(
            ObjectEstimate(
                class_name=det.class_name,
                score=float(det.score),
                disparity_px=float(disp[i]),
                depth_m=float(z[i]),
                width_m=float(wid[i]),
                height_m=float(hei[i]),
                left_box=tuple(float(v) for v in det.box),  # type: ignore[arg-type]
                right_box=None if rbox is None else tuple(float(v) for v in rbox),  # type: ignore[arg-type]
                position_camera=cam[i].copy(),
                position_odom=None if fixed is None else fixed[i].copy(),
                method=names[i],
            )
        )
    return out
