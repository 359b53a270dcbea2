"""Per-frame cost of stereo estimation, and cylinder sampling throughput.

Prints, for 1, 10 and 50 objects per frame: pairing (gates + linear_sum_assignment), Eq. 1,
the two XGBoost predictions (one inplace_predict each, one thread), and the whole
``Estimator.estimate`` call; then NCC refinement per object, a TF lookup, and surface points
per second for cylinders at 2 cm. Figures are medians of repeats after a warm-up.
``--targets`` instead compares the regression targets the models could learn (the measurement
behind the choice documented in ``stereoviz/models/regressor.py``).

    .venv/bin/python benchmarks/bench_estimation.py [--targets] [--quick] [--json OUT.json]

``--quick``: a tenth of the repeats (CI smoke); ``--json OUT``: also write the figures as JSON.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from stereoviz.models.estimator import Estimator
from stereoviz.models.regressor import DepthModel, SizeModel
from stereoviz.pipeline.cylinders import sample_cylinders
from stereoviz.pipeline.matching import pair_detections
from stereoviz.pipeline.stereo import StereoRig, corner_disparities, refine_disparity
from stereoviz.pipeline.transforms import TfBuffer, quaternion_from_yaw
from stereoviz.types import CameraInfo, Cylinder, Detection, Transform

RIG = StereoRig(fx=500.0, fy=500.0, cx=320.0, cy=240.0, baseline_m=0.12, width=640, height=480)


def camera_info(right: bool) -> CameraInfo:
    p = np.array([[500.0, 0, 320, 0], [0, 500.0, 240, 0], [0, 0, 1, 0]])
    if right:
        p[0, 3] = -500.0 * 0.12
    return CameraInfo(0, "cam", 640, 480, "plumb_bob", np.zeros(5), p[:, :3], np.eye(3), p)


def _median_us(fn: Callable[[], object], repeats: int = 300, warmup: int = 30) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6


def frame(n: int, rng: np.random.Generator) -> tuple[list[Detection], list[Detection]]:
    """n objects at random depths; right boxes jittered by a pixel, shuffled order."""
    left, right = [], []
    for k in range(n):
        z = rng.uniform(1.5, 10.0)
        d = RIG.focal_baseline / z
        w, h = 0.5 * RIG.fx / z, 1.2 * RIG.fy / z
        u, v = rng.uniform(w, 640 - w), rng.uniform(h / 2, max(480 - h / 2, h / 2 + 1))
        cls = k % 5
        left.append(Detection(cls, f"c{cls}", 0.9, (u - w / 2, v - h / 2, u + w / 2, v + h / 2)))
        j = rng.normal(0, 0.7, 4)
        box = (u - d - w / 2 + j[0], v - h / 2 + j[1], u - d + w / 2 + j[2], v + h / 2 + j[3])
        right.append(Detection(cls, f"c{cls}", 0.9, box))
    order = rng.permutation(n)
    return left, [right[i] for i in order]


def main(quick: bool = False) -> dict[str, Any]:
    """Print the figures; return them (µs unless the key says otherwise)."""
    scale = 10 if quick else 1

    def median_us(fn: Callable[[], object], repeats: int = 300, warmup: int = 30) -> float:
        return _median_us(fn, max(repeats // scale, 3), max(warmup // scale, 1))

    result: dict[str, Any] = {"per_frame": []}
    rng = np.random.default_rng(0)
    z = rng.uniform(0.5, 10.0, 3000)
    d = RIG.focal_baseline / z * 1.02 + rng.normal(0, 0.3, 3000)
    depth_model = DepthModel(RIG).fit(d, z)
    wpx, hpx = rng.uniform(10, 300, 3000), rng.uniform(10, 400, 3000)
    size_model = SizeModel(RIG).fit(z, wpx, hpx, wpx * z / 500 * 1.1, hpx * z / 500 * 1.1)
    est = Estimator(depth_model=depth_model, size_model=size_model, max_depth_m=12.0)
    li, ri = camera_info(False), camera_info(True)

    print("objects  pairing   Eq.1  depth-xgb  size-xgb  estimate()   [µs per frame]")
    for n in (1, 10, 20, 50):
        left, right = frame(n, rng)
        m = pair_detections(left, right, max_disparity_px=200)
        lb = np.array([left[i].box for i, _ in m.pairs])
        rb = np.array([right[j].box for _, j in m.pairs])
        disp = corner_disparities(lb, rb)
        w, h = lb[:, 2] - lb[:, 0], lb[:, 3] - lb[:, 1]
        t_pair = median_us(lambda left=left, right=right: pair_detections(left, right))
        t_eq1 = median_us(lambda lb=lb, rb=rb: corner_disparities(lb, rb))
        t_depth = median_us(lambda disp=disp: depth_model.predict(disp))
        t_size = median_us(lambda disp=disp, w=w, h=h: size_model.predict(100 / disp, w, h))
        t_all = median_us(lambda left=left, right=right: est.estimate(left, right, li, ri))
        print(
            f"{n:7d} {t_pair:8.0f} {t_eq1:6.0f} {t_depth:10.0f} {t_size:9.0f} {t_all:11.0f}"
            f"   ({len(m.pairs)} paired)"
        )
        result["per_frame"].append(
            {"objects": n, "paired": len(m.pairs), "pairing_us": t_pair, "eq1_us": t_eq1,
             "depth_xgb_us": t_depth, "size_xgb_us": t_size, "estimate_us": t_all}
        )  # fmt: skip

    # NCC refinement of one 60x120 px box, seeded (±6 px) and left-only (whole range).
    yy, xx = np.mgrid[0:480, 0:640].astype(np.float32)
    img = (128 + 60 * np.sin(0.3 * xx + 0.2 * yy) * np.cos(0.17 * xx - 0.4 * yy)).astype(np.uint8)
    right_img = np.roll(img, -20, axis=1)
    box = (390.0, 180.0, 450.0, 300.0)
    t_seed = median_us(lambda: refine_disparity(img, right_img, box, initial_disparity=20), 200)
    t_full = median_us(
        lambda: refine_disparity(img, right_img, box, min_disparity_px=5, max_disparity_px=120),
        200,
    )
    print(
        f"NCC refinement, 60x120 px box: seeded {t_seed:.0f} µs, left-only 5–120 px "
        f"{t_full:.0f} µs per object"
    )

    buf = TfBuffer()
    for k in range(3000):
        buf.add(
            Transform(
                k * 10**7,
                "odom",
                "base_link",
                np.array([k * 0.01, 0, 0]),
                quaternion_from_yaw(k * 1e-3),
            )
        )
    buf.add(
        Transform(
            0,
            "base_link",
            "cam",
            np.array([0.2, 0, 0.5]),
            np.array([-0.5, 0.5, -0.5, 0.5]),
            static=True,
        )
    )
    t_tf = median_us(lambda: buf.lookup("odom", "cam", 12_345_678_901))
    print(f"TF lookup odom <- cam (1 dynamic + 1 static link, 3000 samples): {t_tf:.0f} µs")
    result.update(ncc_seeded_us=t_seed, ncc_full_us=t_full, tf_lookup_us=t_tf)

    cyls = [Cylinder(center=np.array([k, 0.0, 0.0]), radius=0.3, height=1.7) for k in range(20)]
    points, _ = sample_cylinders(cyls, 0.02)
    t_cyl = median_us(lambda: sample_cylinders(cyls, 0.02), 50, 5)
    print(
        f"cylinders: 20 x (r 0.3 m, h 1.7 m) at 2 cm = {len(points)} points in "
        f"{t_cyl / 1000:.2f} ms -> {len(points) / t_cyl:.1f} M points/s"
    )
    result["cylinders"] = {
        "cylinders": len(cyls),
        "spacing_m": 0.02,
        "points": int(len(points)),
        "ms": t_cyl / 1000,
        "mpoints_per_s": len(points) / t_cyl,
    }
    return result


def compare_targets() -> None:
    """MAE of depth and size models trained on different targets, on held-out data that
    reaches beyond the training range (trees cannot extrapolate a raw target)."""
    import xgboost as xgb

    from stereoviz.models.regressor import DEFAULT_PARAMS, DEFAULT_ROUNDS
    from stereoviz.pipeline.stereo import polynomial_features

    rng = np.random.default_rng(1)
    # The comparison behind the regressor docstring's figures was made with squared error.
    params = {**DEFAULT_PARAMS, "objective": "reg:squarederror", "nthread": 2}
    fb = RIG.focal_baseline

    def disparities(n: int, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
        z = rng.uniform(lo, hi, n)
        return fb / z * 1.03 + 0.4 + rng.normal(0, 0.3, n), z  # biased, jittered detector

    d_tr, z_tr = disparities(3000, 0.5, 10.0)
    d_te, z_te = disparities(4000, 0.3, 12.0)
    inside = (z_te >= 0.5) & (z_te <= 10.0)
    print("depth target   MAE in 0.5–10 m   outside   under 1 m")
    for name, enc, dec in [
        ("raw Z", lambda d, z: z, lambda d, p: p),
        ("1/Z", lambda d, z: 1 / z, lambda d, p: 1 / np.maximum(p, 1e-6)),
        ("log Z", lambda d, z: np.log(z), lambda d, p: np.exp(p)),
        ("c = Z D/(fB)", lambda d, z: z * d / fb, lambda d, p: p * fb / d),
    ]:
        booster = xgb.train(
            params, xgb.DMatrix(polynomial_features(d_tr), label=enc(d_tr, z_tr)), DEFAULT_ROUNDS
        )
        err = np.abs(dec(d_te, booster.inplace_predict(polynomial_features(d_te))) - z_te)
        print(
            f"{name:14s} {err[inside].mean():12.3f} m {err[~inside].mean():9.3f} m "
            f"{err[z_te < 1].mean():9.3f} m"
        )
    err = np.abs(fb / d_te - z_te)
    print(f"{'analytic fB/D':14s} {err[inside].mean():12.3f} m {err[~inside].mean():9.3f} m")

    def sizes(n: int, z_hi: float, w_lo: float, w_hi: float):
        z = rng.uniform(0.5 if z_hi < 11 else 0.3, z_hi, n)
        w = rng.uniform(w_lo, w_hi, n)
        h = w * rng.uniform(0.8, 2.5, n)
        w_px = w * RIG.fx / z * 1.05 + rng.normal(0, 1.0, n)
        h_px = h * RIG.fy / z * 1.05 + rng.normal(0, 1.0, n)
        z_meas = z * (1 + rng.normal(0, 0.02, n))
        x = np.c_[z_meas, w_px, h_px]
        return x, np.c_[w, h], np.c_[w_px * z_meas / RIG.fx, h_px * z_meas / RIG.fy]

    x_tr, y_tr, ph_tr = sizes(3000, 10.0, 0.2, 1.2)
    x_te, y_te, ph_te = sizes(3000, 12.0, 0.1, 1.6)
    print("size target    MAE width   height")
    raw = xgb.train(params, xgb.DMatrix(x_tr, label=y_tr), DEFAULT_ROUNDS)
    fac = xgb.train(params, xgb.DMatrix(x_tr, label=y_tr / ph_tr), DEFAULT_ROUNDS)
    for name, pred in [
        ("raw W, H", raw.inplace_predict(x_te)),
        ("pinhole", ph_te),
        ("factors k", fac.inplace_predict(x_te) * ph_te),
    ]:
        err = np.abs(pred - y_te).mean(axis=0)
        print(f"{name:14s} {err[0]:7.3f} m {err[1]:6.3f} m")


if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--targets" in argv:
        compare_targets()
    else:
        figures = main(quick="--quick" in argv)
        if "--json" in argv:
            Path(argv[argv.index("--json") + 1]).write_text(json.dumps(figures, indent=1))
