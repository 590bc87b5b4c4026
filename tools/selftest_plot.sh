#!/usr/bin/env bash
# Self-test of the plotting tools on synthetic data (no simulation needed):
#   make_synthetic_run.py -> tiltdem_plot.py -> check_plot_outputs.py
# for a retaining run, a leaving run, degenerate runs, a one-key and a two-key sweep, and the
# "not a run directory" error. Usage: tools/selftest_plot.sh [WORKDIR]  (default: a temp dir).
# Exit status 0 when everything passes.
set -euo pipefail
PY=${TILTDEM_PYTHON:-/usr/bin/python3}
TOOLS="$(cd "$(dirname "$0")" && pwd)"
WORK=${1:-$(mktemp -d "${TMPDIR:-/tmp}/tiltdem-plot-selftest.XXXXXX")}
mkdir -p "$WORK"
export MPLCONFIGDIR="$WORK/.mpl"
fail=0

step() {  # name, then the command
  local name=$1
  shift
  if "$@" >"$WORK/$name.log" 2>&1; then
    echo "ok   $name"
  else
    echo "FAIL $name (log: $WORK/$name.log)"
    tail -n 20 "$WORK/$name.log"
    fail=1
  fi
}

chain() {  # name, then extra arguments of make_synthetic_run.py (the directory is $WORK/name)
  local name=$1
  shift
  local dir="$WORK/$name"
  rm -rf "$dir"
  step "$name.make" "$PY" "$TOOLS/make_synthetic_run.py" "$@" "$dir"
  step "$name.plot" "$PY" "$TOOLS/tiltdem_plot.py" ${PLOT_ARGS:-} "$dir"
  step "$name.check" "$PY" "$TOOLS/check_plot_outputs.py" --quiet "$dir"
}

chain run
chain leaving --leaving
chain one_avalanche --avalanches 1
chain no_avalanche --variant no-avalanche
chain nan --variant nan
chain empty --variant empty
chain sweep --sweep --seeds 3 --vary contact.friction=0.3,0.4,0.5
PLOT_ARGS=--runs chain sweep2 --sweep --seeds 2 --leaving --vary capillary.humidity=0.02,0.7 \
  --vary capillary.calibration=physical,paper-heavy-mass

# The figures that must exist for the plain run.
for f in slope_vs_tilt dbeta_velocity_vs_tilt kinetic_energy_vs_tilt displacement_vs_tilt \
  active_contacts_vs_tilt velocity_classes_vs_tilt overview_vs_tilt successive_avalanches \
  snapshot_velocity_classes; do
  if [ ! -s "$WORK/run/figures/$f.png" ] || [ ! -s "$WORK/run/figures/$f.csv" ]; then
    echo "FAIL run: $f.png/.csv missing"
    fail=1
  fi
done

# Not a run directory: exit 2 with a message.
mkdir -p "$WORK/not_a_run"
set +e
"$PY" "$TOOLS/tiltdem_plot.py" "$WORK/not_a_run" >"$WORK/not_a_run.log" 2>&1
rc=$?
set -e
if [ "$rc" -eq 2 ] && grep -q "not a tiltdem run directory" "$WORK/not_a_run.log"; then
  echo "ok   not_a_run (exit 2)"
else
  echo "FAIL not_a_run: exit $rc"
  cat "$WORK/not_a_run.log"
  fail=1
fi

# The checker must notice a changed value.
cp -r "$WORK/run" "$WORK/tampered"
"$PY" - "$WORK/tampered/figures/slope_vs_tilt.csv" <<'EOF'
import sys
p = sys.argv[1]
lines = open(p).read().splitlines()
cells = lines[5].split(",")
cells[2] = "123.0"
lines[5] = ",".join(cells)
open(p, "w").write("\n".join(lines) + "\n")
EOF
set +e
"$PY" "$TOOLS/check_plot_outputs.py" --quiet "$WORK/tampered" >"$WORK/tampered.log" 2>&1
rc=$?
set -e
if [ "$rc" -eq 1 ] && grep -q "slope_vs_tilt.csv" "$WORK/tampered.log"; then
  echo "ok   tampered CSV detected"
else
  echo "FAIL tampered CSV not detected (exit $rc)"
  cat "$WORK/tampered.log"
  fail=1
fi

if [ "$fail" -eq 0 ]; then
  echo "plot self-test passed ($WORK)"
else
  echo "plot self-test FAILED ($WORK)"
fi
exit "$fail"
