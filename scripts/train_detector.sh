#!/usr/bin/env bash
# Trains the shipped detector from scratch: simulated, domain-randomised data -> YOLOv8n -> ONNX
# -> INT8 ONNX.
# Needs the training extra in its own environment (Ultralytics is AGPL-3.0, never a run-time
# dependency):
#   python3 -m venv .venv-train && .venv-train/bin/pip install torch torchvision && \
#   .venv-train/bin/pip install -e '.[train]'
# Usage: scripts/train_detector.sh [PYTHON_WITH_ULTRALYTICS] [EPOCHS] [COUNT]
# MODEL=stereoviz/assets/detector.onnx continues from the shipped detector instead of from scratch
# (its weights are read back out of the ONNX; docs/detector.md, "Fine-tuning the shipped detector").
# Training size 512 is the scale the model runs at (a 640x480 image letterboxes into 384x512 at
# 0.8). On a GPU (DEVICE=0) the default 100 epochs over 2400 images take minutes; on the 2-core
# reference CPU one epoch over 2400 images at 512 takes ~5.3 minutes (both cores, validation
# included; Ultralytics alone would use one).
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${1:-.venv-train/bin/python}"
EPOCHS="${2:-100}"
COUNT="${3:-2400}"
DEVICE="${DEVICE:-cpu}"
MODEL="${MODEL:-yolov8n.yaml}"
mkdir -p build
"$PY" -m stereoviz simulate --dataset detector -o build/detector_dataset --count "$COUNT" --seed 0
"$PY" -m stereoviz train-detector build/detector_dataset/data.yaml -o build/detector_fp32.onnx \
  --model "$MODEL" --imgsz 512 --export-imgsz 384 512 --epochs "$EPOCHS" --batch 16 --seed 0 \
  --device "$DEVICE" --project build/detector_runs --name yolov8n
# The shipped file: the INT8 copy (7-bit weights, exact on every x86 CPU), calibrated on training
# images at the input it runs at.
"$PY" -m stereoviz quantize-detector build/detector_fp32.onnx build/detector_dataset/data.yaml \
  -o stereoviz/assets/detector.onnx --imgsz 384 512 --images 128
