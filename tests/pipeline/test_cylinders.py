"""Cylinders from estimates and their sampled surfaces: exact counts, points on the surface."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereoviz.errors import RecordingError
from stereoviz.pipeline.cylinders import (
    cylinder_from_estimate,
    sample_cylinder_surface,
    sample_cylinders,
    surface_point_count,
)
from stereoviz.types import Cylinder, ObjectEstimate


def estimate(pos_odom=(3.0, -2.0, 0.9), width=0.6, height=1.8, name="person") -> ObjectEstimate:
    return ObjectEstimate(
        class_name=name,
        score=0.9,
        disparity_px=20.0,
        depth_m=5.0,
        width_m=width,
        height_m=height,
        left_box=(0, 0, 10, 10),
        right_box=None,
        position_camera=np.array([0.0, 0.0, 5.0]),
        position_odom=None if pos_odom is None else np.array(pos_odom),
    )


def test_cylinder_from_estimate_stands_on_the_floor():
    c = cylinder_from_estimate(estimate())
    np.testing.assert_array_equal(c.center, [3.0, -2.0, 0.0])
    assert (c.radius, c.height, c.frame_id, c.label) == (0.3, 1.8, "odom", "person")
    c = cylinder_from_estimate(estimate(width=0.01, height=0.02), floor_z=0.05, frame_id="map")
    assert (c.radius, c.height, c.center[2], c.frame_id) == (0.025, 0.05, 0.05, "map")


def test_cylinder_from_estimate_needs_a_fixed_frame_position():
    with pytest.raises(
        RecordingError, match=r"object 'person' at depth 5.00 m: expected a position in 'odom'"
    ):
        cylinder_from_estimate(estimate(pos_odom=None))
    with pytest.raises(ValueError, match="expected finite position and size"):
        cylinder_from_estimate(estimate(width=math.nan))


def test_point_count_is_exact():
    c = Cylinder(center=np.array([1.0, 2.0, 0.0]), radius=0.5, height=1.0)
    # Side: ceil(2 pi 0.5 / 0.1) = 32 around x (10 + 1) rings = 352.
    # Cap rings at r = 0, .1, .2, .3, .4: 1 + 7 + 13 + 19 + 26 = 66.
    pts = sample_cylinder_surface(c, spacing=0.1)
    assert pts.shape == (418, 3) and pts.dtype == np.float32
    assert surface_point_count(c, 0.1) == 418


def test_every_point_lies_on_the_side_or_the_top():
    c = Cylinder(center=np.array([3.0, -2.0, 0.0]), radius=0.3, height=1.8)
    pts = sample_cylinder_surface(c).astype(np.float64)  # default 2 cm
    rho = np.hypot(pts[:, 0] - 3.0, pts[:, 1] + 2.0)
    on_side = (np.abs(rho - 0.3) < 1e-6) & (pts[:, 2] >= -1e-6) & (pts[:, 2] <= 1.8 + 1e-6)
    on_top = (np.abs(pts[:, 2] - 1.8) < 1e-6) & (rho <= 0.3 + 1e-6)
    assert np.all(on_side | on_top)
    assert pts[:, 2].min() == pytest.approx(0.0, abs=1e-6)
    assert on_top.sum() > 600  # the cap is filled, not just a rim: ~ pi r^2 / s^2 = 707


def test_spacing_is_never_coarser_than_asked():
    c = Cylinder(center=np.zeros(3), radius=0.25, height=0.7)
    pts = sample_cylinder_surface(c, spacing=0.05).astype(np.float64)
    side = pts[np.abs(np.hypot(pts[:, 0], pts[:, 1]) - 0.25) < 1e-6]
    ring0 = side[np.abs(side[:, 2]) < 1e-6]
    chord = 2 * 0.25 * math.sin(math.pi / len(ring0))
    assert chord <= 0.05
    heights = np.unique(np.round(side[:, 2], 6))
    assert np.diff(heights).max() <= 0.05 + 1e-6
    assert len(heights) == 15  # ceil(0.7 / 0.05) + 1, not 16 from float noise


def test_tiny_cylinder_and_bad_arguments():
    c = Cylinder(center=np.zeros(3), radius=0.001, height=0.001)
    assert len(sample_cylinder_surface(c, 0.02)) == 3 * 2 + 1  # a triangle, two rings, a centre
    with pytest.raises(ValueError, match="spacing: expected > 0 metres"):
        sample_cylinder_surface(c, 0.0)
    with pytest.raises(ValueError, match="expected radius and height > 0"):
        sample_cylinder_surface(Cylinder(center=np.zeros(3), radius=0.0, height=1.0))


def test_sample_cylinders_concatenates_with_an_index():
    a = Cylinder(center=np.zeros(3), radius=0.5, height=1.0)
    b = Cylinder(center=np.array([5.0, 0, 0]), radius=0.5, height=1.0)
    pts, idx = sample_cylinders([a, b], spacing=0.1)
    assert pts.shape == (836, 3) and idx.dtype == np.int32
    np.testing.assert_array_equal(np.bincount(idx), [418, 418])
    assert pts[idx == 1, 0].min() >= 4.5 - 1e-6
    pts, idx = sample_cylinders([])
    assert pts.shape == (0, 3) and idx.shape == (0,)
