"""The YOLO object detector: any Ultralytics detect export in ONNX, run with onnxruntime.

No torch or ultralytics at run time. The export's own metadata (``names``, ``imgsz``, ``stride``,
``batch``, ``task``, ``end2end``, ``args``, written by Ultralytics' exporter as ``str()`` of Python
values) says how to feed it; pre- and post-processing reproduce Ultralytics' predictor
(``stereoviz.pipeline.detect_decode``), so a user sees the boxes they saw in Ultralytics:

- static-shape export: letterbox to exactly ``imgsz`` (h, w);
- dynamic-shape export (``dynamic=True``): Ultralytics' minimum-rectangle letterbox (pad to a
  multiple of ``stride`` only) at the export's ``imgsz``, as ``predict(imgsz=<export imgsz>)``.

Images are RGB (as ``types.ImageFrame.data``), boxes come back in original image pixels.
"""

from __future__ import annotations

import ast
import os
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from stereoviz.errors import ConfigError, ModelError
from stereoviz.pipeline import detect_decode as dd
from stereoviz.types import Detection

Mode = Literal["auto", "batched", "sequential", "parallel"]
MODES: tuple[str, ...] = ("auto", "batched", "sequential", "parallel")
SUPPORTED = (
    "supported: Ultralytics detect exports, one output of shape (B, 4+nc, A) "
    "(YOLOv8/YOLO11 head) or (B, N, 6) (end-to-end: x1, y1, x2, y2, score, class)"
)
#: Ultralytics' predictor default when nothing else says the input size.
DEFAULT_IMGSZ = 640


def default_model_path() -> Path:
    """The shipped detector, ``stereoviz/assets/detector.onnx`` (it may not exist yet)."""
    return Path(__file__).resolve().parents[1] / "assets" / "detector.onnx"


def load_names_file(path: str | Path) -> dict[int, str]:
    """Read class names from an Ultralytics ``data.yaml`` or a text file with one name a line.

    YAML (``.yaml``/``.yml``): the ``names`` entry (a ``{id: name}`` mapping or a list), or the
    whole document when it is itself such a mapping or list. Text: one name a line; blank lines
    are skipped. Ids must run 0…n-1.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"names file {path}: cannot read it ({exc.strerror})") from None
    if path.suffix.lower() in {".yaml", ".yml"}:
        import yaml

        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            first = str(exc).splitlines()[0]
            raise ConfigError(f"names file {path}: not valid YAML ({first})") from None
        raw = doc.get("names") if isinstance(doc, dict) and "names" in doc else doc
        if not isinstance(raw, (dict, list)):
            raise ConfigError(
                f"names file {path}: expected a 'names' mapping or list, found {type(raw).__name__}"
            )
        return _check_names(raw, f"names file {path}")
    names = [line.strip() for line in text.splitlines() if line.strip()]
    if not names:
        raise ConfigError(f"names file {path}: expected one class name a line, found none")
    return dict(enumerate(names))


def _check_names(raw: dict | list, where: str) -> dict[int, str]:
    """Normalise names to ``{0: name, …}``, as Ultralytics' ``check_class_names``."""
    if isinstance(raw, (list, tuple)):
        raw = dict(enumerate(raw))
    try:
        names = {int(k): str(v) for k, v in raw.items()}
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: class ids must be integers, found {list(raw)[:5]}") from None
    if not names:
        raise ConfigError(f"{where}: no class names")
    if sorted(names) != list(range(len(names))):
        raise ConfigError(
            f"{where}: class ids must run 0..{len(names) - 1}, found {sorted(names)[:10]}"
        )
    return names


def _parse_metadata(meta: dict[str, str], path: Path) -> dict[str, Any]:
    """Parse the ``str()``-encoded values Ultralytics writes into ONNX ``metadata_props``."""
    out: dict[str, Any] = dict(meta)
    for key in ("stride", "batch", "channels"):
        if key in meta:
            try:
                out[key] = int(meta[key])
            except ValueError:
                raise ModelError(
                    f"{path}: metadata '{key}' should be an integer, found {meta[key]!r}"
                ) from None
    for key in ("imgsz", "names", "args", "end2end"):
        if key in meta:
            try:
                out[key] = ast.literal_eval(meta[key])
            except (ValueError, SyntaxError):
                raise ModelError(
                    f"{path}: metadata '{key}' is not a Python literal: {meta[key][:60]!r}"
                ) from None
    return out


