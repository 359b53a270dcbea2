"""Synchronised sensor frames: streaming assembly from a recording's message stream.

:class:`FrameAssembler` receives decoded-but-unconverted messages in log-time order, pairs left
and right images by header stamp (:class:`~stereoviz.pipeline.sync.StereoPairer`), associates
the nearest LiDAR scan, odometry and ground-truth boxes by header stamp, and emits
:class:`SensorFrame` values. It holds only a few frames of look-ahead (until a later sample of
each associated sensor proves none nearer can come, or ``max_pending`` frames wait), and
converts a message to its dataclass (decoding the JPEG …) only when a frame uses it, so memory
stays flat in the recording's length and unpaired images are never decoded.

:class:`FrameStream` drives it for one recording: a light pass over the image topics (header
stamps read from the raw bytes) gives the frame stamps and the seek index, and seeking by
header stamp works even when the sensors' clock (sim time) is not the recorder's.
"""

from __future__ import annotations

import bisect
import warnings
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from stereoviz.errors import RecordingError, RecordingWarning
from stereoviz.io import ros_decode
from stereoviz.pipeline.sync import DEFAULT_TOLERANCE_NS, NearestBuffer, StereoPairer, pair_stereo
from stereoviz.types import (
    BoxAnnotation,
    CameraInfo,
    ImageFrame,
    LaserScan,
    Odometry,
    PointCloud,
    StereoPair,
)

if TYPE_CHECKING:
    from stereoviz.io.discovery import TopicMap

#: LiDAR scans (10–40 Hz) and odometry (20–100 Hz) further than this from a frame are not used.
DEFAULT_LIDAR_MAX_DT_NS = 100_000_000
DEFAULT_ODOM_MAX_DT_NS = 100_000_000
#: Seeking starts this much (log time) before the first wanted frame, to see earlier LiDAR/odom.
SEEK_MARGIN_NS = 1_000_000_000


@dataclass(frozen=True)
class SensorFrame:
    """Everything known at one stereo instant. ``stamp_ns``: the left image's header stamp.

    ``lidar``/``odom``: the sample nearest ``stamp_ns`` by header stamp (None when the recording
    has none within the association window); ``gt_left``/``gt_right``: the simulator's true
    boxes for each image (None when the recording carries no ground truth).
    ``raw_left_info``: when stereoviz rectified the left image, the raw camera's CameraInfo
    (to map rectified pixels back onto the recorded image); None otherwise.
    """

    stamp_ns: int
    stereo: StereoPair
    lidar: LaserScan | PointCloud | None = None
    odom: Odometry | None = None
    gt_left: list[BoxAnnotation] | None = None
    gt_right: list[BoxAnnotation] | None = None
    raw_left_info: CameraInfo | None = None


class Pending:
    """A message held for a frame: its stamps, the decoded ROS message and, once needed, the
    converted value (cached: one LiDAR scan can serve several camera frames)."""

    __slots__ = ("stamp_ns", "log_time_ns", "topic", "schema", "msg", "_value", "_failed")

    def __init__(self, stamp_ns: int, log_time_ns: int, topic: str, schema: str, msg: Any):
        self.stamp_ns = stamp_ns
        self.log_time_ns = log_time_ns
        self.topic = topic
        self.schema = schema
        self.msg = msg
        self._value: object = None
        self._failed = False

    def value(self, convert: Callable[[Pending], object], warn: Callable[[str, str], None]) -> Any:
        """The converted value, or None (warned once) when the message does not convert."""
        if self._value is None and not self._failed:
            try:
                self._value = convert(self)
            except RecordingError as exc:
                self._failed = True
                warn(self.topic, str(exc))
            self.msg = None  # the ROS message is no longer needed either way
        return self._value


class _Frame:
    __slots__ = ("left", "right", "left_info", "right_info")

    def __init__(self, left: Pending, right: Pending, li: Pending | None, ri: Pending | None):
        self.left, self.right, self.left_info, self.right_info = left, right, li, ri


