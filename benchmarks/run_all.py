"""Run every benchmark and write docs/benchmarks.md: one table per area, targets PASS/MISS.

    .venv/bin/python benchmarks/run_all.py                 # full run (about 10-15 min on 2 cores)
    .venv/bin/python benchmarks/run_all.py --quick         # tiny inputs (CI smoke), to build/
    .venv/bin/python benchmarks/run_all.py --only costmap,detection --out /tmp/b.md

Each benchmark runs as its own process (``--json`` gives its figures back; the viewer's and the
simulator's printed tables are parsed), so one that fails, hangs past its time limit or runs out
of memory is reported on the page as an error and the others still run. The page records the
machine (CPU model, cores, RAM), the date, the load average at the start and at the end, the
commit and the exact command. Figures are medians of repeated runs after warm-up (each
benchmark's docstring says how many); ratios compare figures measured in the same run.
``--json PATH`` also writes everything collected.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import select
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "benchmarks"
RECORDING = REPO / "recordings" / "default.mcap"
SHIPPED_DETECTOR = REPO / "stereoviz" / "assets" / "detector.onnx"
AREAS = ("mcap", "detection", "estimation", "costmap", "process", "viewer", "simulator")

# Targets, from the issues.
DETECT_MS = 40.0
INFLATE_MS = {1000: 5.0, 200: 0.25}
SCAN_720_MS = 1.0
PROCESS_PAIRS_S = 25.0
OUTSIDE_NETWORK = 0.10
VIEWER_STEP_MS = 50.0
LIBRARIES = ("numpy", "scipy", "opencv-python-headless", "onnxruntime", "xgboost", "mcap", "viser")
RSS_TARGET = "3x the length peaks within 10 % (16 MiB) of 1x"


@dataclass
class Target:
    """One target: what the issue asks, what was measured, PASS / MISS (maybe "projected")."""

    area: str
    name: str
    target: str
    measured: str
    status: str


@dataclass
class BenchRun:
    """One benchmark process: its command, exit status, output and figures."""

    name: str
    cmd: list[str]
    rc: int | None = None
    seconds: float = 0.0
    stdout: str = ""
    stderr: str = ""
    data: Any = None
    error: str | None = None


@dataclass
class Area:
    """One section of the page: notes, tables, targets, and a profile if one was taken."""

    key: str
    title: str
    runs: list[BenchRun] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    tables: list[str] = field(default_factory=list)
    targets: list[Target] = field(default_factory=list)
    profile: str = ""
    error: str | None = None
    seconds: float = 0.0


@dataclass
class Context:
    """What the areas share: mode, a temporary folder, the areas measured so far."""

    quick: bool
    work: Path
    python: str = sys.executable
    areas: dict[str, Area] = field(default_factory=dict)
    log: Callable[[str], None] = print


def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def table(head: str, rows: Sequence[str], align: str = "") -> str:
    """A Markdown table from ``"a | b | c"`` strings; ``align``: ``l``/``r`` for the first
    columns (default ``l``), the rest right-aligned."""
    n = head.count("|") + 1
    align = (align or "l").ljust(n, "r")
    sep = " | ".join("---:" if a == "r" else "---" for a in align)
    return "\n".join([f"| {head} |", f"| {sep} |", *(f"| {r} |" for r in rows)])


def num(v: float | None, digits: int = 1) -> str:
    """``v`` with ``digits`` decimals; thousands separated, no decimals from 1000 up."""
    if v is None or v != v:  # None or NaN
        return "n/a"
    return f"{v:,.0f}" if abs(v) >= 1000 else f"{v:.{digits}f}"


# --------------------------------------------------------------------------------------------
# Machine
# --------------------------------------------------------------------------------------------


def machine_info() -> dict[str, Any]:
    """CPU model (``/proc/cpuinfo``), cores, RAM, OS, Python and library versions, commit."""
    cpu, ram_kb = platform.processor() or platform.machine(), 0
    try:
        cpu = next(
            ln.split(":", 1)[1].strip()
            for ln in Path("/proc/cpuinfo").read_text().splitlines()
            if ln.startswith("model name")
        )
        meminfo = Path("/proc/meminfo").read_text().splitlines()
        ram_kb = next(int(ln.split()[1]) for ln in meminfo if ln.startswith("MemTotal:"))
    except (OSError, StopIteration):
        pass
    libs = {}
    for dist in LIBRARIES:
        try:
            libs[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            libs[dist] = "missing"
    commit = _git("rev-parse", "--short", "HEAD") or "unknown"
    if _git("status", "--porcelain", "--untracked-files=no"):
        commit += " + uncommitted changes"
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "ram_gib": ram_kb / 2**20,
        "os": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "libs": libs,
        "commit": commit,
    }


def _git(*args: str) -> str:
    """Output of a read-only git command, or "" (no git, not a clone)."""
    try:
        p = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return p.stdout.strip() if p.returncode == 0 else ""


def load_average() -> list[float]:
    try:
        return list(os.getloadavg())
    except OSError:
        return [float("nan")] * 3


# --------------------------------------------------------------------------------------------
# Running benchmarks
# --------------------------------------------------------------------------------------------


def run_bench(
    ctx: Context, name: str, script: str, args: Sequence[str], timeout: float, as_json: bool = True
) -> BenchRun:
    """Run ``benchmarks/<script> <args> [--json F]``; never raises (errors go in ``.error``)."""
    out = ctx.work / f"{name}.json"
    cmd = [ctx.python, str(BENCH / script), *args] + (["--json", str(out)] if as_json else [])
    run = BenchRun(name, cmd)
    ctx.log(f"[{name}] {shown_command(cmd, str(ctx.work))}")
    t0 = time.perf_counter()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    try:
        p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout, env=env)
        run.rc, run.stdout, run.stderr = p.returncode, p.stdout, p.stderr
        if p.returncode != 0:
            run.error = f"exit code {p.returncode}: {_last_line(p.stderr or p.stdout)}"
    except subprocess.TimeoutExpired as exc:
        run.stdout, run.stderr = _text(exc.stdout), _text(exc.stderr)
        run.error = f"timed out after {timeout:g} s"
    except OSError as exc:
        run.error = f"could not start: {exc}"
    run.seconds = time.perf_counter() - t0
    if run.error is None and as_json:
        try:
            run.data = json.loads(out.read_text())
        except (OSError, ValueError) as exc:
            run.error = f"no figures written ({exc})"
    ctx.log(f"[{name}] {run.error or 'ok'} in {run.seconds:.1f} s")
    return run


def _text(b: bytes | str | None) -> str:
    return b.decode(errors="replace") if isinstance(b, bytes) else (b or "")


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1][:300] if lines else "no output"


def shown_command(cmd: Sequence[str], work: str | None) -> str:
    """A benchmark's command as a reader would type it: repo-relative, temporary paths named."""
    text = shlex.join([".venv/bin/python", *cmd[1:]]).replace(str(REPO) + "/", "")
    if work:
        text = re.sub(re.escape(work) + r"/\S+?\.json", "OUT.json", text)
        text = text.replace(work + "/", "$TMP/")
    return text


