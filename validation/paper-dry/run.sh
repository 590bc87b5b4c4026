#!/usr/bin/env bash
# The paper-dry validation runs (docs/validation.md): three seeds of `tiltdem run paper-dry`, each
# ~7 h on one core of an AVX-512 development machine (~14 h on two cores of one without), so they
# span several sessions. Their
# checkpoints travel in this folder (git), and every session continues them:
#
#   validation/paper-dry/run.sh start K...   continue seeds K (THREADS each, niced, in the
#                                            background) in runs/paper-dry/seedK, from the local
#                                            checkpoint or, on a fresh machine, from this folder's
#   validation/paper-dry/run.sh stop K...    stop seeds K (SIGTERM: they checkpoint and exit),
#                                            to start them again later, e.g. with other THREADS
#   validation/paper-dry/run.sh save         stop the running seeds (SIGTERM: they checkpoint and
#                                            exit) and copy each seed's checkpoint, log and small
#                                            result files here, to commit
#   validation/paper-dry/run.sh status       angle, events and checkpoint time of each seed
#   validation/paper-dry/run.sh table        the committed seeds' first avalanche (theta_m,
#                                            theta_r) and their mean, as a Markdown table for
#                                            docs/validation.md
#   validation/paper-dry/run.sh table F      the same with the events detected again at onset
#                                            speed F v1 (`tiltdem events`, default F = 10)
#
# THREADS (default 1) sets the threads of each started seed: a lone seed on a 2-core machine runs
# ~1.9x faster with THREADS=2, and the results do not depend on the thread count.
# TILTDEM (default build/tiltdem) must produce the same bits as the build that began the runs:
# the regression tests guard the trajectory; a change that moves it means starting over.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
exe=${TILTDEM:-$root/build/tiltdem}
threads=${THREADS:-1}
runs=$root/runs/paper-dry

start() {
  for k in "$@"; do
    local d=$runs/seed$k
    if pgrep -f "run paper-dry --set run.seed=$k " >/dev/null; then
      echo "seed $k: already running (left running by an earlier session?); not started twice"
      continue
    fi
    mkdir -p "$d/checkpoints"
    if [ ! -f "$d/checkpoints/checkpoint.h5" ] && [ -f "$here/seed$k/checkpoint.h5" ]; then
      cp "$here/seed$k/checkpoint.h5" "$d/checkpoints/checkpoint.h5"
      [ -f "$here/seed$k/log.txt" ] && cp "$here/seed$k/log.txt" "$d/log.txt"
    fi
    # (neighbor.skin: these runs began with 0.1, the default until session 20; a checkpoint
    # resumes only with the configuration it was written with)
    local args=(run paper-dry --set run.seed="$k" --set neighbor.skin=0.1 --threads "$threads"
                -o "$d" --resume)
    echo "seed $k: $exe ${args[*]}"
    (nohup nice -n 19 "$exe" "${args[@]}" >"$runs/seed$k.out" 2>&1 &)
  done
}

# SIGTERM to the runs whose command line matches $1 (they checkpoint and exit; paused ones are
# woken first), and wait until they are gone.
terminate() {
  local pids
  pids=$(pgrep -f "$1" || true)
  [ -n "$pids" ] || return 1
  kill -CONT $pids 2>/dev/null || true
  kill -TERM $pids
  while pgrep -f "$1" >/dev/null; do sleep 1; done
}

stop() {
  for k in "$@"; do
    if terminate "run paper-dry --set run.seed=$k "; then
      echo "seed $k: stopped (checkpoint written)"
    else
      echo "seed $k: not running"
    fi
  done
}

save() {
  terminate "run paper-dry --set run.seed=" || true
  for d in "$runs"/seed*/; do
    local k
    k=$(basename "$d")
    [ -f "$d/checkpoints/checkpoint.h5" ] || continue
    mkdir -p "$here/$k"
    cp "$d/checkpoints/checkpoint.h5" "$here/$k/checkpoint.h5"
    for f in log.txt summary.json events.csv timeseries.csv config.toml; do
      [ -f "$d/$f" ] && cp "$d/$f" "$here/$k/$f"
    done
    echo "saved $k"
  done
}

