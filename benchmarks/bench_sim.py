"""Simulator speed: frames/s for a 640×480 stereo pair + LiDAR scan, and where the time goes.

Usage: .venv/bin/python benchmarks/bench_sim.py [--world default] [--frames 20]

Prints the median over ``--frames`` poses along the world's path (after one warm-up frame) of:
one ray cast of a view, a shaded view, ground-truth boxes of a view, a scan, exposure + JPEG of
one image, and the whole recording step (both views shaded + boxes + JPEG + scan), as wall ms,
per second, and CPU ms summed over threads (steadier when the machine is shared). Timings only.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="default")
    ap.add_argument("--frames", type=int, default=20)
    args = ap.parse_args()

    from stereoviz.sim.groundtruth import object_boxes
    from stereoviz.sim.imaging import SensorModel, encode_jpeg, expose
    from stereoviz.sim.lidar import simulate_scan
    from stereoviz.sim.render import make_rays, render_view
    from stereoviz.sim.rig import RigConfig
    from stereoviz.sim.robot import Trajectory
    from stereoviz.sim.scene import build_scene
    from stereoviz.sim.worlds import load_world

    t0 = time.perf_counter()
    world = load_world(args.world)
    scene = build_scene(world)
    t_build = time.perf_counter() - t0
    rig = RigConfig()
    traj = Trajectory(world.path, 20.0)
    times = np.linspace(0.0, 19.0, args.frames + 1)
    sensor = SensorModel()
    rec: dict[str, list[float]] = {}

    def timed(name: str, fn, *a, **kw):
        start, cpu = time.perf_counter(), time.process_time()
        out = fn(*a, **kw)
        rec.setdefault(name, []).append(time.perf_counter() - start)
        rec.setdefault(name + " [cpu]", []).append(time.process_time() - cpu)
        return out

    def expose_jpeg(res, rng: np.random.Generator) -> bytes:
        return encode_jpeg(expose(res.rgb, rng, sensor), 68)

    def step(base: np.ndarray, t: float, rng: np.random.Generator) -> None:
        for side in ("left", "right"):
            c = rig.true_camera(side)
            p = base @ rig.optical_pose(side, true=True)
            r = render_view(scene, c, p, time_s=t)
            expose_jpeg(r, rng)
            object_boxes(scene, r, c, p, time_s=t)
        simulate_scan(scene, base @ rig.laser_pose(), rig.lidar, 0, rng)

    for k, t in enumerate(float(x) for x in times):
        base = traj.state(t).matrix()
        cam = rig.true_camera("left")
        pose = base @ rig.optical_pose("left", true=True)
        rng = np.random.default_rng(k)
        timed("cast (one view, rays only)", scene.camera.cast, make_rays(cam, pose))
        res = timed("shaded view", render_view, scene, cam, pose, time_s=t)
        timed("shaded view, no shadows", render_view, scene, cam, pose, time_s=t, shadows=False)
        timed("ground-truth boxes (one view)", object_boxes, scene, res, cam, pose, time_s=t)
        timed("expose + JPEG q68 (one image)", expose_jpeg, res, rng)
        timed("scan (720 rays)", simulate_scan, scene, base @ rig.laser_pose(), rig.lidar, 0, rng)
        timed("recording step: pair + boxes + JPEG + scan", step, base, t, rng)
        if k == 0:
            rec = {}  # warm-up (caches, first BVH traversal)

    print(
        f"world {world.name}: {len(scene.parts)} parts, {len(scene.objects)} objects, "
        f"scene build {t_build:.2f} s; {os.cpu_count()} CPUs; median of {args.frames} frames"
    )
    print(f"  {'':46s} {'wall':>8s}     {'rate':>6s}  {'CPU (all threads)':>18s}")
    for name, vals in rec.items():
        if name.endswith(" [cpu]"):
            continue
        ms = statistics.median(vals) * 1e3
        cpu = statistics.median(rec[name + " [cpu]"]) * 1e3
        print(f"  {name:46s} {ms:8.1f} ms  {1e3 / ms:6.1f}/s  {cpu:10.1f} ms")
    print(
        f"  load average {os.getloadavg()[0]:.1f} (wall times stretch when others share the CPUs)"
    )


if __name__ == "__main__":
    main()