def bench_or_fail(ctx: Context, area: Area, *args: Any, **kw: Any) -> Any:
    """:func:`run_bench`, recorded in ``area``; raises when it failed (the area becomes ERROR)."""
    run = run_bench(ctx, *args, **kw)
    area.runs.append(run)
    if run.error:
        raise RuntimeError(run.error)
    return run.data if run.data is not None else run.stdout


def slice_recording(source: Path, out: Path, seconds: float) -> Path:
    """The first ``seconds`` of ``source`` (by log time), raw-copied: a tiny input."""
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    from stereoviz.io.mcap_reader import Recording
    from stereoviz.io.mcap_writer import RecordingWriter

    with Recording(source) as rec, RecordingWriter(out) as w:
        for m in rec.raw_messages(end_ns=rec.start_ns + int(seconds * 1e9)):
            name, enc, data, msg_enc = rec.channel_schema(m.channel_id)
            w.write_raw(m.topic, name, enc, data, msg_enc, m.data, m.log_time_ns, m.publish_time_ns)
    return out


# --------------------------------------------------------------------------------------------
# Areas
# --------------------------------------------------------------------------------------------


def area_mcap(ctx: Context, area: Area) -> None:
    d = bench_or_fail(ctx, area, "mcap", "bench_mcap.py", ["--quick"] if ctx.quick else [], 900)
    files = "; ".join(
        f"`{g['file']}` {g['size_mb']:,.0f} MB, {g['messages']:,} messages" for g in d["generated"]
    )
    area.notes.append(
        f"Generated for this run in a temporary folder and deleted after: {files} (copies of "
        "`recordings/default.mcap` with shifted log times and header stamps; zstd chunks). MB are "
        "of message payload; `decoded` includes CDR decoding and the conversion to stereoviz's "
        "dataclasses (a JPEG decoded to pixels)."
    )
    rows = [
        f"{r['kind']} | {r['messages']} | {num(r['payload_mb'])} | {num(r['raw_msgs_s'], 0)} | "
        f"{num(r['raw_mb_s'], 0)} | {num(r['decoded_msgs_s'], 0)} | {num(r['decoded_mb_s'])} | "
        f"{num(r['decoded_us_per_msg'], 0)}"
        for r in d["decode"]
    ]
    head = "message kind | messages | payload MB | raw msg/s | raw MB/s | decoded msg/s | "
    area.tables.append(
        f"**Read and decode** (one topic, whole file; medians of {d['repeat']} passes after a "
        "warm-up pass)\n\n" + table(head + "decoded MB/s | µs/msg decoded", rows)
    )
    by = {(r["indexed"], r["what"], r["cache"]): r for r in d["seek"]}
    rows = []
    for what in ("raw message", "decoded image", "stereo frame"):
        for cache in ("cold", "warm"):
            a, b = by.get((True, what, cache)), by.get((False, what, cache))
            if a and b:
                rows.append(
                    f"{what} | {cache} | {num(a['median_ms'])} | {num(a['read_mb'])} | "
                    f"{num(b['median_ms'])} | {num(b['read_mb'])} | "
                    f"{b['median_ms'] / a['median_ms']:.1f}x"
                )
    size = max((r["size_mb"] for r in d["seek"]), default=0.0)
    area.tables.append(
        f"**Seek to the middle of a {size:,.0f} MB recording** (a fresh reader: open + the first "
        "item at half the recording; cold = the file's page cache dropped first; ratio = no "
        "index / indexed)\n\n"
        + table(
            "first item | cache | indexed ms | read MB | no index ms | read MB | ratio",
            rows,
            "llrrrrr",
        )
    )
    rows = []
    rss = d["rss"]
    for a, b, ok in zip(rss[::2], rss[1::2], d["rss_flat"], strict=False):
        for r in (a, b):
            share = f" ({r['fraction']:.2f})" if r["fraction"] < 1 else ""
            rows.append(
                f"{r['mode']} | `{r['file']}`{share} | {num(r['duration_s'], 0)} | {r['items']} | "
                f"{num(r['baseline_mb'], 0)} | {num(r['peak_mb'], 0)} | "
                + (verdict(ok) if r is b else "")
            )
        growth = f"{a['peak_mb']:.0f} → {b['peak_mb']:.0f} MiB ({b['peak_mb'] - a['peak_mb']:+.1f})"
        area.targets.append(
            Target(
                "MCAP", f"peak RSS flat in length ({a['mode']})", RSS_TARGET, growth, verdict(ok)
            )
        )
    area.tables.append(
        "**Peak RSS while streaming** (VmHWM of a fresh process, MiB; `frames` = synchronised "
        "stereo frames, both images decoded; `raw` = every message record)\n\n"
        + table("stream | file (share) | span s | items | before MiB | peak MiB | flat", rows, "ll")
    )


