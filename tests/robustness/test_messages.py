"""Message-level bad data: each case gives a clear, specific warning (or error) and the rest of
the recording still reads and processes.

Recordings are written in code (``_synth``: six 64x48 stereo frames, CameraInfo, LaserScan or
PointCloud2, TF) with one kind of message broken; each goes through ``Recording.frames()`` (what
the viewer shows), :func:`stereoviz.process.process_recording` with a detector stand-in that
sees one object 2 m ahead per frame (so a usable frame yields exactly one estimate) and, for
the viewer, :class:`stereoviz.ui.source.RecordingSource` with its processing worker.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _synth as Y  # noqa: E402

from stereoviz.errors import RecordingError, RecordingWarning  # noqa: E402
from stereoviz.io.mcap_reader import Recording  # noqa: E402
from stereoviz.process import ProcessSummary, process_recording  # noqa: E402

R = dataclasses.replace


class Run:
    """One recording through frames() and process(); every warning collected."""

    def __init__(self, path: Path) -> None:
        self.path = path
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with Recording(path) as rec:
                self.frames = list(rec.frames())
            self.detector = Y.TwoBoxes()
            self.summary: ProcessSummary = process_recording(
                path,
                path.with_name(path.stem + "-out.mcap"),
                detector=self.detector,
                method="analytic",
                progress=False,
            )
        foreign = [w for w in caught if not issubclass(w.category, RecordingWarning)]
        assert not foreign, [f"{w.category.__name__}: {w.message}" for w in foreign]
        self.warnings = [str(w.message) for w in caught]

    def warned(self, pattern: str) -> list[str]:
        hits = [w for w in self.warnings if re.search(pattern, w)]
        assert hits, f"no warning matches {pattern!r}; got {self.warnings}"
        return hits


def test_a_clean_recording_gives_six_frames_six_objects_and_no_warning(tmp_path: Path) -> None:
    run = Run(Y.build(tmp_path / "clean.mcap"))
    assert len(run.frames) == 6 and run.summary.frames == 6 and run.summary.objects == 6
    assert run.warnings == [] and run.summary.notes == []


# --------------------------------------------------------------------------------------------
# Images
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        (
            {"data": b"\x00" * (64 * 3 * 47)},
            r"/stereo/left/image_raw at log time 5201000000: sensor_msgs/msg/Image field "
            r"'data': expected height\*step = 48\*192 = 9216 bytes, found 9024 bytes",
        ),
        (
            {"step": 100},
            r"/stereo/left/image_raw at log time 5201000000: .*field 'step': expected >= "
            r"width \* bytes per pixel = 192, found 100",
        ),
        (
            {"encoding": "rgb16"},
            r"/stereo/left/image_raw at log time 5201000000: .*field 'encoding': expected one "
            r"of rgb8, .*found 'rgb16'",
        ),
        ({"height": 4_000_000_000}, r"field 'data': expected height\*step"),
    ],
)
def test_an_image_that_contradicts_its_size_step_or_encoding_is_skipped(
    tmp_path: Path, change: dict, pattern: str
) -> None:
    path = Y.build(tmp_path / "img.mcap", left_image=lambda i, m: {**m, **change} if i == 2 else m)
    run = Run(path)
    assert len(run.warned(pattern)) >= 1
    # that pair is dropped; the other five read and process
    assert [f.stamp_ns for f in run.frames] == [Y.stamp(i) for i in (0, 1, 3, 4, 5)]
    assert run.summary.frames == 5 and run.summary.objects == 5


def test_an_image_of_another_size_than_its_camera_info_is_not_estimated(tmp_path: Path) -> None:
    small = Y.image_msg(0, "camera_left_optical")
    small = {**small, "width": 32, "height": 24, "step": 96, "data": b"\x10" * (96 * 24)}

    def left(i: int, m: dict) -> dict:
        return {**small, "header": m["header"]} if i == 1 else m

    def right(i: int, m: dict) -> dict:
        return {**small, "header": m["header"]} if i == 1 else m

    run = Run(Y.build(tmp_path / "size.mcap", left_image=left, right_image=right))
    (text,) = set(run.warned(r"left image 32x24 px but its CameraInfo 'camera_left_optical'"))
    assert "is for 64x48 px; such frames are detected in but not estimated" in text
    assert run.summary.frames == 6 and run.summary.objects == 5
    assert text in run.summary.notes


@pytest.mark.parametrize(
    ("left_change", "pattern"),
    [
        (
            lambda m: {**m, "encoding": "mono8", "step": 64, "data": m["data"][: 64 * 48]},
            r"left image 64x48 mono8 \(\(48, 64\)\) and right image 64x48 rgb8 \(\(48, 64, 3\)\)"
            r" differ; such frames are not detected in",
        ),
        (
            lambda m: {**m, "width": 32, "step": 96, "data": m["data"][: 96 * 48]},
            r"left image 32x48 rgb8 .* and right image 64x48 rgb8 .* differ",
        ),
    ],
)
def test_a_pair_whose_images_differ_is_not_detected_in(
    tmp_path: Path, left_change, pattern: str
) -> None:
    path = Y.build(
        tmp_path / "pair.mcap", left_image=lambda i, m: left_change(m) if i in (2, 3) else m
    )
    run = Run(path)
    assert len(set(run.warned(pattern))) == 1  # once, not once per frame
    assert run.summary.frames == 6 and run.summary.objects == 4
    assert run.detector.calls == 4  # the two odd pairs never reach the detector


def test_16_bit_images_are_not_fed_to_the_detector(tmp_path: Path) -> None:
    def mono16(i: int, m: dict) -> dict:
        return {**m, "encoding": "mono16", "step": 128, "data": m["data"][: 128 * 48]}

    run = Run(Y.build(tmp_path / "m16.mcap", left_image=mono16, right_image=mono16))
    run.warned(r"expected 8-bit camera images, found mono16 \(uint16\)")
    assert run.summary.frames == 6 and run.summary.objects == 0 and run.detector.calls == 0


def test_an_undecodable_compressed_image_is_skipped(tmp_path: Path) -> None:
    import cv2

    from stereoviz.io import ros_encode

    png = cv2.imencode(".png", Y.pattern()[:, :, ::-1])[1].tobytes()

    def extra(w) -> None:  # noqa: ANN001
        for i in range(Y.N_FRAMES):
            data = b"\xff\xd8\xff" + b"\x00" * 50 if i == 2 else png
            fmt = "jpeg" if i == 2 else "png"
            msg = ros_encode.encode_compressed_image(Y.stamp(i), "camera_left_optical", data, fmt)
            w.write("/cam/left/compressed", "sensor_msgs/msg/CompressedImage", msg, Y.stamp(i))

    path = Y.build(tmp_path / "jpg.mcap", extra=extra)
    overrides = {"left_image": "/cam/left/compressed", "left_info": Y.LINFO}
    with Recording(path, overrides=overrides) as rec:
        with pytest.warns(
            RecordingWarning,
            match=r"/cam/left/compressed at log time 5200000000: sensor_msgs/msg/CompressedImage "
            r"field 'data': expected a decodable jpeg image, found 53 undecodable bytes",
        ):
            frames = list(rec.frames())
    assert [f.stamp_ns for f in frames] == [Y.stamp(i) for i in (0, 1, 3, 4, 5)]
    assert frames[0].stereo.left.encoding == "png"


# --------------------------------------------------------------------------------------------
# CameraInfo
# --------------------------------------------------------------------------------------------


def _no_focal(info):  # noqa: ANN001, ANN202
    return R(info, K=np.zeros((3, 3)), P=np.zeros((3, 4)))


def test_camera_info_with_zero_focal_length_in_one_frame(tmp_path: Path) -> None:
    path = Y.build(tmp_path / "fx0.mcap", right_info=lambda i, v: _no_focal(v) if i == 3 else v)
    run = Run(path)
    assert len(run.frames) == 6  # the viewer still shows every pair
    assert run.summary.frames == 6 and run.summary.objects == 5
    run.warned(r"camera_right_optical.*(fx|focal).*such frames are detected in but not estimated")


def test_camera_info_with_zero_focal_length_throughout_is_a_clear_error(tmp_path: Path) -> None:
    path = Y.build(
        tmp_path / "fx0.mcap", left_info=lambda i, v: _no_focal(v), right_info=lambda i, v: v
    )
    with Recording(path) as rec:
        assert len(rec.frame_stamps()) == 6  # the recording itself reads
    with pytest.raises(RecordingError, match=r"camera_left_optical.*(fx|focal).*> 0"):
        process_recording(path, tmp_path / "out.mcap", detector=Y.TwoBoxes(), progress=False)
    assert not (tmp_path / "out.mcap").exists()


def test_camera_info_without_p_is_named(tmp_path: Path) -> None:
    # A CameraInfo whose definition has no ``p`` (hand-written, or cut short by a tool).
    from mcap_ros2._dynamic import serialize_dynamic

    text = (
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n"
        "float64[] d\nfloat64[9] k\nfloat64[9] r\n" + "=" * 80 + "\nMSG: std_msgs/Header\n"
        "builtin_interfaces/Time stamp\nstring frame_id\n"
    )
    encode = serialize_dynamic("sensor_msgs/msg/CameraInfo", text)["sensor_msgs/msg/CameraInfo"]

    def extra(w) -> None:  # noqa: ANN001
        for i in range(Y.N_FRAMES):
            t = Y.stamp(i)
            msg = {
                "header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9},
                           "frame_id": "camera_left_optical"},
                "height": Y.H, "width": Y.W, "distortion_model": "plumb_bob", "d": [],
                "k": [Y.FX, 0, 32, 0, Y.FX, 24, 0, 0, 1], "r": [1, 0, 0, 0, 1, 0, 0, 0, 1],
            }  # fmt: skip
            w.write_raw(
                "/stereo/left/camera_info", "sensor_msgs/msg/CameraInfo", "ros2msg",
                text.encode(), "cdr", encode(msg), t,
            )  # fmt: skip

    path = Y.build(tmp_path / "nop.mcap", left_info=lambda i, v: None, extra=extra)
    with Recording(path) as rec:
        with pytest.warns(
            RecordingWarning,
            match=r"/stereo/left/camera_info at log time 5[0-5]00000000: "
            r"sensor_msgs/msg/CameraInfo field 'p': expected a field of that name, found none",
        ):
            assert rec.first_camera_info("left") is None
    with (
        pytest.raises(
            RecordingError,
            match=r"expected CameraInfo on /stereo/left/camera_info and "
            r"/stereo/right/camera_info, found none",
        ),
        pytest.warns(RecordingWarning, match="field 'p'"),
    ):
        process_recording(path, tmp_path / "out.mcap", detector=Y.TwoBoxes(), progress=False)


def test_camera_info_with_nan_in_one_frame(tmp_path: Path) -> None:
    def nan(i: int, v):  # noqa: ANN001, ANN202
        return R(v, P=np.full((3, 4), np.nan), K=np.full((3, 3), np.nan)) if i == 4 else v

    run = Run(Y.build(tmp_path / "nan.mcap", left_info=nan))
    (text,) = set(
        run.warned(
            r"CameraInfo 'camera_left_optical' \(left\): expected finite values "
            r"in K, found \[\[nan, .*pairs with this calibration are skipped$"
        )
    )
    assert "stereo pair /stereo/left/image_raw + /stereo/right/image_raw" in text
    # that pair cannot be rectified, so the reader leaves it out; the rest go on
    assert [f.stamp_ns for f in run.frames] == [Y.stamp(i) for i in (0, 1, 2, 3, 5)]
    assert run.summary.frames == 5 and run.summary.objects == 5


# --------------------------------------------------------------------------------------------
# LiDAR
# --------------------------------------------------------------------------------------------


def test_a_scan_whose_ray_count_disagrees_with_its_angles_warns_once(tmp_path: Path) -> None:
    def five_rays(i: int, s):  # noqa: ANN001, ANN202
        return R(s, ranges=s.ranges[:5])

    run = Run(Y.build(tmp_path / "five.mcap", lidar=five_rays))
    texts = set(run.warned(r"^.*/scan: LaserScan has 5 ranges, but angle_min -1\.5708 … "
                           r"angle_max 1\.5359 rad in steps of 0\.0349066 rad means 90 rays; "
                           r"rays are placed at angle_min \+ i \* angle_increment$"))  # fmt: skip
    assert len(texts) == 1
    assert all(len(f.lidar.ranges) == 5 for f in run.frames)
    assert run.summary.frames == 6 and run.summary.objects == 6


def test_the_rosbag2_scan_with_five_ranges(shared_data: Path) -> None:
    path = shared_data / "ros2" / "rosbag2_supported_ros2_messages.mcap"
    with Recording(path) as rec:
        with pytest.warns(
            RecordingWarning,
            match=r"/laser_scan: LaserScan has 5 ranges, but "
            r"angle_min -3\.1416 … angle_max 3\.1416",
        ):
            (scan,) = [v for _, _, v in rec.messages(["/laser_scan"])]  # fmt: skip
    assert len(scan.ranges) == 5


@pytest.mark.parametrize("field", ["angle_min", "angle_increment", "range_min", "range_max"])
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_a_scan_with_a_non_finite_geometry_field_is_skipped(
    tmp_path: Path, field: str, value: float
) -> None:
    run = Run(
        Y.build(tmp_path / "scan.mcap", lidar=lambda i, s: R(s, **{field: value}) if i == 1 else s)
    )
    run.warned(rf"/scan at log time 5102000000: sensor_msgs/msg/LaserScan field '{field}': "
               rf"expected a finite number, found {value}")  # fmt: skip
    assert run.frames[1].lidar is None or run.frames[1].lidar.stamp_ns != Y.stamp(1)
    assert run.summary.frames == 6 and run.summary.objects == 6


def test_nan_and_inf_ranges_are_no_returns(tmp_path: Path) -> None:
    def odd(i: int, s):  # noqa: ANN001, ANN202
        r = s.ranges.copy()
        r[::3], r[1::3] = np.nan, np.inf
        return R(s, ranges=r)

    run = Run(Y.build(tmp_path / "nan.mcap", lidar=odd))
    assert run.warnings == []  # REP 117: NaN/inf ranges are normal, not damage
    assert run.summary.frames == 6 and run.summary.objects == 6


def _cloud(fields: list[tuple[str, int]]):  # noqa: ANN202
    def change(i: int, m: dict) -> dict:
        return {
            **m,
            "fields": [{"name": n, "offset": off, "datatype": 7, "count": 1} for n, off in fields],
        }

    return change


@pytest.mark.parametrize(
    ("fields", "pattern"),
    [
        ([("x", 0), ("y", 4)], r"missing z \(have x, y\)"),
        ([("x", 0), ("y", 2), ("z", 8)], r"fields 'x' \(offset 0, 4 bytes\) and 'y' \(offset 2"),
        ([("x", 0), ("y", 4), ("z", 4)], r"fields 'y' \(offset 4, 4 bytes\) and 'z' \(offset 4"),
        ([("x", 0), ("y", 4), ("z", 10)], r"field 'z': offset 10 \+ 4 bytes does not fit"),
    ],
)
def test_a_cloud_with_fields_missing_or_overlapping_is_skipped(
    tmp_path: Path, fields: list, pattern: str
) -> None:
    run = Run(Y.build(tmp_path / "pc.mcap", pointcloud=True, lidar=_cloud(fields)))
    run.warned(r"/points at log time \d+: sensor_msgs/msg/PointCloud2 field 'fields/data'.*"
               + pattern)  # fmt: skip
    assert all(f.lidar is None for f in run.frames)
    assert run.summary.frames == 6 and run.summary.objects == 6


def test_a_cloud_with_nan_points_keeps_the_finite_ones(tmp_path: Path) -> None:
    def nan(i: int, m: dict) -> dict:
        xyz = np.frombuffer(m["data"], dtype=np.float32).reshape(-1, 3).copy()
        xyz[::2] = np.nan
        return {**m, "data": xyz.tobytes()}

    run = Run(Y.build(tmp_path / "pcnan.mcap", pointcloud=True, lidar=nan))
    # Only the 3-D LiDAR floor-gate note; nothing about the NaN points.
    assert [w for w in run.warnings if "is a 3-D PointCloud2" not in w] == []
    assert int(np.isnan(run.frames[0].lidar.xyz[:, 0]).sum()) == 11
    assert run.summary.frames == 6


# --------------------------------------------------------------------------------------------
# TF and time
# --------------------------------------------------------------------------------------------


def test_a_tf_cycle_is_skipped_with_one_warning(tmp_path: Path) -> None:
    def cycle(k: int, ts: list):  # noqa: ANN001, ANN202
        t = ts[0]
        return ts + [R(t, parent="base_link", child="odom")]

    run = Run(Y.build(tmp_path / "cycle.mcap", tf=cycle))
    (text,) = set(run.warned(r"TF: skipped 14 transforms base_link -> odom; the first: TF link "
                             r"base_link -> odom: would close a loop"))  # fmt: skip
    assert run.summary.frames == 6 and run.summary.objects == 6


@pytest.mark.parametrize(
    "bad",
    [
        {"translation": np.array([np.nan, 0.0, 0.0])},
        {"translation": np.array([np.inf, 0.0, 0.0])},
        {"rotation": np.zeros(4)},
        {"rotation": np.array([np.nan, 0, 0, 1.0])},
        {"translation": np.array([0.0, 2e9, 0.0])},
    ],
)
def test_a_non_finite_transform_is_ignored_as_tf2_does(tmp_path: Path, bad: dict) -> None:
    run = Run(Y.build(tmp_path / "nan.mcap", tf=lambda k, ts: [R(ts[0], **bad)] if k == 5 else ts))
    run.warned(r"TF link odom -> base_link at t=5200000000 ns: expected a finite translation "
               r"\(\|x\|, \|y\|, \|z\| <= 1e\+09 m\) and a finite non-zero quaternion, found "
               r".*\(ignored, as tf2 does\)")  # fmt: skip
    assert run.summary.frames == 6 and run.summary.objects == 6


def test_a_missing_camera_link_leaves_the_objects_without_a_place(tmp_path: Path) -> None:
    path = Y.build(
        tmp_path / "nolink.mcap",
        tf_static=lambda ts: [t for t in ts if t.child != "camera_left_optical"],
    )
    run = Run(path)
    (text,) = set(run.warned(r"TF odom <- camera_left_optical: "))
    assert "camera_left_optical" in text and text in run.summary.notes
    assert run.summary.frames == 6
    # estimated in the camera frame, but no cylinder and nothing in the costmap
    with Recording(path.with_name("nolink-out.mcap")) as rec:
        markers = [v for _, _, v in rec.messages(["/stereo/obstacles/points"])]
    assert markers == []


def test_no_tf_at_all_is_a_clear_error(tmp_path: Path) -> None:
    path = Y.build(tmp_path / "notf.mcap", tf=lambda k, ts: None, tf_static=lambda ts: [])
    with pytest.raises(RecordingError, match=r"TF: expected the robot frame 'base_link', found "
                                             r"frames none"):  # fmt: skip
        process_recording(path, tmp_path / "out.mcap", detector=Y.TwoBoxes(), progress=False)


def test_one_wild_tf_sample_does_not_blow_up_the_costmap(tmp_path: Path) -> None:
    def wild(k: int, ts: list):  # noqa: ANN001, ANN202
        return [R(ts[0], translation=np.array([1e9, -1e9, 0.0]))] if k == 7 else ts

    run = Run(Y.build(tmp_path / "wild.mcap", tf=wild))
    run.warned(r"the robot's path spans .* cells \(cap 16777216\); using a rolling window of "
               r"10\.0 m instead")  # fmt: skip
    assert run.summary.frames == 6


@pytest.mark.parametrize("jump", [-1_000_000_000, -150_000_000])
def test_header_stamps_going_backwards(tmp_path: Path, jump: int) -> None:
    # frames 3.. are stamped earlier than frame 2 (a clock reset), log times still increase
    def stamps(i: int) -> int:
        return Y.stamp(i) + (jump if i >= 3 else 0)

    run = Run(Y.build(tmp_path / "back.mcap", image_stamp=stamps))
    (text,) = set(run.warned(r"/stereo/left/image_raw: header stamps go backwards at log time "
                             r"5301000000 \(\d+ ns after 5200000000 ns\)"))  # fmt: skip
    assert len(run.frames) == 6 and run.summary.frames == 6
    # frames stamped before the TF data: one warning per link, not one per frame (each at
    # most twice: Run reads the recording once for frames() and once more to process it)
    distinct = set(run.warnings)
    assert len(distinct) <= 4 and all(run.warnings.count(t) <= 2 for t in distinct), distinct


def test_a_schema_that_does_not_parse_is_one_warning_and_nothing_on_stderr(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    def extra(w) -> None:  # noqa: ANN001
        bad = b'float32 range_min "not a number"\nfloat32[] ranges\n'
        w.write_raw("/other_scan", "sensor_msgs/msg/LaserScan", "ros2msg", bad, "cdr",
                    b"\x00\x01\x00\x00" + bytes(16), Y.T0)  # fmt: skip

    path = Y.build(tmp_path / "schema.mcap", extra=extra)
    capfd.readouterr()
    with Recording(path) as rec:
        with pytest.warns(RecordingWarning, match=r"skipping /other_scan: its "
                                                  r"sensor_msgs/msg/LaserScan schema does not "
                                                  r"parse"):  # fmt: skip
            assert [t for t, _, _ in rec.messages(["/other_scan"])] == []
        assert len(list(rec.frames())) == 6
    assert capfd.readouterr().err == ""  # the parser's own print is swallowed


# --------------------------------------------------------------------------------------------
# The viewer's loader
# --------------------------------------------------------------------------------------------


def test_the_viewer_shows_every_good_step_of_a_recording_with_bad_messages(tmp_path: Path) -> None:
    from stereoviz.process import build_processor
    from stereoviz.ui.source import RecordingSource

    def short(i: int, m: dict) -> dict:
        return {**m, "data": m["data"][:100]} if i == 2 else m

    path = Y.build(
        tmp_path / "viewer.mcap",
        left_image=short,
        right_info=lambda i, v: _no_focal(v) if i == 4 else v,
        lidar=lambda i, s: R(s, angle_increment=math.nan) if i == 1 else s,
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        src = RecordingSource(
            path,
            Recording,
            lambda rec: build_processor(rec, detector=Y.TwoBoxes(), method="analytic"),
        )
        try:
            assert src.n_frames == 6  # the light pass lists every pair by its stamp
            src.start_processing()
            assert src.wait_processed(timeout=120)
            assert src.progress.error is None
            assert sorted(src.perceptions()) == [0, 1, 3, 4, 5]
            objects = {i: len(p.estimates) for i, p in src.perceptions().items()}
            assert objects == {0: 1, 1: 1, 3: 1, 4: 0, 5: 1}  # step 4: unusable calibration
            for i in (0, 1, 3, 4, 5):
                view = src.view(i)
                assert view.processed and view.stamp_ns == Y.stamp(i)
                assert src.raw(i).stereo.left.data.shape == (48, 64, 3)
            assert len(src.view(0).lidar_points) == 90 and len(src.view(1).lidar_points) == 0
            with pytest.raises(RecordingError, match=r"frame 2 \(stamp 5200000000 ns\)"):
                src.view(2)  # its left image was cut short: that step alone is an error
        finally:
            src.close()
    texts = [str(w.message) for w in caught]
    assert not [w for w in caught if not issubclass(w.category, RecordingWarning)]
    assert any("field 'data': expected height*step" in t for t in texts)
    assert any("field 'angle_increment': expected a finite number, found nan" in t for t in texts)
    assert any("such frames are detected in but not estimated" in t for t in texts)


def test_a_camera_info_whose_rectification_is_singular_in_one_frame(tmp_path: Path) -> None:
    # A 1e300 (one flipped exponent) in R: the frame needs rectifying and OpenCV's map is
    # singular (this was a cv2.error out of frames()).
    def huge(i: int, v):  # noqa: ANN001, ANN202
        if i != 3:
            return v
        r = v.R.copy()
        r[2, 0] = 1e300
        return R(v, R=r)

    run = Run(Y.build(tmp_path / "huge.mcap", right_info=huge))
    (text,) = set(run.warned(r"CameraInfo 'camera_right_optical': calibration cannot be "
                             r"inverted for rectification .*; pairs with this calibration are "
                             r"skipped$"))  # fmt: skip
    assert [f.stamp_ns for f in run.frames] == [Y.stamp(i) for i in (0, 1, 2, 4, 5)]
    assert run.summary.frames == 5 and run.summary.objects == 5
