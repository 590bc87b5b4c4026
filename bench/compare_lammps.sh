#!/usr/bin/env bash
# Time-stepping throughput of tiltdem and of LAMMPS on the same settled packing, same law, same
# dt, skin and walls (SPEC §7). See docs/lammps.md.
#
#   bench/compare_lammps.sh [--n 16000] [--steps 2000] [--threads 1] [--repeat 3] [--dir DIR]
#                           [--model dry|capillary] [--packing-cache FILE] [--tile K]
#                           [--tiltdem build/tiltdem] [--lmp lmp] [--lammps-only]
#
# tiltdem writes the packing it benchmarks (DIR/packing.data) and the LAMMPS lines of its contact
# law (DIR/in.contact); this script adds DIR/in.bench and runs LAMMPS on it. --threads T runs
# tiltdem with T threads and LAMMPS with T MPI ranks (this Debian LAMMPS has no OPENMP package).
# --repeat K alternates the codes K times (tiltdem, LAMMPS, tiltdem, ...): every round is
# printed, then the best rate of each code and the median of the K per-round ratios, which is
# the headline ratio (single timings on a shared machine vary by +-25 % from minute to minute).
# --model is the tiltdem side's contact model (LAMMPS always runs the dry law: it has no
# capillary law). --packing-cache FILE is passed to tiltdem bench (reuses a settled packing;
# default DIR/bench-packing.h5, so that later rounds reuse the first round's packing).
# --tile K builds the N spheres from K x K copies of a settled N/K^2 packing (tiltdem bench
# --tile; the cache holds that one), e.g. --n 1024000 --tile 8 for 10^6 spheres; LAMMPS gets the
# tiled packing. bench/compare_matrix.sh runs every case of SPEC §7 and prints one table.
# --lammps-only reuses DIR/packing.data and DIR/in.contact (and DIR/tiltdem.log if present)
# without running tiltdem. Builds nothing.
set -euo pipefail

n=16000
steps=2000
threads=1
repeat=3
dir=""
tiltdem=build/tiltdem
lmp=${LMP:-lmp}
lammps_only=0
model=dry
cache=""
tile=1

die() {
  echo "compare_lammps: $*" >&2
  exit 1
}
usage() {
  sed -n '2,22p' "$0" | sed 's/^# \{0,1\}//'
  exit "${1:-0}"
}
need_value() {
  if [ $# -lt 2 ] || [ -z "$2" ]; then die "option $1 needs a value (see --help)"; fi
}

while [ $# -gt 0 ]; do
  case "$1" in
    --n) need_value "$@"; n=$2; shift 2 ;;
    --steps) need_value "$@"; steps=$2; shift 2 ;;
    --threads) need_value "$@"; threads=$2; shift 2 ;;
    --repeat) need_value "$@"; repeat=$2; shift 2 ;;
    --dir) need_value "$@"; dir=$2; shift 2 ;;
    --tiltdem) need_value "$@"; tiltdem=$2; shift 2 ;;
    --lmp) need_value "$@"; lmp=$2; shift 2 ;;
    --model) need_value "$@"; model=$2; shift 2 ;;
    --packing-cache) need_value "$@"; cache=$2; shift 2 ;;
    --tile) need_value "$@"; tile=$2; shift 2 ;;
    --lammps-only) lammps_only=1; shift ;;
    -h | --help) usage 0 ;;
    *) echo "compare_lammps: unknown argument '$1'" >&2; usage 2 ;;
  esac
done
case "$model" in dry | capillary) ;; *) die "--model must be dry or capillary, got '$model'" ;; esac
for v in n steps threads repeat tile; do
  [[ ${!v} =~ ^[1-9][0-9]*$ ]] || die "--$v must be a positive integer, got '${!v}'"
done

# ---- tools -----------------------------------------------------------------------------------
lmp_path=$(command -v "$lmp" 2>/dev/null) ||
  die "LAMMPS executable '$lmp' not found." \
    "Install it (Debian: apt-get install lammps) or pass --lmp PATH (or set LMP)."
launcher=()
ranks=1
if [ "$threads" -gt 1 ]; then
  if command -v mpirun >/dev/null 2>&1; then
    ranks=$threads
    launcher=(mpirun -np "$threads")
    [ "$(id -u)" -eq 0 ] && launcher+=(--allow-run-as-root)
  else
    echo "compare_lammps: mpirun not found: LAMMPS runs on 1 rank (tiltdem on $threads threads)" >&2
  fi
