"""The simulated LiDARs: a 2-D scanner (one horizontal fan of rays) and a 3-D multi-beam one,
cast against the LiDAR-visible solids.

Glass and volumes are not in the LiDAR scene, so beams pass through them, as real time-of-flight
scanners mostly do for clear glass, smoke and steam at these ranges. Ranges get Gaussian noise.
Intensities are reflectivity × |cos incidence| × 255, in whole numbers.

2-D (:func:`simulate_scan`, ``LaserScan``): beams with no return within ``range_max`` report
``+inf`` (REP 117), returns closer than ``range_min`` report ``-inf``.

3-D (:func:`simulate_cloud`, ``PointCloud2`` fields x, y, z, intensity float32, as a Velodyne
driver publishes): ``beams`` × ``columns`` rays per revolution in firing order (column by
column, every beam of a column together, lowest beam first); misses and returns outside the
range limits are dropped, so the cloud is unorganised (``height = 1``). Every point is taken at
the stamp (no motion skew to undo). The low beams see what a 2-D scan's plane passes over.
"""

from __future__ import annotations

import numpy as np

from stereoviz.sim.rig import Lidar3DConfig, LidarConfig
from stereoviz.sim.scene import SimScene
from stereoviz.types import LaserScan, PointCloud


def scan_rays(laser_pose: np.ndarray, lidar: LidarConfig) -> np.ndarray:
    """(n_rays, 6) float32 world rays (unit directions) of a laser at ``laser_pose`` (4, 4)."""
    a = lidar.angles()
    local = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    rays = np.empty((a.size, 6), dtype=np.float32)
    rays[:, :3] = laser_pose[:3, 3]
    rays[:, 3:] = local @ laser_pose[:3, :3].T
    return rays


def simulate_scan(
    scene: SimScene,
    laser_pose: np.ndarray,
    lidar: LidarConfig,
    stamp_ns: int,
    rng: np.random.Generator | None,
    frame_id: str = "laser",
) -> LaserScan:
    """One ``LaserScan`` from ``laser_pose`` ((4, 4) laser → world). ``rng`` None: no noise."""
    rays = scan_rays(laser_pose, lidar)
    t, part, nrm = scene.lidar.cast(rays)
    hit = part >= 0
    ranges = t.astype(np.float64)
    if rng is not None:
        ranges = ranges + rng.normal(0.0, lidar.noise_sigma_m, ranges.shape)
    cos_i = np.abs(np.einsum("ij,ij->i", nrm, rays[:, 3:]))
    refl = np.where(hit, scene.table.reflectivity[np.maximum(part, 0)], 0.0)
    # whole numbers, as most 2-D LiDAR drivers report (and it keeps recordings compressible)
    intensity = np.round(refl * cos_i * 255.0).astype(np.float32)
    out = np.where(hit, ranges, np.inf)
    out = np.where(hit & (ranges > lidar.range_max), np.inf, out)
    out = np.where(hit & (ranges < lidar.range_min), -np.inf, out)
    intensity[~np.isfinite(out)] = 0.0
    return LaserScan(
        stamp_ns=int(stamp_ns),
        frame_id=frame_id,
        angle_min=float(lidar.angle_min),
        angle_max=float(lidar.angle_max),
        angle_increment=float(lidar.angle_increment),
        # every beam of the simulated scan is taken at the stamp (no motion skew to undo)
        time_increment=0.0,
        scan_time=float(1.0 / lidar.rate_hz),
        range_min=float(lidar.range_min),
        range_max=float(lidar.range_max),
        ranges=out.astype(np.float32),
        intensities=intensity,
    )


def cloud_directions(lidar: Lidar3DConfig) -> np.ndarray:
    """(columns × beams, 3) float64 unit ray directions in the sensor frame, in firing order:
    ray ``c * beams + b`` is beam ``b`` (lowest first) of column ``c``."""
    el = lidar.elevations()
    az = lidar.azimuths()
    ce, se = np.cos(el)[None, :], np.sin(el)[None, :]
    d = np.stack(
        [
            np.cos(az)[:, None] * ce,
            np.sin(az)[:, None] * ce,
            np.broadcast_to(se, (az.size, el.size)),
        ],
        axis=-1,
    )
    return d.reshape(-1, 3)


def simulate_cloud(
    scene: SimScene,
    sensor_pose: np.ndarray,
    lidar: Lidar3DConfig,
    stamp_ns: int,
    rng: np.random.Generator | None,
) -> PointCloud:
    """One revolution of a 3-D LiDAR at ``sensor_pose`` ((4, 4) sensor → world) as a
    ``PointCloud`` in ``lidar.frame``: ``xyz`` (N, 3) float32 metres, ``intensity`` (N,)
    float32 0…255. ``rng`` None: no range noise."""
    local = cloud_directions(lidar)
    rays = np.empty((local.shape[0], 6), dtype=np.float32)
    rays[:, :3] = sensor_pose[:3, 3]
    rays[:, 3:] = local @ sensor_pose[:3, :3].T
    t, part, nrm = scene.lidar.cast(rays)
    ranges = t.astype(np.float64)
    if rng is not None:
        ranges = ranges + rng.normal(0.0, lidar.noise_sigma_m, ranges.shape)
    keep = (part >= 0) & (ranges >= lidar.range_min) & (ranges <= lidar.range_max)
    k = np.flatnonzero(keep)
    xyz = local[k] * ranges[k, None]
    q = lidar.quantum_m
    if q > 0:
        xyz = np.round(xyz / q) * q
    cos_i = np.abs(np.einsum("ij,ij->i", nrm[k], rays[k, 3:]))
    refl = scene.table.reflectivity[part[k]]
    intensity = np.round(refl * cos_i * 255.0).astype(np.float32)
    return PointCloud(
        stamp_ns=int(stamp_ns),
        frame_id=lidar.frame,
        xyz=xyz.astype(np.float32),
        intensity=intensity,
    )
