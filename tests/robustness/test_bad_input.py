"""Bad input other than recordings: CLI arguments, models, calibration CSVs and layouts.

Each gives exit code 1 and exactly one line on stderr that names the file and the field (no
traceback), and nothing already written is lost or overwritten half-way: outputs appear only
complete, and a run that fails leaves earlier outputs byte-for-byte as they were.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _synth as Y  # noqa: E402

from stereoviz.cli import main  # noqa: E402
from stereoviz.errors import ConfigError, ModelError, RecordingError  # noqa: E402
from stereoviz.process import export_at, process_recording  # noqa: E402


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("bad_input")
    Y.build(d / "rec.mcap")
    return d


def _onnx(path: Path, *, channels: int = 3, out_shape: tuple[int, ...] = (1, 6, 84)) -> Path:
    """A YOLO-shaped ONNX detector that finds nothing (output zeros + 0 * mean(image))."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    zeros = numpy_helper.from_array(np.zeros(out_shape, np.float32), "c")
    nodes = [
        helper.make_node("Constant", [], ["c"], value=zeros),
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node(
            "Constant", [], ["z"], value=numpy_helper.from_array(np.zeros((), np.float32), "z")
        ),
        helper.make_node("Mul", ["m", "z"], ["m0"]),
        helper.make_node("Add", ["c", "m0"], ["output0"]),
    ]
    graph = helper.make_graph(
        nodes,
        "nothing",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, channels, 64, 64])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(out_shape))],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for k, v in {"names": "{0: 'bottle', 1: 'box'}", "imgsz": "[64, 64]", "task": "detect",
                 "stride": "32"}.items():  # fmt: skip
        prop = model.metadata_props.add()
        prop.key, prop.value = k, v
    onnx.save(model, str(path))
    return path


@pytest.fixture(scope="module")
def detector(work: Path) -> Path:
    return _onnx(work / "nothing.onnx")


def fails(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """Run the CLI; assert exit code 1 and one ``stereoviz: error:`` line; return its text."""
    capsys.readouterr()
    code = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("stereoviz: error: ")]
    assert code == 1, (code, err)
    assert len(errors) == 1 and "Traceback" not in err, err
    return errors[0].removeprefix("stereoviz: error: ")


# --------------------------------------------------------------------------------------------
# CLI arguments
# --------------------------------------------------------------------------------------------

ARGUMENT_CASES = [
    (["--resolution", "0"], r"^--resolution: expected > 0 m/cell, got 0\.0$"),
    (["--resolution", "nan"], r"^--resolution: expected a finite number, got nan$"),
    (
        ["--layers", "lidar,bogus"],
        r"^--layers: expected some of lidar, stereo, fused, diff, "
        r"got 'bogus'$",
    ),  # fmt: skip
    (["--start", "99"], r"^time 99\.0 s: expected 0 … 0\.650 s \(the recording's span\)$"),
    (["--start", "nan"], r"^time nan s: expected 0 … 0\.650 s"),
    (["--start", "0.4", "--end", "0.1"], r"^--end 0\.1 s: expected after --start 0\.4 s$"),
    (["--topic", "lidar"], r"^--topic 'lidar': expected ROLE=TOPIC, e\.g\. lidar=/scan$"),
    (["--topic", "bogus=/x"], r"^--topic 'bogus=/x': unknown role 'bogus'; expected one of "),
    (
        ["--topic", "lidar=/nope"],
        r"rec\.mcap: topic override lidar=/nope: no such topic; "
        r".*/scan \(sensor_msgs/msg/LaserScan, 6 msgs\)",
    ),  # fmt: skip
    (
        ["--min-obstacle-height", "3"],
        r"^--min-obstacle-height 3\.0: expected below "
        r"--max-obstacle-height 2\.0$",
    ),  # fmt: skip
    (["--inflation-radius", "-1"], r"inflation_radius: expected a finite number >= 0, got -1"),
    (["--robot-radius", "-1"], r"robot_radius: expected > 0 m, got -1\.0"),
    (
        ["--cost-scaling-factor", "nan"],
        r"^--cost-scaling-factor: expected a finite number, got nan$",
    ),
]


