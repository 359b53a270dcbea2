"""The pristine recordings the mutation suite starts from.

Shipped recordings are cut down to two frames (every message in the first ``seconds`` of log
time, TF static and ground truth included) and re-written with
:class:`~stereoviz.io.mcap_writer.RecordingWriter` in several layouts, so one variant costs
milliseconds, not the seconds a 20 s recording would. The small third-party files of
``../shared/data`` are used as they are.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from _mutate import Source, load_source

#: (name suffix, RecordingWriter options) of the layouts each shipped recording is copied in.
LAYOUTS: tuple[tuple[str, dict], ...] = (
    ("zstd", {"compression": "zstd", "chunk_size": 1 << 20}),
    ("zstd-small-chunks", {"compression": "zstd", "chunk_size": 20_000}),
    ("lz4", {"compression": "lz4", "chunk_size": 40_000}),
    ("plain", {"compression": "none", "chunk_size": 40_000}),
    ("unchunked", {"use_chunking": False, "index": False}),
)

#: Third-party files small enough to mutate hundreds of times (paths under ``third_party``).
SHARED_FILES: tuple[str, ...] = (
    "ros2/rosbags_writer_all_types.mcap",
    "ros2/rosbag2_talker_zstd.mcap",
    "ros2/rosbag2_cdr_test.mcap",
    "ros2/rosbag2_seek_short_schema_name.mcap",
    "ros2/rosbag2_only_topics.mcap",
    "other_encodings/foxglove_log.mcap",
    "mcap_conformance/TenMessages-ch-chx-mx-st-sum.mcap",
    "mcap_conformance/TenMessages-rch-rsh-st-sum.mcap",
    "mcap_conformance/OneMessage-ch-chx-mx-rch-rsh-st-sum.mcap",
    "mcap_conformance/OneAttachment-ax-st-sum.mcap",
    "mcap_conformance/OneMetadata-mdx-st-sum.mcap",
    "mcap_conformance/TenMessages.mcap",
)


def few_frame_copy(
    recording: Path, out: Path, *, seconds: float = 0.15, **writer_options: object
) -> Path:
    """Every message of ``recording`` in its first ``seconds`` of log time, written to
    ``out`` with ``RecordingWriter(**writer_options)``."""
    from stereoviz.io.mcap_reader import Recording
    from stereoviz.io.mcap_writer import RecordingWriter

    with Recording(recording) as rec, warnings.catch_warnings():
        warnings.simplefilter("error")  # a shipped recording must read cleanly
        end = rec.start_ns + int(seconds * 1e9)
        schemas: dict[int, tuple[str, str, bytes, str]] = {}
        with RecordingWriter(out, metadata={"cut_from": recording.name}, **writer_options) as w:
            for m in rec.raw_messages(end_ns=end):
                if m.channel_id not in schemas:
                    schemas[m.channel_id] = rec.channel_schema(m.channel_id)
                sname, senc, sdata, menc = schemas[m.channel_id]
                w.write_raw(
                    m.topic, sname, senc, sdata, menc, m.data, m.log_time_ns, m.publish_time_ns
                )
    return out


def shipped_files(recordings_dir: Path, work: Path, names: tuple[str, ...]) -> list[Path]:
    """Two-frame copies of the shipped recordings ``names`` in every :data:`LAYOUTS`, written
    under ``work`` (``<name>-<layout>.mcap``)."""
    out = []
    for name in names:
        path = recordings_dir / f"{name}.mcap"
        if path.is_file():
            for suffix, options in LAYOUTS:
                out.append(few_frame_copy(path, work / f"{name}-{suffix}.mcap", **options))
    return out


def shared_files(third_party: Path | None) -> list[Path]:
    if third_party is None:
        return []
    return [third_party / rel for rel in SHARED_FILES if (third_party / rel).is_file()]


def load_sources(files: list[Path]) -> list[Source]:
    """The :class:`Source` of each file, named by its file name."""
    return [load_source(p.name, p.read_bytes()) for p in files]