fi

if [ -z "$dir" ]; then
  [ "$lammps_only" -eq 0 ] ||
    die "--lammps-only needs --dir DIR holding packing.data and in.contact"
  dir=$(mktemp -d "${TMPDIR:-/tmp}/compare_lammps.XXXXXX")
fi
if [ "$lammps_only" -eq 1 ]; then
  [ -d "$dir" ] || die "--lammps-only: no directory $dir"
else
  mkdir -p "$dir"
fi
dir=$(cd "$dir" && pwd)

# Timings are only comparable on an otherwise idle machine: say so when it is not.
load=$(cut -d ' ' -f 1 /proc/loadavg 2>/dev/null || echo 0)
if awk -v l="$load" 'BEGIN { exit !(l > 0.5) }'; then
  echo "compare_lammps: warning: load average $load before the runs; timings may be unreliable" >&2
fi

# ---- tiltdem ---------------------------------------------------------------------------------
if [ "$lammps_only" -eq 0 ]; then
  [ -x "$tiltdem" ] ||
    die "'$tiltdem' not found or not executable: build it first" \
      "(cmake -S . -B build -G Ninja && ninja -C build tiltdem)"
  [ -n "$cache" ] || cache="$dir/bench-packing.h5"
fi
tiltdem_n=""
tiltdem_rate=""
# The rate of the tiltdem run logged in DIR/tiltdem.log.
read_tiltdem_log() {
  local line
  line=$(grep -E '^tiltdem: [0-9]+ particles, [0-9]+ steps, [0-9.eE+-]+ particle-steps/s' \
    "$dir/tiltdem.log" | tail -n 1 || true)
  if [ -z "$line" ]; then
    tail -n 20 "$dir/tiltdem.log" >&2
    die "no line 'tiltdem: N particles, S steps, X particle-steps/s' in $dir/tiltdem.log"
  fi
  tiltdem_n=$(sed -E 's/^tiltdem: ([0-9]+) particles.*/\1/' <<<"$line")
  tiltdem_rate=$(sed -E 's/.* ([0-9.eE+-]+) particle-steps\/s.*/\1/' <<<"$line")
}
# One tiltdem bench; the first round also exports the packing and the law for LAMMPS.
run_tiltdem() {
  local round=$1
  local extra=(--packing-cache "$cache")
  [ "$round" -gt 1 ] || extra+=(--export-lammps "$dir")
  echo "compare_lammps: round $round: tiltdem bench --n $n --steps $steps --threads $threads" \
    "--model $model --tile $tile --packing-cache $cache" >&2
  if ! "$tiltdem" bench --n "$n" --steps "$steps" --threads "$threads" --model "$model" \
    --tile "$tile" "${extra[@]}" >"$dir/tiltdem.log" 2>&1; then
    cat "$dir/tiltdem.log" >&2
    die "tiltdem bench failed (log: $dir/tiltdem.log)"
  fi
  read_tiltdem_log
}

# ---- LAMMPS ----------------------------------------------------------------------------------
write_lammps_input() {
  local f
  for f in packing.data in.contact; do
    [ -s "$dir/$f" ] || die "$dir/$f is missing or empty (tiltdem bench --export-lammps writes it)"
  done
  # The preamble must match lammps_preamble_lines() in src/io/lammps_export.cpp.
  cat >"$dir/in.bench" <<EOF
# written by bench/compare_lammps.sh: $steps steps on the packing exported by tiltdem
units si
atom_style sphere
boundary f f fm
read_data packing.data
include in.contact
thermo_style custom step atoms ke
thermo 0
run $steps
EOF
}
# One LAMMPS run: sets lmp_rate, lmp_procs and lmp_atoms.
run_lammps() {
  local round=$1 loop lmp_time lmp_steps
  echo "compare_lammps: round $round: LAMMPS ($lmp_path, $ranks rank(s)) in $dir" >&2
  if ! (cd "$dir" && OMP_NUM_THREADS=1 "${launcher[@]}" "$lmp_path" -in in.bench -log log.lammps \
    -screen none -nocite >lammps.out 2>&1); then
    tail -n 20 "$dir/log.lammps" "$dir/lammps.out" >&2 2>/dev/null || true
    die "LAMMPS failed (log: $dir/log.lammps)"
  fi
  loop=$(grep -E '^Loop time of [0-9.eE+-]+ on [0-9]+ procs for [0-9]+ steps with [0-9]+ atoms' \
    "$dir/log.lammps" | tail -n 1 || true)
  [ -n "$loop" ] || die "no 'Loop time of ...' line in $dir/log.lammps"
  read -r lmp_time lmp_procs lmp_steps lmp_atoms < <(
    sed -E 's/^Loop time of ([^ ]+) on ([0-9]+) procs for ([0-9]+) steps with ([0-9]+) atoms.*/'\
'\1 \2 \3 \4/' <<<"$loop")
  [ "$lmp_steps" -eq "$steps" ] || die "LAMMPS ran $lmp_steps steps, expected $steps"
  if [ -n "$tiltdem_n" ] && [ "$lmp_atoms" -ne "$tiltdem_n" ]; then
    die "LAMMPS ended with $lmp_atoms atoms, tiltdem benchmarked $tiltdem_n"
  fi
  lmp_rate=$(awk -v n="$lmp_atoms" -v s="$lmp_steps" -v t="$lmp_time" \
    'BEGIN { printf "%.6g", n * s / t }')
}

