"""Detector speed on one 640x480 stereo pair: ms/pair in batched, sequential and parallel modes.

    .venv/bin/python benchmarks/bench_detector.py [--model MODEL.onnx] [--repeat 30] [--json OUT]

Prints, per mode, the median and best wall time over ``--repeat`` pairs after ``--warmup`` pairs,
the median CPU time of the process (all threads; less sensitive to other load on the machine),
and the share of preprocessing (letterbox + tensor) and postprocessing (decode + NMS + scaling)
in the median wall time. Modes take turns pair by pair so load from elsewhere hits all alike.

Then the work outside the network alone, ``--prepost`` times (0: skip) per input encoding
(RGB, mono8, RGBA): preprocessing of the pair as one batch and postprocessing of the network's
stored output for it, without inference, so the figures are not diluted by its noise.

Without ``--model`` it uses the shipped model if there is one, otherwise a synthetic network
built here with onnx.helper: a YOLOv8n-sized conv stack (stride-2 stages of 16-32-64-128-256
channels, 2.0 GFLOPs per 256x320 image against YOLOv8n's 1.75) ending in a head of YOLOv8n's
output shape,
(B, 4 + 80, A) at 256x320 with A = 1680, and a dynamic batch. Its class-score bias is
calibrated on the test pair so that about 40 anchor scores per image pass conf 0.25 and reach
NMS, as on a busy scene. The line "model:" says which one ran.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stereoviz.models.detector import Detector, default_model_path  # noqa: E402


def synthetic_yolo(
    path: Path,
    *,
    nc: int = 80,
    hw: tuple[int, int] = (256, 320),
    gain: float = 1.0,
    bias: float = 0.0,
) -> Path:
    """A YOLOv8n-like ONNX: conv backbone + 3-scale head, output (B, 4 + nc, A), dynamic batch.

    Class scores are ``sigmoid(gain * logit + bias)``: random weights leave logits of ~1e-4,
    so ``gain`` and ``bias`` (see :func:`calibrated_synthetic`) give them a trained model's spread.
    """
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(0)
    nodes: list = []
    inits: list = []

    def conv(x: str, cin: int, cout: int, k: int, s: int, name: str, act: bool = True) -> str:
        w = (rng.standard_normal((cout, cin, k, k)) * (1.0 / np.sqrt(cin * k * k))).astype(
            np.float32
        )
        b = np.zeros(cout, np.float32)
        inits.extend(
            [numpy_helper.from_array(w, f"{name}.w"), numpy_helper.from_array(b, f"{name}.b")]
        )
        nodes.append(
            helper.make_node(
                "Conv",
                [x, f"{name}.w", f"{name}.b"],
                [f"{name}.c"],
                kernel_shape=[k, k],
                strides=[s, s],
                pads=[k // 2] * 4,
            )
        )
        if not act:
            return f"{name}.c"
        # SiLU, as YOLOv8: x * sigmoid(x).
        nodes.append(helper.make_node("Sigmoid", [f"{name}.c"], [f"{name}.s"]))
        nodes.append(helper.make_node("Mul", [f"{name}.c", f"{name}.s"], [f"{name}.y"]))
        return f"{name}.y"

    x, c = "images", 3
    feats = {}
    # Stage widths and convs per stage: about YOLOv8n's 8.7 GFLOPs at 640x640 in total.
    for i, (cout, reps) in enumerate([(16, 0), (32, 2), (64, 4), (128, 4), (256, 2)]):
        x = conv(x, c, cout, 3, 2, f"down{i}")
        c = cout
        for r in range(reps):
            x = conv(x, c, c, 3, 1, f"s{i}r{r}")
        feats[i] = (x, c)
    outs = []
    a_total = 0
    for level, stride in ((2, 8), (3, 16), (4, 32)):
        f, cf = feats[level]
        h = conv(f, cf, 64, 3, 1, f"box{level}a")
        h = conv(h, 64, 64, 3, 1, f"box{level}b")
        box = conv(h, 64, 4, 1, 1, f"box{level}c", act=False)
        g = conv(f, cf, 80, 3, 1, f"cls{level}a")
        g = conv(g, 80, 80, 3, 1, f"cls{level}b")
        cls = conv(g, 80, nc, 1, 1, f"cls{level}c", act=False)
        gh, gw = hw[0] // stride, hw[1] // stride
        a = gh * gw
        a_total += a
        # Boxes: anchor centres plus a bounded offset, sizes 2..6 strides: plausible xywh.
        ys, xs = np.mgrid[0:gh, 0:gw]
        centres = np.stack([(xs + 0.5) * stride, (ys + 0.5) * stride]).reshape(1, 2, a)
        inits.append(numpy_helper.from_array(centres.astype(np.float32), f"ctr{level}"))
        inits.append(numpy_helper.from_array(np.array([0, 4, -1], np.int64), f"shp4_{level}"))
        inits.append(numpy_helper.from_array(np.array([0, nc, -1], np.int64), f"shpc_{level}"))
        inits.append(numpy_helper.from_array(np.float32(stride * 4), f"scale{level}"))
        inits.append(numpy_helper.from_array(np.float32(bias), f"bias{level}"))
        inits.append(numpy_helper.from_array(np.float32(gain), f"gain{level}"))
        nodes += [
            helper.make_node("Reshape", [box, f"shp4_{level}"], [f"b{level}r"]),
            helper.make_node("Sigmoid", [f"b{level}r"], [f"b{level}s"]),
            helper.make_node("Mul", [f"b{level}s", f"scale{level}"], [f"b{level}m"]),
            helper.make_node(
                "Split", [f"b{level}m"], [f"b{level}xy", f"b{level}wh"], axis=1, num_outputs=2
            ),
            helper.make_node("Add", [f"b{level}xy", f"ctr{level}"], [f"b{level}cxy"]),
            helper.make_node("Concat", [f"b{level}cxy", f"b{level}wh"], [f"b{level}o"], axis=1),
            helper.make_node("Reshape", [cls, f"shpc_{level}"], [f"c{level}r"]),
            helper.make_node("Mul", [f"c{level}r", f"gain{level}"], [f"c{level}g"]),
            helper.make_node("Add", [f"c{level}g", f"bias{level}"], [f"c{level}b"]),
            helper.make_node("Sigmoid", [f"c{level}b"], [f"c{level}o"]),
            helper.make_node("Concat", [f"b{level}o", f"c{level}o"], [f"out{level}"], axis=1),
        ]
        outs.append(f"out{level}")
    nodes.append(helper.make_node("Concat", outs, ["output0"], axis=2))
    graph = helper.make_graph(
        nodes,
        "synthetic_yolov8n",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, ["batch", 3, *hw])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, ["batch", 4 + nc, a_total])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 9
    names = {i: f"class{i}" for i in range(nc)}
    meta = {
        "task": "detect",
        "stride": "32",
        "batch": "1",
        "imgsz": str(list(hw)),
        "names": str(names),
        "author": "stereoviz benchmark (synthetic)",
    }
    for k, v in meta.items():
        p = model.metadata_props.add()
        p.key, p.value = k, v
    onnx.save(model, str(path))
    return path


def make_pair(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A textured 640x480 pair: random blocks, the right image shifted 20 px (a disparity)."""
    blocks = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    left = np.kron(blocks, np.ones((16, 16, 1), np.uint8))
    right = np.roll(left, -20, axis=1)
    return left, right