def area_detection(ctx: Context, area: Area) -> None:
    args = ["--repeat", "3", "--warmup", "1"] if ctx.quick else ["--repeat", "30", "--warmup", "5"]
    d = bench_or_fail(ctx, area, "detection", "bench_detector.py", args, 600)
    synthetic = not d["shipped"]
    h, w = d["input_hw"]
    area.notes.append(
        f"Model: {d['model']}; input {h}x{w} (h x w), batch {d['batch']}, {d['classes']} classes, "
        f"{d['threads']} onnxruntime threads; the pipeline's `auto` mode is `{d['auto_mode']}`."
        + (
            " **No shipped detector (`stereoviz/assets/detector.onnx`) yet: these are the "
            "figures of `bench_detector.py`'s synthetic YOLOv8n-sized stand-in network.**"
            if synthetic
            else ""
        )
    )
    rows = [
        f"{m}{' (auto)' if m == d['auto_mode'] else ''} | {num(r['total'])} | {num(r['best'])} | "
        f"{num(r['cpu'])} | {num(r['pre'], 2)} | {num(r['inf'])} | {num(r['post'], 2)} | "
        f"{100 * r['pre'] / r['total']:.1f} % | {100 * r['post'] / r['total']:.1f} % | "
        f"{verdict(r['total'] <= DETECT_MS)}"
        for m, r in d["modes"].items()
    ]
    rows += [
        " | ".join([m, f"skipped: {why[:100]}"] + [""] * 8)
        for m, why in d.get("skipped", {}).items()
    ]
    head = "mode | ms/pair | best ms | CPU ms | preprocess ms | inference ms | NMS + post ms | "
    area.tables.append(
        f"**One 640x480 stereo pair** (median of {d['repeat']} pairs after {d['warmup']} warm-up "
        "pairs, modes taking turns; CPU = the process's CPU time, all threads)\n\n"
        + table(head + f"preprocess share | NMS share | ≤ {DETECT_MS:g} ms", rows)
    )
    modes = d["modes"]
    if modes:
        auto = modes.get(d["auto_mode"]) or min(modes.values(), key=lambda r: r["total"])
        fast = min(modes, key=lambda m: modes[m]["total"])
        area.targets.append(
            Target(
                "Detection",
                "ms per stereo pair, the pipeline's mode"
                + (" (stand-in net)" if synthetic else ""),
                f"≤ {DETECT_MS:g} ms",
                f"{auto['total']:.1f} ms ({d['auto_mode']}; CPU {auto['cpu']:.1f} ms; fastest "
                f"{fast} {modes[fast]['total']:.1f} ms)",
                verdict(auto["total"] <= DETECT_MS),
            )
        )


