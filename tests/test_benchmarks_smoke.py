"""The benchmarks run on tiny inputs and print their tables; the pieces their figures rest on
(stamp shifting of the generated long recordings, the stand-in detector, the parsing and the
error handling of ``run_all.py``) are exact. No timing is asserted anywhere.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from stereoviz.io.mcap_reader import Recording
from stereoviz.io.mcap_writer import RecordingWriter
from stereoviz.io.ros_decode import cdr_header_stamp
from stereoviz.types import BoxAnnotation, LaserScan, Transform

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO / "recordings" / "default.mcap"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _benchmarks import load_benchmark as _bench  # noqa: E402

pytestmark = pytest.mark.skipif(not DEFAULT.exists(), reason="shipped recording missing")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first second of the shipped default recording (10 stereo frames)."""
    out = tmp_path_factory.mktemp("tiny") / "tiny.mcap"
    return _bench("run_all").slice_recording(DEFAULT, out, 1.0)


# --------------------------------------------------------------------------------------------
# bench_mcap: generated long recordings
# --------------------------------------------------------------------------------------------


def _raw(rec: Recording, topic: str) -> list[bytes]:
    return [m.data for m in rec.raw_messages([topic])]


def test_shift_header_stamps_moves_every_tf_stamp_and_a_header_first_stamp(tmp_path: Path) -> None:
    m = _bench("bench_mcap")
    # Frame ids of 4, 9 and 2 characters put the second transform's fields at other alignments.
    q = np.array([0, 0, 0, 1.0]), np.array([0, 0, 1.0, 0])
    tf = [
        Transform(1_000_000_123, "odom", "base_link", np.array([1.0, 2, 3]), q[0]),
        Transform(2_500_000_000, "base_link", "cam", np.array([0.5, 0, 0]), q[1]),
    ]
    scan = LaserScan(7_000_000_001, "laser", -1.0, 1.0, 0.5, 0.0, 0.1, 0.1, 10.0,
                     np.ones(5, np.float32), np.zeros(5, np.float32))  # fmt: skip
    src = tmp_path / "src.mcap"
    with RecordingWriter(src) as w:
        w.write_value("/tf", tf)
        w.write_value("/scan", scan)
    shift = 3 * 10**9 + 999_999_999  # carries into the seconds field
    out = tmp_path / "out.mcap"
    with Recording(src) as rec, RecordingWriter(out) as w:
        for raw in rec.raw_messages():
            name, enc, data, msg_enc = rec.channel_schema(raw.channel_id)
            w.write_raw(raw.topic, name, enc, data, msg_enc,
                        m.shift_header_stamps(name, raw.data, shift), raw.log_time_ns)  # fmt: skip
    with Recording(out) as rec:
        [(_, _, moved)] = list(rec.messages(["/tf"]))
        [(_, _, moved_scan)] = list(rec.messages(["/scan"]))
        assert [t.stamp_ns for t in moved] == [1_000_000_123 + shift, 2_500_000_000 + shift]
        assert [t.child for t in moved] == ["base_link", "cam"]
        np.testing.assert_array_equal(moved[1].rotation, [0, 0, 1.0, 0])
        assert moved_scan.stamp_ns == 7_000_000_001 + shift
        assert cdr_header_stamp(_raw(rec, "/scan")[0]) == 7_000_000_001 + shift
        np.testing.assert_array_equal(moved_scan.ranges, np.ones(5))


def test_long_recording_repeats_the_source_with_consistent_stamps(
    tiny: Path, tmp_path: Path
) -> None:
    m = _bench("bench_mcap")
    with Recording(tiny) as rec:
        n = rec.message_count
        once = sum(t.count for t in rec.topics if t.name in m.COPY_ONCE)
        stamps = rec.frame_stamps()
    long = m.write_long_recording(tiny, tmp_path / "x3.mcap", 3)
    flat = m.write_long_recording(tiny, tmp_path / "flat.mcap", 2, index=False)
    assert long.messages == 3 * n - 2 * once
    assert long.period_ns == 2 * 10**9  # a span under 1 s, rounded up, plus 1 s
    with Recording(long.path) as rec:
        assert rec.has_index
        assert rec.frame_stamps() == [s + k * long.period_ns for k in range(3) for s in stamps]
        assert rec.sync_report["paired"] == 3 * len(stamps)
    with Recording(flat.path) as rec:
        assert not rec.has_index
        assert len(rec.frame_stamps()) == 2 * len(stamps)


