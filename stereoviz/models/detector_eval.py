"""How accurate is the detector? Ultralytics-compatible mAP, precision and recall on labelled
images — what ``stereoviz evaluate-detector`` prints.

Labelled images come from

- recordings with ground truth (``stereoviz simulate``): both images of every ``every``-th
  stereo frame with their true boxes. A true box more than ``max_occlusion`` hidden, or under
  ``min_box_px`` wide or tall (the training labels skip those, see
  :func:`stereoviz.sim.datasets.make_detector_dataset`), is an *ignore region*: nobody demands
  it, and a detection on it is neither right nor wrong. Each box is tagged LiDAR-invisible when
  the recording's ``/ground_truth/objects`` says the 2-D LiDAR cannot see its object.
- YOLO datasets (a ``data.yaml`` with ``names`` and the ``val`` split: ``images/…`` beside
  ``labels/…`` with ``class cx cy w h`` lines normalised 0…1, as Ultralytics reads them).

The detector runs as Ultralytics' ``val`` does (conf 0.001, NMS IoU 0.7, 300 detections) and
the scoring is :mod:`stereoviz.pipeline.detection_metrics`: AP50/AP50-95 per class, mAP50 over
the classes with true boxes, and precision/recall at the deployed threshold ``conf`` (0.25),
recall also for boxes at least ``min_height_px`` (20) tall. The pre-processing is the
predictor's (what the pipeline runs), not ``val``'s rectangular batches, so a figure can differ
from ``yolo val`` in the third decimal.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stereoviz.errors import ConfigError, RecordingError
from stereoviz.pipeline.detection_metrics import (
    AP_CONF,
    METHODS,
    DetectionAccumulator,
    DetectionMetrics,
)
from stereoviz.types import BoxAnnotation, Detection

__all__ = [
    "DEFAULT_MAX_OCCLUSION",
    "DEFAULT_MIN_BOX_PX",
    "IMAGE_SUFFIXES",
    "TARGET_MAP50",
    "TARGET_RECALL",
    "DetectorEvalReport",
    "LabelledImage",
    "Target",
    "evaluate_detector",
    "recording_images",
    "source_kind",
    "yolo_dataset_images",
    "yolo_dataset_names",
]

#: Issue 4's targets on held-out worlds.
TARGET_MAP50 = 0.90
TARGET_RECALL = 0.95
DEFAULT_MAX_OCCLUSION = 0.7
#: The training labels skip boxes under 3 px wide or tall.
DEFAULT_MIN_BOX_PX = 3.0
#: Image files a YOLO split may hold (those OpenCV reads of Ultralytics' IMG_FORMATS).
IMAGE_SUFFIXES = (".bmp", ".jpeg", ".jpg", ".png", ".tif", ".tiff", ".webp")
LIDAR_INVISIBLE = "lidar_invisible"


@dataclass(frozen=True)
class LabelledImage:
    """One image with its true boxes. ``image``: (H, W, 3) uint8 RGB; ``truth``: boxes in its
    pixels; ``ignore``: per box, an ignore region; ``lidar_invisible``: per box, whether the
    LiDAR cannot see the object (None where the source does not say)."""

    source: str
    image: np.ndarray
    truth: tuple[BoxAnnotation, ...]
    ignore: tuple[bool, ...]
    lidar_invisible: tuple[bool, ...] | None = None


# --------------------------------------------------------------------------------------------
# Sources
# --------------------------------------------------------------------------------------------


def source_kind(path: str | Path) -> str:
    """``"recording"`` for an ``.mcap`` file, ``"dataset"`` for a YOLO ``data.yaml`` or a folder
    holding one; ConfigError otherwise."""
    p = Path(path)
    if p.is_dir():
        if (p / "data.yaml").is_file():
            return "dataset"
        raise ConfigError(
            f"{p}: a folder source must hold a YOLO data.yaml; found none (pass a .mcap "
            "recording or a data.yaml)"
        )
    if not p.exists():
        raise ConfigError(f"{p}: not found (expected a .mcap recording or a YOLO data.yaml)")
    if p.suffix.lower() in (".yaml", ".yml"):
        return "dataset"
    if p.suffix.lower() == ".mcap":
        return "recording"
    raise ConfigError(
        f"{p}: expected a .mcap recording, a YOLO data.yaml or a folder with one; "
        f"found a {p.suffix or 'suffix-less'} file"
    )


def recording_images(
    path: str | Path,
    *,
    every: int = 1,
    max_frames: int | None = None,
    max_occlusion: float = DEFAULT_MAX_OCCLUSION,
    min_box_px: float = DEFAULT_MIN_BOX_PX,
) -> Iterator[LabelledImage]:
    """Left then right image of every ``every``-th stereo frame of a recording with true boxes
    (at most ``max_frames`` frames). Raises RecordingError when it has no per-image truth."""
    from stereoviz.io.mcap_reader import Recording

    if every < 1:
        raise ConfigError(f"every: expected a frame step >= 1, got {every}")
    with Recording(path) as rec:
        tm = rec.topic_map
        if tm.gt_left_boxes is None or tm.gt_right_boxes is None:
            raise RecordingError(
                f"{rec.path}: expected true boxes of both cameras (/ground_truth/left/boxes and "
                f"/ground_truth/right/boxes, as `stereoviz simulate` records), found "
                f"left={tm.gt_left_boxes or 'none'}, right={tm.gt_right_boxes or 'none'}"
            )
        visible = {o.object_id: o.lidar_visible for o in rec.ground_truth()}
        n = 0
        for k, frame in enumerate(rec.frames()):
            if k % every:
                continue
            if max_frames is not None and n >= max_frames:
                break
            if frame.gt_left is None or frame.gt_right is None:
                continue
            n += 1
            for side, image, truth in (
                ("left", frame.stereo.left, frame.gt_left),
                ("right", frame.stereo.right, frame.gt_right),
            ):
                boxes = tuple(truth)
                source = f"{rec.path.name}@{frame.stamp_ns} {side}"
                yield LabelledImage(
                    source=source,
                    image=_rgb(image.data, source),
                    truth=boxes,
                    ignore=tuple(
                        b.occlusion > max_occlusion
                        or b.box[2] - b.box[0] < min_box_px
                        or b.box[3] - b.box[1] < min_box_px
                        for b in boxes
                    ),
                    lidar_invisible=(
                        tuple(not visible.get(b.object_id, True) for b in boxes)
                        if visible
                        else None
                    ),
                )


def _rgb(data: np.ndarray, source: str) -> np.ndarray:
    if data.dtype != np.uint8:
        raise RecordingError(
            f"{source}: expected an 8-bit image for the detector, found {data.dtype}"
        )
    return np.repeat(data[:, :, None], 3, axis=2) if data.ndim == 2 else data


def _dataset_yaml(path: str | Path) -> tuple[Path, dict[str, Any]]:
    import yaml

    p = Path(path)
    if p.is_dir():
        p = p / "data.yaml"
    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"dataset {p}: cannot read it ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"dataset {p}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict) or "names" not in doc:
        raise ConfigError(f"dataset {p}: expected a YOLO data.yaml mapping with 'names'")
    return p, doc


def yolo_dataset_names(path: str | Path) -> dict[int, str]:
    """{class id: name} of a YOLO dataset (``names`` as a list or mapping)."""
    from stereoviz.models.detector import load_names_file

    p, _ = _dataset_yaml(path)
    return load_names_file(p)


def _split_images(yaml_path: Path, doc: dict[str, Any], split: str) -> list[Path]:
    if split not in doc or doc[split] in (None, ""):
        raise ConfigError(f"dataset {yaml_path}: no '{split}' split (found {sorted(doc)})")
    root = Path(doc.get("path") or yaml_path.parent)
    if not root.is_absolute():
        root = (yaml_path.parent / root).resolve()
    entries = doc[split] if isinstance(doc[split], list) else [doc[split]]
    images: list[Path] = []
    for entry in entries:
        p = Path(str(entry))
        p = p if p.is_absolute() else root / p
        if p.is_dir():
            images += sorted(f for f in p.rglob("*") if f.suffix.lower() in IMAGE_SUFFIXES)
        elif p.is_file() and p.suffix.lower() == ".txt":
            # An image list, one path a line, relative to the dataset root (Ultralytics).
            for line in p.read_text(encoding="utf-8").splitlines():
                if line.strip():
                    q = Path(line.strip())
                    images.append(q if q.is_absolute() else (root / q).resolve())
        else:
            raise ConfigError(
                f"dataset {yaml_path}: {split} path {p} is neither a folder nor an image list"
            )
    if not images:
        raise ConfigError(f"dataset {yaml_path}: the {split} split has no images")
    return images


def _label_path(image: Path) -> Path:
    """Ultralytics' img2label_paths: the last ``/images/`` becomes ``/labels/``, suffix .txt."""
    parts = list(image.parts)
    for i in range(len(parts) - 2, -1, -1):
        if parts[i] == "images":
            parts[i] = "labels"
            break
    return Path(*parts).with_suffix(".txt")