def area_estimation(ctx: Context, area: Area) -> None:
    args = ["--quick"] if ctx.quick else []
    d = bench_or_fail(ctx, area, "estimation", "bench_estimation.py", args, 300)
    rows = [
        f"{r['objects']} | {r['paired']} | {num(r['pairing_us'], 0)} | {num(r['eq1_us'], 0)} | "
        f"{num(r['depth_xgb_us'], 0)} | {num(r['size_xgb_us'], 0)} | {num(r['estimate_us'], 0)}"
        for r in d["per_frame"]
    ]
    area.tables.append(
        "**Per frame, µs** (pairing = gates + assignment; Eq. 1 = mean corner offset; one "
        "XGBoost prediction each; `estimate()` = the whole `Estimator.estimate` call)\n\n"
        + table(
            "objects | paired | pairing | Eq. 1 | depth XGBoost | size XGBoost | estimate()", rows
        )
    )
    c = d["cylinders"]
    rows = [
        f"NCC disparity refinement, 60x120 px box, seeded ±6 px | {num(d['ncc_seeded_us'], 0)} µs",
        f"NCC refinement, left-only search 5–120 px | {num(d['ncc_full_us'], 0)} µs",
        f"TF lookup odom ← camera | {num(d['tf_lookup_us'], 0)} µs",
        f"cylinder sampling: {c['cylinders']} cylinders (r 0.3 m, h 1.7 m) at "
        f"{c['spacing_m'] * 100:g} cm = {c['points']:,} points | {c['ms']:.2f} ms = "
        f"**{c['mpoints_per_s']:.1f} M points/s**",
    ]
    area.tables.append(table("per object / per call | time", rows))


def area_costmap(ctx: Context, area: Area) -> None:
    args = ["--repeat", "2", "--sizes", "200,500,1000"] if ctx.quick else ["--repeat", "20"]
    d = bench_or_fail(ctx, area, "costmap", "bench_costmap.py", args, 600)
    rows = [
        f"{r['rays']} | {r['raytrace_m']:.1f} m | {num(r['median_ms'], 3)} | "
        f"{num(r['best_ms'], 3)} | {r['cells']} | "
        + (verdict(r["median_ms"] <= SCAN_720_MS) if r["rays"] == 720 else "")
        for r in d["obstacle_layer"]
    ]
    area.tables.append(
        "**Obstacle layer: ray-trace clearing + marking of one 360° scan** (20 x 20 m at 5 cm, "
        "obstacle range 2.5 m)\n\n"
        + table(
            f"rays | raytrace range | median ms | best ms | cells | 720 ≤ {SCAN_720_MS:g} ms", rows
        )
    )
    rows = []
    for r in d["inflation"]:
        limit = INFLATE_MS.get(r["grid"])
        rows.append(
            f"{r['grid']}² | {r['radius_m']:.2f} m | {num(r['median_ms'], 3)} | "
            f"{num(r['best_ms'], 3)} | {num(r['scipy_ms'], 2)} | "
            f"{r['scipy_ms'] / r['median_ms']:.1f}x | {num(r['cv2_edt_ms'], 2)} | "
            f"{r['cv2_edt_ms'] / r['median_ms']:.1f}x | "
            + (f"{verdict(r['median_ms'] <= limit)} (≤ {limit:g})" if limit else "")
        )
    area.tables.append(
        "**Full re-inflation** (warehouse-like maps at 5 cm, inscribed radius 0.098 m, cost "
        "scaling 10; results checked equal to the scipy baseline first; ratio = baseline / ours, "
        "same run)\n\n"
        + table(
            "grid | inflation radius | ours ms | best ms | scipy EDT ms | scipy / ours | "
            "cv2 EDT ms | cv2 / ours | target ms",
            rows,
        )
    )
    scans = [r for r in d["obstacle_layer"] if r["rays"] == 720]
    if scans:
        w = max(scans, key=lambda r: r["median_ms"])
        area.targets.append(
            Target(
                "Costmap",
                "mark + clear one 720-ray scan",
                f"≤ {SCAN_720_MS:g} ms",
                f"{w['median_ms']:.3f} ms (ray trace to {w['raytrace_m']:g} m)",
                verdict(w["median_ms"] <= SCAN_720_MS),
            )
        )
    for n, limit in sorted(INFLATE_MS.items(), reverse=True):
        cases = [r for r in d["inflation"] if r["grid"] == n]
        if cases:
            w = max(cases, key=lambda r: r["median_ms"])
            radii = ", ".join(f"{r['radius_m']:g}" for r in cases)
            area.targets.append(
                Target(
                    "Costmap",
                    f"full re-inflation {n}² (slowest of radii {radii} m)",
                    f"≤ {limit:g} ms",
                    f"{w['median_ms']:.3f} ms at {w['radius_m']:g} m (scipy EDT "
                    f"{w['scipy_ms'] / w['median_ms']:.0f}x slower)",
                    verdict(w["median_ms"] <= limit),
                )
            )


