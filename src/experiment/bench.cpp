#include "experiment/bench.hpp"

#include <fmt/format.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <stdexcept>

#include "core/memory.hpp"
#include "core/thread_team.hpp"
#include "io/atomic_file.hpp"
#include "io/config.hpp"
#include "io/h5file.hpp"
#include "io/lammps_export.hpp"
#include "io/state_io.hpp"
#include "prepare/humidify.hpp"
#include "prepare/settle.hpp"

namespace tiltdem {

namespace {
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

/// The bench configuration for n spheres: the paper's box aspect, 54 R̄ square for 16 000
/// spheres, scaled with sqrt(N).
Config bench_config(std::size_t n, std::uint64_t seed) {
  Config cfg = Config::from_preset("paper-dry");
  const double side = 54.0 * std::sqrt(static_cast<double>(n) / 16000.0);
  cfg.apply_override(fmt::format("grains.count={}", n));
  cfg.apply_override(fmt::format("box.length={}", side));
  cfg.apply_override(fmt::format("box.width={}", side));
  cfg.apply_override(fmt::format("run.seed={}", seed));
  cfg.apply_override("box.height=60");  // open top: headroom so small boxes hold N
  cfg.validate();
  return cfg;
}

/// `k` x `k` copies of the settled packing of `base` side by side (in x and y) in the box of
/// `model`, with their contact history; ids are renumbered. `base` is emptied (and its memory
/// returned) before the large list is built, so that it does not count in the peak.
void tile_packing(System&& base, double lx, double ly, int k, const Model& model, System& out) {
  const Particles& b = base.particles;
  Particles& q = out.particles;
  const std::size_t nb = b.size();
  q.clear();
  q.reserve(nb * static_cast<std::size_t>(k * k));
  for (int t = 0; t < k * k; ++t) {
    const double ox = lx * (t % k), oy = ly * (t / k);
    for (std::size_t i = 0; i < nb; ++i) {
      const std::size_t s = q.add({b.x[i] + ox, b.y[i] + oy, b.z[i]}, b.radius[i], 1.0,
                                  static_cast<std::int64_t>(q.size()));
      q.mass[s] = b.mass[i];
      q.inv_mass[s] = b.inverse_mass(i);  // (q stores its inverses until initialize)
      q.inv_inertia[s] = b.inverse_inertia(i);
      q.set_vel(s, b.vel(i));
      q.set_omega(s, b.omega(i));
    }
  }
  // The tangential springs and flags of the base packing's pairs, for every tile.
  const std::vector<NeighborList::PairRecord> pairs = base.neighbors.pair_records();
  base = System{};
  release_free_memory();
  out.initialize(model.gravity(0.0));
  NeighborList& nl = out.neighbors;
  for (int t = 0; t < k * k; ++t) {
    const auto off = static_cast<std::uint32_t>(nb * static_cast<std::size_t>(t));
    for (const NeighborList::PairRecord& rec : pairs) {
      const std::uint32_t r = rec.i + off, j = rec.j + off;
      const auto* first = nl.partner.data() + nl.offset[r];
      const auto* last = nl.partner.data() + nl.offset[r + 1];
      const auto* it = std::lower_bound(first, last, j);
      if (it == last || *it != j) continue;
      const auto f = static_cast<std::size_t>(it - nl.partner.data());
      nl.xi[f] = rec.xi;
      nl.flags[f] = rec.flags;
    }
  }
  out.recompute_forces();
}

double peak_rss_bytes() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) * 1024.0;  // Linux: kilobytes
}

}  // namespace