status() {
  for d in "$runs"/seed*/checkpoints "$here"/seed*; do
    local cp=$d/checkpoint.h5 ev
    [ -f "$cp" ] || continue
    ev=$(dirname "$cp")/events.csv
    [ -f "$ev" ] || ev=$(dirname "$(dirname "$cp")")/events.csv
    printf '%s: alpha %s deg, checkpoint of %s; %s precursors, %s avalanches\n' "$cp" \
      "$(h5dump -a /protocol/alpha "$cp" 2>/dev/null | sed -n 's/^ *(0): //p')" \
      "$(date -r "$cp" '+%F %H:%M')" \
      "$(grep -c '^precursor' "$ev" 2>/dev/null || true)" \
      "$(grep -c '^avalanche' "$ev" 2>/dev/null || true)"
  done
}

table() {
  /usr/bin/python3 - "$here" "$exe" "${1:-}" <<'PY'
import csv, io, json, pathlib, statistics, subprocess, sys
here, exe, factor = pathlib.Path(sys.argv[1]), sys.argv[2], sys.argv[3]
rows, tm, tr = [], [], []
for d in sorted(here.glob("seed*")):
    f = d / "summary.json"
    if not f.exists():
        continue
    s = json.loads(f.read_text())
    if factor:  # the events again with another onset speed (tiltdem events, docs/measurements.md)
        out = subprocess.run([exe, "events", str(d), "--set",
                              "measure.onset_velocity_factor=" + factor],
                             check=True, capture_output=True, text=True).stdout
        ev = list(csv.DictReader(io.StringIO(out)))
        av = [{"finished": r["finished"] == "1", "theta_m_deg": float(r["theta_m_deg"]),
               "theta_r_deg": float(r["theta_r_deg"]), "delta_theta_deg": float(r["delta_theta_deg"]),
               "alpha_onset_deg": float(r["alpha_start_deg"])} for r in ev if r["type"] == "avalanche"]
        n_prec = len(ev) - len(av)
    else:
        av, n_prec = s["avalanches"], s["n_precursors"]
    a = av[0] if av else None
    if a and a["finished"]:
        tm.append(a["theta_m_deg"]); tr.append(a["theta_r_deg"])
    cell = lambda k: "%.2f" % a[k] if a and a.get(k) is not None else "-"
    rows.append("| %s | %s | %s | %s | %s | %s | %d | %d | %.2f |" % (
        s["seed"], "yes" if s["complete"] else "no", cell("theta_m_deg"), cell("theta_r_deg"),
        cell("delta_theta_deg"), cell("alpha_onset_deg"), len(av), n_prec,
        s["final_alpha_deg"]))
if factor:
    print("onset at mean speed > %s v1 (measure.onset_velocity_factor = %s):\n" % (factor, factor))
print("| seed | run complete | θ_m [°] | θ_r [°] | Δθ [°] | α at onset [°] | avalanches | precursors | α reached [°] |")
print("|---|---|---|---|---|---|---|---|---|")
print("\n".join(rows))
if len(tm) >= 2:
    print("\nfirst avalanche over %d seeds: θ_m = %.2f ± %.2f°, θ_r = %.2f ± %.2f° (mean ± standard deviation)"
          % (len(tm), statistics.mean(tm), statistics.stdev(tm), statistics.mean(tr), statistics.stdev(tr)))
PY
}

case "${1:-}" in
  start) shift; start "$@" ;;
  stop) shift; stop "$@" ;;
  save) save ;;
  status) status ;;
  table) shift; table "$@" ;;
  *) sed -n '2,23p' "$0" | sed 's/^# \{0,1\}//'; exit 2 ;;
esac