def _read_labels(path: Path, names: dict[int, str], w: int, h: int) -> list[BoxAnnotation]:
    if not path.is_file():
        return []  # Ultralytics: an image without a label file shows background only
    out: list[BoxAnnotation] = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            vals = [float(v) for v in line.split()]
        except ValueError:
            raise ConfigError(
                f"{path}:{n}: expected numbers 'class cx cy w h', found {line!r}"
            ) from None
        if len(vals) == 5:
            cls, cx, cy, bw, bh = vals
            x1, y1, x2, y2 = cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2
        elif len(vals) >= 7 and len(vals) % 2 == 1:  # a polygon label: its bounding box
            cls, xs, ys = vals[0], vals[1::2], vals[2::2]
            x1, y1, x2, y2 = min(xs), min(ys), max(xs), max(ys)
        else:
            raise ConfigError(
                f"{path}:{n}: expected 'class cx cy w h' (5 numbers) or a polygon, found "
                f"{len(vals)} numbers"
            )
        if cls != int(cls) or int(cls) not in names:
            raise ConfigError(
                f"{path}:{n}: class {cls:g} is not in the dataset's names (0..{len(names) - 1})"
            )
        out.append(BoxAnnotation(len(out), names[int(cls)], (x1 * w, y1 * h, x2 * w, y2 * h)))
    return out


