"""``stereoviz view`` as a user runs it: URL on stdout, localhost by default, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fakes  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def run_view(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "stereoviz", "view", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )


@contextmanager
def serving(*args: str, cwd: Path) -> Iterator[tuple[str, subprocess.Popen[str]]]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "stereoviz", "view", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
    )
    try:
        line = proc.stdout.readline()  # type: ignore[union-attr]
        if not line:
            raise AssertionError(f"no URL printed; stderr: {proc.stderr.read()}")  # type: ignore[union-attr]
        yield line, proc
    finally:
        proc.terminate()
        proc.wait(15)


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return fakes.write_recording(tmp_path_factory.mktemp("rec") / "drive.mcap", 5, (64, 48))


def test_serves_on_localhost_and_prints_the_url(recording: Path, tmp_path: Path) -> None:
    with serving(str(recording), "--port", "0", "--export-dir", "exp", cwd=tmp_path) as (line, _):
        assert line.startswith("stereoviz: viewer at http://127.0.0.1:")
        url = line.split(" at ")[1].split()[0]
        html = urllib.request.urlopen(url, timeout=10).read().decode()  # noqa: S310
        assert "<html" in html.lower()


def test_other_hosts_warn(recording: Path, tmp_path: Path) -> None:
    with serving(str(recording), "--host", "0.0.0.0", "--port", "0", cwd=tmp_path) as (line, proc):
        assert "viewer at http://localhost:" in line
        proc.terminate()
        err = proc.communicate(timeout=15)[1]
    assert "stereoviz: warning: binding 0.0.0.0: anyone who can reach this machine" in err


@pytest.mark.skipif(
    not (REPO / "recordings" / "default.mcap").is_file(), reason="shipped recording not generated"
)
def test_no_argument_opens_the_shipped_default(tmp_path: Path) -> None:
    with serving("--port", "0", "--export-dir", "exp", cwd=tmp_path) as (line, _):
        assert line.startswith("stereoviz: viewer at http://127.0.0.1:")


def test_errors_are_one_line(recording: Path, tmp_path: Path) -> None:
    res = run_view(str(tmp_path / "missing.mcap"), cwd=tmp_path)
    assert res.returncode == 1
    assert res.stderr.strip().splitlines() == [
        f"stereoviz: error: {tmp_path / 'missing.mcap'}: no such recording or directory"
    ]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"costmap": {"layer": "global"}}))
    res = run_view(str(recording), "--layout", str(bad), cwd=tmp_path)
    assert res.returncode == 1
    assert "bad.json: field 'costmap.layer': expected one of" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    res = run_view(str(recording), "--port", "70000", cwd=tmp_path)
    assert res.returncode == 1 and "--port: expected 0..65535" in res.stderr
    (tmp_path / "empty").mkdir()
    res = run_view(str(tmp_path / "empty"), cwd=tmp_path)
    assert res.returncode == 1 and "no .mcap recordings in this directory" in res.stderr
    (tmp_path / "broken.mcap").write_bytes(b"not an mcap")
    res = run_view(str(tmp_path / "broken.mcap"), "--port", "0", cwd=tmp_path)
    assert res.returncode == 1 and res.stdout == ""
    assert res.stderr.startswith("stereoviz: error: ") and "not an MCAP file" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    (tmp_path / "notes.txt").write_text("x")
    res = run_view(str(tmp_path / "notes.txt"), cwd=tmp_path)
    assert res.returncode == 1 and "expected an .mcap file or a directory" in res.stderr
