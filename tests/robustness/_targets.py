"""The four consumers a damaged recording goes through, run in-process under a watchdog.

Each target opens a recording file and does what its user-facing counterpart does:

``reader``  :class:`~stereoviz.io.mcap_reader.Recording`: topics, span, every raw message
            (file and log-time order), every typed one, TF, ground truth, frame stamps and
            every synchronised frame.
``info``    :func:`stereoviz.io.info.summarize` with ``check=True``, as text and JSON.
``process`` :func:`stereoviz.process.process_recording` with a detector stand-in that finds
            nothing (no trained model needed) and ``method="analytic"``.
``viewer``  the viewer's loader, :class:`stereoviz.ui.source.RecordingSource` over
            ``Recording``: open, then the view of every step (each a seek by stamp).

:func:`run_target` classifies the result: ``ok`` (data came back), ``error`` (one of our own
errors, with a one-line message), or a failure: ``crash`` (any other exception), ``timeout``
(the per-variant wall-clock limit, by SIGALRM), ``memory`` (tracemalloc peak or RSS growth
above the cap, or a MemoryError under the workers' address-space limit),
``bad_message`` (our error but an empty or multi-line message) or ``foreign_warning`` (a
warning that is not a :class:`~stereoviz.errors.RecordingWarning`, i.e. noise a user would see
on the console from numpy or a library).
"""

from __future__ import annotations

import os
import resource
import signal
import time
import traceback
import tracemalloc
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

FAILURES = ("crash", "timeout", "memory", "bad_message", "foreign_warning")
TARGETS = ("reader", "info", "process", "viewer")


class NoDetections:
    """Detector stand-in: finds nothing in any image (the trained detector is not needed to
    exercise reading, synchronisation, TF, LiDAR costmaps and writing)."""

    calls = 0

    def detect_pair(self, left: Any, right: Any) -> tuple[list, list]:
        assert left.ndim == 3 and left.shape[2] == 3 and right.shape == left.shape
        NoDetections.calls += 1
        return [], []

    def detect(self, image: Any) -> list:
        return []


class _Timeout(BaseException):
    """Raised by the watchdog. A BaseException, so ``except Exception`` cannot swallow it."""


@dataclass(frozen=True)
class Outcome:
    """What one target did with one variant. ``status`` is ``ok``, ``error`` or a failure;
    ``detail`` the error line, the traceback's last line or the figure that broke a limit."""

    target: str
    status: str
    detail: str = ""
    seconds: float = 0.0
    peak_bytes: int = 0
    cpu_s: float = 0.0

    @property
    def failed(self) -> bool:
        return self.status in FAILURES


def _alarm(signum: int, frame: Any) -> None:
    raise _Timeout()


# -- the targets --------------------------------------------------------------------------


def read_everything(path: Path) -> str:
    from stereoviz.io.mcap_reader import Recording

    with Recording(path) as rec:
        topics = rec.topics
        _ = rec.start_ns, rec.end_ns, rec.duration_s, rec.message_count, rec.skipped_topics
        _ = rec.metadata_names, rec.attachment_names
        tm = rec.topic_map
        n_raw = sum(1 for _ in rec.raw_messages(log_time_order=False))
        n_sorted = sum(1 for _ in rec.raw_messages())
        assert n_raw == n_sorted, (n_raw, n_sorted)
        # Images are decoded by frames() below (and by the viewer and process targets):
        # decoding them here too would only triple the JPEG work.
        images = {tm.left_image, tm.right_image}
        n_typed = sum(1 for _ in rec.messages([t.name for t in topics if t.name not in images]))
        rec.tf_buffer()
        rec.ground_truth()
        frames = 0
        if tm.left_image and tm.right_image:
            rec.frame_stamps()
            frames = sum(1 for _ in rec.frames())
            _ = rec.sync_report
        return f"{len(topics)} topics, {n_raw} messages, {n_typed} typed, {frames} frames"


def info(path: Path) -> str:
    from stereoviz.io.info import format_text, summarize, to_json

    report = summarize(path, check=True)
    format_text(report)
    to_json(report)
    return f"{report.message_count} messages, {len(report.damage)} damage notes"


def process(path: Path, out_dir: Path) -> str:
    from stereoviz.engine import EngineParams
    from stereoviz.process import process_recording

    out = out_dir / "processed.mcap"
    summary = process_recording(
        path,
        out,
        detector=NoDetections(),
        method="analytic",
        progress=False,
        # a coarse, small grid: the costmap code is not what these variants exercise
        params=EngineParams(resolution=0.1, padding_m=2.0),
    )
    assert out.is_file()
    return f"{summary.frames} frames processed"


def viewer(path: Path) -> str:
    from stereoviz.io.mcap_reader import Recording
    from stereoviz.ui.source import RecordingSource

    src = RecordingSource(path, Recording)
    try:
        for i in range(src.n_frames):
            src.view(i)
        return f"{src.n_frames} steps viewed"
    finally:
        src.close()


