#include "experiment/experiment.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>

#include "core/interrupt.hpp"
#include "core/memory.hpp"
#include "io/atomic_file.hpp"
#include "io/h5file.hpp"
#include "io/state_io.hpp"
#include "io/vtk.hpp"
#include "prepare/humidify.hpp"
#include "prepare/packing_stats.hpp"
#include "prepare/powell.hpp"
#include "prepare/settle.hpp"

namespace tiltdem {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

double wall_seconds(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

void say(const LogFn& log, const std::string& s) {
  if (log) log(s);
}

}  // namespace

System make_system(const Model& model, const Config& cfg) {
  System s;
  s.walls = model.box.walls();
  s.contact = model.contact;
  s.dt = model.dt;
  s.neighbors.skin = model.skin;
  s.cohesion = CohesionSettings{};  // packings are built dry; humidify_packing() switches
  s.neighbors.range = s.law_range();
  s.sort_interval = static_cast<int>(cfg.integer("neighbor.sort_interval"));
  s.sort_order = cfg.str("neighbor.sort_order") == "zyx" ? System::SortOrder::zyx
                                                         : System::SortOrder::longest_first;
  return s;
}

void packing_metrics(const Model& model, const System& sys, double& phi, double& z) {
  const Particles& p = sys.particles;
  std::vector<Vec3> c(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) c[i] = p.pos(i);
  const double d_mean = 2.0 * model.r_mean;
  BulkFractionParams bp;
  bp.margin = 3.0 * d_mean;
  bp.column = d_mean;
  BulkFraction bf = bulk_solid_fraction(c, p.radius, model.box.lx, model.box.ly, bp);
  if (bf.n_centres_inside == 0) {  // small box: no bulk region 3 D̄ from the walls
    bp.margin = d_mean;
    bf = bulk_solid_fraction(c, p.radius, model.box.lx, model.box.ly, bp);
  }
  phi = bf.phi;
  // Coordination in the same bulk region, counting overlapping pairs (gap <= 0).
  z = coordination(c, p.radius, 0.0, bf.region).mean;
}

PrepareReport deposit(const Config& cfg, const Model& model, System& sys) {
  PrepareReport rep;
  const auto t0 = Clock::now();
  DepositionParams dp;
  dp.lx = model.box.lx;
  dp.ly = model.box.ly;
  dp.mean_radius = model.r_mean;
  dp.dispersion = model.dispersion;
  dp.n_max = static_cast<std::size_t>(cfg.integer("grains.count"));
  dp.layer_thickness_fraction = cfg.num("prepare.layer_thickness");
  dp.n_fail = static_cast<int>(cfg.integer("prepare.n_fail"));
  dp.seed = static_cast<std::uint64_t>(cfg.integer("run.seed"));
  dp.max_height = model.box.height;  // centres up to the (open) box height
  const DepositionResult res = deposit_powell(dp);
  if (res.centres.size() < dp.n_max)
    throw ConfigError(cfg.problem(
        "grains.count",
        fmt::format("the box holds only {} of the {} spheres (Powell deposition reached the "
                    "box height {:.4g} R̄)",
                    res.centres.size(), dp.n_max, model.box.height / model.r_mean),
        "", "use fewer grains or a larger box (box.length, box.width, box.height)"));
  const double rho = model.density / model.units.density();
  sys.particles.clear();
  sys.particles.reserve(res.centres.size());
  for (std::size_t i = 0; i < res.centres.size(); ++i)
    sys.particles.add(res.centres[i], res.radii[i], rho, static_cast<std::int64_t>(i));
  rep.n = res.centres.size();
  rep.floor_areal_fraction = res.floor_areal_fraction;
  rep.deposition_seconds = wall_seconds(t0);
  return rep;
}

namespace {

SettleCriteria settle_criteria(const Config& cfg, const Model& m, std::size_t n) {
  SettleCriteria c;
  const Units& u = m.units;
  c.v_rest = cfg.num("prepare.rest_velocity") * std::sqrt(m.g * m.d_mean) / u.velocity();
  c.ek_rest = cfg.num("prepare.rest_energy");
  c.ek_scale = static_cast<double>(n) * (m.m_mean / u.mass) * m.g_reduced * (m.d_mean / u.length);
  c.max_time = cfg.num("prepare.max_settle_time") / u.time;
  c.check_every = 200;
  return c;
}

/// Test hook (tests/e2e/test_resume_nosan.cpp): with TILTDEM_TEST_INTERRUPT_AT_STEP=N in the
/// environment, the first interrupt poll (settle rest check or tilt loop) at or after engine step
/// N acts as if SIGINT had arrived, so that tests can interrupt at an exact point of the run.
void test_interrupt_hook(std::uint64_t step) {
  static const long long at = [] {
    const char* v = std::getenv("TILTDEM_TEST_INTERRUPT_AT_STEP");
    return v ? std::atoll(v) : -1LL;
  }();
  static const int sig = [] {
    const char* v = std::getenv("TILTDEM_TEST_INTERRUPT_SIGNAL");  // default SIGINT
    return v && std::atoi(v) == SIGTERM ? SIGTERM : SIGINT;
  }();
  if (at >= 0 && step >= static_cast<std::uint64_t>(at)) request_interrupt(sig);
}

/// A settle that blows up (dt too large for the stiffness) stops here with a diagnosis instead of
/// running on with non-finite positions into the packing metrics (SPEC §8). Called at every
/// rest check of the settle loop.
void check_settle_stability(const Model& model, const System& sys) {
  const Particles& p = sys.particles;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (!std::isfinite(p.x[i] + p.y[i] + p.z[i] + p.vx[i] + p.vy[i] + p.vz[i]))
      throw RunError(fmt::format(
          "unstable run while settling: particle id {} has a non-finite position or velocity at "
          "step {} (t = {:.6g} s). Fix: reduce time.dt_fraction or check the stiffness "
          "(contact.kappa)",
          p.id[i], sys.step_count, sys.time * model.units.time));
  const double d = model.d_mean / model.units.length;
  const double ov = sys.contact_stats().max_overlap;
  if (ov > 0.05 * d)
    throw RunError(fmt::format(
        "unstable run while settling: overlap {:.3g} D exceeds 5 % of D at step {} (t = {:.6g} "
        "s). Fix: stiffer grains (contact.kappa) or a smaller time.dt_fraction",
        ov / d, sys.step_count, sys.time * model.units.time));
}

/// Settles `sys` (fresh: right after deposition; else resumed from a checkpoint). On an
/// interrupt calls on_interrupt() (which writes a checkpoint) and throws Interrupted; at every
/// other rest check calls on_check() (the periodic checkpoint: a run resumed from a rest check
/// takes the decisions of an uninterrupted one, see settle()).
void settle_packing(const Config& cfg, const Model& model, System& sys, PrepareReport& rep,
                    const LogFn& log, const ProgressFn& progress, bool fresh,
                    const std::function<void()>& on_interrupt,
                    const std::function<void()>& on_check) {
  if (fresh) {
    packing_metrics(model, sys, rep.phi_before, rep.coordination);
    sys.initialize(model.gravity(0.0));
  }
  const SettleCriteria c = settle_criteria(cfg, model, sys.particles.size());
  const auto t0 = Clock::now();
  const SettleReport r = settle(
      sys, model.gravity(0.0), c,
      [&] {
        check_settle_stability(model, sys);
        test_interrupt_hook(sys.step_count);  // test hook, see its definition
        if (interrupt_requested()) return true;
        if (on_check) on_check();
        return false;
      },
      [&](const SettleReport& s) {
        if (!progress) return;
        ProgressInfo pi;
        pi.phase = "settle";
        pi.fraction = c.max_time > 0 ? std::min(1.0, s.time / c.max_time) : 0.0;
        pi.sim_time = s.time * model.units.time;
        const double w = wall_seconds(t0);
        pi.throughput = w > 0 ? static_cast<double>(s.steps * sys.particles.size()) / w : 0;
        pi.n = sys.particles.size();
        progress(pi);
      });
  if (r.interrupted) {
    if (on_interrupt) on_interrupt();
    throw Interrupted(interrupt_signal());
  }
  rep.settle_steps = sys.step_count;
  rep.settle_time_s = r.time * model.units.time;
  rep.max_speed = r.max_speed * model.units.velocity();
  rep.max_overlap = r.max_overlap / (2.0 * model.r_mean);
  rep.converged = r.converged;
  packing_metrics(model, sys, rep.phi_after, rep.coordination);
  say(log, fmt::format("settle: {} steps ({:.4g} s), {}; max speed {:.3g} m/s, max overlap "
                       "{:.3g} D, e_k {:.3g}; bulk phi {:.4f} -> {:.4f}, coordination {:.3f}",
                       r.steps, rep.settle_time_s,
                       r.converged ? "at rest" : "NOT at rest (prepare.max_settle_time reached)",
                       rep.max_speed, rep.max_overlap, r.ek_norm, rep.phi_before, rep.phi_after,
                       rep.coordination));
}

/// Creates bridges for the pairs in contact (PHYSICS §5.5.6) and/or bonds, then relaxes for
/// prepare.humidify_relax_time under the gravity of the start angle. No-op for dry runs.
void humidify_packing(const Config& cfg, const Model& model, System& sys, const LogFn& log,
                      double alpha_deg) {
  const bool bonds = model.cohesion.bond.enabled;
  if (!model.humid() && !bonds) return;
  sys.cohesion = model.cohesion;  // the packing was built dry
  sys.invalidate_neighbors();
  sys.recompute_forces();
  if (bonds && !model.bonds_at_humidify)
    say(log,
        fmt::format("bonds: {} formed between contacting pairs (after settling)", form_bonds(sys)));
  if (model.humid()) {
    humidify(sys, model.humidify_distant);  // contacts already bridged by the law count too
    say(log, fmt::format("humidify: {} bridges ({} pairs in contact)", sys.contact_stats().bridges,
                         sys.contact_stats().touching));
  }
  if (bonds && model.bonds_at_humidify)
    say(log,
        fmt::format("bonds: {} formed between contacting pairs (at humidify)", form_bonds(sys)));
  sys.recompute_forces();
  const auto steps = static_cast<std::uint64_t>(
      std::ceil(cfg.num("prepare.humidify_relax_time") / model.units.time / model.dt));
  const Vec3 g = model.gravity(alpha_deg);
  for (std::uint64_t k = 0; k < steps; ++k) sys.step(g);
  say(log, fmt::format("humidify: relaxed {} steps; max speed {:.3g} m/s", steps,
                       max_speed(sys.particles) * model.units.velocity()));
}

void put_units(const Model& m, StateData& d) {
  d.set_attribute("/units/length", m.units.length);
  d.set_attribute("/units/mass", m.units.mass);
  d.set_attribute("/units/time", m.units.time);
}

}  // namespace

PrepareReport prepare_packing(const Config& cfg, const std::string& path, const LogFn& log,
                              const ProgressFn& progress) {
  const Model model = build_model(cfg);
  System sys = make_system(model, cfg);
  PrepareReport rep = deposit(cfg, model, sys);
  say(log, fmt::format("deposit: {} spheres in {:.3f} s (Powell), floor areal fraction {:.4f}",
                       rep.n, rep.deposition_seconds, rep.floor_areal_fraction));
  settle_packing(cfg, model, sys, rep, log, progress, true, {}, {});
  StateData d;
  d.kind = StateKind::packing;
  store_system(sys, d);
  put_units(model, d);
  d.set_attribute("/config", cfg.to_toml());
  d.set_attribute("/prepare/phi_bulk", rep.phi_after);
  d.set_attribute("/prepare/coordination", rep.coordination);
  d.set_attribute("/prepare/settle_steps", static_cast<std::int64_t>(rep.settle_steps));
  d.set_attribute("/prepare/converged", static_cast<std::int64_t>(rep.converged));
  {
    // Radial distribution of the bulk, stored so packings can be compared at a glance.
    const Particles& p = sys.particles;
    std::vector<Vec3> c(p.size());
    for (std::size_t i = 0; i < p.size(); ++i) c[i] = p.pos(i);
    const double dm = 2.0 * model.r_mean;
    BulkFractionParams bp;
    bp.margin = dm;
    const BulkFraction bf = bulk_solid_fraction(c, p.radius, model.box.lx, model.box.ly, bp);
    const Rdf g = radial_distribution(c, bf.region, 3.0 * dm, 120);
    std::vector<double> r_d(g.r.size());
    for (std::size_t k = 0; k < g.r.size(); ++k) r_d[k] = g.r[k] / dm;
    d.put("/prepare/rdf_r_over_d", r_d);
    d.put("/prepare/rdf_g", g.g);
    std::size_t peak = 0;
    for (std::size_t k = 0; k < g.g.size(); ++k)
      if (g.g[k] > g.g[peak]) peak = k;
    if (!g.g.empty())
      say(log, fmt::format("packing: bulk phi {:.4f}, coordination {:.3f}, g(r) first peak {:.3f} "
                           "at r = {:.3f} D ({} reference spheres)",
                           rep.phi_after, rep.coordination, g.g[peak], r_d[peak], g.n_ref));
  }
  write_state_file(path, d);
  say(log, fmt::format("packing written to {}", path));
  return rep;
}

namespace {
void load_packing_state(const std::string& path, const Model& model, System& sys) {
  const StateData d = read_state_file(path, StateKind::packing);
  const double L = d.attribute<double>("/units/length") / model.units.length;
  const double M = d.attribute<double>("/units/mass") / model.units.mass;
  const double T = d.attribute<double>("/units/time") / model.units.time;
  restore_system(d, sys);
  Particles& p = sys.particles;
  if (L != 1.0 || M != 1.0 || T != 1.0) {
    // Different units (another stiffness or size): convert to this model's units.
    const double V = L / T, W = 1.0 / T;
    for (std::size_t i = 0; i < p.size(); ++i) {
      p.x[i] *= L, p.y[i] *= L, p.z[i] *= L;
      p.set_reference(i, p.reference(i) * L);
      p.vx[i] *= V, p.vy[i] *= V, p.vz[i] *= V;
      p.wx[i] *= W, p.wy[i] *= W, p.wz[i] *= W;
      p.radius[i] *= L;
      p.mass[i] *= M;
      if (!p.computes_inverses()) {
        p.inv_mass[i] = Particles::sphere_inv_mass(p.mass[i]);
        p.inv_inertia[i] = Particles::sphere_inv_inertia(p.mass[i], p.radius[i]);
      }
    }
    for (auto& x : sys.neighbors.xi) x *= L;
    for (auto& x : sys.neighbors.wall_xi) x *= L;
  }
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p.x[i] < 0 || p.x[i] > model.box.lx || p.y[i] < 0 || p.y[i] > model.box.ly)
      throw FileError(path, "the packing does not fit the configured box",
                      "tilt it with the box it was prepared in (box.length, box.width)");
  sys.time = 0.0;
  sys.step_count = 0;
}
}  // namespace

