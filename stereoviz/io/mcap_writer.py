"""``RecordingWriter``: writes a ROS 2 MCAP recording (profile ``ros2``, CDR messages).

Schemas are named ``pkg/msg/Type`` with encoding ``ros2msg`` and the complete definition text
rosbag2 writes (``stereoviz.io.msgdefs``); channels use message encoding ``cdr``. Chunks are
compressed with zstd (default), lz4 or not at all, with message/chunk indexes, repeated schemas
and channels, and a Statistics record, so Foxglove, rosbag2 and rosbags read the file directly.

The output appears atomically: everything is written to a hidden temporary file in the same
directory, which replaces ``path`` only when ``close()`` succeeds. An exception inside the
``with`` block (or a failing close) removes the temporary file, so a half-written recording never
exists under ``path`` and an existing file is never replaced by a broken one.
"""

from __future__ import annotations

import os
import weakref
from collections.abc import Mapping, Sequence
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from types import TracebackType
from typing import IO, Any, cast

from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter

from stereoviz.errors import ConfigError, RecordingError
from stereoviz.files import mkstemp_beside
from stereoviz.io import ros_encode
from stereoviz.io.cdr_encode import MessageEncoder
from stereoviz.io.msgdefs import normalize_type_name, schema_text
from stereoviz.types import CameraInfo, ImageFrame, LaserScan, Odometry, PointCloud, Transform

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}

METADATA_NAME = "stereoviz"
"""Name of the MCAP Metadata record holding the ``metadata`` passed to the writer."""


def _library() -> str:
    def ver(dist: str) -> str:
        try:
            return version(dist)
        except PackageNotFoundError:
            return "unknown"

    return f"stereoviz {ver('stereoviz')}; mcap-python {ver('mcap')}"


def _discard(fh: IO[bytes], tmp_path: str) -> None:
    """Close and delete an uncommitted temporary file (also run if the writer is garbage)."""
    try:
        fh.close()
    finally:
        try:
            os.unlink(tmp_path)
        except FileNotFoundError:
            pass


