"""End-to-end ``stereoviz process``: stereo pairs/s over a shipped recording, share of each stage.

    .venv/bin/python benchmarks/bench_process.py [RECORDING] [--repeat 3] [--method both]
        [--end S] [--profile 25] [--json OUT.json]
    .venv/bin/python benchmarks/bench_process.py --quick       # the first second, one run

Runs :func:`stereoviz.process.process_recording` (inputs copied, costmaps at 1 Hz, as the CLI
does) ``--repeat`` times after a warm-up run on the first second, pipelined as the CLI runs it
and, taking turns, sequentially (``pipelined=False``: every stage in turn in one thread), and
prints the median wall time, pairs/s, CPU time of both, and, from the sequential runs, where the
time goes: each stage's total over the run divided by the
pairs (so the stages add up to the wall time per pair) with its share, beside the per-frame
median that ``stereoviz process`` itself reports. Stages are timed by wrapping, in this process
only, the functions ``process_recording`` calls (:class:`StageClock`): setup
(``build_processor``: TF buffer, frame-stamp pass, grid), copying the inputs, the perception
stages (``detect``, ``estimate``, ``cylinders``, ``compare``, and ``perceive, rest``: the rest of
``FrameProcessor.perceive``), the costmap update (``CostmapTimeline.append``: marking + ray
tracing), the published layers (``layers_now``: inflation + fusion), writing the outputs; what
is left is reading and decoding the frames (a bare ``frames()`` pass is timed for comparison).

The detector is the shipped one (``stereoviz/assets/detector.onnx``) when it exists. Otherwise
the line ``detector:`` says "no shipped detector" and a stand-in returns the recording's true
boxes (``/ground_truth/{left,right}/boxes``, matched to each image by a pixel fingerprint), so
that everything outside the network runs on realistic objects and is measured; the network's own
cost is what ``bench_detector.py`` measures. "Network" is the detector's own inference time
(``Detector.timings["inference_ms"]``), summed over the run and divided by the pairs like the
wall time, so "outside the network" is the wall time per pair during which no network ran;
the detector's pre- and post-processing count as outside it (pipelined, the preprocessing
runs in the read thread while the network works on the previous pair).
``--profile N`` adds the top N functions by own time of one more run under cProfile.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import json
import os
import pstats
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereoviz.models.detector import default_model_path  # noqa: E402
from stereoviz.types import BoxAnnotation, Detection  # noqa: E402

DEFAULT_RECORDING = REPO / "recordings" / "default.mcap"
STAGES = (
    "read + decode",
    "detect",
    "estimate",
    "cylinders",
    "compare",
    "perceive, rest",
    "costmap update",
    "costmap layers",
    "write outputs",
    "copy inputs",
    "setup",
)
PERCEPTION = {"detect_ms": "detect", "estimate_ms": "estimate", "cylinders_ms": "cylinders",
              "compare_ms": "compare"}  # fmt: skip


def fingerprint(image: np.ndarray) -> bytes:
    """A few hundred pixels of an image: tells the frames of one recording apart."""
    return bytes(np.ascontiguousarray(image[7::37, 5::41]).tobytes())


class TrueBoxDetector:
    """A stand-in with the Detector interface that returns each image's true boxes.

    ``boxes``: image fingerprint → true boxes. Class ids are given in order of first appearance,
    scores are 0.9. ``calls``/``seconds``: how often and how long it ran (its own cost).
    """

    def __init__(self, boxes: dict[bytes, list[BoxAnnotation]]) -> None:
        self.boxes = boxes
        self.ids: dict[str, int] = {}
        self.calls = 0
        self.misses = 0
        self.seconds = 0.0
        self.timings: dict[str, float] = {}

    @classmethod
    def from_recording(cls, path: Path, end_ns: int | None = None) -> TrueBoxDetector:
        from stereoviz.io.mcap_reader import Recording

        boxes: dict[bytes, list[BoxAnnotation]] = {}
        with Recording(path) as rec:
            for frame in rec.frames(None, end_ns):
                boxes[fingerprint(frame.stereo.left.data)] = list(frame.gt_left or [])
                boxes[fingerprint(frame.stereo.right.data)] = list(frame.gt_right or [])
        return cls(boxes)

    def _detections(self, image: np.ndarray) -> list[Detection]:
        truth = self.boxes.get(fingerprint(image))
        if truth is None:
            self.misses += 1
            return []
        out = []
        for b in truth:
            cid = self.ids.setdefault(b.class_name, len(self.ids))
            x1, y1, x2, y2 = (float(v) for v in b.box)
            out.append(Detection(cid, b.class_name, 0.9, (x1, y1, x2, y2)))
        return out

    def detect(self, image_rgb: np.ndarray) -> list[Detection]:
        t0 = time.perf_counter()
        out = self._detections(image_rgb)
        self.calls += 1
        self.seconds += time.perf_counter() - t0
        return out

    def detect_pair(
        self, left_rgb: np.ndarray, right_rgb: np.ndarray
    ) -> tuple[list[Detection], list[Detection]]:
        t0 = time.perf_counter()
        out = self._detections(left_rgb), self._detections(right_rgb)
        self.calls += 1
        self.seconds += time.perf_counter() - t0
        return out


class NetworkTimer:
    """Wraps a detector and keeps the network time of each call: its ``timings["inference_ms"]``
    (onnxruntime's run; pre- and post-processing are not the network). A stand-in without
    timings counts 0."""

    def __init__(self, detector: Any) -> None:
        self.detector = detector
        self.inference_ms: list[float] = []

    def _keep(self) -> None:
        timings = getattr(self.detector, "timings", None) or {}
        self.inference_ms.append(float(timings.get("inference_ms", 0.0)))

    def detect(self, image_rgb: np.ndarray) -> list[Detection]:
        out = self.detector.detect(image_rgb)
        self._keep()
        return out

    def detect_pair(
        self, left_rgb: np.ndarray, right_rgb: np.ndarray
    ) -> tuple[list[Detection], list[Detection]]:
        out = self.detector.detect_pair(left_rgb, right_rgb)
        self._keep()
        return out

    def detect_prepared(self, prepared: Any) -> tuple[list[Detection], list[Detection]]:
        out = self.detector.detect_prepared(prepared)
        self._keep()
        return out

    def __getattr__(self, name: str) -> Any:  # prepare_pair (untimed: not the network), names
        return getattr(self.detector, name)


class StageClock:
    """Adds up the wall time of the functions ``process_recording`` calls, by wrapping them for
    the duration of a ``with`` block (this process only; the originals are put back after).

    ``totals``: stage name → seconds. ``FrameProcessor.perceive`` is split by the timings it
    returns; its remainder is ``perceive, rest``.
    """

    def __init__(self) -> None:
        self.totals: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self._saved: list[tuple[Any, str, Any]] = []

    def _wrap(self, owner: Any, name: str, stage: str) -> None:
        original = getattr(owner, name)
        totals = self.totals

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                totals[stage] += time.perf_counter() - t0

        self._saved.append((owner, name, original))
        setattr(owner, name, timed)

    def __enter__(self) -> StageClock:
        import stereoviz.process as proc
        from stereoviz.engine import CostmapTimeline, FrameProcessor

        self._wrap(proc, "build_processor", "setup")
        self._wrap(proc, "_copy_inputs", "copy inputs")
        self._wrap(proc, "_write_frame_outputs", "write outputs")
        self._wrap(CostmapTimeline, "append", "costmap update")
        self._wrap(CostmapTimeline, "layers_now", "costmap layers")
        perceive, totals = FrameProcessor.perceive, self.totals

        def timed_perceive(processor: Any, frame: Any, detections: Any = None) -> Any:
            t0 = time.perf_counter()
            per = perceive(processor, frame, detections)
            wall = time.perf_counter() - t0
            for key, stage in PERCEPTION.items():
                totals[stage] += per.timings.get(key, 0.0) / 1e3
            totals["perceive, rest"] += (
                wall - sum(per.timings.get(k, 0.0) for k in PERCEPTION) / 1e3
            )
            return per

        self._saved.append((FrameProcessor, "perceive", perceive))
        FrameProcessor.perceive = timed_perceive  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc: object) -> None:
        for owner, name, original in reversed(self._saved):
            setattr(owner, name, original)
        self._saved.clear()


def _span(path: Path, end_s: float | None) -> tuple[int | None, float]:
    """(a header stamp past the span ``process --end`` covers, with a second of margin, or None;
    the recording's duration in seconds)."""
    from stereoviz.io.mcap_reader import Recording

    with Recording(path) as rec:
        end = None if end_s is None else rec.frame_stamps()[0] + int((end_s + 1.0) * 1e9)
        return end, rec.duration_s


def read_decode_ms(path: Path, end_ns: int | None, repeat: int = 1) -> float:
    """Median ms per frame of a bare ``frames()`` pass (read + JPEG decode + association)."""
    from stereoviz.io.mcap_reader import Recording

    per = []
    for _ in range(repeat):
        with Recording(path) as rec:
            t0 = time.perf_counter()
            n = sum(1 for _ in rec.frames(None, end_ns))
            per.append((time.perf_counter() - t0) * 1e3 / max(n, 1))
    return statistics.median(per)


def one_run(
    path: Path,
    out: Path,
    method: str,
    end_s: float | None,
    detector: NetworkTimer,
    pipelined: bool = True,
) -> dict[str, Any]:
    """One ``process_recording`` run: wall and CPU seconds, frames, per-stage medians, median
    network ms per frame. Stage totals (``stage_s``) only for a sequential run, where the
    stages run in turn in one thread and add up to the wall time."""
    from stereoviz.process import process_recording

    detector.inference_ms = []
    clock = None if pipelined else StageClock()
    with warnings.catch_warnings(record=True) as caught, clock or contextlib.nullcontext():
        warnings.simplefilter("always")
        c0, t0 = time.process_time(), time.perf_counter()
        summary = process_recording(
            path,
            out,
            end_s=end_s,
            method=method,
            detector=detector,
            progress=False,
            pipelined=pipelined,
        )
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    stage_s = {}
    if clock is not None:
        clock.totals["read + decode"] = wall - sum(clock.totals.values())
        stage_s = dict(clock.totals)
    return {
        "stage_s": stage_s,
        "wall_s": wall,
        "cpu_s": cpu,
        "frames": summary.frames,
        "objects": summary.objects,
        "median_ms": dict(summary.stage_ms),
        # A mean, as the wall time per pair is: "outside" is then the share of the run during
        # which no network ran (a median would leave the slow calls' excess outside).
        "network_ms": sum(detector.inference_ms) / max(summary.frames, 1),
        "warnings": sorted({str(w.message)[:200] for w in caught}),
    }


def profile_run(
    path: Path, out: Path, method: str, end_s: float | None, detector: NetworkTimer, top: int
) -> str:
    """pstats text of one run: the ``top`` functions by own time."""
    prof = cProfile.Profile()
    prof.enable()
    one_run(path, out, method, end_s, detector, pipelined=False)  # cProfile sees one thread
    prof.disable()
    buf = io.StringIO()
    stats = pstats.Stats(prof, stream=buf).strip_dirs().sort_stats("tottime")
    stats.print_stats(top)
    text = buf.getvalue()
    # Keep the table, not pstats' preamble of blank lines.
    lines = [ln.rstrip() for ln in text.splitlines() if ln.strip()]
    return "\n".join(lines)


def run(
    recording: Path = DEFAULT_RECORDING,
    *,
    methods: tuple[str, ...] = ("xgboost", "analytic"),
    repeat: int = 3,
    end_s: float | None = None,
    profile_top: int = 0,
    model: Path | None = None,
    imgsz: tuple[int, int] | None = None,
    log: Any = print,
) -> dict[str, Any]:
    """Measure; return the figures (see the module docstring). ``model``: an ONNX detector to
    use instead of the shipped one (or of the stand-in when there is none); ``imgsz``: its
    input size (h, w) instead of the export's."""
    shipped = default_model_path()
    tmp = tempfile.TemporaryDirectory(prefix="bench-process-")
    out = Path(tmp.name) / "out.mcap"
    end_ns, duration = _span(recording, end_s)
    warmup_end = 1.0 if duration > 2.0 else None  # the first second, or all of a short one
    if model is not None or shipped.is_file():
        from stereoviz.models.detector import Detector

        inner: Any = Detector(model or shipped, imgsz=imgsz)
        where = model if model is not None else f"shipped {shipped.relative_to(REPO)}"
        h, w = inner.input_size
        label = f"{where} (mode {inner.mode}, input {h}x{w})"
        stand_in = False
    else:
        inner = TrueBoxDetector.from_recording(recording, end_ns)
        label = "no shipped detector: stand-in returning the recording's true boxes"
        stand_in = True
    detector = NetworkTimer(inner)
    span = "" if end_s is None else f", first {end_s} s"
    log(f"recording: {recording.name}{span}")
    log(f"detector:  {label}")
    decode_ms = read_decode_ms(recording, end_ns if end_s is None else end_ns - 10**9)
    results: dict[str, Any] = {
        "recording": recording.name,
        "end_s": end_s,
        "detector": label,
        "shipped_detector": model is None and not stand_in,
        "input_size": None if stand_in else list(inner.input_size),
        "stand_in_detector": stand_in,
        "read_decode_ms": decode_ms,
        "methods": {},
        "load_average": os.getloadavg()[0],
    }
    try:
        for method in methods:
            one_run(recording, out, method, warmup_end, detector)  # imports, models, caches
            # Pipelined (what `stereoviz process` does) and sequential runs take turns, so load
            # changes hit both alike; the sequential runs give the stage breakdown.
            runs, seq = [], []
            for _ in range(repeat):
                runs.append(one_run(recording, out, method, end_s, detector))
                seq.append(one_run(recording, out, method, end_s, detector, pipelined=False))
            middle = sorted(seq, key=lambda r: r["wall_s"])[len(seq) // 2]
            wall = statistics.median(r["wall_s"] for r in runs)
            seq_wall = statistics.median(r["wall_s"] for r in seq)
            frames = runs[0]["frames"]
            per_frame = wall * 1e3 / max(frames, 1)
            seq_per_frame = seq_wall * 1e3 / max(frames, 1)
            # The median sequential run's stage totals, so that they add up to its wall time.
            stage = {k: v * 1e3 / max(frames, 1) for k, v in middle["stage_s"].items()}
            scale = seq_per_frame / max(sum(stage.values()), 1e-9)  # median run -> median wall
            stage = {k: v * scale for k, v in stage.items()}
            network = statistics.median(r["network_ms"] for r in runs)
            seq_network = statistics.median(r["network_ms"] for r in seq)
            results["methods"][method] = {
                "sequential": {
                    "wall_s": seq_wall,
                    "pairs_per_s": frames / seq_wall,
                    "ms_per_pair": seq_per_frame,
                    "network_ms": seq_network,
                    "outside_network_ms": seq_per_frame - seq_network,
                },
                "runs": len(runs),
                "wall_s": wall,
                "cpu_s": statistics.median(r["cpu_s"] for r in runs),
                "frames": frames,
                "objects": middle["objects"],
                "pairs_per_s": frames / wall,
                "ms_per_pair": per_frame,
                "network_ms": network,
                "outside_network_ms": per_frame - network,
                "stage_ms": stage,
                "median_ms": middle["median_ms"],
                "warnings": middle["warnings"],
            }
            print_method(method, results["methods"][method])
        if profile_top:
            method = methods[0]
            results["profile"] = {
                "method": method,
                "text": profile_run(recording, out, method, end_s, detector, profile_top),
            }
            print(f"\ncProfile, one run ({method}), top {profile_top} by own time:")
            print(results["profile"]["text"])
    finally:
        if hasattr(inner, "close"):
            inner.close()
        tmp.cleanup()
    if stand_in:
        results["stand_in"] = {"calls": inner.calls, "misses": inner.misses}
        if inner.misses:
            log(f"stand-in: {inner.misses} images without a fingerprint match (no boxes)")
    return results


def print_method(method: str, r: dict[str, Any]) -> None:
    s = r["sequential"]
    print(
        f"\nmethod {method}: {r['frames']} pairs, {r['objects']} estimates; median of {r['runs']} "
        f"runs {r['wall_s']:.2f} s wall ({r['cpu_s']:.2f} s CPU) -> {r['pairs_per_s']:.1f} "
        f"pairs/s, {r['ms_per_pair']:.1f} ms/pair, {r['outside_network_ms']:.1f} ms outside the "
        f"network (network {r['network_ms']:.1f} ms)\n"
        f"  sequential (--no-pipeline): {s['pairs_per_s']:.1f} pairs/s, {s['ms_per_pair']:.1f} "
        f"ms/pair, {s['outside_network_ms']:.1f} ms outside the network; pipelined / sequential "
        f"throughput {r['pairs_per_s'] / s['pairs_per_s']:.2f}x\n"
        "  stages of the sequential runs:"
    )
    print(f"  {'stage':<15} {'ms/pair':>8} {'share':>6}  {'median ms (process)':>19}")
    medians = {PERCEPTION.get(k, k.removesuffix("_ms")): v for k, v in r["median_ms"].items()}
    for k, v in r["stage_ms"].items():
        med = medians.get(k)
        shown = f"{med:>19.2f}" if med is not None else ""
        print(f"  {k:<15} {v:>8.2f} {100 * v / r['ms_per_pair']:>5.1f}%  {shown}")
    print(
        f"  (process's own medians also list: {', '.join(k for k in medians if k not in STAGES)})"
    )
    for w in r["warnings"]:
        print(f"  warning: {w}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording", nargs="?", type=Path, default=DEFAULT_RECORDING)
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per method (3)")
    ap.add_argument(
        "--method",
        default="both",
        choices=("both", "xgboost", "analytic", "refined"),
        help="estimation method(s) (both = xgboost and analytic)",
    )
    ap.add_argument("--end", type=float, help="process only the first S seconds")
    ap.add_argument("--profile", type=int, default=0, metavar="N", help="cProfile top N")
    ap.add_argument("--model", type=Path, help="ONNX detector instead of the shipped one")
    ap.add_argument(
        "--imgsz", nargs=2, type=int, metavar=("H", "W"), help="detector input size (h w)"
    )
    ap.add_argument("--quick", action="store_true", help="first second, one run (CI smoke)")
    ap.add_argument("--json", type=Path, help="also write the figures as JSON here")
    args = ap.parse_args()
    if args.quick:
        args.repeat, args.end = 1, args.end or 1.0
    methods = ("xgboost", "analytic") if args.method == "both" else (args.method,)
    result = run(
        args.recording, methods=methods, repeat=args.repeat, end_s=args.end,
        profile_top=args.profile, model=args.model,
        imgsz=tuple(args.imgsz) if args.imgsz else None,
    )  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
