"""The simulated 2-D LiDAR: one horizontal fan of rays against the LiDAR-visible solids.

Glass and volumes are not in the LiDAR scene, so beams pass through them, as real time-of-flight
scanners mostly do for clear glass, smoke and steam at these ranges. Ranges get Gaussian noise;
beams with no return within ``range_max`` report ``+inf`` (REP 117), returns closer than
``range_min`` report ``-inf``. Intensities are reflectivity × |cos incidence| × 255.
"""

from __future__ import annotations

import numpy as np

from stereoviz.sim.rig import LidarConfig
from stereoviz.sim.scene import SimScene
from stereoviz.types import LaserScan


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
