"""MCAP reading: rates per message kind, seeking a >= 1 GB recording, peak RSS while streaming.

    .venv/bin/python benchmarks/bench_mcap.py [--size-mb 1100] [--repeat 5] [--json OUT.json]
    .venv/bin/python benchmarks/bench_mcap.py --quick        # small files, for CI smoke

Prints three tables (medians of ``--repeat`` passes after one warm-up pass):

* **read / decode**, per message kind: messages/s and MB/s (of message payload) for a raw pass
  (``Recording.raw_messages``: records, chunks decompressed, no CDR) and a decoded pass
  (``Recording.messages``: CDR decoded and converted to our dataclasses; a JPEG is decoded to
  pixels). Kinds: the shipped recording's JPEG images and 720-ray scans, and generated files of
  640x480 ``rgb8`` images and 32768-point ``PointCloud2`` clouds (x, y, z, intensity).
* **seek to the middle** of a generated recording of ``--size-mb`` (the shipped recording
  repeated with shifted log times and header stamps, raw-copied; zstd chunks), written once
  with and once without chunk/message indexes: time from opening the file to the first raw
  message, the first decoded image (topic named) and the first synchronised frame (topics
  discovered first: without an index that walks the file) at half its length, with the page
  cache dropped for the file (``posix_fadvise(DONTNEED)``, cold) and warm; plus how many bytes
  each seek read. Both files live in a temporary folder and are deleted at the end.
* **CDR decode per message type**: µs per message of mcap_ros2's decoder and of stereoviz's
  compiled one (:mod:`stereoviz.io.cdr_decode`) on the same payloads (every message of each type
  in the shipped recording and the generated image and cloud files; no conversion), and the
  ratio; plus ms per frame of a bare ``Recording.frames()`` pass over the shipped recording with
  each decoder (alternating; the ratio is the figure to compare across loaded machines).
* **peak RSS while streaming**: a child process streams ``Recording.frames()`` (both images
  decoded, scan, odometry) over recordings 1x and 3x as long, and ``raw_messages()`` over a
  third of the large file and over all of it; VmHWM from ``/proc/self/status`` before and after.
  Flat means the 3x run peaks within 10 % (and 16 MiB) of the 1x run.

No assertions; a seek that returns an item before the middle raises.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereoviz.io.mcap_reader import Recording  # noqa: E402
from stereoviz.io.mcap_writer import RecordingWriter  # noqa: E402
from stereoviz.types import CameraInfo, ImageFrame, PointCloud  # noqa: E402

SOURCE = REPO / "recordings" / "default.mcap"
MB = 1e6
#: Types whose CDR payload starts with ``std_msgs/Header`` (stamp at bytes 4..12).
HEADER_FIRST = {
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/Image",
    "sensor_msgs/msg/CameraInfo",
    "sensor_msgs/msg/LaserScan",
    "sensor_msgs/msg/PointCloud2",
    "nav_msgs/msg/Odometry",
    "vision_msgs/msg/Detection2DArray",
}
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
#: Copied once (the first copy): latched static TF, and the simulator's 1 Hz object truth whose
#: nested markers the byte patcher does not rewrite (the pipeline never reads it).
COPY_ONCE = ("/tf_static", "/ground_truth/objects")
FLAT_TOLERANCE = 0.10
FLAT_SLACK_MB = 16.0


# --------------------------------------------------------------------------------------------
# Generating long recordings by raw copy
# --------------------------------------------------------------------------------------------


def _put_stamp(buf: bytearray, pos: int, stamp_ns: int) -> None:
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    struct.pack_into("<iI", buf, pos, sec, nsec)


def _get_stamp(buf: bytes | bytearray, pos: int) -> int:
    sec, nsec = struct.unpack_from("<iI", buf, pos)
    return sec * 1_000_000_000 + nsec


def shift_header_stamps(schema_name: str, data: bytes, shift_ns: int) -> bytes:
    """``data`` (little-endian CDR) with its header stamp(s) moved by ``shift_ns``.

    Header-first types get the top-level stamp moved; ``TFMessage`` every transform's stamp
    (walking the CDR: alignment is relative to the byte after the 4-byte encapsulation).
    Other types come back unchanged.
    """
    if shift_ns == 0 or len(data) < 12 or data[1] != 1:  # only little-endian CDR is patched
        return data
    buf = bytearray(data)
    if schema_name in HEADER_FIRST:
        _put_stamp(buf, 4, _get_stamp(buf, 4) + shift_ns)
    elif schema_name == TF_MESSAGE:
        base = 4
        (count,) = struct.unpack_from("<I", buf, base)
        pos = 4
        for _ in range(count):
            pos += -pos % 4
            _put_stamp(buf, base + pos, _get_stamp(buf, base + pos) + shift_ns)
            pos += 8
            for _string in range(2):  # header.frame_id, child_frame_id
                pos += -pos % 4
                (n,) = struct.unpack_from("<I", buf, base + pos)
                pos += 4 + n
            pos += -pos % 8
            pos += 7 * 8  # translation xyz + rotation xyzw, float64
    return bytes(buf)


@dataclass(frozen=True)
class LongRecording:
    """A generated recording: ``copies`` of the source, ``period_ns`` apart."""

    path: Path
    copies: int
    period_ns: int
    messages: int
    size_bytes: int
    seconds: float


def write_long_recording(
    source: Path, out: Path, copies: int, *, index: bool = True, compression: str = "zstd"
) -> LongRecording:
    """Repeat ``source`` ``copies`` times into ``out``: copy k has log times, publish times and
    header stamps shifted by k x (its span rounded up to whole seconds + 1 s), raw-copied
    through :meth:`RecordingWriter.write_raw`. ``index=False`` writes no chunk/message indexes
    (a reader must walk the file to seek)."""
    t0 = time.perf_counter()
    with Recording(source) as rec:
        span = rec.end_ns - rec.start_ns
        period = (math.ceil(span / 1e9) + 1) * 1_000_000_000
        msgs = []
        for m in rec.raw_messages():
            schema = rec.channel_schema(m.channel_id)
            msgs.append((m.topic, schema, m.data, m.log_time_ns, m.publish_time_ns))
    n = 0
    with RecordingWriter(out, index=index, compression=compression) as w:
        for k in range(copies):
            shift = k * period
            for topic, schema, data, log_t, pub_t in msgs:
                if k and topic in COPY_ONCE:
                    continue
                payload = shift_header_stamps(schema[0], data, shift)
                w.write_raw(topic, *schema[:3], schema[3], payload, log_t + shift, pub_t + shift)
                n += 1
    return LongRecording(out, copies, period, n, out.stat().st_size, time.perf_counter() - t0)


def write_raw_images(out: Path, count: int, seed: int = 0) -> Path:
    """``count`` 640x480 rgb8 ``sensor_msgs/Image`` frames (textured noise) on /camera/image_raw,
    with a CameraInfo each, at 10 Hz."""
    rng = np.random.default_rng(seed)
    blocks = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    base = np.kron(blocks, np.ones((16, 16, 1), np.uint8))
    k = np.array([[460.0, 0, 319.5], [0, 460.0, 239.5], [0, 0, 1]])
    p = np.c_[k, np.zeros(3)]
    with RecordingWriter(out) as w:
        for i in range(count):
            stamp = 1_714_564_800_000_000_000 + i * 100_000_000
            img = np.roll(base, i, axis=1)
            w.write_value("/camera/image_raw", ImageFrame(stamp, "camera", "rgb8", img))
            info = CameraInfo(stamp, "camera", 640, 480, "plumb_bob", np.zeros(5), k, np.eye(3), p)
            w.write_value("/camera/camera_info", info)
    return out


def write_point_clouds(out: Path, count: int, points: int = 32768, seed: int = 0) -> Path:
    """``count`` unordered PointCloud2 (x, y, z, intensity float32) of ``points`` each on
    /points, at 10 Hz: a 32-beam-like spread of returns within 30 m."""
    rng = np.random.default_rng(seed)
    with RecordingWriter(out) as w:
        for i in range(count):
            stamp = 1_714_564_800_000_000_000 + i * 100_000_000
            az = rng.uniform(-np.pi, np.pi, points)
            el = rng.uniform(-0.3, 0.3, points)
            r = rng.uniform(0.5, 30.0, points)
            xyz = np.c_[r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)]
            cloud = PointCloud(
                stamp, "lidar", xyz.astype(np.float32), rng.random(points).astype(np.float32)
            )
            w.write_value("/points", cloud)
    return out


# --------------------------------------------------------------------------------------------
# Measurements
# --------------------------------------------------------------------------------------------


def median_s(fn: Callable[[], Any], repeat: int, warmup: int = 1) -> float:
    """Median wall seconds of ``fn()`` over ``repeat`` runs after ``warmup`` runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_decode(cases: list[tuple[str, Path, str]], repeat: int) -> list[dict[str, Any]]:
    """Per (kind, file, topic): raw and decoded passes over every message of the topic."""
    rows = []
    for kind, path, topic in cases:
        with Recording(path) as rec:
            raw = list(rec.raw_messages([topic]))
            count, payload = len(raw), sum(len(m.data) for m in raw)
            del raw

            def raw_pass(rec: Recording = rec, topic: str = topic) -> None:
                for _ in rec.raw_messages([topic]):
                    pass

            def decoded_pass(rec: Recording = rec, topic: str = topic) -> None:
                for _ in rec.messages([topic]):
                    pass

            t_raw = median_s(raw_pass, repeat)
            t_dec = median_s(decoded_pass, repeat)
        rows.append(
            {
                "kind": kind,
                "file": path.name,
                "topic": topic,
                "messages": count,
                "payload_mb": payload / MB,
                "raw_msgs_s": count / t_raw,
                "raw_mb_s": payload / MB / t_raw,
                "decoded_msgs_s": count / t_dec,
                "decoded_mb_s": payload / MB / t_dec,
                "decoded_us_per_msg": t_dec / count * 1e6,
            }
        )
    return rows


