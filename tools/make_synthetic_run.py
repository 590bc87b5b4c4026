#!/usr/bin/python3
"""Write a synthetic tiltdem run (or sweep) directory, for testing tiltdem_plot.py without a
simulation.

The files follow the output contract of `tiltdem run` (SPEC §6; writer in
src/experiment/experiment.cpp and src/io/vtk.cpp): timeseries.csv, events.csv, summary.json,
config.toml, optionally ejected.csv (leaving box), snapshots/*.vtp (VTK XML PolyData, raw
appended binary, UInt64 block headers, little endian, Float64 arrays) and snapshots.pvd.

The run is a made-up but clearly readable tilt: the surface angle rises with the tilt angle,
precursor bursts of kinetic energy, then an avalanche (the slope relative to the box jumps, the
surface angle drops, a kinetic-energy burst, active contacts drop), a second avalanche later.

Usage:
  make_synthetic_run.py DIR [--seed S] [--leaving] [--variant normal|no-avalanche|nan|empty]
                            [--avalanches N] [--humidity RH]
  make_synthetic_run.py --sweep DIR [--vary KEY=V1,V2,... ...] [--seeds K] [--leaving]
                            [--no-failed]

Only the Python standard library and numpy are used.
"""

import argparse
import json
import math
import os
import struct
import sys

import numpy as np

TIMESERIES_COLUMNS = [
    "t_s", "alpha_deg", "beta_deg", "theta_s_deg", "dbeta_dalpha", "ek_J", "ek_norm",
    "ek_surface_J", "ek_surface_norm", "mean_speed_m_s", "mean_speed_surface_m_s",
    "max_speed_m_s", "n_slow", "n_medium", "n_fast", "n_fast_surface", "n_surface", "n_moved",
    "sum_displacement_m", "n_ejected", "n_particles", "contacts", "wall_contacts",
    "sliding_fraction", "bridges", "bonds", "active_contacts", "coordination",
    "packing_fraction", "max_overlap_D",
]
EVENTS_COLUMNS = [
    "type", "index", "finished", "t_start_s", "alpha_start_deg", "theta_start_deg", "t_end_s",
    "alpha_end_deg", "theta_end_deg", "duration_s", "theta_m_deg", "theta_r_deg",
    "delta_theta_deg", "n_moved", "n_ejected", "peak_fast",
]

G = 9.81
V1 = 1.0e-4  # m/s, PHYSICS §8.3


def num(x):
    """Formats a number the way the C++ writer does (precision 10, 'nan' for NaN)."""
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    s = "%.10g" % x
    return s


def smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def bump(u):
    """0 outside [0, 1], a smooth hump of height 1 inside."""
    inside = (u > 0) & (u < 1)
    out = np.zeros_like(u)
    out[inside] = np.sin(np.pi * u[inside]) ** 2
    return out


def write_text(path, text):
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


# ------------------------------------------------------------------------------------------
# VTK writer (the exact layout of src/io/vtk.cpp)


def write_vtp(path, positions, fields):
    """positions: (n, 3) float array; fields: list of (name, components, flat float array)."""
    n = positions.shape[0]
    blob = bytearray()
    xml = []
    xml.append('<?xml version="1.0"?>\n')
    xml.append('<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" '
               'header_type="UInt64">\n')
    xml.append("  <PolyData>\n")
    xml.append('    <Piece NumberOfPoints="%d" NumberOfVerts="0" NumberOfLines="0" '
               'NumberOfStrips="0" NumberOfPolys="0">\n' % n)
    xml.append("      <PointData>\n")

    def append_block(values):
        data = np.ascontiguousarray(values, dtype="<f8").tobytes()
        blob.extend(struct.pack("<Q", len(data)))
        blob.extend(data)

    for name, comps, values in fields:
        xml.append('        <DataArray type="Float64" Name="%s" NumberOfComponents="%d" '
                   'format="appended" offset="%d"/>\n' % (name, comps, len(blob)))
        append_block(values)
    xml.append("      </PointData>\n")
    xml.append("      <Points>\n")
    xml.append('        <DataArray type="Float64" NumberOfComponents="3" format="appended" '
               'offset="%d"/>\n' % len(blob))
    xml.append("      </Points>\n")
    append_block(np.asarray(positions, dtype=float).reshape(-1))
    xml.append('    </Piece>\n  </PolyData>\n  <AppendedData encoding="raw">\n   _')
    out = "".join(xml).encode("ascii") + bytes(blob) + b"\n  </AppendedData>\n</VTKFile>\n"
    with open(path + ".tmp", "wb") as f:
        f.write(out)
    os.replace(path + ".tmp", path)


