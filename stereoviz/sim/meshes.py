"""Triangle-mesh primitives in a part's local frame, and the pose that places them.

Local frames are z up with the origin on the floor-contact point of the part's object, x forward
of the object's yaw. Every mesh is closed (watertight), which the occlusion-only renders and the
LiDAR need to see thin parts from both sides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Mesh:
    """``vertices``: (N, 3) float32 metres; ``triangles``: (M, 3) uint32 vertex indices."""

    vertices: np.ndarray
    triangles: np.ndarray

    def transformed(self, origin: np.ndarray, yaw: float) -> Mesh:
        """This mesh rotated by ``yaw`` about z and moved to ``origin`` (3,) metres."""
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        v = self.vertices.astype(np.float64) @ rot.T + np.asarray(origin, dtype=np.float64)
        return Mesh(v.astype(np.float32), self.triangles)

    @property
    def z_range(self) -> tuple[float, float]:
        return float(self.vertices[:, 2].min()), float(self.vertices[:, 2].max())


def box(size, center=(0.0, 0.0, 0.0)) -> Mesh:
    """Axis-aligned box of full extent ``size`` (sx, sy, sz) centred at ``center`` (local)."""
    sx, sy, sz = (float(a) / 2.0 for a in size)
    cx, cy, cz = (float(a) for a in center)
    v = np.array(
        [[cx + x, cy + y, cz + z] for z in (-sz, sz) for y in (-sy, sy) for x in (-sx, sx)],
        dtype=np.float32,
    )
    # vertex k = x_bit + 2 * y_bit + 4 * z_bit; faces wound counter-clockwise seen from outside
    t = np.array(
        [
            [0, 2, 1], [1, 2, 3],  # bottom (-z)
            [4, 5, 6], [5, 7, 6],  # top (+z)
            [0, 1, 4], [1, 5, 4],  # -y
            [2, 6, 3], [3, 6, 7],  # +y
            [0, 4, 2], [2, 4, 6],  # -x
            [1, 3, 5], [3, 7, 5],  # +x
        ],
        dtype=np.uint32,
    )  # fmt: skip
    return Mesh(v, t)


def frustum(
    r0: float, r1: float, z0: float, z1: float, segments: int = 32, center=(0.0, 0.0)
) -> Mesh:
    """Closed cone frustum around a vertical axis at ``center`` (x, y): radius ``r0`` at ``z0``,
    ``r1`` at ``z1``. ``r0 == r1`` gives a cylinder; a zero radius gives a cone."""
    if segments < 3:
        raise ValueError(f"frustum segments: expected >= 3; found {segments}")
    a = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ca, sa = np.cos(a), np.sin(a)
    cx, cy = center
    ring0 = np.stack([cx + r0 * ca, cy + r0 * sa, np.full(segments, z0)], axis=1)
    ring1 = np.stack([cx + r1 * ca, cy + r1 * sa, np.full(segments, z1)], axis=1)
    caps = np.array([[cx, cy, z0], [cx, cy, z1]])
    v = np.concatenate([ring0, ring1, caps]).astype(np.float32)
    i = np.arange(segments)
    j = (i + 1) % segments
    n = segments
    side = np.concatenate([np.stack([i, j, n + i], axis=1), np.stack([j, n + j, n + i], axis=1)])
    bottom = np.stack([np.full(n, 2 * n), j, i], axis=1)
    top = np.stack([np.full(n, 2 * n + 1), n + i, n + j], axis=1)
    t = np.concatenate([side, bottom, top]).astype(np.uint32)
    return Mesh(v, t)


def cylinder(radius: float, z0: float, z1: float, segments: int = 32, center=(0.0, 0.0)) -> Mesh:
    return frustum(radius, radius, z0, z1, segments, center)


def merge(meshes: list[Mesh]) -> Mesh:
    """One mesh holding all of ``meshes`` (indices re-based)."""
    verts, tris, base = [], [], 0
    for m in meshes:
        verts.append(m.vertices)
        tris.append(m.triangles.astype(np.int64) + base)
        base += len(m.vertices)
    return Mesh(np.concatenate(verts).astype(np.float32), np.concatenate(tris).astype(np.uint32))


def wall(start, end, height: float, thickness: float) -> tuple[Mesh, np.ndarray, float]:
    """A wall slab from ``start`` to ``end`` (x, y) metres, standing on z = 0.

    Returns the mesh in its local frame (x along the wall, y across, origin at the wall's centre
    on the floor), the origin (3,) and the yaw that place it.
    """
    p0 = np.asarray(start, dtype=np.float64)
    p1 = np.asarray(end, dtype=np.float64)
    d = p1 - p0
    length = float(np.hypot(*d))
    yaw = float(np.arctan2(d[1], d[0]))
    mid = (p0 + p1) / 2.0
    # walls overlap by a thickness at corners so no gap shows between slabs
    mesh = box((length + thickness, thickness, height), (0.0, 0.0, height / 2.0))
    return mesh, np.array([mid[0], mid[1], 0.0]), yaw
