"""Topic discovery: which topics of a recording are the stereo pair, the LiDAR, TF, odometry
and the simulator's ground truth.

Found from schemas and names. Our simulator's topics (:data:`DEFAULTS`) win; otherwise the
common real layouts are recognised by their left/right naming: ``/stereo/left/image_raw``,
RealSense ``/camera/infra1/image_rect_raw`` + ``infra2``, ZED ``/zed/zed_node/left/
image_rect_color``, OAK-D ``/oak/left/image_rect``, ``stereo_image_proc`` ``/stereo/left/
image_rect_color``; rectified topics are preferred; ``Image`` or ``CompressedImage``. Each
image finds its ``CameraInfo`` as the sibling ``camera_info`` topic (``image_transport``
layout). A layout's ``topics`` or the ``--topic ROLE=TOPIC`` flags override any role.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields

from stereoviz.errors import ConfigError, RecordingError
from stereoviz.io.ros_decode import (
    CAMERA_INFO,
    COMPRESSED_IMAGE,
    DETECTION2D_ARRAY,
    IMAGE,
    IMAGE_SCHEMAS,
    LASER_SCAN,
    MARKER_ARRAY,
    ODOMETRY,
    POINT_CLOUD2,
    TF_MESSAGE,
    normalize_schema,
)
from stereoviz.types import TopicInfo

#: The topics our simulator writes (and so the defaults when present).
DEFAULTS: dict[str, str] = {
    "left_image": "/stereo/left/image_raw/compressed",
    "right_image": "/stereo/right/image_raw/compressed",
    "left_info": "/stereo/left/camera_info",
    "right_info": "/stereo/right/camera_info",
    "lidar": "/scan",
    "odom": "/odom",
    "tf": "/tf",
    "tf_static": "/tf_static",
    "gt_objects": "/ground_truth/objects",
    "gt_left_boxes": "/ground_truth/left/boxes",
    "gt_right_boxes": "/ground_truth/right/boxes",
}

#: Roles that can be overridden, and the message types each accepts.
ROLE_SCHEMAS: dict[str, tuple[str, ...]] = {
    "left_image": IMAGE_SCHEMAS,
    "right_image": IMAGE_SCHEMAS,
    "left_info": (CAMERA_INFO,),
    "right_info": (CAMERA_INFO,),
    "lidar": (LASER_SCAN, POINT_CLOUD2),
    "odom": (ODOMETRY,),
    "tf": (TF_MESSAGE,),
    "tf_static": (TF_MESSAGE,),
    "gt_objects": (MARKER_ARRAY,),
    "gt_left_boxes": (DETECTION2D_ARRAY,),
    "gt_right_boxes": (DETECTION2D_ARRAY,),
}
ROLES: tuple[str, ...] = tuple(ROLE_SCHEMAS)

_OVERRIDE_HINT = 'set them with --topic ROLE=TOPIC (or a layout\'s "topics")'

# (left token, right token): stereo naming conventions, matched as whole name tokens.
_SIDE_TOKENS = (("left", "right"), ("infra1", "infra2"), ("cam0", "cam1"))
_NOT_INTENSITY = {"depth", "disparity", "confidence", "mask", "segmentation", "seg", "points"}
_TRANSPORT_SUFFIXES = {"compressed", "compresseddepth", "theora", "zstd", "ffmpeg", "h264"}
_CAMERA_CLOUD_TOKENS = {"stereo", "camera", "depth", "zed", "oak", "realsense", "disparity"}


@dataclass(frozen=True)
class TopicMap:
    """The topic of each role in one recording (None: absent). ``lidar_kind`` is ``"scan"``
    (``LaserScan``) or ``"pointcloud"`` (``PointCloud2``)."""

    left_image: str | None = None
    right_image: str | None = None
    left_info: str | None = None
    right_info: str | None = None
    lidar: str | None = None
    lidar_kind: str | None = None
    odom: str | None = None
    tf: str | None = None
    tf_static: str | None = None
    gt_objects: str | None = None
    gt_left_boxes: str | None = None
    gt_right_boxes: str | None = None
    source: str = field(default="", repr=False, compare=False)
    available: tuple[TopicInfo, ...] = field(default=(), repr=False, compare=False)

    def roles(self) -> dict[str, str]:
        """Role → topic for every role that is set."""
        return {r: getattr(self, r) for r in ROLES if getattr(self, r) is not None}

    def role_of(self, topic: str) -> str | None:
        """The role a topic plays, or None."""
        return next((r for r, t in self.roles().items() if t == topic), None)

    @property
    def has_stereo(self) -> bool:
        return None not in (self.left_image, self.right_image, self.left_info, self.right_info)

    def _prefix(self) -> str:
        return f"{self.source}: " if self.source else ""

    def require_stereo(self) -> None:
        """Raise RecordingError listing the image and CameraInfo topics present unless both
        images and both CameraInfo topics are known."""
        if self.has_stereo:
            return
        images = _listing(self.available, IMAGE_SCHEMAS)
        infos = _listing(self.available, (CAMERA_INFO,))
        if self.left_image and self.right_image:
            missing = [
                s for s, t in (("left", self.left_info), ("right", self.right_info)) if not t
            ]
            raise RecordingError(
                f"{self._prefix()}stereo pair {self.left_image} + {self.right_image} has no "
                f"CameraInfo for the {' and '.join(missing)} camera; camera_info topics: "
                f"{infos}; {_OVERRIDE_HINT}"
            )
        raise RecordingError(
            f"{self._prefix()}no stereo pair (two image topics named left/right with their "
            f"camera_info) found; image topics: {images}; camera_info topics: {infos}; "
            f"{_OVERRIDE_HINT}"
        )

    def require_lidar(self) -> None:
        """Raise RecordingError listing the scan/cloud topics present unless a LiDAR is known."""
        if self.lidar is not None:
            return
        scans = _listing(self.available, (LASER_SCAN, POINT_CLOUD2))
        raise RecordingError(
            f"{self._prefix()}no LiDAR topic (sensor_msgs/msg/LaserScan or PointCloud2) found; "
            f"scan/cloud topics: {scans}; {_OVERRIDE_HINT}"
        )


def _listing(topics: Iterable[TopicInfo], schemas: tuple[str, ...], limit: int = 12) -> str:
    found = [t for t in topics if normalize_schema(t.schema_name) in schemas]
    if not found:
        return "none"
    parts = [f"{t.name} ({t.schema_name}, {t.count} msgs)" for t in found[:limit]]
    if len(found) > limit:
        parts.append(f"… {len(found) - limit} more")
    return ", ".join(parts)


def _tokens(name: str) -> list[str]:
    return [t for t in re.split(r"[/_\-.]+", name.lower()) if t]


def _side_key(name: str) -> tuple[str, str] | None:
    """("left"|"right", name with the side token replaced by a placeholder), or None."""
    for left, right in _SIDE_TOKENS:
        hits = []
        for side, word in (("left", left), ("right", right)):
            pat = re.compile(rf"(?<![A-Za-z0-9]){word}(?![A-Za-z0-9])", re.IGNORECASE)
            if pat.search(name):
                hits.append((side, pat))
        if len(hits) == 1:
            side, pat = hits[0]
            return side, pat.sub("\0", name, count=1)
    return None


def _strip_transport(name: str) -> str:
    head, _, last = name.rpartition("/")
    return head if head and last.lower() in _TRANSPORT_SUFFIXES else name


def _info_for(image: str, infos: list[TopicInfo]) -> str | None:
    """The CameraInfo topic of an image topic: its ``camera_info`` sibling, else the
    same-side CameraInfo topic sharing the longest name prefix with it."""
    base = _strip_transport(image)
    names = {t.name for t in infos}
    side = _side_key(image)

    def side_of(name: str) -> str:
        return (_side_key(name) or ("",))[0]

    ns = base.rpartition("/")[0]
    while ns:
        candidate = f"{ns}/camera_info"
        # Walking up must not leave the camera's own namespace (``/stereo/camera_info``).
        if side is not None and side_of(candidate) != side[0]:
            break
        if candidate in names:
            return candidate
        ns = ns.rpartition("/")[0]
    same_side = [t.name for t in infos if side is None or side_of(t.name) == side[0]]
    if not same_side:
        return None

    def common(a: str) -> int:
        n = 0
        for x, y in zip(a, base, strict=False):
            if x != y:
                break
            n += 1
        return n

    best = max(same_side, key=lambda n: (common(n), -len(n)))
    return best if common(best) > 1 else None


def _by_schema(topics: list[TopicInfo], *schemas: str) -> list[TopicInfo]:
    return [
        t
        for t in topics
        if normalize_schema(t.schema_name) in schemas and t.message_encoding == "cdr"
    ]


def _find_stereo(topics: list[TopicInfo]) -> tuple[str | None, str | None]:
    images = [t for t in _by_schema(topics, IMAGE, COMPRESSED_IMAGE)]
    images = [t for t in images if not (_NOT_INTENSITY & set(_tokens(t.name)))]
    infos = _by_schema(topics, CAMERA_INFO)
    sides: dict[str, dict[str, TopicInfo]] = {"left": {}, "right": {}}
    for t in images:
        sk = _side_key(t.name)
        if sk is not None:
            sides[sk[0]][sk[1] + "|" + normalize_schema(t.schema_name)] = t
    best: tuple[tuple, str, str] | None = None
    for key, left in sides["left"].items():
        right = sides["right"].get(key)
        if right is None:
            continue
        name = left.name.lower()
        score = (
            left.name == DEFAULTS["left_image"] and right.name == DEFAULTS["right_image"],
            left.count > 0 and right.count > 0,
            "rect" in name,
            _info_for(left.name, infos) is not None and _info_for(right.name, infos) is not None,
            "color" in name or "colour" in name,
            normalize_schema(left.schema_name) == IMAGE,  # lossless and no decode cost
            -len(left.name),
        )
        if best is None or score > best[0]:
            best = (score, left.name, right.name)
    if best is None:
        return None, None
    return best[1], best[2]


def _pick(candidates: list[TopicInfo], prefer: Iterable[str], contains: str = "") -> str | None:
    """Exact preferred names first, then names containing ``contains``, preferring topics with
    messages and shorter names."""
    if not candidates:
        return None
    names = {t.name: t for t in candidates}
    for p in prefer:
        if p in names:
            return p
    return min(
        candidates,
        key=lambda t: (t.count == 0, contains not in t.name.lower(), len(t.name), t.name),
    ).name


def _find_lidar(topics: list[TopicInfo]) -> tuple[str | None, str | None]:
    scans = _by_schema(topics, LASER_SCAN)
    if scans:
        return _pick(scans, ("/scan",), "scan"), "scan"
    clouds = [
        t
        for t in _by_schema(topics, POINT_CLOUD2)
        if not (_CAMERA_CLOUD_TOKENS & set(_tokens(t.name)))
    ]
    if clouds:
        return _pick(
            clouds, ("/points", "/velodyne_points", "/lidar/points"), "point"
        ), "pointcloud"
    return None, None


def _find_side_topic(candidates: list[TopicInfo], side: str, must: str) -> str | None:
    named = [
        t for t in candidates if must in t.name.lower() and (_side_key(t.name) or ("",))[0] == side
    ]
    return _pick(named, ())


def discover_topics(
    topics: list[TopicInfo], overrides: Mapping[str, str | None] | None = None, *, source: str = ""
) -> TopicMap:
    """Assign topics to roles. ``overrides`` maps a role (:data:`ROLES`) to a topic; an empty
    string or ``"none"`` disables the role. Raises ConfigError for an unknown role and
    RecordingError for an override naming a topic the recording lacks or of the wrong type.
    ``source`` (the file) prefixes error messages."""
    topics = list(topics)
    by_name = {t.name: t for t in topics}
    found: dict[str, str | None] = {}
    found["left_image"], found["right_image"] = _find_stereo(topics)
    infos = _by_schema(topics, CAMERA_INFO)
    found["lidar"], lidar_kind = _find_lidar(topics)
    tfs = _by_schema(topics, TF_MESSAGE)
    found["tf"] = _pick([t for t in tfs if t.name.endswith("/tf")], ("/tf",))
    found["tf_static"] = _pick([t for t in tfs if t.name.endswith("/tf_static")], ("/tf_static",))
    found["odom"] = _pick(_by_schema(topics, ODOMETRY), ("/odom",), "odom")
    markers = [t for t in _by_schema(topics, MARKER_ARRAY) if "ground_truth" in t.name.lower()]
    found["gt_objects"] = _pick(markers, (DEFAULTS["gt_objects"],), "objects")
    dets = _by_schema(topics, DETECTION2D_ARRAY)
    for side in ("left", "right"):
        role = f"gt_{side}_boxes"
        found[role] = (
            DEFAULTS[role]
            if DEFAULTS[role] in {t.name for t in dets}
            else _find_side_topic(dets, side, "ground_truth")
        )

    given = dict(overrides or {})
    unknown = sorted(set(given) - set(ROLES))
    if unknown:
        raise ConfigError(
            f"topic overrides: unknown role {', '.join(map(repr, unknown))}; "
            f"expected one of {', '.join(ROLES)}"
        )
    for role, topic in given.items():
        if topic is None or str(topic).strip().lower() in ("", "none"):
            found[role] = None
            continue
        t = by_name.get(topic)
        allowed = ROLE_SCHEMAS[role]
        if t is None:
            raise RecordingError(
                f"{source + ': ' if source else ''}topic override {role}={topic}: no such topic; "
                f"{' or '.join(allowed)} topics: {_listing(topics, allowed)}"
            )
        if normalize_schema(t.schema_name) not in allowed:
            raise RecordingError(
                f"{source + ': ' if source else ''}topic override {role}={topic}: expected "
                f"{' or '.join(allowed)}, found {t.schema_name}"
            )
        found[role] = topic
        if role == "lidar":
            lidar_kind = "scan" if normalize_schema(t.schema_name) == LASER_SCAN else "pointcloud"
    for side in ("left", "right"):
        if f"{side}_info" not in given:
            image = found[f"{side}_image"]
            found[f"{side}_info"] = _info_for(image, infos) if image else None
    if found["lidar"] is None:
        lidar_kind = None
    values = {f.name: found.get(f.name) for f in fields(TopicMap) if f.name in ROLES}
    return TopicMap(**values, lidar_kind=lidar_kind, source=source, available=tuple(topics))


def parse_topic_overrides(items: Iterable[str]) -> dict[str, str]:
    """``["lidar=/front/scan", "odom=none"]`` (the ``--topic`` flag) → role → topic.
    Raises ConfigError naming the item that is not ``ROLE=TOPIC`` with a known role."""
    out: dict[str, str] = {}
    for item in items:
        role, sep, topic = item.partition("=")
        role = role.strip().replace("-", "_")
        if not sep or not role:
            raise ConfigError(f"--topic {item!r}: expected ROLE=TOPIC, e.g. lidar=/scan")
        if role not in ROLE_SCHEMAS:
            raise ConfigError(
                f"--topic {item!r}: unknown role {role!r}; expected one of {', '.join(ROLES)}"
            )
        out[role] = topic.strip()
    return out