def write_pvd(path, entries):
    lines = ['<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n',
             "  <Collection>\n"]
    for alpha, file in entries:
        lines.append('    <DataSet timestep="%s" part="0" file="%s"/>\n' % (num(alpha), file))
    lines.append("  </Collection>\n</VTKFile>\n")
    write_text(path, "".join(lines))


# ------------------------------------------------------------------------------------------
# A synthetic run


class Spec:
    """What the synthetic run looks like."""

    def __init__(self, seed=1, leaving=False, variant="normal", n_avalanches=2, humidity=0.2,
                 onset_shift=0.0, params=None, name="synthetic"):
        self.seed = seed
        self.leaving = leaving
        self.variant = variant
        self.n_avalanches = n_avalanches
        self.humidity = humidity
        self.onset_shift = onset_shift
        self.params = dict(params or {})
        self.name = name


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v) if isinstance(v, float) else str(v)
    return json.dumps(str(v))


def write_config(path, spec, n, box):
    """A resolved-looking config.toml; spec.params (dotted keys) override the defaults."""
    sections = {
        "run": {"name": spec.name, "seed": spec.seed},
        "grains": {"count": n, "diameter": 1.0e-3, "dispersion": 0.05, "density": 2500.0},
        "contact": {"kappa": 2.0e5, "restitution": 0.8, "friction": 0.4},
        "box": {"unit": "metre", "length": box[0], "width": box[1], "height": box[2],
                "variant": "leaving" if spec.leaving else "retaining"},
        "tilt": {"rate": 2.0, "start_angle": 0.0, "end_angle": 40.0},
        "capillary": {"model": "linear", "humidity": spec.humidity,
                      "calibration": "physical"},
        "measure": {"v1": V1, "move_threshold": 0.1},
    }
    for key, value in spec.params.items():
        sec, _, k = key.partition(".")
        sections.setdefault(sec, {})[k] = value
    lines = ["# synthetic run written by tools/make_synthetic_run.py (not a simulation)\n"]
    for sec, kv in sections.items():
        lines.append("\n[%s]\n" % sec)
        for k, v in kv.items():
            lines.append("%s = %s\n" % (k, toml_value(v)))
    write_text(path, "".join(lines))


def avalanche_plan(spec, rng):
    """(alpha_onset, alpha_stop, delta_beta, finished) per avalanche."""
    if spec.variant in ("no-avalanche", "empty"):
        return []
    base = [(30.0, 32.4, 9.0), (36.0, 37.6, 6.0), (38.6, 39.6, 3.0)]
    plan = []
    for k in range(min(spec.n_avalanches, len(base))):
        on, stop, db = base[k]
        jitter = rng.normal(0.0, 0.4)
        shift = spec.onset_shift + jitter
        on2, stop2 = on + shift, stop + shift
        if k > 0 and on2 < plan[-1][1] + 0.5:
            on2 = plan[-1][1] + 0.5
            stop2 = on2 + (stop - on)
        if on2 > 39.0:
            break
        finished = stop2 < 39.9
        plan.append((on2, min(stop2, 40.0), db * (1.0 + 0.1 * rng.normal()), finished))
    return plan


