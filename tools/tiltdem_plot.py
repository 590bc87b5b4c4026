#!/usr/bin/python3
"""Figures of a tiltdem run or sweep (`tiltdem plot DIR`).

Writes PNG files under DIR/figures/ and, next to each PNG, the data plotted in it as a CSV file
with the same stem (figures/slope_vs_tilt.png + figures/slope_vs_tilt.csv). The figures mirror
those of Oger et al., Granular Matter 15:629 (2013); docs/figures.md lists them.

Usage:
  tiltdem_plot.py DIR [--runs] [--only NAME[,NAME...]] [--quiet]

DIR is either
  * a run directory (timeseries.csv, events.csv, summary.json, config.toml, optionally
    ejected.csv and snapshots.pvd + snapshots/*.vtp), or
  * a sweep directory (sweep.json and/or summary.csv, runs/<name>/ run directories).
--runs   for a sweep, also write each finished run's own figures into runs/<name>/figures/.
--only   write only the named figures (stems, e.g. slope_vs_tilt).

Exit status: 0 when every figure the data allow was written (figures whose data are missing
are skipped with a message), 1 when a figure failed unexpectedly (the others are still written),
2 when DIR is not a run or sweep directory or the arguments are wrong.

Needs only numpy and matplotlib (Agg backend); run with Debian's /usr/bin/python3.
"""

import argparse
import csv
import json
import math
import os
import re
import struct
import sys
import warnings

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import EllipseCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

try:
    import tomllib  # Python >= 3.11
except ImportError:  # pragma: no cover - older interpreters: config values are optional
    tomllib = None

FIGSIZE = (7.0, 4.5)
DPI = 120
V1_DEFAULT = 1.0e-4  # m/s, PHYSICS §8.3
CLASS_COLOURS = ("#3b6fb6", "#f2b01e", "#d62728")  # slow, medium, fast
CLASS_NAMES = ("|v| < v₁", "v₁ ≤ |v| < 2v₁", "|v| ≥ 2v₁")
ONSET_COLOUR = "#d62728"
STOP_COLOUR = "#2ca02c"
PRECURSOR_COLOUR = "#ff7f0e"

# Axis labels of well-known configuration keys (sweep parameters).
KEY_LABELS = {
    "capillary.humidity": ("relative humidity RH", "RH"),
    "contact.friction": ("friction coefficient μ", "μ"),
    "contact.wall_friction": ("wall friction coefficient μ_w", "μ_w"),
    "grains.dispersion": ("size dispersion σ_R", "σ_R"),
    "contact.kappa": ("stiffness κ = k_n D̄/(m̄ g)", "κ"),
    "contact.stiffness": ("normal stiffness k_n (N/m)", "k_n"),
    "contact.restitution": ("restitution coefficient e", "e"),
    "tilt.rate": ("tilting rate Ω (°/s)", "Ω"),
    "grains.count": ("number of grains N", "N"),
    "grains.diameter": ("grain diameter D (m)", "D"),
    "box.length": ("box length L", "L"),
    "box.width": ("box width W", "W"),
    "box.variant": ("box variant", "box"),
    "capillary.calibration": ("cohesion calibration", "calibration"),
    "capillary.model": ("capillary law", "law"),
    "capillary.strength_scale": ("capillary strength scale", "f-scale"),
    "capillary.range_scale": ("capillary range scale", "range"),
    "run.seed": ("seed", "seed"),
}


class SkipFigure(Exception):
    """The data for a figure are missing or unusable: skip it with a message."""


def log(msg):
    print("tiltdem plot: " + msg, flush=True)


# ==========================================================================================
# Readers


def to_float(s):
    s = s.strip()
    if s == "":
        return math.nan
    try:
        return float(s)
    except ValueError:
        low = s.lower()
        if low in ("true", "yes"):
            return 1.0
        if low in ("false", "no"):
            return 0.0
        return math.nan


class Table:
    """A CSV file as named columns (numbers as float arrays, text kept as lists of str)."""

    def __init__(self, header, rows):
        self.header = list(header)
        self.rows = rows
        self._num = {}

    def __len__(self):
        return len(self.rows)

    def has(self, name):
        return name in self.header

    def text(self, name):
        i = self.header.index(name)
        return [r[i] if i < len(r) else "" for r in self.rows]

    def col(self, name):
        """Numeric column (NaN where empty or not a number); all-NaN if the column is absent."""
        if name not in self._num:
            if name in self.header:
                self._num[name] = np.array([to_float(v) for v in self.text(name)], dtype=float)
            else:
                self._num[name] = np.full(len(self.rows), np.nan)
        return self._num[name]

    def select(self, mask_rows):
        return Table(self.header, [r for r, keep in zip(self.rows, mask_rows) if keep])


def read_csv(path):
    """Reads a CSV file with a header line; returns a Table or None if absent/unreadable."""
    if not os.path.isfile(path):
        return None
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None:
                return Table([], [])
            header = [h.strip() for h in header]
            rows = [r for r in reader if r and any(c.strip() for c in r)]
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        log("cannot read %s: %s" % (path, e))
        return None
    return Table(header, rows)


def read_json(path):
    if not os.path.isfile(path):
        return None
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        log("cannot read %s: %s" % (path, e))
        return None


def read_config(path):
    """config.toml as a nested dict ({} when absent or unreadable)."""
    if tomllib is None or not os.path.isfile(path):
        return {}
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except (OSError, ValueError) as e:
        log("cannot read %s: %s" % (path, e))
        return {}


def config_get(cfg, key, default=None):
    node = cfg
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


def flatten_config(cfg, prefix=""):
    out = {}
    for k, v in cfg.items():
        key = prefix + k
        if isinstance(v, dict):
            out.update(flatten_config(v, key + "."))
        else:
            out[key] = v
    return out


_VTK_TYPES = {"Float64": "f8", "Float32": "f4", "Int64": "i8", "Int32": "i4", "Int16": "i2",
              "Int8": "i1", "UInt64": "u8", "UInt32": "u4", "UInt16": "u2", "UInt8": "u1"}
_ATTR = re.compile(r'([A-Za-z_][\w.-]*)\s*=\s*"([^"]*)"')


def read_vtp(path):
    """Reads a VTK XML PolyData file written by tiltdem: raw appended binary (UInt64 or UInt32
    block headers) or inline ascii arrays. Returns {"n": N, "points": (N, 3) array, "fields":
    {name: (N,) or (N, k) array}}. Raises ValueError when the file is not of that form."""
    with open(path, "rb") as f:
        data = f.read()
    start = data.find(b"<AppendedData")
    if start >= 0:
        us = data.find(b"_", data.find(b">", start))
        if us < 0:
            raise ValueError("AppendedData without the '_' marker")
        xml = data[:start].decode("utf-8", "replace")
        blob_start = us + 1
    else:
        xml = data.decode("utf-8", "replace")
        blob_start = None
    head = re.search(r"<VTKFile\b([^>]*)>", xml)
    if not head:
        raise ValueError("not a VTK XML file")
    attrs = dict(_ATTR.findall(head.group(1)))
    if attrs.get("type", "PolyData") != "PolyData":
        raise ValueError("VTK file type %s is not PolyData" % attrs.get("type"))
    endian = ">" if attrs.get("byte_order", "LittleEndian") == "BigEndian" else "<"
    if attrs.get("compressor"):
        raise ValueError("compressed VTK files are not supported")
    hfmt = "Q" if attrs.get("header_type", "UInt32") == "UInt64" else "I"
    hsize = struct.calcsize(hfmt)
    piece = re.search(r"<Piece\b([^>]*)>", xml)
    if not piece:
        raise ValueError("no <Piece>")
    n = int(dict(_ATTR.findall(piece.group(1))).get("NumberOfPoints", "0"))
    points = None
    fields = {}
    pts_open = xml.find("<Points")
    pts_close = xml.find("</Points>")
    for m in re.finditer(r"<DataArray\b([^>]*?)(/?)>", xml):
        a = dict(_ATTR.findall(m.group(1)))
        comps = int(a.get("NumberOfComponents", "1"))
        typ = _VTK_TYPES.get(a.get("type", ""))
        if typ is None:
            raise ValueError("unsupported DataArray type %r" % a.get("type"))
        dtype = np.dtype(endian + typ)
        fmt = a.get("format", "ascii")
        if fmt == "appended":
            if blob_start is None:
                raise ValueError("appended DataArray but no AppendedData section")
            off = blob_start + int(a.get("offset", "0"))
            if off + hsize > len(data):
                raise ValueError("DataArray offset beyond the end of the file")
            (nbytes,) = struct.unpack(endian + hfmt, data[off:off + hsize])
            raw = data[off + hsize:off + hsize + nbytes]
            if len(raw) != nbytes:
                raise ValueError("truncated appended data")
            values = np.frombuffer(raw, dtype=dtype).astype(float)
        elif fmt == "ascii" and m.group(2) != "/":
            end = xml.find("</DataArray>", m.end())
            values = np.array(xml[m.end():end].split(), dtype=float)
        else:
            raise ValueError("unsupported DataArray format %r" % fmt)
        if values.size != n * comps:
            raise ValueError("DataArray %s has %d values, expected %d" % (
                a.get("Name", "?"), values.size, n * comps))
        values = values.reshape(n, comps) if comps > 1 else values
        if pts_open >= 0 and pts_open < m.start() < pts_close:
            points = values.reshape(n, 3)
        else:
            fields[a.get("Name", "array%d" % len(fields))] = values
    if points is None:
        raise ValueError("no Points array")
    return {"n": n, "points": points, "fields": fields}


