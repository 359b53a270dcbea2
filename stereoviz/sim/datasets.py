"""Training data from generated worlds: a YOLO detector dataset and a stereo calibration table.

Both are deterministic given ``seed`` and use only :mod:`stereoviz.sim.procedural` worlds (never
the shipped or held-out ones).

* :func:`make_detector_dataset` writes an Ultralytics/YOLO folder::

      OUT/data.yaml             path, train, val, names (index → class)
      OUT/images/{train,val}/NNNNNN.jpg
      OUT/labels/{train,val}/NNNNNN.txt   one "class cx cy w h" line per box, normalised 0…1
      OUT/dataset.json          seed, counts, instances per class

  Domain randomisation: room size, materials and colours (sometimes unrealistic), lights,
  furniture, object classes/sizes/poses/appearance, camera height, pitch/roll jitter and focal
  length, sensor noise, blur, gain and JPEG quality; ``variety`` 2 (the default) widens the
  worlds' (:mod:`stereoviz.sim.procedural`), 1 renders the datasets of earlier releases.
  Boxes come from the renderer's object ids; objects more than ``max_occlusion`` hidden or
  smaller than ``min_visible_px`` are not labelled.

* :func:`make_calibration_table` writes a CSV with one row per object seen in both images of a
  stereo pair rendered with the *true* rig (so rows carry the calibration error the recordings
  have), objects placed at 0.3–12 m. Columns (all boxes pixel-edge coordinates):

  ``disparity_px`` Eq. 1 of the paper on the true boxes (mean of the 4 corner offsets),
  ``depth_m`` Z of the object's centre in the left optical frame, ``box_w_px``/``box_h_px`` of
  the left box, ``width_m`` the object's true horizontal extent across the line of sight
  (diameter for cylinders), ``height_m`` its true height, ``class_name``, ``occlusion`` (left
  image), then ``occlusion_right``, ``truncated`` (either box cut by the image border),
  ``surface_depth_m`` (median Z of its visible pixels), ``lateral_m`` (X in the left optical
  frame), the boxes ``left_x1 … right_y2``, ``scene``, ``object_id``. A ``.json`` sidecar
  records the rig (recorded and true) and the seed.
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from stereoviz.errors import ConfigError
from stereoviz.pipeline.transforms import make_transform, quaternion_from_euler
from stereoviz.sim.catalog import CLASS_NAMES, CLASSES
from stereoviz.sim.groundtruth import object_boxes
from stereoviz.sim.imaging import SensorModel, encode_jpeg, expose
from stereoviz.sim.procedural import VARIETIES, View, random_world
from stereoviz.sim.render import render_view
from stereoviz.sim.rig import R_BODY_OPTICAL, CalibrationError, PinholeCamera, RigConfig
from stereoviz.sim.scene import build_scene
from stereoviz.sim.worlds import FurnitureSpec, ObjectSpec, SurfaceSpec

Progress = Callable[[int, int, float], None]

CALIBRATION_COLUMNS = (
    "disparity_px", "depth_m", "box_w_px", "box_h_px", "width_m", "height_m", "class_name",
    "occlusion", "occlusion_right", "truncated", "surface_depth_m", "lateral_m",
    "left_x1", "left_y1", "left_x2", "left_y2", "right_x1", "right_y1", "right_x2", "right_y2",
    "scene", "object_id",
)  # fmt: skip


@dataclass(frozen=True)
class DatasetReport:
    kind: str
    path: Path
    count: int
    instances: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0

    def describe(self) -> str:
        per = ", ".join(f"{k} {v}" for k, v in sorted(self.instances.items()))
        unit = "images" if self.kind == "detector" else "rows"
        return f"wrote {self.path}: {self.count} {unit} in {self.wall_s:.0f} s ({per})"


def _camera_pose(
    view: View, height: float, forward: float, pitch: float, roll: float, lateral: float = 0.0
) -> np.ndarray:
    """(4, 4) optical → world of a camera on a robot at ``view``."""
    c, s = np.cos(view.yaw), np.sin(view.yaw)
    pos = np.array([view.x + forward * c - lateral * s, view.y + forward * s + lateral * c, height])
    body = make_transform(pos, quaternion_from_euler(roll, pitch, view.yaw))
    opt = np.eye(4)
    opt[:3, :3] = R_BODY_OPTICAL
    return body @ opt


# --------------------------------------------------------------------------------------------
# Detector dataset
# --------------------------------------------------------------------------------------------


def make_detector_dataset(
    out_dir: Path,
    count: int,
    *,
    seed: int = 0,
    val_fraction: float = 0.1,
    views_per_world: int = 4,
    min_visible_px: int = 12,
    max_occlusion: float = 0.85,
    image_size: tuple[int, int] = (640, 480),
    progress: Progress | None = None,
    resume: bool = False,
    shard: tuple[int, int] = (0, 1),
    variety: int = 2,
) -> DatasetReport:
    """Write ``count`` labelled images of ``image_size`` (w, h) to ``out_dir`` (see the module
    docstring); the focal length varies around a 70° horizontal field of view.

    Image ``i`` depends only on ``seed`` and ``i``, so ``resume`` keeps every image whose label
    file already exists (an interrupted run continues where it stopped, byte-identical to an
    uninterrupted one) and ``shard=(k, n)`` renders only the images with ``i % n == k`` (run
    ``n`` processes with ``resume`` into one folder to use ``n`` cores). ``variety``: the world
    generator's version (:data:`stereoviz.sim.procedural.VARIETIES`)."""
    k_shard, n_shard = shard
    if n_shard < 1 or not 0 <= k_shard < n_shard:
        raise ConfigError(f"detector dataset --shard: expected K/N with 0 <= K < N; found {shard}")
    if count < 1:
        raise ConfigError(f"detector dataset --count: expected >= 1; found {count}")
    if not 0.0 <= val_fraction < 1.0:
        raise ConfigError(f"detector dataset val_fraction: expected 0…1; found {val_fraction}")
    if variety not in VARIETIES:
        raise ConfigError(
            f"detector dataset --variety: expected one of {VARIETIES}; found {variety}"
        )
    out = Path(out_dir)
    if not resume and out.exists() and any(out.iterdir()):
        raise ConfigError(f"{out}: expected an empty or new folder for the dataset; found files")
    if resume:
        _check_resume(out / "dataset.json", seed, variety)
    n_val = int(round(count * val_fraction))
    for split in ("train", "val"):
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        (out / "labels" / split).mkdir(parents=True, exist_ok=True)
    index = {name: i for i, name in enumerate(CLASS_NAMES)}
    instances = dict.fromkeys(CLASS_NAMES, 0)
    t0 = time.perf_counter()
    scene = base_view = None
    world_index = -1
    todo = [i for i in range(count) if i % n_shard == k_shard]
    if resume:
        todo = [
            i
            for i in todo
            if not (out / "labels" / _split(i, count, n_val) / f"{i:06d}.txt").exists()
        ]
    for done, i in enumerate(todo):
        if i // views_per_world != world_index:
            world_index = i // views_per_world
            wrng = np.random.default_rng([seed, 10, world_index])
            world, base_view = random_world(wrng, name=f"det{world_index:05d}", variety=variety)
            scene = build_scene(world)
        assert scene is not None and base_view is not None
        rng = np.random.default_rng([seed, 11, i])
        jitter = rng.uniform(-0.25, 0.25, 2)
        view = View(
            base_view.x + float(jitter[0]),
            base_view.y + float(jitter[1]),
            base_view.yaw + float(rng.uniform(-0.35, 0.35)),
        )
        w_px, h_px = image_size
        f = float(rng.uniform(410.0, 510.0)) * w_px / 640.0
        jx, jy = (float(a) * w_px / 640.0 for a in rng.uniform(-4, 4, 2))
        cam = PinholeCamera(
            width=w_px, height=h_px, fx=f, fy=f, cx=(w_px - 1) / 2 + jx, cy=(h_px - 1) / 2 + jy
        )
        pose = _camera_pose(
            view,
            float(rng.uniform(0.4, 0.8)),
            0.1,
            float(rng.uniform(-0.05, 0.05)),
            float(rng.uniform(-0.03, 0.03)),
        )
        t_s = float(rng.uniform(0, 30))
        res = render_view(scene, cam, pose, time_s=t_s, shadows=bool(rng.random() < 0.7))
        sensor = SensorModel(
            read_noise_dn=float(rng.uniform(0.5, 3.0)),
            shot_noise=float(rng.uniform(0.0, 0.05)),
            blur_sigma_px=float(rng.uniform(0.3, 1.0)),
            gain=float(rng.uniform(0.7, 1.3)),
        )
        jpeg = encode_jpeg(expose(res.rgb, rng, sensor), int(rng.integers(60, 96)))
        boxes = object_boxes(scene, res, cam, pose, time_s=t_s, min_pixels=min_visible_px)
        split = _split(i, count, n_val)
        stem = f"{i:06d}"
        (out / "images" / split / f"{stem}.jpg").write_bytes(jpeg)
        lines = []
        for b in boxes:
            x1, y1, x2, y2 = b.box
            if b.occlusion > max_occlusion or x2 - x1 < 3 or y2 - y1 < 3:
                continue
            lines.append(
                f"{index[b.class_name]} {(x1 + x2) / 2 / cam.width:.6f} "
                f"{(y1 + y2) / 2 / cam.height:.6f} {(x2 - x1) / cam.width:.6f} "
                f"{(y2 - y1) / cam.height:.6f}"
            )
        # The label file is written last (atomically): its presence marks the image complete.
        _write_atomic(out / "labels" / split / f"{stem}.txt", "".join(x + "\n" for x in lines))
        if progress is not None:
            progress(done + 1, len(todo), time.perf_counter() - t0)
    for split in ("train", "val"):
        for label in (out / "labels" / split).glob("*.txt"):
            for line in label.read_text().splitlines():
                if line.strip():
                    instances[CLASS_NAMES[int(line.split()[0])]] += 1
    names = "".join(f"  {i}: {n}\n" for i, n in enumerate(CLASS_NAMES))
    (out / "data.yaml").write_text(
        f"# stereoviz simulate --dataset detector --count {count} --seed {seed} "
        f"--variety {variety}\n"
        f"path: {out.resolve()}\ntrain: images/train\nval: images/val\nnames:\n{names}"
    )
    (out / "dataset.json").write_text(
        json.dumps(
            {
                "generator": "stereoviz simulate --dataset detector",
                "seed": seed,
                "variety": variety,
                "count": count,
                "train": count - n_val,
                "val": n_val,
                "names": list(CLASS_NAMES),
                "instances": instances,
            },
            indent=2,
        )
        + "\n"
    )
    return DatasetReport("detector", out, count, instances, time.perf_counter() - t0)


