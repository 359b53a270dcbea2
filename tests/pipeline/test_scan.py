"""LaserScan → points with ROS's rules, and PointCloud2 buffers of any layout → arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereoviz.pipeline.scan import (
    INF_RAY_EPSILON,
    PointField,
    pointcloud2_to_arrays,
    scan_angles,
    scan_rays,
    scan_to_points,
)
from stereoviz.types import LaserScan

INF = float("inf")
NAN = float("nan")


def make_scan(ranges, *, angle_min=0.0, inc=math.pi / 2, rmin=0.1, rmax=10.0) -> LaserScan:
    r = np.asarray(ranges, dtype=np.float32)
    return LaserScan(
        stamp_ns=0,
        frame_id="laser",
        angle_min=angle_min,
        angle_max=angle_min + inc * (len(r) - 1),
        angle_increment=inc,
        time_increment=0.0,
        scan_time=0.1,
        range_min=rmin,
        range_max=rmax,
        ranges=r,
        intensities=np.zeros(0, np.float32),
    )


# ray i at i * 90°: 0 → +x, 1 → +y, 2 → -x, 3 → -y, 4 → +x …
MIXED = [1.0, 2.0, NAN, INF, -INF, 0.05, 10.0, 5.0]


def test_points_follow_projectlaser_keep_rule():
    pts = scan_to_points(make_scan(MIXED))
    # kept: 1 m at 0°, 2 m at 90°, 5 m at 630° (= -90°); NaN, ±inf, < range_min and
    # == range_max (laser_geometry keeps range_min <= r < range_max) are dropped
    assert pts.dtype == np.float32 and pts.shape == (3, 3)
    np.testing.assert_allclose(pts, [[1, 0, 0], [0, 2, 0], [0, -5, 0]], atol=1e-5)


def test_inf_is_valid_turns_plus_inf_into_a_ray_just_short_of_range_max():
    pts = scan_to_points(make_scan(MIXED), inf_is_valid=True)
    assert pts.shape == (4, 3)
    # +inf at ray 3 (270°) now ends at range_max - 1e-4, as nav2's laserScanValidInfCallback
    np.testing.assert_allclose(pts[2], [0.0, -(10.0 - INF_RAY_EPSILON), 0.0], atol=1e-5)
    # -inf (REP 117: too close) stays dropped
    assert not np.any(np.isclose(np.linalg.norm(pts, axis=1), 0.0))


def test_rays_mark_hits_and_clearing_rays():
    rays = scan_rays(make_scan(MIXED))
    assert rays.ray_index.tolist() == [0, 1, 3, 7]
    assert rays.hit.tolist() == [True, True, False, True]
    assert rays.endpoints.dtype == np.float32
    np.testing.assert_allclose(rays.endpoints[2], [0, -(10 - INF_RAY_EPSILON), 0], atol=1e-5)
    no_inf = scan_rays(make_scan(MIXED), inf_is_valid=False)
    assert no_inf.ray_index.tolist() == [0, 1, 7] and no_inf.hit.all()


def test_angles_come_from_angle_min_and_increment_not_angle_max():
    # rosbag2's test scan: 5 ranges although angle_max says 629 rays
    scan = make_scan([1, 2, 3, 4, 5], angle_min=-math.pi, inc=0.01)
    scan = LaserScan(**{**scan.__dict__, "angle_max": math.pi})
    np.testing.assert_allclose(scan_angles(scan), -math.pi + 0.01 * np.arange(5))
    pts = scan_to_points(scan)
    np.testing.assert_allclose(
        pts[4, :2], [5 * math.cos(-math.pi + 0.04), 5 * math.sin(-math.pi + 0.04)], rtol=1e-6
    )


def test_empty_scan_gives_no_points():
    assert scan_to_points(make_scan([])).shape == (0, 3)
    assert scan_rays(make_scan([])).endpoints.shape == (0, 3)


# --------------------------------------------------------------------------------------------
# PointCloud2
# --------------------------------------------------------------------------------------------


def cloud_bytes(dtype: np.dtype, rows: list[list[tuple]], row_step: int) -> bytes:
    """Rows of structured points, each row padded to row_step bytes with 0xEE."""
    out = bytearray()
    for row in rows:
        arr = np.array(row, dtype=dtype)
        b = arr.tobytes()
        out += b + b"\xee" * (row_step - len(b))
    return bytes(out)


def test_padded_layout_with_intensity_and_packed_rgb():
    # x, y, z float32, 4 bytes padding, intensity float64, rgb float32 (packed), 4 pad
    dt = np.dtype(
        {
            "names": ["x", "y", "z", "intensity", "rgb"],
            "formats": ["<f4", "<f4", "<f4", "<f8", "<u4"],
            "offsets": [0, 4, 8, 16, 24],
            "itemsize": 32,
        }
    )
    rgb1, rgb2 = 0x00FF8001, 0x00010203
    rows = [
        [(1, 2, 3, 0.5, rgb1), (4, 5, 6, 1.5, rgb2), (NAN, 0, 0, 2.5, 0)],
        [(7, 8, 9, 3.5, rgb2), (10, 11, 12, 4.5, rgb1), (13, 14, 15, 5.5, 0)],
    ]
    data = cloud_bytes(dt, rows, row_step=3 * 32 + 8)
    fields = [
        PointField("x", 0, 7),
        PointField("y", 4, 7),
        PointField("z", 8, 7),
        PointField("intensity", 16, 8),
        PointField("rgb", 24, 7),
    ]
    # rgb declared FLOAT32 (PCL): bits are the packed colour
    out = pointcloud2_to_arrays(fields, 32, 3 * 32 + 8, 3, 2, False, data)
    assert out.xyz.dtype == np.float32 and out.xyz.shape == (6, 3)
    np.testing.assert_array_equal(
        out.xyz[[0, 1, 3, 4, 5]], [[1, 2, 3], [4, 5, 6], [7, 8, 9], [10, 11, 12], [13, 14, 15]]
    )
    assert math.isnan(out.xyz[2, 0])  # invalid points are kept
    np.testing.assert_array_equal(out.intensity, [0.5, 1.5, 2.5, 3.5, 4.5, 5.5])
    assert out.intensity.dtype == np.float32
    np.testing.assert_array_equal(out.rgb[0], [255, 128, 1])
    np.testing.assert_array_equal(out.rgb[1], [1, 2, 3])
    assert out.rgb.dtype == np.uint8


def test_big_endian_float64_and_uint32_rgb():
    dt = np.dtype(
        {
            "names": ["z", "y", "x", "rgba"],
            "formats": [">f8", ">f8", ">f8", ">u4"],
            "offsets": [0, 8, 16, 24],
            "itemsize": 28,
        }
    )
    data = np.array([(3.0, 2.0, 1.0, 0xFF102030)], dtype=dt).tobytes()
    fields = [
        PointField("z", 0, 8),
        PointField("y", 8, 8),
        PointField("x", 16, 8),
        PointField("rgba", 24, 6),
    ]
    out = pointcloud2_to_arrays(fields, 28, 28, 1, 1, True, data)
    np.testing.assert_array_equal(out.xyz, [[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(out.rgb, [[0x10, 0x20, 0x30]])
    assert out.intensity is None


def test_integer_fields_are_cast():
    dt = np.dtype(
        {
            "names": ["x", "y", "z", "i"],
            "formats": ["<i2", "<i2", "<u1", "<u2"],
            "offsets": [0, 2, 4, 6],
            "itemsize": 8,
        }
    )
    data = np.array([(-3, 7, 200, 65535)], dtype=dt).tobytes()
    fields = [
        PointField("x", 0, 3),
        PointField("y", 2, 3),
        PointField("z", 4, 2),
        PointField("i", 6, 4),
    ]
    out = pointcloud2_to_arrays(fields, 8, 8, 1, 1, False, data)
    np.testing.assert_array_equal(out.xyz, [[-3.0, 7.0, 200.0]])
    np.testing.assert_array_equal(out.intensity, [65535.0])


def test_empty_cloud():
    out = pointcloud2_to_arrays(
        [PointField(n, 4 * i, 7) for i, n in enumerate("xyz")], 12, 0, 0, 1, False, b""
    )
    assert out.xyz.shape == (0, 3)


@pytest.mark.parametrize(
    "fields, point_step, width, data, match",
    [
        ([PointField("x", 0, 7), PointField("y", 4, 7)], 12, 1, bytes(12), "missing z"),
        (
            [PointField(n, 4 * i, 7) for i, n in enumerate("xyz")],
            12,
            2,
            bytes(20),
            r"data: expected at least 24 bytes.*got 20",
        ),
        (
            [PointField("x", 0, 9), PointField("y", 4, 7), PointField("z", 8, 7)],
            12,
            1,
            bytes(12),
            "unknown PointField datatype 9",
        ),
        (
            [PointField("x", 0, 7), PointField("y", 4, 7), PointField("z", 10, 7)],
            12,
            1,
            bytes(12),
            r"field 'z': offset 10 \+ 4 bytes does not fit point_step 12",
        ),
    ],
)
def test_layout_errors_name_the_field(fields, point_step, width, data, match):
    with pytest.raises(ValueError, match=match):
        pointcloud2_to_arrays(fields, point_step, width * point_step, width, 1, False, data)


def test_row_step_shorter_than_a_row_is_an_error():
    fields = [PointField(n, 4 * i, 7) for i, n in enumerate("xyz")]
    with pytest.raises(ValueError, match=r"row_step: expected >= width \* point_step = 24"):
        pointcloud2_to_arrays(fields, 12, 20, 2, 2, False, bytes(100))
