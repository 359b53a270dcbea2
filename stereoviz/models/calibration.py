"""Calibration data for the depth and size models, and fitting them: what ``stereoviz calibrate``
runs to adapt the estimator to a user's own stereo rig.

Two sources of samples (one row per object seen in both images):

**A CSV the user collects** (or ``stereoviz simulate --dataset calibration`` writes). A header
row names the columns; order does not matter, other columns are ignored, lines starting with
``#`` are comments. Columns:

===================  ========  ===============================================================
column               needed    meaning
===================  ========  ===============================================================
``depth_m``          yes       true depth Z of the object's centre along the left camera's
                               optical axis (camera_left_optical z), metres, > 0
``disparity_px``     one of    Eq. 1 disparity of the pair (mean of the 4 corner offsets
                               x_left - x_right), pixels, > 0
``left_x1 … right_y2``  the two  the left and right boxes (x1, y1, x2, y2), pixels: the
                               disparity (when ``disparity_px`` is absent) and box size
``width_m``          size      true width across the line of sight (a cylinder's diameter)
``height_m``         size      true height, metres
``box_w_px``         size      left box width and height, pixels (else from the left box)
``box_h_px``
``occlusion``        no        fraction of the object hidden in the left image, 0…1
``occlusion_right``  no        same in the right image
``truncated``        no        0/1: a box is cut by the image border
``class_name``       no        object class, reported per class
===================  ========  ===============================================================

The size model is fitted when ``width_m`` and ``height_m`` are present; rows with an empty size
cell train only the depth model. The rig the rows were collected with (CameraInfo of the rectified
pair) comes from ``--rig`` or from a sidecar ``<name>.json`` holding ``"recorded_rig"`` (the
simulator writes one).

**A recording with ground truth** (``/ground_truth/objects`` and per-frame true boxes, as the
simulator writes): each frame's true boxes are paired by object id, the true depth is the
object's centre moved into the left optical frame through TF, the rig comes from CameraInfo.

Rows more occluded than ``max_occlusion`` or truncated by the image border are left out of the
fit by default (their boxes do not show the object's extent, so their disparity and size do not
either); :class:`CalibrationResult` says how many.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stereoviz.errors import ConfigError, RecordingError
from stereoviz.models.estimator import DEPTH_MODEL_FILE, SIZE_MODEL_FILE
from stereoviz.models.ground_truth import ground_truth_frames, is_truncated
from stereoviz.models.regressor import (
    DEFAULT_ROUNDS,
    CrossValidation,
    DepthModel,
    SizeModel,
    save_models,
)
from stereoviz.pipeline.stereo import StereoRig, corner_disparities, edge_disparities
from stereoviz.types import CameraInfo

__all__ = [
    "BOX_COLUMNS",
    "CalibrationResult",
    "CalibrationSamples",
    "fit_models",
    "read_calibration_csv",
    "read_rig",
    "samples_from_recording",
]

BOX_COLUMNS = tuple(f"{s}_{c}" for s in ("left", "right") for c in ("x1", "y1", "x2", "y2"))
DEFAULT_MAX_OCCLUSION = 0.3
_SAMPLE_COLUMNS = ("disparity_px", "depth_m", "box_w_px", "box_h_px", "width_m", "height_m")
_ARRAY_FIELDS = (*_SAMPLE_COLUMNS, "occlusion", "truncated")


# --------------------------------------------------------------------------------------------
# Samples
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CalibrationSamples:
    """N calibration rows. All arrays (N,) float64: ``disparity_px`` (Eq. 1), ``depth_m`` (true
    Z, metres), ``box_w_px``/``box_h_px`` (left box, pixels), ``width_m``/``height_m`` (true
    size, metres; NaN when unknown), ``occlusion`` (max of both images, 0…1; 0 when unknown);
    ``truncated`` (N,) bool; ``class_name`` N strings. ``rig``: what the rows were collected
    with, when the source says."""

    source: str
    disparity_px: np.ndarray
    depth_m: np.ndarray
    box_w_px: np.ndarray
    box_h_px: np.ndarray
    width_m: np.ndarray
    height_m: np.ndarray
    occlusion: np.ndarray
    truncated: np.ndarray
    class_name: tuple[str, ...]
    rig: StereoRig | None = None

    def __len__(self) -> int:
        return len(self.depth_m)

    def select(self, mask: np.ndarray) -> CalibrationSamples:
        """The rows where ``mask`` (N,) bool is true."""
        m = np.asarray(mask, dtype=bool)
        arrays = {k: getattr(self, k)[m] for k in _ARRAY_FIELDS}
        names = tuple(n for n, keep in zip(self.class_name, m, strict=True) if keep)
        return CalibrationSamples(self.source, **arrays, class_name=names, rig=self.rig)

    @property
    def has_sizes(self) -> np.ndarray:
        """(N,) bool: rows with a usable size target (true size and box size known, > 0)."""
        cols = (self.width_m, self.height_m, self.box_w_px, self.box_h_px)
        ok = np.ones(len(self), dtype=bool)
        for c in cols:
            ok &= np.isfinite(c) & (c > 0)
        return ok

    @staticmethod
    def concatenate(parts: Sequence[CalibrationSamples]) -> CalibrationSamples:
        """One sample set from several (the first part's rig; all must agree)."""
        if not parts:
            raise ConfigError("calibration: expected at least one data source, got none")
        rigs = {p.rig for p in parts if p.rig is not None}
        if len(rigs) > 1:
            raise ConfigError(
                "calibration: expected every data source to come from one rig, found "
                + "; ".join(f"{p.source}: {p.rig}" for p in parts)
            )
        arrays = {k: np.concatenate([getattr(p, k) for p in parts]) for k in _ARRAY_FIELDS}
        return CalibrationSamples(
            ", ".join(p.source for p in parts),
            **arrays,
            class_name=tuple(n for p in parts for n in p.class_name),
            rig=next(iter(rigs), None),
        )


# --------------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------------


def _number(path: Path, line: int, column: str, text: str, *, required: bool) -> float:
    text = text.strip()
    if not text:
        if required:
            raise ConfigError(f"{path}:{line}: column {column!r}: expected a number, found nothing")
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(
            f"{path}:{line}: column {column!r}: expected a number, found {text!r}"
        ) from None
    if not math.isfinite(value):
        if required:
            raise ConfigError(
                f"{path}:{line}: column {column!r}: expected a finite number, found {text!r}"
            )
        return math.nan
    return value


def _flag(path: Path, line: int, column: str, text: str) -> bool:
    t = text.strip().lower()
    if t in ("", "0", "false", "no"):
        return False
    if t in ("1", "true", "yes"):
        return True
    raise ConfigError(f"{path}:{line}: column {column!r}: expected 0 or 1, found {text!r}")


def _sidecar_rig(csv_path: Path) -> StereoRig | None:
    side = csv_path.with_suffix(".json")
    if not side.is_file():
        return None
    return read_rig([side])


class _Row:
    """Parses one CSV data row; every error names the file, line and column."""

    def __init__(self, path: Path, header: list[str]) -> None:
        self.path = path
        self.col = {name: i for i, name in enumerate(header)}
        col = self.col
        self.has_boxes = all(c in col for c in BOX_COLUMNS)
        missing = [c for c in ("depth_m",) if c not in col]
        if "disparity_px" not in col and not self.has_boxes:
            missing.append("disparity_px (or the boxes " + ", ".join(BOX_COLUMNS) + ")")
        if missing:
            raise ConfigError(
                f"{path}: expected column(s) {', '.join(missing)}; found {', '.join(header)}"
            )
        self.with_size = "width_m" in col and "height_m" in col
        self.box_size = "box_w_px" in col and "box_h_px" in col
        if self.with_size and not (self.has_boxes or self.box_size):
            raise ConfigError(
                f"{path}: columns width_m/height_m need the box size: expected box_w_px and "
                f"box_h_px (or the boxes {', '.join(BOX_COLUMNS)}); found {', '.join(header)}"
            )
        self.n = len(header)

    def parse(self, line: int, cells: list[str]) -> tuple[list[float], float, bool, str]:
        """(the six sample values in ``_SAMPLE_COLUMNS`` order, occlusion, truncated, class)."""
        path, col = self.path, self.col
        if len(cells) < self.n:
            raise ConfigError(
                f"{path}:{line}: expected {self.n} cells (one per header column), "
                f"found {len(cells)}"
            )

        def num(name: str, required: bool = True) -> float:
            return _number(path, line, name, cells[col[name]], required=required)

        z = num("depth_m")
        if z <= 0:
            raise ConfigError(f"{path}:{line}: column 'depth_m': expected > 0 m, found {z:g}")
        box = [num(c) for c in BOX_COLUMNS] if self.has_boxes else None
        if box is not None:
            for side, (x1, _, x2, _) in (("left", box[:4]), ("right", box[4:])):
                if not x2 > x1:
                    raise ConfigError(
                        f"{path}:{line}: columns '{side}_x1'/'{side}_x2': expected x2 > x1, "
                        f"found {x1:g} and {x2:g}"
                    )
        if "disparity_px" in col:
            d = num("disparity_px")
        else:
            assert box is not None
            d = float(corner_disparities(np.array(box[:4]), np.array(box[4:]))[0])
        if self.box_size:
            w_px, h_px = num("box_w_px", False), num("box_h_px", False)
        elif box is not None:
            w_px, h_px = box[2] - box[0], box[3] - box[1]
        else:
            w_px = h_px = math.nan
        occ = 0.0
        for c in ("occlusion", "occlusion_right"):
            if c in col:
                o = num(c, False)
                if math.isfinite(o) and not 0.0 <= o <= 1.0:
                    raise ConfigError(
                        f"{path}:{line}: column {c!r}: expected a fraction 0…1, found {o:g}"
                    )
                occ = max(occ, o if math.isfinite(o) else 0.0)
        w = num("width_m", False) if self.with_size else math.nan
        h = num("height_m", False) if self.with_size else math.nan
        trunc = "truncated" in col and _flag(path, line, "truncated", cells[col["truncated"]])
        name = cells[col["class_name"]].strip() if "class_name" in col else ""
        return [d, z, w_px, h_px, w, h], occ, trunc, name


def read_calibration_csv(path: str | Path) -> CalibrationSamples:
    """Read and validate a calibration CSV (columns in the module docstring).

    Raises ConfigError naming the file, line and column for a missing column, a cell that is
    not a number, a depth that is not positive, an occlusion outside 0…1 or a box whose
    x2 <= x1; and when most disparities are not positive (left and right swapped). Rows with
    a non-positive disparity are kept (:func:`fit_models` leaves them out, and says so). The rig
    comes from a sidecar ``<name>.json`` when there is one.
    """
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            # Comment lines are dropped before csv sees them; keep each kept line's number.
            kept = [(i + 1, t) for i, t in enumerate(fh) if not t.lstrip().startswith("#")]
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the calibration CSV ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{path}: expected a UTF-8 text CSV, found binary data ({exc.reason})"
        ) from None
    reader = csv.reader(t for _, t in kept)
    try:
        row = _Row(path, [h.strip() for h in next(reader)])
    except StopIteration:
        raise ConfigError(f"{path}: expected a CSV header row, found an empty file") from None
    values: list[list[float]] = []
    lines: list[int] = []
    occlusion: list[float] = []
    truncated: list[bool] = []
    names: list[str] = []
    for cells in reader:
        if not any(c.strip() for c in cells):
            continue
        line = kept[reader.line_num - 1][0]
        v, occ, trunc, name = row.parse(line, cells)
        values.append(v)
        lines.append(line)
        occlusion.append(occ)
        truncated.append(trunc)
        names.append(name)
    if not names:
        raise ConfigError(f"{path}: expected data rows after the header, found none")
    table = np.asarray(values, dtype=np.float64)
    # A few non-positive disparities happen (boxes cut by the border, occluded in one image)
    # and are left out of the fit; most of them means the two cameras are swapped.
    bad = np.flatnonzero(table[:, 0] <= 0)
    if len(bad) > len(table) / 2:
        raise ConfigError(
            f"{path}: {len(bad)} of {len(table)} rows have a non-positive disparity "
            f"x_left - x_right (first at line {lines[bad[0]]}): are left and right swapped?"
        )
    return CalibrationSamples(
        str(path),
        **{k: table[:, i] for i, k in enumerate(_SAMPLE_COLUMNS)},
        occlusion=np.asarray(occlusion, dtype=np.float64),
        truncated=np.asarray(truncated, dtype=bool),
        class_name=tuple(names),
        rig=_sidecar_rig(path),
    )


