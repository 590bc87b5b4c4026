#!/usr/bin/python3
"""Check the figures that `tiltdem plot DIR` (tools/tiltdem_plot.py) wrote under DIR/figures/.

For every PNG: valid PNG signature, IHDR chunk, IEND at the end, size at least 400 x 300 pixels,
and a CSV file with the same stem. For every CSV: its columns equal the data of the run (or of
the sweep's runs) they were plotted from -- re-read here from timeseries.csv, events.csv,
ejected.csv, summary.json, sweep.json and the .vtp snapshots with readers independent of
tiltdem_plot.py. The figures the data call for must all be present.

Usage:
  check_plot_outputs.py DIR [--quiet]

DIR is a run directory or a sweep directory (for a sweep, runs/<name>/figures/ are checked too
where they exist). Exit status 0 when everything checks, 1 when something does not (each
problem is printed), 2 on bad usage or when DIR has no figures/ directory.

Only the Python standard library and numpy are used.
"""

import argparse
import csv
import json
import math
import os
import re
import struct
import sys

import numpy as np

MIN_W, MIN_H = 400, 300
REL_TOL = 1e-9

TS_STEMS = {"slope_vs_tilt", "dbeta_velocity_vs_tilt", "kinetic_energy_vs_tilt",
            "displacement_vs_tilt", "active_contacts_vs_tilt", "velocity_classes_vs_tilt",
            "overview_vs_tilt", "ejected_vs_moved"}
SWEEP_OVERLAYS = {"sweep_slope_vs_tilt", "sweep_kinetic_energy_vs_tilt",
                  "sweep_displacement_vs_tilt", "sweep_active_contacts_vs_tilt",
                  "sweep_ejected_vs_tilt", "sweep_ejected_vs_moved"}
T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
        2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
        2.060, 2.056, 2.052, 2.048, 2.045, 2.042]


class Checker:
    def __init__(self, quiet=False):
        self.problems = []
        self.checked = 0
        self.quiet = quiet

    def fail(self, where, msg):
        self.problems.append("%s: %s" % (where, msg))

    def ok(self, msg):
        self.checked += 1
        if not self.quiet:
            print("ok   " + msg)


# ------------------------------------------------------------------------------------------
# Independent readers


def parse_float(s):
    s = s.strip()
    if not s:
        return math.nan
    try:
        return float(s)
    except ValueError:
        return math.nan


def load_csv(path):
    """(header, {column: [str]}) or None when the file is absent."""
    if not os.path.isfile(path):
        return None
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    rows = [r for r in rows if r]
    if not rows:
        return [], {}
    header = [h.strip() for h in rows[0]]
    cols = {h: [] for h in header}
    for r in rows[1:]:
        for i, h in enumerate(header):
            cols[h].append(r[i] if i < len(r) else "")
    return header, cols


def nums(strings):
    return [parse_float(s) for s in strings]


def same(a, b):
    if math.isnan(a) and math.isnan(b):
        return True
    if math.isnan(a) or math.isnan(b):
        return False
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= REL_TOL * max(1.0, abs(a), abs(b))


def compare(chk, where, name, got, want):
    """got, want: lists of float. Reports the first mismatch."""
    if len(got) != len(want):
        chk.fail(where, "column %s has %d rows, the data have %d" % (name, len(got), len(want)))
        return False
    for i, (g, w) in enumerate(zip(got, want)):
        if not same(g, w):
            chk.fail(where, "column %s row %d is %r, the data say %r" % (name, i + 1, g, w))
            return False
    return True


def check_png(chk, path):
    where = path
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        chk.fail(where, "not a PNG file (bad signature)")
        return
    if len(data) < 33 or data[12:16] != b"IHDR":
        chk.fail(where, "PNG without an IHDR chunk")
        return
    w, h = struct.unpack(">II", data[16:24])
    if w < MIN_W or h < MIN_H:
        chk.fail(where, "image is %d x %d pixels, smaller than %d x %d" % (w, h, MIN_W, MIN_H))
        return
    if data[-12:-8] != b"\x00\x00\x00\x00" or data[-8:-4] != b"IEND":
        chk.fail(where, "PNG is truncated (no IEND chunk at the end)")
        return
    chk.ok("%s is a %d x %d PNG" % (where, w, h))