def area_process(ctx: Context, area: Area) -> None:
    args = ["--quick", "--profile", "8"] if ctx.quick else ["--repeat", "3", "--profile", "25"]
    d = bench_or_fail(ctx, area, "process", "bench_process.py", args, 900)
    shipped = not d["stand_in_detector"]  # a real network ran (the shipped one, from run_all)
    span = "" if d["end_s"] is None else f" (first {d['end_s']:g} s)"
    area.notes.append(
        f"`stereoviz process` on `recordings/{d['recording']}`{span}: inputs copied, costmap "
        f"layers published at 1 Hz. Detector: {d['detector']}."
        + (
            ""
            if shipped
            else " The stand-in costs next to nothing, so these figures are everything outside "
            "the network; the projection adds the detection benchmark's ms/pair from this run."
        )
    )
    methods = d["methods"]
    rows = []
    for m, r in methods.items():
        seq = r.get("sequential")
        rows.append(
            f"{m} | pipelined (default) | {r['frames']} | {r['objects']} | {num(r['wall_s'], 2)} "
            f"| {num(r['cpu_s'], 2)} | {num(r['pairs_per_s'])} | {num(r['ms_per_pair'])} | "
            f"{num(r['network_ms'])} | {num(r['outside_network_ms'])}"
        )
        if seq:
            rows.append(
                f"{m} | sequential (`--no-pipeline`) | {r['frames']} | {r['objects']} | "
                f"{num(seq['wall_s'], 2)} | | {num(seq['pairs_per_s'])} | "
                f"{num(seq['ms_per_pair'])} | {num(seq['network_ms'])} | "
                f"{num(seq['outside_network_ms'])}"
            )
    runs = next(iter(methods.values()))["runs"] if methods else 0
    area.tables.append(
        f"**Whole runs** (median of {runs} each after a warm-up run; pipelined and sequential runs "
        "take turns; `outside ms` = ms/pair minus the network's ms per pair, its total time "
        "over the run divided by the pairs: the time per pair during which no network ran)\n\n"
        + table(
            "method | mode | pairs | estimates | wall s | CPU s | pairs/s | ms/pair | network ms | "
            "outside ms",
            rows,
        )
    )
    stages = list(dict.fromkeys(k for r in methods.values() for k in r["stage_ms"]))
    rows = []

    def seq_ms(r: dict[str, Any]) -> float:
        return float(r.get("sequential", r)["ms_per_pair"])

    for k in stages:
        cells = [k]
        for r in methods.values():
            v = r["stage_ms"].get(k, 0.0)
            cells += [num(v, 2), f"{100 * v / seq_ms(r):.1f} %"]
        rows.append(" | ".join(cells))
    rows.append(
        " | ".join(["**per pair**"] + [f"**{num(seq_ms(r))}** | 100 %" for r in methods.values()])
    )
    area.tables.append(
        "**Where the time goes** (sequential runs: each stage's total over the median run / "
        "pairs, so the stages "
        "add up; `setup` = TF buffer, frame-stamp pass, grid; `costmap update` = marking + ray "
        "tracing of both sources; `costmap layers` = inflation + fusion at 1 Hz; `read + decode` "
        f"= the rest: a bare `frames()` pass takes {d['read_decode_ms']:.1f} ms/pair)\n\n"
        + table("stage | " + " | ".join(f"{m} ms | share" for m in methods), rows)
    )
    for r in methods.values():
        area.notes += [f"Warning during the run: {w}" for w in r["warnings"] if w not in area.notes]
    if d.get("profile"):
        area.profile = f"one run, method {d['profile']['method']}\n{d['profile']['text']}"
    main = methods.get("xgboost") or next(iter(methods.values()), None)
    if main is None:
        return
    top = sorted(main["stage_ms"].items(), key=lambda kv: -kv[1])[:3]
    area.notes.append(
        "Largest stages: "
        + ", ".join(f"{k} {100 * v / seq_ms(main):.0f} % ({v:.1f} ms)" for k, v in top)
        + " of a sequential run; the cProfile below says which functions."
    )
    outside = main["outside_network_ms"]
    if shipped:
        share, pairs, how = outside / main["ms_per_pair"], main["pairs_per_s"], ""
        measured = f"{outside:.1f} of {main['ms_per_pair']:.1f} ms"
    else:
        det_runs = ctx.areas["detection"].runs if "detection" in ctx.areas else []
        det_data = det_runs[0].data if det_runs else None
        det = det_data["modes"].get(det_data["auto_mode"]) if det_data else None
        if det is None:  # no network figure to add: the budget outside it is what can be said
            budget = 1e3 / PROCESS_PAIRS_S * OUTSIDE_NETWORK
            area.targets.append(
                Target(
                    "Process",
                    "ms outside the network per pair (no shipped detector)",
                    f"≤ {budget:g} ms (10 % of 1/25 s)",
                    f"{outside:.1f} ms",
                    verdict(outside <= budget),
                )  # fmt: skip
            )
            return
        # The stand-in has no network; the real detector's pre/post-processing is outside it too.
        total = outside + det["total"]
        outside += det["total"] - det["inf"]
        share, pairs, how = outside / total, 1e3 / total, " (projected)"
        measured = f"{outside:.1f} ms outside + {det['inf']:.1f} ms stand-in network"
    ok_rate, ok_share = pairs >= PROCESS_PAIRS_S, share <= OUTSIDE_NETWORK
    area.targets += [
        Target("Process", "stereo pairs/s over a shipped recording" + how,
               f"≥ {PROCESS_PAIRS_S:g}", f"{pairs:.1f} pairs/s", verdict(ok_rate) + how),
        Target("Process", "share of time outside the network" + how, f"≤ {OUTSIDE_NETWORK:.0%}",
               f"{share:.0%} ({measured})", verdict(ok_share) + how),
    ]  # fmt: skip