def read_pvd(path):
    """[(timestep, absolute file path)] from a .pvd collection, in file order."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError:
        return []
    base = os.path.dirname(path)
    out = []
    for m in re.finditer(r"<DataSet\b([^>]*)/?>", text):
        a = dict(_ATTR.findall(m.group(1)))
        if "file" not in a:
            continue
        out.append((to_float(a.get("timestep", "nan")), os.path.join(base, a["file"])))
    return out


# ==========================================================================================
# Run data


class Run:
    """Everything tiltdem_plot needs from one run directory."""

    def __init__(self, path):
        self.path = path
        self.name = os.path.basename(os.path.normpath(path))
        self.ts = read_csv(os.path.join(path, "timeseries.csv"))
        self.events = read_csv(os.path.join(path, "events.csv"))
        self.summary = read_json(os.path.join(path, "summary.json")) or {}
        self.config = read_config(os.path.join(path, "config.toml"))
        ej = os.path.join(path, "ejected.csv")
        self.has_ejected = os.path.isfile(ej)
        self.ejected = read_csv(ej) if self.has_ejected else None
        self.v1 = float(config_get(self.config, "measure.v1", V1_DEFAULT) or V1_DEFAULT)

    @property
    def usable(self):
        return self.ts is not None and len(self.ts) > 0 and self.ts.has("alpha_deg") and \
            np.isfinite(self.ts.col("alpha_deg")).any()

    def avalanches(self):
        """Per avalanche: dict(index, finished, alpha_onset, alpha_stop, theta_m, theta_r)."""
        out = []
        ev = self.events
        if ev is not None and ev.has("type") and len(ev) > 0:
            types = ev.text("type")
            for i, typ in enumerate(types):
                if typ.strip() != "avalanche":
                    continue
                out.append({
                    "index": ev.col("index")[i], "finished": ev.col("finished")[i],
                    "alpha_onset": ev.col("alpha_start_deg")[i],
                    "alpha_stop": ev.col("alpha_end_deg")[i],
                    "theta_m": ev.col("theta_m_deg")[i], "theta_r": ev.col("theta_r_deg")[i],
                })
            return out
        for k, a in enumerate(self.summary.get("avalanches") or []):
            def g(key):
                v = a.get(key)
                return float(v) if isinstance(v, (int, float)) else math.nan
            out.append({"index": g("index") if "index" in a else float(k),
                        "finished": 1.0 if a.get("finished", True) else 0.0,
                        "alpha_onset": g("alpha_onset_deg"), "alpha_stop": g("alpha_stop_deg"),
                        "theta_m": g("theta_m_deg"), "theta_r": g("theta_r_deg")})
        return out

    def precursors(self):
        out = []
        ev = self.events
        if ev is None or not ev.has("type"):
            return out
        for i, typ in enumerate(ev.text("type")):
            if typ.strip() == "precursor":
                out.append((ev.col("alpha_start_deg")[i], ev.col("alpha_end_deg")[i]))
        return out

    def title(self):
        name = config_get(self.config, "run.name") or self.name
        parts = [str(name)]
        tm, tr = self.summary.get("theta_m_deg"), self.summary.get("theta_r_deg")
        if isinstance(tm, (int, float)) and math.isfinite(tm):
            parts.append("θ_m = %.2f°" % tm)
        if isinstance(tr, (int, float)) and math.isfinite(tr):
            parts.append("θ_r = %.2f°" % tr)
        return ",  ".join(parts)


def finite_any(*arrays):
    return any(np.isfinite(a).any() for a in arrays)


# ==========================================================================================
# Output


def fmt_csv(v):
    """Numbers round-trip exactly (repr); NaN as 'nan'; text unchanged."""
    if isinstance(v, str):
        return v
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    x = float(v)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)


def fmt_value(v):
    """A parameter value as text (strings as they are, numbers/bools as JSON)."""
    return v if isinstance(v, str) else json.dumps(v)


class Output:
    def __init__(self, directory, only=None):
        self.dir = os.path.join(directory, "figures")
        self.only = set(only) if only else None
        self.written = []
        self.skipped = []
        self.failed = []

    def wanted(self, name):
        return self.only is None or name in self.only

    def save(self, fig, name, columns):
        """Writes fig as NAME.png and columns [(header, sequence), ...] as NAME.csv."""
        os.makedirs(self.dir, exist_ok=True)
        png = os.path.join(self.dir, name + ".png")
        csv_path = os.path.join(self.dir, name + ".csv")
        lengths = {len(c) for _, c in columns}
        if len(lengths) > 1:
            raise ValueError("columns of %s have different lengths %s" % (name, lengths))
        nrows = lengths.pop() if lengths else 0
        with open(csv_path + ".tmp", "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f, lineterminator="\n")  # quotes text holding commas
            w.writerow([h for h, _ in columns])
            cols = [list(c) for _, c in columns]
            for i in range(nrows):
                w.writerow([fmt_csv(c[i]) for c in cols])
        os.replace(csv_path + ".tmp", csv_path)
        fig.savefig(png + ".tmp.png", dpi=DPI)
        plt.close(fig)
        os.replace(png + ".tmp.png", png)
        self.written.append(name)

    def remove_stale(self, name):
        """A figure not made this time must not survive from an earlier `tiltdem plot`."""
        for ext in (".png", ".csv"):
            p = os.path.join(self.dir, name + ext)
            if os.path.isfile(p):
                os.remove(p)

    def run(self, name, func, *args):
        if not self.wanted(name):
            return
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                func(self, name, *args)
        except SkipFigure as e:
            self.skipped.append(name)
            self.remove_stale(name)
            log("skipped %s: %s" % (name, e))
        except Exception as e:  # a bug or a surprise in the data: report, keep going
            self.failed.append(name)
            self.remove_stale(name)
            log("FAILED %s: %s: %s" % (name, type(e).__name__, e))
        finally:
            plt.close("all")


def new_fig(rows=1, cols=1, size=FIGSIZE, sharex=True):
    fig, axes = plt.subplots(rows, cols, figsize=size, sharex=sharex, squeeze=False)
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3, linewidth=0.6)
    return fig, axes


def finish(fig, title=None):
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()


def mark_events(ax, run, precursors=False, label=True):
    """Shaded span per avalanche (onset to stop, dashed onset, dotted stop lines)."""
    alpha = run.ts.col("alpha_deg")
    a_end = np.nanmax(alpha) if np.isfinite(alpha).any() else math.nan
    first = True
    for av in run.avalanches():
        on, stop = av["alpha_onset"], av["alpha_stop"]
        if not math.isfinite(on):
            continue
        if not math.isfinite(stop) or stop < on:
            stop = a_end
        ax.axvspan(on, stop, color=ONSET_COLOUR, alpha=0.08, lw=0)
        ax.axvline(on, color=ONSET_COLOUR, ls="--", lw=0.9,
                   label="avalanche onset" if (first and label) else None)
        if av["finished"] and math.isfinite(av["alpha_stop"]):
            ax.axvline(stop, color=STOP_COLOUR, ls=":", lw=1.1,
                       label="avalanche stop" if (first and label) else None)
        first = False
    if precursors:
        firstp = True
        for a0, a1 in run.precursors():
            if math.isfinite(a0) and math.isfinite(a1):
                ax.axvspan(a0, max(a1, a0 + 0.05), color=PRECURSOR_COLOUR, alpha=0.25, lw=0,
                           label="precursor" if (firstp and label) else None)
                firstp = False


def add_legend(ax, **kw):
    """A legend only where something is labelled (matplotlib warns otherwise)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(**kw)