class FrameAssembler:
    """Turn a log-time ordered stream of messages into :class:`SensorFrame` values.

    ``roles`` present in the recording decide what is waited for (``lidar``, ``odom``,
    ``gt_left_boxes``, ``gt_right_boxes``). ``convert(pending)`` turns a held message into its
    dataclass, raising RecordingError; ``warn(topic, text)`` reports one problem;
    ``fallback_info(side)`` supplies a CameraInfo (the recording's first) when none has been
    seen yet; pairs stamped before ``skip_before`` are dropped unbuilt (nothing decoded).
    """

    def __init__(
        self,
        *,
        roles: set[str],
        convert: Callable[[Pending], object],
        warn: Callable[[str, str], None],
        fallback_info: Callable[[str], CameraInfo | None],
        tolerance_ns: int = DEFAULT_TOLERANCE_NS,
        lidar_max_dt_ns: int = DEFAULT_LIDAR_MAX_DT_NS,
        odom_max_dt_ns: int = DEFAULT_ODOM_MAX_DT_NS,
        max_pending: int = 8,
        skip_before: int | None = None,
    ):
        self._convert, self._warn, self._fallback_info = convert, warn, fallback_info
        self._pairer: StereoPairer[Pending] = StereoPairer(tolerance_ns, max_pending=16)
        self._assoc: dict[str, NearestBuffer[Pending]] = {}
        windows = {
            "lidar": lidar_max_dt_ns,
            "odom": odom_max_dt_ns,
            "gt_left_boxes": tolerance_ns,
            "gt_right_boxes": tolerance_ns,
        }
        for role, window in windows.items():
            if role in roles:
                self._assoc[role] = NearestBuffer(window)
        self._latest_info: dict[str, Pending | None] = {"left": None, "right": None}
        self._info_values: dict[str, CameraInfo | None] = {"left": None, "right": None}
        self._frames: deque[_Frame] = deque()
        self._max_pending = max_pending
        self._skip_before = skip_before  # frames before this stamp are not built (a seek)
        self._warned_no_info: set[str] = set()
        self.counts = {
            "paired": 0,
            "unpaired_left": 0,
            "unpaired_right": 0,
            "dropped": 0,
            "frames": 0,
            "without_lidar": 0,
            "without_odom": 0,
        }
        self.tolerance_ns = tolerance_ns
        self.max_abs_dt_ns = 0

    # -- input ----------------------------------------------------------------------------

    def push(self, role: str, item: Pending) -> list[SensorFrame]:
        """Feed one message of a role; returns the frames now complete."""
        if role == "left_image":
            self._on_pairs(self._pairer.push_left(item.stamp_ns, item))
        elif role == "right_image":
            self._on_pairs(self._pairer.push_right(item.stamp_ns, item))
        elif role in ("left_info", "right_info"):
            self._latest_info[role.split("_")[0]] = item
        elif role in self._assoc:
            self._assoc[role].push(item.stamp_ns, item)
        return self._emit(final=False)

    def finish(self) -> list[SensorFrame]:
        """End of stream: resolve and emit every held frame."""
        self._on_pairs(self._pairer.finish())
        return self._emit(final=True)

    def report(self) -> dict[str, int]:
        """Pairing and association counts so far (see :meth:`Recording.sync_report`)."""
        return {
            **self.counts,
            "tolerance_ns": self.tolerance_ns,
            "max_abs_dt_ns": self.max_abs_dt_ns,
        }

    # -- internals ------------------------------------------------------------------------

    def _on_pairs(self, events: list) -> None:
        for ev in events:
            if ev.kind == "pair":
                left, right = ev.left[1], ev.right[1]
                self.counts["paired"] += 1
                self.max_abs_dt_ns = max(self.max_abs_dt_ns, abs(left.stamp_ns - right.stamp_ns))
                self._frames.append(
                    _Frame(left, right, self._latest_info["left"], self._latest_info["right"])
                )
            elif ev.kind == "left":
                self.counts["unpaired_left"] += 1
            else:
                self.counts["unpaired_right"] += 1

    def _settled(self, t: int) -> bool:
        return all(buf.settled(t) for buf in self._assoc.values())

    def _emit(self, final: bool) -> list[SensorFrame]:
        out = []
        while self._frames:
            f = self._frames[0]
            t = f.left.stamp_ns
            if self._skip_before is not None and t < self._skip_before:
                self._frames.popleft()  # read only to warm up the associations
                continue
            if not (final or len(self._frames) > self._max_pending or self._settled(t)):
                break
            self._frames.popleft()
            frame = self._build(f)
            for buf in self._assoc.values():
                buf.prune(t)
            if frame is not None:
                out.append(frame)
        return out

    def _info(self, side: str, held: Pending | None) -> CameraInfo | None:
        src = held or self._latest_info[side]
        if src is not None:
            value = src.value(self._convert, self._warn)
            if value is not None:
                self._info_values[side] = value
                return value
        if self._info_values[side] is None:
            self._info_values[side] = self._fallback_info(side)
        return self._info_values[side]

    def _build(self, f: _Frame) -> SensorFrame | None:
        left: ImageFrame | None = f.left.value(self._convert, self._warn)
        right: ImageFrame | None = f.right.value(self._convert, self._warn)
        li, ri = self._info("left", f.left_info), self._info("right", f.right_info)
        if left is None or right is None or li is None or ri is None:
            self.counts["dropped"] += 1
            for side, info in (("left", li), ("right", ri)):
                if info is None and side not in self._warned_no_info:
                    self._warned_no_info.add(side)
                    self._warn(side, f"no {side} CameraInfo in the recording; frames are dropped")
            return None
        t = f.left.stamp_ns
        assoc: dict[str, Any] = {}
        for role, buf in self._assoc.items():
            item = buf.best(t)
            assoc[role] = None if item is None else item.value(self._convert, self._warn)
        if "lidar" in self._assoc and assoc["lidar"] is None:
            self.counts["without_lidar"] += 1
        if "odom" in self._assoc and assoc["odom"] is None:
            self.counts["without_odom"] += 1
        self.counts["frames"] += 1
        return SensorFrame(
            stamp_ns=t,
            stereo=StereoPair(stamp_ns=t, left=left, right=right, left_info=li, right_info=ri),
            lidar=assoc.get("lidar"),
            odom=assoc.get("odom"),
            gt_left=assoc.get("gt_left_boxes"),
            gt_right=assoc.get("gt_right_boxes"),
        )


