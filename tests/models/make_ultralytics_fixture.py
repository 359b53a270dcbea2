"""Record what Ultralytics' own predictor finds, so tests can hold our Detector to it.

Not a test: run it by hand in an environment with Ultralytics (AGPL-3.0; torch, torchvision,
onnx, onnxruntime), never in the project's venv::

    PYTHONPATH=. /work/venv-train/bin/python tests/models/make_ultralytics_fixture.py

It (1) draws a small dataset of coloured rectangles, (2) trains a very narrow YOLOv8 on it
through ``stereoviz train-detector`` for a few epochs (the smoke test of that command), exporting
a dynamic-shape ONNX, (3) exports a static-shape (h, w) = (256, 320) ONNX of the same weights,
(4) runs ``YOLO(onnx).predict`` on test images it draws, at a few conf/iou settings, and writes
``fixtures/ultralytics_predict.json`` with the drawing recipes and the detections. The test
redraws the images from the recipes (no image files are committed).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
FIXTURES = HERE / "fixtures"
NAMES = {0: "red", 1: "green", 2: "blue"}
COLOURS = {0: (220, 40, 40), 1: (40, 200, 60), 2: (50, 60, 230)}  # RGB
# A YOLOv8 narrowed to 1/16 width with an 8-bin DFL head: small enough to commit as ONNX.
TINY_YAML = """\
nc: 3
reg_max: 8
scales:
  t: [0.33, 0.0625, 1024]
backbone:
  - [-1, 1, Conv, [64, 3, 2]]
  - [-1, 1, Conv, [128, 3, 2]]
  - [-1, 3, C2f, [128, True]]
  - [-1, 1, Conv, [256, 3, 2]]
  - [-1, 6, C2f, [256, True]]
  - [-1, 1, Conv, [512, 3, 2]]
  - [-1, 6, C2f, [512, True]]
  - [-1, 1, Conv, [1024, 3, 2]]
  - [-1, 3, C2f, [1024, True]]
  - [-1, 1, SPPF, [1024, 5]]
head:
  - [-1, 1, nn.Upsample, [None, 2, "nearest"]]
  - [[-1, 6], 1, Concat, [1]]
  - [-1, 3, C2f, [512]]
  - [-1, 1, nn.Upsample, [None, 2, "nearest"]]
  - [[-1, 4], 1, Concat, [1]]
  - [-1, 3, C2f, [256]]
  - [-1, 1, Conv, [256, 3, 2]]
  - [[-1, 12], 1, Concat, [1]]
  - [-1, 3, C2f, [512]]
  - [-1, 1, Conv, [512, 3, 2]]
  - [[-1, 9], 1, Concat, [1]]
  - [-1, 3, C2f, [1024]]
  - [[15, 18, 21], 1, Detect, [nc]]