def _mcap_ros2_only() -> Any:
    """A context in which the reader's compiled decoder declines (mcap_ros2's decodes)."""
    from unittest import mock

    from stereoviz.io import cdr_decode

    def declined(name: str, text: Any) -> Any:
        raise cdr_decode.UnsupportedSchema(f"{name}: benchmarking mcap_ros2")

    return mock.patch.object(cdr_decode, "compile_decoder", declined)


def bench_cdr(files: list[Path], repeat: int) -> list[dict[str, Any]]:
    """Per message type in ``files``: µs/message for mcap_ros2's decoder and the compiled one
    over the same payloads (bytes, as each is given them in the reader), medians."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    from stereoviz.io.cdr_decode import compile_decoder

    by_type: dict[str, tuple[Schema, list[bytes]]] = {}
    for path in files:
        with Recording(path) as rec:
            for m in rec.raw_messages():
                name, enc, text, msg_enc = rec.channel_schema(m.channel_id)
                if enc != "ros2msg" or msg_enc != "cdr":
                    continue
                schema = Schema(id=len(by_type) + 1, name=name, encoding=enc, data=text)
                entry = by_type.setdefault(name, (schema, []))
                entry[1].append(m.data)
    rows = []
    for name, (schema, payloads) in by_type.items():
        slow = DecoderFactory().decoder_for("cdr", schema)
        fast = compile_decoder(name, schema.data)
        assert slow is not None

        def run(fn: Callable[[bytes], Any], payloads: list[bytes] = payloads) -> None:
            for data in payloads:
                fn(data)

        t_slow = median_s(lambda slow=slow: run(slow), repeat)
        t_fast = median_s(lambda fast=fast: run(fast), repeat)
        n = len(payloads)
        rows.append(
            {
                "type": name,
                "messages": n,
                "mean_bytes": sum(map(len, payloads)) / n,
                "mcap_ros2_us": t_slow / n * 1e6,
                "compiled_us": t_fast / n * 1e6,
                "ratio": t_slow / t_fast,
            }
        )
    rows.sort(key=lambda r: -r["mcap_ros2_us"] * r["messages"])
    return rows


def bench_frames_decoders(source: Path, repeat: int) -> dict[str, Any]:
    """ms/frame of a bare ``frames()`` pass with mcap_ros2's decoder and the compiled one,
    alternating (``repeat`` passes each, after one warm-up pair), medians."""

    def one() -> tuple[float, int]:
        with Recording(source) as rec:
            t0, n = time.perf_counter(), 0
            for _ in rec.frames():
                n += 1
            return time.perf_counter() - t0, n

    times: dict[str, list[float]] = {"mcap_ros2": [], "compiled": []}
    frames = 0
    for i in range(repeat + 1):
        with _mcap_ros2_only():
            dt_slow, frames = one()
        dt_fast, _ = one()
        if i:  # the first pair warms imports, caches and the page cache
            times["mcap_ros2"].append(dt_slow)
            times["compiled"].append(dt_fast)
    slow = statistics.median(times["mcap_ros2"]) / max(frames, 1) * 1e3
    fast = statistics.median(times["compiled"]) / max(frames, 1) * 1e3
    return {
        "file": source.name,
        "frames": frames,
        "mcap_ros2_ms_per_frame": slow,
        "compiled_ms_per_frame": fast,
        "ratio": slow / fast,
    }


def drop_page_cache(path: Path) -> bool:
    """Ask the kernel to forget this file's cached pages (clean pages only; just this file)."""
    if not hasattr(os, "posix_fadvise"):
        return False
    fd = os.open(path, os.O_RDONLY)
    try:
        os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
    finally:
        os.close(fd)
    return True