class RecordingWriter:
    """Context manager writing one MCAP recording.

    ``path``: output file (its directory must exist). ``compression``: ``zstd``, ``lz4`` or
    ``none`` (chunk compression). ``chunk_size``: target uncompressed chunk size in bytes.
    ``use_chunking``: False writes messages unchunked (then there are no indexes).
    ``index``: write message and chunk indexes (needed for fast seeking; the metadata index is
    always written). ``statistics``: write
    the Statistics record. ``metadata``: string key/values stored in one Metadata record named
    ``stereoviz``.

    >>> with RecordingWriter("out.mcap") as w:                       # doctest: +SKIP
    ...     w.write_value("/scan", scan)                             # log time = scan.stamp_ns
    ...     w.write("/map", "nav_msgs/msg/OccupancyGrid", msg, t_ns)
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        compression: str = "zstd",
        chunk_size: int = 1 << 20,
        use_chunking: bool = True,
        index: bool = True,
        statistics: bool = True,
        metadata: dict[str, str] | None = None,
    ) -> None:
        if compression not in _COMPRESSION:
            raise ConfigError(
                f"recording compression: expected one of {', '.join(_COMPRESSION)}, "
                f"found {compression!r}"
            )
        if not isinstance(chunk_size, int) or chunk_size <= 0:
            raise ConfigError(
                f"recording chunk_size: expected a positive int, found {chunk_size!r}"
            )
        if metadata is not None and not all(
            isinstance(k, str) and isinstance(v, str) for k, v in metadata.items()
        ):
            raise ConfigError("recording metadata: expected str keys and str values")
        self.path = Path(path)
        directory = self.path.parent
        if not directory.is_dir():
            raise RecordingError(f"{self.path}: directory {directory} does not exist")
        try:
            fd, tmp_path = mkstemp_beside(self.path, suffix=".part")
            tmp = str(tmp_path)
        except OSError as err:
            raise RecordingError(
                f"{self.path}: cannot create a file in {directory}: {err.strerror}"
            ) from err
        self._tmp_path = tmp
        self._fh: IO[bytes] = os.fdopen(fd, "wb")
        # Removes the temporary file if the writer is dropped without close()/abort().
        self._finalizer = weakref.finalize(self, _discard, self._fh, tmp)
        self._writer = McapWriter(
            self._fh,
            chunk_size=chunk_size,
            compression=_COMPRESSION[compression],
            # Metadata/attachment indexes are a few bytes and let readers find the metadata
            # without a scan, so only the chunk and message indexes follow ``index``.
            index_types=IndexType.ALL if index else IndexType.METADATA | IndexType.ATTACHMENT,
            repeat_channels=True,
            repeat_schemas=True,
            use_chunking=use_chunking,
            use_statistics=statistics,
            use_summary_offsets=True,
        )
        self._writer.start(profile="ros2", library=_library())
        if metadata:
            self._writer.add_metadata(METADATA_NAME, dict(metadata))
        self._schemas: dict[str, int] = {}
        self._schema_data: dict[str, bytes] = {}
        self._encoders: dict[str, MessageEncoder] = {}
        self._names: dict[str, str] = {}  # schema name as given -> pkg/msg/Type
        self._channels: dict[str, tuple[int, str]] = {}
        self._sequence: dict[int, int] = {}
        self._closed = False
        self.message_count = 0

    # -- writing ---------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RecordingError(f"{self.path}: the recording writer is already closed")

    def _encoder(self, topic: str, schema_name: str) -> MessageEncoder:
        known = self._channels.get(topic)
        if known is not None and known[1] != schema_name:
            raise RecordingError(
                f"{self.path}: topic {topic!r} already carries {known[1]}, "
                f"cannot write {schema_name}"
            )
        encoder = self._encoders.get(schema_name)
        if encoder is None:
            try:
                encoder = MessageEncoder(schema_name)
                self._schema_data[schema_name] = schema_text(schema_name).encode("utf-8")
            except RecordingError as err:
                raise RecordingError(f"{self.path}: topic {topic!r}: {err}") from None
            self._encoders[schema_name] = encoder
        return encoder

    def _channel_id(self, topic: str, schema_name: str) -> int:
        # Registered on the first message that encodes, so a rejected message leaves no trace.
        known = self._channels.get(topic)
        if known is not None:
            return known[0]
        schema_id = self._schemas.get(schema_name)
        if schema_id is None:
            data = self._schema_data[schema_name]
            schema_id = self._writer.register_schema(schema_name, "ros2msg", data)
            self._schemas[schema_name] = schema_id
        channel_id = self._writer.register_channel(topic, "cdr", schema_id)
        self._channels[topic] = (channel_id, schema_name)
        self._sequence[channel_id] = 0
        return channel_id

    def write(
        self,
        topic: str,
        schema_name: str,
        message: Mapping[str, Any],
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Write one message dict of type ``schema_name`` (``pkg/msg/Type`` or ``pkg/Type``).

        ``log_time_ns``/``publish_time_ns``: integer ns (publish time defaults to log time).
        Raises ``RecordingError`` naming the topic for an unknown type, a topic reused with
        another type, or a missing/unexpected/mistyped field (named by its path).
        """
        self._check_open()
        if not isinstance(topic, str) or not topic:
            raise RecordingError(f"{self.path}: expected a non-empty topic name, found {topic!r}")
        name = self._names.get(schema_name)
        if name is None:
            try:
                name = normalize_type_name(schema_name)
            except RecordingError as err:
                raise RecordingError(f"{self.path}: topic {topic!r}: {err}") from None
            self._names[schema_name] = name
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        for what, value in (("log time", log_time_ns), ("publish time", publish)):
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 1 << 64:
                raise RecordingError(
                    f"{self.path}: topic {topic!r}: {what} must be an int of nanoseconds in "
                    f"[0, 2**64), found {value!r}"
                )
        encoder = self._encoder(topic, name)
        # The encoder's own buffer, not a bytes copy of it: mcap writes ``data`` into the chunk
        # buffer at once (``BytesIO.write`` takes any bytes-like) and keeps no reference.
        data = cast(bytes, encoder.encode_buffer(message, where=f"{self.path}: topic {topic!r}"))
        channel_id = self._channel_id(topic, name)
        sequence = self._sequence[channel_id]
        self._sequence[channel_id] = (sequence + 1) & 0xFFFFFFFF
        self._writer.add_message(
            channel_id=channel_id,
            log_time=int(log_time_ns),
            data=data,
            publish_time=int(publish),
            sequence=sequence,
        )
        self.message_count += 1

    def write_raw(
        self,
        topic: str,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
        message_encoding: str,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Copy one already-serialised message (any encoding) as it was recorded.

        Used to carry a recording's input topics into ``process`` output unchanged; the
        schema is registered once per (name, encoding, data).
        """
        self._check_open()
        key = f"raw:{schema_encoding}:{schema_name}:{hash(bytes(schema_data))}"
        known = self._channels.get(topic)
        if known is not None and known[1] not in (schema_name, key):
            raise RecordingError(
                f"{self.path}: topic {topic!r} already carries {known[1]}, cannot copy "
                f"{schema_name} into it"
            )
        if known is None:
            schema_id = self._schemas.get(key)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    schema_name, schema_encoding, bytes(schema_data)
                )
                self._schemas[key] = schema_id
            channel_id = self._writer.register_channel(topic, message_encoding, schema_id)
            self._channels[topic] = (channel_id, schema_name)
            self._sequence[channel_id] = 0
        channel_id = self._channels[topic][0]
        sequence = self._sequence[channel_id]
        self._sequence[channel_id] = (sequence + 1) & 0xFFFFFFFF
        self._writer.add_message(
            channel_id=channel_id,
            log_time=int(log_time_ns),
            data=bytes(data),
            publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
            sequence=sequence,
        )
        self.message_count += 1

    def write_value(self, topic: str, value: Any, log_time_ns: int | None = None) -> None:
        """Write one of our dataclasses, choosing the ROS type from the value.

        ImageFrame → Image (its natural encoding), CameraInfo, LaserScan, PointCloud →
        PointCloud2, Odometry, a list of Transform → TFMessage. The log time defaults to the
        value's stamp (the latest stamp of a transform list).
        """
        self._check_open()
        stamp: int = getattr(value, "stamp_ns", 0)
        if isinstance(value, ImageFrame):
            schema, msg = ros_encode.IMAGE, ros_encode.encode_image(value)
        elif isinstance(value, CameraInfo):
            schema, msg = ros_encode.CAMERA_INFO, ros_encode.encode_camera_info(value)
        elif isinstance(value, LaserScan):
            schema, msg = ros_encode.LASER_SCAN, ros_encode.encode_laser_scan(value)
        elif isinstance(value, PointCloud):
            schema, msg = ros_encode.POINT_CLOUD2, ros_encode.encode_point_cloud(value)
        elif isinstance(value, Odometry):
            schema, msg = ros_encode.ODOMETRY, ros_encode.encode_odometry(value)
        elif (
            isinstance(value, Sequence)
            and not isinstance(value, (str, bytes))
            and value
            and all(isinstance(t, Transform) for t in value)
        ):
            schema, msg = ros_encode.TF_MESSAGE, ros_encode.encode_tf(value)
            stamp = max(t.stamp_ns for t in value)
        else:
            raise RecordingError(
                f"{self.path}: topic {topic!r}: cannot write a {type(value).__name__}; expected "
                "ImageFrame, CameraInfo, LaserScan, PointCloud, Odometry or a non-empty list "
                "of Transform"
            )
        self.write(topic, schema, msg, stamp if log_time_ns is None else log_time_ns)

    # -- finishing ---------------------------------------------------------------------------

    def close(self) -> None:
        """Finish the file (summary, indexes, statistics) and move it to ``path``. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()
            os.replace(self._tmp_path, self.path)
        except BaseException as err:
            self._finalizer()
            if isinstance(err, OSError):
                raise RecordingError(f"{self.path}: cannot finish the recording: {err}") from err
            raise
        self._finalizer.detach()

    def abort(self) -> None:
        """Drop everything written so far; ``path`` is left as it was. Idempotent."""
        self._closed = True
        self._finalizer()

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    @property
    def topics(self) -> dict[str, str]:
        """Topics written so far → schema names."""
        return {topic: name for topic, (_, name) in self._channels.items()}


__all__ = ["METADATA_NAME", "RecordingWriter"]