void load_packing(const std::string& path, const Model& model, System& sys) {
  load_packing_state(path, model, sys);
  release_free_memory();  // the file's temporaries are gone: before the list is built
  sys.invalidate_neighbors();
  sys.initialize(model.gravity(0.0));
}

// ---------------------------------------------------------------------------------------------
namespace {

constexpr const char* kTimeseriesHeader =
    "t_s,alpha_deg,beta_deg,theta_s_deg,dbeta_dalpha,ek_J,ek_norm,ek_surface_J,"
    "ek_surface_norm,mean_speed_m_s,mean_speed_surface_m_s,max_speed_m_s,n_slow,n_medium,n_fast,"
    "n_fast_surface,n_surface,n_moved,sum_displacement_m,n_ejected,n_particles,contacts,"
    "wall_contacts,sliding_fraction,bridges,bonds,active_contacts,coordination,packing_fraction,"
    "max_overlap_D";
constexpr int kTimeseriesColumns = 30;

enum class Phase : std::int64_t { settle = 1, tilt = 2, done = 3 };

class Experiment {
 public:
  Experiment(const Config& cfg, const RunOptions& opt)
      : cfg_(cfg), opt_(opt), model_(build_model(cfg)) {
    sys_ = make_system(model_, cfg);
    sys_.threads = std::max(1, opt.threads);
    det_cfg_ = detector_config(cfg);
    detector_ = AvalancheDetector(det_cfg_);
    surf_.bin_width = cfg.num("measure.slope_bin_width");
    surf_.column_width = cfg.num("measure.slope_bin_width");
    surf_.wall_exclusion = cfg.num("measure.wall_exclusion");
    surf_.depth = cfg.num("measure.surface_depth");
    const Units& u = model_.units;
    obs_.v1 = cfg.num("measure.v1") / u.velocity();
    obs_.move_distance = cfg.num("measure.move_threshold") * model_.d_mean / u.length;
    obs_.gravity = model_.g_reduced;
    obs_.mean_radius = model_.r_mean;
    rate_ = cfg.num("tilt.rate") * u.time;  // deg per reduced time
    alpha_start_ = cfg.num("tilt.start_angle");
    alpha_end_ = cfg.num("tilt.end_angle");
    rest_time_ = cfg.num("tilt.rest_time") / u.time;
    hold_steps_ =
        static_cast<std::uint64_t>(std::ceil(cfg.num("tilt.hold_time") / u.time / model_.dt));
    leaving_ = cfg.str("box.variant") == "leaving";
    interval_t_ = cfg.num("measure.interval_time") / u.time;
    interval_a_ = cfg.num("measure.interval_angle");
    snap_a_ = cfg.num("output.snapshot_angle_interval");
    snap_t_ = cfg.num("output.snapshot_time_interval") / u.time;
    snap_events_ = cfg.flag("output.snapshot_at_events");
    ckpt_interval_ = opt.checkpoint_interval_s >= 0 ? opt.checkpoint_interval_s
                                                    : cfg.num("output.checkpoint_interval");
  }