BenchResult run_bench(const BenchOptions& opt, const LogFn& log) {
  if (opt.tile < 1 || opt.n % static_cast<std::size_t>(opt.tile * opt.tile) != 0)
    throw std::invalid_argument(fmt::format("bench: --n {} is not a multiple of --tile^2 = {}",
                                            opt.n, opt.tile * opt.tile));
  const std::size_t n_base = opt.n / static_cast<std::size_t>(opt.tile * opt.tile);
  const Config cfg = bench_config(n_base, opt.seed);
  const Model model = build_model(cfg);
  System sys = make_system(model, cfg);
  sys.threads = std::max(1, opt.threads);
  BenchResult r;
  const auto t_prep = Clock::now();
  bool loaded = false;
  if (!opt.packing_cache.empty() && std::filesystem::exists(opt.packing_cache)) {
    try {
      load_packing(opt.packing_cache, model, sys);
      loaded = sys.particles.size() == n_base;
    } catch (const std::exception& e) {
      if (log) log(fmt::format("bench: ignoring packing cache ({})", e.what()));
    }
  }
  if (!loaded) {
    const PrepareReport rep = deposit(cfg, model, sys);
    sys.initialize(model.gravity(0.0));
    SettleCriteria c;
    c.v_rest = 1e-3 * std::sqrt(model.g * model.d_mean) / model.units.velocity();
    c.ek_rest = 1e-8;
    c.ek_scale = static_cast<double>(sys.particles.size()) * (model.m_mean / model.units.mass) *
                 model.g_reduced * (model.d_mean / model.units.length);
    c.max_time = 0.5 / model.units.time;
    const SettleReport s = settle(sys, model.gravity(0.0), c);
    if (log)
      log(fmt::format("bench: deposited {} spheres, settled in {} steps ({})", rep.n, s.steps,
                      s.converged ? "at rest" : "time limit"));
    if (!opt.packing_cache.empty()) {
      StateData d;
      d.kind = StateKind::packing;
      store_system(sys, d);
      d.set_attribute("/units/length", model.units.length);
      d.set_attribute("/units/mass", model.units.mass);
      d.set_attribute("/units/time", model.units.time);
      d.set_attribute("/config", cfg.to_toml());
      write_state_file(opt.packing_cache, d);
    }
  }
  const Model* m = &model;
  Model tiled_model;
  if (opt.tile > 1) {
    const Config tcfg = bench_config(opt.n, opt.seed);
    tiled_model = build_model(tcfg);
    System tiled = make_system(tiled_model, tcfg);
    tile_packing(std::move(sys), model.box.lx, model.box.ly, opt.tile, tiled_model, tiled);
    sys = std::move(tiled);
    m = &tiled_model;
    if (log)
      log(fmt::format("bench: {} x {} copies of the {}-sphere packing: {} spheres", opt.tile,
                      opt.tile, n_base, sys.particles.size()));
  }
  sys.threads = opt.threads;
  if (opt.model == "capillary") {
    // Model A with the default parameters (capillary.* defaults of the configuration).
    sys.cohesion.capillary = make_capillary_params(CapillaryInputs{}, m->units);
    const HumidifyReport h = humidify(sys);
    if (log) log(fmt::format("bench: capillary model A, {} bridges created", h.total()));
  } else if (opt.model != "dry") {
    throw std::invalid_argument("bench: --model must be dry or capillary");
  }
  r.prepare_seconds = since(t_prep);
  if (!opt.export_dir.empty()) {
    std::filesystem::create_directories(opt.export_dir);
    write_lammps_data(opt.export_dir + "/packing.data", sys.particles, m->box, m->units);
    write_file_atomic(
        opt.export_dir + "/in.contact",
        lammps_input_lines(m->contact, m->units, sys.neighbors.skin, m->g, m->box, sys.particles));
  }
  // The order a run's preparation leaves (a cached packing may hold another one).
  if (sys.sort_interval > 0) sys.sort_spatially();
  // Timed loop.
  const Vec3 g = m->gravity(opt.tilt);
  sys.reset_phase_times();
  const auto builds0 = sys.neighbors.stats.builds;
  const auto t0 = Clock::now();
  for (std::uint64_t k = 0; k < opt.steps; ++k) sys.step(g, k + 1 < opt.steps);
  r.seconds = since(t0);
  r.n = sys.particles.size();
  r.steps = opt.steps;
  r.particle_steps_per_s = static_cast<double>(r.n * r.steps) / r.seconds;
  r.times = sys.phase_times();
  r.times.other = std::max(0.0, r.seconds - r.times.forces - r.times.neighbor - r.times.integrate);
  r.contacts_per_particle =
      2.0 * static_cast<double>(sys.contact_stats().touching) / static_cast<double>(r.n);
  r.entries_per_particle = static_cast<double>(sys.neighbors.size()) / static_cast<double>(r.n);
  r.rebuilds = sys.neighbors.stats.builds - builds0;
  r.missed_contacts = sys.neighbors.stats.missed_contacts;
  r.bridges = sys.contact_stats().bridges;
  r.peak_rss_bytes = peak_rss_bytes();
  if (opt.threads > 1) r.round_trip_ns = ThreadTeam::round_trip_ns();
  return r;
}

}  // namespace tiltdem