def _seek_once(
    path: Path, what: str, mid_log: int, mid_stamp: int, topic: str
) -> tuple[float, int]:
    """(seconds from open to the first item at the middle, bytes read) for one fresh reader.
    ``topic``: the image topic of a ``decoded image`` seek (named, so no topic discovery)."""
    t0 = time.perf_counter()
    with Recording(path) as rec:
        if what == "raw message":
            item: Any = next(rec.raw_messages(start_ns=mid_log))
            got = item.log_time_ns
        elif what == "decoded image":
            _, got, _ = next(rec.messages([topic], start_ns=mid_log))
        else:
            got = next(rec.frames(mid_stamp)).stamp_ns
        dt = time.perf_counter() - t0
        target = mid_log if what != "stereo frame" else mid_stamp
        if got < target:
            raise RuntimeError(f"{path.name}: seek for {what} returned {got} < {target}")
        return dt, rec.bytes_read


def bench_seek(files: dict[str, Path], repeat: int) -> list[dict[str, Any]]:
    """Seek to the middle of each file: cold (page cache dropped) and warm, median of repeats."""
    rows = []
    for label, path in files.items():
        with Recording(path) as rec:
            mid_log = (rec.start_ns + rec.end_ns) // 2
            # Header stamps run on the log clock minus the transport latency: the first left
            # image says by how much.
            topic = rec.topic_map.left_image
            assert topic is not None
            first = next(rec.raw_messages([topic]))
            from stereoviz.io.ros_decode import cdr_header_stamp

            offset = first.log_time_ns - (cdr_header_stamp(first.data) or first.log_time_ns)
            mid_stamp = mid_log - offset
            has_index = rec.has_index
        for what in ("raw message", "decoded image", "stereo frame"):
            for cache in ("cold", "warm"):
                times, read = [], 0
                reps = repeat if has_index else max(1, min(repeat, 2))
                if cache == "warm":
                    _seek_once(path, what, mid_log, mid_stamp, topic)  # warm-up
                for _ in range(reps):
                    if cache == "cold" and not drop_page_cache(path):
                        break
                    dt, read = _seek_once(path, what, mid_log, mid_stamp, topic)
                    times.append(dt)
                if not times:
                    continue
                rows.append(
                    {
                        "file": label,
                        "indexed": has_index,
                        "size_mb": path.stat().st_size / MB,
                        "what": what,
                        "cache": cache,
                        "median_ms": statistics.median(times) * 1e3,
                        "runs": len(times),
                        "read_mb": read / MB,
                    }
                )
    return rows


