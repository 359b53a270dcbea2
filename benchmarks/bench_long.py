"""Long recordings: a generated 30-minute recording through ``stereoviz process`` and the viewer.

    .venv/bin/python benchmarks/bench_long.py [--minutes 30] [--process-s S] [--frames 600]
        [--workdir DIR] [--json OUT.json]
    .venv/bin/python benchmarks/bench_long.py --quick      # 2 minutes, short runs: CI smoke

The recording is built without the renderer: the shipped ``recordings/default.mcap`` (22 s) is
repeated end to end by :func:`bench_mcap.write_long_recording` (raw copies through
``RecordingWriter.write_raw``; log, publish and header stamps shifted, every ``/tf`` transform
too; ``/tf_static`` and the 1 Hz object truth once). The robot drives the same loop again each
copy. Prefixes — the first 1, 5 and N minutes — are written as recordings of their own (the same
copies), so both what grows with the file (the reader's index, TF, the frame-stamp pass) and
what grows with the frames processed would show. Every measurement runs in a fresh child
process. Tables:

* **recordings**: minutes, copies, messages, MB, seconds to write.
* **process**: ``stereoviz process PREFIX -o OUT --quiet`` per prefix (``--process-s S``: only
  its first S seconds, ``--end S``): frames processed, wall seconds, pairs/s, the peak RSS (the
  child's ``ru_maxrss`` from ``wait4``; ``VmHWM`` read from ``/proc/<pid>/status`` while it ran
  agrees to a sample) and the RSS at 25 / 50 / 75 % of the run. Flat: the longest prefix peaks
  within 10 % (and 32 MiB) of the 1-minute one.
* **viewer (raw)**: :class:`stereoviz.ui.source.RecordingSource` — what the viewer reads frames
  through — on each prefix: opening (frame-stamp pass, TF, robot path), a seek to the first,
  middle and last frame (first visit: read + decode), ``+1 frame`` steps from a quarter in
  with the next frame prefetched and a 10 Hz pause between them, as playback does (median, p95),
  random seeks (median, p95), peak RSS.
* **viewer (processing)**: the same source with the shipped pipeline on the longest prefix,
  stopped after ``--frames`` frames: what each store holds (``memory_report()``), the bytes
  per processed frame of the stores that grow, the projection to every frame, and peak RSS.

Figures depend on the machine and its load; no assertions.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

SOURCE = REPO / "recordings" / "default.mcap"
PREFIX_MINUTES = (1.0, 5.0)
FLAT_TOLERANCE = 0.10
FLAT_SLACK_MB = 32.0
MB = 2**20


def _vm_kb(pid: int | str, field: str) -> float:
    """``field`` (``VmRSS``, ``VmHWM``) of ``/proc/<pid>/status`` in kB; NaN when gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return float(line.split()[1])
    except OSError:
        pass
    return float("nan")


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))] if s else float("nan")


# --------------------------------------------------------------------------------------------
# Recordings
# --------------------------------------------------------------------------------------------


def build_recordings(minutes: float, workdir: Path, source: Path = SOURCE) -> list[dict[str, Any]]:
    """The prefix recordings (1, 5 and ``minutes`` minutes, those not longer than it)."""
    from bench_mcap import write_long_recording

    from stereoviz.io.mcap_reader import Recording

    with Recording(source) as rec:
        period_s = math.ceil((rec.end_ns - rec.start_ns) / 1e9) + 1  # as write_long_recording
    wanted = sorted({m for m in PREFIX_MINUTES if m < minutes} | {minutes})
    rows = []
    for m in wanted:
        copies = max(1, math.ceil(m * 60.0 / period_s))
        path = workdir / f"long_{m:g}min.mcap"
        made = write_long_recording(source, path, copies)
        with Recording(path) as rec:
            duration = (rec.end_ns - rec.start_ns) / 1e9
        rows.append(
            {
                "minutes": m,
                "path": str(path),
                "copies": copies,
                "duration_s": duration,
                "messages": made.messages,
                "size_mb": made.size_bytes / 1e6,
                "seconds": made.seconds,
            }
        )
    return rows


# --------------------------------------------------------------------------------------------
# process, in a child
# --------------------------------------------------------------------------------------------