def calibrated_synthetic(folder: Path, pair, candidates: int = 40) -> Path:
    """The synthetic model with its class bias set so about ``candidates`` anchor scores per
    image pass conf 0.25, as a trained model's do on a busy scene."""
    probe = synthetic_yolo(folder / "probe.onnx")
    det = Detector(probe, conf=0.0)
    tensor, _, _ = det._preprocess([pair[0]])
    raw = det._infer(det._sessions[0], tensor)[0, 4:].astype(np.float64)  # (nc, A), bias 0
    logits = np.log(raw / (1 - raw)).ravel()
    gain = 1.0 / logits.std()  # unit spread, like a trained head's background logits
    # Shift so that the `candidates`-th best logit lands just above logit(0.25) = -ln 3.
    kth = np.sort(logits)[-candidates]
    bias = -np.log(3.0) - gain * kth + 1e-3
    return synthetic_yolo(folder / "synthetic.onnx", gain=float(gain), bias=float(bias))


def bench(dets: dict[str, Detector], pair, warmup: int, repeat: int) -> dict[str, dict]:
    """Median ms per pair of each mode; modes take turns pair by pair so that load from other
    processes on the machine falls on all of them alike."""
    for det in dets.values():
        for _ in range(warmup):
            det.detect_pair(*pair)
    samples: dict[str, dict[str, list[float]]] = {
        m: {"total": [], "cpu": [], "pre": [], "inf": [], "post": []} for m in dets
    }
    n_dets = {m: 0 for m in dets}
    for _ in range(repeat):
        for mode, det in dets.items():
            c0, t0 = time.process_time(), time.perf_counter()
            left, right = det.detect_pair(*pair)
            s = samples[mode]
            s["total"].append((time.perf_counter() - t0) * 1e3)
            # CPU time of all threads: what the pair costs, whatever else the machine runs.
            s["cpu"].append((time.process_time() - c0) * 1e3)
            t = det.timings
            s["pre"].append(t["preprocess_ms"])
            s["inf"].append(t["inference_ms"])
            s["post"].append(t["postprocess_ms"])
            n_dets[mode] = len(left) + len(right)
    return {
        m: {
            **{k: statistics.median(v) for k, v in s.items()},
            "best": min(s["total"]),
            "dets": n_dets[m],
        }
        for m, s in samples.items()
    }