  void run();

 private:
  void log(const std::string& s) {
    say(opt_.log, s);
    log_ << s << '\n';
  }
  fs::path dir() const { return fs::path(opt_.out_dir); }
  fs::path checkpoint_path() const { return dir() / "checkpoints" / "checkpoint.h5"; }
  void setup_directory();
  void start_fresh();
  bool try_resume();
  void begin_tilt();
  void tilt_loop();
  void sample();
  void snapshot(const std::string& why);
  void check_leaving();
  void check_stability();
  void write_checkpoint();
  /// The checkpoint and log.txt (what settling writes, periodically and on an interrupt, and
  /// the tilt on an interrupt).
  void checkpoint_with_log() {
    write_checkpoint();
    write_file_atomic((dir() / "log.txt").string(), log_.str());
  }
  /// The wall-clock interval since the last checkpoint has passed (output.checkpoint_interval).
  bool checkpoint_due() const {
    return ckpt_interval_ > 0 && wall_seconds(last_ckpt_) >= ckpt_interval_;
  }
  void write_outputs(bool final);
  double alpha_at(std::uint64_t tilt_steps) const {
    return alpha_start_ + rate_ * model_.dt * static_cast<double>(tilt_steps);
  }
  double tilt_time_s() const { return (sys_.time - t_tilt0_) * model_.units.time; }

  Config cfg_;
  RunOptions opt_;
  Model model_;
  System sys_;
  DetectorConfig det_cfg_;
  AvalancheDetector detector_;
  SlopeDerivative dbeta_{0.5};
  SurfaceParams surf_;
  ObservableParams obs_;
  PrepareReport prep_;
  std::ostringstream log_;

  double rate_ = 0, alpha_start_ = 0, alpha_end_ = 0, rest_time_ = 0;
  std::uint64_t hold_steps_ = 0;  // steps at the end angle after the tilt (tilt.hold_time)
  bool leaving_ = false;
  double interval_t_ = 0, interval_a_ = 0, snap_a_ = 0, snap_t_ = 0;
  bool snap_events_ = true;
  double ckpt_interval_ = 300;