_STATS = re.compile(
    r"^(?P<name>\S.*?)\s{2,}median\s+(?P<median>[\d.]+) ms\s+p95\s+(?P<p95>[\d.]+) ms\s+"
    r"max\s+(?P<max>[\d.]+) ms\s+\(n=(?P<n>\d+)\)"
)


def parse_viewer(text: str) -> dict[str, Any]:
    """The figures ``bench_viewer.py`` prints (it has no machine-readable mode)."""
    out: dict[str, Any] = {"steps": {}}
    for line in text.splitlines():
        if m := _STATS.match(line):
            stats = {k: float(m[k]) for k in ("median", "p95", "max")}
            out["steps"][m["name"].strip()] = {**stats, "n": int(m["n"])}
        elif m := re.match(r"^launch\s+([\d.]+) ms", line):
            out["launch_ms"] = float(m[1])
        elif m := re.match(r"^first frame\s+([\d.]+) ms", line):
            out["first_frame_ms"] = float(m[1])
        elif m := re.match(r"^processing\s+(\d+) frames in ([\d.]+) s", line):
            out["processing"] = {"frames": int(m[1]), "seconds": float(m[2])}
        elif m := re.match(r"^recording\s+(.*)$", line):
            out["recording"] = m[1].strip()
    return out


def viewer_launch(ctx: Context, recording: Path, runs: int) -> list[dict[str, float]]:
    """Seconds from starting ``stereoviz view RECORDING --port 0`` to its URL line (printed once
    the first frame is on the server) and to the page being served (HTTP 200), per run."""
    out = []
    for _ in range(runs):
        export = Path(tempfile.mkdtemp(prefix="view-", dir=ctx.work))
        cmd = [ctx.python, "-m", "stereoviz", "view", str(recording), "--port", "0"]
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        t0 = time.perf_counter()
        p = subprocess.Popen(
            [*cmd, "--export-dir", str(export)],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        )  # fmt: skip
        try:
            url, t_url, t_page, deadline = None, float("nan"), float("nan"), t0 + 120
            assert p.stdout is not None
            while url is None and time.perf_counter() < deadline and p.poll() is None:
                if select.select([p.stdout], [], [], 0.5)[0]:
                    if m := re.search(r"viewer at (http://\S+)", p.stdout.readline()):
                        url, t_url = m[1], time.perf_counter() - t0
            if url is None:
                err = p.stderr.read() if p.poll() is not None and p.stderr else "no URL in 120 s"
                raise RuntimeError(f"stereoviz view printed no URL ({_last_line(err)})")
            while time.perf_counter() < deadline:
                try:
                    with urllib.request.urlopen(url, timeout=5) as resp:
                        resp.read()
                        t_page = time.perf_counter() - t0
                        break
                except OSError:
                    time.sleep(0.05)
            out.append({"url_s": t_url, "page_s": t_page})
        finally:
            p.terminate()
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=15)
    return out


