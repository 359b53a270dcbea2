"""``process`` and ``export`` on a slice of the shipped default recording.

The detector is a stand-in that returns fixed boxes (the trained model has its own tests); what
is checked here is the plumbing: every output topic, its types and values, readable by our
reader and by rosbags, and the export files loading back through our map_server reader.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stereoviz.io.export import read_map_server
from stereoviz.io.mcap_reader import Recording
from stereoviz.pipeline.costmap import COST_TRANSLATION_TABLE, LETHAL_OBSTACLE
from stereoviz.process import export_at, process_recording
from stereoviz.types import Detection

REC = Path(__file__).resolve().parents[2] / "recordings" / "default.mcap"
pytestmark = pytest.mark.skipif(not REC.exists(), reason="shipped recording missing")


class FixedBoxes:
    """Detector stand-in: one bottle-sized pair with 20 px disparity (4.6 m at fx 460, B 0.2)."""

    def detect_pair(self, left, right):  # noqa: ANN001, ANN201
        return (
            [Detection(0, "bottle", 0.9, (310.0, 250.0, 330.0, 300.0))],
            [Detection(0, "bottle", 0.9, (290.0, 250.0, 310.0, 300.0))],
        )


@pytest.fixture(scope="module")
def processed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    out = tmp_path_factory.mktemp("process") / "out.mcap"
    summary = process_recording(
        REC, out, end_s=2.05, detector=FixedBoxes(), method="analytic", progress=False,
        layers=("lidar", "stereo", "fused", "diff"),
    )  # fmt: skip
    return out, summary


def test_summary_counts(processed: tuple[Path, object]) -> None:
    out, summary = processed
    assert out.exists()
    assert summary.frames == 21  # 0.0 … 2.0 s at 10 Hz
    assert summary.objects == 21
    assert {"detect_ms", "estimate_ms", "costmap_ms", "write_ms"} <= set(summary.stage_ms)


def test_output_topics_and_types(processed: tuple[Path, object]) -> None:
    out, _ = processed
    with Recording(out) as rec:
        topics = {t.name: t for t in rec.topics}
        want = {
            "/stereo/left/detections": "vision_msgs/msg/Detection2DArray",
            "/stereo/right/detections": "vision_msgs/msg/Detection2DArray",
            "/stereo/left/annotations": "foxglove_msgs/msg/ImageAnnotations",
            "/stereo/obstacles/points": "sensor_msgs/msg/PointCloud2",
            "/stereo/obstacles/markers": "visualization_msgs/msg/MarkerArray",
            "/costmap/lidar": "nav_msgs/msg/OccupancyGrid",
            "/costmap/stereo": "nav_msgs/msg/OccupancyGrid",
            "/costmap/fused": "nav_msgs/msg/OccupancyGrid",
            "/costmap/diff": "nav_msgs/msg/OccupancyGrid",
        }
        for name, schema in want.items():
            assert topics[name].schema_name == schema, name
        assert topics["/stereo/left/detections"].count == 21
        assert topics["/costmap/fused"].count == 3  # 1 Hz over 2 s: t = 0, 1, 2
        # The inputs are carried over unchanged.
        for name in ("/scan", "/tf", "/stereo/left/image_raw/compressed", "/ground_truth/objects"):
            assert name in topics
        clouds = [v for _, _, v in rec.messages(["/stereo/obstacles/points"])]
        assert clouds[0].frame_id == "camera_left_optical"
        # The virtual sensor: cylinder surface points around 4.6 m ahead of the camera.
        z = clouds[0].xyz[:, 2]
        assert 4.3 < float(np.median(z)) < 4.9


def test_occupancy_grid_uses_nav2_translation(processed: tuple[Path, object]) -> None:
    out, _ = processed
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(out, "rb") as f:
        msgs = [
            m.decoded_message if hasattr(m, "decoded_message") else m[3]
            for m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/costmap/lidar"]
            )
        ]
    grid = msgs[-1]
    data = np.frombuffer(bytes(grid.data), dtype=np.int8)
    assert data.size == grid.info.width * grid.info.height
    values = set(np.unique(data).tolist())
    assert 100 in values  # LETHAL 254 → 100
    assert values <= set(np.unique(COST_TRANSLATION_TABLE.astype(np.int8)).tolist())
    assert grid.header.frame_id == "odom"


def test_rosbags_reads_every_output_message(processed: tuple[Path, object]) -> None:
    pytest.importorskip("rosbags")
    from rosbags.highlevel import AnyReader

    out, _ = processed
    n = 0
    with AnyReader([out]) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            n += 1
    with Recording(out) as rec:
        assert n == rec.message_count


def test_export_snapshot_loads_back(tmp_path: Path) -> None:
    files = export_at(
        REC, 1.0, tmp_path, layer_names=("lidar", "fused"), detector=FixedBoxes(),
        method="analytic", progress=False,
    )  # fmt: skip
    assert [f.yaml.name.split("_")[0] for f in files] == ["lidar", "fused"]
    raw = np.load(files[0].npy)
    loaded = read_map_server(files[0].raw_yaml)
    assert np.array_equal(loaded.raw, raw)
    assert (raw == LETHAL_OBSTACLE).sum() > 50  # the room's walls within range
    tri = read_map_server(files[0].yaml)
    assert tri.data.size == raw.size  # OccupancyGrid order: flat, row 0 at the origin
    assert files[0].png.stat().st_size > 0


def test_bad_layer_name_is_config_error(tmp_path: Path) -> None:
    from stereoviz.errors import ConfigError

    with pytest.raises(ConfigError, match="--layers: expected some of lidar, stereo, fused, diff"):
        process_recording(REC, tmp_path / "x.mcap", layers=("walls",), detector=FixedBoxes())
    assert not (tmp_path / "x.mcap").exists()


def test_time_out_of_range(tmp_path: Path) -> None:
    from stereoviz.errors import ConfigError

    with pytest.raises(ConfigError, match=r"time 99.0 s: expected 0 … "):
        export_at(REC, 99.0, tmp_path, detector=FixedBoxes(), method="analytic")


class ContentBoxes:
    """A stand-in whose boxes depend on the image (so frames out of order would show)."""

    def __init__(self, fail_at: int | None = None) -> None:
        self.calls = 0
        self.fail_at = fail_at

    def detect_pair(self, left, right):  # noqa: ANN001, ANN201
        self.calls += 1
        if self.fail_at is not None and self.calls == self.fail_at:
            raise RuntimeError("detector blew up")
        x = 200.0 + float(left[::8, ::8].mean())
        return (
            [Detection(0, "bottle", 0.9, (x, 250.0, x + 20.0, 300.0))],
            [Detection(0, "bottle", 0.9, (x - 20.0, 250.0, x, 300.0))],
        )


class PreparingBoxes(ContentBoxes):
    """ContentBoxes split as the ONNX detector is: prepare_pair (in process's read thread),
    then detect_prepared."""

    def __init__(self) -> None:
        super().__init__()
        self.prepared_in: set[str] = set()

    def prepare_pair(self, left, right):  # noqa: ANN001, ANN201
        import threading

        self.prepared_in.add(threading.current_thread().name)
        return (left.copy(), right.copy())

    def detect_prepared(self, prepared):  # noqa: ANN001, ANN201
        return self.detect_pair(*prepared)


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    from mcap.reader import make_reader

    with path.open("rb") as f:
        return [
            (ch.topic, m.log_time, bytes(m.data))
            for _, ch, m in make_reader(f).iter_messages(log_time_order=False)
        ]


def test_pipelined_output_equals_sequential(tmp_path: Path) -> None:
    outs = {}
    for pipelined in (True, False):
        out = tmp_path / f"out_{pipelined}.mcap"
        summary = process_recording(
            REC, out, end_s=1.55, detector=ContentBoxes(), method="analytic", progress=False,
            pipelined=pipelined,
        )  # fmt: skip
        assert summary.frames == 16
        assert summary.stage_ms["costmap_ms"] >= 0.0  # detection time not counted twice
        outs[pipelined] = _messages(out)
    assert len(outs[True]) == len(outs[False]) > 16 * 6
    assert outs[True] == outs[False]


def test_pipelined_preparing_detector_equals_sequential(tmp_path: Path) -> None:
    outs, plain = {}, tmp_path / "plain.mcap"
    process_recording(REC, plain, end_s=1.55, detector=ContentBoxes(), method="analytic",
                      progress=False, pipelined=False)  # fmt: skip
    for pipelined in (True, False):
        out = tmp_path / f"out_{pipelined}.mcap"
        det = PreparingBoxes()
        process_recording(REC, out, end_s=1.55, detector=det, method="analytic",
                          progress=False, pipelined=pipelined)  # fmt: skip
        outs[pipelined] = _messages(out)
        assert det.calls == 16
        # Pipelined, the preprocessing runs with the reading; otherwise in the caller.
        assert det.prepared_in == ({"stereoviz-read"} if pipelined else set())
    assert outs[True] == outs[False] == _messages(plain)


def test_pipelined_shipped_detector_equals_sequential(tmp_path: Path) -> None:
    from stereoviz.models.detector import Detector, default_model_path

    if not default_model_path().is_file():
        pytest.skip("no shipped detector model")
    outs, counts = {}, {}
    for pipelined in (True, False):
        out = tmp_path / f"out_{pipelined}.mcap"
        s = process_recording(REC, out, end_s=1.05, detector=Detector(), method="analytic",
                              progress=False, pipelined=pipelined)  # fmt: skip
        outs[pipelined], counts[pipelined] = _messages(out), s.objects
    assert counts[True] == counts[False] > 0
    assert outs[True] == outs[False]


def test_detector_error_mid_run_stops_cleanly_and_writes_nothing(tmp_path: Path) -> None:
    import threading

    out = tmp_path / "out.mcap"
    with pytest.raises(RuntimeError, match="detector blew up"):
        process_recording(
            REC, out, end_s=2.0, detector=ContentBoxes(fail_at=6), method="analytic",
            progress=False,
        )  # fmt: skip
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no temp file left either
    assert not [t for t in threading.enumerate() if t.name.startswith("stereoviz-")]