def yolo_dataset_images(path: str | Path, *, split: str = "val") -> Iterator[LabelledImage]:
    """The images of one split of a YOLO dataset with their label boxes (no ignore regions:
    a YOLO label file holds only the boxes to find)."""
    import cv2

    yaml_path, doc = _dataset_yaml(path)
    names = yolo_dataset_names(yaml_path)
    for image_path in _split_images(yaml_path, doc, split):
        bgr = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ConfigError(f"{image_path}: OpenCV cannot decode it (expected PNG, JPEG, …)")
        h, w = bgr.shape[:2]
        truth = tuple(_read_labels(_label_path(image_path), names, w, h))
        yield LabelledImage(
            source=str(image_path),
            image=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
            truth=truth,
            ignore=(False,) * len(truth),
        )


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Target:
    """One target: ``value`` >= ``limit`` over ``count`` samples; ``passed`` None without any."""

    name: str
    value: float
    limit: float
    count: int

    @property
    def passed(self) -> bool | None:
        if self.count == 0 or math.isnan(self.value):
            return None
        return self.value >= self.limit

    def to_dict(self) -> dict[str, Any]:
        value = None if math.isnan(self.value) else self.value
        return {"name": self.name, "value": value, "limit": self.limit, "count": self.count,
                "passed": self.passed}  # fmt: skip


@dataclass(frozen=True)
class SourceSummary:
    """One evaluated source: its path, kind (recording/dataset), images and true boxes; with
    several sources also its own ``map50``, ``recall_tall`` over ``truths_tall`` boxes and
    LiDAR-invisible recall (None where it has no such boxes or nobody says)."""

    path: str
    kind: str
    images: int
    truths: int
    ignored: int
    map50: float | None = None
    truths_tall: int | None = None
    recall_tall: float | None = None
    lidar_invisible_recall: float | None = None