# --------------------------------------------------------------------------------------------
# The rig
# --------------------------------------------------------------------------------------------

_RIG_FIELDS = ("fx", "fy", "cx", "cy", "baseline_m", "width", "height")


def _rig_from_mapping(where: str, doc: Any) -> StereoRig:
    if isinstance(doc, dict) and isinstance(doc.get("recorded_rig"), dict):
        doc = doc["recorded_rig"]
    if not isinstance(doc, dict) or not all(k in doc for k in _RIG_FIELDS):
        found = ", ".join(sorted(doc)) if isinstance(doc, dict) else type(doc).__name__
        raise ConfigError(
            f"{where}: expected a rig object with {', '.join(_RIG_FIELDS)} (or one under "
            f"'recorded_rig'); found {found}"
        )
    try:
        vals = {k: float(doc[k]) for k in _RIG_FIELDS}
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: rig values must be numbers ({exc})") from None
    if not (vals["fx"] > 0 and vals["fy"] > 0 and vals["baseline_m"] > 0):
        raise ConfigError(f"{where}: expected fx, fy and baseline_m > 0, found {vals}")
    return StereoRig(
        vals["fx"],
        vals["fy"],
        vals["cx"],
        vals["cy"],
        vals["baseline_m"],
        int(vals["width"]),
        int(vals["height"]),
    )


