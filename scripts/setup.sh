#!/usr/bin/env bash
# One-step set-up on a fresh Debian/Ubuntu machine with Python >= 3.10:
#   bash scripts/setup.sh          runtime: system libraries + .venv with stereoviz
#   bash scripts/setup.sh --test   also the test extras and Debian's Chromium (browser tests)
# Idempotent: re-running only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

want_test=0
for arg in "$@"; do
  case "$arg" in
    --test) want_test=1 ;;
    *) echo "setup.sh: unknown option '$arg' (expected --test)" >&2; exit 2 ;;
  esac
done

# open3d's Linux wheel links libusb-1.0, libGL/libEGL and libgomp at import time.
pkgs=(libusb-1.0-0 libgl1 libegl1 libgomp1 python3-venv)
if [ "$want_test" = 1 ]; then
  pkgs+=(chromium fonts-dejavu-core)
fi

missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  echo "setup.sh: installing Debian packages: ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

PY="${PYTHON:-python3}"
"$PY" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 10) else "stereoviz needs Python >= 3.10")'
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
if [ "$want_test" = 1 ]; then
  .venv/bin/python -m pip install -q -e '.[test]'
else
  .venv/bin/python -m pip install -q -e .
fi
echo "setup.sh: ready (.venv)"