def read_vtp_arrays(path):
    """Minimal reader of tiltdem's .vtp: raw appended binary, UInt64 headers, Float64."""
    with open(path, "rb") as f:
        data = f.read()
    a = data.find(b"<AppendedData")
    head = data[:a].decode("ascii", "replace")
    blob = data.index(b"_", a) + 1
    little = 'byte_order="LittleEndian"' in head
    hdr = ("<" if little else ">") + ("Q" if 'header_type="UInt64"' in head else "I")
    hsz = struct.calcsize(hdr)
    n = int(re.search(r'NumberOfPoints="(\d+)"', head).group(1))
    arrays = {}
    points_at = head.find("<Points>")
    for m in re.finditer(r"<DataArray([^>]*)/>", head):
        attrs = dict(re.findall(r'(\w+)="([^"]*)"', m.group(1)))
        if attrs.get("type") != "Float64" or attrs.get("format") != "appended":
            raise ValueError("unexpected DataArray %r" % attrs)
        off = blob + int(attrs["offset"])
        (nbytes,) = struct.unpack(hdr, data[off:off + hsz])
        vals = np.frombuffer(data[off + hsz:off + hsz + nbytes],
                             dtype=("<" if little else ">") + "f8")
        comps = int(attrs.get("NumberOfComponents", "1"))
        if vals.size != n * comps:
            raise ValueError("array %s has %d values for %d points" % (
                attrs.get("Name"), vals.size, n))
        name = "Points" if m.start() > points_at >= 0 else attrs["Name"]
        arrays[name] = vals.reshape(n, comps) if comps > 1 else vals
    return n, arrays


# ------------------------------------------------------------------------------------------
# Run figures


def event_rows(cols, kind):
    if not cols or "type" not in cols:
        return []
    idx = [i for i, t in enumerate(cols["type"]) if t.strip() == kind]
    return [{h: v[i] for h, v in cols.items()} for i in idx]


def avalanche_table(run_dir):
    """Rows (index, finished, alpha_on, theta_m, beta_m, alpha_stop, theta_r, beta_r)."""
    ev = load_csv(os.path.join(run_dir, "events.csv"))
    rows = []
    if ev is not None and "type" in ev[1]:
        for r in event_rows(ev[1], "avalanche"):
            on, tm = parse_float(r["alpha_start_deg"]), parse_float(r["theta_m_deg"])
            st, tr = parse_float(r["alpha_end_deg"]), parse_float(r["theta_r_deg"])
            fin = r["finished"].strip().lower()
            fin = 1.0 if fin in ("1", "true") else (0.0 if fin in ("0", "false") else
                                                   parse_float(fin))
            rows.append([parse_float(r["index"]), fin, on, tm, on - tm, st, tr, st - tr])
        return rows
    summ = load_json(os.path.join(run_dir, "summary.json")) or {}
    for k, a in enumerate(summ.get("avalanches") or []):
        def g(key):
            v = a.get(key)
            return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) \
                else math.nan
        fin = 1.0 if a.get("finished", True) else 0.0
        rows.append([g("index") if "index" in a else float(k), fin, g("alpha_onset_deg"),
                     g("theta_m_deg"), g("alpha_onset_deg") - g("theta_m_deg"),
                     g("alpha_stop_deg"), g("theta_r_deg"),
                     g("alpha_stop_deg") - g("theta_r_deg")])
    return rows


AV_HEADER = ["index", "finished", "alpha_onset_deg", "theta_m_deg", "beta_m_deg",
             "alpha_stop_deg", "theta_r_deg", "beta_r_deg"]


