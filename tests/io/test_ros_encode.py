"""Dataclass → ROS message dict encoders: exact values, every field, error paths."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from stereoviz.errors import RecordingError
from stereoviz.io import ros_encode as enc
from stereoviz.io.cdr_encode import encode_message
from stereoviz.types import (
    BoxAnnotation,
    CameraInfo,
    Cylinder,
    Detection,
    GroundTruthObject,
    ImageFrame,
    LaserScan,
    Odometry,
    PointCloud,
    Transform,
)

T = 1_700_000_000_250_000_001


def test_stamp_round_trip_and_negative_stamps():
    assert enc.stamp_to_time(T) == {"sec": 1_700_000_000, "nanosec": 250_000_001}
    assert enc.stamp_to_time(-1) == {"sec": -1, "nanosec": 999_999_999}
    assert enc.time_to_ns(-1, 999_999_999) == -1
    for ns in (0, 1, 999_999_999, 1_000_000_000, T, -2_500_000_000):
        t = enc.stamp_to_time(ns)
        assert 0 <= t["nanosec"] < 1_000_000_000
        assert enc.time_to_ns(t["sec"], t["nanosec"]) == ns


def test_header():
    assert enc.header(1_500_000_000, "base_link") == {
        "stamp": {"sec": 1, "nanosec": 500_000_000},
        "frame_id": "base_link",
    }


# --------------------------------------------------------------------------------------------
# Images
# --------------------------------------------------------------------------------------------

RGB = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)


def _frame(data: np.ndarray, encoding: str = "rgb8") -> ImageFrame:
    return ImageFrame(T, "camera_left_optical", encoding, data)


def test_image_rgb8_keeps_bytes_and_header():
    msg = enc.encode_image(_frame(RGB))
    assert msg["header"] == enc.header(T, "camera_left_optical")
    assert (msg["height"], msg["width"], msg["encoding"], msg["step"], msg["is_bigendian"]) == (
        2,
        3,
        "rgb8",
        9,
        0,
    )
    assert msg["data"] == RGB.tobytes()


def test_image_bgr8_and_alpha_encodings():
    bgr = enc.encode_image(_frame(RGB), "bgr8")
    assert bgr["data"][:3] == bytes([2, 1, 0])
    assert bgr["step"] == 9
    rgba = enc.encode_image(_frame(RGB), "rgba8")
    assert rgba["step"] == 12
    assert rgba["data"][:8] == bytes([0, 1, 2, 255, 3, 4, 5, 255])
    bgra = enc.encode_image(_frame(RGB), "bgra8")
    assert bgra["data"][:4] == bytes([2, 1, 0, 255])


def test_image_colour_to_mono8_matches_opencv():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (17, 23, 3), dtype=np.uint8)
    msg = enc.encode_image(_frame(rgb), "mono8")
    assert msg["step"] == 23
    assert msg["data"] == cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).tobytes()


def test_grey_and_depth_images():
    grey = np.array([[0, 7], [200, 255]], np.uint8)
    assert enc.encode_image(_frame(grey, "mono8"))["encoding"] == "mono8"
    assert enc.encode_image(_frame(grey, "8UC1"))["encoding"] == "8UC1"
    assert enc.encode_image(_frame(grey, "8UC1"), "mono8")["data"] == grey.tobytes()
    assert enc.encode_image(_frame(grey, "mono8"), "rgb8")["data"][:6] == bytes([0, 0, 0, 7, 7, 7])
    depth = np.array([[1, 65535]], np.uint16)
    msg = enc.encode_image(_frame(depth, "16UC1"))
    assert (msg["encoding"], msg["step"], msg["data"]) == ("16UC1", 4, b"\x01\x00\xff\xff")
    assert enc.encode_image(_frame(depth, "mono16"))["encoding"] == "mono16"
    metres = np.array([[1.5, np.nan]], np.float32)
    msg = enc.encode_image(_frame(metres, "32FC1"))
    assert (msg["encoding"], msg["step"]) == ("32FC1", 8)
    assert np.frombuffer(msg["data"], "<f4")[0] == 1.5


@pytest.mark.parametrize(
    ("data", "encoding", "match"),
    [
        (RGB, "yuv422", r"unsupported encoding 'yuv422'; expected one of rgb8, bgr8"),
        (RGB, "16UC1", r"cannot encode uint8 data of shape \(2, 3, 3\) as '16UC1'"),
        (
            np.zeros((2, 2), np.uint16),
            "mono8",
            r"cannot encode uint16 data of shape \(2, 2\) as 'mono8'",
        ),
        (
            np.zeros((2, 2, 4), np.uint8),
            None,
            r"expected \(H, W, 3\) uint8 RGB, .* found uint8 of shape \(2, 2, 4\)",
        ),
    ],
)
def test_image_errors(data, encoding, match):
    with pytest.raises(RecordingError, match=r"image in frame 'camera_left_optical': " + match):
        enc.encode_image(_frame(data), encoding)


def test_compressed_image_with_real_jpeg_and_png():
    bgr = np.zeros((8, 8, 3), np.uint8)
    jpeg = cv2.imencode(".jpg", bgr)[1].tobytes()
    png = cv2.imencode(".png", bgr)[1].tobytes()
    msg = enc.encode_compressed_image(T, "cam", jpeg)
    assert msg == {"header": enc.header(T, "cam"), "format": "jpeg", "data": jpeg}
    assert enc.encode_compressed_image(T, "cam", png, "png")["format"] == "png"
    with pytest.raises(
        RecordingError,
        match=r"frame 'cam': data does not start with the png signature \(found ffd8ff",
    ):
        enc.encode_compressed_image(T, "cam", jpeg, "png")
    with pytest.raises(RecordingError, match=r"format must be 'jpeg' or 'png', found 'tiff'"):
        enc.encode_compressed_image(T, "cam", jpeg, "tiff")
    with pytest.raises(RecordingError, match=r"found no bytes"):
        enc.encode_compressed_image(T, "cam", b"", "jpeg")


# --------------------------------------------------------------------------------------------
# Calibration, scans, clouds, TF, odometry
# --------------------------------------------------------------------------------------------


def test_camera_info_is_row_major():
    fx, b = 400.0, 0.12
    K = np.array([[fx, 0, 320], [0, fx, 240], [0, 0, 1.0]])
    P = np.array([[fx, 0, 320, -fx * b], [0, fx, 240, 0], [0, 0, 1, 0]])
    info = CameraInfo(
        T, "camera_right_optical", 640, 480, "plumb_bob", np.zeros(5), K, np.eye(3), P, 2, 2
    )
    msg = enc.encode_camera_info(info)
    assert (msg["height"], msg["width"], msg["distortion_model"]) == (480, 640, "plumb_bob")
    assert msg["k"].tolist() == [fx, 0, 320, 0, fx, 240, 0, 0, 1]
    assert msg["p"][3] == pytest.approx(-48.0)
    assert msg["r"].tolist() == np.eye(3).ravel().tolist()
    assert msg["d"].tolist() == [0.0] * 5
    assert (msg["binning_x"], msg["binning_y"]) == (2, 2)
    assert msg["roi"] == {
        "x_offset": 0,
        "y_offset": 0,
        "height": 0,
        "width": 0,
        "do_rectify": False,
    }
    bad = CameraInfo(T, "cam", 1, 1, "plumb_bob", np.zeros(5), np.eye(2), np.eye(3), P)
    with pytest.raises(
        RecordingError, match=r"camera info of frame 'cam', K: expected 9 values, found 4"
    ):
        enc.encode_camera_info(bad)


def test_laser_scan():
    scan = LaserScan(
        T,
        "laser",
        -math.pi,
        math.pi,
        0.5,
        1e-4,
        0.1,
        0.12,
        12.0,
        np.array([1.0, np.inf]),
        np.array([]),
    )
    msg = enc.encode_laser_scan(scan)
    assert msg["ranges"].dtype == np.float32
    assert msg["ranges"].tolist() == [1.0, math.inf]
    assert msg["intensities"].size == 0
    assert (msg["angle_min"], msg["angle_increment"], msg["range_max"]) == (-math.pi, 0.5, 12.0)
    assert msg["header"]["frame_id"] == "laser"


def test_point_cloud_layout_and_packed_rgb():
    xyz = np.array([[1.0, 2.0, 3.0], [np.nan, 0.0, 0.0]], np.float32)
    cloud = PointCloud(
        T, "base_link", xyz, np.array([0.5, 1.0]), np.array([[255, 128, 1], [0, 0, 0]], np.uint8)
    )
    msg = enc.encode_point_cloud(cloud)
    assert msg["fields"] == [
        {"name": "x", "offset": 0, "datatype": 7, "count": 1},
        {"name": "y", "offset": 4, "datatype": 7, "count": 1},
        {"name": "z", "offset": 8, "datatype": 7, "count": 1},
        {"name": "intensity", "offset": 12, "datatype": 7, "count": 1},
        {"name": "rgb", "offset": 16, "datatype": 7, "count": 1},
    ]
    assert (msg["height"], msg["width"], msg["point_step"], msg["row_step"]) == (1, 2, 20, 40)
    assert msg["is_bigendian"] is False and msg["is_dense"] is False
    rec = np.frombuffer(
        msg["data"],
        dtype=np.dtype({"names": ["x", "y", "z", "i", "rgb"], "formats": ["<f4"] * 4 + ["<u4"]}),
    )
    assert rec["x"][0] == 1.0 and rec["z"][0] == 3.0 and rec["i"][1] == 1.0
    assert int(rec["rgb"][0]) == 0x00FF8001
    plain = enc.encode_point_cloud(PointCloud(T, "base_link", xyz[:1]))
    assert [f["name"] for f in plain["fields"]] == ["x", "y", "z"]
    assert (plain["point_step"], plain["is_dense"], len(plain["data"])) == (12, True, 12)


@pytest.mark.parametrize(
    "xyz",
    [
        np.array([[1.0, -2.5, 3.0], [np.nan, np.inf, -0.0]], np.float32),
        np.arange(30, dtype=np.float64).reshape(10, 3) / 7.0,  # converted to float32
        np.arange(60, dtype=np.float32).reshape(10, 6)[:, ::2],  # not contiguous
        np.zeros((0, 3), np.float32),
    ],
)
def test_point_cloud_xyz_payload_is_the_packed_records(xyz):
    # The x, y, z-only payload is copied from the array at once; these are the bytes of the
    # record array the general path builds.
    msg = enc.encode_point_cloud(PointCloud(T, "b", xyz))
    records = np.empty(len(xyz), dtype=np.dtype({"names": list("xyz"), "formats": ["<f4"] * 3}))
    records["x"], records["y"], records["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    assert isinstance(msg["data"], bytes) and msg["data"] == records.tobytes()
    assert msg["row_step"] == len(msg["data"]) == 12 * len(xyz)


@pytest.mark.parametrize(
    "v",
    [
        (1.0, -2.0, 0.1),
        [1, 2, 2**60 + 1],  # ints: rounded to float64 as numpy rounds them
        (np.float32(0.1), np.float64(1e300), -0.0),
        np.array([0.1, 0.2, 0.3]),
        np.array([1, 2, 3], np.int32),
        np.array([[0.5, 1.5, 2.5]]),  # any shape of size 3
        (True, 2.0, 3.0),
        ("1.5", 2.0, 3.0),  # numpy parses numeric strings: still the numpy path
    ],
)
def test_vectors_have_the_values_numpy_gives(v):
    expected = [float(c) for c in np.asarray(v, dtype=np.float64).reshape(3)]
    got = enc._vector3(v)
    assert list(got.values()) == expected
    assert all(type(c) is float for c in got.values())
    assert [math.copysign(1.0, c) for c in got.values()] == [
        math.copysign(1.0, c) for c in expected
    ]


def test_vector_of_the_wrong_size_fails_as_numpy_does():
    with pytest.raises(ValueError, match=r"cannot reshape array of size 2 into shape \(3,\)"):
        enc._vector3((1.0, 2.0))
    with pytest.raises(ValueError, match=r"cannot reshape array of size 3 into shape \(4,\)"):
        enc._quaternion([0.0, 0.0, 1.0])


def test_point_cloud_shape_errors():
    with pytest.raises(
        RecordingError,
        match=r"point cloud in frame 'b': expected xyz of shape \(N, 3\), found \(4,\)",
    ):
        enc.encode_point_cloud(PointCloud(T, "b", np.zeros(4, np.float32)))
    with pytest.raises(RecordingError, match=r"expected 2 intensities, found 3"):
        enc.encode_point_cloud(PointCloud(T, "b", np.zeros((2, 3), np.float32), np.zeros(3)))
    with pytest.raises(RecordingError, match=r"expected rgb of shape \(2, 3\), found \(2, 4\)"):
        enc.encode_point_cloud(
            PointCloud(T, "b", np.zeros((2, 3), np.float32), rgb=np.zeros((2, 4), np.uint8))
        )


def test_tf_and_odometry():
    tf = Transform(
        T, "odom", "base_link", np.array([1.0, 2.0, 0.0]), np.array([0.0, 0.0, 0.6, 0.8])
    )
    msg = enc.encode_tf([tf, tf])
    assert len(msg["transforms"]) == 2
    assert msg["transforms"][0] == {
        "header": enc.header(T, "odom"),
        "child_frame_id": "base_link",
        "transform": {
            "translation": {"x": 1.0, "y": 2.0, "z": 0.0},
            "rotation": {"x": 0.0, "y": 0.0, "z": 0.6, "w": 0.8},
        },
    }
    odom = Odometry(
        T,
        "odom",
        "base_link",
        np.array([1.0, 2, 3]),
        np.array([0, 0, 0, 1.0]),
        np.array([0.5, 0, 0]),
        np.array([0, 0, 0.25]),
    )
    msg = enc.encode_odometry(odom)
    assert msg["child_frame_id"] == "base_link"
    assert msg["pose"]["pose"]["position"] == {"x": 1.0, "y": 2.0, "z": 3.0}
    assert msg["twist"]["twist"] == {
        "linear": {"x": 0.5, "y": 0.0, "z": 0.0},
        "angular": {"x": 0.0, "y": 0.0, "z": 0.25},
    }
    assert msg["pose"]["covariance"].shape == (36,) and not msg["twist"]["covariance"].any()


# --------------------------------------------------------------------------------------------
# Maps, markers, detections, annotations
# --------------------------------------------------------------------------------------------


def test_occupancy_grid_limits_and_empty_grids():
    for grid in (np.array([[-1, 100, 0]], np.int64), np.zeros((0, 0), np.int8)):
        msg = enc.encode_occupancy_grid(grid, 0.05, (0, 0, 0), T)
        assert msg["data"].dtype == np.int8 and msg["data"].tolist() == grid.ravel().tolist()


def test_occupancy_grid():
    grid = np.array([[0, 100, -1], [50, 0, 0]], np.int16)
    msg = enc.encode_occupancy_grid(grid, 0.05, (1.0, -2.0, math.pi / 2), T, "map")
    info = msg["info"]
    assert (info["width"], info["height"], info["resolution"]) == (3, 2, 0.05)
    assert info["map_load_time"] == enc.stamp_to_time(T)
    assert info["origin"]["position"] == {"x": 1.0, "y": -2.0, "z": 0.0}
    q = info["origin"]["orientation"]
    assert (q["z"], q["w"]) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))
    assert msg["data"].dtype == np.int8
    assert msg["data"].tolist() == [0, 100, -1, 50, 0, 0]  # row 0 (y = origin) first


@pytest.mark.parametrize(
    ("grid", "resolution", "match"),
    [
        (
            np.array([[0, 101]]),
            0.05,
            r"expected values in 0\.\.100 or -1, found 101 at row 0, column 1",
        ),
        (
            np.array([[0], [-2]]),
            0.05,
            r"expected values in 0\.\.100 or -1, found -2 at row 1, column 0",
        ),
        (np.zeros((2, 2)), 0.05, r"expected a 2-D integer array, found float64 of shape \(2, 2\)"),
        (np.zeros(4, np.int8), 0.05, r"expected a 2-D integer array, found int8 of shape \(4,\)"),
        (np.zeros((2, 2), np.int8), 0.0, r"expected resolution > 0, found 0\.0"),
        (
            np.array([[7, 100], [2**63, 0]], np.uint64),
            0.05,
            r"expected values in 0\.\.100 or -1, found 9223372036854775808 at row 1, column 0",
        ),
        (
            np.array([[-1, -128], [127, 0]], np.int8),
            0.05,
            r"expected values in 0\.\.100 or -1, found -128 at row 0, column 1",
        ),
    ],
)
def test_occupancy_grid_errors(grid, resolution, match):
    with pytest.raises(RecordingError, match=r"occupancy grid in frame 'map': " + match):
        enc.encode_occupancy_grid(grid, resolution, (0, 0, 0), T)


def test_ground_truth_markers():
    objects = [
        GroundTruthObject(
            7,
            "person",
            "odom",
            np.array([1.0, 2.0, 0.9]),
            np.array([0, 0, 0, 1.0]),
            np.array([0.5, 0.5, 1.8]),
        ),
        GroundTruthObject(
            8,
            "box",
            "odom",
            np.array([3.0, 0.0, 0.25]),
            np.array([0, 0, 0, 1.0]),
            np.array([1.0, 0.5, 0.5]),
            shape="box",
            lidar_visible=False,
        ),
    ]
    markers = enc.encode_ground_truth_markers(objects, T)["markers"]
    first, second = markers
    assert (first["ns"], first["id"], first["type"], first["action"]) == (
        "person",
        7,
        enc.MARKER_CYLINDER,
        0,
    )
    assert (second["type"], second["text"], first["text"]) == (
        enc.MARKER_CUBE,
        "lidar_visible=0",
        "lidar_visible=1",
    )
    assert first["scale"] == {"x": 0.5, "y": 0.5, "z": 1.8}
    assert first["pose"]["position"] == {"x": 1.0, "y": 2.0, "z": 0.9}
    assert first["header"] == enc.header(T, "odom")
    assert first["frame_locked"] is False and first["lifetime"] == {"sec": 0, "nanosec": 0}
    r, g, b = enc.class_colour("person")
    assert first["color"] == {"r": r, "g": g, "b": b, "a": 0.5}
    bad = GroundTruthObject(
        9, "x", "odom", np.zeros(3), np.array([0, 0, 0, 1.0]), np.ones(3), shape="cone"
    )
    with pytest.raises(
        RecordingError,
        match=r"ground-truth object 9: shape must be 'cylinder' or 'box', found 'cone'",
    ):
        enc.encode_ground_truth_markers([bad], T)


def test_class_colour_is_stable_and_from_the_palette():
    # crc32("person") % 10 == 4 -> palette entry 9467bd; independent of PYTHONHASHSEED.
    assert enc.class_colour("person") == (0x94 / 255, 0x67 / 255, 0xBD / 255)
    assert enc.class_colour("person") == enc.class_colour("person")
    assert len({enc.class_colour(n) for n in ("person", "car", "chair", "box", "bottle")}) > 1


def test_cylinder_markers_stand_on_the_floor():
    cyls = [
        Cylinder(np.array([1.0, 2.0, 0.0]), 0.3, 1.7, "odom", "person"),
        Cylinder(np.array([0.0, 0.0, 0.1]), 0.5, 1.0),
    ]
    msg = enc.encode_marker_array_cylinders(cyls, T, (1.0, 0.0, 0.0))
    a, b = msg["markers"]
    assert (a["id"], b["id"], a["ns"], a["type"]) == (0, 1, "stereo_cylinders", enc.MARKER_CYLINDER)
    assert a["pose"]["position"] == {"x": 1.0, "y": 2.0, "z": 0.85}
    assert b["pose"]["position"]["z"] == pytest.approx(0.6)
    assert a["scale"] == {"x": 0.6, "y": 0.6, "z": 1.7}
    assert a["color"] == {"r": 1.0, "g": 0.0, "b": 0.0, "a": 0.6} and a["text"] == "person"
    cleared = enc.encode_marker_array_cylinders(
        cyls, T, [(0, 1, 0), (0, 0, 1, 1)], clear_previous=True
    )["markers"]
    assert [m["action"] for m in cleared] == [enc.MARKER_DELETEALL, 0, 0]
    assert cleared[2]["color"]["a"] == 1.0
    with pytest.raises(
        RecordingError, match=r"cylinder colours: expected one colour per item \(2\), found 3"
    ):
        enc.encode_marker_array_cylinders(cyls, T, [(0, 1, 0)] * 3)
    with pytest.raises(
        RecordingError,
        match=r"cylinder colours: expected \(r, g, b\[, a\]\) floats in \[0, 1\], "
        r"found \(255, 0, 0\)",
    ):
        enc.encode_marker_array_cylinders(cyls, T, (255, 0, 0))


def test_box_annotations_and_detections():
    boxes = [BoxAnnotation(12, "person", (10.0, 20.0, 50.0, 100.0), 0.25)]
    msg = enc.encode_box_annotations(boxes, T, "camera_left_optical")
    (det,) = msg["detections"]
    assert det["id"] == "12"
    assert det["bbox"] == {
        "center": {"position": {"x": 30.0, "y": 60.0}, "theta": 0.0},
        "size_x": 40.0,
        "size_y": 80.0,
    }
    assert det["results"][0]["hypothesis"] == {"class_id": "person", "score": 0.75}
    assert det["results"][0]["pose"]["pose"]["orientation"]["w"] == 1.0
    assert det["header"] == msg["header"] == enc.header(T, "camera_left_optical")
    msg = enc.encode_detections([Detection(0, "car", 0.9, (0.0, 0.0, 4.0, 2.0))], T, "cam")
    (det,) = msg["detections"]
    assert det["id"] == "" and det["results"][0]["hypothesis"] == {"class_id": "car", "score": 0.9}
    assert (det["bbox"]["size_x"], det["bbox"]["center"]["position"]) == (4.0, {"x": 2.0, "y": 1.0})


def test_image_annotations():
    msg = enc.encode_image_annotations(
        [(10, 20, 50, 100), (0, 0, 1, 1)], ["person", "car"], [(1, 1, 0), (0, 0, 0.5)], T
    )
    assert msg["circles"] == []
    outline = msg["points"][0]
    assert outline["type"] == enc.POINTS_LINE_LOOP == 2
    assert outline["points"] == [
        {"x": 10.0, "y": 20.0},
        {"x": 50.0, "y": 20.0},
        {"x": 50.0, "y": 100.0},
        {"x": 10.0, "y": 100.0},
    ]
    assert outline["outline_color"] == {"r": 1.0, "g": 1.0, "b": 0.0, "a": 1.0}
    assert outline["timestamp"] == enc.stamp_to_time(T) and outline["thickness"] == 2.0
    yellow, navy = msg["labels"]
    assert yellow["position"] == {"x": 10.0, "y": 20.0} and yellow["text"] == "person"
    assert yellow["text_color"]["r"] == 0.0 and navy["text_color"]["r"] == 1.0  # readable ink
    assert yellow["background_color"]["a"] == 0.8
    unlabeled = enc.encode_image_annotations([(0, 0, 1, 1)], None, None, T)
    assert unlabeled["labels"] == [] and len(unlabeled["points"]) == 1
    with pytest.raises(
        RecordingError, match=r"image annotations: expected one label per box \(1\), found 2"
    ):
        enc.encode_image_annotations([(0, 0, 1, 1)], ["a", "b"], None, T)


@pytest.mark.parametrize(
    ("schema", "message"),
    [
        (enc.IMAGE, enc.encode_image(_frame(RGB))),
        (enc.COMPRESSED_IMAGE, enc.encode_compressed_image(T, "c", b"\xff\xd8\xff\xe0")),
        (
            enc.MARKER_ARRAY,
            enc.encode_marker_array_cylinders(
                [Cylinder(np.zeros(3), 1.0, 1.0)], T, clear_previous=True
            ),
        ),
        (enc.IMAGE_ANNOTATIONS, enc.encode_image_annotations([(0, 0, 1, 1)], ["x"], None, T)),
        (enc.DETECTION2D_ARRAY, enc.encode_detections([], T, "c")),
        (
            enc.OCCUPANCY_GRID,
            enc.encode_occupancy_grid(np.zeros((3, 4), np.int8), 0.1, (0, 0, 0), T),
        ),
    ],
)
def test_encoded_dicts_have_exactly_the_message_fields(schema, message):
    # The CDR encoder refuses a missing or an unexpected field anywhere in the tree.
    assert encode_message(schema, message)[:4] == b"\x00\x01\x00\x00"