  // Protocol state (all in checkpoints).
  Phase phase_ = Phase::settle;
  std::uint64_t tilt_steps_ = 0;
  std::uint64_t held_steps_ = 0;  // steps at the end angle so far
  double alpha_ = 0;
  double t_tilt0_ = 0;      // reduced time at tilt start
  double rest_until_ = -1;  // reduced time; resting while time < rest_until_
  double next_sample_t_ = 0, next_sample_a_ = 0;
  double next_snap_t_ = 0, next_snap_a_ = 0;
  std::int64_t snapshots_ = 0;
  std::int64_t n_ejected_ = 0;
  std::int64_t avalanches_seen_ = 0;
  bool was_running_ = false;
  std::vector<double> rows_;     // time series, kTimeseriesColumns per row
  std::vector<double> ejected_;  // (t, alpha, id) triples
  std::vector<PvdEntry> pvd_;
  Clock::time_point last_ckpt_ = Clock::now();
  Clock::time_point t_start_ = Clock::now();
  std::uint64_t steps_this_session_ = 0;
};

void Experiment::setup_directory() {
  const fs::path d = dir();
  if (fs::exists(d) && !fs::is_directory(d))
    throw ConfigError(
        fmt::format("output '{}' exists and is not a directory. Fix: choose "
                    "another -o DIR.",
                    d.string()));
  const bool nonempty = fs::exists(d) && !fs::is_empty(d);
  if (nonempty && !opt_.overwrite && !opt_.resume)
    throw ConfigError(
        fmt::format("output directory '{}' already exists and is not empty. Fix: "
                    "pass --resume to continue it, --overwrite to replace it, or "
                    "choose another -o DIR.",
                    d.string()));
  if (nonempty && opt_.overwrite) {
    for (const auto& e : fs::directory_iterator(d)) fs::remove_all(e.path());
  }
  // Only the directory itself: checkpoints/ and snapshots/ are made when first written, so a run
  // refused at setup (a box too small for N, a bad packing) leaves an empty directory that the
  // corrected command may use without --overwrite.
  fs::create_directories(d);
}

void Experiment::run() {
  t_start_ = Clock::now();
  setup_directory();
  log(fmt::format("tiltdem {} ({})", TILTDEM_VERSION, TILTDEM_BUILD_FLAGS));
  log(model_.header_line());
  log(model_.describe());
  log(model_.cohesion_line());
  bool resumed = opt_.resume && try_resume();
  if (resumed) release_free_memory();  // the checkpoint's temporaries
  if (!resumed) start_fresh();
  write_file_atomic((dir() / "config.toml").string(), cfg_.to_toml());
  if (phase_ == Phase::settle) {
    settle_packing(
        cfg_, model_, sys_, prep_, [&](const std::string& s) { log(s); }, opt_.progress, !resumed,
        [&] { checkpoint_with_log(); },
        [&] {
          if (checkpoint_due()) checkpoint_with_log();
        });
    humidify_packing(
        cfg_, model_, sys_, [&](const std::string& s) { log(s); }, alpha_start_);
    begin_tilt();
    write_checkpoint();
  }
  if (phase_ == Phase::tilt) tilt_loop();
  phase_ = Phase::done;
  write_outputs(true);
  write_checkpoint();
  const double w = wall_seconds(t_start_);
  log(fmt::format("done in {:.1f} s wall clock ({:.3g} particle-steps/s); results in {}", w,
                  w > 0 ? static_cast<double>(steps_this_session_) *
                              static_cast<double>(sys_.particles.size()) / w
                        : 0.0,
                  dir().string()));
  write_file_atomic((dir() / "log.txt").string(), log_.str());
}

void Experiment::start_fresh() {
  if (!opt_.packing_path.empty()) {
    load_packing(opt_.packing_path, model_, sys_);
    log(fmt::format("packing: {} spheres from {}", sys_.particles.size(), opt_.packing_path));
    packing_metrics(model_, sys_, prep_.phi_after, prep_.coordination);
    log(fmt::format("packing: bulk phi {:.4f}, coordination {:.3f}", prep_.phi_after,
                    prep_.coordination));
    prep_.n = sys_.particles.size();
    humidify_packing(
        cfg_, model_, sys_, [&](const std::string& s) { log(s); }, alpha_start_);
    begin_tilt();
    return;
  }
  prep_ = deposit(cfg_, model_, sys_);
  log(fmt::format("deposit: {} spheres in {:.3f} s (Powell), floor areal fraction {:.4f}", prep_.n,
                  prep_.deposition_seconds, prep_.floor_areal_fraction));
  phase_ = Phase::settle;
}

void Experiment::begin_tilt() {
  phase_ = Phase::tilt;
  t_tilt0_ = sys_.time;
  tilt_steps_ = 0;
  alpha_ = alpha_start_;
  // The tilt starts in the spatial order (neighbours near in memory): a packing leaves the order
  // of its last re-sort, and a pile at rest rebuilds its list too seldom to reach the next one
  // soon (paper-dry from a settled packing, two threads: 3.92 against 3.78·10⁷ particle-steps/s;
  // docs/performance.md "Session 16"). Before the checkpoint that follows, so a resumed run has
  // this order too.
  if (sys_.sort_interval > 0) sys_.sort_spatially();
  sys_.particles.set_reference_positions();
  if (leaving_) {
    double top = 0;
    const Particles& p = sys_.particles;
    for (std::size_t i = 0; i < p.size(); ++i) top = std::max(top, p.z[i] + p.radius[i]);
    sys_.walls[wall_x1].top = top;
    log(fmt::format("leaving box: downhill wall cut at {:.4g} R̄", top / model_.r_mean));
  }
  sys_.set_gravity(model_.gravity(alpha_));
  sys_.invalidate_neighbors();
  sys_.recompute_forces();
  next_sample_t_ = sys_.time;
  next_sample_a_ = alpha_;
  next_snap_t_ = sys_.time;
  next_snap_a_ = alpha_;
  log(fmt::format("tilt: {:.4g} -> {:.4g} deg at {:.4g} deg/s, {} box, {} spheres", alpha_start_,
                  alpha_end_, model_.tilt_rate, leaving_ ? "leaving" : "retaining",
                  sys_.particles.size()));
}

void Experiment::tilt_loop() {
  const std::uint64_t total_tilt_steps =
      static_cast<std::uint64_t>(std::ceil((alpha_end_ - alpha_start_) / (rate_ * model_.dt)));
  auto t_prog = Clock::now();
  const auto t_loop = Clock::now();
  const std::uint64_t steps0 = steps_this_session_;
  while (tilt_steps_ < total_tilt_steps || held_steps_ < hold_steps_) {
    const bool holding = tilt_steps_ >= total_tilt_steps;
    if (holding) ++held_steps_;
    const bool resting = holding || sys_.time < rest_until_;
    const std::uint64_t next_tilt = tilt_steps_ + (resting ? 0 : 1);
    const double alpha_next = alpha_at(next_tilt);
    // What looks at the state after this step, decided on the values the step leaves (step
    // count + 1, time + dt: the same operation as the step's, alpha_next) before it runs: when
    // nothing does and the loop goes on, the step may do the next one's first kick and drift
    // already (System::step, next_is_step; the same bits).
    const std::uint64_t count_after = sys_.step_count + 1;
    const double time_after = sys_.time + sys_.dt;
    const bool checks = count_after % 50 == 0;
    const bool sampling = time_after >= next_sample_t_ || alpha_next >= next_sample_a_;
    const bool snapping =
        (snap_a_ > 0 && alpha_next >= next_snap_a_) || (snap_t_ > 0 && time_after >= next_snap_t_);
    const bool housekeeping = count_after % 256 == 0;  // interrupt, checkpoint, progress
    const bool last = !(next_tilt < total_tilt_steps || held_steps_ < hold_steps_);
    sys_.step(model_.gravity(alpha_next),
              !(checks || sampling || snapping || housekeeping || last));
    tilt_steps_ = next_tilt;
    alpha_ = alpha_next;
    ++steps_this_session_;
    if (checks) {
      if (leaving_) check_leaving();
      check_stability();
    }
    if (sampling) sample();
    if (snapping) {
      snapshot("interval");
      if (snap_a_ > 0)
        while (next_snap_a_ <= alpha_) next_snap_a_ += snap_a_;
      if (snap_t_ > 0)
        while (next_snap_t_ <= sys_.time) next_snap_t_ += snap_t_;
    }
    if (housekeeping) {
      test_interrupt_hook(sys_.step_count);  // test hook, see its definition
      if (interrupt_requested()) {
        checkpoint_with_log();
        write_outputs(false);
        throw Interrupted(interrupt_signal());
      }
      if (checkpoint_due()) {
        write_checkpoint();
        write_outputs(false);
      }
      if (opt_.progress && wall_seconds(t_prog) > 0.5) {
        t_prog = Clock::now();
        ProgressInfo pi;
        pi.phase = "tilt";
        pi.fraction = static_cast<double>(tilt_steps_ + held_steps_) /
                      static_cast<double>(total_tilt_steps + hold_steps_);
        pi.alpha = alpha_;
        pi.sim_time = tilt_time_s();
        const double w = wall_seconds(t_loop);
        const double done = static_cast<double>(steps_this_session_ - steps0);
        pi.throughput = w > 0 ? done * static_cast<double>(sys_.particles.size()) / w : 0;
        const double left =
            static_cast<double>(total_tilt_steps + hold_steps_ - tilt_steps_ - held_steps_);
        pi.eta_s = done > 0 ? left * w / done : -1;
        pi.n = sys_.particles.size();
        opt_.progress(pi);
      }
    }
  }
  if (rows_.empty() || rows_[rows_.size() - kTimeseriesColumns] < tilt_time_s()) sample();
}

void Experiment::sample() {
  sys_.require_whole_step("Experiment::sample");
  const Units& u = model_.units;
  const Particles& p = sys_.particles;
  const SurfaceFit fit = surface_slope(p, model_.box.lx, model_.box.ly, model_.r_mean, surf_);
  const Observables o = compute_observables(p, fit.surface, obs_);
  const double beta = fit.valid ? fit.beta_deg : std::nan("");
  const double theta = alpha_ - beta;
  const double db = fit.valid ? dbeta_.push(alpha_, beta) : std::nan("");
  const ContactStats& cs = sys_.contact_stats();
  const double n = static_cast<double>(p.size());
  EventSample es;
  es.t = tilt_time_s();
  es.alpha = alpha_;
  es.theta_s = theta;
  es.mean_speed = o.mean_speed * u.velocity();
  es.dbeta_dalpha = db;
  es.n_moved = static_cast<std::int64_t>(o.n_moved);
  es.n_ejected = n_ejected_;
  es.n_fast = static_cast<std::int64_t>(o.n_fast);
  es.n_surface = static_cast<std::int64_t>(o.n_surface);
  if (fit.valid) detector_.push(es);
  // Packing fraction: grain volume over the box volume below the mean surface height.
  double vol = 0;
  for (std::size_t i = 0; i < p.size(); ++i) vol += std::pow(p.radius[i], 3);
  vol *= 4.0 / 3.0 * std::numbers::pi;
  double h = 0;
  for (double b : fit.bin_h) h += b;
  h = fit.bin_h.empty() ? 0 : h / static_cast<double>(fit.bin_h.size()) + model_.r_mean;
  const double phi = h > 0 ? vol / (model_.box.lx * model_.box.ly * h) : 0;
  const std::uint64_t active = cs.active;
  const double row[kTimeseriesColumns] = {
      es.t,
      alpha_,
      beta,
      theta,
      db,
      o.ek * u.energy(),
      o.ek_norm,
      o.ek_surface * u.energy(),
      o.ek_surface_norm,
      es.mean_speed,
      o.mean_speed_surface * u.velocity(),
      o.max_speed * u.velocity(),
      static_cast<double>(o.n_slow),
      static_cast<double>(o.n_medium),
      static_cast<double>(o.n_fast),
      static_cast<double>(o.n_fast_surface),
      static_cast<double>(o.n_surface),
      static_cast<double>(o.n_moved),
      o.sum_displacement * u.length,
      static_cast<double>(n_ejected_),
      n,
      static_cast<double>(cs.touching),
      static_cast<double>(cs.wall_touching),
      cs.touching > 0 ? static_cast<double>(cs.sliding) / static_cast<double>(cs.touching) : 0,
      static_cast<double>(cs.bridges),
      static_cast<double>(cs.bonds),
      static_cast<double>(active),
      n > 0 ? 2.0 * static_cast<double>(cs.touching) / n : 0,
      phi,
      cs.max_overlap / (model_.d_mean / u.length),
  };
  rows_.insert(rows_.end(), row, row + kTimeseriesColumns);
  while (next_sample_t_ <= sys_.time) next_sample_t_ += interval_t_;
  while (next_sample_a_ <= alpha_) next_sample_a_ += interval_a_;
  // Events.
  const bool running = detector_.running();
  const auto n_av = static_cast<std::int64_t>(detector_.avalanches().size());
  if (running && !was_running_) {
    log(fmt::format("avalanche {} onset at alpha = {:.2f} deg, theta_m = {:.2f} deg", n_av + 1,
                    alpha_, detector_.state().current.theta_m));
    if (snap_events_) snapshot("onset");
  }
  if (n_av > avalanches_seen_) {
    const Avalanche& a = detector_.avalanches().back();
    log(fmt::format(
        "avalanche {} stopped: theta_m = {:.2f}, theta_r = {:.2f}, delta = {:.2f} "
        "deg, {:.3g} s, {} moved, {} ejected",
        a.index + 1, a.theta_m, a.theta_r, a.delta_theta, a.duration, a.n_moved, a.n_ejected));
    if (snap_events_) snapshot("stop");
    if (rest_time_ > 0) rest_until_ = sys_.time + rest_time_;
    avalanches_seen_ = n_av;
  }
  was_running_ = running;
}

void Experiment::snapshot(const std::string& why) {
  sys_.require_whole_step("Experiment::snapshot");
  const Units& u = model_.units;
  const Particles& p = sys_.particles;
  const std::size_t n = p.size();
  const double v1 = cfg_.num("measure.v1");
  VtkPoints pts;
  pts.positions.resize(n);
  std::vector<double> radius(n), id(n), vel(3 * n), speed(n), vclass(n), omega(3 * n), disp(3 * n),
      contacts(n, 0.0), bridges(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    pts.positions[i] = p.pos(i) * u.length;
    radius[i] = p.radius[i] * u.length;
    id[i] = static_cast<double>(p.id[i]);
    const Vec3 v = p.vel(i) * u.velocity();
    const Vec3 w = p.omega(i) * u.angular_velocity();
    const Vec3 dx = p.displacement(i) * u.length;
    for (int k = 0; k < 3; ++k) {
      vel[3 * i + k] = v[k];
      omega[3 * i + k] = w[k];
      disp[3 * i + k] = dx[k];
    }
    speed[i] = norm(v);
    vclass[i] = speed[i] < v1 ? 0.0 : (speed[i] < 2 * v1 ? 1.0 : 2.0);
  }
  const NeighborList& nl = sys_.neighbors;
  for (std::size_t i = 0; i + 1 < nl.offset.size(); ++i)
    for (std::uint32_t e = nl.offset[i]; e < nl.offset[i + 1]; ++e) {
      if (nl.flags[e] & pair_flag::touching) contacts[i] += 1, contacts[nl.partner[e]] += 1;
      if (nl.flags[e] & pair_flag::bridge) bridges[i] += 1, bridges[nl.partner[e]] += 1;
    }
  pts.fields = {{"radius", 1, std::move(radius)},         {"id", 1, std::move(id)},
                {"velocity", 3, std::move(vel)},          {"speed", 1, std::move(speed)},
                {"velocity_class", 1, std::move(vclass)}, {"omega", 3, std::move(omega)},
                {"displacement", 3, std::move(disp)},     {"contacts", 1, std::move(contacts)},
                {"bridges", 1, std::move(bridges)}};
  const std::string name = fmt::format("snap_{:05d}.vtp", snapshots_);
  fs::create_directories(dir() / "snapshots");
  write_vtp((dir() / "snapshots" / name).string(), pts);
  pvd_.push_back({alpha_, "snapshots/" + name});
  ++snapshots_;
  write_pvd((dir() / "snapshots.pvd").string(), pvd_);
  if (why != "interval")
    log(fmt::format("snapshot {} ({}) at alpha = {:.2f} deg", name, why, alpha_));
}

void Experiment::check_leaving() {
  sys_.require_whole_step("Experiment::check_leaving");
  n_ejected_ += static_cast<std::int64_t>(
      remove_ejected(sys_, model_.box.lx, tilt_time_s(), alpha_, ejected_));
}

void Experiment::check_stability() {
  sys_.require_whole_step("Experiment::check_stability");
  const Particles& p = sys_.particles;
  const double d = model_.d_mean / model_.units.length;
  const double ov = sys_.contact_stats().max_overlap;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (!std::isfinite(p.x[i] + p.y[i] + p.z[i] + p.vx[i] + p.vy[i] + p.vz[i]))
      throw RunError(fmt::format(
          "unstable run: particle id {} has a non-finite position or velocity at step {} (t = "
          "{:.6g} s). Fix: reduce time.dt_fraction or check the stiffness; the last good "
          "checkpoint is kept in {}",
          p.id[i], sys_.step_count, sys_.time * model_.units.time, checkpoint_path().string()));
  }
  if (ov > 0.05 * d)
    throw RunError(fmt::format(
        "unstable run: overlap {:.3g} D exceeds 5 % of D at step {} (t = {:.6g} s). Fix: stiffer "
        "grains (contact.kappa) or a smaller time.dt_fraction; the last good checkpoint is "
        "kept in {}",
        ov / d, sys_.step_count, sys_.time * model_.units.time, checkpoint_path().string()));
}