def load_json(path):
    if not os.path.isfile(path):
        return None
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def snapshot_choice(run_dir):
    """(alpha, path) of the snapshot nearest the first avalanche onset, else the last one."""
    pvd = os.path.join(run_dir, "snapshots.pvd")
    items = []
    if os.path.isfile(pvd):
        with open(pvd, encoding="utf-8") as f:
            text = f.read()
        for m in re.finditer(r"<DataSet([^>]*)>", text):
            attrs = dict(re.findall(r'(\w+)="([^"]*)"', m.group(1)))
            p = os.path.join(run_dir, attrs.get("file", ""))
            if os.path.isfile(p):
                items.append((parse_float(attrs.get("timestep", "")), p))
    if not items:
        sd = os.path.join(run_dir, "snapshots")
        if os.path.isdir(sd):
            items = [(math.nan, os.path.join(sd, f)) for f in sorted(os.listdir(sd))
                     if f.endswith(".vtp")]
    if not items:
        return None
    avs = [r for r in avalanche_table(run_dir) if not math.isnan(r[2])]
    if avs and any(not math.isnan(a) for a, _ in items):
        target = avs[0][2]
        best = min(range(len(items)), key=lambda k: abs(items[k][0] - target)
                   if not math.isnan(items[k][0]) else math.inf)
        return items[best]
    return items[-1]


def expected_run_figures(run_dir, ts):
    header, cols = ts if ts else ([], {})
    rows = len(cols.get("alpha_deg", []))
    exp = set()
    if rows and any(not math.isnan(a) for a in nums(cols["alpha_deg"])):
        def anyf(c):
            return c in cols and any(not math.isnan(v) for v in nums(cols[c]))
        if anyf("beta_deg") or anyf("theta_s_deg"):
            exp.add("slope_vs_tilt")
        if anyf("dbeta_dalpha") or anyf("mean_speed_m_s"):
            exp.add("dbeta_velocity_vs_tilt")
        if any(v > 0 for c in ("ek_J", "ek_surface_J") if c in cols for v in nums(cols[c])):
            exp.add("kinetic_energy_vs_tilt")
        if anyf("sum_displacement_m") or anyf("n_moved"):
            exp.add("displacement_vs_tilt")
        if anyf("active_contacts") or anyf("contacts") or anyf("mean_speed_m_s"):
            exp.add("active_contacts_vs_tilt")
        if anyf("n_slow") or anyf("n_medium") or anyf("n_fast"):
            exp.add("velocity_classes_vs_tilt")
        exp.add("overview_vs_tilt")
        if os.path.isfile(os.path.join(run_dir, "ejected.csv")):
            exp.add("ejected_vs_tilt")
            exp.add("ejected_vs_moved")
    if avalanche_table(run_dir):
        exp.add("successive_avalanches")
    if snapshot_choice(run_dir) is not None:
        exp.add("snapshot_velocity_classes")
    return exp


def check_run_csv(chk, run_dir, stem, fig_csv, ts):
    where = fig_csv
    header, cols = load_csv(fig_csv)
    if stem in TS_STEMS:
        if ts is None:
            chk.fail(where, "no timeseries.csv to compare with")
            return
        th, tcols = ts
        for h in header:
            if h not in tcols:
                chk.fail(where, "column %s is not a timeseries.csv column" % h)
                return
            if not compare(chk, where, h, nums(cols[h]), nums(tcols[h])):
                return
        if "alpha_deg" not in header:
            chk.fail(where, "no alpha_deg column")
            return
        chk.ok("%s: %s equal timeseries.csv" % (where, ", ".join(header)))
    elif stem == "ejected_vs_tilt":
        ej = load_csv(os.path.join(run_dir, "ejected.csv"))
        if ej is None:
            chk.fail(where, "figure without ejected.csv")
            return
        for h in ("t_s", "alpha_deg", "id"):
            if h not in cols or not compare(chk, where, h, nums(cols[h]), nums(ej[1].get(h, []))):
                if h not in cols:
                    chk.fail(where, "missing column %s" % h)
                return
        n = len(ej[1].get("t_s", []))
        if not compare(chk, where, "n_ejected_cumulative", nums(cols["n_ejected_cumulative"]),
                       [float(k + 1) for k in range(n)]):
            return
        chk.ok("%s: equals ejected.csv (%d grains)" % (where, n))
    elif stem == "successive_avalanches":
        want = avalanche_table(run_dir)
        for k, h in enumerate(AV_HEADER):
            if h not in cols:
                chk.fail(where, "missing column %s" % h)
                return
            if not compare(chk, where, h, nums(cols[h]), [r[k] for r in want]):
                return
        chk.ok("%s: equals the %d avalanches of events.csv" % (where, len(want)))
    elif stem == "snapshot_velocity_classes":
        choice = snapshot_choice(run_dir)
        if choice is None:
            chk.fail(where, "figure without snapshots")
            return
        alpha, path = choice
        n, arr = read_vtp_arrays(path)
        p = arr["Points"]
        want = {"id": arr["id"], "x_m": p[:, 0], "y_m": p[:, 1], "z_m": p[:, 2],
                "radius_m": arr["radius"], "speed_m_s": arr["speed"],
                "velocity_class": arr["velocity_class"], "alpha_deg": np.full(n, alpha)}
        for h, w in want.items():
            if h not in cols:
                chk.fail(where, "missing column %s" % h)
                return
            if not compare(chk, where, h, nums(cols[h]), [float(v) for v in w]):
                return
        chk.ok("%s: equals %s (%d spheres, alpha %s)" % (where, os.path.relpath(path, run_dir),
                                                         n, alpha))
    else:
        chk.fail(where, "no rule to check figure %s (unknown figure)" % stem)


