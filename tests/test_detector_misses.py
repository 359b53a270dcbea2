"""scripts/detector_misses.py: each true box lands in the right bucket, and a run on a shipped
recording accounts for every true box and saves one image per miss."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stereoviz.models.detector_eval import recording_images
from stereoviz.types import Detection

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _benchmarks import REPO, SCRIPTS, load_script  # noqa: E402

DEFAULT = REPO / "recordings" / "default.mcap"
TRUTH = (100.0, 100.0, 140.0, 180.0)


def _det(name: str, score: float, box=TRUTH) -> Detection:
    return Detection(0, name, score, tuple(float(v) for v in box))


@pytest.mark.parametrize(
    ("dets", "expected"),
    [
        ([], "nothing"),
        ([_det("jug", 0.9)], "found"),
        ([_det("book", 0.8), _det("jug", 0.3)], "found"),  # its class counts first
        ([_det("book", 0.8), _det("glass", 0.6), _det("jug", 0.1)], "as book"),  # best other
        ([_det("jug", 0.1)], "under 0.25"),
        ([_det("book", 0.1)], "nothing"),  # another class under the threshold
        ([_det("jug", 0.9, (130, 100, 170, 180))], "nothing"),  # IoU 0.2: elsewhere
        ([_det("jug", 0.9, (104, 100, 144, 180))], "found"),  # IoU 0.82
    ],
)
def test_bucket(dets: list[Detection], expected: str) -> None:
    assert load_script("detector_misses").bucket(TRUTH, dets, "jug", 0.25) == expected


def test_draw_miss_marks_the_true_box_green_and_nearby_detections_red() -> None:
    m = load_script("detector_misses")
    img = np.full((240, 320, 3), 128, np.uint8)
    far = _det("book", 0.9, (250, 10, 300, 40))
    out = m.draw_miss(img, TRUTH, [_det("book", 0.7, (110, 90, 150, 170)), far], "jug 80px")
    assert out.shape == img.shape and out.dtype == np.uint8
    assert tuple(out[140, 100]) == (0, 200, 0)  # BGR green on the true box's left edge
    assert tuple(out[130, 150]) == (0, 0, 255)  # BGR red on the near detection's right edge
    assert (out[10:41, 250:301] == 128).all()  # the far detection is not drawn
    assert (img == 128).all()  # the input is untouched


@pytest.mark.skipif(not DEFAULT.exists(), reason="shipped recording missing")
def test_run_on_the_default_recording_accounts_for_every_box(tmp_path: Path) -> None:
    every = 40
    expected = sum(
        1
        for img in recording_images(DEFAULT, every=every)
        for b, ignored in zip(img.truth, img.ignore, strict=True)
        if b.class_name == "bottle" and not ignored and b.box[3] - b.box[1] >= 20
    )
    assert expected > 0
    cmd = [sys.executable, str(SCRIPTS / "detector_misses.py"), str(DEFAULT), "--class", "bottle",
           "--every", str(every), "--save", str(tmp_path / "misses")]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=REPO).stdout
    assert f"bottle: {expected} true boxes >= 20 px" in out
    buckets = dict(
        (k.strip(), int(n)) for k, n in re.findall(r"^  (\S.*?)\s+(\d+)  median height", out, re.M)
    )
    assert sum(buckets.values()) == expected
    per_object = re.findall(r"^  default\.mcap object \d+: (.*)$", out, re.M)
    assert sum(int(n) for row in per_object for n in re.findall(r" (\d+)(?:,|$)", row)) == expected
    saved = sorted((tmp_path / "misses").glob("default_*_obj*.jpg"))
    assert len(saved) == expected - buckets.get("found", 0)
    assert f"wrote {len(saved)} images" in out


def test_unknown_class_is_a_one_line_usage_error() -> None:
    cmd = [sys.executable, str(SCRIPTS / "detector_misses.py"), str(DEFAULT), "--class", "cat"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 2
    assert "--class: 'cat' is not a class of the model" in r.stderr
