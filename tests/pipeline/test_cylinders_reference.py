"""Surface sampling written straight into one float32 buffer, against the per-cylinder code it
replaced (copied below as the reference): the same points, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereoviz.pipeline.cylinders import _linspace, sample_cylinder_surface, sample_cylinders
from stereoviz.types import Cylinder

# --------------------------------------------------------------------------------------------
# The reference: stereoviz/pipeline/cylinders.py before issue #6
# --------------------------------------------------------------------------------------------


def _divisions(length: float, spacing: float) -> int:
    return max(int(math.ceil(length / spacing - 1e-9)), 1)


def _layout(radius, height, spacing):
    n_around = max(_divisions(2 * math.pi * radius, spacing), 3)
    n_rings = _divisions(height, spacing) + 1
    n_cap = _divisions(radius, spacing)
    r_k = np.arange(n_cap) * (radius / n_cap)
    per_ring = np.maximum(np.ceil(2 * np.pi * r_k / spacing - 1e-9).astype(np.int64), 1)
    return n_around, n_rings, per_ring


def ref_surface(cylinder: Cylinder, spacing: float) -> np.ndarray:
    r, h = float(cylinder.radius), float(cylinder.height)
    cx, cy, cz = (float(v) for v in np.asarray(cylinder.center).reshape(3))
    n_around, n_rings, per_ring = _layout(r, h, spacing)
    theta = np.arange(n_around) * (2 * np.pi / n_around)
    z = np.linspace(0.0, h, n_rings)
    side = np.empty((n_rings, n_around, 3))
    side[:, :, 0] = cx + r * np.cos(theta)[None, :]
    side[:, :, 1] = cy + r * np.sin(theta)[None, :]
    side[:, :, 2] = cz + z[:, None]
    total = int(per_ring.sum())
    ring = np.repeat(np.arange(len(per_ring)), per_ring)
    starts = np.cumsum(per_ring) - per_ring
    within = np.arange(total) - starts[ring]
    rho = ring * (r / len(per_ring))
    phi = within * (2 * np.pi / per_ring[ring])
    cap = np.empty((total, 3))
    cap[:, 0] = cx + rho * np.cos(phi)
    cap[:, 1] = cy + rho * np.sin(phi)
    cap[:, 2] = cz + h
    return np.concatenate([side.reshape(-1, 3), cap]).astype(np.float32)


def _random_cylinders(rng: np.random.Generator, n: int) -> list[Cylinder]:
    return [
        Cylinder(
            center=rng.uniform(-50, 50, 3) * [1, 1, rng.random() < 0.3],
            radius=float(10 ** rng.uniform(-3, 0.3)),
            height=float(10 ** rng.uniform(-3, 0.5)),
        )
        for _ in range(n)
    ]


def test_surfaces_equal_the_reference():
    rng = np.random.default_rng(0)
    for c in _random_cylinders(rng, 150):
        spacing = float(rng.choice([0.005, 0.02, 0.05, 0.1, 0.3]))
        got, want = sample_cylinder_surface(c, spacing), ref_surface(c, spacing)
        assert got.dtype == np.float32 and got.shape == want.shape
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("seed", range(3))
def test_sample_cylinders_equals_the_concatenated_reference(seed):
    rng = np.random.default_rng(seed + 10)
    cylinders = _random_cylinders(rng, int(rng.integers(1, 9)))
    points, index = sample_cylinders(cylinders, 0.02)
    want = [ref_surface(c, 0.02) for c in cylinders]
    np.testing.assert_array_equal(points, np.concatenate(want))
    np.testing.assert_array_equal(index, np.repeat(np.arange(len(want)), [len(w) for w in want]))
    assert index.dtype == np.int32


def test_linspace_is_numpys():
    for stop, num in ((1.8, 91), (0.3, 4), (1e-3, 2), (7.77, 389), (5e-324, 3), (1e-320, 50)):
        np.testing.assert_array_equal(_linspace(stop, num), np.linspace(0.0, stop, num))


def test_a_bad_cylinder_in_a_list_is_reported():
    good = Cylinder(center=np.zeros(3), radius=0.2, height=0.5)
    bad = Cylinder(center=np.zeros(3), radius=0.2, height=0.0, label="flat")
    with pytest.raises(ValueError, match=r"cylinder 'flat': expected radius and height > 0"):
        sample_cylinders([good, bad])
    with pytest.raises(ValueError, match=r"spacing: expected > 0 metres, got -1"):
        sample_cylinders([good], -1)