def _vm_kb(field: str) -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return float(line.split()[1])
    return float("nan")


def rss_child(path: Path, mode: str, fraction: float) -> dict[str, Any]:
    """Stream ``path`` in this process; VmHWM (MiB) before and after. ``mode``: ``frames`` (all
    of it) or ``raw`` (``fraction`` of it, from its start, by log time)."""
    with Recording(path) as rec:
        end_log = rec.start_ns + int((rec.end_ns - rec.start_ns) * fraction) + 1
        # Warm the imports and decoders the stream will use, so "before" holds them.
        if mode == "frames":
            next(rec.frames())
        before = _vm_kb("VmHWM") / 1024
        t0 = time.perf_counter()
        items = 0
        if mode == "frames":
            for _ in rec.frames():
                items += 1
        else:
            for _ in rec.raw_messages(end_ns=end_log):
                items += 1
        seconds = time.perf_counter() - t0
        last = rec.end_ns if mode == "frames" else min(end_log, rec.end_ns)
        duration = (last - rec.start_ns) / 1e9
    return {
        "mode": mode,
        "file": path.name,
        "fraction": fraction,
        "duration_s": duration,
        "items": items,
        "seconds": seconds,
        "baseline_mb": before,
        "peak_mb": _vm_kb("VmHWM") / 1024,
    }


