#include "experiment/bench.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <filesystem>

#include "io/atomic_file.hpp"
#include "io/config.hpp"
#include "io/h5file.hpp"
#include "io/lammps_export.hpp"
#include "io/state_io.hpp"
#include "prepare/settle.hpp"

namespace tiltdem {

namespace {
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}
}  // namespace

BenchResult run_bench(const BenchOptions& opt, const LogFn& log) {
  Config cfg = Config::from_preset("paper-dry");
  // Keep the paper's box aspect: 54 R̄ square for 16 000 spheres, scaled with sqrt(N).
  const double side = 54.0 * std::sqrt(static_cast<double>(opt.n) / 16000.0);
  cfg.apply_override(fmt::format("grains.count={}", opt.n));
  cfg.apply_override(fmt::format("box.length={}", side));
  cfg.apply_override(fmt::format("box.width={}", side));
  cfg.apply_override(fmt::format("run.seed={}", opt.seed));
  cfg.apply_override("box.height=60");  // open top: headroom so small boxes hold N
  cfg.validate();
  const Model model = build_model(cfg);
  System sys = make_system(model, static_cast<int>(cfg.integer("neighbor.sort_interval")));
  sys.threads = std::max(1, opt.threads);
  BenchResult r;
  const auto t_prep = Clock::now();
  bool loaded = false;
  if (!opt.packing_cache.empty() && std::filesystem::exists(opt.packing_cache)) {
    try {
      load_packing(opt.packing_cache, model, sys);
      loaded = sys.particles.size() == opt.n;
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
  r.prepare_seconds = since(t_prep);
  if (!opt.export_dir.empty()) {
    std::filesystem::create_directories(opt.export_dir);
    write_lammps_data(opt.export_dir + "/packing.data", sys.particles, model.box, model.units);
    write_file_atomic(opt.export_dir + "/in.contact",
                      lammps_input_lines(model.contact, model.units, sys.neighbors.skin, model.g,
                                         model.box, sys.particles));
  }
  // Timed loop.
  const Vec3 g = model.gravity(0.0);
  sys.reset_phase_times();
  const auto builds0 = sys.neighbors.stats.builds;
  const auto t0 = Clock::now();
  for (std::uint64_t k = 0; k < opt.steps; ++k) sys.step(g);
  r.seconds = since(t0);
  r.n = sys.particles.size();
  r.steps = opt.steps;
  r.particle_steps_per_s = static_cast<double>(r.n * r.steps) / r.seconds;
  r.times = sys.phase_times();
  r.times.other = std::max(0.0, r.seconds - r.times.forces - r.times.neighbor - r.times.integrate);
  r.contacts_per_particle =
      2.0 * static_cast<double>(sys.contact_stats().touching) / static_cast<double>(r.n);
  r.rebuilds = sys.neighbors.stats.builds - builds0;
  r.missed_contacts = sys.neighbors.stats.missed_contacts;
  return r;
}

}  // namespace tiltdem