@pytest.mark.parametrize(("extra", "pattern"), ARGUMENT_CASES)
def test_process_arguments(
    capsys: pytest.CaptureFixture[str], work: Path, detector: Path, extra: list[str], pattern: str
) -> None:
    out = work / "args-out.mcap"
    argv = ["process", str(work / "rec.mcap"), "-o", str(out), "--method", "analytic",
            "--model", str(detector), "--quiet", *extra]  # fmt: skip
    import re

    assert re.search(pattern, fails(capsys, argv))
    assert not out.exists()


def test_the_stand_in_detector_really_runs_the_pipeline(
    capsys: pytest.CaptureFixture[str], work: Path, detector: Path
) -> None:
    # the argument cases above fail for their argument, not for want of a detector
    out = work / "ok.mcap"
    argv = ["process", str(work / "rec.mcap"), "-o", str(out), "--method", "analytic",
            "--model", str(detector), "--quiet"]  # fmt: skip
    assert main(argv) == 0
    assert "6 stereo pairs, 0 object estimates" in capsys.readouterr().out
    assert out.is_file()


@pytest.mark.parametrize(
    ("argv", "pattern"),
    [
        (["process", "{d}/missing.mcap", "-o", "{d}/o.mcap"],
         r"missing\.mcap: no such file; expected an MCAP recording$"),
        (["process", "{d}/picture.png", "-o", "{d}/o.mcap"],
         r"picture\.png: not an MCAP file \(starts with b'\\x89PNG"),
        (["process", "{d}/rec.mcap", "-o", "{d}/rec.mcap"],
         r"rec\.mcap: the output must not be the input recording$"),
        (["process", "{d}/rec.mcap", "-o", "{d}/no/such/dir/o.mcap", "--method", "analytic",
          "--model", "{d}/nothing.onnx", "--quiet"],
         r"o\.mcap: directory .*/no/such/dir does not exist$"),
        (["export", "{d}/rec.mcap", "--at", "-1", "-o", "{d}/exp"],
         r"^time -1\.0 s: expected 0 … 0\.650 s"),
        (["export", "{d}/rec.mcap", "--at", "0.3", "--layer", "fused,nope", "-o", "{d}/exp"],
         r"^--layer: expected one of lidar, stereo, fused, diff, got 'nope'$"),
        (["export", "{d}/rec.mcap", "--at", "0.3", "-o", "{d}/picture.png"],
         r"picture\.png: expected a folder for the exported files, found a file$"),
        (["info", "{d}/missing.mcap"], r"missing\.mcap: no such file"),
        (["info", "{d}/rec.mcap", "--topic", "left_image=/nope"],
         r"topic override left_image=/nope: no such topic"),
        (["view", "{d}/rec.mcap", "--port", "70000"],
         r"^--port: expected 0\.\.65535 \(0: any free port\), found 70000$"),
        (["view", "{d}/picture.png"], r"picture\.png: expected an \.mcap file or a directory$"),
        (["view", "{d}/missing.mcap"], r"missing\.mcap: no such recording or directory$"),
        (["calibrate", "{d}/table.txt", "-o", "{d}/models-out"],
         r"table\.txt: expected a \.csv table or an \.mcap recording; found no such file$"),
        (["calibrate", "{d}/calib-ok.csv", "-o", "{d}/models-out", "--folds", "1"],
         r"^--folds: expected at least 2, found 1$"),
    ],
)  # fmt: skip
def test_bad_paths_and_values(
    capsys: pytest.CaptureFixture[str], work: Path, detector: Path, argv: list[str], pattern: str
) -> None:
    import re

    (work / "picture.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(32))
    (work / "calib-ok.csv").write_text("depth_m,disparity_px\n1.0,10\n2.0,5\n")
    text = fails(capsys, [a.replace("{d}", str(work)) for a in argv])
    assert re.search(pattern, text), text
    assert not (work / "exp").exists() and not (work / "models-out").exists()


# --------------------------------------------------------------------------------------------
# Models
# --------------------------------------------------------------------------------------------


def test_bad_detector_models(capsys: pytest.CaptureFixture[str], work: Path) -> None:
    rec = str(work / "rec.mcap")
    base = ["process", rec, "-o", str(work / "m.mcap"), "--method", "analytic", "--quiet"]
    (work / "garbage.onnx").write_bytes(b"this is not a protobuf")
    cases = {
        "garbage.onnx": r"garbage\.onnx: not a loadable ONNX model \(",
        "missing.onnx": r"^detector model .*missing\.onnx not found$",
        "one-channel.onnx": r"one-channel\.onnx: expected 3 input channels \(RGB\), found 1$",
        "rank2.onnx": r"rank2\.onnx: expected a rank-3 output, found output0 \(1, 6\)",
    }
    _onnx(work / "one-channel.onnx", channels=1)
    _onnx(work / "rank2.onnx", out_shape=(1, 6))
    import re

    for name, pattern in cases.items():
        text = fails(capsys, [*base, "--model", str(work / name)])
        assert re.search(pattern, text), (name, text)
    assert not (work / "m.mcap").exists()


def test_bad_depth_and_size_models(
    capsys: pytest.CaptureFixture[str], work: Path, detector: Path
) -> None:
    import re

    rec = str(work / "rec.mcap")
    base = ["process", rec, "-o", str(work / "m.mcap"), "--model", str(detector), "--quiet"]
    (work / "garbled").mkdir(exist_ok=True)
    (work / "garbled" / "depth_model.json").write_text("{ not json")
    (work / "empty").mkdir(exist_ok=True)
    cases = {
        "garbled": r"garbled/depth_model\.json: not a readable XGBoost model",
        "empty": r"empty/depth_model\.json: depth model file not found$",
        "nothere": r"nothere: model folder not found \(expected depth_model\.json in it\)$",
    }
    for name, pattern in cases.items():
        text = fails(capsys, [*base, "--models", str(work / name)])
        assert re.search(pattern, text), (name, text)


# --------------------------------------------------------------------------------------------
# Calibration CSVs
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("", r"calib\.csv: expected a CSV header row, found an empty file$"),
        ("depth_m,disparity_px\n", r"calib\.csv: expected data rows after the header"),
        ("disparity_px,width_m\n5,0.2\n", r"calib\.csv: expected column\(s\) depth_m; found "
                                          r"disparity_px, width_m$"),
        ("depth_m,disparity_px\n1.0,10\n2.0,abc\n",
         r"calib\.csv:3: column 'disparity_px': expected a number, found 'abc'$"),
        ("depth_m,disparity_px\n-1,5\n", r"calib\.csv:2: column 'depth_m': expected > 0 m, "
                                         r"found -1$"),
        ("depth_m,disparity_px\nnan,5\n", r"calib\.csv:2: column 'depth_m'"),
    ],
)  # fmt: skip
def test_bad_calibration_csvs(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, text: str, pattern: str
) -> None:
    import re

    csv = tmp_path / "calib.csv"
    csv.write_text(text)
    models = tmp_path / "models"
    models.mkdir()
    (models / "depth_model.json").write_text('{"earlier": "model"}')
    line = fails(capsys, ["calibrate", str(csv), "-o", str(models)])
    assert re.search(pattern, line), line
    # the models fitted earlier are still there, untouched
    assert (models / "depth_model.json").read_text() == '{"earlier": "model"}'
    assert sorted(p.name for p in models.iterdir()) == ["depth_model.json"]