void Experiment::write_checkpoint() {
  sys_.require_whole_step("Experiment::write_checkpoint");
  StateData d;
  d.kind = StateKind::checkpoint;
  store_system(sys_, d);
  put_units(model_, d);
  d.set_attribute("/config", cfg_.to_toml());
  d.set_attribute("/protocol/phase", static_cast<std::int64_t>(phase_));
  d.set_attribute("/protocol/tilt_steps", static_cast<std::int64_t>(tilt_steps_));
  d.set_attribute("/protocol/held_steps", static_cast<std::int64_t>(held_steps_));
  d.set_attribute("/protocol/alpha", alpha_);
  d.set_attribute("/protocol/t_tilt0", t_tilt0_);
  d.set_attribute("/protocol/rest_until", rest_until_);
  d.set_attribute("/protocol/next_sample_t", next_sample_t_);
  d.set_attribute("/protocol/next_sample_a", next_sample_a_);
  d.set_attribute("/protocol/next_snap_t", next_snap_t_);
  d.set_attribute("/protocol/next_snap_a", next_snap_a_);
  d.set_attribute("/protocol/snapshots", snapshots_);
  d.set_attribute("/protocol/n_ejected", n_ejected_);
  d.set_attribute("/protocol/avalanches_seen", avalanches_seen_);
  d.set_attribute("/protocol/was_running", static_cast<std::int64_t>(was_running_));
  d.set_attribute("/protocol/downhill_top", sys_.walls[wall_x1].top);
  d.put("/protocol/detector", detector_.to_values());
  d.put("/protocol/dbeta", dbeta_.to_values());
  d.put("/protocol/timeseries", rows_, kTimeseriesColumns);
  d.put("/protocol/ejected", ejected_, 3);
  std::vector<double> pvd_t;
  for (const auto& e : pvd_) pvd_t.push_back(e.time);
  d.put("/protocol/pvd_time", pvd_t);
  d.put("/prepare/report",
        std::vector<double>{static_cast<double>(prep_.n), prep_.phi_before, prep_.phi_after,
                            prep_.coordination, static_cast<double>(prep_.settle_steps),
                            prep_.settle_time_s, prep_.max_speed, prep_.max_overlap,
                            prep_.floor_areal_fraction, prep_.converged ? 1.0 : 0.0,
                            prep_.deposition_seconds});
  fs::create_directories(checkpoint_path().parent_path());
  write_state_file(checkpoint_path(), d);
  last_ckpt_ = Clock::now();
}

