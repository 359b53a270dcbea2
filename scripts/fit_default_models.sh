#!/usr/bin/env bash
# Fits the shipped depth and size models, stereoviz/assets/depth_model.json and size_model.json,
# for the simulator's default rig (640 x 480 px, fx = fy = 460 px, CameraInfo baseline 0.200 m,
# with the default calibration error the shipped recordings carry: true baseline 0.206 m,
# 0.1 deg right-camera yaw, 1 px principal-point offset).
#
# 1. Render the calibration table from the simulator's procedurally generated TRAINING worlds
#    (never the shipped or held-out worlds the recordings use), fixed seed.
# 2. Fit both models on it with `stereoviz calibrate` (5-fold CV printed), fixed fold seed.
#
# Usage (from anywhere):  scripts/fit_default_models.sh [PYTHON]
# Takes 10-35 min on 2 cores (rendering; 571 s on an idle machine). Deterministic: the same stereoviz and XGBoost versions
# give the same table and the same trees (XGBoost trains single-threaded); only the "fitted"
# date in the model metadata changes.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${1:-.venv/bin/python}"
SCENES=2000
SEED=0
WORK=build/calibration
mkdir -p "$WORK"

"$PY" -m stereoviz simulate --dataset calibration --count "$SCENES" --seed "$SEED" \
    -o "$WORK/calibration.csv"
"$PY" -m stereoviz calibrate "$WORK/calibration.csv" -o stereoviz/assets --seed 0 \
    | tee "$WORK/calibrate.txt"
ls -l stereoviz/assets/depth_model.json stereoviz/assets/size_model.json
