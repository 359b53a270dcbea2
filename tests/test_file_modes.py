"""Files stereoviz writes atomically get the mode a plain ``open()`` would give them (0666 less
the umask), not ``tempfile.mkstemp``'s 0600: a costmap exported for a map_server that runs as
another user, or a model copied to a robot, must be readable there."""

from __future__ import annotations

import contextlib
import os
import stat
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import onnx
import pytest

from stereoviz.files import current_umask, mkstemp_beside

TINY = Path(__file__).resolve().parent / "models" / "fixtures" / "ultralytics_tiny_dynamic.onnx"


@contextlib.contextmanager
def umask(mask: int) -> Iterator[None]:
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002, 0o027])
def test_current_umask_reads_the_process_umask(mask):
    with umask(mask):
        assert current_umask() == mask


@pytest.mark.parametrize(("mask", "expected"), [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_temporary_file_has_the_mode_open_would_give(tmp_path, mask, expected):
    with umask(mask):
        fd, tmp = mkstemp_beside(tmp_path / "map.pgm", suffix=".tmp.pgm")
        os.close(fd)
        with open(tmp_path / "plain", "w"):
            pass
    assert tmp.parent == tmp_path and tmp.name.startswith(".map.pgm.") and tmp.name.endswith(".pgm")
    assert mode(tmp) == expected == mode(tmp_path / "plain")


def test_a_missing_folder_raises_and_leaves_nothing(tmp_path):
    with pytest.raises(FileNotFoundError):
        mkstemp_beside(tmp_path / "nope" / "map.pgm")
    assert list(tmp_path.iterdir()) == []


def test_exported_costmap_files_are_world_readable(tmp_path):
    from stereoviz.io.export import export_snapshot, write_cloud_ply
    from stereoviz.pipeline.costmap import GridSpec
    from stereoviz.pipeline.inflation import InflationParams, inflate

    costs = np.zeros((20, 30), np.uint8)
    costs[10, 5] = 254
    with umask(0o022):
        export_snapshot(
            tmp_path, "fused", inflate(costs, 0.05), GridSpec(0.05, 30, 20, 1.0, 2.0),
            InflationParams(), 7,
        )  # fmt: skip
        write_cloud_ply(tmp_path / "cloud.ply", np.zeros((4, 3)))
    written = sorted(tmp_path.iterdir())
    assert len(written) == 8  # yaml, pgm, raw yaml, raw pgm, png, npy, json, ply
    assert {p.name: mode(p) for p in written} == {p.name: 0o644 for p in written}


def test_layouts_models_and_recordings_get_the_same_mode(tmp_path):
    from stereoviz.io.mcap_writer import RecordingWriter
    from stereoviz.models.quantize import save_detector
    from stereoviz.models.regressor import DepthModel
    from stereoviz.pipeline.stereo import StereoRig
    from stereoviz.ui.paths import atomic_write_bytes

    z = np.linspace(0.5, 8.0, 60)
    rig = StereoRig(460.0, 460.0, 320.0, 240.0, 0.2, 640, 480)
    with umask(0o027):
        atomic_write_bytes(tmp_path / "layout.json", b"{}")
        DepthModel(rig, num_rounds=5).fit(92.0 / z, z).save(tmp_path / "depth_model.json")
        save_detector(onnx.load(str(TINY)), tmp_path / "detector.onnx", "copied")
        with RecordingWriter(tmp_path / "rec.mcap"):
            pass
    written = {p.name: mode(p) for p in tmp_path.iterdir()}
    assert written == dict.fromkeys(
        ["layout.json", "depth_model.json", "detector.onnx", "rec.mcap"], 0o640
    )
