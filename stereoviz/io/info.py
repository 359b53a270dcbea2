"""``stereoviz info``: what a recording holds, as a report object, text or JSON.

:func:`summarize` reads only what it needs: the summary/indexes for topics and counts, the
first CameraInfo (or image) of each camera for resolution, focal length and baseline, the
first LiDAR message for its geometry, and the TF topics for the tree. ``check=True`` also
reads every message (finding damage anywhere, not just what the index reveals) and pairs the
stereo frames.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone

from stereoviz.errors import RecordingError, RecordingWarning
from stereoviz.io.mcap_reader import Recording
from stereoviz.io.rectified import calibration_problem, rectification_report
from stereoviz.io.ros_decode import normalize_schema
from stereoviz.types import CameraInfo, ImageFrame, LaserScan, PointCloud, TopicInfo


@dataclass(frozen=True)
class StereoSummary:
    """The detected stereo pair. Pixel sizes and intrinsics come from the left CameraInfo;
    the baseline (m) from the right projection matrix (``-P[0,3] / P[0,0]``) or, for an
    unrectified pair, from the TF distance between the two camera frames (``baseline_from``
    says which: ``"P"``, ``"tf"`` or ``""`` when unknown)."""

    left_image: str
    right_image: str
    left_info: str
    right_info: str
    image_type: str
    width: int | None = None
    height: int | None = None
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    baseline_m: float | None = None
    baseline_from: str = ""
    left_frame: str = ""
    right_frame: str = ""
    left_rectification: str = ""
    right_rectification: str = ""
    calibration_problem: str | None = None


@dataclass(frozen=True)
class LidarSummary:
    """The LiDAR topic and its geometry from its first message (angles in degrees)."""

    topic: str
    kind: str
    schema: str
    count: int
    rate_hz: float | None
    frame_id: str = ""
    rays: int | None = None
    angle_min_deg: float | None = None
    angle_max_deg: float | None = None
    range_min_m: float | None = None
    range_max_m: float | None = None
    points: int | None = None
    has_intensity: bool | None = None


@dataclass(frozen=True)
class TfEdge:
    parent: str
    child: str
    static: bool


@dataclass(frozen=True)
class InfoReport:
    """Everything ``stereoviz info`` prints. Times: log times, integer ns."""

    path: str
    size_bytes: int
    indexed: bool
    start_ns: int
    end_ns: int
    duration_s: float
    message_count: int
    topics: list[TopicInfo]
    roles: dict[str, str]
    stereo: StereoSummary | None
    stereo_problem: str | None
    lidar: LidarSummary | None
    tf_edges: list[TfEdge]
    skipped: dict[str, str]
    damage: list[str]
    notes: list[str] = field(default_factory=list)
    metadata: list[str] = field(default_factory=list)
    attachments: list[str] = field(default_factory=list)
    sync: dict[str, int] | None = None


def _first(rec: Recording, topic: str, kind: type) -> object | None:
    for _, _, value in rec.messages([topic]):
        if isinstance(value, kind):
            return value
    return None


def _stereo(rec: Recording) -> tuple[StereoSummary | None, str | None]:
    tm = rec.topic_map
    try:
        tm.require_stereo()
    except RecordingError as exc:
        return None, str(exc).removeprefix(f"{rec.path}: ")
    assert tm.left_image and tm.right_image and tm.left_info and tm.right_info
    schema = next(t.schema_name for t in rec.topics if t.name == tm.left_image)
    li = _first(rec, tm.left_info, CameraInfo)
    ri = _first(rec, tm.right_info, CameraInfo)
    width = height = None
    if isinstance(li, CameraInfo) and li.width and li.height:
        width, height = li.width, li.height
    else:
        img = _first(rec, tm.left_image, ImageFrame)
        if isinstance(img, ImageFrame):
            width, height = img.width, img.height
    baseline, source = None, ""
    if isinstance(ri, CameraInfo) and ri.P[0, 0] and ri.P[0, 3]:
        baseline, source = ri.baseline_m, "P"
    elif isinstance(li, CameraInfo) and isinstance(ri, CameraInfo):
        baseline = _tf_baseline(rec, li.frame_id, ri.frame_id)
        source = "tf" if baseline is not None else ""
    info = li if isinstance(li, CameraInfo) else None
    infos = (info, ri if isinstance(ri, CameraInfo) else None)
    rect = rectification_report(tm.left_image, tm.right_image, *infos)
    # Intrinsics of the rectified image (P) when given, else of the raw one (K).
    m = None if info is None else (info.P[:, :3] if info.P[0, 0] else info.K)
    return (
        StereoSummary(
            left_image=tm.left_image,
            right_image=tm.right_image,
            left_info=tm.left_info,
            right_info=tm.right_info,
            image_type=normalize_schema(schema).split("/")[-1],
            width=width,
            height=height,
            fx=None if m is None else float(m[0, 0]),
            fy=None if m is None else float(m[1, 1]),
            cx=None if m is None else float(m[0, 2]),
            cy=None if m is None else float(m[1, 2]),
            baseline_m=baseline,
            baseline_from=source,
            left_frame=info.frame_id if info else "",
            right_frame=ri.frame_id if isinstance(ri, CameraInfo) else "",
            left_rectification=rect[0].describe(),
            right_rectification=rect[1].describe(),
            calibration_problem=calibration_problem(tm.left_image, tm.right_image, *infos),
        ),
        None,
    )


def _tf_baseline(rec: Recording, left: str, right: str) -> float | None:
    if not left or not right or left == right:
        return None
    try:
        from stereoviz.pipeline.transforms import TransformError

        buf = rec.tf_buffer()
        m = buf.lookup(left, right, None)
    except (ImportError, TransformError, RecordingError):
        return None
    d = float(math.hypot(*m[:3, 3]))
    return d if d > 0 else None


def _lidar(rec: Recording) -> LidarSummary | None:
    tm = rec.topic_map
    if tm.lidar is None or tm.lidar_kind is None:
        return None
    t = next(x for x in rec.topics if x.name == tm.lidar)
    base = LidarSummary(t.name, tm.lidar_kind, t.schema_name, t.count, t.rate_hz)
    first = _first(rec, tm.lidar, LaserScan if tm.lidar_kind == "scan" else PointCloud)
    if isinstance(first, LaserScan):
        return replace(
            base,
            frame_id=first.frame_id,
            rays=len(first.ranges),
            angle_min_deg=math.degrees(first.angle_min),
            angle_max_deg=math.degrees(first.angle_max),
            range_min_m=first.range_min,
            range_max_m=first.range_max,
        )
    if isinstance(first, PointCloud):
        return replace(
            base,
            frame_id=first.frame_id,
            points=len(first.xyz),
            has_intensity=first.intensity is not None,
        )
    return base


def _tf_edges(rec: Recording) -> list[TfEdge]:
    seen: dict[tuple[str, str], bool] = {}
    for t in rec.transforms():
        key = (t.parent, t.child)
        seen[key] = seen.get(key, False) or t.static
    return [TfEdge(p, c, s) for (p, c), s in seen.items()]


def summarize(
    path: str | os.PathLike[str],
    *,
    overrides: dict[str, str] | None = None,
    check: bool = False,
) -> InfoReport:
    """Report on one recording. Raises RecordingError for a missing or non-MCAP file; damage
    and problems found are part of the report (``damage``, ``notes``), not warnings."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RecordingWarning)
        with Recording(path, overrides=overrides) as rec:
            topics = rec.topics
            stereo, problem = _stereo(rec)
            lidar = _lidar(rec)
            edges = _tf_edges(rec)
            sync = None
            if check:
                for _ in rec.raw_messages(log_time_order=False):
                    pass
                if stereo is not None:
                    sync = rec.sync_report
            report = InfoReport(
                path=str(rec.path),
                size_bytes=rec.path.stat().st_size,
                indexed=rec.has_index,
                start_ns=rec.start_ns,
                end_ns=rec.end_ns,
                duration_s=rec.duration_s,
                message_count=rec.message_count,
                topics=topics,
                roles=rec.topic_map.roles(),
                stereo=stereo,
                stereo_problem=problem,
                lidar=lidar,
                tf_edges=edges,
                skipped=rec.skipped_topics,
                damage=rec.damage,
                metadata=rec.metadata_names,
                attachments=rec.attachment_names,
                sync=sync,
            )
    prefix = f"{report.path}: "
    notes = []
    for w in caught:
        if not issubclass(w.category, RecordingWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            continue
        text = str(w.message).removeprefix(prefix)
        if text.startswith("damaged at byte") or text.startswith("skipping "):
            continue  # reported as damage / skipped
        if text not in notes:
            notes.append(text)
    return InfoReport(**{**report.__dict__, "notes": notes})


# --------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------


def _time(ns: int) -> str:
    s = f"{ns / 1e9:.3f} s"
    if ns > 10**17:  # a wall-clock stamp (after 1973), not sim time
        utc = datetime.fromtimestamp(ns / 1e9, tz=timezone.utc)
        s += f" ({utc:%Y-%m-%d %H:%M:%S} UTC)"
    return s


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024  # type: ignore[assignment]
    return f"{n} B"  # pragma: no cover


def _tree(edges: list[TfEdge]) -> list[str]:
    children: dict[str, list[TfEdge]] = {}
    has_parent = set()
    for e in edges:
        children.setdefault(e.parent, []).append(e)
        has_parent.add(e.child)
    roots = sorted({e.parent for e in edges} - has_parent)
    lines: list[str] = []

    def walk(frame: str, prefix: str, seen: set[str]) -> None:
        kids = sorted(children.get(frame, []), key=lambda e: e.child)
        for i, e in enumerate(kids):
            last = i == len(kids) - 1
            tag = "  (static)" if e.static else ""
            lines.append(f"{prefix}{'└─ ' if last else '├─ '}{e.child}{tag}")
            if e.child not in seen:
                walk(e.child, prefix + ("   " if last else "│  "), seen | {e.child})

    for r in roots:
        lines.append(r)
        walk(r, "", {r})
    return lines


def format_text(report: InfoReport) -> str:
    """The human-readable report ``stereoviz info`` prints."""
    r = report
    layout = "indexed" if r.indexed else "no index (read linearly)"
    out = [
        f"recording:  {r.path}",
        f"size:       {_size(r.size_bytes)}, {layout}",
        f"messages:   {r.message_count}",
        f"start:      {_time(r.start_ns)}",
        f"end:        {_time(r.end_ns)}",
        f"duration:   {r.duration_s:.3f} s",
        "",
        "topics:",
    ]
    w_name = max([len(t.name) for t in r.topics] + [5])
    w_schema = max([len(t.schema_name) for t in r.topics] + [6])
    w_enc = max([len(t.message_encoding) for t in r.topics] + [8])
    out.append(
        f"  {'topic':<{w_name}}  {'schema':<{w_schema}}  {'encoding':<{w_enc}}  "
        f"{'count':>7}  {'rate':>9}  role"
    )
    roles = {t: role for role, t in r.roles.items()}
    for t in r.topics:
        rate = f"{t.rate_hz:.2f} Hz" if t.rate_hz is not None else "-"
        role = roles.get(t.name, "skipped" if t.name in r.skipped else "")
        out.append(
            f"  {t.name:<{w_name}}  {t.schema_name:<{w_schema}}  {t.message_encoding:<{w_enc}}  "
            f"{t.count:>7}  {rate:>9}  {role}".rstrip()
        )
    if not r.topics:
        out.append("  (none)")
    out.append("")
    s = r.stereo
    if s is None:
        out.append(f"stereo:     none ({r.stereo_problem})")
    else:
        out.append(f"stereo:     {s.left_image} + {s.right_image} ({s.image_type})")
        out.append(f"            camera_info {s.left_info} + {s.right_info}")
        size = f"{s.width} x {s.height} px" if s.width else "size unknown"
        fx = f"fx {s.fx:.2f} px" if s.fx else "fx unknown"
        if s.baseline_m is not None:
            via = "from P" if s.baseline_from == "P" else "from TF"
            base = f"baseline {s.baseline_m:.4f} m ({via})"
        else:
            base = "baseline unknown (right P[0,3] is 0 and TF has no link between the cameras)"
        out.append(f"            {size}, {fx}, {base}")
        for topic, how in (
            (s.left_image, s.left_rectification),
            (s.right_image, s.right_rectification),
        ):
            if how:
                out.append(f"            {topic}: {how}")
        if s.calibration_problem:
            out.append(f"            calibration problem: {s.calibration_problem}")
        if r.sync is not None:
            out.append(
                f"            {r.sync['paired']} pairs, {r.sync['unpaired_left']} unpaired left, "
                f"{r.sync['unpaired_right']} unpaired right (tolerance "
                f"{r.sync['tolerance_ns'] / 1e6:.1f} ms)"
            )
    li = r.lidar
    if li is None:
        out.append("lidar:      none")
    elif li.kind == "scan":
        rate = f", {li.rate_hz:.2f} Hz" if li.rate_hz else ""
        geom = ""
        if li.rays is not None:
            geom = (
                f": {li.rays} rays, {li.angle_min_deg:.1f}° … {li.angle_max_deg:.1f}°, "
                f"{li.range_min_m:.2f}–{li.range_max_m:.2f} m"
            )
        out.append(
            f"lidar:      {li.topic} (2-D LaserScan, frame {li.frame_id or '?'}){geom}{rate}"
        )
    else:
        pts = f": {li.points} points" if li.points is not None else ""
        inten = ", with intensity" if li.has_intensity else ""
        out.append(f"lidar:      {li.topic} (PointCloud2, frame {li.frame_id or '?'}){pts}{inten}")
    out.append(f"odometry:   {r.roles.get('odom', 'none')}")
    gt = [r.roles[k] for k in ("gt_objects", "gt_left_boxes", "gt_right_boxes") if k in r.roles]
    if gt:
        out.append(f"truth:      {', '.join(gt)}")
    out.append("")
    if r.tf_edges:
        out.append("tf tree:")
        out.extend(f"  {line}" for line in _tree(r.tf_edges))
    else:
        out.append("tf tree:    none")
    if r.skipped:
        out.append("")
        out.append("skipped (not ROS 2 CDR):")
        out.extend(f"  {t}: {why}" for t, why in sorted(r.skipped.items()))
    if r.metadata or r.attachments:
        out.append("")
        if r.metadata:
            out.append(f"metadata:   {', '.join(r.metadata)}")
        if r.attachments:
            out.append(f"attachments: {', '.join(r.attachments)}")
    out.append("")
    if r.damage:
        out.append("damage:")
        out.extend(f"  {d}" for d in r.damage)
    else:
        out.append("damage:     none found")
    if r.notes:
        out.append("notes:")
        out.extend(f"  {n}" for n in r.notes)
    return "\n".join(out)


def to_json(report: InfoReport) -> str:
    """The report as JSON (rates null below two messages; ``topics`` a list of objects)."""

    def clean(v: object) -> object:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(asdict(report)), indent=2, ensure_ascii=False)