@pytest.mark.slow
def test_bench_mcap_runs_on_tiny_inputs(
    tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    m = _bench("bench_mcap")
    result = m.run(size_mb=1.0, repeat=1, rss_copies=1, source=tiny, workdir=tmp_path,
                   small_messages=2)  # fmt: skip
    out = capsys.readouterr().out
    assert "Read and decode" in out and "Seek to the middle" in out and "Peak RSS" in out
    assert [r["kind"] for r in result["decode"]][:2] == ["JPEG image 640x480", "rgb8 image 640x480"]
    assert {r["messages"] for r in result["decode"] if r["kind"].startswith("rgb8")} == {2}
    assert {(r["indexed"], r["what"]) for r in result["seek"]} >= {
        (True, "stereo frame"),
        (False, "stereo frame"),
    }
    assert [(r["mode"], r["fraction"]) for r in result["rss"]] == [
        ("frames", 1.0), ("frames", 1.0), ("raw", 1 / 3), ("raw", 1.0),
    ]  # fmt: skip
    assert result["rss"][1]["items"] == 3 * result["rss"][0]["items"] == 30
    assert list(tmp_path.iterdir()) == []  # the generated files are gone


# --------------------------------------------------------------------------------------------
# bench_process
# --------------------------------------------------------------------------------------------


def test_true_box_detector_returns_the_boxes_of_the_image_it_is_given() -> None:
    p = _bench("bench_process")
    a = np.zeros((48, 64, 3), np.uint8)
    b = a.copy()
    b[7, 5] = 1  # on the fingerprint's grid
    det = p.TrueBoxDetector(
        {
            p.fingerprint(a): [BoxAnnotation(3, "bottle", (1.0, 2.0, 11.0, 32.0))],
            p.fingerprint(b): [BoxAnnotation(4, "book", (5, 5, 9, 9)),
                               BoxAnnotation(5, "bottle", (0, 0, 1, 1))],
        }
    )  # fmt: skip
    left, right = det.detect_pair(a, b)
    assert [(d.class_id, d.class_name, d.box) for d in left] == [
        (0, "bottle", (1.0, 2.0, 11.0, 32.0))
    ]
    assert [(d.class_id, d.class_name) for d in right] == [(1, "book"), (0, "bottle")]
    assert det.detect(np.full((48, 64, 3), 9, np.uint8)) == []
    assert (det.calls, det.misses) == (2, 1)


@pytest.mark.slow
def test_bench_process_runs_on_tiny_inputs(tiny: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = _bench("bench_process")
    with Recording(tiny) as rec:
        frames = len(rec.frame_stamps())
    result = p.run(tiny, methods=("analytic",), repeat=1, profile_top=3)
    out = capsys.readouterr().out
    assert "method analytic" in out and "cProfile" in out
    r = result["methods"]["analytic"]
    assert r["frames"] == frames == 10
    # Warm-up (all of a recording this short), the pipelined and the sequential timed runs,
    # the profiled run; with the shipped detector present it runs instead of the stand-in.
    if result["stand_in_detector"]:
        assert result["stand_in"] == {"calls": 4 * frames, "misses": 0}
    else:
        assert result["shipped_detector"] and "stand_in" not in result
        assert len(result["input_size"]) == 2 and "input " in result["detector"]
    assert list(r["stage_ms"]) == list(p.STAGES)
    # The stage breakdown comes from the sequential runs and adds up to their time per pair.
    seq = r["sequential"]
    assert sum(r["stage_ms"].values()) == pytest.approx(seq["ms_per_pair"])
    assert seq["pairs_per_s"] == pytest.approx(frames / seq["wall_s"])
    assert r["outside_network_ms"] == pytest.approx(r["ms_per_pair"] - r["network_ms"])
    assert "pipelined / sequential throughput" in out
    assert "tottime" in result["profile"]["text"]


@pytest.mark.slow
def test_bench_process_takes_the_input_size(tiny: Path) -> None:
    from stereoviz.models.detector import default_model_path

    if not default_model_path().is_file():
        pytest.skip("no shipped detector: the stand-in has no input size")
    p = _bench("bench_process")
    result = p.run(tiny, methods=("analytic",), repeat=1, imgsz=(192, 256), log=lambda *_: None)
    assert result["input_size"] == [192, 256] and "input 192x256" in result["detector"]


# --------------------------------------------------------------------------------------------
# run_all
# --------------------------------------------------------------------------------------------

VIEWER_OUTPUT = """\
recording        tiny.mcap: 15 frames, 1.4 s (ground-truth)
launch              1169 ms to a running server
first frame          821 ms from launch (raw data, server side)
raw +1 steps     median   18.5 ms   p95   53.6 ms   max   62.3 ms   (n=15)  (one frame period apart)
processing       15 frames in 2.5 s (6.00 frames/s)
processed +1     median   14.0 ms   p95   16.8 ms   max   19.6 ms   (n=14)  (one frame period apart)
snapshots        30.1 MB of layers stored in 0.80 MB
"""


def test_table_aligns_the_named_columns_and_right_aligns_the_rest() -> None:
    t = _bench("run_all").table("a | b | c", ["1 | 2 | 3"], "ll")
    assert t == "| a | b | c |\n| --- | --- | ---: |\n| 1 | 2 | 3 |"


def test_parse_viewer_reads_the_printed_figures() -> None:
    d = _bench("run_all").parse_viewer(VIEWER_OUTPUT)
    assert d["recording"] == "tiny.mcap: 15 frames, 1.4 s (ground-truth)"
    assert (d["launch_ms"], d["first_frame_ms"]) == (1169.0, 821.0)
    assert d["processing"] == {"frames": 15, "seconds": 2.5}
    assert d["steps"] == {
        "raw +1 steps": {"median": 18.5, "p95": 53.6, "max": 62.3, "n": 15},
        "processed +1": {"median": 14.0, "p95": 16.8, "max": 19.6, "n": 14},
    }


def test_a_failing_or_hanging_benchmark_is_an_error_not_a_crash(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    r = _bench("run_all")
    (tmp_path / "boom.py").write_text(
        "import sys\nprint('half a table')\nsys.exit('boom: bad input')\n"
    )
    (tmp_path / "hang.py").write_text("import time\ntime.sleep(30)\n")
    (tmp_path / "ok.py").write_text(
        "import json, sys\n"
        "open(sys.argv[sys.argv.index('--json') + 1], 'w').write(json.dumps({'x': 1}))\n"
    )
    monkeypatch.setattr(r, "BENCH", tmp_path)
    ctx = r.Context(quick=True, work=tmp_path, log=lambda s: None)
    failed = r.run_bench(ctx, "boom", "boom.py", [], 60)
    assert (failed.rc, failed.error) == (1, "exit code 1: boom: bad input")
    hung = r.run_bench(ctx, "hang", "hang.py", [], 0.5)
    assert hung.error == "timed out after 0.5 s"
    assert r.run_bench(ctx, "ok", "ok.py", [], 60).data == {"x": 1}

    def broken(ctx: object, area: object) -> None:
        r.bench_or_fail(ctx, area, "boom", "boom.py", [], 60)

    def fine(ctx: object, area: r.Area) -> None:
        area.targets.append(r.Target("Fine", "a figure", "≤ 1 ms", "0.5 ms", "PASS"))

    monkeypatch.setattr(r, "AREA_FUNCS", {"mcap": ("Broken", broken), "costmap": ("Fine", fine)})
    page = tmp_path / "page.md"
    assert r.main(["--only", "mcap,costmap", "--out", str(page)]) == 1
    text = page.read_text()
    assert (
        "| Broken | benchmark failed | | RuntimeError: exit code 1: boom: bad input | **ERROR** |"
        in text
    )
    assert "| Fine | a figure | ≤ 1 ms | 0.5 ms | **PASS** |" in text
    assert "half a table" in text  # the failing benchmark's output is shown
    assert "load average (1, 5, 15 min) | start " in text and "| machine | " in text


@pytest.mark.slow
def test_run_all_quick_runs_the_other_benchmarks(tmp_path: Path) -> None:
    r = _bench("run_all")
    page, figures = tmp_path / "bench.md", tmp_path / "bench.json"
    only = "detection,estimation,costmap,viewer,simulator"
    rc = r.main(["--quick", "--only", only, "--out", str(page), "--json", str(figures)])
    text = page.read_text()
    assert rc == 0, text
    cpu = next(
        ln.split(":", 1)[1].strip()
        for ln in Path("/proc/cpuinfo").read_text().splitlines()
        if ln.startswith("model name")
    )
    assert f"| machine | {cpu}, " in text
    for title in ("## Targets", "## Detection", "## Estimation and cylinders", "## Costmap",
                  "## Viewer", "## Simulator (reference)"):  # fmt: skip
        assert title in text
    assert "ERROR" not in text
    assert "full re-inflation 1000²" in text and "server-side time per timeline step" in text
    areas = {a["key"]: a for a in json.loads(figures.read_text())["areas"]}
    assert all(a["runs"] and a["runs"][0]["data"] for a in areas.values())
    assert {t["status"].split()[0] for a in areas.values() for t in a["targets"]} <= {
        "PASS",
        "MISS",
    }


def test_bench_detector_times_modes_and_input_sizes(tmp_path: Path) -> None:
    import subprocess

    out = tmp_path / "det.json"
    script = REPO / "benchmarks" / "bench_detector.py"
    args = ["--repeat", "2", "--warmup", "1", "--prepost", "0", "--sizes", "288x384,320x416"]
    res = subprocess.run(
        [sys.executable, str(script), *args, "--json", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    figures = json.loads(out.read_text())
    assert set(figures["modes"]) == {"batched", "sequential", "parallel"}
    assert set(figures["sizes"]) == {"288x384", "320x416"}
    assert all(r["total"] > r["inf"] > 0 for r in figures["sizes"].values())
    assert "input sizes, auto mode" in res.stdout
