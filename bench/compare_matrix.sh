#!/usr/bin/env bash
# Every case of the SPEC §7 comparison in one run, one table: N = 16 000 and N = 10^6 (8 x 8
# copies of a settled 16 000-sphere packing), dry and capillary model A (tiltdem; LAMMPS always
# runs the dry law), 1 and 2 threads / MPI ranks, each case with bench/compare_lammps.sh
# (--repeat rounds, the codes alternating), then the two-thread speed-up of tiltdem per N and
# model (median of the two-thread rounds over the median of the one-thread rounds), the dry
# speed-up again from --repeat interleaved pairs (tiltdem one thread, then two, a minute apart at
# most: a virtual machine's vCPUs move between host cores, and with them the cost of sharing a
# cache line, which tiltdem bench prints as the core-to-core round trip of each two-thread run),
# and whether this run met each SPEC §7 target whose cases it ran.
#
#   bench/compare_matrix.sh [--repeat 3] [--sizes "16000 1024000"] [--models "dry capillary"]
#                           [--threads "1 2"] [--steps-small 2000] [--steps-large 100]
#                           [--packing-cache FILE] [--dir DIR] [--tiltdem build/tiltdem]
#                           [--lmp lmp]
#
# --steps-small: steps timed at N = 16 000; --steps-large: at every larger N. --packing-cache FILE:
# the settled 16 000-sphere packing every size starts from (written by the first case if
# missing; default DIR/packing16k.h5). Each case's files are in DIR/N-model-Tt/.
# The whole matrix takes about 15 minutes on a 2-core machine (most of it the 10^6 cases).
# Builds nothing; run it on an otherwise idle machine (ratios, not single timings, compare).
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
repeat=3
sizes="16000 1024000"
models="dry capillary"
thread_list="1 2"
steps_small=2000
steps_large=100
cache=""
dir=""
tiltdem=build/tiltdem
lmp=${LMP:-lmp}

die() {
  echo "compare_matrix: $*" >&2
  exit 1
}
usage() {
  sed -n '2,21p' "$0" | sed 's/^# \{0,1\}//'
  exit "${1:-0}"
}
need_value() {
  if [ $# -lt 2 ] || [ -z "$2" ]; then die "option $1 needs a value (see --help)"; fi
}
while [ $# -gt 0 ]; do
  case "$1" in
    --repeat) need_value "$@"; repeat=$2; shift 2 ;;
    --sizes) need_value "$@"; sizes=$2; shift 2 ;;
    --models) need_value "$@"; models=$2; shift 2 ;;
    --threads) need_value "$@"; thread_list=$2; shift 2 ;;
    --steps-small) need_value "$@"; steps_small=$2; shift 2 ;;
    --steps-large) need_value "$@"; steps_large=$2; shift 2 ;;
    --packing-cache) need_value "$@"; cache=$2; shift 2 ;;
    --dir) need_value "$@"; dir=$2; shift 2 ;;
    --tiltdem) need_value "$@"; tiltdem=$2; shift 2 ;;
    --lmp) need_value "$@"; lmp=$2; shift 2 ;;
    -h | --help) usage 0 ;;
    *) echo "compare_matrix: unknown argument '$1'" >&2; usage 2 ;;
  esac
done
for v in repeat steps_small steps_large; do
  [[ ${!v} =~ ^[1-9][0-9]*$ ]] || die "--${v//_/-} must be a positive integer, got '${!v}'"
done
# The tile of a size: N = 16 000 tile^2.
tile_of() {
  awk -v n="$1" 'BEGIN { q = n / 16000; t = int(sqrt(q) + 0.5); print (t * t * 16000 == n) ? t : 0 }'
}
for n in $sizes; do
  [[ $n =~ ^[1-9][0-9]*$ ]] && [ "$(tile_of "$n")" -gt 0 ] ||
    die "--sizes: '$n' is not 16000 times a square (16000, 64000, 144000, ..., 1024000)"
done
for m in $models; do
  case "$m" in dry | capillary) ;; *) die "--models: '$m' is not dry or capillary" ;; esac
done
for t in $thread_list; do
  [[ $t =~ ^[1-9][0-9]*$ ]] || die "--threads: '$t' is not a positive integer"
done

[ -n "$dir" ] || dir=$(mktemp -d "${TMPDIR:-/tmp}/compare_matrix.XXXXXX")
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
[ -n "$cache" ] || cache="$dir/packing16k.h5"

# One case: its output in DIR/case/compare.txt; its medians and ratio in the arrays below.
rows=()
declare -A median_tiltdem ratio_of
run_case() {
  local n=$1 model=$2 threads=$3 tile steps sub out ratio mt ml spread
  tile=$(tile_of "$n")
  if [ "$n" -eq 16000 ]; then steps=$steps_small; else steps=$steps_large; fi
  sub="$dir/$n-$model-${threads}t"
  out="$sub/compare.txt"
  echo "compare_matrix: N = $n, $model, $threads thread(s): $out" >&2
  mkdir -p "$sub"
  "$here/compare_lammps.sh" --n "$n" --tile "$tile" --steps "$steps" --threads "$threads" \
    --repeat "$repeat" --model "$model" --packing-cache "$cache" --dir "$sub" \
    --tiltdem "$tiltdem" --lmp "$lmp" >"$out" 2>"$sub/compare.err" ||
    { cat "$sub/compare.err" >&2; die "case N = $n, $model, $threads thread(s) failed"; }
  ratio=$(sed -nE 's/^ratio tiltdem\/LAMMPS: ([0-9.]+) .*/\1/p' "$out")
  read -r mt ml < <(sed -nE 's/^median tiltdem ([^,]+), median LAMMPS (.+)$/\1 \2/p' "$out")
  [ -n "$ratio" ] && [ -n "$mt" ] || die "no ratio in $out"
  spread=$(sed -nE 's/^ratios per round, sorted: (.*)$/\1/p' "$out" |
    awk '{ print ($1 == $NF) ? $1 : $1 "-" $NF }')
  median_tiltdem["$n $model $threads"]=$mt
  ratio_of["$n $model $threads"]=$ratio
  rows+=("$(printf '| %s | %s | %s | %s | %s | **%s** (%s) |' "$n" "$model" "$threads" "$mt" \
    "$ml" "$ratio" "$spread")")
}
# "met" or "not met": value >= target.
verdict() {
  awk -v v="$1" -v t="$2" 'BEGIN { print (v + 0 >= t + 0) ? "met" : "not met" }'
}
for n in $sizes; do
  for model in $models; do
    for threads in $thread_list; do run_case "$n" "$model" "$threads"; done
  done
