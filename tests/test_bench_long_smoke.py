"""``benchmarks/bench_long.py --quick`` runs end to end and prints every table with the rows it
promises (no figure is asserted: they depend on the machine). The pieces its figures rest on
are checked exactly: the prefix recordings' lengths and stamps, the flatness verdict.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO / "recordings" / "default.mcap"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _benchmarks import load_benchmark  # noqa: E402

pytestmark = pytest.mark.skipif(not DEFAULT.exists(), reason="shipped recording missing")


def _bench() -> ModuleType:
    return load_benchmark("bench_long")


def test_prefix_recordings_are_whole_copies_with_shifted_stamps(tmp_path: Path) -> None:
    from stereoviz.io.mcap_reader import Recording

    rows = _bench().build_recordings(1.0, tmp_path)
    assert [r["minutes"] for r in rows] == [1.0]
    (row,) = rows
    with Recording(DEFAULT) as src:
        span_ns = src.end_ns - src.start_ns
        n_src = len(src.frame_stamps())
    period_ns = (-(-span_ns // 1_000_000_000) + 1) * 1_000_000_000  # 22 s → 23 s
    assert row["copies"] == 3  # 3 x 23 s is the first whole number of copies >= 60 s
    with Recording(Path(row["path"])) as rec:
        stamps = rec.frame_stamps()
        assert rec.end_ns - rec.start_ns == 2 * period_ns + span_ns
        assert row["duration_s"] == pytest.approx((2 * period_ns + span_ns) / 1e9)
        assert len(stamps) == 3 * n_src
        # Copy k's frames are copy 0's, k periods later (header stamps, not only log times).
        assert stamps[2 * n_src + 5] - stamps[5] == 2 * period_ns
        # /tf shifted too: the robot is where it was at the same point of the first copy.
        tf = rec.tf_buffer()
        np.testing.assert_allclose(
            tf.lookup("odom", "base_link", stamps[n_src + 7]),
            tf.lookup("odom", "base_link", stamps[7]),
            atol=1e-9,
        )


def test_flatness_verdict() -> None:
    flat = _bench().flat
    assert flat({"peak_mb": 200.0}, {"peak_mb": 231.9})  # within 32 MiB
    assert not flat({"peak_mb": 200.0}, {"peak_mb": 232.1})
    assert flat({"peak_mb": 1000.0}, {"peak_mb": 1099.0})  # within 10 %
    assert not flat({"peak_mb": 1000.0}, {"peak_mb": 1101.0})


@pytest.mark.slow
def test_quick_run_prints_every_table(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "bench_long.py"), "--quick",
         "--workdir", str(tmp_path), "--json", str(tmp_path / "long.json")],
        capture_output=True, text=True, check=False, timeout=900, cwd=REPO,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    text = out.stdout
    assert "bench_long: 2 minutes from default.mcap; process the first 3 s of each" in text
    for name in ("long_1min.mcap", "long_2min.mcap"):
        assert re.search(rf"^{name}\s+[\d.]+\s+\d+\s+\d+\s+\d+\s+[\d.]+$", text, re.M), name
        # process: 3 s of 10 Hz pairs each, and a peak RSS
        assert re.search(rf"^{name}\s+3\s+30\s+[\d.]+\s+[\d.]+\s+\d+", text, re.M), name
        # viewer: frames, open s, three seeks, step and random-seek medians and p95s, peak
        assert re.search(rf"^{name}\s+\d+(\s+[\d.]+){{9}}$", text, re.M), name
    assert re.search(r"long_2min\.mcap peaks [+-][\d.]+ MiB vs long_1min\.mcap \((flat|GROWS)\)",
                     text)  # fmt: skip
    assert "Viewer source with the shipped pipeline on long_2min.mcap:" in text
    for store in ("perceptions", "annotated images", "lidar points", "obstacle snapshots",
                  "inflated layers", "decoded frames"):  # fmt: skip
        assert re.search(rf"^{store}\s+\d+\s+[\d.]+", text, re.M), store
    assert "stores that grow:" in text
    import json

    result = json.loads((tmp_path / "long.json").read_text())
    assert [r["frames"] for r in result["process"]] == [30, 30]
    from stereoviz.io.mcap_reader import Recording

    with Recording(DEFAULT) as src:
        n_src = len(src.frame_stamps())
    assert [r["frames"] for r in result["viewer"]] == [3 * n_src, 6 * n_src]
    assert list(tmp_path.glob("bench_long_*")) == []  # the recordings were removed