def _dim(value: Any) -> int | None:
    """An ONNX dimension: an int, or None where it is symbolic/unknown."""
    return value if isinstance(value, int) and value > 0 else None


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class Detector:
    """A YOLO ONNX detector with Ultralytics' pre/post-processing.

    ``model_path``: an ``.onnx`` export (default: :func:`default_model_path`). ``names``
    overrides the class names in the metadata (see :func:`load_names_file`). ``conf``, ``iou``,
    ``max_det`` and ``classes`` are Ultralytics' predict arguments with its defaults. ``threads``:
    onnxruntime intra-op threads (default: all usable cores). ``mode`` says how
    :meth:`detect_pair` runs the two images: ``batched`` (one run of batch 2; needs a dynamic or
    2-image batch), ``sequential`` (two runs), ``parallel`` (two sessions running at once, each
    with half the threads) or ``auto`` (parallel with two threads or more and a dynamic batch or
    a batch of 1, else batched where the model allows it, else sequential:
    ``benchmarks/bench_detector.py`` measures why). ``imgsz`` (int or (h, w)) overrides the
    input size of a dynamic-shape export.

    ``accepts_mono``: (H, W) images need no conversion to RGB first (callers may pass them).

    Attributes: ``names`` {id: name}, ``input_size`` (h, w), ``batch`` (int or ``"dynamic"``),
    ``task``, ``end2end``, ``stride``, ``dynamic_shape`` (input h/w free), ``metadata`` (parsed).
    """

    accepts_mono = True

    def __init__(
        self,
        model_path: str | Path | None = None,
        *,
        names: dict[int, str] | list[str] | None = None,
        conf: float = 0.25,
        iou: float = 0.7,
        max_det: int = 300,
        threads: int | None = None,
        mode: Mode = "auto",
        classes: Sequence[int] | None = None,
        imgsz: int | tuple[int, int] | None = None,
    ) -> None:
        if not 0.0 <= conf <= 1.0:
            raise ConfigError(f"detector conf must be in [0, 1], found {conf}")
        if not 0.0 <= iou <= 1.0:
            raise ConfigError(f"detector iou must be in [0, 1], found {iou}")
        if max_det < 1:
            raise ConfigError(f"detector max_det must be >= 1, found {max_det}")
        if mode not in MODES:
            raise ConfigError(f"detector mode must be one of {', '.join(MODES)}, found {mode!r}")
        if threads is not None and threads < 1:
            raise ConfigError(f"detector threads must be >= 1, found {threads}")
        self.conf, self.iou, self.max_det = float(conf), float(iou), int(max_det)
        self.classes = None if classes is None else [int(c) for c in classes]
        self.threads = threads or _cpu_count()

        if model_path is None:
            path = default_model_path()
            if not path.is_file():
                raise ModelError(
                    f"no shipped detector at {path}; pass your own YOLO ONNX export with "
                    "--model MODEL.onnx (or Detector(model_path=...))"
                )
        else:
            path = Path(model_path)
            if not path.is_file():
                raise ModelError(f"detector model {path} not found")
        self.path = path
        self._sessions = [self._open_session(self.threads)]
        self._inspect(self._sessions[0], names, imgsz)
        self.mode = self._resolve_mode(mode)
        self._pool: ThreadPoolExecutor | None = None
        if self.mode == "parallel":
            half = max(1, self.threads // 2)
            self._sessions = [self._open_session(half), self._open_session(half)]
            self._pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="stereoviz-ort")
        self._timings: dict[str, float] = {}
        # Per-thread scratch for the input tensors (see dd.TensorBuffers): two slots, as the
        # sequential and parallel pair modes hold both images' tensors before inference.
        self._buffers = threading.local()

    # ---------------------------------------------------------------------------------------
    # Loading
    # ---------------------------------------------------------------------------------------

    def _open_session(self, threads: int):  # noqa: ANN202 - onnxruntime type
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        # Spinning threads burn the other core between frames that the rest of the pipeline
        # (matching, costmaps, the viewer) needs; on 2 cores it buys nothing measurable.
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        opts.add_session_config_entry("session.inter_op.allow_spinning", "0")
        opts.log_severity_level = 3
        try:
            return ort.InferenceSession(
                str(self.path), sess_options=opts, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own pybind exception types
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ModelError(f"{self.path}: not a loadable ONNX model ({first[:200]})") from None

    def _inspect(self, session: Any, names: dict[int, str] | list[str] | None, imgsz: Any) -> None:
        path = self.path
        self.metadata = _parse_metadata(dict(session.get_modelmeta().custom_metadata_map), path)
        meta = self.metadata
        self.task = str(meta.get("task", "detect"))
        if self.task != "detect":
            raise ModelError(
                f"{path}: metadata task is '{self.task}', not 'detect'; {SUPPORTED} "
                "(segment, pose, obb and classify models are not)"
            )

        inp = self._read_input(session)
        self._read_output(session, names)
        self._read_input_size(inp, imgsz)

    def _read_input(self, session: Any) -> Any:
        """Check the one image input; set the input name, dtype and batch."""
        path = self.path
        inputs = session.get_inputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4:
            found = ", ".join(f"{i.name} {tuple(i.shape)}" for i in inputs)
            raise ModelError(f"{path}: expected one image input (B, 3, H, W), found {found}")
        inp = inputs[0]
        if _dim(inp.shape[1]) not in (None, 3):
            raise ModelError(f"{path}: expected 3 input channels (RGB), found {inp.shape[1]}")
        if inp.type not in ("tensor(float)", "tensor(float16)"):
            raise ModelError(f"{path}: expected a float input tensor, found {inp.type}")
        self._input_name = inp.name
        self._input_dtype = np.float16 if inp.type == "tensor(float16)" else np.float32
        b = _dim(inp.shape[0])
        self.batch: int | str = b if b is not None else "dynamic"
        return inp

    def _read_output(self, session: Any, names: dict[int, str] | list[str] | None) -> None:
        """Decide the output layout (raw or end-to-end) and the class names; check they agree."""
        path, meta = self.path, self.metadata
        outputs = session.get_outputs()
        shapes = ", ".join(f"{o.name} {tuple(o.shape)}" for o in outputs)
        if len(outputs) != 1:
            hint = " (two outputs is a segmentation export)" if len(outputs) == 2 else ""
            raise ModelError(
                f"{path}: expected one output, found {len(outputs)}: {shapes}{hint}; {SUPPORTED}"
            )
        out_shape = outputs[0].shape
        if len(out_shape) != 3:
            raise ModelError(
                f"{path}: expected a rank-3 output, found {outputs[0].name} {tuple(out_shape)}; "
                f"{SUPPORTED}"
            )
        d1, d2 = _dim(out_shape[1]), _dim(out_shape[2])
        args = meta.get("args") if isinstance(meta.get("args"), dict) else {}
        self.end2end = bool(meta.get("end2end", False) or args.get("nms", False))
        if not self.end2end and "end2end" not in meta and d2 == 6:
            self.end2end = True  # foreign export: Ultralytics' own rule, last dim 6 → end-to-end
        if self.end2end and d2 != 6:
            raise ModelError(
                f"{path}: end-to-end output must be (B, N, 6), found {tuple(out_shape)}; "
                f"{SUPPORTED}"
            )

        meta_names = meta.get("names")
        if names is not None:
            self._names: dict[int, str] = _check_names(names, "names override")
        elif isinstance(meta_names, (dict, list)) and meta_names:
            try:
                self._names = _check_names(meta_names, f"{path}: metadata 'names'")
            except ConfigError as exc:  # the model file is at fault, not the user's settings
                raise ModelError(str(exc)) from None
        else:
            self._names = {}
        self._nc: int | None = None
        if not self.end2end:
            if d1 is None:
                # Ultralytics' dynamic export without onnxslim leaves even the 4+nc rows
                # symbolic; the names say nc, and the first output is checked against them.
                self._nc = len(self._names) or None
            elif d1 < 5:
                raise ModelError(
                    f"{path}: raw detect output must be (B, 4+nc, A) with nc >= 1, found "
                    f"{tuple(out_shape)}; {SUPPORTED}"
                )
            else:
                self._nc = d1 - 4
            n_names = len(self._names)
            if d1 is not None and n_names and n_names != self._nc:
                v5 = (
                    " (a YOLOv5-style (B, A, 5+nc) output with objectness)"
                    if (d2 == n_names + 5)
                    else ""
                )
                raise ModelError(
                    f"{path}: output {tuple(out_shape)} has {self._nc} class rows but there are "
                    f"{n_names} class names{v5}; {SUPPORTED}"
                )
            if not meta and d1 is not None and d2 is not None and d1 > d2:
                raise ModelError(
                    f"{path}: output {tuple(out_shape)} looks like (B, A, C), not (B, 4+nc, A); "
                    f"{SUPPORTED}"
                )
        if not self._names and self._nc is not None:
            self._names = {i: f"class{i}" for i in range(self._nc)}

    def _read_input_size(self, inp: Any, imgsz: Any) -> None:
        """The (h, w) to letterbox to: the fixed input, or imgsz for a free-shape export."""
        path, meta = self.path, self.metadata
        self.stride = int(meta.get("stride", 32))
        h, w = _dim(inp.shape[2]), _dim(inp.shape[3])
        self.dynamic_shape = h is None or w is None
        if not self.dynamic_shape:
            if imgsz is not None and _as_hw(imgsz) != (h, w):
                raise ConfigError(
                    f"{path}: the model input is fixed at {h}x{w} (h x w); imgsz {imgsz} "
                    "cannot change it"
                )
            self.input_size: tuple[int, int] = (int(h), int(w))  # type: ignore[arg-type]
        else:
            size = imgsz if imgsz is not None else meta.get("imgsz", DEFAULT_IMGSZ)
            self.input_size = _as_hw(size)
            # Ultralytics' check_imgsz rounds a free input size up to a multiple of the stride.
            s = self.stride
            self.input_size = (
                -(-self.input_size[0] // s) * s,
                -(-self.input_size[1] // s) * s,
            )

    def _resolve_mode(self, mode: str) -> str:
        two = self.batch == "dynamic" or (isinstance(self.batch, int) and self.batch >= 2)
        if mode == "batched" and not two:
            raise ConfigError(
                f"{self.path}: mode 'batched' needs a dynamic batch or a batch of 2, the model "
                f"has batch {self.batch}; use 'sequential' or 'parallel'"
            )
        if mode == "auto":
            # Two sessions of half the threads each beat one run of batch 2 on few cores: on
            # the 2-core reference machine 22 against 30 ms per pair (bench_detector.py), and
            # `stereoviz process` 30 against 24 pairs/s; one thread cannot run two at once, and
            # a fixed batch of 2 would pad every single image to two.
            if self.threads >= 2 and self.batch in ("dynamic", 1):
                return "parallel"
            return "batched" if two else "sequential"
        return mode

    # ---------------------------------------------------------------------------------------
    # Properties
    # ---------------------------------------------------------------------------------------

    @property
    def names(self) -> dict[int, str]:
        """{class id: name}, from the override, the ONNX metadata or ``class0…``."""
        return dict(self._names)

    @property
    def timings(self) -> dict[str, float]:
        """Milliseconds spent in the last call: ``preprocess_ms``, ``inference_ms``,
        ``postprocess_ms``."""
        return dict(self._timings)

    def __repr__(self) -> str:
        kind = "end2end" if getattr(self, "end2end", False) else "raw"
        return (
            f"Detector({str(getattr(self, 'path', '?'))!r}, "
            f"{len(getattr(self, '_names', {}))} classes, "
            f"input {getattr(self, 'input_size', '?')}, "
            f"batch {getattr(self, 'batch', '?')}, {kind}, mode {getattr(self, 'mode', '?')})"
        )

    def close(self) -> None:
        """Release the worker threads of parallel mode (sessions go with the object)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    # ---------------------------------------------------------------------------------------
    # Detection
    # ---------------------------------------------------------------------------------------

    def detect(self, image_rgb: np.ndarray) -> list[Detection]:
        """Detect objects in one (H, W, 3) uint8 RGB image; boxes in its pixels."""
        return self.detect_images([image_rgb])[0]

    def detect_pair(
        self, left_rgb: np.ndarray, right_rgb: np.ndarray
    ) -> tuple[list[Detection], list[Detection]]:
        """Detect in both images of a stereo pair, run as ``mode`` says."""
        return self.detect_prepared(self._prepare(left_rgb, right_rgb, reuse=True))

    def prepare_pair(self, left_rgb: np.ndarray, right_rgb: np.ndarray) -> PreparedPair:
        """The preprocessing of :meth:`detect_pair` alone (letterbox, tensors), so that it can
        run in another thread, ahead of :meth:`detect_prepared` (``stereoviz process`` does it
        while the network runs on the previous pair). The tensors are new arrays, never this
        detector's reused buffers, so several prepared pairs may wait at once."""
        return self._prepare(left_rgb, right_rgb, reuse=False)

    def _prepare(self, left_rgb: np.ndarray, right_rgb: np.ndarray, *, reuse: bool) -> PreparedPair:
        images = (left_rgb, right_rgb)
        if self.mode == "batched":
            tensor, params, ms = self._preprocess(images, reuse=reuse)
            return PreparedPair((tensor,), (params[0], params[1]), _shapes(images), ms)
        # Each image on its own, as two Ultralytics predict calls would see them.
        pre = [self._preprocess([im], slot=i, reuse=reuse) for i, im in enumerate(images)]
        return PreparedPair(
            (pre[0][0], pre[1][0]),
            (pre[0][1][0], pre[1][1][0]),
            _shapes(images),
            pre[0][2] + pre[1][2],
        )

    def detect_prepared(self, prepared: PreparedPair) -> tuple[list[Detection], list[Detection]]:
        """Run the network on a :meth:`prepare_pair` result and decode: the detections of
        :meth:`detect_pair` on the same images (the same arrays, the same calls)."""
        t1 = time.perf_counter()
        if len(prepared.tensors) == 1:  # batched: one run of both
            raw = self._infer(self._sessions[0], prepared.tensors[0])
            t2 = time.perf_counter()
            left, right = self._postprocess(raw, list(prepared.params), list(prepared.shapes))
        else:
            if self.mode == "parallel" and self._pool is not None:
                futures = [
                    self._pool.submit(self._infer, s, t)
                    for s, t in zip(self._sessions, prepared.tensors, strict=True)
                ]
                raws = [f.result() for f in futures]
            else:
                raws = [self._infer(self._sessions[0], t) for t in prepared.tensors]
            t2 = time.perf_counter()
            left, right = (
                self._postprocess(r, [p], [shape])[0]
                for r, p, shape in zip(raws, prepared.params, prepared.shapes, strict=True)
            )
        self._timings = {
            "preprocess_ms": prepared.preprocess_ms,
            "inference_ms": (t2 - t1) * 1e3,
            "postprocess_ms": (time.perf_counter() - t2) * 1e3,
        }
        return left, right

    def detect_images(self, images: Sequence[np.ndarray]) -> list[list[Detection]]:
        """Detect in several images, in runs of the model's batch (all at once when dynamic).

        Each image: (H, W, 3) uint8 RGB, (H, W, 4) RGBA or (H, W) mono8. Returns one list of
        detections per image, highest score first.
        """
        images = list(images)
        if not images:
            return []
        tensors, boxes, pre_ms = self._preprocess(images)
        t1 = time.perf_counter()
        step = len(images) if self.batch == "dynamic" else int(self.batch)
        raw = np.concatenate(
            [
                self._infer(self._sessions[0], tensors[i : i + step])
                for i in range(0, len(images), step)
            ]
        )
        t2 = time.perf_counter()
        dets = self._postprocess(raw, boxes, [im.shape[:2] for im in images])
        self._timings = {
            "preprocess_ms": pre_ms,
            "inference_ms": (t2 - t1) * 1e3,
            "postprocess_ms": (time.perf_counter() - t2) * 1e3,
        }
        return dets

    def _preprocess(
        self, images: Sequence[np.ndarray], slot: int = 0, *, reuse: bool = True
    ) -> tuple[np.ndarray, list[dd.Letterbox], float]:
        """Letterbox and stack images: (B, 3, h, w) tensor, their letterboxes, milliseconds.

        Mono and RGBA images go to ``dd.letterbox_tensor`` as they are: it resizes them in their
        own channel count, which gives the RGB conversion's values without copying every pixel.
        The tensor lives in this thread's buffers of ``slot``: the next call with the same slot
        overwrites it, so it must reach onnxruntime first (it does: nothing else keeps it).
        ``reuse=False``: a new tensor (for :meth:`prepare_pair`).
        """
        t0 = time.perf_counter()
        for im in images:
            _check_image(im)
        # Ultralytics uses the minimum rectangle only for free-shape exports and same-size images.
        auto = self.dynamic_shape and len({im.shape[:2] for im in images}) == 1
        params = [
            dd.letterbox_params(im.shape[:2], self.input_size, auto=auto, stride=self.stride)
            for im in images
        ]
        tensor = dd.letterbox_tensor(
            images,
            params,
            dtype=self._input_dtype,
            buffers=self._tensor_buffers(slot) if reuse else None,
        )
        return tensor, params, (time.perf_counter() - t0) * 1e3

    def _tensor_buffers(self, slot: int) -> dd.TensorBuffers:
        slots = getattr(self._buffers, "slots", None)
        if slots is None:
            slots = self._buffers.slots = {}
        if slot not in slots:
            slots[slot] = dd.TensorBuffers()
        return slots[slot]

    def _infer(self, session: Any, tensor: np.ndarray) -> np.ndarray:
        n = tensor.shape[0]
        if isinstance(self.batch, int) and n < self.batch:
            # A fixed-batch export rejects short batches: pad with zeros and drop those rows.
            pad = np.zeros((self.batch - n, *tensor.shape[1:]), dtype=tensor.dtype)
            tensor = np.concatenate([tensor, pad])
        (out,) = session.run(None, {self._input_name: tensor})
        return np.asarray(out[:n], dtype=np.float32)

    def _postprocess(
        self, raw: np.ndarray, params: list[dd.Letterbox], shapes: list[tuple[int, ...]]
    ) -> list[list[Detection]]:
        if self.end2end:
            decoded = dd.decode_end2end(raw, self.conf, self.max_det, self.classes)
        else:
            if self._nc is None:  # symbolic class rows and no names: learn nc from the output
                self._nc = raw.shape[1] - 4
                self._names = {i: f"class{i}" for i in range(self._nc)}
            if raw.ndim != 3 or raw.shape[1] != 4 + self._nc:
                raise ModelError(
                    f"{self.path}: output {raw.shape} does not have 4 + {self._nc} rows "
                    f"({self._nc} class names)"
                )
            decoded = dd.decode_yolo_raw(raw, self.conf, self.iou, self.max_det, self.classes)
        result = []
        names = self._names
        for dets, p, shape in zip(decoded, params, shapes, strict=True):
            # tolist() gives the same Python floats as float() of each numpy scalar, at once.
            boxes = dd.scale_boxes(dets[:, :4], p, (int(shape[0]), int(shape[1]))).tolist()
            scores, class_ids = dets[:, 4].tolist(), [int(c) for c in dets[:, 5].tolist()]
            result.append(
                [
                    Detection(
                        class_id=c,
                        class_name=names.get(c, f"class{c}"),
                        score=s,
                        box=(b[0], b[1], b[2], b[3]),
                    )
                    for b, s, c in zip(boxes, scores, class_ids, strict=True)
                ]
            )
        return result


@dataclass(frozen=True)
class PreparedPair:
    """A stereo pair preprocessed by :meth:`Detector.prepare_pair`: ``tensors`` (one (2, 3,
    h, w) batch, or one (1, 3, h, w) per image), each image's letterbox (``params``) and (h, w)
    ``shapes``, and the milliseconds it took."""

    tensors: tuple[np.ndarray, ...]
    params: tuple[dd.Letterbox, dd.Letterbox]
    shapes: tuple[tuple[int, int], tuple[int, int]]
    preprocess_ms: float


def _shapes(images: Sequence[np.ndarray]) -> tuple[tuple[int, int], tuple[int, int]]:
    (h0, w0), (h1, w1) = (im.shape[:2] for im in images)
    return (int(h0), int(w0)), (int(h1), int(w1))


def _as_hw(size: Any) -> tuple[int, int]:
    """Ultralytics' imgsz: an int (square) or [h, w]."""
    if isinstance(size, (int, np.integer)):
        return int(size), int(size)
    try:
        vals = [int(v) for v in size]
    except (TypeError, ValueError):
        raise ConfigError(f"imgsz must be an int or (h, w), found {size!r}") from None
    if len(vals) == 1:
        return vals[0], vals[0]
    if len(vals) != 2 or min(vals) < 1:
        raise ConfigError(f"imgsz must be an int or (h, w), found {size!r}")
    return vals[0], vals[1]


def _check_image(image: np.ndarray) -> None:
    """Accept (H, W, 3) uint8 RGB, (H, W, 4) RGBA or (H, W) mono8; raise ValueError otherwise."""
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        found = image.dtype if isinstance(image, np.ndarray) else type(image).__name__
        raise ValueError(f"detector input must be a uint8 image, found {found}")
    if image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (3, 4)):
        return
    raise ValueError(f"detector input must be (H, W, 3), (H, W, 4) or (H, W), found {image.shape}")