namespace {
/// A resolved configuration without its full-line comments: the "# sources:" line names the file
/// the values came from, which may be spelt differently (a relative path, DIR/config.toml) for
/// the same values, so resuming compares the values only.
std::string config_values(const std::string& toml) {
  std::istringstream in(toml);
  std::string line, out;
  while (std::getline(in, line))
    if (line.empty() || line[0] != '#') out += line + '\n';
  return out;
}
}  // namespace

bool Experiment::try_resume() {
  const fs::path cp = checkpoint_path();
  if (!fs::exists(cp)) {
    log("resume: no checkpoint yet, starting from the beginning");
    return false;
  }
  const StateData d = read_state_file(cp, StateKind::checkpoint);
  if (config_values(d.attribute<std::string>("/config")) != config_values(cfg_.to_toml()))
    throw ConfigError(fmt::format(
        "cannot resume '{}': its configuration differs from this one. Fix: resume with the "
        "same configuration and --set options (see {}/config.toml), or use --overwrite.",
        dir().string(), dir().string()));
  // Keep the log of the interrupted session(s): log.txt is rewritten from log_ when this one ends.
  if (std::ifstream old(dir() / "log.txt"); old) {
    std::ostringstream prev;
    prev << old.rdbuf();
    log_.str(prev.str() + log_.str());
    log_.seekp(0, std::ios_base::end);
  }
  phase_ = static_cast<Phase>(d.attribute<std::int64_t>("/protocol/phase"));
  sys_.walls[wall_x1].top = d.attribute<double>("/protocol/downhill_top");
  // The law (and so the neighbour range) must be the one of the phase before restoring.
  sys_.cohesion = phase_ == Phase::settle ? CohesionSettings{} : model_.cohesion;
  sys_.neighbors.range = sys_.law_range();
  restore_system(d, sys_);
  tilt_steps_ = static_cast<std::uint64_t>(d.attribute<std::int64_t>("/protocol/tilt_steps"));
  held_steps_ = static_cast<std::uint64_t>(d.attribute<std::int64_t>("/protocol/held_steps"));
  alpha_ = d.attribute<double>("/protocol/alpha");
  t_tilt0_ = d.attribute<double>("/protocol/t_tilt0");
  rest_until_ = d.attribute<double>("/protocol/rest_until");
  next_sample_t_ = d.attribute<double>("/protocol/next_sample_t");
  next_sample_a_ = d.attribute<double>("/protocol/next_sample_a");
  next_snap_t_ = d.attribute<double>("/protocol/next_snap_t");
  next_snap_a_ = d.attribute<double>("/protocol/next_snap_a");
  snapshots_ = d.attribute<std::int64_t>("/protocol/snapshots");
  n_ejected_ = d.attribute<std::int64_t>("/protocol/n_ejected");
  avalanches_seen_ = d.attribute<std::int64_t>("/protocol/avalanches_seen");
  was_running_ = d.attribute<std::int64_t>("/protocol/was_running") != 0;
  detector_ = AvalancheDetector::from_values(det_cfg_, d.get<double>("/protocol/detector"));
  dbeta_ = SlopeDerivative::from_values(d.get<double>("/protocol/dbeta"));
  rows_ = d.get<double>("/protocol/timeseries", kTimeseriesColumns);
  ejected_ = d.get<double>("/protocol/ejected", 3);
  pvd_.clear();
  std::int64_t k = 0;
  for (double t : d.get<double>("/protocol/pvd_time"))
    pvd_.push_back({t, fmt::format("snapshots/snap_{:05d}.vtp", k++)});
  const auto& r = d.get<double>("/prepare/report");
  if (r.size() == 11) {
    prep_.n = static_cast<std::size_t>(r[0]);
    prep_.phi_before = r[1], prep_.phi_after = r[2], prep_.coordination = r[3];
    prep_.settle_steps = static_cast<std::uint64_t>(r[4]);
    prep_.settle_time_s = r[5], prep_.max_speed = r[6], prep_.max_overlap = r[7];
    prep_.floor_areal_fraction = r[8], prep_.converged = r[9] != 0;
    prep_.deposition_seconds = r[10];
  }
  log(fmt::format("resume: from {} at t = {:.6g} s, alpha = {:.3f} deg (step {})", cp.string(),
                  sys_.time * model_.units.time, alpha_, sys_.step_count));
  return true;
}

