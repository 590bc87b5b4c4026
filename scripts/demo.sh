#!/usr/bin/env bash
# Builds tiltdem and runs the main job: a tilting simulation on the embedded `demo` preset
# (deposit, settle, tilt until avalanches, figures). Installs its Debian dependencies first.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"${TILTDEM_JOBS:-2}" --target tiltdem
./build/tiltdem run --overwrite -o runs/demo "$@"
if [ -x tools/tiltdem_plot.py ] || [ -f tools/tiltdem_plot.py ]; then
  ./build/tiltdem plot runs/demo || true
fi
echo "Results in runs/demo (summary.json, timeseries.csv, events.csv, snapshots.pvd, figures/)."