def check_figures_dir(chk, base, expected, check_csv):
    figdir = os.path.join(base, "figures")
    if not os.path.isdir(figdir):
        chk.fail(base, "no figures/ directory")
        return
    files = sorted(os.listdir(figdir))
    pngs = {f[:-4] for f in files if f.endswith(".png")}
    csvs = {f[:-4] for f in files if f.endswith(".csv")}
    for stem in sorted(pngs):
        check_png(chk, os.path.join(figdir, stem + ".png"))
        if stem not in csvs:
            chk.fail(os.path.join(figdir, stem + ".png"), "no CSV with the same stem")
    for stem in sorted(csvs - pngs):
        chk.fail(os.path.join(figdir, stem + ".csv"), "CSV without its PNG")
    for stem in sorted(expected - pngs):
        chk.fail(figdir, "expected figure %s.png is missing" % stem)
    for stem in sorted(pngs & csvs):
        try:
            check_csv(stem, os.path.join(figdir, stem + ".csv"))
        except Exception as e:  # a malformed file: report it, keep checking
            chk.fail(os.path.join(figdir, stem + ".csv"), "%s: %s" % (type(e).__name__, e))


def check_run(chk, run_dir):
    ts = load_csv(os.path.join(run_dir, "timeseries.csv"))
    expected = expected_run_figures(run_dir, ts)
    check_figures_dir(chk, run_dir, expected,
                      lambda stem, path: check_run_csv(chk, run_dir, stem, path, ts))


# ------------------------------------------------------------------------------------------
# Sweep figures


def fmt_value(v):
    return v if isinstance(v, str) else json.dumps(v)


def sweep_runs(sweep_dir):
    meta = load_json(os.path.join(sweep_dir, "sweep.json")) or {}
    runs = []
    for r in meta.get("runs") or []:
        d = os.path.join(sweep_dir, "runs", r["name"])
        ts = load_csv(os.path.join(d, "timeseries.csv"))
        done = r.get("status") == "done" and ts is not None and \
            len(ts[1].get("alpha_deg", [])) > 0
        runs.append({"name": r["name"], "params": r.get("params") or {}, "seed": r.get("seed"),
                     "dir": d, "ts": ts, "done": done,
                     "leaving": os.path.isfile(os.path.join(d, "ejected.csv"))})
    return meta, runs


def stats(values):
    x = [v for v in values if not math.isnan(v)]
    n = len(x)
    if n == 0:
        return 0, math.nan, math.nan, math.nan
    m = sum(x) / n
    if n == 1:
        return 1, m, math.nan, math.nan
    sd = math.sqrt(sum((v - m) ** 2 for v in x) / (n - 1))
    df = n - 1
    t = T975[df - 1] if df <= 30 else (2.021 if df <= 40 else 2.000 if df <= 60 else
                                       1.980 if df <= 120 else 1.960)
    return n, m, sd, t * sd / math.sqrt(n)