def area_viewer(ctx: Context, area: Area) -> None:
    shipped = SHIPPED_DETECTOR.is_file()
    rec = slice_recording(RECORDING, ctx.work / "tiny.mcap", 1.5) if ctx.quick else RECORDING
    perception = "shipped" if shipped else "ground-truth"
    args = [str(rec), "--frames", "5" if ctx.quick else "60", "--perception", perception]
    d = parse_viewer(bench_or_fail(ctx, area, "viewer", "bench_viewer.py", args, 600, False))
    area.runs[-1].data = d
    if not d["steps"]:
        raise RuntimeError(
            f"bench_viewer.py printed no step timings: {area.runs[-1].stdout[-300:]}"
        )
    area.notes.append(
        f"`bench_viewer.py` on {d.get('recording', rec.name)}. Perception: "
        + (
            "the shipped detector and estimator."
            if shipped
            else "the recording's true objects "
            "(no shipped detector) with real TF, LiDAR, costmap timeline and comparison, so the "
            "scene holds what the viewer would show."
        )  # fmt: skip
    )
    rows = [
        f"{k} | {num(v['median'])} | {num(v['p95'])} | {num(v['max'])} | {v['n']}"
        for k, v in d["steps"].items()
    ]
    area.tables.append(
        "**Server-side time per timeline step** (`ViewerApp.show`: one atomic scene + panel "
        "update; steps one frame period apart)\n\n"
        + table("step | median ms | p95 ms | max ms | steps", rows)
    )
    launches: list[dict[str, float]] = []
    try:
        launches = viewer_launch(ctx, rec, 1 if ctx.quick else 3)
    except Exception as exc:  # reported; the step figures stand
        area.notes.append(f"`stereoviz view` launch not measured: {exc}")
    rows = []
    if "launch_ms" in d:
        rows.append(f"in process: `ViewerApp(...)` → server running | {num(d['launch_ms'], 0)}")
    if "first_frame_ms" in d:
        rows.append(
            f"in process: launch → first frame on the server | {num(d['first_frame_ms'], 0)}"
        )
    if launches:
        url = statistics.median(x["url_s"] for x in launches) * 1e3
        page = statistics.median(x["page_s"] for x in launches) * 1e3
        rows.append(
            f"`stereoviz view` process start → URL printed (first frame ready) | {num(url, 0)}"
        )
        rows.append(f"`stereoviz view` process start → page served (HTTP 200) | {num(page, 0)}")
    if rows:
        n = f"median of {len(launches)} launches" if len(launches) > 1 else "one launch"
        area.tables.append(f"**Launch** ({n})\n\n" + table("from → to | ms", rows))
    name = "processed +1" if "processed +1" in d["steps"] else "raw +1 steps"
    if step := d["steps"].get(name):
        area.targets.append(
            Target(
                "Viewer",
                f"server-side time per timeline step ({name})",
                f"≤ {VIEWER_STEP_MS:g} ms",
                f"{step['median']:.1f} ms median (p95 {step['p95']:.1f} ms)",
                verdict(step["median"] <= VIEWER_STEP_MS),
            )  # fmt: skip
        )


_SIM = re.compile(r"^\s{2}(\S.*?)\s+([\d.]+) ms\s+([\d.]+)/s\s+([\d.]+) ms$")


def area_simulator(ctx: Context, area: Area) -> None:
    args = ["--frames", "1" if ctx.quick else "20"]
    text = bench_or_fail(ctx, area, "simulator", "bench_sim.py", args, 600, False)
    steps = {
        m[1]: {"wall_ms": float(m[2]), "per_s": float(m[3]), "cpu_ms": float(m[4])}
        for m in map(_SIM.match, text.splitlines())
        if m
    }
    area.runs[-1].data = steps
    rows = [
        f"{k} | {num(v['wall_ms'])} | {num(v['per_s'])} | {num(v['cpu_ms'])}"
        for k, v in steps.items()
    ]
    if not rows:
        raise RuntimeError(f"bench_sim.py printed no timings: {_last_line(text)}")
    area.notes.append(f"`bench_sim.py`: {text.strip().splitlines()[0]}. No target; for reference.")
    area.tables.append(table("step | wall ms | per s | CPU ms (all threads)", rows))


AREA_FUNCS: dict[str, tuple[str, Callable[[Context, Area], None]]] = {
    "mcap": ("MCAP reading", area_mcap),
    "detection": ("Detection", area_detection),
    "estimation": ("Estimation and cylinders", area_estimation),
    "costmap": ("Costmap", area_costmap),
    "process": ("End-to-end `stereoviz process`", area_process),
    "viewer": ("Viewer", area_viewer),
    "simulator": ("Simulator (reference)", area_simulator),
}


# --------------------------------------------------------------------------------------------
# The page
# --------------------------------------------------------------------------------------------