def _run_child(path: Path, mode: str, fraction: float) -> dict[str, Any]:
    cmd = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--rss-child",
        str(path),
        "--rss-mode",
        mode,
        "--rss-fraction",
        str(fraction),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=900)
    if out.returncode != 0:
        raise RuntimeError(f"RSS child on {path.name} failed: {out.stderr.strip()[-500:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_rss(short: Path, long: Path, big: Path | None) -> list[dict[str, Any]]:
    """Peak RSS of streaming frames over ``short`` vs ``long`` (3x), raw over a third of
    ``big`` vs all of it. Each measurement in a fresh child process."""
    rows = [_run_child(short, "frames", 1.0), _run_child(long, "frames", 1.0)]
    if big is not None:
        rows += [_run_child(big, "raw", 1 / 3), _run_child(big, "raw", 1.0)]
    return rows


def flat(one: dict[str, Any], three: dict[str, Any]) -> bool:
    """Whether the 3x run's peak stays within the tolerance of the 1x run's."""
    growth = three["peak_mb"] - one["peak_mb"]
    return growth <= max(FLAT_TOLERANCE * one["peak_mb"], FLAT_SLACK_MB)


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------


def print_decode(rows: list[dict[str, Any]]) -> None:
    print("\nRead and decode, per message kind (payload MB; medians)")
    print(
        f"{'kind':<22} {'msgs':>6} {'MB':>7} {'raw msg/s':>10} {'raw MB/s':>9} "
        f"{'decoded msg/s':>14} {'MB/s':>8} {'µs/msg':>8}"
    )
    for r in rows:
        print(
            f"{r['kind']:<22} {r['messages']:>6} {r['payload_mb']:>7.1f} {r['raw_msgs_s']:>10.0f} "
            f"{r['raw_mb_s']:>9.0f} {r['decoded_msgs_s']:>14.0f} {r['decoded_mb_s']:>8.1f} "
            f"{r['decoded_us_per_msg']:>8.0f}"
        )


def print_cdr(rows: list[dict[str, Any]], frames: dict[str, Any]) -> None:
    print("\nCDR decode per message type: mcap_ros2 vs compiled (µs/message; medians)")
    print(f"{'type':<36} {'msgs':>6} {'bytes':>8} {'mcap_ros2':>10} {'compiled':>9} {'ratio':>7}")
    for r in rows:
        print(
            f"{r['type']:<36} {r['messages']:>6} {r['mean_bytes']:>8.0f} "
            f"{r['mcap_ros2_us']:>10.1f} {r['compiled_us']:>9.1f} {r['ratio']:>6.1f}x"
        )
    print(
        f"  frames() over {frames['file']} ({frames['frames']} frames): mcap_ros2 "
        f"{frames['mcap_ros2_ms_per_frame']:.2f} ms/frame, compiled "
        f"{frames['compiled_ms_per_frame']:.2f} ms/frame ({frames['ratio']:.2f}x)"
    )


def print_seek(rows: list[dict[str, Any]]) -> None:
    print("\nSeek to the middle: open + first item at half the recording (fresh reader each run)")
    print(
        f"{'file':<12} {'MB':>6} {'index':>5} {'first':<14} {'cache':<5} {'ms':>9} {'read MB':>8}"
    )
    for r in rows:
        print(
            f"{r['file']:<12} {r['size_mb']:>6.0f} {'yes' if r['indexed'] else 'no':>5} "
            f"{r['what']:<14} {r['cache']:<5} {r['median_ms']:>9.1f} {r['read_mb']:>8.1f}"
        )
    by = {(r["indexed"], r["what"], r["cache"]): r["median_ms"] for r in rows}
    for what in ("raw message", "decoded image", "stereo frame"):
        for cache in ("cold", "warm"):
            a, b = by.get((True, what, cache)), by.get((False, what, cache))
            if a and b:
                print(f"  {what}, {cache}: without index {b / a:.1f}x the time")


def print_rss(rows: list[dict[str, Any]]) -> None:
    print("\nPeak RSS while streaming (VmHWM of a fresh process; MiB)")
    print(f"{'mode':<7} {'file':<18} {'span s':>7} {'items':>7} {'s':>6} {'before':>7} {'peak':>7}")
    for r in rows:
        print(
            f"{r['mode']:<7} {r['file']:<18} {r['duration_s']:>7.0f} {r['items']:>7} "
            f"{r['seconds']:>6.1f} {r['baseline_mb']:>7.0f} {r['peak_mb']:>7.0f}"
        )
    for a, b in zip(rows[::2], rows[1::2], strict=False):
        verdict = "flat" if flat(a, b) else "GROWS"
        print(
            f"  {a['mode']}: 3x the length peaks {b['peak_mb'] - a['peak_mb']:+.1f} MiB vs 1x "
            f"({verdict})"
        )


def run(
    *,
    size_mb: float = 1100.0,
    repeat: int = 5,
    rss_copies: int = 2,
    source: Path = SOURCE,
    workdir: Path | None = None,
    small_messages: int | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Generate the inputs in a temporary folder (in ``workdir``), measure, delete them; return
    the figures. ``small_messages``: how many rgb8 images and point clouds to generate (default
    150, 30 below 200 MB)."""
    tmp = tempfile.TemporaryDirectory(prefix="bench-mcap-", dir=workdir)
    work = Path(tmp.name)
    try:
        log(f"source {source.name} ({source.stat().st_size / MB:.1f} MB); work in {work}")
        copies = max(1, math.ceil(size_mb * MB / source.stat().st_size))
        gen = []
        big = write_long_recording(source, work / "long_indexed.mcap", copies, index=True)
        gen.append(big)
        flat_file = write_long_recording(source, work / "long_unindexed.mcap", copies, index=False)
        gen.append(flat_file)
        for g in gen:
            log(
                f"generated {g.path.name}: {g.copies} copies, {g.messages} messages, "
                f"{g.size_bytes / MB:.0f} MB in {g.seconds:.1f} s"
            )
        short = write_long_recording(source, work / f"x{rss_copies}.mcap", rss_copies)
        long = write_long_recording(source, work / f"x{3 * rss_copies}.mcap", 3 * rss_copies)
        n_small = small_messages or (30 if size_mb < 200 else 150)
        images = write_raw_images(work / "rgb8.mcap", n_small)
        clouds = write_point_clouds(work / "clouds.mcap", n_small)

        cases = [
            ("JPEG image 640x480", source, "/stereo/left/image_raw/compressed"),
            ("rgb8 image 640x480", images, "/camera/image_raw"),
            ("LaserScan 720 rays", source, "/scan"),
            ("PointCloud2 32k pts", clouds, "/points"),
            ("CameraInfo", source, "/stereo/left/camera_info"),
            ("TFMessage", source, "/tf"),
        ]
        decode = bench_decode(cases, repeat)
        print_decode(decode)
        cdr = bench_cdr([source, images, clouds], repeat)
        cdr_frames = bench_frames_decoders(source, repeat)
        print_cdr(cdr, cdr_frames)
        seek = bench_seek({"indexed": big.path, "unindexed": flat_file.path}, repeat)
        print_seek(seek)
        rss = bench_rss(short.path, long.path, big.path)
        print_rss(rss)
        return {
            "generated": [
                {
                    "file": g.path.name,
                    "copies": g.copies,
                    "messages": g.messages,
                    "size_mb": g.size_bytes / MB,
                    "seconds": g.seconds,
                }
                for g in gen
            ],
            "decode": decode,
            "cdr": cdr,
            "cdr_frames": cdr_frames,
            "seek": seek,
            "rss": rss,
            "rss_flat": [flat(a, b) for a, b in zip(rss[::2], rss[1::2], strict=False)],
            "repeat": repeat,
        }
    finally:
        tmp.cleanup()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size-mb", type=float, default=1100.0, help="large file size (1100 MB)")
    ap.add_argument("--repeat", type=int, default=5, help="timed passes per case (5)")
    ap.add_argument("--rss-copies", type=int, default=2, help="copies in the 1x RSS file (2)")
    ap.add_argument("--quick", action="store_true", help="a 20 MB file, 2 passes (CI smoke)")
    ap.add_argument("--source", type=Path, default=SOURCE, help="recording to repeat")
    ap.add_argument("--workdir", type=Path, help="where the temporary files go (system temp)")
    ap.add_argument("--json", type=Path, help="also write the figures as JSON here")
    ap.add_argument("--rss-child", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--rss-mode", default="frames", help=argparse.SUPPRESS)
    ap.add_argument("--rss-fraction", type=float, default=1.0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.rss_child is not None:
        print(json.dumps(rss_child(args.rss_child, args.rss_mode, args.rss_fraction)))
        return 0
    if args.quick:
        args.size_mb, args.repeat, args.rss_copies = 20.0, 2, 1
    result = run(
        size_mb=args.size_mb,
        repeat=args.repeat,
        rss_copies=args.rss_copies,
        source=args.source,
        workdir=args.workdir,
    )
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
