#!/usr/bin/env bash
# Time-stepping throughput of tiltdem and of LAMMPS on the same settled packing, same law, same
# dt, skin and walls (SPEC §7). See docs/lammps.md.
#
#   bench/compare_lammps.sh [--n 16000] [--steps 2000] [--threads 1] [--dir DIR]
#                           [--model dry|capillary] [--packing-cache FILE]
#                           [--tiltdem build/tiltdem] [--lmp lmp] [--lammps-only]
#
# tiltdem writes the packing it benchmarks (DIR/packing.data) and the LAMMPS lines of its contact
# law (DIR/in.contact); this script adds DIR/in.bench and runs LAMMPS on it. --threads T runs
# tiltdem with T threads and LAMMPS with T MPI ranks (this Debian LAMMPS has no OPENMP package).
# --model is the tiltdem side's contact model (LAMMPS always runs the dry law: it has no
# capillary law). --packing-cache FILE is passed to tiltdem bench (reuses a settled packing).
# --lammps-only reuses DIR/packing.data and DIR/in.contact (and DIR/tiltdem.log if present)
# without running tiltdem. Builds nothing.
set -euo pipefail

n=16000
steps=2000
threads=1
dir=""
tiltdem=build/tiltdem
lmp=${LMP:-lmp}
lammps_only=0
model=dry
cache=""

die() {
  echo "compare_lammps: $*" >&2
  exit 1
}
usage() {
  sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'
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
    --dir) need_value "$@"; dir=$2; shift 2 ;;
    --tiltdem) need_value "$@"; tiltdem=$2; shift 2 ;;
    --lmp) need_value "$@"; lmp=$2; shift 2 ;;
    --model) need_value "$@"; model=$2; shift 2 ;;
    --packing-cache) need_value "$@"; cache=$2; shift 2 ;;
    --lammps-only) lammps_only=1; shift ;;
    -h | --help) usage 0 ;;
    *) echo "compare_lammps: unknown argument '$1'" >&2; usage 2 ;;
  esac
done
case "$model" in dry | capillary) ;; *) die "--model must be dry or capillary, got '$model'" ;; esac
for v in n steps threads; do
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
tiltdem_rate=""
if [ "$lammps_only" -eq 0 ]; then
  [ -x "$tiltdem" ] ||
    die "'$tiltdem' not found or not executable: build it first" \
      "(cmake -S . -B build -G Ninja && ninja -C build tiltdem)"
  extra=()
  [ -z "$cache" ] || extra+=(--packing-cache "$cache")
  echo "compare_lammps: running tiltdem bench --n $n --steps $steps --threads $threads" \
    "--model $model ${extra[*]}" >&2
  if ! "$tiltdem" bench --n "$n" --steps "$steps" --threads "$threads" --model "$model" \
    "${extra[@]}" --export-lammps "$dir" >"$dir/tiltdem.log" 2>&1; then
    cat "$dir/tiltdem.log" >&2
    die "tiltdem bench failed (log: $dir/tiltdem.log)"
  fi
fi
if [ -f "$dir/tiltdem.log" ]; then
  line=$(grep -E '^tiltdem: [0-9]+ particles, [0-9]+ steps, [0-9.eE+-]+ particle-steps/s' \
    "$dir/tiltdem.log" | tail -n 1 || true)
  if [ -z "$line" ]; then
    tail -n 20 "$dir/tiltdem.log" >&2
    die "no line 'tiltdem: N particles, S steps, X particle-steps/s' in $dir/tiltdem.log"
  fi
  tiltdem_n=$(sed -E 's/^tiltdem: ([0-9]+) particles.*/\1/' <<<"$line")
  tiltdem_rate=$(sed -E 's/.* ([0-9.eE+-]+) particle-steps\/s.*/\1/' <<<"$line")
fi
for f in packing.data in.contact; do
  [ -s "$dir/$f" ] || die "$dir/$f is missing or empty (tiltdem bench --export-lammps writes it)"
done

# ---- LAMMPS ----------------------------------------------------------------------------------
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

echo "compare_lammps: running LAMMPS ($lmp_path, $ranks rank(s)) in $dir" >&2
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
if [ -n "$tiltdem_rate" ] && [ "$lmp_atoms" -ne "$tiltdem_n" ]; then
  die "LAMMPS ended with $lmp_atoms atoms, tiltdem benchmarked $tiltdem_n"
fi
lmp_rate=$(awk -v n="$lmp_atoms" -v s="$lmp_steps" -v t="$lmp_time" \
  'BEGIN { printf "%.6g", n * s / t }')

# ---- table -----------------------------------------------------------------------------------
version=$(head -n 1 "$dir/log.lammps")
dt=$(awk '$1 == "timestep" { print $2 }' "$dir/in.contact")
skin=$(awk '$1 == "neighbor" { print $2 }' "$dir/in.contact")
echo
echo "$lmp_atoms spheres, $steps steps, dt = $dt s, skin = $skin m; $version; load before: $load"
printf '%-10s %-14s %18s\n' code "threads/ranks" "particle-steps/s"
if [ -n "$tiltdem_rate" ]; then
  printf '%-10s %-14s %18s\n' "tiltdem" "$threads" "$tiltdem_rate"
  [ "$model" = dry ] || echo "(tiltdem ran the $model model; LAMMPS the dry law)"
fi
printf '%-10s %-14s %18s\n' LAMMPS "$lmp_procs" "$lmp_rate"
if [ -n "$tiltdem_rate" ]; then
  awk -v a="$tiltdem_rate" -v b="$lmp_rate" 'BEGIN { printf "ratio tiltdem/LAMMPS: %.2f\n", a / b }'
fi
echo "files: $dir"