def run_process(path: Path, out: Path, end_s: float | None) -> dict[str, Any]:
    """``stereoviz process`` on ``path`` in a child; its peak RSS and an RSS trace."""
    cmd = [sys.executable, "-m", "stereoviz", "process", str(path), "-o", str(out), "--quiet"]
    if end_s is not None:
        cmd += ["--end", f"{end_s:g}"]
    with tempfile.TemporaryFile("w+") as log:
        t0 = time.perf_counter()
        child = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=REPO)
        trace: list[tuple[float, float]] = []
        hwm = 0.0
        while True:
            # wait4 (not Popen.poll) so the child's own rusage comes back when it exits.
            pid, status, usage = os.wait4(child.pid, os.WNOHANG)
            if pid:
                break
            rss, peak = _vm_kb(child.pid, "VmRSS"), _vm_kb(child.pid, "VmHWM")
            if not math.isnan(rss):
                trace.append((time.perf_counter() - t0, rss / 1024))
                hwm = max(hwm, peak / 1024)
            time.sleep(0.2)
        child.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - t0
        log.seek(0)
        text = log.read()
    out.unlink(missing_ok=True)
    if child.returncode != 0:
        raise RuntimeError(f"process on {path.name} failed: {text.strip()[-600:]}")
    frames = next(
        (int(line.split()[0]) for line in text.splitlines() if " stereo pairs" in line), 0
    )
    at = {}
    for q in (0.25, 0.5, 0.75):
        before = [rss for t, rss in trace if t <= q * wall]
        at[f"rss_{int(q * 100)}_mb"] = before[-1] if before else float("nan")
    return {
        "file": path.name,
        "end_s": end_s,
        "frames": frames,
        "seconds": wall,
        "pairs_per_s": frames / wall if wall > 0 else 0.0,
        "peak_mb": usage.ru_maxrss / 1024,  # kB on Linux
        "sampled_hwm_mb": hwm,
        **at,
    }


def flat(first: dict[str, Any], last: dict[str, Any]) -> bool:
    growth = last["peak_mb"] - first["peak_mb"]
    return growth <= max(FLAT_TOLERANCE * first["peak_mb"], FLAT_SLACK_MB)


# --------------------------------------------------------------------------------------------
# The viewer's source, in a child
# --------------------------------------------------------------------------------------------


