"""Viewer responsiveness, server side: launch to first frame, and milliseconds per timeline step.

    .venv/bin/python benchmarks/bench_viewer.py [RECORDING] [--frames N] [--browser]

Starts the viewer in this process on RECORDING (default: the shipped recordings/default.mcap)
with the shipped pipeline, waits for the background processing of the first ``--frames`` frames,
then times :meth:`ViewerApp.show` — one atomic scene + panel update — for

* ``+1 frame`` steps over processed frames (playback and the step button),
* random seeks to processed frames (the slider; snapshots make these lookups, not replays),
* the first frames right after launch, while the worker is still processing behind,
* the first step after a change of inflation parameters (one re-inflation).

With ``--browser`` a headless Chromium is connected while stepping (messages really go out) and
the time from launch until the browser has the page connected is printed too.
``--perception ground-truth`` replaces detection and estimation by the recording's true objects
in the camera's view (real TF, LiDAR, costmap timeline and comparison): it measures the viewer
with realistic scene content where the shipped models are missing or too slow to wait for.
The worker is stopped after ``--frames`` frames, so the steps are timed without it competing for
the CPU. Prints medians, 95th percentiles and maxima; no assertions (the issue's target is
<= 50 ms per processed step).
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _stats(ms: list[float]) -> str:
    if not ms:
        return "n/a"
    s = sorted(ms)
    p95 = s[min(len(s) - 1, int(round(0.95 * (len(s) - 1))))]
    med = statistics.median(s)
    return f"median {med:6.1f} ms   p95 {p95:6.1f} ms   max {s[-1]:6.1f} ms   (n={len(s)})"


def _time_steps(app, indices: list[int], pause_s: float = 0.0) -> list[float]:  # noqa: ANN001
    """ms of each ``app.show(i)``; ``pause_s`` between steps (playback leaves a frame period
    between steps, in which the next frame is prefetched)."""
    out = []
    for i in indices:
        time.sleep(pause_s)
        t = time.perf_counter()
        app.show(i)
        out.append((time.perf_counter() - t) * 1e3)
    return out


class GroundTruthPerception:
    """``perceive(frame)`` from the simulator's true objects in the camera's view (benchmark
    only): cylinders where the objects stand, sampled as the engine samples them."""

    def __init__(self, rec, params) -> None:  # noqa: ANN001
        self.tf = rec.tf_buffer()
        self.gt = list(rec.ground_truth())
        self.params = params

    def perceive(self, frame):  # noqa: ANN001, ANN201
        import math

        import numpy as np

        from stereoviz.engine import Perception
        from stereoviz.pipeline.compare import ViewCone, compare_frame
        from stereoviz.pipeline.costmap import scan_observation
        from stereoviz.pipeline.cylinders import sample_cylinders
        from stereoviz.types import Cylinder

        p = self.params
        info = frame.stereo.left_info
        cam = self.tf.lookup(p.fixed_frame, info.frame_id, frame.stamp_ns)
        robot = self.tf.lookup(p.fixed_frame, p.base_frame, frame.stamp_ns)
        yaw = math.atan2(cam[1, 2], cam[0, 2])
        cone = ViewCone(cam[:2, 3].copy(), yaw, math.atan2(info.width / 2, info.fx), 6.0)
        cyls = [
            Cylinder(
                np.array([o.position[0], o.position[1], 0.0]),
                float(max(o.size[0], o.size[1]) / 2),
                float(o.size[2]),
                p.fixed_frame,
                o.class_name,
            )
            for o in self.gt
            if cone.contains(np.asarray(o.position[:2]))[0]
        ]
        pts, idx = sample_cylinders(cyls, p.cylinder_spacing)
        lidar = np.zeros((0, 3), np.float32)
        origin = None
        if frame.lidar is not None:
            t = self.tf.lookup(p.fixed_frame, frame.lidar.frame_id, frame.lidar.stamp_ns)
            obs = scan_observation(frame.lidar, t, p.lidar)
            lidar, origin = np.asarray(obs.points, np.float32), np.asarray(obs.origin)
        cmp = compare_frame(
            cyls,
            lidar[:, :2],
            view=cone,
            ground_truth=self.gt,
            camera_from_fixed=np.linalg.inv(cam),
        )
        return Perception(
            frame.stamp_ns,
            [],
            [],
            [],
            [],
            [],
            cyls,
            pts,
            idx,
            lidar,
            origin,
            cam[:3, 3].copy(),
            robot,
            cam,
            cmp,
            [],
            {},
        )


def ground_truth_pipeline(layout):  # noqa: ANN001, ANN201
    """``rec -> (GroundTruthPerception, CostmapTimeline)`` on the engine's grid for the path."""
    from stereoviz.engine import CostmapTimeline, grid_for_path, resolve_fixed_frame, robot_path
    from stereoviz.ui.processing import engine_params

    def build(rec):  # noqa: ANN001, ANN202
        tf = rec.tf_buffer()
        params = resolve_fixed_frame(tf, engine_params(layout))
        stamps = rec.frame_stamps()
        grid = grid_for_path(robot_path(tf, stamps, params), params)
        return GroundTruthPerception(rec, params), CostmapTimeline(grid, params)

    return build


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("recording", nargs="?", default=str(REPO / "recordings" / "default.mcap"))
    ap.add_argument("--frames", type=int, default=60, help="processed frames to step over")
    ap.add_argument("--browser", action="store_true", help="connect headless Chromium")
    ap.add_argument("--timeout", type=float, default=900.0, help="max seconds of processing")
    ap.add_argument(
        "--perception",
        choices=("shipped", "ground-truth"),
        default="shipped",
        help="the shipped detector + estimator, or the recording's true objects",
    )
    args = ap.parse_args()

    from stereoviz.ui.app import ViewerApp
    from stereoviz.ui.layout import load_layout, shipped_layouts_dir

    rec = Path(args.recording)
    if not rec.is_file():
        print(f"bench_viewer: {rec} not found", file=sys.stderr)
        return 1
    layout = load_layout(shipped_layouts_dir() / "default.json")
    export_dir = Path(tempfile.mkdtemp(prefix="bench-viewer-"))
    t0 = time.perf_counter()
    factory = ground_truth_pipeline if args.perception == "ground-truth" else None
    app = ViewerApp(rec, layout=layout, export_dir=export_dir, port=0, pipeline_factory=factory)
    launch_s = time.perf_counter() - t0
    browser = pw = page = None
    try:
        src = app.source
        n = src.n_frames
        print(
            f"recording        {rec.name}: {n} frames, {src.duration_s:.1f} s ({args.perception})"
        )
        print(f"launch           {launch_s * 1e3:7.0f} ms to a running server")
        first = app.first_frame_s * 1e3
        print(f"first frame      {first:7.0f} ms from launch (raw data, server side)")
        period = src.duration_s / max(n - 1, 1)
        raw_idx = [i for i in range(min(n, 40)) if src.perception(i) is None]
        raw = _time_steps(app, raw_idx, period)
        print(f"early +1 steps   {_stats(raw)}  (first frames, worker running behind)")

        if args.browser:
            from playwright.sync_api import sync_playwright

            from stereoviz.ui.headless import launch_chromium

            pw = sync_playwright().start()
            browser = launch_chromium(pw)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            tb = time.perf_counter()
            page.goto(app.url)
            page.get_by_text("Time (s)").wait_for(timeout=120_000)
            print(
                f"browser          {(time.perf_counter() - tb) * 1e3:7.0f} ms from page load to "
                "the panel (headless Chromium, SwiftShader)"
            )

        want = min(args.frames, n)
        end = time.monotonic() + args.timeout
        while src.progress.done < want and src.progress.running and time.monotonic() < end:
            time.sleep(0.2)
        src.stop_processing()  # time the steps alone, as after processing has finished
        p = src.progress
        if p.error:
            print(f"processing       stopped: {p.error}")
        done = sorted(src.perceptions())
        if p.done:
            rate = p.done / max(p.seconds, 1e-9)
            print(f"processing       {p.done} frames in {p.seconds:.1f} s ({rate:.2f} frames/s)")
        if len(done) < 2:
            print("processed steps  n/a (no processed frames)")
            return 0
        app.pause()
        app.show(done[0])
        steps = _time_steps(app, done[1:], period)
        print(f"processed +1     {_stats(steps)}  (one frame period apart)")
        rng = random.Random(0)
        seeks = _time_steps(app, [rng.choice(done) for _ in range(min(60, 3 * len(done)))], 0.05)
        print(f"processed seeks  {_stats(seeks)}")
        raw_b, stored_b = src.snapshot_bytes()
        print(f"snapshots        {raw_b / 1e6:.1f} MB of layers stored in {stored_b / 1e6:.2f} MB")

        from dataclasses import replace

        app.set_costmap_params(replace(app.layout.costmap, inflation_radius=1.0))
        reinfl = _time_steps(app, [rng.choice(done) for _ in range(10)])
        print(f"after inflation  {_stats(reinfl)}  (first view of each step re-inflates)")
        timings = src.view(done[-1]).timings
        if timings:
            shown = ", ".join(f"{k} {v:.0f}" for k, v in timings.items())
            print(f"perception       {shown} (ms, last frame; background, not per step)")
    finally:
        if page is not None:
            page.close()
        if browser is not None:
            browser.close()
        if pw is not None:
            pw.stop()
        app.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