def positive(a):
    a = np.asarray(a, dtype=float).copy()
    a[~(a > 0)] = np.nan
    return a


def ts_columns(run, names):
    return [(n, run.ts.col(n)) for n in names]


# ==========================================================================================
# Run figures


def fig_slope(out, name, run):
    ts = run.ts
    alpha, beta, theta = ts.col("alpha_deg"), ts.col("beta_deg"), ts.col("theta_s_deg")
    if not finite_any(beta, theta):
        raise SkipFigure("no valid surface slope in timeseries.csv (beta_deg all NaN)")
    fig, axes = new_fig(2, 1, size=(7.0, 5.6))
    ax1, ax2 = axes[0, 0], axes[1, 0]
    ax1.plot(alpha, theta, color="#1f77b4", lw=1.4, label="surface angle θ_s = α − β")
    ax1.plot(alpha, alpha, color="0.6", lw=0.8, ls="--", label="θ_s = α (no slip)")
    mark_events(ax1, run)
    for av in run.avalanches():
        if math.isfinite(av["alpha_onset"]) and math.isfinite(av["theta_m"]):
            ax1.plot(av["alpha_onset"], av["theta_m"], "v", color=ONSET_COLOUR, ms=6)
        if math.isfinite(av["alpha_stop"]) and math.isfinite(av["theta_r"]) and av["finished"]:
            ax1.plot(av["alpha_stop"], av["theta_r"], "^", color=STOP_COLOUR, ms=6)
    ax1.set_ylabel("surface angle θ_s (°)")
    add_legend(ax1, loc="upper left", fontsize=8)
    ax2.plot(alpha, beta, color="#9467bd", lw=1.4, label="slope β (w.r.t. box base)")
    mark_events(ax2, run, label=False)
    ax2.set_ylabel("slope β (°)")
    ax2.set_xlabel("tilt angle α (°)")
    add_legend(ax2, loc="upper left", fontsize=8)
    finish(fig, "Surface slope vs tilt angle — " + run.title())
    out.save(fig, name, ts_columns(run, ["t_s", "alpha_deg", "beta_deg", "theta_s_deg"]))


def fig_dbeta_velocity(out, name, run):
    ts = run.ts
    alpha, db, v = ts.col("alpha_deg"), ts.col("dbeta_dalpha"), ts.col("mean_speed_m_s")
    if not finite_any(db, v):
        raise SkipFigure("dbeta_dalpha and mean_speed_m_s are all NaN")
    fig, axes = new_fig()
    ax = axes[0, 0]
    l1 = ax.plot(alpha, db, color="#9467bd", lw=1.3, label="dβ/dα")
    ax.set_ylabel("slope derivative dβ/dα (–)", color="#9467bd")
    ax.set_xlabel("tilt angle α (°)")
    mark_events(ax, run, label=False)
    ax2 = ax.twinx()
    vp = positive(v) * 1e3
    l2 = ax2.plot(alpha, vp, color="#d62728", lw=1.1, label="mean velocity ⟨|v|⟩")
    if np.isfinite(vp).any():
        ax2.set_yscale("log")
    ax2.set_ylabel("mean velocity ⟨|v|⟩ (mm/s)", color="#d62728")
    ax.legend(handles=l1 + l2, loc="upper left", fontsize=8)
    finish(fig, "Slope derivative and mean velocity (Oger Fig. 6) — " + run.title())
    out.save(fig, name, ts_columns(run, ["t_s", "alpha_deg", "dbeta_dalpha", "mean_speed_m_s"]))


def fig_kinetic_energy(out, name, run):
    ts = run.ts
    alpha = ts.col("alpha_deg")
    ek, eks = ts.col("ek_J"), ts.col("ek_surface_J")
    if not (np.nan_to_num(ek) > 0).any() and not (np.nan_to_num(eks) > 0).any():
        raise SkipFigure("no positive kinetic energy in timeseries.csv")
    fig, axes = new_fig(2, 1, size=(7.0, 5.6))
    for ax, y, lab, col, tag in ((axes[0, 0], ek, "all grains", "#1f77b4", "a"),
                                 (axes[1, 0], eks, "surface grains", "#ff7f0e", "b")):
        yp = positive(y)
        if np.isfinite(yp).any():
            ax.plot(alpha, yp, color=col, lw=1.1, label="E_k, " + lab)
            ax.set_yscale("log")
        else:
            ax.text(0.5, 0.5, "no positive values", transform=ax.transAxes, ha="center")
        mark_events(ax, run, precursors=True, label=(tag == "a"))
        ax.set_ylabel("kinetic energy E_k (J)")
        ax.set_title("(%s) %s" % (tag, lab), fontsize=9, loc="left")
        add_legend(ax, loc="upper left", fontsize=8)
    axes[1, 0].set_xlabel("tilt angle α (°)")
    finish(fig, "Kinetic energy vs tilt angle (Oger Fig. 7) — " + run.title())
    out.save(fig, name, ts_columns(run, ["t_s", "alpha_deg", "ek_J", "ek_norm", "ek_surface_J",
                                         "ek_surface_norm"]))


def fig_displacement(out, name, run):
    ts = run.ts
    alpha, disp, moved = ts.col("alpha_deg"), ts.col("sum_displacement_m"), ts.col("n_moved")
    if not finite_any(disp, moved):
        raise SkipFigure("sum_displacement_m and n_moved are all NaN")
    fig, axes = new_fig()
    ax = axes[0, 0]
    l1 = ax.plot(alpha, disp * 1e3, color="#1f77b4", lw=1.4,
                 label="cumulative displacement Σ|Δx|")
    ax.set_ylabel("cumulative displacement Σ|Δx| (mm)", color="#1f77b4")
    ax.set_xlabel("tilt angle α (°)")
    mark_events(ax, run)
    ax2 = ax.twinx()
    l2 = ax2.plot(alpha, moved, color="#2ca02c", lw=1.0, ls="-.", label="moved grains")
    ax2.set_ylabel("moved grains (|Δx| > δ_move)", color="#2ca02c")
    h, lab = ax.get_legend_handles_labels()
    ax.legend(handles=l1 + l2 + h[1:], loc="upper left", fontsize=8)
    finish(fig, "Displacement vs tilt angle (Oger Figs. 5b, 10a) — " + run.title())
    out.save(fig, name, ts_columns(run, ["t_s", "alpha_deg", "sum_displacement_m", "n_moved"]))


def fig_active_contacts(out, name, run):
    ts = run.ts
    alpha = ts.col("alpha_deg")
    act, con, bri = ts.col("active_contacts"), ts.col("contacts"), ts.col("bridges")
    v, vs = ts.col("mean_speed_m_s"), ts.col("mean_speed_surface_m_s")
    if not finite_any(act, con, v):
        raise SkipFigure("no contact counts or velocities in timeseries.csv")
    fig, axes = new_fig(2, 1, size=(7.0, 5.6))
    ax = axes[0, 0]
    ax.plot(alpha, act, color="#1f77b4", lw=1.4, label="active contacts (touching or bridged)")
    ax.plot(alpha, con, color="#7f7f7f", lw=0.9, label="touching contacts")
    if np.nan_to_num(bri).any():
        ax.plot(alpha, bri, color="#17becf", lw=0.9, ls="--", label="liquid bridges")
    mark_events(ax, run, label=False)
    ax.set_ylabel("number of contacts")
    ax.set_title("(a) contacts", fontsize=9, loc="left")
    add_legend(ax, loc="best", fontsize=8)
    ax = axes[1, 0]
    vp, vsp = positive(v) * 1e3, positive(vs) * 1e3
    ax.plot(alpha, vp, color="#d62728", lw=1.2, label="mean velocity, all grains")
    ax.plot(alpha, vsp, color="#ff7f0e", lw=0.9, alpha=0.8, label="mean velocity, surface grains")
    if finite_any(vp, vsp):
        ax.set_yscale("log")
    mark_events(ax, run)
    ax.set_ylabel("mean velocity ⟨|v|⟩ (mm/s)")
    ax.set_xlabel("tilt angle α (°)")
    ax.set_title("(b) mean velocity", fontsize=9, loc="left")
    add_legend(ax, loc="upper left", fontsize=8)
    finish(fig, "Active contacts and mean velocity (Oger Fig. 11) — " + run.title())
    out.save(fig, name, ts_columns(run, ["t_s", "alpha_deg", "active_contacts", "contacts",
                                         "bridges", "mean_speed_m_s", "mean_speed_surface_m_s"]))