def make_run(directory, spec):
    """Writes one synthetic run into `directory` (created). Returns its summary dict."""
    os.makedirs(directory, exist_ok=True)
    rng = np.random.default_rng(1000 + spec.seed)
    n = 200
    d = 1.0e-3
    r_mean = 0.5 * d
    m = 2500.0 * 4.0 / 3.0 * math.pi * r_mean ** 3
    box = (10.5e-3, 4.5e-3, 9.0e-3)
    write_config(os.path.join(directory, "config.toml"), spec, n, box)

    rate = 2.0  # deg/s
    alpha = np.round(np.arange(0.0, 40.0 + 1e-9, 0.05), 6)
    t = alpha / rate
    if spec.variant == "empty":
        write_text(os.path.join(directory, "timeseries.csv"), ",".join(TIMESERIES_COLUMNS) + "\n")
        write_text(os.path.join(directory, "events.csv"), ",".join(EVENTS_COLUMNS) + "\n")
        summary = {"program": "tiltdem synthetic", "complete": False, "seed": spec.seed,
                   "n_grains": n, "avalanches": [], "theta_m_deg": None, "theta_r_deg": None,
                   "delta_theta_deg": None, "n_avalanches": 0, "n_precursors": 0,
                   "n_ejected": 0, "groups": {"kappa": 2e5, "friction": 0.4}}
        write_text(os.path.join(directory, "summary.json"), json.dumps(summary, indent=2) + "\n")
        return summary
    plan = avalanche_plan(spec, rng)

    # Slope relative to the box base: slow creep plus a jump per avalanche.
    beta = 0.01 * alpha + rng.normal(0.0, 0.04, alpha.size)
    for on, stop, db, _ in plan:
        beta += db * smoothstep((alpha - on) / (stop - on))
    # Speeds: a creeping background, precursor bumps, avalanche bursts.
    mean_speed = 2e-6 * (1.0 + alpha / 20.0) * np.exp(rng.normal(0.0, 0.15, alpha.size))
    precursors = []
    first_on = plan[0][0] if plan else 41.0
    for pa in (18.0, 23.0, 27.0):
        pa = pa + spec.onset_shift * 0.8 + rng.normal(0.0, 0.3)
        if pa + 0.6 < first_on:
            mean_speed += 4e-5 * bump((alpha - pa) / 0.6)
            precursors.append((pa + 0.1, pa + 0.5))
    for on, stop, _, _ in plan:
        mean_speed += 1.2e-2 * bump((alpha - on + 0.05) / (stop - on + 0.1))
    surf_factor = np.where(mean_speed > 1e-4, 3.0, 1.5)
    mean_speed_surface = mean_speed * surf_factor
    max_speed = mean_speed * 8.0
    n_surface = np.full(alpha.size, 40.0)
    ek = 0.5 * n * m * mean_speed ** 2 * 1.3
    ek_surface = 0.5 * n_surface * m * mean_speed_surface ** 2 * 1.2
    ek_scale = n * m * G * d
    # Velocity classes (counts sum to the number of grains present).
    f_fast = np.clip(mean_speed / 2e-3, 0.0, 0.6)
    f_med = np.clip(mean_speed / 3e-4, 0.0, 0.15)
    n_fast = np.floor(n * f_fast)
    n_medium = np.floor(n * f_med)
    # Moved grains and cumulative displacement.
    dt = np.diff(t, prepend=t[0])
    sum_disp = np.cumsum(n * mean_speed * dt * 0.5)
    n_moved = np.minimum(n, np.floor(n * (1.0 - np.exp(-sum_disp / (n * 0.1 * d) * 0.3))))
    # Ejected grains (leaving box): during avalanches, steadily.
    ejected = []
    n_ejected = np.zeros(alpha.size)
    if spec.leaving:
        next_id = 0
        ids = rng.permutation(n)
        for on, stop, _, _ in plan:
            count = int(25 * (stop - on) / 2.4)
            for j in range(count):
                a_e = on + 0.2 + (stop - on + 1.0) * (j + rng.uniform(0, 1)) / count
                a_e = min(a_e, 40.0)
                ejected.append((a_e / rate, a_e, int(ids[next_id])))
                next_id += 1
        ejected.sort()
        ej_alpha = np.array([e[1] for e in ejected]) if ejected else np.zeros(0)
        n_ejected = np.searchsorted(ej_alpha, alpha, side="right").astype(float)
    n_particles = n - n_ejected
    n_slow = n_particles - n_fast - n_medium
    n_fast_surface = np.minimum(n_fast, n_surface)
    # Contacts: bridges and touching contacts drop during an avalanche, partially recover.
    loss = np.zeros(alpha.size)
    for k, (on, stop, _, _) in enumerate(plan):
        loss += 0.25 * smoothstep((alpha - on) / (stop - on)) * (1.0 - 0.6 * smoothstep(
            (alpha - stop) / 3.0))
    contacts = np.round(3.0 * n_particles * (1.0 - 0.5 * loss) + rng.normal(0, 2, alpha.size))
    bridges = np.round(3.6 * n_particles * spec.humidity / 0.2 * (1.0 - loss)
                       + rng.normal(0, 2, alpha.size))
    bridges = np.maximum(bridges, 0.0)
    active = np.maximum(contacts, bridges) + np.round(0.1 * np.minimum(contacts, bridges))
    wall_contacts = np.round(0.4 * n_particles * (1.0 - 0.3 * loss))
    sliding = np.clip(0.01 + 0.6 * loss, 0.0, 1.0)
    coordination = 2.0 * contacts / n_particles
    packing = 0.60 - 0.02 * loss
    max_overlap = 1e-3 * (1.0 + 0.2 * np.sin(alpha))
    theta_s = alpha - beta
    # Derivative of beta over 0.5 deg (PHYSICS §8.1), NaN until 0.5 deg of history exists.
    dbeta = np.full(alpha.size, np.nan)
    lag = 10  # rows per 0.5 deg at 0.05 deg sampling
    dbeta[lag:] = (beta[lag:] - beta[:-lag]) / (alpha[lag:] - alpha[:-lag])
    if spec.variant == "nan":
        beta[:] = np.nan
        theta_s[:] = np.nan
        dbeta[:] = np.nan
        ek[:] = 0.0
        ek_surface[:] = np.nan
    else:
        beta[0] = np.nan  # first fit invalid (as a real run may have)
        theta_s[0] = np.nan
    cols = {
        "t_s": t, "alpha_deg": alpha, "beta_deg": beta, "theta_s_deg": theta_s,
        "dbeta_dalpha": dbeta, "ek_J": ek, "ek_norm": ek / ek_scale, "ek_surface_J": ek_surface,
        "ek_surface_norm": ek_surface / ek_scale, "mean_speed_m_s": mean_speed,
        "mean_speed_surface_m_s": mean_speed_surface, "max_speed_m_s": max_speed,
        "n_slow": n_slow, "n_medium": n_medium, "n_fast": n_fast,
        "n_fast_surface": n_fast_surface, "n_surface": n_surface, "n_moved": n_moved,
        "sum_displacement_m": sum_disp, "n_ejected": n_ejected, "n_particles": n_particles,
        "contacts": contacts, "wall_contacts": wall_contacts, "sliding_fraction": sliding,
        "bridges": bridges, "bonds": np.zeros(alpha.size), "active_contacts": active,
        "coordination": coordination, "packing_fraction": packing, "max_overlap_D": max_overlap,
    }
    lines = [",".join(TIMESERIES_COLUMNS) + "\n"]
    for i in range(alpha.size):
        lines.append(",".join(num(cols[c][i]) for c in TIMESERIES_COLUMNS) + "\n")
    write_text(os.path.join(directory, "timeseries.csv"), "".join(lines))

    def at(arr, a):
        return float(np.interp(a, alpha, arr))

    # Events.
    avalanches = []
    ev = [",".join(EVENTS_COLUMNS) + "\n"]
    for k, (on, stop, _, finished) in enumerate(plan):
        theta_m = at(alpha - np.nan_to_num(beta), on)
        theta_r = at(alpha - np.nan_to_num(beta), stop)
        a_moved = int(at(n_moved, stop) - at(n_moved, on))
        a_ej = int(at(n_ejected, stop) - at(n_ejected, on)) if spec.leaving else 0
        peak = int(n_fast[(alpha >= on) & (alpha <= stop)].max())
        av = {"index": k, "finished": bool(finished), "theta_m_deg": theta_m,
              "theta_r_deg": theta_r, "delta_theta_deg": theta_m - theta_r,
              "alpha_onset_deg": on, "alpha_stop_deg": stop, "t_onset_s": on / rate,
              "duration_s": (stop - on) / rate, "n_moved": a_moved, "n_ejected": a_ej}
        avalanches.append(av)
        ev.append(",".join([
            "avalanche", str(k), "1" if finished else "0", num(on / rate), num(on), num(theta_m),
            num(stop / rate), num(stop), num(theta_r), num((stop - on) / rate), num(theta_m),
            num(theta_r), num(theta_m - theta_r), str(a_moved), str(a_ej), str(peak)]) + "\n")
    for k, (a0, a1) in enumerate(precursors):
        ev.append(",".join([
            "precursor", str(k), "1", num(a0 / rate), num(a0), num(at(theta_s, a0)),
            num(a1 / rate), num(a1), num(at(theta_s, a1)), num((a1 - a0) / rate),
            "", "", "", "", "", str(int(max(3, n_fast[(alpha >= a0) & (alpha <= a1)].max())))])
            + "\n")
    write_text(os.path.join(directory, "events.csv"), "".join(ev))

    if spec.leaving:
        lines = ["t_s,alpha_deg,id\n"]
        for te, ae, ide in ejected:
            lines.append("%s,%s,%d\n" % (num(te), num(ae), ide))
        write_text(os.path.join(directory, "ejected.csv"), "".join(lines))

    # Snapshots: 10 x 4 x 5 spheres; top layers move downhill during avalanches.
    if spec.variant != "nan":
        write_snapshots(directory, rng, n, d, box, alpha, plan, spec)

    first = avalanches[0] if avalanches else None
    summary = {
        "program": "tiltdem synthetic",
        "complete": True,
        "seed": spec.seed,
        "n_grains": n,
        "n_final": int(n_particles[-1]),
        "groups": {"kappa": 2.0e5, "restitution": 0.8, "friction": 0.4, "wall_friction": 0.4,
                   "omega_sqrt_d_over_g": 3.5e-4, "L_over_D": box[0] / d, "W_over_D": box[1] / d,
                   "H_over_D": box[2] / d, "dt_over_tc": 0.02},
        "packing": {"phi_bulk": 0.6, "coordination": 5.8, "settled": True},
        "avalanches": avalanches,
        "theta_m_deg": first["theta_m_deg"] if first else None,
        "theta_r_deg": first["theta_r_deg"] if first else None,
        "delta_theta_deg": first["delta_theta_deg"] if first else None,
        "n_avalanches": len(avalanches),
        "n_precursors": len(precursors),
        "n_ejected": len(ejected),
        "final_alpha_deg": 40.0,
        "missed_contacts": 0,
    }
    write_text(os.path.join(directory, "summary.json"), json.dumps(summary, indent=2) + "\n")
    return summary