def first_angles(run_dir):
    s = load_json(os.path.join(run_dir, "summary.json")) or {}

    def f(v):
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan
    out = {"theta_m_deg": f(s.get("theta_m_deg")), "theta_r_deg": f(s.get("theta_r_deg")),
           "delta_theta_deg": f(s.get("delta_theta_deg")), "beta_m_deg": math.nan,
           "beta_r_deg": math.nan}
    avs = s.get("avalanches") or []
    if avs:
        out["beta_m_deg"] = f(avs[0].get("alpha_onset_deg")) - f(avs[0].get("theta_m_deg"))
        out["beta_r_deg"] = f(avs[0].get("alpha_stop_deg")) - f(avs[0].get("theta_r_deg"))
    return out


QUANTS = ["theta_m_deg", "theta_r_deg", "delta_theta_deg", "beta_m_deg", "beta_r_deg"]


def check_sweep_csv(chk, sweep_dir, meta, runs, stem, path):
    where = path
    header, cols = load_csv(path)
    vary = meta.get("vary") or {}
    done = [r for r in runs if r["done"]]
    nrows = len(cols[header[0]]) if header else 0
    if stem in SWEEP_OVERLAYS:
        members = [r for r in done if r["leaving"]] if "ejected" in stem else done
        names = cols.get("run", [])
        got_runs = list(dict.fromkeys(names))
        if got_runs != [r["name"] for r in members]:
            chk.fail(where, "runs %s, expected the finished runs %s" % (
                got_runs, [r["name"] for r in members]))
            return
        data_cols = [h for h in header if h not in ("run", "seed") and h not in vary]
        for r in members:
            rows = [i for i, n in enumerate(names) if n == r["name"]]
            th, tcols = r["ts"]
            for k in vary:
                if k not in cols or any(cols[k][i] != fmt_value(r["params"].get(k)) for i in rows):
                    chk.fail(where, "column %s of run %s differs from sweep.json" % (k, r["name"]))
                    return
            for h in data_cols:
                if h not in tcols:
                    chk.fail(where, "column %s is not a timeseries.csv column" % h)
                    return
                if not compare(chk, where + " [%s]" % r["name"], h,
                               [parse_float(cols[h][i]) for i in rows], nums(tcols[h])):
                    return
        chk.ok("%s: %s of %d runs equal their timeseries.csv" % (where, ", ".join(data_cols),
                                                                 len(members)))
    elif stem.startswith("angles_vs_"):
        key = [k for k in vary if "angles_vs_" + re.sub(r"[^A-Za-z0-9]+", "_", k).strip("_")
               == stem]
        if not key:
            chk.fail(where, "no swept key matches %s" % stem)
            return
        key = key[0]
        others = [k for k in vary if k != key]
        seen = set()
        for i in range(nrows):
            kind, vt, grp = cols["kind"][i], cols[key][i], cols["group"][i]
            if kind == "seed":
                r = [x for x in done if x["name"] == cols["run"][i]]
                if not r:
                    chk.fail(where, "row %d: run %s is not a finished run" % (i + 1,
                                                                              cols["run"][i]))
                    return
                r = r[0]
                seen.add(r["name"])
                if fmt_value(r["params"].get(key)) != vt:
                    chk.fail(where, "row %d: %s = %s, sweep.json says %s" % (
                        i + 1, key, vt, fmt_value(r["params"].get(key))))
                    return
                want = first_angles(r["dir"])
                for q in QUANTS:
                    if not compare(chk, where + " row %d" % (i + 1), q, [parse_float(
                            cols[q][i])], [want[q]]):
                        return
            elif kind == "mean":
                sel = [x for x in done if fmt_value(x["params"].get(key)) == vt and
                       ", ".join("%s = %s" % (label_of(k), fmt_value(x["params"].get(k)))
                                 for k in others) == grp]
                angs = [first_angles(x["dir"]) for x in sel]
                for q in QUANTS:
                    n, m, sd, ci = stats([a[q] for a in angs])
                    for col, w in ((q, m), (q + "_std", sd), (q + "_ci95", ci)):
                        if not compare(chk, where + " row %d" % (i + 1), col,
                                       [parse_float(cols[col][i])], [w]):
                            return
                if not compare(chk, where + " row %d" % (i + 1), "n",
                               [parse_float(cols["n"][i])],
                               [float(stats([a["theta_m_deg"] for a in angs])[0])]):
                    return
            else:
                chk.fail(where, "row %d: unknown kind %r" % (i + 1, kind))
                return
        if seen != {r["name"] for r in done}:
            chk.fail(where, "seed rows cover %d runs, %d runs finished" % (len(seen), len(done)))
            return
        chk.ok("%s: per-run angles and mean/std/95 %% CI recomputed from summary.json" % where)
    elif stem == "sweep_successive_avalanches":
        names = cols.get("run", [])
        total = 0
        for r in done:
            rows = [i for i, n in enumerate(names) if n == r["name"]]
            want = avalanche_table(r["dir"])
            total += len(want)
            for k, h in enumerate(AV_HEADER):
                if not compare(chk, where + " [%s]" % r["name"], h,
                               [parse_float(cols[h][i]) for i in rows], [w[k] for w in want]):
                    return
        if total != nrows:
            chk.fail(where, "%d rows, the runs have %d avalanches" % (nrows, total))
            return
        chk.ok("%s: %d avalanches equal the runs' events.csv" % (where, total))
    else:
        chk.fail(where, "no rule to check figure %s (unknown figure)" % stem)