def fig_velocity_classes(out, name, run):
    ts = run.ts
    alpha = ts.col("alpha_deg")
    cols = [ts.col("n_slow"), ts.col("n_medium"), ts.col("n_fast")]
    nfs = ts.col("n_fast_surface")
    if not finite_any(*cols):
        raise SkipFigure("no velocity-class counts in timeseries.csv")
    fig, axes = new_fig()
    ax = axes[0, 0]
    v1 = run.v1 * 1e3
    labels = ["|v| < v₁", "v₁ ≤ |v| < 2v₁", "|v| ≥ 2v₁"]
    for y, c, lab in zip(cols, CLASS_COLOURS, labels):
        ax.plot(alpha, y, color=c, lw=1.3, label=lab)
    ax.plot(alpha, nfs, color=CLASS_COLOURS[2], lw=0.9, ls=":", label="|v| ≥ 2v₁, surface")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(bottom=0)
    mark_events(ax, run, precursors=True, label=False)
    ax.set_ylabel("number of grains")
    ax.set_xlabel("tilt angle α (°)")
    add_legend(ax, loc="center left", fontsize=8, title="v₁ = %.3g mm/s" % v1, title_fontsize=8)
    finish(fig, "Velocity classes vs tilt angle (Oger Fig. 8 counts) — " + run.title())
    out.save(fig, name, ts_columns(run, ["t_s", "alpha_deg", "n_slow", "n_medium", "n_fast",
                                         "n_fast_surface"]))


def fig_overview(out, name, run):
    ts = run.ts
    alpha = ts.col("alpha_deg")
    series = [("beta_deg", "slope β (°)", 1.0, False, "#9467bd"),
              ("sum_displacement_m", "Σ|Δx| (mm)", 1e3, False, "#1f77b4"),
              ("active_contacts", "active contacts", 1.0, False, "#2ca02c"),
              ("mean_speed_m_s", "⟨|v|⟩ (mm/s)", 1e3, True, "#d62728")]
    if not finite_any(*[ts.col(c) for c, *_ in series]):
        raise SkipFigure("no data to summarise")
    fig, axes = new_fig(2, 2, size=(9.0, 6.0))
    for k, (ax, (c, lab, scale, logy, colour)) in enumerate(zip(axes.ravel(), series)):
        y = ts.col(c) * scale
        if logy:
            y = positive(y)
        ax.plot(alpha, y, color=colour, lw=1.2)
        if logy and np.isfinite(y).any():
            ax.set_yscale("log")
        mark_events(ax, run, label=(k == 0))
        ax.set_ylabel(lab)
        ax.set_title("(%s)" % "abcd"[k], fontsize=9, loc="left")
        if k >= 2:
            ax.set_xlabel("tilt angle α (°)")
    add_legend(axes[0, 0], loc="upper left", fontsize=7)
    finish(fig, "Successive avalanches overview (Oger Fig. 13) — " + run.title())
    out.save(fig, name, ts_columns(run, ["t_s", "alpha_deg", "beta_deg", "sum_displacement_m",
                                         "active_contacts", "mean_speed_m_s"]))


def fig_ejected_vs_tilt(out, name, run):
    ej = run.ejected
    if ej is None or not (ej.has("alpha_deg") and ej.has("t_s")):
        raise SkipFigure("ejected.csv is unreadable or lacks t_s/alpha_deg")
    t, a = ej.col("t_s"), ej.col("alpha_deg")
    ids = ej.col("id")
    cum = np.arange(1, len(ej) + 1, dtype=float)
    fig, axes = new_fig()
    ax = axes[0, 0]
    alpha = run.ts.col("alpha_deg")
    if len(ej):
        ax.step(np.concatenate([[np.nanmin(alpha)], a]), np.concatenate([[0.0], cum]),
                where="post", color="#8c564b", lw=1.5, label="ejected grains (ejected.csv)")
        ax.plot([a[-1], np.nanmax(alpha)], [cum[-1], cum[-1]], color="#8c564b", lw=1.5)
    else:
        ax.plot([np.nanmin(alpha), np.nanmax(alpha)], [0, 0], color="#8c564b", lw=1.5,
                label="ejected grains (none left the box)")
    mark_events(ax, run)
    ax.set_xlabel("tilt angle α (°)")
    ax.set_ylabel("number of ejected grains")
    add_legend(ax, loc="upper left", fontsize=8)
    finish(fig, "Ejected grains vs tilt angle (Oger Fig. 15) — " + run.title())
    out.save(fig, name, [("t_s", t), ("alpha_deg", a), ("id", ids), ("n_ejected_cumulative", cum)])


def fig_ejected_vs_moved(out, name, run):
    ts = run.ts
    moved, ejc = ts.col("n_moved"), ts.col("n_ejected")
    if not (np.isfinite(moved) & np.isfinite(ejc)).any():
        raise SkipFigure("n_moved / n_ejected are all NaN")
    fig, axes = new_fig()
    ax = axes[0, 0]
    sc = ax.scatter(moved, ejc, c=ts.col("alpha_deg"), s=8, cmap="viridis")
    ax.plot(moved, ejc, color="0.5", lw=0.6, zorder=0)
    cb = fig.colorbar(sc, ax=ax)
    cb.set_label("tilt angle α (°)")
    ax.set_xlabel("moved grains (cumulative)")
    ax.set_ylabel("ejected grains (cumulative)")
    finish(fig, "Ejected vs moved grains (Oger Fig. 16) — " + run.title())
    out.save(fig, name, ts_columns(run, ["t_s", "alpha_deg", "n_moved", "n_ejected"]))


def avalanche_rows(run):
    rows = []
    for av in run.avalanches():
        rows.append((av["index"], av["finished"], av["alpha_onset"], av["theta_m"],
                     av["alpha_onset"] - av["theta_m"], av["alpha_stop"], av["theta_r"],
                     av["alpha_stop"] - av["theta_r"]))
    return rows


AVALANCHE_HEADER = ["index", "finished", "alpha_onset_deg", "theta_m_deg", "beta_m_deg",
                    "alpha_stop_deg", "theta_r_deg", "beta_r_deg"]


def linear_fit(x, y):
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2 or np.ptp(x[ok]) == 0:
        return None
    b, a = np.polyfit(x[ok], y[ok], 1)
    return a, b


def successive_fits(arr):
    """Linear fits beta(alpha) over the onset points and over the stop points of finished
    avalanches (arr rows as AVALANCHE_HEADER)."""
    fin = arr[:, 1] > 0
    return linear_fit(arr[:, 2], arr[:, 4]), linear_fit(arr[fin, 5], arr[fin, 7])


def draw_fits(ax, arr, colour="k"):
    fit_on, fit_stop = successive_fits(arr)
    for fit, xcol, ls, what in ((fit_stop, 5, "--", "after"), (fit_on, 2, ":", "at onset")):
        if fit:
            xs = np.array([np.nanmin(arr[:, xcol]), np.nanmax(arr[:, xcol])])
            ax.plot(xs, fit[0] + fit[1] * xs, ls, color=colour, lw=0.9,
                    label="fit %s: β = %.3g + %.3g α" % ((what,) + fit))