# ---- rounds ----------------------------------------------------------------------------------
tiltdem_rates=()
lmp_rates=()
for ((round = 1; round <= repeat; round++)); do
  if [ "$lammps_only" -eq 0 ]; then
    run_tiltdem "$round"
  elif [ "$round" -eq 1 ] && [ -f "$dir/tiltdem.log" ]; then
    read_tiltdem_log # --lammps-only: the rate of the earlier tiltdem run, if any
  fi
  [ "$round" -gt 1 ] || write_lammps_input
  run_lammps "$round"
  tiltdem_rates+=("$tiltdem_rate")
  lmp_rates+=("$lmp_rate")
done

# ---- table -----------------------------------------------------------------------------------
version=$(head -n 1 "$dir/log.lammps")
dt=$(awk '$1 == "timestep" { print $2 }' "$dir/in.contact")
skin=$(awk '$1 == "neighbor" { print $2 }' "$dir/in.contact")
echo
echo "$lmp_atoms spheres, $steps steps, dt = $dt s, skin = $skin m; $version; load before: $load"
[ "$model" = dry ] || [ -z "$tiltdem_rate" ] || echo "(tiltdem ran the $model model; LAMMPS the dry law)"
printf '%-6s %-10s %-14s %18s\n' round code "threads/ranks" "particle-steps/s"
for ((k = 0; k < repeat; k++)); do
  if [ -n "$tiltdem_rate" ]; then
    printf '%-6s %-10s %-14s %18s\n' "$((k + 1))" tiltdem "$threads" "${tiltdem_rates[k]}"
  fi
  printf '%-6s %-10s %-14s %18s\n' "$((k + 1))" LAMMPS "$lmp_procs" "${lmp_rates[k]}"
done
if [ -n "$tiltdem_rate" ]; then
  awk -v t="${tiltdem_rates[*]}" -v l="${lmp_rates[*]}" '
  function sort(x, k,    q, p, y) {  # insertion sort of x[1..k]
    for (q = 2; q <= k; q++)
      for (p = q; p > 1 && x[p - 1] > x[p]; p--) { y = x[p]; x[p] = x[p - 1]; x[p - 1] = y }
  }
  function median(x, k) {  # of a sorted x[1..k]
    return (k % 2) ? x[(k + 1) / 2] : (x[k / 2] + x[k / 2 + 1]) / 2
  }
  BEGIN {
    k = split(t, a, " "); split(l, b, " ")
    for (q = 1; q <= k; q++) { a[q] += 0; b[q] += 0; r[q] = a[q] / b[q] }  # (numbers, not strings)
    sort(a, k); sort(b, k); sort(r, k)
    s = ""
    for (q = 1; q <= k; q++) s = s sprintf(" %.2f", r[q])
    printf "best tiltdem %.4g, best LAMMPS %.4g: %.2f\n", a[k], b[k], a[k] / b[k]
    printf "median tiltdem %.4g, median LAMMPS %.4g\n", median(a, k), median(b, k)
    printf "ratios per round, sorted:%s\n", s
    printf "ratio tiltdem/LAMMPS: %.2f (median of %d rounds)\n", median(r, k), k
  }'
fi
echo "files: $dir"