"""


def draw(recipe: dict) -> np.ndarray:
    """Render a recipe {size: [h, w], rects: [[x1, y1, x2, y2, class], ...]} as RGB uint8.

    The background is a fixed diagonal gradient so images are not flat; shared with the test.
    """
    h, w = recipe["size"]
    yy, xx = np.mgrid[0:h, 0:w]
    base = (90 + (xx * 7 + yy * 5) % 60).astype(np.uint8)
    img = np.stack([base, base, base], axis=2)
    for x1, y1, x2, y2, c in recipe["rects"]:
        cv2.rectangle(img, (x1, y1), (x2, y2), COLOURS[c], thickness=-1)
    return img


def random_recipe(rng: np.random.Generator, h: int, w: int, n_max: int = 4) -> dict:
    rects = []
    for _ in range(int(rng.integers(1, n_max + 1))):
        bw = int(rng.integers(w // 10, w // 3))
        bh = int(rng.integers(h // 10, h // 2))
        x1 = int(rng.integers(0, w - bw))
        y1 = int(rng.integers(0, h - bh))
        rects.append([x1, y1, x1 + bw, y1 + bh, int(rng.integers(0, 3))])
    return {"size": [h, w], "rects": rects}


def write_dataset(root: Path, n_train: int = 96, n_val: int = 24, seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    for split, n in (("train", n_train), ("val", n_val)):
        (root / "images" / split).mkdir(parents=True)
        (root / "labels" / split).mkdir(parents=True)
        for i in range(n):
            h, w = (240, 320) if i % 2 else (256, 256)
            recipe = random_recipe(rng, h, w)
            img = draw(recipe)
            cv2.imwrite(str(root / "images" / split / f"{i:04d}.png"), img[:, :, ::-1])
            lines = []
            for x1, y1, x2, y2, c in recipe["rects"]:
                cx, cy = (x1 + x2 + 1) / 2 / w, (y1 + y2 + 1) / 2 / h
                lines.append(
                    f"{c} {cx:.6f} {cy:.6f} {(x2 - x1 + 1) / w:.6f} {(y2 - y1 + 1) / h:.6f}"
                )
            (root / "labels" / split / f"{i:04d}.txt").write_text("\n".join(lines) + "\n")
    data = root / "data.yaml"
    names = "\n".join(f"  {k}: {v}" for k, v in NAMES.items())
    data.write_text(f"path: {root}\ntrain: images/train\nval: images/val\nnames:\n{names}\n")
    return data


def fixture_recipes() -> list[dict]:
    rng = np.random.default_rng(123)
    # Odd sizes on purpose: letterbox rounding and scale_boxes have to match.
    sizes = [(240, 320), (480, 640), (333, 517), (517, 333), (250, 250), (101, 403)]
    return [random_recipe(rng, h, w) for h, w in sizes]


def predict(model_path: Path, recipes: list[dict], conf: float, iou: float, imgsz) -> list:
    from ultralytics import YOLO

    model = YOLO(str(model_path), task="detect")
    out = []
    for recipe in recipes:
        bgr = np.ascontiguousarray(draw(recipe)[:, :, ::-1])  # Ultralytics takes BGR arrays
        (res,) = model.predict(bgr, conf=conf, iou=iou, imgsz=imgsz, verbose=False)
        out.append(
            [
                {"class_id": int(c), "score": float(s), "box": [float(v) for v in b]}
                for b, s, c in zip(
                    res.boxes.xyxy.numpy(),
                    res.boxes.conf.numpy(),
                    res.boxes.cls.numpy(),
                    strict=True,
                )
            ]
        )
    return out


def main() -> int:
    import ultralytics

    FIXTURES.mkdir(exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="stereoviz-fixture-"))
    data = write_dataset(work / "data")
    (work / "yolov8t.yaml").write_text(TINY_YAML)
    dyn = work / "tiny_dynamic.onnx"
    cmd = [
        sys.executable,
        "-m",
        "stereoviz",
        "train-detector",
        str(data),
        "--output",
        str(dyn),
        "--model",
        str(work / "yolov8t.yaml"),
        "--imgsz",
        "256",
        "--epochs",
        "30",
        "--batch",
        "16",
        "--seed",
        "0",
        "--workers",
        "0",
        "--project",
        str(work / "runs"),
    ]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)

    from ultralytics import YOLO

    weights = next((work / "runs").rglob("best.pt"))
    static_src = YOLO(str(weights), task="detect").export(
        format="onnx", imgsz=(256, 320), dynamic=False, opset=17, simplify=False, batch=1
    )
    shutil.copyfile(dyn, FIXTURES / "ultralytics_tiny_dynamic.onnx")
    shutil.copyfile(static_src, FIXTURES / "ultralytics_tiny_static.onnx")

    recipes = fixture_recipes()
    cases = []
    for model_file, imgsz in (
        ("ultralytics_tiny_dynamic.onnx", 256),
        ("ultralytics_tiny_static.onnx", (256, 320)),
    ):
        for conf, iou in ((0.25, 0.7), (0.05, 0.5)):
            dets = predict(FIXTURES / model_file, recipes, conf, iou, imgsz)
            n = sum(len(d) for d in dets)
            print(f"{model_file} conf={conf} iou={iou}: {n} detections", flush=True)
            cases.append(
                {"model": model_file, "imgsz": imgsz, "conf": conf, "iou": iou, "detections": dets}
            )
    doc = {
        "generator": "tests/models/make_ultralytics_fixture.py",
        "ultralytics": ultralytics.__version__,
        "names": NAMES,
        "recipes": recipes,
        "cases": cases,
    }
    (FIXTURES / "ultralytics_predict.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {FIXTURES}", flush=True)
    shutil.rmtree(work)
    return 0


if __name__ == "__main__":
    sys.exit(main())
