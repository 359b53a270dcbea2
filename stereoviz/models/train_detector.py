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
    arch: str = "yolov8n.yaml",
    extra: dict[str, Any] | None = None,
) -> TrainResult:
    """Train ``model`` on ``data_yaml`` and export the best weights to ONNX at ``output``.

    ``model``: an Ultralytics model yaml (built from scratch, nothing downloaded), a ``.pt``
    checkpoint whose weights training starts from, or a detect ONNX export of ``arch`` (such
    as the shipped INT8 ``detector.onnx``), rebuilt first into ``<project>/<name>.from-onnx.pt``
    by :func:`checkpoint_from_onnx`. ``imgsz``: square training size;
    ``export_imgsz``: (h, w) of the export (default (imgsz, imgsz)). ``dynamic=True`` exports a
    free batch (so a stereo pair runs as one batch) and free height/width (:class:`Detector`
    then letterboxes to the minimum rectangle, as Ultralytics' predictor does). ``extra``:
    further Ultralytics train arguments. ``arch``: the model yaml an ONNX ``model`` was
    exported from. ``threads``: torch threads when ``device`` is the CPU
    (default: every available core). The class names go into the ONNX metadata and, for
    reading without onnxruntime, into ``<output stem>.names.yaml``.
    """
    check_dataset(data_yaml)
    n_threads = training_threads(threads)
    data_yaml = Path(data_yaml).resolve()
    output = Path(output)
    if output.suffix != ".onnx":
        raise ConfigError(f"output {output}: expected a .onnx path")
    if str(model).lower().endswith(".onnx") and not Path(model).is_file():
        raise ConfigError(f"model {model}: not found")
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

    if str(model).lower().endswith(".onnx"):
        model = str(
            checkpoint_from_onnx(
                model, project / f"{name}.from-onnx.pt", data_yaml, arch=arch, imgsz=imgsz
            )
        )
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


def checkpoint_from_onnx(
    onnx_path: str | Path,
    output: str | Path,
    data_yaml: str | Path,
    *,
    arch: str = "yolov8n.yaml",
    imgsz: int = 640,
    images: int = 64,
    batch: int = 8,
) -> Path:
    """Rebuild a trainable Ultralytics checkpoint (``.pt``) from a detect ONNX export.

    For a model that exists only as ONNX, such as the shipped ``detector.onnx`` (an INT8 copy):
    the convolution weights are read back (dequantised) with
    :func:`stereoviz.models.onnx_weights.read_export` into ``arch`` built with the export's
    classes. The export has each batch norm folded into its convolution; each is given back a
    batch norm whose running statistics are those of that convolution's output over ``images``
    training images of ``data_yaml`` (letterboxed to ``imgsz``), so the rebuilt network computes
    what the export computes in inference and sees batches with the statistics it expects in
    training (:func:`~stereoviz.models.onnx_weights.batchnorm_for`). Raises
    :class:`~stereoviz.errors.ModelError` when the export's convolutions do not match ``arch``,
    or when the rebuilt network's outputs differ from the fused weights'.
    """
    import copy

    check_dataset(data_yaml)
    if importlib.util.find_spec("ultralytics") is None:
        raise ModelError(INSTALL_HINT)
    from stereoviz.models.onnx_weights import batchnorm_for, read_export
    from stereoviz.models.quantize import calibration_images
    from stereoviz.pipeline import detect_decode as dd

    onnx_path = Path(onnx_path)
    export = read_export(onnx_path)
    if not export.names:
        raise ModelError(f"{onnx_path}: no class names in its metadata (not an Ultralytics export)")
    _offline_environment(Path(output).resolve().parent / ".ultralytics")
    try:
        import torch
        from ultralytics.nn.modules import Conv
        from ultralytics.nn.tasks import DetectionModel
    except ImportError as exc:
        raise ModelError(f"{INSTALL_HINT} (import failed: {exc})") from None

    model = DetectionModel(arch, nc=len(export.names), verbose=False)
    fused = copy.deepcopy(model).fuse(verbose=False)
    expected = {k: tuple(v.shape) for k, v in fused.state_dict().items()}
    found = {k: tuple(v.shape) for k, v in export.weights.items()}
    if expected != found:
        missing = sorted(set(expected) - set(found))[:3]
        extra = sorted(set(found) - set(expected))[:3]
        shapes = [k for k in set(expected) & set(found) if expected[k] != found[k]][:3]
        raise ModelError(
            f"{onnx_path}: its convolutions do not match {arch} with {len(export.names)} classes "
            f"({len(found)} tensors against {len(expected)}; missing {missing}, unexpected "
            f"{extra}, other shapes {shapes})"
        )
    fused.load_state_dict({k: torch.from_numpy(v) for k, v in export.weights.items()})
    fused.eval()

    # Per-channel mean and variance of each fused convolution's output before its bias.
    convs = {
        name: m.conv
        for name, m in fused.named_modules()
        if isinstance(m, Conv) and not hasattr(m, "bn")
    }
    sums: dict[str, list[Any]] = {}

    def hook(name: str):  # noqa: ANN202 - a torch forward hook
        def record(_module: Any, _inputs: Any, out: Any) -> None:
            z = (out - _module.bias.view(1, -1, 1, 1)).double()
            acc = sums.setdefault(name, [0, 0.0, 0.0])
            acc[0] += z.shape[0] * z.shape[2] * z.shape[3]
            acc[1] = acc[1] + z.sum(dim=(0, 2, 3))
            acc[2] = acc[2] + (z * z).sum(dim=(0, 2, 3))

        return record

    handles = [conv.register_forward_hook(hook(name)) for name, conv in convs.items()]
    pictures = [dd.letterbox(im, imgsz)[0] for im in calibration_images([data_yaml], images)]
    tensors = [
        torch.from_numpy(dd.to_input_tensor(pictures[i : i + batch]))
        for i in range(0, len(pictures), batch)
    ]
    with torch.no_grad():
        reference = [fused(t)[0] for t in tensors]
    for h in handles:
        h.remove()

    state = {k: torch.from_numpy(v) for k, v in export.weights.items()}
    modules = dict(model.named_modules())
    for name in convs:
        n, s1, s2 = sums[name]
        mean = s1 / n
        var = (s2 / n - mean * mean).clamp(min=0.0)
        bn = modules[name].bn
        params = batchnorm_for(
            export.weights[f"{name}.conv.bias"], mean.numpy(), var.numpy(), bn.eps
        )
        del state[f"{name}.conv.bias"]
        for key, value in params.items():
            state[f"{name}.bn.{key}"] = torch.from_numpy(value)
        state[f"{name}.bn.num_batches_tracked"] = torch.tensor(0)
    model.load_state_dict(state)
    model.eval()
    with torch.no_grad():
        err = max(
            float((model(t)[0] - r).abs().max()) for t, r in zip(tensors, reference, strict=True)
        )
        scale = max(float(r.abs().max()) for r in reference)
    if not err <= 1e-3 * max(scale, 1.0):
        raise ModelError(
            f"{onnx_path}: the rebuilt network's outputs differ from the export's weights by "
            f"{err:.3g} (of {scale:.3g})"
        )
    model.names = dict(export.names)
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    torch.save(
        {
            "epoch": -1,
            "best_fitness": None,
            "model": model,
            "ema": None,
            "updates": None,
            "optimizer": None,
            "train_args": {"imgsz": imgsz},
            "from_onnx": str(onnx_path),
        },
        output,
    )
    return output