def _max_rss() -> int:
    """This process's peak resident memory so far, bytes (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def run_target(
    target: str,
    path: Path,
    out_dir: Path,
    *,
    time_limit_s: float = 10.0,
    memory_cap_bytes: int = 256 * 2**20,
    trace_memory: bool = True,
) -> Outcome:
    """Run one target on one file under the watchdog and classify what happened.

    Memory, two ways: the process's peak RSS may not grow by more than ``memory_cap_bytes``
    during the run (cheap, always), and with ``trace_memory`` the tracemalloc peak (every
    Python and numpy allocation, even of untouched pages) may not exceed it either. A
    MemoryError (under the address-space limit :func:`run_share` sets) is ``memory`` too."""
    from stereoviz.errors import RecordingWarning, StereovizError

    fn: Callable[[], str] = {
        "reader": lambda: read_everything(path),
        "info": lambda: info(path),
        "process": lambda: process(path, out_dir),
        "viewer": lambda: viewer(path),
    }[target]
    status, detail = "ok", ""
    old = signal.signal(signal.SIGALRM, _alarm)
    if trace_memory:
        tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    peak, rss0 = 0, _max_rss()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            signal.setitimer(signal.ITIMER_REAL, time_limit_s)
            try:
                detail = fn()
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
        foreign = [w for w in caught if not issubclass(w.category, RecordingWarning)]
        if foreign:
            w = foreign[0]
            status = "foreign_warning"
            detail = f"{w.category.__name__}: {w.message} ({w.filename}:{w.lineno})"
    except _Timeout:
        status, detail = "timeout", f"still running after {time_limit_s} s"
    except MemoryError as exc:
        status, detail = "memory", f"MemoryError: {exc}"
    except StereovizError as exc:
        text = str(exc)
        status = "error" if text.strip() and "\n" not in text else "bad_message"
        detail = f"{type(exc).__name__}: {text}"
    except Exception as exc:  # noqa: BLE001 - what the suite is looking for
        status = "crash"
        tb = traceback.extract_tb(exc.__traceback__)[-1]
        detail = f"{type(exc).__name__}: {exc} ({Path(tb.filename).name}:{tb.lineno})"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        if trace_memory:
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    grown = _max_rss() - rss0
    if status not in ("crash", "timeout", "memory"):
        if peak > memory_cap_bytes:
            status, detail = "memory", f"peak {peak / 2**20:.0f} MiB traced ({status}: {detail})"
        elif grown > memory_cap_bytes:
            status, detail = "memory", f"peak RSS grew {grown / 2**20:.0f} MiB ({status}: {detail})"
    return Outcome(target, status, detail, seconds, peak, cpu)


# -- many variants, in worker processes ----------------------------------------------------


@dataclass(frozen=True)
class Result:
    """One (variant, target) run, as a worker reports it."""

    index: int
    label: str
    kind: str
    outcome: Outcome


def _address_space() -> int:
    """Virtual memory this process has mapped now, bytes."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[0]) * resource.getpagesize()


def run_share(
    files: list[str],
    n: int,
    seed: int,
    share: int,
    shares: int,
    options: dict[str, Any],
    targets: tuple[str, ...] = TARGETS,
    only: int | None = None,
    *,
    trace_every: int = 1,
    address_space_cap: int | None = None,
) -> list[Result]:
    """Run every ``shares``-th variant (from ``share``) of ``iter_variants(files, n, seed)``
    through ``targets``, in this process. ``options``: :func:`run_target` keywords;
    tracemalloc runs for every ``trace_every``-th variant (it doubles the time);
    ``address_space_cap``: bytes of virtual memory the runs may map beyond what the process
    has mapped now (``RLIMIT_AS``: a blow-up becomes a MemoryError instead of swapping the
    machine); the old limit is restored at the end."""
    import tempfile

    import _mutate as M

    sources = [M.load_source(Path(f).name, Path(f).read_bytes()) for f in files]
    out: list[Result] = []
    old_limit = resource.getrlimit(resource.RLIMIT_AS)
    try:
        with tempfile.TemporaryDirectory(prefix="stereoviz-variant-") as tmp:
            path, out_dir = Path(tmp) / "variant.mcap", Path(tmp) / "out"
            out_dir.mkdir()
            # Warm up on a pristine source: imports and caches must not count as growth.
            path.write_bytes(sources[0].data)
            for target in targets:
                run_target(target, path, out_dir, **{**options, "trace_memory": False})
            if address_space_cap is not None and os.path.exists("/proc/self/statm"):
                soft = _address_space() + address_space_cap
                if old_limit[1] == resource.RLIM_INFINITY or soft < old_limit[1]:
                    resource.setrlimit(resource.RLIMIT_AS, (soft, old_limit[1]))
            for i, v in enumerate(M.iter_variants(sources, n, seed)):
                if (only is not None and i != only) or (only is None and i % shares != share):
                    continue
                path.write_bytes(v.data)
                trace = options.get("trace_memory", True) and i % max(trace_every, 1) == 0
                for target in targets:
                    o = run_target(target, path, out_dir, **{**options, "trace_memory": trace})
                    out.append(Result(i, v.label, v.kind, o))
    finally:
        resource.setrlimit(resource.RLIMIT_AS, old_limit)
    return out


def run_parallel(
    files: list[Path],
    n: int,
    seed: int,
    *,
    jobs: int = 2,
    targets: tuple[str, ...] = TARGETS,
    trace_every: int = 1,
    address_space_cap: int | None = 2 * 2**30,
    **options: Any,
) -> list[Result]:
    """:func:`run_share` over ``jobs`` fresh worker processes (spawned, so no thread or lock
    state of this process is inherited), results in variant order. ``jobs=1`` runs here,
    without the address-space limit (it would bind this whole process)."""
    names = [str(f) for f in files]
    if jobs <= 1:
        return run_share(names, n, seed, 0, 1, options, targets, trace_every=trace_every)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    ctx = multiprocessing.get_context("spawn")
    extra = {"trace_every": trace_every, "address_space_cap": address_space_cap}
    with ProcessPoolExecutor(jobs, mp_context=ctx) as pool:
        futures = [
            pool.submit(run_share, names, n, seed, k, jobs, options, targets, None, **extra)
            for k in range(jobs)
        ]
        results = [r for f in futures for r in f.result()]
    return sorted(results, key=lambda r: (r.index, targets.index(r.outcome.target)))