# --------------------------------------------------------------------------------------------
# Layouts
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("content", "pattern"),
    [
        (None, r"layout\.json: layout file not found$"),
        ("{ nope", r"layout\.json: not valid JSON at line 1 column 3: "),
        ('"just a string"', r"layout\.json: field '\(top level\)': expected a JSON object"),
        ({"version": 1, "bogus": 1}, r"layout\.json: unknown field 'bogus'; expected one of "),
        ({"version": 1, "costmap": {"opacity": "high"}},
         r"layout\.json: field 'costmap\.opacity': expected a number in \[0, 1\], "
         r"found \"high\"$"),
        ({"version": 1, "costmap": {"inflation_radius": -3}},
         r"layout\.json: field 'costmap\.inflation_radius': expected a number in"),
        ({"version": 1, "layers": {"lidar": "yes"}},
         r"layout\.json: field 'layers\.lidar': expected true or false, found \"yes\"$"),
    ],
)  # fmt: skip
def test_bad_layouts(
    capsys: pytest.CaptureFixture[str], work: Path, tmp_path: Path, content, pattern: str
) -> None:  # noqa: ANN001
    import re

    layout = tmp_path / "layout.json"
    if content is not None:
        layout.write_text(content if isinstance(content, str) else json.dumps(content))
    # refused before any server starts (a valid layout would open the viewer)
    line = fails(capsys, ["view", str(work / "rec.mcap"), "--layout", str(layout)])
    assert re.search(pattern, line), line