# --------------------------------------------------------------------------------------------
# Frames of one recording: light pass, seeking, assembly
# --------------------------------------------------------------------------------------------

Decoded = Callable[[list[str], "int | None"], Iterator[tuple[str, str, int, Any]]]
Raw = Callable[[list[str]], Iterator[tuple[str, int, bytes]]]


class FrameStream:
    """The synchronised frames of one recording, over the reader's message iterators.

    ``decoded(topics, start_log_ns)`` yields ``(topic, schema, log_time, ROS message)`` in log
    time order; ``raw(topics)`` yields ``(topic, log_time, bytes)``; ``first_info(topic)``
    returns the first CameraInfo on a topic; ``warn(topic, text)`` reports a problem; ``span``
    is the recording's (first, last) log time; ``note(text)`` hears of values that convert
    but contradict themselves (see :func:`~stereoviz.io.ros_decode.convert`).
    """

    def __init__(
        self,
        topic_map: TopicMap,
        *,
        decoded: Decoded,
        raw: Raw,
        first_info: Callable[[str], CameraInfo | None],
        warn: Callable[[str, str], None],
        span: tuple[int, int],
        note: Callable[[str], None] | None = None,
    ):
        assert topic_map.left_image and topic_map.right_image
        self._tm = topic_map
        self._decoded, self._raw, self._first_info_of, self._warn = decoded, raw, first_info, warn
        self._note = note
        self._backwards: set[str] = set()  # image topics already reported as going backwards
        self._span = span
        self._index: list[tuple[int, int]] | None = None  # (stamp, log time) of each pair
        self._light: dict[str, int] | None = None
        self._full: dict[str, int] | None = None
        self._first_info: dict[str, CameraInfo | None] = {}

    # -- the light pass: header stamps straight from the bytes ----------------------------

    def _light_pass(self, tolerance_ns: int) -> None:
        left_topic, right_topic = self._tm.left_image, self._tm.right_image
        assert left_topic and right_topic
        stamps: dict[str, list[tuple[int, int]]] = {left_topic: [], right_topic: []}
        for topic, log_time, data in self._raw([left_topic, right_topic]):
            s = ros_decode.cdr_header_stamp(data)
            if s is not None:
                stamps[topic].append((s, log_time))
        left, right = stamps[left_topic], stamps[right_topic]
        match = pair_stereo([s for s, _ in left], [s for s, _ in right], tolerance_ns)
        self._index = sorted((left[i][0], min(left[i][1], right[j][1])) for i, j in match.pairs)
        self._light = {
            "paired": len(match.pairs),
            "unpaired_left": len(match.unpaired_left),
            "unpaired_right": len(match.unpaired_right),
            "dropped": 0,
            "tolerance_ns": tolerance_ns,
            "max_abs_dt_ns": max(
                (abs(left[i][0] - right[j][0]) for i, j in match.pairs), default=0
            ),
        }

    def frame_stamps(self, tolerance_ns: int) -> list[int]:
        if self._index is None or (self._light or {}).get("tolerance_ns") != tolerance_ns:
            self._light_pass(tolerance_ns)
        assert self._index is not None
        return [s for s, _ in self._index]

    def report(self) -> dict[str, int]:
        if self._full is not None:
            return dict(self._full)
        if self._light is None:
            self._light_pass(DEFAULT_TOLERANCE_NS)
        assert self._light is not None
        return dict(self._light)

    # -- seeking --------------------------------------------------------------------------

    def camera_info(self, side: str) -> CameraInfo | None:
        """The recording's first CameraInfo of a side (a seek may skip a latched one)."""
        if side not in self._first_info:
            topic = getattr(self._tm, f"{side}_info")
            self._first_info[side] = self._first_info_of(topic) if topic else None
        return self._first_info[side]

    def _seek(self, start_stamp: int, exact: bool) -> int | None:
        """A log time from which reading sees every frame with stamp >= ``start_stamp``:
        from the light pass's index (``exact``), or assuming the header-stamp and log-time
        clocks run in step, from the first left image's offset between them."""
        if exact:
            if self._index is None:
                self._light_pass(DEFAULT_TOLERANCE_NS)
            assert self._index is not None
            k = bisect.bisect_left([s for s, _ in self._index], start_stamp)
            if k >= len(self._index):
                return self._span[1] + 1
            return min(t for _, t in self._index[k : k + 64]) - SEEK_MARGIN_NS
        assert self._tm.left_image
        for _, log_time, data in self._raw([self._tm.left_image]):
            s = ros_decode.cdr_header_stamp(data)
            if s is not None:
                return start_stamp + (log_time - s) - SEEK_MARGIN_NS
        return None

    def _went_backwards(self, topic: str, log_time: int, stamp: int, prev: int) -> None:
        """Say once per topic that its header stamps go backwards (a clock reset, a bag of
        several runs): pairing and association still go by stamp."""
        if topic in self._backwards:
            return
        self._backwards.add(topic)
        text = (
            f"{topic}: header stamps go backwards at log time {log_time} ({stamp} ns after "
            f"{prev} ns); frames are paired and associated by stamp, so frames from either "
            "side of the jump may mix"
        )
        if self._note is not None:
            self._note(text)
        else:
            warnings.warn(text, RecordingWarning, stacklevel=3)

    # -- frames ---------------------------------------------------------------------------

    def frames(
        self, start_ns: int | None, end_ns: int | None, tol: int, lidar_dt: int, odom_dt: int
    ) -> Iterator[SensorFrame]:
        """See :meth:`stereoviz.io.mcap_reader.Recording.frames`."""
        exact = False
        while True:
            seek = None if start_ns is None else self._seek(start_ns, exact)
            if seek is not None and seek <= self._span[0]:
                seek = None
            restart = False
            verify = seek is not None and not exact
            for frame in self._assemble(seek, verify, start_ns, end_ns, tol, lidar_dt, odom_dt):
                if frame is None:  # the estimated seek started too late: use the index
                    restart = True
                    break
                yield frame
            if not restart:
                return
            exact = True

    def _assemble(
        self,
        seek: int | None,
        verify: bool,
        start_ns: int | None,
        end_ns: int | None,
        tol: int,
        lidar_dt: int,
        odom_dt: int,
    ) -> Iterator[SensorFrame | None]:
        skip = ("tf", "tf_static", "gt_objects")
        roles = {r: t for r, t in self._tm.roles().items() if r not in skip}
        by_topic: dict[str, list[str]] = {}
        for role, topic in roles.items():
            by_topic.setdefault(topic, []).append(role)

        def convert(p: Pending) -> object:
            return ros_decode.convert(
                p.schema, p.msg, topic=p.topic, log_time_ns=p.log_time_ns, note=self._note
            )

        asm = FrameAssembler(
            roles=set(roles),
            convert=convert,
            warn=self._warn,
            fallback_info=self.camera_info,
            tolerance_ns=tol,
            lidar_max_dt_ns=lidar_dt,
            odom_max_dt_ns=odom_dt,
            skip_before=start_ns,
        )

        def wanted(frames: list[SensorFrame]) -> Iterator[SensorFrame]:
            for f in frames:
                if start_ns is None or f.stamp_ns >= start_ns:
                    yield f

        images = {self._tm.left_image, self._tm.right_image}
        latest: dict[str, int] = {}
        for topic, schema, log_time, msg in self._decoded(list(by_topic), seek):
            try:
                stamp = ros_decode.stamp_to_ns(msg.header.stamp)
            except AttributeError:
                continue
            if topic in images:
                prev = latest.get(topic)
                if prev is not None and stamp < prev:
                    self._went_backwards(topic, log_time, stamp, prev)
                latest[topic] = stamp if prev is None else max(prev, stamp)
            if verify and "left_image" in by_topic[topic]:
                verify = False
                if start_ns is not None and stamp > start_ns:
                    yield None  # the first left image read is already past the start
                    return
            item = Pending(stamp, log_time, topic, schema, msg)
            for role in by_topic[topic]:
                for f in wanted(asm.push(role, item)):
                    if end_ns is not None and f.stamp_ns >= end_ns:
                        return
                    yield f
        for f in wanted(asm.finish()):
            if end_ns is not None and f.stamp_ns >= end_ns:
                return
            yield f
        if start_ns is None and end_ns is None:
            self._full = asm.report()