def fig_successive(out, name, run):
    rows = avalanche_rows(run)
    if not rows:
        raise SkipFigure("no avalanche in events.csv / summary.json")
    arr = np.array(rows, dtype=float)
    fin = arr[:, 1] > 0
    fig, axes = new_fig()
    ax = axes[0, 0]
    ax.plot(arr[fin, 5], arr[fin, 7], "o", color="#1f77b4", ms=8,
            label="after the avalanche: β_r = α_stop − θ_r")
    ax.plot(arr[:, 2], arr[:, 4], "v", color=ONSET_COLOUR, ms=7, mfc="none",
            label="at onset: β_m = α_onset − θ_m")
    for r in arr:
        k = int(r[0]) + 1 if math.isfinite(r[0]) else 0
        ax.annotate("%d" % k, (r[2], r[4]), textcoords="offset points", xytext=(5, -10),
                    fontsize=8, color=ONSET_COLOUR)
        if r[1] > 0:
            ax.annotate("%d" % k, (r[5], r[7]), textcoords="offset points", xytext=(5, 4),
                        fontsize=8, color="#1f77b4")
    draw_fits(ax, arr)
    ax.set_xlabel("tilt angle α at the event (°)")
    ax.set_ylabel("slope β w.r.t. box base (°)")
    add_legend(ax, loc="upper left", fontsize=8)
    finish(fig, "Slope at successive avalanches (Oger Figs. 13a, 14) — " + run.title())
    out.save(fig, name, [(h, arr[:, k]) for k, h in enumerate(AVALANCHE_HEADER)])


def snapshot_list(run):
    """[(alpha, path)] of the run's snapshots (from snapshots.pvd, else the files in order)."""
    pvd = os.path.join(run.path, "snapshots.pvd")
    items = read_pvd(pvd) if os.path.isfile(pvd) else []
    items = [(a, p) for a, p in items if os.path.isfile(p)]
    if not items:
        sd = os.path.join(run.path, "snapshots")
        if os.path.isdir(sd):
            items = [(math.nan, os.path.join(sd, f)) for f in sorted(os.listdir(sd))
                     if f.endswith(".vtp")]
    return items


def choose_snapshot(run):
    """The snapshot nearest the first avalanche onset (events.csv), else the last one."""
    items = snapshot_list(run)
    if not items:
        return None
    avs = [a for a in run.avalanches() if math.isfinite(a["alpha_onset"])]
    angles = np.array([a for a, _ in items], dtype=float)
    if avs and np.isfinite(angles).any():
        target = avs[0]["alpha_onset"]
        d = np.abs(angles - target)
        d[~np.isfinite(d)] = np.inf
        k = int(np.argmin(d))
        return items[k]
    return items[-1]


def fig_snapshot(out, name, run):
    chosen = choose_snapshot(run)
    if chosen is None:
        raise SkipFigure("no snapshots (snapshots.pvd / snapshots/*.vtp)")
    alpha, path = chosen
    try:
        snap = read_vtp(path)
    except (OSError, ValueError) as e:
        raise SkipFigure("cannot read %s: %s" % (path, e))
    f = snap["fields"]
    n = snap["n"]
    if n == 0:
        raise SkipFigure("%s holds no spheres" % os.path.basename(path))
    pts = snap["points"]
    radius = f.get("radius", np.full(n, np.nan))
    if not np.isfinite(radius).any():
        raise SkipFigure("%s has no radius array" % os.path.basename(path))
    ids = f.get("id", np.arange(n, dtype=float))
    if "speed" in f:
        speed = f["speed"]
    elif "velocity" in f:
        speed = np.linalg.norm(f["velocity"].reshape(n, -1), axis=1)
    else:
        speed = np.full(n, np.nan)
    if "velocity_class" in f:
        vclass = f["velocity_class"]
    else:
        vclass = np.where(speed < run.v1, 0.0, np.where(speed < 2 * run.v1, 1.0, 2.0))
    cls = np.clip(np.nan_to_num(vclass).astype(int), 0, 2)
    counts = [int((cls == k).sum()) for k in range(3)]
    colours = np.array(CLASS_COLOURS)[cls]
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    lx = float(config_get(run.config, "box.length", 0) or 0)
    pad = 2 * np.nanmax(radius)
    xr = (np.nanmin(x - radius) - pad * 0.3, np.nanmax(x + radius) + pad * 0.3)
    yr = (np.nanmin(y - radius) - pad * 0.3, np.nanmax(y + radius) + pad * 0.3)
    zr = (min(0.0, np.nanmin(z - radius)) - pad * 0.3, np.nanmax(z + radius) + pad)
    side_h = zr[1] - zr[0]
    top_h = yr[1] - yr[0]
    width = xr[1] - xr[0]
    # Long boxes: side view above top view; compact boxes: side by side. The panel sizes
    # follow the data so that the circles stay round.
    stacked = (side_h + top_h) / width <= 1.0
    if stacked:
        fig = plt.figure(figsize=(7.0, 6.0))
        gs = fig.add_gridspec(2, 1, height_ratios=[max(side_h, 0.2 * width),
                                                   max(top_h, 0.2 * width)])
        axs = fig.add_subplot(gs[0])
        axt = fig.add_subplot(gs[1], sharex=axs)
    else:
        fig = plt.figure(figsize=(10.0, 5.4))
        gs = fig.add_gridspec(1, 2)
        axs = fig.add_subplot(gs[0])
        axt = fig.add_subplot(gs[1], sharex=axs)
    scale = 1e3  # plot in mm
    # Side view: seen from y < 0 looking along +y, so the largest y is drawn first.
    order = np.argsort(-y, kind="stable")
    ec = EllipseCollection(2 * radius[order] * scale, 2 * radius[order] * scale,
                           np.zeros(n), units="xy", offsets=np.column_stack(
                               [x[order] * scale, z[order] * scale]),
                           transOffset=axs.transData, facecolors=colours[order],
                           edgecolors="0.15", linewidths=0.2)
    axs.add_collection(ec)
    axs.set_xlim(xr[0] * scale, xr[1] * scale)
    axs.set_ylim(zr[0] * scale, zr[1] * scale)
    axs.set_aspect("equal", adjustable="box")
    axs.set_ylabel("z (mm)")
    axs.set_title("side view (x–z, seen from y < 0)", fontsize=9, loc="left")
    if stacked:
        axs.tick_params(labelbottom=False)
    else:
        axs.set_xlabel("x (mm), downhill →")
    # Top view: seen from above, lowest z drawn first.
    order = np.argsort(z, kind="stable")
    et = EllipseCollection(2 * radius[order] * scale, 2 * radius[order] * scale,
                           np.zeros(n), units="xy", offsets=np.column_stack(
                               [x[order] * scale, y[order] * scale]),
                           transOffset=axt.transData, facecolors=colours[order],
                           edgecolors="0.15", linewidths=0.2)
    axt.add_collection(et)
    axt.set_ylim(yr[0] * scale, yr[1] * scale)
    axt.set_aspect("equal", adjustable="box")
    axt.set_xlabel("x (mm), downhill →")
    axt.set_ylabel("y (mm)")
    axt.set_title("top view (x–y)", fontsize=9, loc="left")
    for ax in (axs, axt):
        ax.grid(False)
        if lx > 0 and lx < 1.0:  # box length in metres: draw the end walls
            for xw in (0.0, lx):
                ax.axvline(xw * scale, color="0.3", lw=1.0)
    # Gravity direction in the box frame: g ∝ (sin α, 0, −cos α).
    if math.isfinite(alpha):
        ga = math.radians(alpha)
        axs.annotate("", xy=(1.04 + 0.05 * math.sin(ga), 0.9 - 0.15 * math.cos(ga)),
                     xytext=(1.04, 0.9), xycoords="axes fraction", annotation_clip=False,
                     arrowprops=dict(arrowstyle="->", color="k", lw=1.2))
        axs.text(1.04, 0.93, "g", transform=axs.transAxes, ha="center", fontsize=9)
    handles = [Patch(facecolor=c, edgecolor="0.15", label="%s: %d" % (lab, k))
               for c, lab, k in zip(CLASS_COLOURS, CLASS_NAMES, counts)]
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8, frameon=False)
    a_txt = ("α = %.2f°" % alpha) if math.isfinite(alpha) else "α unknown"
    fig.suptitle("Packing at tilt angle %s — %d grains with |v| ≥ v₁, %d with |v| ≥ 2v₁\n"
                 "(v₁ = %.3g mm/s; %s; Oger Fig. 8)" % (
                     a_txt, counts[1] + counts[2], counts[2], run.v1 * 1e3,
                     os.path.basename(path)), fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    out.save(fig, name, [("id", ids), ("x_m", x), ("y_m", y), ("z_m", z), ("radius_m", radius),
                         ("speed_m_s", speed), ("velocity_class", vclass),
                         ("alpha_deg", np.full(n, alpha))])
    log("snapshot %s (%s) rendered" % (path, a_txt))


RUN_FIGURES = [
    ("slope_vs_tilt", fig_slope),
    ("dbeta_velocity_vs_tilt", fig_dbeta_velocity),
    ("kinetic_energy_vs_tilt", fig_kinetic_energy),
    ("displacement_vs_tilt", fig_displacement),
    ("active_contacts_vs_tilt", fig_active_contacts),
    ("velocity_classes_vs_tilt", fig_velocity_classes),
    ("overview_vs_tilt", fig_overview),
    ("successive_avalanches", fig_successive),
    ("snapshot_velocity_classes", fig_snapshot),
]
EJECTED_FIGURES = [
    ("ejected_vs_tilt", fig_ejected_vs_tilt),
    ("ejected_vs_moved", fig_ejected_vs_moved),
]


def plot_run(directory, only=None):
    run = Run(directory)
    out = Output(directory, only)
    os.makedirs(out.dir, exist_ok=True)
    if not run.usable:
        log("%s: timeseries.csv has no data rows; time-series figures skipped" % directory)
        for fname, func in RUN_FIGURES + (EJECTED_FIGURES if run.has_ejected else []):
            if fname in ("snapshot_velocity_classes", "successive_avalanches"):
                out.run(fname, func, run)
            elif out.wanted(fname):
                out.skipped.append(fname)
        return out
    for fname, func in RUN_FIGURES:
        out.run(fname, func, run)
    if run.has_ejected:
        for fname, func in EJECTED_FIGURES:
            out.run(fname, func, run)
    return out


# ==========================================================================================
# Sweeps


T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
        9: 2.262, 10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120,
        17: 2.110, 18: 2.101, 19: 2.093, 20: 2.086, 21: 2.080, 22: 2.074, 23: 2.069, 24: 2.064,
        25: 2.060, 26: 2.056, 27: 2.052, 28: 2.048, 29: 2.045, 30: 2.042}