void Experiment::write_outputs(bool final) {
  // Time series.
  {
    std::ostringstream s;
    s.precision(10);
    s << kTimeseriesHeader << '\n';
    for (std::size_t r = 0; r + kTimeseriesColumns <= rows_.size(); r += kTimeseriesColumns) {
      for (int c = 0; c < kTimeseriesColumns; ++c) {
        if (c) s << ',';
        const double v = rows_[r + static_cast<std::size_t>(c)];
        if (std::isnan(v))
          s << "nan";
        else
          s << v;
      }
      s << '\n';
    }
    write_file_atomic((dir() / "timeseries.csv").string(), s.str());
  }
  const EventResult ev = detector_.finalize();
  write_file_atomic((dir() / "events.csv").string(), events_csv(ev));
  if (leaving_) {
    std::ostringstream s;
    s.precision(10);
    s << "t_s,alpha_deg,id\n";
    for (std::size_t k = 0; k + 3 <= ejected_.size(); k += 3)
      s << ejected_[k] << ',' << ejected_[k + 1] << ','
        << static_cast<std::int64_t>(ejected_[k + 2]) << '\n';
    write_file_atomic((dir() / "ejected.csv").string(), s.str());
  }
  nlohmann::ordered_json j;
  j["program"] = std::string("tiltdem ") + TILTDEM_VERSION;
  j["complete"] = final;
  j["seed"] = cfg_.integer("run.seed");
  j["n_grains"] = prep_.n;
  j["n_final"] = sys_.particles.size();
  j["groups"] = {{"kappa", model_.kappa},
                 {"restitution", model_.restitution},
                 {"friction", model_.mu},
                 {"wall_friction", model_.mu_wall},
                 {"omega_sqrt_d_over_g", model_.omega_group},
                 {"L_over_D", model_.box.lx / (2 * model_.r_mean)},
                 {"W_over_D", model_.box.ly / (2 * model_.r_mean)},
                 {"H_over_D", model_.box.height / (2 * model_.r_mean)},
                 {"dt_over_tc", model_.dt / model_.tc},
                 {"capillary_model", model_.capillary_model},
                 {"humidity", model_.humid() ? model_.capillary_inputs.humidity : 0.0},
                 {"bond_number", model_.bond_number},
                 {"range_fraction", model_.range_fraction},
                 {"bridge_work", model_.bridge_work},
                 {"bonds", model_.cohesion.bond.enabled}};
  j["packing"] = {{"phi_bulk", prep_.phi_after},
                  {"phi_bulk_before_settle", prep_.phi_before},
                  {"coordination", prep_.coordination},
                  {"settle_steps", prep_.settle_steps},
                  {"settled", prep_.converged}};
  nlohmann::ordered_json av = nlohmann::ordered_json::array();
  for (const Avalanche& a : ev.avalanches)
    av.push_back({{"index", a.index},
                  {"finished", a.finished},
                  {"theta_m_deg", a.theta_m},
                  {"theta_r_deg", a.theta_r},
                  {"delta_theta_deg", a.delta_theta},
                  {"alpha_onset_deg", a.alpha_onset},
                  {"alpha_stop_deg", a.alpha_stop},
                  {"t_onset_s", a.t_onset},
                  {"duration_s", a.duration},
                  {"n_moved", a.n_moved},
                  {"n_ejected", a.n_ejected}});
  j["avalanches"] = av;
  if (!ev.avalanches.empty()) {
    j["theta_m_deg"] = ev.avalanches.front().theta_m;
    j["theta_r_deg"] = ev.avalanches.front().theta_r;
    j["delta_theta_deg"] = ev.avalanches.front().delta_theta;
  } else {
    j["theta_m_deg"] = nullptr;
    j["theta_r_deg"] = nullptr;
    j["delta_theta_deg"] = nullptr;
  }
  j["n_avalanches"] = ev.avalanches.size();
  j["n_precursors"] = ev.precursors.size();
  j["n_ejected"] = n_ejected_;
  j["final_alpha_deg"] = alpha_;
  j["missed_contacts"] = sys_.neighbors.stats.missed_contacts;
  write_file_atomic((dir() / "summary.json").string(), j.dump(2) + "\n");
  write_walls_vtp((dir() / "walls.vtp").string(), model_.box.lx * model_.units.length,
                  model_.box.ly * model_.units.length, model_.box.height * model_.units.length,
                  std::min(sys_.walls[wall_x1].top, model_.box.height) * model_.units.length);
}

}  // namespace