def write_snapshots(directory, rng, n, d, box, alpha_series, plan, spec):
    snapdir = os.path.join(directory, "snapshots")
    os.makedirs(snapdir, exist_ok=True)
    nx, ny, nz = 10, 4, 5
    assert nx * ny * nz == n
    ix, iy, iz = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    ix, iy, iz = ix.ravel(), iy.ravel(), iz.ravel()
    radius = 0.5 * d * (1.0 + 0.05 * rng.uniform(-1, 1, n))
    base = np.stack([(ix + 0.5) * d + 0.25e-3 * (iz % 2), (iy + 0.5) * d + 0.1e-3 * (iz % 2),
                     (iz + 0.5) * 0.9 * d], axis=1)
    base += rng.normal(0.0, 0.02 * d, base.shape)
    angles = [0.0, 10.0, 20.0, 30.0]
    for on, stop, _, _ in plan:
        angles += [on + 0.3, stop]
    angles += [40.0]
    angles = sorted(set(round(a, 4) for a in angles))
    entries = []
    for k, a in enumerate(angles):
        disp = np.zeros((n, 3))
        speed = np.full(n, 3e-6) * np.exp(rng.normal(0.0, 0.3, n))
        depth = (nz - 1) - iz  # 0 at the top layer
        for on, stop, _, _ in plan:
            if a >= on:
                frac = min(1.0, (a - on) / (stop - on))
                shift = np.where(depth == 0, 1.5 * d, np.where(depth == 1, 0.5 * d, 0.0))
                disp[:, 0] += shift * frac
            if on <= a < stop:
                downhill = ix / (nx - 1.0)
                speed = np.where(depth == 0, 4e-3 * (0.5 + downhill),
                                 np.where(depth == 1, 1.4e-4 + 0.2e-4 * downhill, speed))
                speed = np.where((depth == 2) & (ix > 6), 1.2e-4, speed)
        pos = base + disp
        pos[:, 0] = np.minimum(pos[:, 0], box[0] - radius)
        vel = np.zeros((n, 3))
        vel[:, 0] = speed * 0.95
        vel[:, 2] = -speed * math.sqrt(1 - 0.95 ** 2)
        speed = np.linalg.norm(vel, axis=1)
        vclass = np.where(speed < V1, 0.0, np.where(speed < 2 * V1, 1.0, 2.0))
        omega = np.zeros((n, 3))
        omega[:, 1] = speed / radius
        contacts = np.clip(np.round(rng.normal(5.5, 1.0, n)), 0, 12)
        bridges = np.clip(np.round(rng.normal(6.0, 1.0, n)), 0, 12) if spec.humidity > 0 else \
            np.zeros(n)
        fields = [("radius", 1, radius), ("id", 1, np.arange(n, dtype=float)),
                  ("velocity", 3, vel.reshape(-1)), ("speed", 1, speed),
                  ("velocity_class", 1, vclass), ("omega", 3, omega.reshape(-1)),
                  ("displacement", 3, disp.reshape(-1)), ("contacts", 1, contacts),
                  ("bridges", 1, bridges)]
        name = "snap_%05d.vtp" % k
        write_vtp(os.path.join(snapdir, name), pos, fields)
        entries.append((a, "snapshots/" + name))
    write_pvd(os.path.join(directory, "snapshots.pvd"), entries)