def bench_prepost(det: Detector, pair, repeat: int) -> dict[str, dict[str, float]]:
    """Median ms per pair of ``det._preprocess`` (both images, one batch) and of
    ``det._postprocess`` on the network's output for them, per input encoding; the encodings
    take turns so that load from elsewhere falls on all alike."""
    left, right = pair
    inputs = {
        "rgb8": [left, right],
        # The green channel as a mono camera would give it; RGBA with an opaque alpha.
        "mono8": [np.ascontiguousarray(im[..., 1]) for im in pair],
        "rgba8": [np.dstack([im, np.full(im.shape[:2], 255, np.uint8)]) for im in pair],
    }
    tensor, params, _ = det._preprocess(inputs["rgb8"])
    # One image a run: any batch the export has takes it (a short batch is padded).
    raw = np.concatenate([det._infer(det._sessions[0], tensor[i : i + 1]) for i in range(2)])
    shapes = [im.shape[:2] for im in inputs["rgb8"]]
    samples: dict[str, dict[str, list[float]]] = {k: {"pre": [], "post": []} for k in inputs}
    for _ in range(repeat):
        for name, images in inputs.items():
            t0 = time.perf_counter()
            _, params, _ = det._preprocess(images)
            t1 = time.perf_counter()
            det._postprocess(raw, params, shapes)
            t2 = time.perf_counter()
            samples[name]["pre"].append((t1 - t0) * 1e3)
            samples[name]["post"].append((t2 - t1) * 1e3)
    return {name: {k: statistics.median(v) for k, v in s.items()} for name, s in samples.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, help="ONNX model (default: shipped, else synthetic)")
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--modes", default="batched,sequential,parallel")
    ap.add_argument("--prepost", type=int, default=200, help="repeats of pre/post alone (0: skip)")
    ap.add_argument("--json", type=Path, help="also write the figures as JSON here")
    ap.add_argument(
        "--sizes",
        default="",
        metavar="HxW,...",
        help="also time these input sizes (dynamic-shape export, auto mode), e.g. 288x384,384x512",
    )
    args = ap.parse_args()

    tmp = tempfile.TemporaryDirectory()
    pair = make_pair(np.random.default_rng(0))
    if args.model is not None:
        model, label = args.model, str(args.model)
    elif default_model_path().is_file():
        model, label = default_model_path(), f"shipped {default_model_path()}"
    else:
        model = calibrated_synthetic(Path(tmp.name), pair)
        label = "synthetic YOLOv8n-sized, (B, 84, 1680) at 256x320 (no shipped model yet)"

    probe = Detector(model)
    print(f"model: {label}")
    print(
        f"  input {probe.input_size[0]}x{probe.input_size[1]} (h x w), batch {probe.batch}, "
        f"{'end2end' if probe.end2end else 'raw head'}, {len(probe.names)} classes, "
        f"threads {probe.threads}, auto mode = {probe.mode}"
    )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"pair: 640x480 RGB, left + right; load average {load:.2f} on {os.cpu_count()} cores")
    dets = {}
    skipped = {}
    for mode in args.modes.split(","):
        try:
            dets[mode] = Detector(model, mode=mode, threads=args.threads)  # type: ignore[arg-type]
        except Exception as exc:  # e.g. batched on a batch-1 export
            print(f"{mode:<11} skipped: {exc}")
            skipped[mode] = str(exc)
    results = bench(dets, pair, args.warmup, args.repeat)
    print(
        f"{'mode':<11} {'ms/pair':>8} {'best':>7} {'cpu ms':>7} {'pre':>7} {'infer':>7} "
        f"{'post':>7} {'pre %':>6} {'post %':>6} {'dets':>5}"
    )
    for mode, r in results.items():
        dets[mode].close()
        print(
            f"{mode:<11} {r['total']:8.2f} {r['best']:7.2f} {r['cpu']:7.2f} "
            f"{r['pre']:7.2f} {r['inf']:7.2f} {r['post']:7.2f} "
            f"{100 * r['pre'] / r['total']:5.1f}% {100 * r['post'] / r['total']:5.1f}% "
            f"{r['dets']:5d}"
        )
    print(
        f"(median and best of {args.repeat} pairs after {args.warmup} warm-up pairs, modes taking "
        "turns; pre = letterbox + "
        "tensor, post = decode + NMS + scaling)"
    )
    sizes = {}
    if args.sizes:
        by_size = {}
        for text in args.sizes.split(","):
            try:
                h, w = (int(v) for v in text.lower().split("x"))
            except ValueError:
                ap.error(f"--sizes: expected HxW, found {text!r}")
            by_size[f"{h}x{w}"] = Detector(model, imgsz=(h, w), threads=args.threads)
        sizes = bench(by_size, pair, args.warmup, args.repeat)
        print(f"input sizes, auto mode ({probe.mode}), sizes taking turns:")
        print(f"{'input':<11} {'ms/pair':>8} {'best':>7} {'infer':>7}")
        for name, r in sizes.items():
            by_size[name].close()
            print(f"{name:<11} {r['total']:8.2f} {r['best']:7.2f} {r['inf']:7.2f}")
    prepost = bench_prepost(probe, pair, args.prepost) if args.prepost > 0 else {}
    if prepost:
        print(
            f"outside the network, ms per pair (median of {args.prepost}; no inference in "
            "between, so caches stay warm: the table above has them as the pipeline does)"
        )
        print(f"{'input':<11} {'pre':>7} {'post':>7}")
        for name, r in prepost.items():
            print(f"{name:<11} {r['pre']:7.3f} {r['post']:7.3f}")
    if args.json:
        result = {
            "model": label,
            "shipped": args.model is None and default_model_path().is_file(),
            "input_hw": list(probe.input_size),
            "batch": probe.batch,
            "end2end": probe.end2end,
            "classes": len(probe.names),
            "threads": probe.threads,
            "auto_mode": probe.mode,
            "repeat": args.repeat,
            "warmup": args.warmup,
            "load_average": load,
            "modes": results,
            "skipped": skipped,
            "prepost": prepost,
            "prepost_repeat": args.prepost,
            "sizes": sizes,
        }
        args.json.write_text(json.dumps(result, indent=1))
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
