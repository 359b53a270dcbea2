"""Training datasets: YOLO folder layout and labels, calibration table physics, determinism."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from stereoviz.errors import ConfigError
from stereoviz.sim.catalog import CLASS_NAMES
from stereoviz.sim.datasets import (
    CALIBRATION_COLUMNS,
    make_calibration_table,
    make_detector_dataset,
)
from stereoviz.sim.rig import CalibrationError

pytestmark = pytest.mark.slow
CYLINDERS = ("bottle", "jug", "glass")


def test_detector_dataset_layout_labels_and_determinism(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    kw = dict(seed=4, val_fraction=0.34, image_size=(192, 144), min_visible_px=4)
    rep = make_detector_dataset(a, 3, **kw)
    make_detector_dataset(b, 3, **kw)
    assert rep.count == 3
    assert sorted(p.name for p in (a / "images" / "train").iterdir()) == [
        "000000.jpg",
        "000001.jpg",
    ]
    assert [p.name for p in (a / "labels" / "val").iterdir()] == ["000002.txt"]
    yaml = (a / "data.yaml").read_text()
    assert "train: images/train" in yaml and "val: images/val" in yaml
    for i, name in enumerate(CLASS_NAMES):
        assert f"  {i}: {name}\n" in yaml
    lines = []
    for split in ("train", "val"):
        for p in sorted((a / "labels" / split).iterdir()):
            lines += p.read_text().splitlines()
            other = b / "labels" / split / p.name
            assert p.read_text() == other.read_text()  # same seed, same labels
            img = a / "images" / split / (p.stem + ".jpg")
            assert img.read_bytes() == (b / "images" / split / img.name).read_bytes()
    assert lines, "generated views should contain labelled objects"
    for line in lines:
        c, cx, cy, w, h = line.split()
        assert 0 <= int(c) < len(CLASS_NAMES)
        assert all(0.0 <= float(v) <= 1.0 for v in (cx, cy, w, h))
        assert float(w) > 0 and float(h) > 0
    meta = json.loads((a / "dataset.json").read_text())
    assert meta["count"] == 3 and sum(meta["instances"].values()) == len(lines)
    with pytest.raises(ConfigError, match=r"expected an empty or new folder"):
        make_detector_dataset(a, 1)


def test_detector_dataset_shards_and_resume_equal_one_run(tmp_path):
    kw = dict(seed=2, val_fraction=0.2, image_size=(160, 120), min_visible_px=4, views_per_world=2)
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    make_detector_dataset(whole, 5, **kw)
    first = make_detector_dataset(parts, 5, shard=(1, 2), resume=True, **kw)
    assert sorted(p.name for p in (parts / "labels" / "train").iterdir()) == [
        "000001.txt",
        "000003.txt",
    ]
    # An interrupted image (its jpg written, its label not) is rendered again on resume.
    (parts / "labels" / "train" / "000003.txt").unlink()
    (parts / "images" / "train" / "000003.jpg").write_bytes(b"partial")
    make_detector_dataset(parts, 5, shard=(0, 2), resume=True, **kw)
    rep = make_detector_dataset(parts, 5, resume=True, **kw)
    for split in ("images/train", "images/val", "labels/train", "labels/val"):
        names = sorted(p.name for p in (whole / split).iterdir())
        assert names == sorted(p.name for p in (parts / split).iterdir())
        for n in names:
            assert (whole / split / n).read_bytes() == (parts / split / n).read_bytes(), n
    assert rep.instances == json.loads((whole / "dataset.json").read_text())["instances"]
    assert sum(first.instances.values()) <= sum(rep.instances.values())
    with pytest.raises(ConfigError, match=r"--shard: expected K/N"):
        make_detector_dataset(parts, 5, shard=(2, 2))


def test_detector_dataset_records_its_variety_and_resume_keeps_it(tmp_path):
    kw = dict(val_fraction=0.0, image_size=(160, 120), min_visible_px=4, views_per_world=1)
    one, two = tmp_path / "one", tmp_path / "two"
    make_detector_dataset(one, 2, seed=3, variety=1, **kw)
    make_detector_dataset(two, 2, seed=3, **kw)  # the default: variety 2
    assert json.loads((one / "dataset.json").read_text())["variety"] == 1
    assert json.loads((two / "dataset.json").read_text())["variety"] == 2
    assert "--seed 3 --variety 2" in (two / "data.yaml").read_text()
    img = "images/train/000000.jpg"
    assert (one / img).read_bytes() != (two / img).read_bytes()  # other worlds
    with pytest.raises(ConfigError, match=r"dataset\.json: --resume expected --seed 3 --variety 1"):
        make_detector_dataset(two, 3, seed=3, variety=1, resume=True, **kw)
    with pytest.raises(ConfigError, match=r"expected --seed 4 --variety 2, the folder's images "):
        make_detector_dataset(two, 3, seed=4, resume=True, **kw)
    assert not (two / "labels" / "train" / "000002.txt").exists()  # nothing written
    rep = make_detector_dataset(two, 3, seed=3, resume=True, **kw)
    assert rep.count == 3 and (two / "labels" / "train" / "000002.txt").exists()
    # a folder from before varieties (no "variety" key) holds variety 1
    meta = json.loads((one / "dataset.json").read_text())
    del meta["variety"]
    (one / "dataset.json").write_text(json.dumps(meta))
    make_detector_dataset(one, 2, seed=3, variety=1, resume=True, **kw)
    with pytest.raises(ConfigError, match=r"--variety: expected one of \(1, 2, 3\); found 0"):
        make_detector_dataset(tmp_path / "x", 1, variety=0)


def test_calibration_table_obeys_f_b_over_z(tmp_path):
    out = tmp_path / "cal.csv"
    rep = make_calibration_table(out, 4, seed=2, calibration=CalibrationError.none(0.2))
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == CALIBRATION_COLUMNS
    assert len(rows) == rep.count > 0
    depths = np.array([float(r["depth_m"]) for r in rows])
    assert depths.min() >= 0.25 and depths.max() <= 12.5
    for r in rows:
        assert float(r["box_w_px"]) == float(r["left_x2"]) - float(r["left_x1"])
    # a cylinder's silhouette edges lie at about its centre depth: on an exact rig Eq. 1 on the
    # true boxes gives D = f·B / Z to the pixel
    clean = [
        r
        for r in rows
        if r["truncated"] == "0"
        and float(r["occlusion"]) < 0.05
        and float(r["occlusion_right"]) < 0.05
        and r["class_name"] in CYLINDERS
    ]
    assert clean
    for r in clean:
        z = float(r["depth_m"])
        assert float(r["disparity_px"]) == pytest.approx(460 * 0.2 / z, abs=1.5)
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["recorded_rig"]["baseline_m"] == 0.2 and meta["rows"] == len(rows)


def test_calibration_table_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"expected a \.csv file"):
        make_calibration_table(tmp_path / "x.txt", 1)
    with pytest.raises(ConfigError, match=r"--count: expected >= 1; found 0"):
        make_calibration_table(tmp_path / "x.csv", 0)
