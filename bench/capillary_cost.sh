#!/usr/bin/env bash
# Throughput of `tiltdem bench --model capillary` relative to `--model dry` on the same packing
# (issue #5: >= 0.8). The two runs alternate, `--reps` times each, and the ratio of each
# back-to-back pair is printed with the median: single timings on a shared machine vary by
# +-25 %, pairs much less. See docs/performance.md.
#
#   bench/capillary_cost.sh [--n 16000] [--steps 4000] [--threads 1] [--reps 5]
#                           [--packing-cache FILE] [--tiltdem build/tiltdem]
set -euo pipefail

n=16000
steps=4000
threads=1
reps=5
cache=""
tiltdem=build/tiltdem

die() {
  echo "capillary_cost: $*" >&2
  exit 1
}
while [ $# -gt 0 ]; do
  case "$1" in
    --n | --steps | --threads | --reps | --packing-cache | --tiltdem)
      [ $# -ge 2 ] && [ -n "$2" ] || die "option $1 needs a value"
      case "$1" in
        --n) n=$2 ;;
        --steps) steps=$2 ;;
        --threads) threads=$2 ;;
        --reps) reps=$2 ;;
        --packing-cache) cache=$2 ;;
        --tiltdem) tiltdem=$2 ;;
      esac
      shift 2
      ;;
    -h | --help)
      sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'
      exit 0
      ;;
    *) die "unknown argument '$1' (see --help)" ;;
  esac
done
for v in n steps threads reps; do
  [[ ${!v} =~ ^[1-9][0-9]*$ ]] || die "--$v must be a positive integer, got '${!v}'"
done
[ -x "$tiltdem" ] || die "$tiltdem not found: build first (scripts/demo.sh or cmake --build build)"
[ -n "$cache" ] || cache=$(mktemp -u /tmp/capillary_cost.XXXXXX.h5)

rate() {
  "$tiltdem" bench --n "$n" --steps "$steps" --threads "$threads" --model "$1" \
    --packing-cache "$cache" | sed -n 's/.* \([0-9.e+]*\) particle-steps\/s$/\1/p'
}

rate dry >/dev/null  # writes the packing cache if missing (not timed)
ratios=()
printf '%-4s %14s %14s %8s\n' rep "dry [p-s/s]" "capillary" ratio
for r in $(seq 1 "$reps"); do
  d=$(rate dry)
  c=$(rate capillary)
  q=$(awk -v c="$c" -v d="$d" 'BEGIN { printf "%.3f", c / d }')
  ratios+=("$q")
  printf '%-4s %14s %14s %8s\n' "$r" "$d" "$c" "$q"
done
median=$(printf '%s\n' "${ratios[@]}" | sort -g | awk '{ a[NR] = $1 } END {
  if (NR % 2) print a[(NR + 1) / 2]; else printf "%.3f\n", (a[NR / 2] + a[NR / 2 + 1]) / 2 }')
echo "capillary / dry, median of $reps pairs: $median (N = $n, $threads thread(s), $steps steps)"
