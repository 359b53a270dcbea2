"""``stereoviz simulate`` through the real CLI."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from stereoviz.cli import main


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "stereoviz", "simulate", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_list_worlds():
    r = _run("--list-worlds")
    assert r.returncode == 0
    names = [line.split(":")[0] for line in r.stdout.splitlines()]
    assert names[:1] == ["default"] or "default" in names
    assert any("held out" in line for line in r.stdout.splitlines())


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["default"], "simulate: expected -o/--output; found none"),
        (["-o", "x.mcap"], "simulate: expected a WORLD (shipped name or .json) or --dataset"),
        (["nowhere", "-o", "x.mcap"], "world 'nowhere': expected a shipped world"),
        (["default", "-o", "x.bag"], "simulate -o: expected a .mcap file; found 'x.bag'"),
        (["default", "-o", "x.mcap", "--duration", "0"], "duration: expected 0.1…3600 s"),
        (["default", "--dataset", "detector", "-o", "d"], "simulate --dataset: expected no world"),
    ],
)
def test_errors_are_one_line(args, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", *args]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("stereoviz: error: ") and message in err


@pytest.mark.slow
def test_simulate_a_tiny_world_from_a_file(tmp_path):
    world = {
        "name": "tiny",
        "room": {"size": [4, 3]},
        "floor": {"material": "concrete", "color": [0.5, 0.5, 0.5]},
        "objects": [{"class": "jug", "position": [1.0, 0.0]}],
        "path": {"waypoints": [[-1, 0], [0, 0]]},
    }
    wf = tmp_path / "tiny.json"
    wf.write_text(json.dumps(world))
    out = tmp_path / "tiny.mcap"
    r = _run(
        str(wf),
        "-o",
        str(out),
        "--duration",
        "0.15",
        "--seed",
        "1",
        "--no-shadows",
        "--jpeg-quality",
        "60",
        "--no-calib-error",
    )
    assert r.returncode == 0, r.stderr
    assert out.is_file() and "wrote" in r.stdout and "2 stereo frames" in r.stdout
    assert "simulate: 2/2 (100%)" in r.stderr  # progress line

    from stereoviz.io.mcap_reader import Recording

    with Recording(out) as rec:
        frames = list(rec.frames())
        assert len(frames) == 2
        assert [g.class_name for g in rec.ground_truth()] == ["jug"]


@pytest.mark.slow
def test_detector_dataset_variety_flag(tmp_path, capsys):
    out = tmp_path / "ds"
    args = ["simulate", "--dataset", "detector", "-o", str(out), "--count", "1"]
    assert main([*args, "--variety", "1"]) == 0
    assert json.loads((out / "dataset.json").read_text())["variety"] == 1
    assert "wrote" in capsys.readouterr().out
    assert main([*args, "--resume"]) == 1  # the default, variety 2, into a variety-1 folder
    err = capsys.readouterr().err
    assert "--resume expected --seed 0 --variety 2" in err and err.count("\n") == 1
    with pytest.raises(SystemExit):
        main([*args, "--variety", "4"])
    assert "invalid choice: 4" in capsys.readouterr().err


def test_variety_choices_are_the_generators_versions():
    from stereoviz.cli import build_parser
    from stereoviz.sim.procedural import VARIETIES

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    simulate = sub.choices["simulate"]
    flag = next(a for a in simulate._actions if "--variety" in a.option_strings)
    assert tuple(flag.choices) == VARIETIES