def _check_resume(meta_path: Path, seed: int, variety: int) -> None:
    """A resumed folder must hold the same seed and variety (another shard may have written
    its dataset.json); a folder from before varieties holds variety 1."""
    if not meta_path.exists():
        return
    try:
        meta = json.loads(meta_path.read_text())
        found = (int(meta["seed"]), int(meta.get("variety", 1)))
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{meta_path}: expected a stereoviz dataset.json; {exc}") from None
    if found != (seed, variety):
        raise ConfigError(
            f"{meta_path}: --resume expected --seed {seed} --variety {variety}, the folder's "
            f"images are --seed {found[0]} --variety {found[1]}"
        )


def _split(i: int, count: int, n_val: int) -> str:
    return "val" if i >= count - n_val else "train"


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text)
    tmp.replace(path)


# --------------------------------------------------------------------------------------------
# Calibration table
# --------------------------------------------------------------------------------------------


def _calibration_scene(rng: np.random.Generator, j: int, rig: RigConfig, classes):
    """A long room, the robot at one end looking down it, 3–5 objects at 0.3–12 m."""
    view = View(-7.3, float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.05, 0.05)))
    width = float(rng.uniform(6.0, 10.0))
    world, _ = random_world(
        rng, view, n_objects=(0, 0), room_size=(15.6, width), name=f"cal{j:05d}"
    )
    cam_pos = rig.camera_body_pose("left", true=True)[:3, 3]
    cx, cy, yaw = view.x + cam_pos[0], view.y + cam_pos[1], view.yaw
    k = int(rng.integers(3, 6))
    half_fov = 0.55  # rad, inside the 70° view
    objects, furniture = [], []
    for i in range(k):
        cls = str(rng.choice(list(classes)))
        info = CLASSES[cls]
        size = [float(rng.uniform(lo, hi)) for lo, hi in info.size_range]
        z = float(
            np.exp(rng.uniform(np.log(0.3), np.log(12.0)))
            if rng.random() < 0.5
            else rng.uniform(0.3, 12.0)
        )
        b = -half_fov + (i + float(rng.uniform(0.15, 0.85))) * 2 * half_fov / k
        lat = z * np.tan(b)
        x = cx + z * np.cos(yaw) - lat * np.sin(yaw)
        y = cy + z * np.sin(yaw) + lat * np.cos(yaw)
        elev = 0.0
        height = size[-1] if cls != "sign" else size[2]
        if z < 1.4 and info.kind == "solid" and cls not in ("glass_pane", "sign"):
            # close objects stand on a plinth so they are in view (the floor is not, that close)
            elev = float(np.clip(0.55 - height / 2 + rng.uniform(-0.1, 0.1), 0.0, 0.7))
            if elev > 0.02:
                furniture.append(
                    FurnitureSpec(
                        "cabinet",
                        (x, y),
                        0.0,
                        (0.3, 0.3, elev),
                        SurfaceSpec("paint", (0.5, 0.5, 0.52)),
                    )
                )
        spec = ObjectSpec(
            cls,
            (x, y, elev),
            float(rng.uniform(-np.pi, np.pi)),
            tuple(size),
            variant=(str(rng.choice(list(info.variants))) if info.variants else None),
            material=(str(rng.choice(list(info.materials))) if len(info.materials) > 1 else None),
        )
        objects.append(spec)
    return replace(world, objects=tuple(objects), furniture=tuple(furniture)), view


