"""The command line's contract: instant help, one-line errors, exit codes."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import run_cli  # noqa: E402

from stereoviz.cli import _available_commands  # noqa: E402


def test_top_level_help_lists_commands() -> None:
    res = run_cli("--help")
    assert res.returncode == 0
    for name, _ in _available_commands():
        assert name in res.stdout


@pytest.mark.parametrize("name", [n for n, _ in _available_commands()])
def test_every_subcommand_has_help(name: str) -> None:
    res = run_cli(name, "--help")
    assert res.returncode == 0, res.stderr
    assert "usage: stereoviz " + name in res.stdout


def test_no_command_prints_help_and_exits_2() -> None:
    res = run_cli()
    assert res.returncode == 2
    assert "usage:" in res.stdout


def test_unknown_option_is_one_line_error_exit_1() -> None:
    res = run_cli("--no-such-flag")
    assert res.returncode == 1
    assert res.stderr.count("\n") == 1
    assert res.stderr.startswith("stereoviz: error: unrecognized arguments: --no-such-flag")


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["detect", "--conf", "high", "x.jpg"], "stereoviz detect: error: argument --conf"),
        (["process", "nope.mcap"], "stereoviz process: error: the following arguments"),
        (["simulate", "--shard", "3/2", "-o", "x"], "stereoviz simulate: error: argument --shard"),
        (["info", "--bogus", "x.mcap"], "stereoviz: error: unrecognized arguments: --bogus"),
        (["no-such-command"], "stereoviz: error: argument COMMAND: invalid choice"),
        (
            ["export", "x.mcap", "--at", "1", "-o", "d", "--detector-mode", "fast"],
            "stereoviz export: error: argument --detector-mode: invalid choice: 'fast'",
        ),
    ],
)
def test_bad_arguments_give_one_line_naming_the_argument(args: list[str], expected: str) -> None:
    res = run_cli(*args)
    assert res.returncode == 1, res.stderr
    assert res.stderr.startswith(expected), res.stderr
    assert res.stderr.count("\n") == 1, res.stderr
    assert "--help" in res.stderr


@pytest.mark.parametrize(
    ("flag", "expected"),
    [
        ("--model", "stereoviz: error: --model {}: expected an ONNX model file, found nothing"),
        ("--models", "stereoviz: error: --models {}: expected a folder of depth/size models"),
    ],
)
def test_view_checks_model_paths_before_starting(tmp_path, flag: str, expected: str) -> None:
    missing = tmp_path / "missing"
    res = run_cli("view", flag, str(missing), "--port", "0")
    assert res.returncode == 1, res.stderr
    assert res.stderr.startswith(expected.format(missing)), res.stderr
    assert res.stderr.count("\n") == 1


@pytest.mark.parametrize("command", [["process", "x.mcap", "-o", "y.mcap"], ["view"]])
def test_imgsz_with_three_numbers_is_one_line(command: list[str]) -> None:
    res = run_cli(*command, "--imgsz", "288", "384", "3")
    assert res.returncode == 1, res.stderr
    assert res.stderr == "stereoviz: error: --imgsz takes N or H W, found 3 numbers\n"
