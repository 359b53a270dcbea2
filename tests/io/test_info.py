"""``stereoviz info``: the report, its text and JSON, and the real command line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _build as B  # noqa: E402
from test_reader import LEFT, LINFO, RIGHT, RINFO, write_stereo  # noqa: E402

from stereoviz.errors import RecordingError  # noqa: E402
from stereoviz.io.info import TfEdge, format_text, summarize, to_json  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run(
        [sys.executable, "-m", "stereoviz", "info", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=REPO,
        timeout=120,
    )


@pytest.fixture()
def stereo_file(tmp_path: Path) -> Path:
    return write_stereo(tmp_path / "stereo.mcap", drop_right=(4,))


def test_summary_of_a_stereo_recording(stereo_file):
    r = summarize(stereo_file, check=True)
    assert r.indexed and r.message_count == 20 * 6 - 1 + 10 + 2
    assert r.start_ns == 5_000_000_000 and r.duration_s == pytest.approx(1.905)
    s = r.stereo
    assert s is not None and r.stereo_problem is None
    assert (s.left_image, s.right_image, s.left_info, s.right_info) == (LEFT, RIGHT, LINFO, RINFO)
    assert (s.image_type, s.width, s.height, s.fx, s.cx, s.cy) == (
        "CompressedImage",
        64,
        48,
        50.0,
        32.0,
        24.0,
    )
    assert s.baseline_m == pytest.approx(0.12) and s.baseline_from == "P"
    assert (s.left_frame, s.right_frame) == ("camera_left", "camera_right")
    li = r.lidar
    assert li is not None and (li.topic, li.kind, li.frame_id, li.rays) == (
        "/scan",
        "scan",
        "laser",
        2,
    )
    assert li.angle_max_deg == pytest.approx(28.6479, abs=1e-3) and li.range_max_m == 10.0
    assert li.rate_hz == pytest.approx(5.0)
    assert r.tf_edges == [
        TfEdge("base_link", "laser", True),
        TfEdge("base_link", "camera_left", True),
        TfEdge("camera_left", "camera_right", True),
    ]
    assert r.roles["odom"] == "/odom" and r.roles["gt_objects"] == "/ground_truth/objects"
    assert r.sync is not None and (r.sync["paired"], r.sync["unpaired_left"]) == (19, 1)
    assert r.damage == [] and r.skipped == {} and r.notes == []


def test_baseline_from_tf_when_the_projection_has_none(tmp_path):
    p = tmp_path / "raw.mcap"
    with B.McapBuilder(p) as b:
        b.write(
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            B.tf_msg(0, [("cam_l", "cam_r", (0.0, -0.09, 0.0))]),
            0,
        )
        for side in ("left", "right"):
            b.write(
                f"/cam/{side}/camera_info",
                "sensor_msgs/msg/CameraInfo",
                B.camera_info_msg(1, f"cam_{side[0]}", fx=300.0),
                1,
            )
            b.write(
                f"/cam/{side}/image_raw",
                "sensor_msgs/msg/Image",
                B.image_msg(1, side, B_pixels(), "mono8"),
                1,
            )
    r = summarize(p)
    assert r.stereo is not None and r.stereo.fx == 300.0
    assert r.stereo.baseline_m == pytest.approx(0.09) and r.stereo.baseline_from == "tf"
    assert "baseline 0.0900 m (from TF)" in format_text(r)


def B_pixels():  # noqa: N802
    import numpy as np

    return np.zeros((48, 64), np.uint8)


def test_text_report(stereo_file):
    text = format_text(summarize(stereo_file))
    lines = text.splitlines()
    assert f"recording:  {stereo_file}" in lines
    assert "duration:   1.905 s" in lines
    assert any(
        line.split()
        == [LEFT, "sensor_msgs/msg/CompressedImage", "cdr", "20", "10.00", "Hz", "left_image"]
        for line in lines
    )
    assert f"stereo:     {LEFT} + {RIGHT} (CompressedImage)" in lines
    assert "            64 x 48 px, fx 50.00 px, baseline 0.1200 m (from P)" in lines
    lidar = "lidar:      /scan (2-D LaserScan, frame laser): 2 rays, 0.0° … 28.6°, 0.10–10.00 m"
    assert f"{lidar}, 5.00 Hz" in lines
    i = lines.index("tf tree:")
    assert lines[i + 1 : i + 5] == [
        "  base_link",
        "  ├─ camera_left  (static)",
        "  │  └─ camera_right  (static)",
        "  └─ laser  (static)",
    ]
    assert "damage:     none found" in lines


def test_json_report(stereo_file):
    doc = json.loads(to_json(summarize(stereo_file)))
    assert doc["stereo"]["baseline_m"] == pytest.approx(0.12)
    assert doc["lidar"]["kind"] == "scan"
    assert {
        "name": "/ground_truth/objects",
        "schema_name": "visualization_msgs/msg/MarkerArray",
        "message_encoding": "cdr",
        "count": 1,
        "rate_hz": None,
    } in doc["topics"]
    assert doc["tf_edges"][0] == {"parent": "base_link", "child": "laser", "static": True}


def test_damage_and_skipped_channels_are_reported(tmp_path):
    p = tmp_path / "mixed.mcap"
    with B.McapBuilder(p, compression="none", chunk_size=200) as b:
        for i in range(20):
            b.raw("/log", "foxglove.Log", "protobuf", "protobuf", b"\x08\x01", i)
            b.write("/scan", "sensor_msgs/msg/LaserScan", B.scan_msg(i, [1.0]), i)
    data = p.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    r = summarize(cut)
    assert not r.indexed
    assert len(r.damage) == 1 and r.damage[0].startswith("damaged at byte")
    assert r.skipped == {"/log": "protobuf messages with protobuf schema, not ROS 2 CDR"}
    text = format_text(r)
    assert "skipped (not ROS 2 CDR):" in text and "  /log: protobuf messages" in text
    assert f"  {r.damage[0]}" in text.splitlines()


def test_no_stereo_pair_is_explained(tmp_path):
    p = tmp_path / "scan.mcap"
    with B.McapBuilder(p) as b:
        b.write("/scan", "sensor_msgs/msg/LaserScan", B.scan_msg(1, [1.0]), 1)
    r = summarize(p)
    assert r.stereo is None and "image topics: none" in r.stereo_problem
    (line,) = [x for x in format_text(r).splitlines() if x.startswith("stereo:")]
    assert line.startswith("stereo:     none (no stereo pair")


def test_missing_file_is_an_error(tmp_path):
    with pytest.raises(RecordingError, match="no such file"):
        summarize(tmp_path / "nope.mcap")


# --------------------------------------------------------------------------------------------
# The real command line
# --------------------------------------------------------------------------------------------


def test_cli_info_prints_the_report(stereo_file):
    out = run_cli(str(stereo_file))
    assert out.returncode == 0, out.stderr
    assert f"stereo:     {LEFT} + {RIGHT} (CompressedImage)" in out.stdout
    assert "baseline 0.1200 m (from P)" in out.stdout
    assert out.stderr == ""


def test_cli_info_json_and_topic_override(stereo_file):
    out = run_cli(str(stereo_file), "--json", "--topic", "lidar=none", "--check")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["lidar"] is None and "lidar" not in doc["roles"]
    assert doc["sync"]["unpaired_left"] == 1


def test_cli_info_on_a_non_mcap_file_is_one_line_and_exit_1(tmp_path):
    bad = tmp_path / "photo.jpg"
    bad.write_bytes(b"\xff\xd8\xff\xe0 not a recording")
    out = run_cli(str(bad))
    assert out.returncode == 1
    assert out.stdout == ""
    lines = out.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("stereoviz: error: ")
    assert "photo.jpg: not an MCAP file" in lines[0]


def test_cli_info_bad_topic_flag(stereo_file):
    out = run_cli(str(stereo_file), "--topic", "laser=/scan")
    assert out.returncode == 1
    assert out.stderr.splitlines() == [
        "stereoviz: error: --topic 'laser=/scan': unknown role 'laser'; expected one of "
        "left_image, right_image, left_info, right_info, lidar, odom, tf, tf_static, gt_objects, "
        "gt_left_boxes, gt_right_boxes"
    ]


def test_cli_info_on_the_nav2_recording(shared_data):
    out = run_cli(str(shared_data / "ros2" / "nav2_turtlebot_tf_odom.mcap"))
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    i = lines.index("tf tree:")
    assert lines[i + 1 : i + 3] == ["  map", "  └─ odom"]
    k = next(j for j, x in enumerate(lines) if x.endswith("─ oakd_left_camera_frame  (static)"))
    assert lines[k + 1].endswith("│  └─ oakd_left_camera_optical_frame  (static)")
    assert "odometry:   /odom" in lines