def viewer_child(path: Path, steps: int, seeks: int) -> dict[str, Any]:
    """Raw responsiveness of ``RecordingSource`` on ``path`` (run in a fresh process)."""
    from stereoviz.io.mcap_reader import Recording
    from stereoviz.ui.source import RecordingSource

    t0 = time.perf_counter()
    src = RecordingSource(path, lambda p: Recording(p))
    open_s = time.perf_counter() - t0
    try:
        n = src.n_frames
        seek_ms = {}
        for name, i in (("start", 0), ("middle", n // 2), ("end", n - 1)):
            t = time.perf_counter()
            src.view(i)
            seek_ms[name] = (time.perf_counter() - t) * 1e3
        step_ms = []
        first = n // 4
        src.view(first)
        for i in range(first + 1, min(n, first + 1 + steps)):
            src.prefetch(i)  # what show() asks for after drawing the previous frame
            time.sleep(0.1)  # 10 Hz playback: the prefetch has a frame period to work
            t = time.perf_counter()
            src.view(i)
            step_ms.append((time.perf_counter() - t) * 1e3)
        rng = random.Random(0)
        random_ms = []
        for i in rng.sample(range(n), min(seeks, n)):
            t = time.perf_counter()
            src.view(i)
            random_ms.append((time.perf_counter() - t) * 1e3)
    finally:
        src.close()
    return {
        "file": path.name,
        "frames": n,
        "open_s": open_s,
        "seek_ms": seek_ms,
        "step_median_ms": statistics.median(step_ms) if step_ms else float("nan"),
        "step_p95_ms": _pct(step_ms, 0.95),
        "random_median_ms": statistics.median(random_ms) if random_ms else float("nan"),
        "random_p95_ms": _pct(random_ms, 0.95),
        "peak_mb": _vm_kb("self", "VmHWM") / 1024,
    }


def viewer_processing_child(path: Path, frames: int) -> dict[str, Any]:
    """``RecordingSource`` with the shipped pipeline on ``path``, stopped after ``frames``
    processed frames: what each store holds then (run in a fresh process)."""
    from stereoviz.io.mcap_reader import Recording
    from stereoviz.ui.layout import Layout
    from stereoviz.ui.processing import default_pipeline_factory
    from stereoviz.ui.source import RecordingSource

    src = RecordingSource(path, lambda p: Recording(p), default_pipeline_factory(Layout()))
    try:
        frames = min(frames, src.n_frames)
        t0 = time.perf_counter()
        src.start_processing()
        reports, rss = {}, {}
        for k in (max(1, frames // 2), frames):
            while src.progress.done < k and src.progress.running:
                time.sleep(0.05)
            done = src.progress.done
            reports[done], rss[done] = src.memory_report(), _vm_kb("self", "VmRSS") * 1024
        src.stop_processing()
        seconds = time.perf_counter() - t0
        error = src.progress.error
        n = src.n_frames
    finally:
        src.close()
    (d1, r1), (d2, r2) = sorted(reports.items())[0], sorted(reports.items())[-1]
    span = d2 - d1 if d2 > d1 else float("nan")
    growing = [k for k, v in r2.items() if v[2] is None]
    per_frame = {k: (r2[k][1] - r1[k][1]) / span for k in growing}
    # The bounded caches at their bounds (their mean entry size times the bound).
    bounded_mb = sum(b / e * cap for k, (e, b, cap) in r2.items() if cap is not None and e) / MB
    # RSS also counts what the arrays do not — the Python objects of the detections,
    # estimates, cylinders and comparisons — and the caches filling up. Less the caches'
    # growth, what is left is what every processed frame costs for good (noisy).
    cache_growth = sum(r2[k][1] - r1[k][1] for k in r2 if k not in growing)
    unbounded = (rss[d2] - rss[d1] - cache_growth) / span
    return {
        "file": path.name,
        "frames": n,
        "processed": d2,
        "seconds": seconds,
        "error": error,
        "stores": {k: {"entries": e, "mb": b / MB, "bound": c} for k, (e, b, c) in r2.items()},
        "growing_bytes_per_frame": per_frame,
        "projected_growing_mb": sum(v * n for v in per_frame.values()) / MB,
        "bounded_caches_full_mb": bounded_mb,
        "rss_unbounded_bytes_per_frame": unbounded,
        "peak_mb": _vm_kb("self", "VmHWM") / 1024,
    }


def _child(args: list[str]) -> dict[str, Any]:
    cmd = [sys.executable, str(Path(__file__).resolve()), *args]
    out = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=3600)
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed: {out.stderr.strip()[-600:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------


def print_recordings(rows: list[dict[str, Any]]) -> None:
    print("\nRecordings (recordings/default.mcap repeated, stamps shifted)")
    print(
        f"{'recording':<18} {'minutes':>7} {'copies':>6} {'messages':>9} {'MB':>7} {'write s':>8}"
    )
    for r in rows:
        print(
            f"{Path(r['path']).name:<18} {r['duration_s'] / 60:>7.1f} {r['copies']:>6} "
            f"{r['messages']:>9} {r['size_mb']:>7.0f} {r['seconds']:>8.1f}"
        )


def print_process(rows: list[dict[str, Any]]) -> None:
    print("\nstereoviz process, one child per prefix (peak RSS: ru_maxrss; MiB)")
    print(
        f"{'recording':<18} {'end s':>6} {'frames':>7} {'wall s':>7} {'pairs/s':>8} "
        f"{'peak':>7} {'@25%':>7} {'@50%':>7} {'@75%':>7}"
    )
    for r in rows:
        end = "all" if r["end_s"] is None else f"{r['end_s']:g}"
        print(
            f"{r['file']:<18} {end:>6} {r['frames']:>7} {r['seconds']:>7.1f} "
            f"{r['pairs_per_s']:>8.1f} {r['peak_mb']:>7.0f} {r['rss_25_mb']:>7.0f} "
            f"{r['rss_50_mb']:>7.0f} {r['rss_75_mb']:>7.0f}"
        )
    if len(rows) > 1:
        a, b = rows[0], rows[-1]
        print(
            f"  {b['file']} peaks {b['peak_mb'] - a['peak_mb']:+.1f} MiB vs {a['file']} "
            f"({'flat' if flat(a, b) else 'GROWS'})"
        )


def print_viewer(rows: list[dict[str, Any]]) -> None:
    print("\nViewer source (RecordingSource), raw frames: open s, ms per seek / step (MiB)")
    print(
        f"{'recording':<18} {'frames':>7} {'open s':>7} {'start':>7} {'middle':>7} {'end':>7} "
        f"{'step med':>8} {'p95':>7} {'seek med':>8} {'p95':>7} {'peak':>7}"
    )
    for r in rows:
        s = r["seek_ms"]
        print(
            f"{r['file']:<18} {r['frames']:>7} {r['open_s']:>7.2f} {s['start']:>7.1f} "
            f"{s['middle']:>7.1f} {s['end']:>7.1f} {r['step_median_ms']:>8.1f} "
            f"{r['step_p95_ms']:>7.1f} {r['random_median_ms']:>8.1f} {r['random_p95_ms']:>7.1f} "
            f"{r['peak_mb']:>7.0f}"
        )


def print_viewer_processing(r: dict[str, Any]) -> None:
    print(
        f"\nViewer source with the shipped pipeline on {r['file']}: {r['processed']} of "
        f"{r['frames']} frames processed in {r['seconds']:.1f} s, peak {r['peak_mb']:.0f} MiB"
        + (f" (stopped: {r['error']})" if r["error"] else "")
    )
    print(f"{'store':<20} {'entries':>8} {'MiB':>8} {'kB/frame':>9} {'bound':>8}")
    for name, v in r["stores"].items():
        per = r["growing_bytes_per_frame"].get(name)
        print(
            f"{name:<20} {v['entries']:>8} {v['mb']:>8.1f} "
            f"{'' if per is None else f'{per / 1e3:.1f}':>9} "
            f"{'grows' if v['bound'] is None else v['bound']:>8}"
        )
    print(
        f"  stores that grow: {sum(r['growing_bytes_per_frame'].values()) / 1e3:.1f} kB of arrays"
        f" per frame, {r['projected_growing_mb']:.0f} MiB for all {r['frames']} frames; caches "
        f"at their bounds {r['bounded_caches_full_mb']:.0f} MiB; RSS growth less the caches' "
        f"{r['rss_unbounded_bytes_per_frame'] / 1e3:.1f} kB per frame"
    )


def run(
    minutes: float,
    *,
    process_s: float | None,
    frames: int,
    steps: int,
    seeks: int,
    workdir: Path | None,
    source: Path = SOURCE,
) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(dir=workdir, prefix="bench_long_") as tmp:
        folder = Path(tmp)
        recs = build_recordings(minutes, folder, source)
        print_recordings(recs)
        process_rows = []
        for r in recs:
            end = None if process_s is None or process_s >= r["duration_s"] else process_s
            process_rows.append(run_process(Path(r["path"]), folder / "out.mcap", end))
        print_process(process_rows)
        viewer_rows = [
            _child(["--viewer-child", r["path"], "--steps", str(steps), "--seeks", str(seeks)])
            for r in recs
        ]
        print_viewer(viewer_rows)
        processing = _child(
            ["--viewer-processing-child", recs[-1]["path"], "--frames", str(frames)]
        )
        print_viewer_processing(processing)
    return {
        "recordings": recs,
        "process": process_rows,
        "viewer": viewer_rows,
        "viewer_processing": processing,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0, help="longest recording (30)")
    ap.add_argument(
        "--process-s", type=float, help="process only the first S seconds of each (all)"
    )
    ap.add_argument(
        "--frames", type=int, default=600, help="frames the viewer processes (600: 1 min)"
    )
    ap.add_argument("--steps", type=int, default=100, help="+1 frame steps timed (100)")
    ap.add_argument("--seeks", type=int, default=50, help="random seeks timed (50)")
    ap.add_argument("--quick", action="store_true", help="2 minutes, short runs (CI smoke)")
    ap.add_argument("--source", type=Path, default=SOURCE, help="recording to repeat")
    ap.add_argument("--workdir", type=Path, help="where the recordings go (system temp)")
    ap.add_argument("--json", type=Path, help="also write the figures as JSON here")
    ap.add_argument("--viewer-child", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--viewer-processing-child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.viewer_child is not None:
        print(json.dumps(viewer_child(args.viewer_child, args.steps, args.seeks)))
        return 0
    if args.viewer_processing_child is not None:
        print(json.dumps(viewer_processing_child(args.viewer_processing_child, args.frames)))
        return 0
    if args.minutes <= 0:
        ap.error(f"--minutes: expected a positive number, got {args.minutes:g}")
    if args.quick:
        args.minutes, args.process_s, args.frames, args.steps, args.seeks = 2.0, 3.0, 10, 10, 5
    print(
        f"bench_long: {args.minutes:g} minutes from {args.source.name}; process "
        + ("every frame" if args.process_s is None else f"the first {args.process_s:g} s")
        + f" of each; viewer processing {args.frames} frames"
    )
    result = run(
        args.minutes,
        process_s=args.process_s,
        frames=args.frames,
        steps=args.steps,
        seeks=args.seeks,
        workdir=args.workdir,
        source=args.source,
    )
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