DetectorConfig detector_config(const Config& cfg) {
  const double v1 = cfg.num("measure.v1");
  DetectorConfig d = DetectorConfig::from_v1(v1, cfg.num("measure.stop_duration"));
  d.v_on = cfg.num("measure.onset_velocity_factor") * v1;
  d.v_off = cfg.num("measure.stop_velocity_factor") * v1;
  d.dbeta_on = cfg.num("measure.onset_slope_rate");
  d.precursor_fraction = cfg.num("measure.precursor_fraction");
  return d;
}

std::vector<EventSample> read_event_samples(const std::filesystem::path& timeseries) {
  std::ifstream in(timeseries);
  if (!in)
    throw FileError(timeseries, "cannot be read",
                    "give a run directory of `tiltdem run` or `tiltdem tilt` (it holds "
                    "timeseries.csv once the tilt has begun)");
  const auto split = [](const std::string& line) {
    std::vector<std::string> f;
    std::size_t a = 0;
    for (std::size_t b; (b = line.find(',', a)) != std::string::npos; a = b + 1)
      f.push_back(line.substr(a, b - a));
    f.push_back(line.substr(a));
    return f;
  };
  const char* damaged = "the file is truncated or damaged: restore it, or run the experiment again";
  std::string line;
  std::getline(in, line);
  const std::vector<std::string> head = split(line);
  const auto column = [&](const char* name) {
    const auto it = std::find(head.begin(), head.end(), name);
    if (it == head.end())
      throw FileError(timeseries, fmt::format("no column '{}' in the header line", name),
                      "it is not a tiltdem time series, or its first line is damaged");
    return static_cast<std::size_t>(it - head.begin());
  };
  const std::size_t c_t = column("t_s"), c_alpha = column("alpha_deg"),
                    c_theta = column("theta_s_deg"), c_speed = column("mean_speed_m_s"),
                    c_db = column("dbeta_dalpha"), c_moved = column("n_moved"),
                    c_ejected = column("n_ejected"), c_fast = column("n_fast"),
                    c_surface = column("n_surface");
  std::vector<EventSample> out;
  for (std::size_t no = 2; std::getline(in, line); ++no) {
    if (line.empty()) continue;
    const std::vector<std::string> f = split(line);
    if (f.size() != head.size())
      throw FileError(
          timeseries,
          fmt::format("line {}: {} fields, the header has {}", no, f.size(), head.size()), damaged);
    const auto num = [&](std::size_t c) {
      const char* s = f[c].c_str();
      char* end = nullptr;
      const double v = std::strtod(s, &end);
      if (f[c].empty() || *end != '\0')
        throw FileError(
            timeseries,
            fmt::format("line {}, column '{}': '{}' is not a number", no, head[c], f[c]), damaged);
      return v;
    };
    const auto count = [&](std::size_t c) {
      const double v = num(c);
      if (!(v >= 0 && v <= 9.0e15 && v == std::floor(v)))  // (a cast of nan would be undefined)
        throw FileError(timeseries,
                        fmt::format("line {}, column '{}': '{}' is not a count", no, head[c], f[c]),
                        damaged);
      return static_cast<std::int64_t>(v);
    };
    EventSample s;
    s.t = num(c_t), s.alpha = num(c_alpha), s.theta_s = num(c_theta);
    s.mean_speed = num(c_speed), s.dbeta_dalpha = num(c_db);
    s.n_moved = count(c_moved), s.n_ejected = count(c_ejected), s.n_fast = count(c_fast);
    s.n_surface = count(c_surface);
    if (std::isnan(s.theta_s)) continue;  // no surface fit: the run did not feed the detector
    if (!out.empty() && !(s.t > out.back().t))
      throw FileError(timeseries, fmt::format("line {}: t_s = {} does not increase", no, s.t),
                      damaged);
    out.push_back(s);
  }
  return out;
}

std::size_t remove_ejected(System& sys, double lx, double t, double alpha,
                           std::vector<double>& ejected) {
  const Particles& p = sys.particles;
  std::vector<std::uint8_t> out(p.size(), 0);
  std::size_t n = 0;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p.x[i] > lx + p.radius[i]) {
      out[i] = 1;
      ejected.push_back(t);
      ejected.push_back(alpha);
      ejected.push_back(static_cast<double>(p.id[i]));
      ++n;
    }
  if (n > 0) sys.remove_particles(out);
  return n;
}

void run_experiment(const Config& cfg, const RunOptions& opt) {
  Experiment e(cfg, opt);
  e.run();
}

}  // namespace tiltdem