@dataclass(frozen=True)
class DetectorEvalReport:
    """What :func:`evaluate_detector` found. ``metrics``: the scores; ``lidar_invisible``:
    (matched, total) LiDAR-invisible boxes >= ``min_height_px`` at ``conf`` (None when no source
    says which objects the LiDAR misses); ``ap_conf``: the detector's confidence threshold."""

    metrics: DetectionMetrics
    sources: tuple[SourceSummary, ...]
    model: str
    ap_conf: float
    max_occlusion: float
    min_box_px: float
    lidar_invisible: tuple[int, int] | None = None

    def targets(self) -> list[Target]:
        """mAP50 >= 0.90 over all classes; recall >= 0.95 for boxes >= 20 px tall, over all
        objects, per class and over the LiDAR-invisible objects."""
        m = self.metrics
        with_truth = [c for c in m.classes if c.truths]
        h = f"{m.min_height_px:g} px"
        out = [
            Target("mAP50, all classes", m.map50, TARGET_MAP50, len(with_truth)),
            Target(f"recall >= {h}, all objects", m.recall_tall, TARGET_RECALL, m.truths_tall),
        ]
        if self.lidar_invisible is not None:
            hit, total = self.lidar_invisible
            value = hit / total if total else float("nan")
            out.append(Target(f"recall >= {h}, LiDAR-invisible", value, TARGET_RECALL, total))
        for c in m.classes:
            if c.truths_tall:
                out.append(
                    Target(f"recall >= {h}, {c.name}", c.recall_tall, TARGET_RECALL, c.truths_tall)
                )
        return out

    def passed(self) -> bool:
        """Every target with samples met."""
        return all(t.passed is not False for t in self.targets())

    def to_dict(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "ap_conf": self.ap_conf,
            "max_occlusion": self.max_occlusion,
            "min_box_px": self.min_box_px,
            "sources": [
                {
                    k: (None if isinstance(v, float) and math.isnan(v) else v)
                    for k, v in s.__dict__.items()
                }
                for s in self.sources
            ],
            "metrics": self.metrics.to_dict(),
            "lidar_invisible": (
                None
                if self.lidar_invisible is None
                else {"matched": self.lidar_invisible[0], "total": self.lidar_invisible[1]}
            ),
            "targets": [t.to_dict() for t in self.targets()],
            "passed": self.passed(),
        }

    def _header(self) -> list[str]:
        m = self.metrics
        srcs = "; ".join(
            f"{s.path} ({s.images} images, {s.truths} boxes, {s.ignored} ignored)"
            for s in self.sources
        )
        note = "" if self.ap_conf <= AP_CONF else f" (Ultralytics val uses {AP_CONF:g})"
        return [
            f"detector: {self.model}",
            f"sources: {srcs}",
            f"AP: detections above conf {self.ap_conf:g}{note}, {m.method} matching, IoU 0.5 "
            f"(AP50) and 0.5:0.95; recall/precision at conf {m.conf:g}, IoU 0.5",
            f"ignored: true boxes more than {100 * self.max_occlusion:g} % occluded or under "
            f"{self.min_box_px:g} px (recordings); {m.ignored} in all",
        ]

    def _rows(self) -> list[tuple[str, ...]]:
        m = self.metrics
        h = f"{m.min_height_px:g}"
        rows: list[tuple[str, ...]] = [
            (
                "class",
                "GT",
                f"GT>={h}px",
                "ignored",
                "AP50",
                "AP50-95",
                f"R@{m.conf:g} (>={h}px)",
                f"R@{m.conf:g}",
                f"P@{m.conf:g}",
            )  # fmt: skip
        ]
        for c in m.classes:
            rows.append((c.name, str(c.truths), str(c.truths_tall), str(c.ignored), _f(c.ap50),
                         _f(c.ap50_95),
                         _f(c.recall_tall), _f(c.recall), _f(c.precision)))  # fmt: skip
        rows.append(("all", str(m.truths), str(m.truths_tall), str(m.ignored), _f(m.map50),
                     _f(m.map50_95),
                     _f(m.recall_tall), _f(m.recall), _f(m.precision)))  # fmt: skip
        if self.lidar_invisible is not None:
            hit, total = self.lidar_invisible
            rows.append(("LiDAR-invisible", "", str(total), "", "", "",
                         _f(hit / total if total else float("nan")), "", ""))  # fmt: skip
        return rows

    def _source_rows(self) -> list[tuple[str, ...]]:
        """One row per source when several were scored together (else none)."""
        if len(self.sources) < 2 or self.sources[0].map50 is None:
            return []
        m = self.metrics
        h = f"{m.min_height_px:g}"
        rows = [("source", "images", f"GT>={h}px", "mAP50", f"R@{m.conf:g} (>={h}px)",
                 "R LiDAR-invisible")]  # fmt: skip
        for s in self.sources:
            li = s.lidar_invisible_recall
            rows.append((s.path, str(s.images), str(s.truths_tall), _f(s.map50),
                         _f(s.recall_tall), "" if li is None else _f(li)))  # fmt: skip
        return rows

    def _target_lines(self) -> list[str]:
        lines = []
        for t in self.targets():
            mark = {True: "PASS", False: "MISS", None: "n/a "}[t.passed]
            lines.append(f"{mark}  {t.name:<34} {_f(t.value)} >= {t.limit:.2f}  (n = {t.count})")
        return lines

    def format(self) -> str:
        """The plain-text report: header, per-class table, per-source table, targets."""
        per_source = _text_table(self._source_rows())
        return "\n".join([*self._header(), "", *_text_table(self._rows()), "",
                          *([*per_source, ""] if per_source else []), "targets:",
                          *("  " + x for x in self._target_lines())])  # fmt: skip

    def to_markdown(self) -> str:
        """The report as Markdown (for the README): notes, tables, the targets."""
        per_source = _md_table(self._source_rows())
        return "\n".join(
            [
                *(f"- {x}" for x in self._header()),
                "",
                *_md_table(self._rows()),
                "",
                *([*per_source, ""] if per_source else []),
                "Targets:",
                "",
                *(f"- `{x}`" for x in self._target_lines()),
                "",
            ]  # fmt: skip
        )