# ------------------------------------------------------------------------------------------
# A synthetic sweep


def parse_value(text):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    return text


def fmt_value(v):
    return v if isinstance(v, str) else json.dumps(v)


T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
        9: 2.262, 10: 2.228}


def make_sweep(directory, vary, seeds, leaving, with_failed):
    os.makedirs(os.path.join(directory, "runs"), exist_ok=True)
    keys = list(vary)
    combos = [[]]
    for k in keys:
        combos = [c + [v] for c in combos for v in vary[k]]
    runs = []
    results = {}
    for ci, combo in enumerate(combos):
        params = dict(zip(keys, combo))
        shift = 0.0
        for k, v in params.items():
            vals = vary[k]
            if all(isinstance(x, (int, float)) for x in vals) and max(vals) != min(vals):
                shift += 3.0 * (v - min(vals)) / (max(vals) - min(vals))
            else:
                shift += 1.5 * vals.index(v)
        for s in range(1, seeds + 1):
            name = "__".join("%s-%s" % (k, fmt_value(v)) for k, v in params.items())
            name += "__seed-%d" % s
            rdir = os.path.join(directory, "runs", name)
            failed = with_failed and ci == 1 and s == seeds
            status = "failed" if failed else "done"
            humidity = params.get("capillary.humidity", 0.2)
            spec = Spec(seed=s, leaving=leaving, humidity=humidity if isinstance(
                humidity, (int, float)) else 0.2, onset_shift=shift, params=params, name=name)
            if failed:
                os.makedirs(rdir, exist_ok=True)
                write_config(os.path.join(rdir, "config.toml"), spec, 200, (10.5e-3, 4.5e-3, 9e-3))
                write_text(os.path.join(rdir, "log.txt"), "unstable run: synthetic failure\n")
            else:
                summ = make_run(rdir, spec)
                results.setdefault(ci, []).append(summ)
            runs.append({"name": name, "params": params, "seed": s, "status": status})
    sweep = {"vary": vary, "seeds": seeds, "runs": runs}
    write_text(os.path.join(directory, "sweep.json"), json.dumps(sweep, indent=2) + "\n")
    # summary.csv: one row per parameter combination (mean, std, 95 % CI over seeds).
    head = keys + ["n_done"]
    for q in ("theta_m_deg", "theta_r_deg", "delta_theta_deg"):
        head += [q + "_mean", q + "_std", q + "_ci95"]
    lines = [",".join(head) + "\n"]
    for ci, combo in enumerate(combos):
        summs = results.get(ci, [])
        row = [fmt_value(v) for v in combo] + [str(len(summs))]
        for q in ("theta_m_deg", "theta_r_deg", "delta_theta_deg"):
            x = np.array([s[q] for s in summs if s.get(q) is not None], dtype=float)
            if x.size == 0:
                row += ["nan"] * 3
                continue
            sd = float(np.std(x, ddof=1)) if x.size > 1 else float("nan")
            ci95 = T975.get(x.size - 1, 1.96) * sd / math.sqrt(x.size) if x.size > 1 else \
                float("nan")
            row += [num(x.mean()), num(sd), num(ci95)]
        lines.append(",".join(row) + "\n")
    write_text(os.path.join(directory, "summary.csv"), "".join(lines))


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", help="directory to write (created; existing files are replaced)")
    ap.add_argument("--sweep", action="store_true", help="write a sweep directory instead")
    ap.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="swept key and values (sweep only; repeatable; default "
                         "capillary.humidity=0.02,0.2,0.4,0.7)")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per parameter value (sweep)")
    ap.add_argument("--no-failed", action="store_true",
                    help="sweep: do not include one failed run")
    ap.add_argument("--seed", type=int, default=1, help="run seed (single run)")
    ap.add_argument("--leaving", action="store_true",
                    help="leaving-box variant: grains leave the box, ejected.csv is written")
    ap.add_argument("--variant", choices=["normal", "no-avalanche", "nan", "empty"],
                    default="normal",
                    help="normal; no-avalanche; nan (slope NaN, zero energy, no snapshots); "
                         "empty (header-only CSV files)")
    ap.add_argument("--avalanches", type=int, default=2, help="number of avalanches (0-3)")
    ap.add_argument("--humidity", type=float, default=0.2, help="relative humidity (single run)")
    a = ap.parse_args(argv)
    if a.sweep:
        vary = {}
        for item in a.vary or ["capillary.humidity=0.02,0.2,0.4,0.7"]:
            key, sep, vals = item.partition("=")
            if not sep or not vals:
                ap.error("--vary needs KEY=V1,V2,...")
            vary[key.strip()] = [parse_value(v.strip()) for v in vals.split(",")]
        make_sweep(a.dir, vary, max(1, a.seeds), a.leaving, not a.no_failed)
    else:
        make_run(a.dir, Spec(seed=a.seed, leaving=a.leaving, variant=a.variant,
                             n_avalanches=max(0, a.avalanches), humidity=a.humidity))
    print("wrote synthetic %s in %s" % ("sweep" if a.sweep else "run", a.dir))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