def _camera_info_yaml(path: Path) -> CameraInfo:
    """A ROS ``camera_info_manager`` / ``camera_calibration`` YAML file as CameraInfo."""
    import yaml

    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read it ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    try:
        p = np.asarray(doc["projection_matrix"]["data"], dtype=np.float64).reshape(3, 4)
        w, h = int(doc["image_width"]), int(doc["image_height"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(
            f"{path}: expected a camera_info YAML with image_width, image_height and "
            f"projection_matrix.data (12 numbers); {type(exc).__name__}: {exc}"
        ) from None
    return CameraInfo(
        0, str(doc.get("camera_name", path.stem)), w, h, "plumb_bob", np.zeros(5), p[:, :3],
        np.eye(3), p,
    )  # fmt: skip


def read_rig(sources: Sequence[str | Path]) -> StereoRig:
    """The rectified rig from: one ``.mcap`` recording (its first CameraInfo pair), one
    ``.json`` (the rig's fields ``fx fy cx cy baseline_m width height``, or the simulator's
    sidecar with ``recorded_rig``), or two ``camera_info`` YAML files (left, right: the files
    ROS ``camera_calibration`` writes)."""
    paths = [Path(s) for s in sources]
    if len(paths) == 1 and paths[0].suffix.lower() == ".mcap":
        from stereoviz.io.mcap_reader import Recording

        with Recording(paths[0]) as rec:
            tm = rec.topic_map
            tm.require_stereo()
            infos: dict[str, CameraInfo] = {}
            for topic, _, value in rec.messages([tm.left_info, tm.right_info]):  # type: ignore[list-item]
                if isinstance(value, CameraInfo):
                    infos.setdefault("left" if topic == tm.left_info else "right", value)
                if len(infos) == 2:
                    break
        if len(infos) < 2:
            raise ConfigError(f"{paths[0]}: expected CameraInfo on both cameras, found {infos}")
        return StereoRig.from_camera_info(infos["left"], infos["right"])
    if len(paths) == 1 and paths[0].suffix.lower() == ".json":
        try:
            doc = json.loads(paths[0].read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(f"{paths[0]}: cannot read it ({exc.strerror})") from None
        except ValueError as exc:
            raise ConfigError(f"{paths[0]}: not valid JSON ({exc})") from None
        return _rig_from_mapping(str(paths[0]), doc)
    if len(paths) == 2 and all(p.suffix.lower() in (".yaml", ".yml") for p in paths):
        left, right = (_camera_info_yaml(p) for p in paths)
        try:
            return StereoRig.from_camera_info(left, right)
        except RecordingError as exc:
            raise ConfigError(f"{paths[0]}, {paths[1]}: {exc}") from None
    raise ConfigError(
        "rig: expected one .mcap recording, one .json rig file, or two camera_info .yaml files "
        f"(left right); found {', '.join(str(p) for p in paths) or 'nothing'}"
    )


def samples_from_recording(
    path: str | Path,
    *,
    every: int = 1,
    max_frames: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> CalibrationSamples:
    """Calibration rows from a recording with ground truth: one per object with a true box
    in both images of a frame (paired by object id), Eq. 1 on the true boxes — a box column
    cut by the image border (within 1 px, as ``truncated`` says) left out, so the rows of
    truncated objects (kept with ``include_truncated``) have their uncut column's disparity,
    or none (NaN, dropped) when both are cut."""
    cols: dict[str, list[float]] = {k: [] for k in _SAMPLE_COLUMNS}
    occ: list[float] = []
    trunc: list[bool] = []
    names: list[str] = []
    rig: StereoRig | None = None
    for k, tf in enumerate(ground_truth_frames(path, every=every, max_frames=max_frames)):
        if rig is None:
            rig = tf.rig
        elif tf.rig != rig:
            raise ConfigError(
                f"{path}: expected one stereo rig throughout, found {rig} and later {tf.rig}"
            )
        right = {b.object_id: b for b in tf.gt_right}
        for lb in tf.gt_left:
            rb = right.get(lb.object_id)
            truth = tf.truths.get(lb.object_id)
            if rb is None or truth is None or truth.depth_m <= 0:
                continue
            d = float(
                edge_disparities(np.array(lb.box), np.array(rb.box), rig.width, margin_px=1.0)[0]
            )
            cols["disparity_px"].append(d)
            cols["depth_m"].append(truth.depth_m)
            cols["box_w_px"].append(lb.box[2] - lb.box[0])
            cols["box_h_px"].append(lb.box[3] - lb.box[1])
            cols["width_m"].append(truth.width_m)
            cols["height_m"].append(truth.height_m)
            occ.append(max(lb.occlusion, rb.occlusion))
            trunc.append(
                is_truncated(lb.box, rig.width, rig.height)
                or is_truncated(rb.box, rig.width, rig.height)
            )
            names.append(lb.class_name)
        if progress is not None:
            progress(k + 1)
    if not names:
        raise ConfigError(f"{path}: expected objects with true boxes in both images, found none")
    return CalibrationSamples(
        str(path),
        **{k: np.asarray(v, dtype=np.float64) for k, v in cols.items()},
        occlusion=np.asarray(occ, dtype=np.float64),
        truncated=np.asarray(trunc, dtype=bool),
        class_name=tuple(names),
        rig=rig,
    )


# --------------------------------------------------------------------------------------------
# Fitting
# --------------------------------------------------------------------------------------------


@dataclass
class CalibrationResult:
    """Both fitted models, their k-fold cross-validation, and what was left out and why."""

    depth_model: DepthModel
    size_model: SizeModel | None
    depth_cv: CrossValidation
    size_cv: CrossValidation | None
    n_rows: int
    n_depth: int
    n_size: int
    excluded: dict[str, int]
    per_class: dict[str, int]

    def save(self, model_dir: str | Path) -> list[Path]:
        """Write ``depth_model.json`` (and ``size_model.json``) into ``model_dir`` as one
        pair: both go to temporary files first and are renamed into place only when both are
        written, so an error leaves the folder's existing models byte-identical, never a new
        depth model beside the old size model. Without a fitted size model (no true sizes in
        the data) an existing ``size_model.json`` is left as it is: it depends on the rig only,
        which :func:`~stereoviz.models.estimator.load_models` checks."""
        folder = Path(model_dir)
        if folder.exists() and not folder.is_dir():
            raise ConfigError(f"{folder}: expected a folder for the models, found a file")
        items: list[tuple[DepthModel | SizeModel, Path]] = [
            (self.depth_model, folder / DEPTH_MODEL_FILE)
        ]
        if self.size_model is not None:
            items.append((self.size_model, folder / SIZE_MODEL_FILE))
        return save_models(items)

    def format(self) -> str:
        """What ``stereoviz calibrate`` prints: the data used and both CV tables."""
        rig = self.depth_model.rig
        lines = [
            f"rig: {rig.width}x{rig.height} px, fx {rig.fx:g} px, fy {rig.fy:g} px, "
            f"baseline {rig.baseline_m:g} m",
            f"rows: {self.n_rows} read, {self.n_depth} used for depth, {self.n_size} for size"
            + (
                " (left out: " + ", ".join(f"{v} {k}" for k, v in self.excluded.items()) + ")"
                if self.excluded
                else ""
            ),
        ]
        if self.per_class and any(self.per_class):
            lines.append(
                "classes: " + ", ".join(f"{k} {v}" for k, v in sorted(self.per_class.items()))
            )
        k = len(self.depth_cv.fold_sizes)
        lines += ["", f"depth model, {k}-fold cross-validation (metres):", self.depth_cv.format()]
        if self.size_cv is not None:
            lines += ["", f"size model, {k}-fold cross-validation (metres):", self.size_cv.format()]
        else:
            lines += ["", "size model: not fitted (no true width_m/height_m in the data)"]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {
            "rig": self.depth_model.metadata.get("rig"),
            "rows": self.n_rows,
            "depth_rows": self.n_depth,
            "size_rows": self.n_size,
            "excluded": dict(self.excluded),
            "classes": dict(self.per_class),
            "depth_cv": self.depth_cv.to_dict(),
            "size_cv": None if self.size_cv is None else self.size_cv.to_dict(),
        }


def fit_models(
    samples: CalibrationSamples,
    rig: StereoRig | None = None,
    *,
    folds: int = 5,
    seed: int = 0,
    num_rounds: int = DEFAULT_ROUNDS,
    max_occlusion: float = DEFAULT_MAX_OCCLUSION,
    include_truncated: bool = False,
    classes: Sequence[str] | None = None,
    min_depth_m: float = 0.0,
    max_depth_m: float = math.inf,
) -> CalibrationResult:
    """Fit the depth model (and the size model where sizes are known) on ``samples``, after a
    ``folds``-fold cross-validation with the same settings. ``rig``: the rig the samples were
    collected with (default ``samples.rig``). Rows more occluded than ``max_occlusion``,
    truncated ones (unless ``include_truncated``), rows of other ``classes`` and rows outside
    ``[min_depth_m, max_depth_m]`` are left out."""
    rig = rig or samples.rig
    if rig is None:
        raise ConfigError(
            f"{samples.source}: no rig: expected a sidecar .json with 'recorded_rig' beside "
            "the CSV, or --rig (a recording .mcap, a rig .json, or left and right camera_info "
            ".yaml files)"
        )
    if not 0.0 <= max_occlusion <= 1.0:
        raise ConfigError(f"max occlusion: expected a fraction 0…1, got {max_occlusion}")
    keep = np.ones(len(samples), dtype=bool)
    excluded: dict[str, int] = {}

    def drop(mask: np.ndarray, why: str) -> None:
        nonlocal keep
        n = int(np.count_nonzero(keep & mask))
        if n:
            excluded[why] = n
        keep &= ~mask

    drop(~(samples.disparity_px > 0), "non-positive disparity")
    drop(samples.occlusion > max_occlusion, f"occluded > {max_occlusion:g}")
    if not include_truncated:
        drop(samples.truncated, "truncated")
    if classes:
        wanted = set(classes)
        drop(np.array([c not in wanted for c in samples.class_name], dtype=bool), "other classes")
    drop(
        (samples.depth_m < min_depth_m) | (samples.depth_m > max_depth_m),
        f"outside {min_depth_m:g}–{max_depth_m:g} m",
    )
    used = samples.select(keep)
    if len(used) < max(10, folds):
        raise ConfigError(
            f"{samples.source}: expected at least {max(10, folds)} usable rows for the depth "
            f"model, found {len(used)} of {len(samples)} (left out: {excluded or 'none'})"
        )
    depth = DepthModel(rig, num_rounds=num_rounds)
    depth_cv = depth.cross_validate(used.disparity_px, used.depth_m, k=folds, seed=seed)
    depth.fit(used.disparity_px, used.depth_m)

    sized = used.select(used.has_sizes)
    size = size_cv = None
    if len(sized) >= max(10, folds):
        size = SizeModel(rig, num_rounds=num_rounds)
        args = (sized.depth_m, sized.box_w_px, sized.box_h_px, sized.width_m, sized.height_m)
        size_cv = size.cross_validate(*args, k=folds, seed=seed)
        size.fit(*args)
    per_class: dict[str, int] = {}
    for c in used.class_name:
        if c:
            per_class[c] = per_class.get(c, 0) + 1
    return CalibrationResult(
        depth_model=depth,
        size_model=size,
        depth_cv=depth_cv,
        size_cv=size_cv,
        n_rows=len(samples),
        n_depth=len(used),
        n_size=len(sized) if size is not None else 0,
        excluded=excluded,
        per_class=per_class,
    )