def t975(df):
    """Two-sided 95 % Student-t quantile for df degrees of freedom."""
    if df <= 0:
        return math.nan
    if df in T975:
        return T975[df]
    if df <= 40:
        return 2.021
    if df <= 60:
        return 2.000
    if df <= 120:
        return 1.980
    return 1.960


def mean_std_ci(values):
    """(n, mean, sample std, 95 % CI half-width) over the finite values."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = x.size
    if n == 0:
        return 0, math.nan, math.nan, math.nan
    if n == 1:
        return 1, float(x[0]), math.nan, math.nan
    sd = float(np.std(x, ddof=1))
    return n, float(x.mean()), sd, t975(n - 1) * sd / math.sqrt(n)


def num_or_nan(v):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def run_angles(run):
    """theta_m, theta_r, delta, beta_m, beta_r of the first avalanche of a run (NaN if none)."""
    s = run.summary
    tm, tr, dl = (num_or_nan(s.get("theta_m_deg")), num_or_nan(s.get("theta_r_deg")),
                  num_or_nan(s.get("delta_theta_deg")))
    avs = s.get("avalanches") or []
    bm = br = math.nan
    if avs:
        a0 = avs[0]
        bm = num_or_nan(a0.get("alpha_onset_deg")) - num_or_nan(a0.get("theta_m_deg"))
        br = num_or_nan(a0.get("alpha_stop_deg")) - num_or_nan(a0.get("theta_r_deg"))
    return {"theta_m_deg": tm, "theta_r_deg": tr, "delta_theta_deg": dl, "beta_m_deg": bm,
            "beta_r_deg": br}


ANGLE_QUANTITIES = ["theta_m_deg", "theta_r_deg", "delta_theta_deg", "beta_m_deg", "beta_r_deg"]


class Sweep:
    def __init__(self, path):
        self.path = path
        self.name = os.path.basename(os.path.normpath(path))
        self.meta = read_json(os.path.join(path, "sweep.json")) or {}
        self.summary_csv = read_csv(os.path.join(path, "summary.csv"))
        self.entries = []  # dicts: name, params, seed, status, run (Run or None)
        runs_dir = os.path.join(path, "runs")
        listed = self.meta.get("runs") if isinstance(self.meta.get("runs"), list) else None
        if listed is None:
            names = sorted(d for d in os.listdir(runs_dir)
                           if os.path.isdir(os.path.join(runs_dir, d))) \
                if os.path.isdir(runs_dir) else []
            listed = [{"name": d} for d in names]
        for item in listed:
            if not isinstance(item, dict) or "name" not in item:
                continue
            rdir = os.path.join(runs_dir, str(item["name"]))
            run = Run(rdir) if os.path.isdir(rdir) else None
            status = item.get("status")
            if status is None:
                status = "done" if run is not None and run.summary else "missing"
            self.entries.append({"name": str(item["name"]),
                                 "params": dict(item.get("params") or {}),
                                 "seed": item.get("seed"), "status": status, "run": run})
        self.vary = self._vary()
        for e in self.entries:
            run = e["run"]
            flat = flatten_config(run.config) if run is not None else {}
            for k in self.vary:
                if k not in e["params"] and k in flat:
                    e["params"][k] = flat[k]
            if e["seed"] is None:
                e["seed"] = flat.get("run.seed")

    def _vary(self):
        vary = self.meta.get("vary")
        if isinstance(vary, dict) and vary:
            return {k: list(v) if isinstance(v, list) else [v] for k, v in vary.items()}
        # No sweep.json: the keys whose values differ between the runs' configurations.
        flats = [flatten_config(e["run"].config) for e in self.entries if e["run"] is not None]
        if not flats:
            return {}
        keys = sorted(set().union(*flats))
        vary = {}
        for k in keys:
            if k in ("run.seed", "run.name"):
                continue
            vals = []
            for f in flats:
                v = f.get(k)
                if v not in vals:
                    vals.append(v)
            if len(vals) > 1:
                vary[k] = vals
        return vary

    def done(self):
        return [e for e in self.entries if e["status"] == "done" and e["run"] is not None
                and e["run"].usable]

    def combo(self, e):
        return tuple(fmt_value(e["params"].get(k)) for k in self.vary)

    def combos(self):
        """The parameter combinations in the sweep's value order."""
        seen = []
        for e in self.entries:
            c = self.combo(e)
            if c not in seen:
                seen.append(c)
        order = []
        for k in self.vary:
            order.append([fmt_value(v) for v in self.vary[k]])

        def rank(c):
            return tuple(order[i].index(v) if v in order[i] else len(order[i])
                         for i, v in enumerate(c))
        return sorted(seen, key=rank)

    def combo_label(self, combo):
        parts = []
        for k, v in zip(self.vary, combo):
            parts.append("%s = %s" % (KEY_LABELS.get(k, (k, k))[1], v))
        return ", ".join(parts) if parts else "all runs"


def key_label(key):
    return KEY_LABELS.get(key, (key, key))[0]


def colours_for(n, ordered):
    if ordered:
        cmap = plt.get_cmap("viridis")
        return [cmap(0.9 * k / max(1, n - 1)) for k in range(n)]
    cmap = plt.get_cmap("tab10")
    return [cmap(k % 10) for k in range(n)]


def is_numeric(values):
    return bool(values) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                for v in values)


