#!/usr/bin/env bash
# Regenerates the shipped recordings from the shipped worlds with fixed seeds.
# Usage (from the repository root):  recordings/make_recordings.sh [PYTHON]
# Deterministic: the same stereoviz version writes byte-identical message data.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${1:-.venv/bin/python}"
Q=68   # JPEG quality: keeps each recording under 8.5 MB

"$PY" -m stereoviz simulate default       -o recordings/default.mcap       --duration 22 --seed 1 --jpeg-quality "$Q"
"$PY" -m stereoviz simulate smoke_glass   -o recordings/smoke_glass.mcap   --duration 21 --seed 2 --jpeg-quality "$Q"
"$PY" -m stereoviz simulate low_obstacles -o recordings/low_obstacles.mcap --duration 20 --seed 3 --jpeg-quality "$Q"
# Raw, distorted images with their camera_calibration CameraInfo and a 16-beam 3-D LiDAR
# (Ouster 512-column mode) instead of /scan; its rectified twin is the first 8 s of low_obstacles.
"$PY" -m stereoviz simulate low_obstacles -o recordings/raw_stereo_3d.mcap --duration 8 --seed 3 --jpeg-quality "$Q" \
    --raw-images --lidar3d 16 --lidar3d-columns 512
ls -l recordings/*.mcap