def _base(view: View) -> np.ndarray:
    c, s = np.cos(view.yaw), np.sin(view.yaw)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:2, 3] = view.x, view.y
    return m


def make_calibration_table(
    out_csv: Path,
    scenes: int,
    *,
    seed: int = 0,
    calibration: CalibrationError | None = None,
    classes=CLASS_NAMES,
    min_visible_px: int = 6,
    progress: Progress | None = None,
) -> DatasetReport:
    """Render ``scenes`` stereo pairs (ids only) and write one CSV row per object in both."""
    if scenes < 1:
        raise ConfigError(f"calibration table --count: expected >= 1; found {scenes}")
    out = Path(out_csv)
    if out.suffix.lower() != ".csv":
        raise ConfigError(f"calibration table -o: expected a .csv file; found {str(out)!r}")
    if not out.parent.is_dir():
        raise ConfigError(f"{out}: directory {out.parent} does not exist")
    rig = RigConfig(calibration=calibration or CalibrationError())
    instances: dict[str, int] = {}
    rows = 0
    t0 = time.perf_counter()
    tmp = out.with_name(f".{out.name}.part")
    with open(tmp, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(CALIBRATION_COLUMNS)
        for j in range(scenes):
            rng = np.random.default_rng([seed, 20, j])
            world, view = _calibration_scene(rng, j, rig, classes)
            scene = build_scene(world, textures=False)
            base = _base(view)
            boxes = {}
            poses = {}
            for side in ("left", "right"):
                cam = rig.true_camera(side)
                pose = base @ rig.optical_pose(side, true=True)
                res = render_view(scene, cam, pose, shade=False, time_s=float(j))
                boxes[side] = {
                    b.object_id: b
                    for b in object_boxes(
                        scene, res, cam, pose, time_s=float(j), min_pixels=min_visible_px
                    )
                }
                poses[side] = pose
            inv = np.linalg.inv(poses["left"])
            for oid, lb in boxes["left"].items():
                rb = boxes["right"].get(oid)
                if rb is None:
                    continue
                gt = scene.object(oid).ground_truth
                pc = inv[:3, :3] @ gt.position + inv[:3, 3]
                disparity = np.mean(
                    [
                        lb.box[0] - rb.box[0],
                        lb.box[2] - rb.box[2],
                        lb.box[0] - rb.box[0],
                        lb.box[2] - rb.box[2],
                    ]
                )
                width = _across_width(gt, poses["left"])
                wr.writerow(
                    [
                        f"{disparity:.3f}",
                        f"{pc[2]:.4f}",
                        f"{lb.box[2] - lb.box[0]:.1f}",
                        f"{lb.box[3] - lb.box[1]:.1f}",
                        f"{width:.4f}",
                        f"{gt.size[2]:.4f}",
                        gt.class_name,
                        f"{lb.occlusion:.3f}",
                        f"{rb.occlusion:.3f}",
                        int(lb.extra["truncated"] or rb.extra["truncated"]),
                        f"{lb.extra['depth_m']:.4f}",
                        f"{pc[0]:.4f}",
                        *(f"{v:.1f}" for v in lb.box),
                        *(f"{v:.1f}" for v in rb.box),
                        j,
                        oid,
                    ]
                )
                rows += 1
                instances[gt.class_name] = instances.get(gt.class_name, 0) + 1
            if progress is not None:
                progress(j + 1, scenes, time.perf_counter() - t0)
    tmp.replace(out)
    meta = {
        "generator": "stereoviz simulate --dataset calibration",
        "seed": seed,
        "scenes": scenes,
        "rows": rows,
        "columns": list(CALIBRATION_COLUMNS),
        "recorded_rig": {
            "fx": rig.camera.fx,
            "fy": rig.camera.fy,
            "cx": rig.camera.cx,
            "cy": rig.camera.cy,
            "width": rig.camera.width,
            "height": rig.camera.height,
            "baseline_m": rig.calibration.recorded_baseline_m,
        },
        "true_rig": rig.calibration.as_metadata(),
        "instances": instances,
    }
    out.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n")
    return DatasetReport("calibration", out, rows, instances, time.perf_counter() - t0)


def _across_width(gt, pose_left: np.ndarray) -> float:
    """Horizontal extent of the object perpendicular to the line of sight from the camera."""
    if gt.shape == "cylinder":
        return float(gt.size[0])
    from stereoviz.pipeline.transforms import yaw_from_quaternion

    cam = pose_left[:3, 3]
    sight = np.arctan2(gt.position[1] - cam[1], gt.position[0] - cam[0])
    rel = yaw_from_quaternion(gt.orientation) - sight
    return float(abs(gt.size[0] * np.sin(rel)) + abs(gt.size[1] * np.cos(rel)))