LABELS = {"capillary.humidity": "RH", "contact.friction": "μ", "contact.wall_friction": "μ_w",
          "grains.dispersion": "σ_R", "contact.kappa": "κ", "contact.stiffness": "k_n",
          "contact.restitution": "e", "tilt.rate": "Ω", "grains.count": "N",
          "grains.diameter": "D", "box.length": "L", "box.width": "W", "box.variant": "box",
          "capillary.calibration": "calibration", "capillary.model": "law",
          "capillary.strength_scale": "f-scale", "capillary.range_scale": "range",
          "run.seed": "seed"}


def label_of(key):
    return LABELS.get(key, key)


def check_sweep(chk, sweep_dir):
    meta, runs = sweep_runs(sweep_dir)
    vary = meta.get("vary") or {}
    done = [r for r in runs if r["done"]]
    expected = set()
    if done:
        expected |= {"sweep_slope_vs_tilt", "sweep_kinetic_energy_vs_tilt",
                     "sweep_displacement_vs_tilt", "sweep_active_contacts_vs_tilt"}
        if any(r["leaving"] for r in done):
            expected |= {"sweep_ejected_vs_tilt", "sweep_ejected_vs_moved"}
        if any(avalanche_table(r["dir"]) for r in done):
            expected.add("sweep_successive_avalanches")
        if any(not math.isnan(first_angles(r["dir"])["theta_m_deg"]) for r in done):
            expected |= {"angles_vs_" + re.sub(r"[^A-Za-z0-9]+", "_", k).strip("_")
                         for k in vary}
    check_figures_dir(chk, sweep_dir, expected,
                      lambda stem, path: check_sweep_csv(chk, sweep_dir, meta, runs, stem, path))
    for r in done:
        if os.path.isdir(os.path.join(r["dir"], "figures")):
            check_run(chk, r["dir"])


def main(argv):
    ap = argparse.ArgumentParser(description="Check DIR/figures written by tiltdem_plot.py.")
    ap.add_argument("dir", metavar="DIR", help="run or sweep directory")
    ap.add_argument("--quiet", action="store_true", help="print only problems and the verdict")
    try:
        a = ap.parse_args(argv)
    except SystemExit as e:
        return 2 if e.code not in (0, None) else 0
    if not os.path.isdir(os.path.join(a.dir, "figures")):
        print("check_plot_outputs: error: %s has no figures/ directory (run tiltdem plot "
              "first)" % a.dir, file=sys.stderr)
        return 2
    chk = Checker(a.quiet)
    if os.path.isfile(os.path.join(a.dir, "timeseries.csv")):
        check_run(chk, a.dir)
    elif os.path.isfile(os.path.join(a.dir, "sweep.json")):
        check_sweep(chk, a.dir)
    else:
        print("check_plot_outputs: error: %s is neither a run (timeseries.csv) nor a sweep "
              "(sweep.json)" % a.dir, file=sys.stderr)
        return 2
    for p in chk.problems:
        print("FAIL " + p)
    print("check_plot_outputs: %d checks passed, %d problems" % (chk.checked, len(chk.problems)))
    return 1 if chk.problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