def _text_table(rows: list[tuple[str, ...]]) -> list[str]:
    """Aligned plain-text rows: the first column left-aligned, the others right-aligned."""
    if not rows:
        return []
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return [
        "  ".join(
            (cell.ljust(w) if i == 0 else cell.rjust(w))
            for i, (cell, w) in enumerate(zip(r, widths, strict=True))
        ).rstrip()
        for r in rows
    ]


def _md_table(rows: list[tuple[str, ...]]) -> list[str]:
    """A Markdown table of ``rows`` (the first is the header); the ``all`` row in bold."""
    if not rows:
        return []
    md = ["| " + " | ".join(rows[0]) + " |", "|" + "|".join(
        ":---" if i == 0 else "---:" for i in range(len(rows[0]))) + "|"]  # fmt: skip
    for r in rows[1:]:
        bold = r[0] == "all"
        md.append("| " + " | ".join(f"**{c}**" if bold and c else c for c in r) + " |")
    return md


def _f(x: float) -> str:
    return "-" if x is None or math.isnan(x) else f"{x:.3f}"


# --------------------------------------------------------------------------------------------
# Running the detector
# --------------------------------------------------------------------------------------------


def _class_ids(names: dict[int, str]) -> dict[str, int]:
    return {name: i for i, name in sorted(names.items())}