def fig_sweep_angles(out, name, sweep, key):
    """theta_m, theta_r (and beta at onset/stop) vs one swept key, mean ± 95 % CI over seeds."""
    done = sweep.done()
    if not done:
        raise SkipFigure("no finished run in the sweep")
    values = list(sweep.vary[key])
    for e in done:  # values a run has but sweep.json does not list: shown after the listed ones
        v = e["params"].get(key)
        if fmt_value(v) not in [fmt_value(x) for x in values]:
            values.append(v)
    numeric = is_numeric(values)
    vtext = [fmt_value(v) for v in values]
    positions = {t: (float(v) if numeric else float(i)) for i, (t, v) in
                 enumerate(zip(vtext, values))}
    logx = numeric and min(values) > 0 and max(values) / min(values) >= 100
    others = [k for k in sweep.vary if k != key]

    def group_of(e):
        return ", ".join("%s = %s" % (KEY_LABELS.get(k, (k, k))[1], fmt_value(e["params"].get(k)))
                         for k in others)
    groups = []
    for e in done:
        if group_of(e) not in groups:
            groups.append(group_of(e))
    gcol = colours_for(len(groups), False)
    lo, hi = min(positions.values()), max(positions.values())

    def shifted(x, gi):
        """Small horizontal offset per group so that error bars do not hide each other."""
        if len(groups) < 2:
            return x
        f = (gi - (len(groups) - 1) / 2) * 0.012
        return x * 10 ** (f * math.log10(hi / lo)) if logx else x + f * ((hi - lo) or 1.0)

    header = ["kind", "run", key, "group", "n"] + sum(
        ([q, q + "_std", q + "_ci95"] for q in ANGLE_QUANTITIES), [])
    rows = {h: [] for h in header}

    def add_row(**kw):
        for h in header:
            rows[h].append(kw.get(h, "" if h in ("kind", "run", "group", key) else math.nan))

    fig, axes = new_fig(1, 2, size=(9.0, 4.5), sharex=True)
    ax_t, ax_b = axes[0, 0], axes[0, 1]
    if logx:
        for ax in (ax_t, ax_b):
            ax.set_xscale("log")
    series = (("theta_m_deg", ax_t, ONSET_COLOUR, "v", "θ_m (onset)"),
              ("theta_r_deg", ax_t, STOP_COLOUR, "^", "θ_r (stop)"),
              ("beta_m_deg", ax_b, ONSET_COLOUR, "v", "β at onset"),
              ("beta_r_deg", ax_b, STOP_COLOUR, "^", "β at stop"))
    any_point = False
    for gi, glabel in enumerate(groups):
        members = [e for e in done if group_of(e) == glabel]
        stats = {q: ([], [], []) for q in ANGLE_QUANTITIES}
        for vt in vtext:
            sel = [e for e in members if fmt_value(e["params"].get(key)) == vt]
            if not sel:
                continue
            angs = [run_angles(e["run"]) for e in sel]
            for e, an in zip(sel, angs):
                add_row(kind="seed", run=e["name"], **{key: vt}, group=glabel, n=1,
                        **{q: an[q] for q in ANGLE_QUANTITIES})
            kw = {}
            for q in ANGLE_QUANTITIES:
                n, m, sd, ci = mean_std_ci([an[q] for an in angs])
                kw[q], kw[q + "_std"], kw[q + "_ci95"] = m, sd, ci
                stats[q][0].append(positions[vt])
                stats[q][1].append(m)
                stats[q][2].append(ci)
            add_row(kind="mean", run="", **{key: vt}, group=glabel,
                    n=mean_std_ci([an["theta_m_deg"] for an in angs])[0], **kw)
            x = shifted(positions[vt], gi)
            for q, ax, c, _, _ in series:
                pts = [an[q] for an in angs]
                ax.plot([x] * len(pts), pts, "o", ms=4, alpha=0.5, mec="none",
                        color=c if len(groups) == 1 else gcol[gi])
        for q, ax, c, mk, lab in series:
            xs, ms, cis = (np.array(v, dtype=float) for v in stats[q])
            if not np.isfinite(ms).any():
                continue
            any_point = True
            if len(groups) > 1:  # colour: the other keys' values; marker/line: the quantity
                c = gcol[gi]
            ax.errorbar([shifted(x, gi) for x in xs], ms, yerr=np.nan_to_num(cis),
                        fmt=mk + ("-" if mk == "v" else "--"), color=c, ms=6, capsize=3, lw=1.0,
                        label=lab + (" — " + glabel if glabel else ""))
    if not any_point:
        plt.close(fig)
        raise SkipFigure("no run of the sweep reached an avalanche")
    for ax in (ax_t, ax_b):
        ax.set_xlabel(key_label(key))
        if not numeric:
            ax.set_xticks(range(len(values)))
            ax.set_xticklabels(vtext)
        add_legend(ax, fontsize=7, loc="best")
    ax_t.set_ylabel("angle w.r.t. horizontal (°)")
    ax_t.set_title("(a) θ_m and θ_r, mean ± 95 % CI over seeds", fontsize=9, loc="left")
    ax_b.set_ylabel("slope β w.r.t. box base (°)")
    ax_b.set_title("(b) slope at onset and stop (Oger Fig. 12)", fontsize=9, loc="left")
    finish(fig, "First-avalanche angles vs %s — sweep %s (dots: single runs)" % (
        key_label(key), sweep.name))
    out.save(fig, name, list(rows.items()))


def sweep_colour_map(sweep):
    combos = sweep.combos()
    ordered = len(sweep.vary) == 1 and is_numeric(list(sweep.vary.values())[0])
    cols = colours_for(len(combos), ordered)
    return {c: cols[i] for i, c in enumerate(combos)}


def overlay_columns(sweep, runs, names):
    cols = {"run": [], "seed": []}
    for k in sweep.vary:
        cols[k] = []
    for n in names:
        cols[n] = []
    for e in runs:
        ts = e["run"].ts
        m = len(ts)
        cols["run"] += [e["name"]] * m
        cols["seed"] += [fmt_value(e["seed"]) if e["seed"] is not None else ""] * m
        for k in sweep.vary:
            cols[k] += [fmt_value(e["params"].get(k))] * m
        for n in names:
            cols[n] += list(ts.col(n))
    return list(cols.items())


def overlay(out, name, sweep, panels, title, csv_names, runs=None, xcol="alpha_deg",
            xlabel="tilt angle α (°)", marks=False):
    """panels: [(column, ylabel, scale, log)]; one line per run, one colour per value combo."""
    runs = runs if runs is not None else sweep.done()
    if not runs:
        raise SkipFigure("no finished run in the sweep")
    if not any(finite_any(e["run"].ts.col(c)) for e in runs for c, *_ in panels):
        raise SkipFigure("the runs have no %s data" % "/".join(c for c, *_ in panels))
    cmap = sweep_colour_map(sweep)
    rows = len(panels)
    fig, axes = new_fig(rows, 1, size=(7.0, 4.5 if rows == 1 else 5.8))
    labelled = set()
    for pi, (col, ylabel, scale, logy) in enumerate(panels):
        ax = axes[pi, 0]
        anypos = False
        for e in runs:
            combo = sweep.combo(e)
            ts = e["run"].ts
            y = ts.col(col) * scale
            if logy:
                y = positive(y)
                anypos |= bool(np.isfinite(y).any())
            lab = None
            if pi == 0 and combo not in labelled:
                lab = sweep.combo_label(combo)
                labelled.add(combo)
            ax.plot(ts.col(xcol), y, color=cmap.get(combo, "k"), lw=1.0, alpha=0.85, label=lab)
            if marks and col == "beta_deg":
                for av in e["run"].avalanches():
                    if math.isfinite(av["alpha_onset"]):
                        ax.plot(av["alpha_onset"], av["alpha_onset"] - av["theta_m"], "v",
                                color=cmap.get(combo, "k"), ms=5)
        if logy and anypos:
            ax.set_yscale("log")
        ax.set_ylabel(ylabel)
        if len(panels) > 1:
            ax.set_title("(%s)" % "abcd"[pi], fontsize=9, loc="left")
    axes[-1, 0].set_xlabel(xlabel)
    add_legend(axes[0, 0], fontsize=7, loc="best", ncol=1 if len(labelled) <= 6 else 2)
    finish(fig, title + " — sweep %s (%d runs)" % (sweep.name, len(runs)))
    out.save(fig, name, overlay_columns(sweep, runs, csv_names))


def fig_sweep_slope(out, name, sweep):
    overlay(out, name, sweep, [("beta_deg", "slope β (°)", 1.0, False)],
            "Slope vs tilt angle (Oger Figs. 3–5, 10b); ▼ avalanche onsets",
            ["t_s", "alpha_deg", "beta_deg", "theta_s_deg"], marks=True)


def fig_sweep_ke(out, name, sweep):
    overlay(out, name, sweep, [("ek_J", "E_k, all grains (J)", 1.0, True),
                               ("ek_surface_J", "E_k, surface grains (J)", 1.0, True)],
            "Kinetic energy vs tilt angle (Oger Fig. 7)",
            ["t_s", "alpha_deg", "ek_J", "ek_surface_J"])


def fig_sweep_disp(out, name, sweep):
    overlay(out, name, sweep, [("sum_displacement_m", "Σ|Δx| (mm)", 1e3, False)],
            "Cumulative displacement vs tilt angle (Oger Figs. 5b, 10a)",
            ["t_s", "alpha_deg", "sum_displacement_m"])