done

echo
echo "tiltdem: $("$tiltdem" --version 2>/dev/null | head -n 1 || echo "$tiltdem"); $(nproc) CPUs;" \
  "$(grep -m 1 'model name' /proc/cpuinfo | sed 's/.*: //')," \
  "$(grep -q -w avx512f /proc/cpuinfo && echo with || echo without) AVX-512" \
  "(the fill's 8-wide path needs it); $(date -u '+%Y-%m-%d %H:%M UTC')"
echo "median particle-steps/s of $repeat rounds each (codes alternating); ratio = median of the" \
  "per-round ratios (LAMMPS runs the dry law in the capillary cases)"
echo
echo "| N | model | threads / ranks | tiltdem | LAMMPS | tiltdem / LAMMPS (per-round range) |"
echo "|---|---|---|---|---|---|"
printf '%s\n' "${rows[@]}"
echo
for n in $sizes; do
  for model in $models; do
    one=${median_tiltdem["$n $model 1"]:-}
    two=${median_tiltdem["$n $model 2"]:-}
    [ -n "$one" ] && [ -n "$two" ] || continue
    speedup=$(awk -v a="$one" -v b="$two" 'BEGIN { printf "%.2f", b / a }')
    echo "tiltdem 2 threads / 1 thread, N = $n, $model: $speedup" \
      "(SPEC §7 target >= 1.8: $(verdict "$speedup" 1.8))"
  done
done
# The dry speed-up from interleaved pairs (one thread, then two), with each pair's round trip.
speedup_pairs() {
  local n=$1 tile steps sub r t rate rt line
  tile=$(tile_of "$n")
  if [ "$n" -eq 16000 ]; then steps=$steps_small; else steps=$steps_large; fi
  sub="$dir/$n-dry-speedup"
  mkdir -p "$sub"
  local ratios=() trips=()
  for r in $(seq "$repeat"); do
    local -A rate_of=()
    for t in 1 2; do
      "$tiltdem" bench --n "$n" --tile "$tile" --steps "$steps" --threads "$t" --model dry \
        --packing-cache "$cache" >"$sub/round$r-${t}t.log" 2>&1 ||
        die "tiltdem bench failed (log: $sub/round$r-${t}t.log)"
      line=$(grep -E '^tiltdem: [0-9]+ particles, [0-9]+ steps, [0-9.eE+-]+ particle-steps/s' \
        "$sub/round$r-${t}t.log") || die "no rate in $sub/round$r-${t}t.log"
      rate_of[$t]=$(sed -E 's/.* ([0-9.eE+-]+) particle-steps\/s.*/\1/' <<<"$line")
    done
    rt=$(sed -nE 's/^  core-to-core round trip ([0-9]+) ns.*/\1/p' "$sub/round$r-2t.log")
    ratios+=("$(awk -v a="${rate_of[1]}" -v b="${rate_of[2]}" 'BEGIN { printf "%.3f", b / a }')")
    trips+=("${rt:-?}")
    echo "  round $r: one thread ${rate_of[1]}, two ${rate_of[2]}: ${ratios[-1]}" \
      "(round trip ${rt:-?} ns)" >>"$sub/pairs.txt"
  done
  local med
  med=$(printf '%s\n' "${ratios[@]}" | sort -g |
    awk '{ v[NR] = $1 } END { printf "%.2f", (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }')
  echo "tiltdem 2 threads / 1 thread, N = $n, dry, $repeat interleaved pairs: $med" \
    "(per pair $(printf '%s\n' "${ratios[@]}" | sort -g | paste -sd ' '); core-to-core round" \
    "trips $(printf '%s\n' "${trips[@]}" | paste -sd ' ') ns; SPEC §7 target >= 1.8:" \
    "$(verdict "$med" 1.8))"
}
has_word() { [[ " $1 " == *" $2 "* ]]; }
if has_word "$thread_list" 1 && has_word "$thread_list" 2 && has_word "$models" dry; then
  for n in $sizes; do speedup_pairs "$n"; done
fi
# The SPEC §7 ratio targets (one thread, N = 16 000), where the matrix has their cases.
if [ -n "${ratio_of["16000 dry 1"]:-}" ]; then
  r=${ratio_of["16000 dry 1"]}
  echo "dry, N = 16000, 1 thread: $r x LAMMPS (SPEC §7 target >= 3: $(verdict "$r" 3))"
fi
if [ -n "${ratio_of["16000 capillary 1"]:-}" ]; then
  r=${ratio_of["16000 capillary 1"]}
  echo "capillary A, N = 16000, 1 thread: $r x LAMMPS dry (SPEC §7 target >= 2.5:" \
    "$(verdict "$r" 2.5))"
fi
echo "files: $dir"