# --------------------------------------------------------------------------------------------
# Atomic outputs: a failing run leaves what was there before
# --------------------------------------------------------------------------------------------


class FailsAt:
    """Detector stand-in that raises ``error`` at its ``n``-th pair (mid-recording)."""

    def __init__(self, n: int, error: BaseException) -> None:
        self.n, self.error, self.calls = n, error, 0

    def detect_pair(self, left: np.ndarray, right: np.ndarray) -> tuple[list, list]:
        self.calls += 1
        if self.calls == self.n:
            raise self.error
        return [], []


def _siblings(path: Path) -> list[str]:
    return sorted(p.name for p in path.parent.iterdir())


@pytest.mark.parametrize(
    "error", [ModelError("detector: out of memory"), KeyboardInterrupt(), RuntimeError("bug")]
)
def test_a_process_run_that_fails_midway_leaves_the_old_output(
    tmp_path: Path, work: Path, error: BaseException
) -> None:
    out = tmp_path / "out.mcap"
    process_recording(work / "rec.mcap", out, detector=Y.TwoBoxes(), method="analytic",
                      progress=False)  # fmt: skip
    before = out.read_bytes()
    detector = FailsAt(4, error)
    with pytest.raises(type(error)):
        process_recording(work / "rec.mcap", out, detector=detector, method="analytic",
                          progress=False)  # fmt: skip
    assert detector.calls == 4  # it failed with three frames already written …
    assert out.read_bytes() == before  # … and yet the earlier output is intact
    assert _siblings(out) == ["out.mcap"]  # no temporary file left behind


def test_an_interrupted_cli_process_exits_130_and_keeps_the_old_output(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, work: Path, monkeypatch
) -> None:  # noqa: ANN001
    import stereoviz.process as P

    out = tmp_path / "out.mcap"
    out.write_bytes(b"an earlier run's output")
    original = P.build_processor

    def interrupted(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        processor, timeline = original(
            *args, **{**kwargs, "detector": FailsAt(2, KeyboardInterrupt())}
        )
        return processor, timeline

    monkeypatch.setattr(P, "build_processor", interrupted)
    code = main(["process", str(work / "rec.mcap"), "-o", str(out), "--method", "analytic",
                 "--quiet"])  # fmt: skip
    assert code == 130 and "stereoviz: interrupted" in capsys.readouterr().err
    assert out.read_bytes() == b"an earlier run's output"
    assert _siblings(out) == ["out.mcap"]


def test_a_failing_export_leaves_the_earlier_export(tmp_path: Path, work: Path) -> None:
    out = tmp_path / "exp"
    files = export_at(work / "rec.mcap", 0.45, out, layer_names=("lidar", "fused"),
                      detector=Y.TwoBoxes(), method="analytic", progress=False)  # fmt: skip
    assert len(files) == 2
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert len(before) == 14  # 7 files per layer, all complete
    for bad in (
        {"at_s": math.nan},
        {"at_s": 0.45, "layer_names": ("fused", "bogus")},
        {"at_s": 0.45, "detector": FailsAt(3, ModelError("detector died"))},
    ):
        with pytest.raises((ConfigError, ModelError, RecordingError)):
            export_at(work / "rec.mcap", bad.pop("at_s"), out,
                      **{"detector": Y.TwoBoxes(), "method": "analytic", "progress": False,
                         **bad})  # fmt: skip
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_failed_export_creates_no_empty_folder(tmp_path: Path, work: Path) -> None:
    out = tmp_path / "never"
    with pytest.raises(ConfigError, match=r"--at 0\.0: no stereo frame|time"):
        export_at(work / "rec.mcap", 99.0, out, detector=Y.TwoBoxes(), method="analytic",
                  progress=False)  # fmt: skip
    assert not out.exists()