def fig_sweep_active(out, name, sweep):
    overlay(out, name, sweep, [("active_contacts", "active contacts", 1.0, False),
                               ("mean_speed_m_s", "mean velocity ⟨|v|⟩ (mm/s)", 1e3, True)],
            "Active contacts and mean velocity (Oger Figs. 11, 13c–d)",
            ["t_s", "alpha_deg", "active_contacts", "mean_speed_m_s"])


def leaving_runs(sweep):
    return [e for e in sweep.done() if e["run"].has_ejected]


def fig_sweep_ejected(out, name, sweep):
    runs = leaving_runs(sweep)
    overlay(out, name, sweep, [("n_ejected", "ejected grains", 1.0, False)],
            "Ejected grains vs tilt angle (Oger Fig. 15)", ["t_s", "alpha_deg", "n_ejected"],
            runs=runs)


def fig_sweep_ejected_moved(out, name, sweep):
    runs = leaving_runs(sweep)
    overlay(out, name, sweep, [("n_ejected", "ejected grains", 1.0, False)],
            "Ejected vs moved grains (Oger Fig. 16)", ["t_s", "alpha_deg", "n_moved", "n_ejected"],
            runs=runs, xcol="n_moved", xlabel="moved grains (cumulative)")


def fig_sweep_successive(out, name, sweep):
    done = sweep.done()
    cmap = sweep_colour_map(sweep)
    cols = {h: [] for h in ["run", "seed"] + list(sweep.vary) + AVALANCHE_HEADER}
    markers = "ovs^Dp*hX"
    fig, axes = new_fig()
    ax = axes[0, 0]
    labelled = set()
    all_rows = []
    for e in done:
        combo = sweep.combo(e)
        for r in avalanche_rows(e["run"]):
            all_rows.append(r)
            cols["run"].append(e["name"])
            cols["seed"].append(fmt_value(e["seed"]) if e["seed"] is not None else "")
            for k in sweep.vary:
                cols[k].append(fmt_value(e["params"].get(k)))
            for h, v in zip(AVALANCHE_HEADER, r):
                cols[h].append(v)
            k = int(r[0]) if math.isfinite(r[0]) else 0
            c = cmap.get(combo, "k")
            lab = None
            if combo not in labelled:
                lab = sweep.combo_label(combo)
                labelled.add(combo)
            mk = markers[k % len(markers)]
            if r[1] > 0:
                ax.plot(r[5], r[7], mk, color=c, ms=6, mec="k", mew=0.4, label=lab)
                lab = None
            ax.plot(r[2], r[4], mk, color=c, ms=5, mfc="none", mew=0.9, label=lab)
    if not all_rows:
        plt.close(fig)
        raise SkipFigure("no avalanche in any finished run")
    arr = np.array(all_rows, dtype=float)
    draw_fits(ax, arr)
    handles, labels = ax.get_legend_handles_labels()
    nmax = int(np.nanmax(arr[:, 0])) + 1 if np.isfinite(arr[:, 0]).any() else 1
    handles += [Line2D([], [], marker=markers[k % len(markers)], ls="none", color="0.5",
                       mec="k", mew=0.4, label="avalanche %d" % (k + 1))
                for k in range(min(nmax, 9))]
    handles += [Line2D([], [], marker="o", ls="none", color="0.5", mec="k", mew=0.4,
                       label="filled: after (β_r at α_stop)"),
                Line2D([], [], marker="o", ls="none", color="0.5", mfc="none",
                       label="open: at onset (β_m at α_onset)")]
    ax.legend(handles=handles, fontsize=7, loc="upper left", ncol=2)
    ax.set_xlabel("tilt angle α at the event (°)")
    ax.set_ylabel("slope β w.r.t. box base (°)")
    finish(fig, "Slope at successive avalanches (Oger Fig. 14) — sweep %s" % sweep.name)
    out.save(fig, name, list(cols.items()))


def sanitize(key):
    return re.sub(r"[^A-Za-z0-9]+", "_", key).strip("_") or "param"


def plot_sweep(directory, only=None, per_run=False):
    sweep = Sweep(directory)
    out = Output(directory, only)
    os.makedirs(out.dir, exist_ok=True)
    n_done = len(sweep.done())
    n_failed = sum(1 for e in sweep.entries if e["status"] == "failed")
    log("sweep %s: %d runs listed, %d finished, %d failed; varied: %s" % (
        sweep.name, len(sweep.entries), n_done, n_failed,
        ", ".join("%s (%d values)" % (k, len(v)) for k, v in sweep.vary.items()) or "nothing"))
    if not sweep.vary:
        log("no varied parameter found (sweep.json lacks 'vary'); angle-vs-parameter figures "
            "skipped")
    for key in sweep.vary:
        out.run("angles_vs_" + sanitize(key), fig_sweep_angles, sweep, key)
    out.run("sweep_slope_vs_tilt", fig_sweep_slope, sweep)
    out.run("sweep_kinetic_energy_vs_tilt", fig_sweep_ke, sweep)
    out.run("sweep_displacement_vs_tilt", fig_sweep_disp, sweep)
    out.run("sweep_active_contacts_vs_tilt", fig_sweep_active, sweep)
    out.run("sweep_successive_avalanches", fig_sweep_successive, sweep)
    if leaving_runs(sweep):
        out.run("sweep_ejected_vs_tilt", fig_sweep_ejected, sweep)
        out.run("sweep_ejected_vs_moved", fig_sweep_ejected_moved, sweep)
    if per_run:
        for e in sweep.done():
            r = plot_run(e["run"].path, only)
            out.failed += ["%s/%s" % (e["name"], f) for f in r.failed]
    return out


# ==========================================================================================


def classify(directory):
    if not os.path.isdir(directory):
        return None
    has = lambda f: os.path.exists(os.path.join(directory, f))  # noqa: E731
    if has("timeseries.csv"):
        return "run"
    if has("sweep.json") or has("summary.csv") or os.path.isdir(os.path.join(directory, "runs")):
        return "sweep"
    return None


def main(argv):
    ap = argparse.ArgumentParser(
        prog="tiltdem plot", description="Figures of a tiltdem run or sweep as PNG (+ CSV of "
        "the plotted data) under DIR/figures/.")
    ap.add_argument("dir", metavar="DIR", help="a run directory or a sweep directory")
    ap.add_argument("--runs", action="store_true",
                    help="for a sweep: also plot every finished run into runs/<name>/figures/")
    ap.add_argument("--only", default=None, metavar="NAME[,NAME...]",
                    help="write only these figures (file stems)")
    ap.add_argument("--quiet", action="store_true", help="print only problems")
    try:
        a = ap.parse_args(argv)
    except SystemExit as e:
        return 2 if e.code not in (0, None) else 0
    kind = classify(a.dir)
    if kind is None:
        msg = ("'%s' is not a tiltdem run directory (no timeseries.csv) nor a sweep directory "
               "(no sweep.json, summary.csv or runs/). Fix: give the -o DIR of `tiltdem run` or "
               "`tiltdem sweep`." % a.dir)
        if not os.path.isdir(a.dir):
            msg = "'%s' does not exist or is not a directory. Fix: give the -o DIR of " \
                  "`tiltdem run` or `tiltdem sweep`." % a.dir
        print("tiltdem plot: error: " + msg, file=sys.stderr)
        return 2
    only = [s.strip() for s in a.only.split(",") if s.strip()] if a.only else None
    global log
    if a.quiet:
        def log(msg):  # noqa: F811
            if msg.startswith(("FAILED", "skipped")) or "error" in msg:
                print("tiltdem plot: " + msg, flush=True)
    try:
        out = plot_sweep(a.dir, only, a.runs) if kind == "sweep" else plot_run(a.dir, only)
    except OSError as e:
        print("tiltdem plot: error: cannot write the figures of %s: %s" % (a.dir, e),
              file=sys.stderr)
        return 1
    if only and not out.written and not out.skipped and not out.failed:
        log("no figure is named %s (see docs/figures.md for the names)" % ", ".join(only))
    log("%s %s: %d figures written to %s%s" % (
        kind, a.dir, len(out.written), out.dir,
        (" (%d skipped)" % len(out.skipped)) if out.skipped else ""))
    if out.failed:
        print("tiltdem plot: error: %d figure(s) failed: %s" % (len(out.failed),
                                                              ", ".join(out.failed)),
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
