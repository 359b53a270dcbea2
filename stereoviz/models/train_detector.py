"""Train a YOLO detector with Ultralytics and export it to ONNX for :class:`Detector`.

An optional extra: Ultralytics (AGPL-3.0, with torch and torchvision) is imported only inside
:func:`train_detector`, never at run time; the exported ONNX runs on onnxruntime alone.

Nothing is downloaded: the network is built from its yaml (``yolov8n.yaml``) with
``pretrained=False`` (a ``.pt`` model keeps its weights: ``pretrained=True``);
``amp=False`` skips the AMP check (it fetches ``yolo11n.pt``);
``plots=False`` and a private ``YOLO_CONFIG_DIR`` holding a font stop the font download that
Ultralytics' dataset check and plots start (``Arial.ttf``); ``YOLO_OFFLINE`` and
``YOLO_AUTOINSTALL=False`` stop its online checks and pip installs; settings ``sync=False``
stops its telemetry.

On the CPU Ultralytics trains on ``cpu_count() - 1`` threads (its ``select_device`` sets
``torch.set_num_threads``), which is one of two cores; :func:`train_detector` gives torch every
core it may use unless ``threads`` says otherwise (on the 2-core reference machine an epoch at
imgsz 512 went from 4.2 to 2.2 s per batch of 16).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stereoviz.errors import ConfigError, ModelError

INSTALL_HINT = (
    "training needs the optional Ultralytics package (AGPL-3.0) with torch and torchvision: "
    "pip install torch torchvision ultralytics (in a separate environment is fine)"
)


@dataclass(frozen=True)
class TrainResult:
    """Where training left its files. ``onnx``: the exported model at the requested output;
    ``names_file``: ``<output stem>.names.yaml``; ``weights``: Ultralytics' ``best.pt``;
    ``run_dir``: the Ultralytics run folder (results.csv, args.yaml)."""

    onnx: Path
    names_file: Path
    weights: Path
    run_dir: Path
    names: dict[int, str]
    metrics: dict[str, float]


def check_dataset(data_yaml: str | Path) -> dict[str, Any]:
    """Validate a YOLO dataset description before Ultralytics sees it (it would try to
    download a missing dataset). Returns the parsed yaml."""
    import yaml

    path = Path(data_yaml)
    if not path.is_file():
        raise ConfigError(f"dataset {path} not found (expected a YOLO data.yaml)")
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ConfigError(f"dataset {path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"dataset {path}: expected a mapping, found {type(doc).__name__}")
    for key in ("train", "val", "names"):
        if key not in doc:
            raise ConfigError(
                f"dataset {path}: missing '{key}' (a YOLO data.yaml has train, val, names)"
            )
    if "download" in doc:
        raise ConfigError(
            f"dataset {path}: has a 'download' entry; stereoviz trains offline, "
            "remove it and point train/val at local folders"
        )
    root = Path(doc.get("path") or path.parent)
    if not root.is_absolute():
        root = (path.parent / root).resolve()
    for key in ("train", "val"):
        entries = doc[key] if isinstance(doc[key], list) else [doc[key]]
        for entry in entries:
            p = Path(entry) if Path(entry).is_absolute() else root / entry
            if not p.exists():
                raise ConfigError(f"dataset {path}: {key} path {p} does not exist")
    return doc


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS reports one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def training_threads(threads: int | None) -> int:
    """Torch threads for CPU training: ``threads``, or every available core when None."""
    if threads is None:
        return available_cores()
    if threads < 1:
        raise ConfigError(f"threads: expected >= 1, found {threads}")
    return int(threads)


def _set_cpu_threads(threads: int) -> None:
    """Make Ultralytics' ``select_device`` set ``threads`` torch threads on the CPU instead of
    its ``cpu_count() - 1``."""
    import ultralytics.utils.torch_utils as torch_utils

    torch_utils.NUM_THREADS = threads


def _offline_environment(config_dir: Path) -> None:
    """Point Ultralytics at a private config folder with a font, and switch its network off."""
    config_dir.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("YOLO_CONFIG_DIR", str(config_dir))
    os.environ.setdefault("YOLO_OFFLINE", "1")
    os.environ.setdefault("YOLO_AUTOINSTALL", "False")
    font_dir = Path(os.environ["YOLO_CONFIG_DIR"])
    font_dir.mkdir(parents=True, exist_ok=True)
    for name in ("Arial.ttf", "Arial.Unicode.ttf"):
        target = font_dir / name
        if not target.exists():
            # Any TTF satisfies check_font(); matplotlib (an Ultralytics dependency) ships one.
            import matplotlib

            src = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"
            shutil.copyfile(src, target)


def train_detector(
    data_yaml: str | Path,
    output: str | Path,
    *,
    model: str = "yolov8n.yaml",
    imgsz: int = 640,
    export_imgsz: tuple[int, int] | None = None,
    epochs: int = 100,
    batch: int = 16,
    seed: int = 0,
    device: str = "cpu",
    workers: int = 2,
    project: str | Path = "runs/stereoviz-detector",
    name: str = "train",
    opset: int | None = 17,
    dynamic: bool = True,
    patience: int = 100,
    threads: int | None = None,
    extra: dict[str, Any] | None = None,
) -> TrainResult:
    """Train ``model`` on ``data_yaml`` and export the best weights to ONNX at ``output``.

    ``model``: an Ultralytics model yaml (built from scratch, nothing downloaded) or a ``.pt``
    checkpoint whose weights training starts from. ``imgsz``: square training size;
    ``export_imgsz``: (h, w) of the export (default (imgsz, imgsz)). ``dynamic=True`` exports a
    free batch (so a stereo pair runs as one batch) and free height/width (:class:`Detector`
    then letterboxes to the minimum rectangle, as Ultralytics' predictor does). ``extra``:
    further Ultralytics train arguments. ``threads``: torch threads when ``device`` is the CPU
    (default: every available core). The class names go into the ONNX metadata and, for
    reading without onnxruntime, into ``<output stem>.names.yaml``.
    """
    check_dataset(data_yaml)
    n_threads = training_threads(threads)
    data_yaml = Path(data_yaml).resolve()
    output = Path(output)
    if output.suffix != ".onnx":
        raise ConfigError(f"output {output}: expected a .onnx path")
    if importlib.util.find_spec("ultralytics") is None:
        raise ModelError(INSTALL_HINT)
    project = Path(project).resolve()
    _offline_environment(project / ".ultralytics")

    try:
        from ultralytics import YOLO
        from ultralytics.utils import SETTINGS
    except ImportError as exc:  # torch/torchvision missing or broken
        raise ModelError(f"{INSTALL_HINT} (import failed: {exc})") from None
    SETTINGS.update({"sync": False})
    if str(device).strip().lower() == "cpu":
        _set_cpu_threads(n_threads)

    net = YOLO(model, task="detect")
    args: dict[str, Any] = dict(
        data=str(data_yaml),
        imgsz=imgsz,
        epochs=epochs,
        batch=batch,
        seed=seed,
        deterministic=True,
        device=device,
        workers=workers,
        project=str(project),
        name=name,
        exist_ok=True,
        # False: the yaml's fresh weights (nothing fetched). A checkpoint's weights only count
        # with True (Ultralytics 8.4 drops them when pretrained is False).
        pretrained=str(model).endswith(".pt"),
        amp=False,
        plots=False,
        patience=patience,
        verbose=False,
    )
    args.update(extra or {})
    net.train(**args)
    trainer = net.trainer
    run_dir = Path(trainer.save_dir)
    weights = Path(trainer.best) if Path(trainer.best).is_file() else Path(trainer.last)
    metrics = {k: float(v) for k, v in (getattr(trainer, "metrics", None) or {}).items()}

    best = YOLO(str(weights), task="detect")
    h, w = export_imgsz or (imgsz, imgsz)
    exported = best.export(
        format="onnx",
        imgsz=(h, w),
        dynamic=dynamic,
        opset=opset,
        # onnxslim is optional; without it Ultralytics would try to pip-install it.
        simplify=importlib.util.find_spec("onnxslim") is not None,
        device=device,
        batch=1,
    )
    output.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(exported, output)

    names = {int(k): str(v) for k, v in best.names.items()}
    names_file = output.with_suffix(".names.yaml")
    import yaml

    names_file.write_text(
        "# class names of "
        + output.name
        + f" (trained on {data_yaml.name})\n"
        + yaml.safe_dump({"names": names}, sort_keys=True),
        encoding="utf-8",
    )
    return TrainResult(output, names_file, weights, run_dir, names, metrics)
