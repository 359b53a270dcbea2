"""``stereoviz simulate``: render a synthetic recording, or a training dataset, from a world."""

from __future__ import annotations

import argparse
import sys

HELP = "render a synthetic stereo + LiDAR recording (or a training dataset) from a world"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "world",
        nargs="?",
        help="shipped world name (see --list-worlds) or a world .json file",
    )
    parser.add_argument(
        "-o",
        "--output",
        help="output .mcap (recording), folder (detector dataset) or .csv (calibration table)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=20.0,
        metavar="S",
        help="recording length in seconds (default 20)",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--camera-rate",
        type=float,
        default=10.0,
        metavar="HZ",
        help="stereo frame rate (default 10)",
    )
    parser.add_argument(
        "--lidar-rate", type=float, default=10.0, metavar="HZ", help="LiDAR scan rate (default 10)"
    )
    parser.add_argument(
        "--jpeg-quality", type=int, default=80, metavar="Q", help="JPEG quality 1-100 (default 80)"
    )
    parser.add_argument(
        "--no-calib-error",
        action="store_true",
        help="record the true rig in CameraInfo (default: a realistic small "
        "calibration error, true baseline 0.206 m vs recorded 0.200 m)",
    )
    parser.add_argument("--no-shadows", action="store_true", help="skip shadow rays (faster)")
    parser.add_argument(
        "--raw-images",
        action="store_true",
        help="record raw images as an unrectified stereo camera gives them (wide-lens "
        "plumb_bob distortion, cameras 0.37 deg apart) with their camera_calibration "
        "CameraInfo (K, D, R, P); stereoviz rectifies them",
    )
    parser.add_argument(
        "--lidar3d",
        type=int,
        default=None,
        metavar="BEAMS",
        help="replace the 2-D /scan with a BEAMS-beam 3-D LiDAR (e.g. 16: Velodyne VLP-16 "
        "/ Ouster OS1-16 style, +-15 deg, at --lidar-rate) on /velodyne_points "
        "(PointCloud2 x, y, z, intensity; frame velodyne)",
    )
    parser.add_argument(
        "--lidar3d-columns",
        type=int,
        default=1024,
        metavar="N",
        help="3-D LiDAR azimuth steps per revolution (default 1024; 512 halves the size)",
    )
    parser.add_argument(
        "--dataset",
        choices=("detector", "calibration"),
        help="write a training dataset instead of a recording",
    )
    parser.add_argument(
        "--count",
        type=int,
        default=None,
        metavar="N",
        help="dataset size: images (detector, default 1000) or rendered scenes "
        "(calibration, default 600)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="detector dataset: keep the images already in the folder and render the rest "
        "(images depend only on --seed and their index, so the result is the same)",
    )
    parser.add_argument(
        "--shard",
        type=_shard,
        default=(0, 1),
        metavar="K/N",
        help="detector dataset: render only images with index %% N == K (run N processes "
        "with --resume into one folder to use N cores)",
    )
    parser.add_argument(
        "--variety",
        type=int,
        choices=(1, 2, 3),  # stereoviz.sim.procedural.VARIETIES (imported lazily)
        default=2,
        help="detector dataset: the world generator's version (default 2, wider "
        "randomisation; 3 wider again; 1 renders the datasets of phases 1-12)",
    )
    parser.add_argument("--list-worlds", action="store_true", help="list shipped worlds and exit")


def _shard(text: str) -> tuple[int, int]:
    try:
        k, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected K/N such as 0/2; found {text!r}") from None
    if n < 1 or not 0 <= k < n:
        raise argparse.ArgumentTypeError(f"expected K/N with 0 <= K < N; found {text!r}")
    return k, n


def _progress(label: str):
    tty = sys.stderr.isatty()
    last = [-1]

    def report(done: int, total: int, elapsed: float) -> None:
        pct = int(100 * done / max(total, 1))
        if not tty and pct // 10 == last[0] and done != total:
            return
        last[0] = pct // 10
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (total - done) / rate if rate > 0 else 0.0
        line = (
            f"{label}: {done}/{total} ({pct}%) {rate:.1f}/s, "
            f"ETA {int(eta) // 60}:{int(eta) % 60:02d}"
        )
        print(
            ("\r" + line) if tty else line,
            end="" if tty and done != total else "\n",
            file=sys.stderr,
            flush=True,
        )

    return report


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from stereoviz.errors import ConfigError

    if args.list_worlds:
        from stereoviz.sim.worlds import load_world, shipped_worlds

        for name in shipped_worlds():
            w = load_world(name)
            tag = " (held out: evaluation only)" if w.held_out else ""
            print(f"{name}{tag}: {w.description}")
        return 0
    if not args.output:
        raise ConfigError("simulate: expected -o/--output; found none")
    if args.dataset:
        if args.raw_images or args.lidar3d is not None:
            raise ConfigError(
                "simulate --dataset: --raw-images and --lidar3d apply to recordings only; "
                "found them with --dataset"
            )
        if args.world:
            raise ConfigError(
                f"simulate --dataset: expected no world (datasets use generated "
                f"worlds); found {args.world!r}"
            )
        from stereoviz.sim import datasets

        if args.dataset == "detector":
            n = args.count if args.count is not None else 1000
            rep = datasets.make_detector_dataset(
                Path(args.output),
                n,
                seed=args.seed,
                progress=_progress("detector dataset"),
                resume=args.resume,
                shard=args.shard,
                variety=args.variety,
            )
        else:
            n = args.count if args.count is not None else 600
            rep = datasets.make_calibration_table(
                Path(args.output),
                n,
                seed=args.seed,
                calibration=_calibration(args),
                progress=_progress("calibration table"),
            )
        print(rep.describe())
        return 0
    if not args.world:
        raise ConfigError(
            "simulate: expected a WORLD (shipped name or .json) or --dataset; found neither"
        )
    out = Path(args.output)
    if out.suffix.lower() != ".mcap":
        raise ConfigError(f"simulate -o: expected a .mcap file; found {str(out)!r}")
    from stereoviz.sim.worlds import load_world

    world = load_world(args.world)  # before the heavy imports: bad worlds fail fast

    from stereoviz.sim.lens import RawStereoConfig
    from stereoviz.sim.rig import Lidar3DConfig, LidarConfig, RigConfig
    from stereoviz.sim.simulate import SimulationConfig, simulate_recording

    lidar3d = None
    if args.lidar3d is not None:
        lidar3d = Lidar3DConfig(
            beams=args.lidar3d, columns=args.lidar3d_columns, rate_hz=args.lidar_rate
        )
    rig = RigConfig(
        calibration=_calibration(args),
        camera_rate_hz=args.camera_rate,
        lidar=LidarConfig(rate_hz=args.lidar_rate),
        raw=RawStereoConfig() if args.raw_images else None,
        lidar3d=lidar3d,
    )
    cfg = SimulationConfig(
        duration_s=args.duration,
        seed=args.seed,
        rig=rig,
        jpeg_quality=args.jpeg_quality,
        shadows=not args.no_shadows,
    )
    s = simulate_recording(world, out, cfg, _progress("simulate"))
    print(
        f"wrote {s.path}: world {s.world}, {s.duration_s:g} s, {s.frames} stereo frames, "
        f"{sum(s.messages.values())} messages, {s.size_bytes / 1e6:.1f} MB "
        f"in {s.wall_s:.0f} s"
    )
    return 0


def _calibration(args: argparse.Namespace):
    from stereoviz.sim.rig import CalibrationError

    return CalibrationError.none(0.2) if args.no_calib_error else CalibrationError()