def render(areas: list[Area], info: dict[str, Any]) -> str:
    """The Markdown page: machine, targets, then one section per area."""
    m = info["machine"]
    la0, la1 = info["load_start"], info["load_end"]
    usable = m.get("usable_cores")
    cores = f"{m['cores']} cores" + (
        f" ({usable} usable)" if usable not in (None, m["cores"]) else ""
    )
    mode = "quick: tiny inputs, a smoke run (not figures to quote)" if info["quick"] else "full"
    rows = [
        f"machine | {m['cpu']}, {cores}, {m['ram_gib']:.1f} GiB RAM, {m['os']}",
        f"software | Python {m['python']}; " + ", ".join(f"{k} {v}" for k, v in m["libs"].items()),
        f"date | {info['date']}",
        "load average (1, 5, 15 min) | start " + ", ".join(f"{v:.2f}" for v in la0)
        + "; end " + ", ".join(f"{v:.2f}" for v in la1),
        f"commit | {m['commit']}",
        f"command | `{info['command']}`",
        f"mode | {mode}",
        f"duration | {info['seconds']:.0f} s",
    ]  # fmt: skip
    lines = [
        "# Benchmarks",
        "",
        "Written by `benchmarks/run_all.py`; rerun it rather than editing this page. Figures are "
        "medians of repeated runs after warm-up; a ratio compares two figures measured in the "
        "same run. Each benchmark's docstring says exactly what it times.",
        "",
        table("run | ", rows, "ll"),
        "",
    ]
    busiest = max(la0[0], la1[0])
    if busiest > 0.5 * (m["cores"] or 1):
        lines += [
            f"> **The machine was busy** (load average up to {busiest:.1f} on {m['cores']} "
            "cores): other work shared the CPUs, so wall times are stretched. CPU-time columns "
            "are steadier; rerun on a quiet machine before quoting wall times.",
            "",
        ]
    rows = [
        f"{t.area} | {t.name} | {t.target} | {t.measured} | **{t.status}**"
        for a in areas
        for t in a.targets
    ]
    rows += [f"{a.title} | benchmark failed | | {a.error} | **ERROR**" for a in areas if a.error]
    lines += [
        "## Targets",
        "",
        table("area | what | target | measured | result", rows, "lllll"),
        "",
    ]
    for a in areas:
        lines += [f"## {a.title}", ""]
        if a.error:
            lines += [f"**ERROR**: {a.error}", ""]
            for r in a.runs:
                tail = r.stdout.strip().splitlines()[-10:] + r.stderr.strip().splitlines()[-15:]
                lines += ["```", *tail, "```", ""] if tail else []
        for part in (*a.notes, *a.tables):
            lines += [part, ""]
        if a.profile:
            what, _, text = a.profile.partition("\n")
            lines += [f"<details><summary>cProfile, {what}: functions by own time</summary>", ""]
            lines += ["```", text, "```", "", "</details>", ""]
        if a.runs:
            cmds = ", ".join(f"`{shown_command(r.cmd, info.get('work'))}`" for r in a.runs)
            lines += [f"Measured by {cmds} ({a.seconds:.0f} s).", ""]
    return "\n".join(lines).rstrip() + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny inputs (CI smoke), about 1 min")
    ap.add_argument("--only", help=f"comma list of areas: {', '.join(AREAS)}")
    ap.add_argument(
        "--out",
        type=Path,
        help="page (default docs/benchmarks.md; quick: build/benchmarks-quick.md)",
    )
    ap.add_argument("--json", type=Path, help="also write every collected figure here")
    args = ap.parse_args(argv)
    keys = AREAS
    if args.only:
        keys = tuple(k.strip() for k in args.only.split(",") if k.strip())
        if bad := [k for k in keys if k not in AREAS]:
            ap.error(f"--only: expected some of {', '.join(AREAS)}, got {', '.join(bad)}")
    out = args.out or REPO / ("build/benchmarks-quick.md" if args.quick else "docs/benchmarks.md")
    shown = list(sys.argv[1:] if argv is None else argv)
    command = shlex.join([".venv/bin/python", "benchmarks/run_all.py", *shown])

    t0 = time.perf_counter()
    load_start = load_average()
    date = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    areas = []
    with tempfile.TemporaryDirectory(prefix="stereoviz-bench-") as tmp:
        ctx = Context(quick=args.quick, work=Path(tmp))
        for key in keys:
            title, fn = AREA_FUNCS[key]
            area = ctx.areas[key] = Area(key, title)
            ta = time.perf_counter()
            try:
                fn(ctx, area)
            except Exception as exc:  # one failing benchmark must not end the run
                area.error = f"{type(exc).__name__}: {exc}"
                ctx.log(f"[{key}] ERROR {area.error}")
            area.seconds = time.perf_counter() - ta
            areas.append(area)
    info = {
        "machine": machine_info(),
        "date": date,
        "load_start": load_start,
        "load_end": load_average(),
        "command": command,
        "quick": args.quick,
        "seconds": time.perf_counter() - t0,
        "work": str(ctx.work),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render(areas, info))
    print(f"wrote {out} in {info['seconds']:.0f} s")
    if args.json:
        dump = {"info": info, "areas": [asdict(a) for a in areas]}
        args.json.write_text(json.dumps(dump, indent=1, default=str))
    if failed := [a.key for a in areas if a.error]:
        print(f"errors in: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