def evaluate_detector(
    sources: Sequence[str | Path],
    *,
    detector: Any = None,
    model: str | Path | None = None,
    every: int = 1,
    max_frames: int | None = None,
    split: str = "val",
    conf: float = 0.25,
    min_height_px: float = 20.0,
    max_occlusion: float = DEFAULT_MAX_OCCLUSION,
    min_box_px: float = DEFAULT_MIN_BOX_PX,
    method: str = "ultralytics",
    progress: Callable[[int], None] | None = None,
) -> DetectorEvalReport:
    """Run a detector over labelled images and score it.

    ``sources``: recordings (.mcap) and YOLO datasets (data.yaml or its folder), scored
    together. ``detector``: anything with ``detect_images(list of (H, W, 3) uint8 RGB) -> list of
    list[Detection]`` (and optionally ``names``, ``conf``, ``path``); default: a
    :class:`~stereoviz.models.detector.Detector` on ``model`` (default: the shipped one) with
    Ultralytics' val settings (conf 0.001, NMS IoU 0.7, 300 detections). ``every`` /
    ``max_frames``: frame step and cap per recording; ``split``: the dataset split. ``conf``:
    threshold of the precision/recall figures; ``progress(images_done)`` after each image.
    """
    if not sources:
        raise ConfigError("evaluate-detector: expected at least one source, got none")
    if method not in METHODS:
        raise ConfigError(f"matching: expected one of {', '.join(METHODS)}, got {method!r}")
    if not 0.0 <= conf < 1.0:
        raise ConfigError(f"conf: expected 0 <= conf < 1, got {conf}")
    if not 0.0 <= max_occlusion <= 1.0:
        raise ConfigError(f"max_occlusion: expected 0…1, got {max_occlusion}")
    if min_height_px < 0 or min_box_px < 0:
        raise ConfigError(
            f"min_height_px / min_box_px: expected >= 0, got {min_height_px} / {min_box_px}"
        )
    if max_frames is not None and max_frames < 1:
        raise ConfigError(f"max_frames: expected at least 1, got {max_frames}")
    if every < 1:
        raise ConfigError(f"every: expected a frame step >= 1, got {every}")
    kinds = [(Path(s), source_kind(s)) for s in sources]  # bad paths fail before model loading
    if detector is None:
        from stereoviz.models.detector import Detector

        detector = Detector(model, conf=AP_CONF, iou=0.7, max_det=300)
    det_conf = float(getattr(detector, "conf", AP_CONF))
    if conf < det_conf:
        raise ConfigError(
            f"conf {conf:g} is below the detector's own threshold {det_conf:g}: detections "
            "between them are never produced"
        )
    ids = _class_ids(dict(getattr(detector, "names", {}) or {}))
    acc = DetectionAccumulator(method=method)
    summaries = []
    done = 0
    several = len(kinds) > 1
    for path, kind in kinds:
        own = DetectionAccumulator(method=method) if several else None
        images: Iterator[LabelledImage]
        if kind == "recording":
            images = recording_images(
                path, every=every, max_frames=max_frames, max_occlusion=max_occlusion,
                min_box_px=min_box_px,
            )  # fmt: skip
        else:
            images = yolo_dataset_images(path, split=split)
        n_img = n_truth = n_ign = 0
        for item in _batched(images, 2 if kind == "recording" else 1):
            results = detector.detect_images([it.image for it in item])
            for it, dets in zip(item, results, strict=True):
                _add(acc, ids, it, dets)
                if own is not None:
                    _add(own, ids, it, dets)
                n_img += 1
                n_ign += sum(it.ignore)
                n_truth += len(it.truth) - sum(it.ignore)
                done += 1
                if progress is not None:
                    progress(done)
        figures = {}
        if own is not None:
            own.names = {i: n for n, i in ids.items()}
            m, li = _score(own, conf, min_height_px)
            figures = dict(map50=m.map50, truths_tall=m.truths_tall, recall_tall=m.recall_tall,
                           lidar_invisible_recall=_ratio(li))  # fmt: skip
        summaries.append(SourceSummary(str(path), kind, n_img, n_truth, n_ign, **figures))
    acc.names = {i: n for n, i in ids.items()}
    metrics, lidar = _score(acc, conf, min_height_px)
    return DetectorEvalReport(
        metrics=metrics,
        sources=tuple(summaries),
        model=str(getattr(detector, "path", type(detector).__name__)),
        ap_conf=det_conf,
        max_occlusion=float(max_occlusion),
        min_box_px=float(min_box_px),
        lidar_invisible=lidar,
    )


def _score(
    acc: DetectionAccumulator, conf: float, min_height_px: float
) -> tuple[DetectionMetrics, tuple[int, int] | None]:
    """The metrics and the (matched, total) LiDAR-invisible boxes (None where no image says)."""
    metrics = acc.metrics(conf=conf, min_height_px=min_height_px)
    lidar = None
    if LIDAR_INVISIBLE in acc.flag_names():
        lidar = acc.recall(conf, min_height_px=min_height_px, flag=LIDAR_INVISIBLE)
    return metrics, lidar


def _ratio(hit_total: tuple[int, int] | None) -> float | None:
    if hit_total is None or hit_total[1] == 0:
        return None
    return hit_total[0] / hit_total[1]


def _batched(items: Iterator[LabelledImage], n: int) -> Iterator[list[LabelledImage]]:
    batch: list[LabelledImage] = []
    for it in items:
        batch.append(it)
        if len(batch) == n:
            yield batch
            batch = []
    if batch:
        yield batch


def _add(
    acc: DetectionAccumulator, ids: dict[str, int], item: LabelledImage, dets: Sequence[Detection]
) -> None:
    """Score one image: class names → shared ids (new names get the next free id)."""
    for name in [d.class_name for d in dets] + [b.class_name for b in item.truth]:
        ids.setdefault(name, max(ids.values(), default=-1) + 1)
    flags = None
    if item.lidar_invisible is not None:
        flags = {LIDAR_INVISIBLE: np.array(item.lidar_invisible, dtype=bool)}
    acc.add_image(
        np.array([d.box for d in dets], dtype=np.float64).reshape(-1, 4),
        np.array([d.score for d in dets], dtype=np.float64),
        np.array([ids[d.class_name] for d in dets], dtype=np.int64),
        np.array([b.box for b in item.truth], dtype=np.float64).reshape(-1, 4),
        np.array([ids[b.class_name] for b in item.truth], dtype=np.int64),
        np.array(item.ignore, dtype=bool),
        flags,
    )
