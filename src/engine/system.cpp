#include "engine/system.hpp"

#include <algorithm>
#include <numeric>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "core/parallel.hpp"
#include "core/thread_team.hpp"
#include "engine/forces.hpp"

namespace tiltdem {

namespace {
using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}
}  // namespace

double System::law_range() const {
  return dispatch_law(contact, cohesion, [](const auto& law) { return law.range(); });
}

void System::sync_interaction_range() {
  const double r = law_range();
  if (r != neighbors.range) {
    neighbors.range = r;
    neighbors.invalidate();
  }
}

void System::refresh_neighbors() {
  require_whole_step("System::refresh_neighbors");
  sync_interaction_range();
  if (neighbors.needs_rebuild(particles)) rebuild_neighbors();
}

void System::apply_inverse_policy() {
  require_whole_step("System::apply_inverse_policy");
  if (particles.size() > inverses_stored_up_to)
    particles.compute_inverses();
  else
    particles.store_inverses();
}

void System::initialize(const Vec3& gravity) {
  require_whole_step("System::initialize");
  apply_inverse_policy();  // (first: the inverses freed before the list is allocated)
  gravity_ = gravity;
  contact.dt = dt;
  neighbors.range = law_range();
  neighbors.invalidate();
  rebuild_neighbors();
  compute_forces_frozen();
}

void System::rebuild_neighbors() {
  const auto t0 = Clock::now();
  neighbors.threads = usable_threads(threads);
  neighbors.build(particles, walls);
  times_.neighbor += seconds_since(t0);
}

void System::rebuild_neighbors(std::vector<std::uint32_t>&& old_to_new) {
  const auto t0 = Clock::now();
  neighbors.renumber(old_to_new, particles.size());
  std::vector<std::uint32_t>().swap(old_to_new);  // (peak memory: gone before the new list)
  times_.neighbor += seconds_since(t0);
  rebuild_neighbors();
}

void System::compute_forces(const ForcePass& pass) {
  const auto t0 = Clock::now();
  detail::KickParams kp;
  kp.on = pass.kick;
  kp.freeze = pass.freeze;
  kp.zeroed = pass.zeroed;
  kp.records_fresh = pass.records_fresh;
  kp.h = 0.5 * dt;
  kp.g = gravity_;
  kp.ahead = pass.ahead;
  kp.ahead_ctx = pass.ahead_ctx;
  const int t = usable_threads(threads);
  dispatch_law(contact, cohesion, [&](const auto& law) {
    accumulate_pair_forces(law, contact, particles, neighbors, walls, stats_, partition_, t, kp);
  });
  times_.forces += seconds_since(t0);
}

void System::compute_forces_frozen() {
  // Evaluating the laws advances the tangential springs (xi += v_t dt, re-capping of sliding
  // contacts); that belongs to a step. Here the forces of the current state are wanted: evaluate
  // with no increment, and the springs of the pairs that touch keep their value (the force loop
  // puts them back entry by entry, without a copy of all springs). Flags (touching, bridges,
  // bonds) do follow the current configuration: a bridge stretched past its range by an edit
  // ruptures.
  contact.dt = 0.0;
  compute_forces({.freeze = true});
  contact.dt = dt;
}

void System::recompute_forces() {
  require_whole_step("System::recompute_forces");
  contact.dt = dt;
  refresh_neighbors();
  compute_forces_frozen();
}

namespace {

/// First half kick + drift of particles [a, b), the forces and torques zeroed once used (the
/// force loop then needs no pass of its own to clear them); returns the largest squared
/// displacement since the last neighbour build (when `bx` is not null), the quantity
/// NeighborList::needs_rebuild compares with (skin/2)^2, with the same arithmetic. Compiled for
/// AVX-512, AVX2 and baseline x86-64 (chosen at load time; element-wise IEEE arithmetic, so the
/// results are the same).
#if defined(__x86_64__) && !defined(TILTDEM_NO_SIMD_DISPATCH) && !defined(__AVX2__)
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#endif
double
kick_drift_range(std::size_t a, std::size_t b, double dt, Vec3 g, double* __restrict x,
                 double* __restrict y, double* __restrict z, double* __restrict vx,
                 double* __restrict vy, double* __restrict vz, double* __restrict wx,
                 double* __restrict wy, double* __restrict wz, double* __restrict fx,
                 double* __restrict fy, double* __restrict fz, double* __restrict tx,
                 double* __restrict ty, double* __restrict tz, const double* __restrict inv_mass,
                 const double* __restrict inv_inertia, const float* __restrict bx,
                 const float* __restrict by, const float* __restrict bz,
                 const double* __restrict radius, const double* __restrict mass,
                 PosR* __restrict posr, KinR* __restrict kinr, bool kick_twice) {
  const double h = 0.5 * dt;
  // kick_twice: the last step's second half kick first, with the same forces and gravity (the
  // force loop left it to this pass: System::step, next_is_step), then this step's first; two
  // kicks one after the other, as the two passes would do them.
  const auto pass = [&](auto twice) __attribute__((always_inline)) {
    detail::for_each_inverse(
        a, b, inv_mass, inv_inertia, mass,
        radius, [&](std::size_t i, double im, double ii) __attribute__((always_inline)) {
          if constexpr (decltype(twice)::value)
            detail::half_kick(h, g, im, ii, vx[i], vy[i], vz[i], wx[i], wy[i], wz[i], fx[i], fy[i],
                              fz[i], tx[i], ty[i], tz[i]);
          detail::half_kick(h, g, im, ii, vx[i], vy[i], vz[i], wx[i], wy[i], wz[i], fx[i], fy[i],
                            fz[i], tx[i], ty[i], tz[i]);
          x[i] += dt * vx[i];
          y[i] += dt * vy[i];
          z[i] += dt * vz[i];
          fx[i] = fy[i] = fz[i] = tx[i] = ty[i] = tz[i] = 0.0;
        });
  };
  if (kick_twice)
    pass(std::true_type{});
  else
    pass(std::false_type{});
  if (posr != nullptr)  // the batched fill's records (engine/batch_fill.hpp)
    batch_fill::write_records({x, y, z, vx, vy, vz, wx, wy, wz, mass, radius}, a, b, posr, kinr);
  double m = 0.0;
  if (bx != nullptr) {
    // The largest of the d2, in 8 independent running maxima (which the compiler vectorizes; a
    // maximum does not depend on the order it is taken in), then one.
    const auto d2_of = [&](std::size_t i) {
      const double dx = x[i] - bx[i], dy = y[i] - by[i], dz = z[i] - bz[i];
      return dx * dx + dy * dy + dz * dz;
    };
    double m8[8] = {};
    std::size_t i = a;
    for (; i + 8 <= b; i += 8)
      for (std::size_t q = 0; q < 8; ++q) {
        const double d2 = d2_of(i + q);
        m8[q] = (m8[q] < d2) ? d2 : m8[q];  // std::max(m8[q], d2)
      }
    for (; i < b; ++i) {
      const double d2 = d2_of(i);
      m = (m < d2) ? d2 : m;
    }
    for (const double v : m8) m = (m < v) ? v : m;
  }
  return m;
}

}  // namespace

namespace {

/// detail::half_kick_range with its arrays as (restrict) parameters, which is what lets the
/// compiler vectorize the loop. Compiled for AVX-512, AVX2 and baseline x86-64.
#if defined(__x86_64__) && !defined(TILTDEM_NO_SIMD_DISPATCH) && !defined(__AVX2__)
__attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#endif
void half_kick_arrays(std::size_t a, std::size_t b, double h, Vec3 g, double* __restrict vx,
                      double* __restrict vy, double* __restrict vz, double* __restrict wx,
                      double* __restrict wy, double* __restrict wz, const double* __restrict fx,
                      const double* __restrict fy, const double* __restrict fz,
                      const double* __restrict tx, const double* __restrict ty,
                      const double* __restrict tz, const double* __restrict inv_mass,
                      const double* __restrict inv_inertia, const double* __restrict mass,
                      const double* __restrict radius) {
  detail::for_each_inverse(
      a, b, inv_mass, inv_inertia, mass,
      radius, [&](std::size_t i, double im, double ii) __attribute__((always_inline)) {
        detail::half_kick(h, g, im, ii, vx[i], vy[i], vz[i], wx[i], wy[i], wz[i], fx[i], fy[i],
                          fz[i], tx[i], ty[i], tz[i]);
      });
}

}  // namespace

void detail::half_kick_range(std::size_t a, std::size_t b, double h, const Vec3& g,
                             const KickArrays& k) {
  half_kick_arrays(a, b, h, g, k.vx, k.vy, k.vz, k.wx, k.wy, k.wz, k.fx, k.fy, k.fz, k.tx, k.ty,
                   k.tz, k.inv_mass, k.inv_inertia, k.mass, k.radius);
}

namespace {

double kick_drift(Particles& p, std::size_t a, std::size_t b, double dt, const Vec3& g,
                  const float* bx, const float* by, const float* bz, PosR* posr, KinR* kinr,
                  bool kick_twice = false) {
  const bool stored = !p.computes_inverses();
  return kick_drift_range(a, b, dt, g, p.x.data(), p.y.data(), p.z.data(), p.vx.data(), p.vy.data(),
                          p.vz.data(), p.wx.data(), p.wy.data(), p.wz.data(), p.fx.data(),
                          p.fy.data(), p.fz.data(), p.tx.data(), p.ty.data(), p.tz.data(),
                          stored ? p.inv_mass.data() : nullptr,
                          stored ? p.inv_inertia.data() : nullptr, bx, by, bz, p.radius.data(),
                          p.mass.data(), posr, kinr, kick_twice);
}

}  // namespace

void System::require_whole_step(const char* what) const {
  if (ahead_)
    throw std::logic_error(std::string(what) +
                           ": the state is half a step ahead (the last step was told "
                           "next_is_step); call step() first");
}

detail::DriftTargets System::drift_targets() {
  const std::size_t n = particles.size();
  detail::DriftTargets d;
  if (neighbors.bx.size() == n && neighbors.built_size() == n) {
    d.bx = neighbors.bx.data();
    d.by = neighbors.by.data();
    d.bz = neighbors.bz.data();
  }
  if (partition_.wants_records(n)) {
    partition_.posr.resize(n);
    partition_.kinr.resize(n);
    d.posr = partition_.posr.data();
    d.kinr = partition_.kinr.data();
  }
  return d;
}

namespace {
/// The next step's first kick and drift, as System::step's drift pass does them, range by range
/// (the force loop's callback, detail::KickParams::ahead), with an accumulator per slot (chunk
/// or phase-B piece; the calls of one phase run at once, on different slots).
struct AheadDrift {
  Particles* p = nullptr;
  double dt = 0.0;
  Vec3 g{};
  detail::DriftTargets to;
  struct alignas(64) Slot {
    double max_d2 = 0.0;
    std::size_t drifted = 0;  // particles done
  };
  std::vector<Slot> slots;
  static void run(void* ctx, std::size_t slot, std::uint32_t a, std::uint32_t b, bool kick_twice) {
    AheadDrift& h = *static_cast<AheadDrift*>(ctx);
    const double m = kick_drift(*h.p, a, b, h.dt, h.g, h.to.bx, h.to.by, h.to.bz, h.to.posr,
                                h.to.kinr, kick_twice);
    Slot& s = h.slots[slot];
    s.max_d2 = std::max(s.max_d2, m);
    s.drifted += b - a;
  }
  /// Particles drifted: all of them (the next step skips its drift pass) or none (the loop
  /// did not call run: a law without a SIMD form).
  std::size_t drifted() const {
    std::size_t d = 0;
    for (const Slot& s : slots) d += s.drifted;
    return d;
  }
  double max_d2() const {
    double m = 0.0;
    for (const Slot& s : slots) m = std::max(m, s.max_d2);
    return m;
  }
};
}  // namespace

void System::step(const Vec3& gravity_next, bool next_is_step) {
  auto t0 = Clock::now();
  Particles& p = particles;
  const std::size_t n = p.size();
  const Vec3 g = gravity_;
  // First half kick + drift, and the largest displacement since the last build; the batched
  // fill's records written on the way (when the force loop uses them: AVX-512, small N).
  const detail::DriftTargets targets = drift_targets();
  const float *bx = targets.bx, *by = targets.by, *bz = targets.bz;
  PosR* posr = targets.posr;
  KinR* kinr = targets.kinr;
  double max_d2 = 0.0;
  const int t = usable_threads(threads);
  if (ahead_) {  // done by the last step's force loop
    max_d2 = ahead_d2_;
    ahead_ = false;
  } else if (t == 1 || n < 64) {
    max_d2 = kick_drift(p, 0, n, dt, g, bx, by, bz, posr, kinr);
  } else {
    std::vector<double> part(static_cast<std::size_t>(t), 0.0);
    // Equal particle counts, boundaries on whole cache lines of the arrays (any split gives the
    // same result). Not the force loop's chunks: those balance the rows' cost, and the bottom
    // of a pile has more contacts per particle, so the first chunk holds fewer particles (two
    // threads, N = 16 000: its drift took 38 us against 50, docs/performance.md "Session 15").
    std::vector<std::size_t> r = even_split(n, t);
    for (std::size_t c = 1; c + 1 < r.size(); ++c) r[c] &= ~std::size_t{7};
    ThreadTeam::shared().run(t, [&](int c) {
      const auto u = static_cast<std::size_t>(c);
      part[u] = kick_drift(p, r[u], r[u + 1], dt, g, bx, by, bz, posr, kinr);
    });
    for (const double v : part) max_d2 = std::max(max_d2, v);
  }
  times_.integrate += seconds_since(t0);

  sync_interaction_range();
  if (neighbors.needs_rebuild(n, max_d2)) {
    ++rebuilds_since_sort_;
    if (sort_interval > 0 && rebuilds_since_sort_ >= static_cast<std::uint64_t>(sort_interval)) {
      sort_spatially();  // rebuilds with remap
      posr = nullptr;    // the records are in the old order: the force loop rewrites them
    } else {
      rebuild_neighbors();
    }
  }

  // Forces of the new positions, and the second half kick with the gravity of the new time.
  contact.dt = dt;
  gravity_ = gravity_next;
  ForcePass pass{.kick = true, .zeroed = true, .records_fresh = posr != nullptr};
  // With next_is_step: the next step's first kick (with gravity_next, as that step would give
  // it) and drift inside this force loop, against the list as it stands after this step's
  // rebuild, as the next step's drift pass would have them.
  AheadDrift ahead;
  if (next_is_step) {
    ahead = AheadDrift{&p, dt, gravity_, drift_targets(),
                       std::vector<AheadDrift::Slot>(static_cast<std::size_t>(t))};
    pass.ahead = &AheadDrift::run;
    pass.ahead_ctx = &ahead;
  }
  compute_forces(pass);
  if (pass.ahead != nullptr) {
    const std::size_t d = ahead.drifted();
    if (d != 0 && d != n)
      throw std::logic_error("System::step: the force loop drifted " + std::to_string(d) + " of " +
                             std::to_string(n) + " particles ahead (internal error)");
    if (d == n) {
      ahead_ = true;
      ahead_d2_ = ahead.max_d2();
    }
  }
  time += dt;
  ++step_count;
}

void System::sort_spatially() {
  require_whole_step("System::sort_spatially");
  const auto t0 = Clock::now();
  Particles& p = particles;
  const std::size_t n = p.size();
  rebuilds_since_sort_ = 0;
  if (n == 0) return;
  neighbors.before_renumbering(p);  // (first: the sort's temporaries come on a smaller list)
  // Sort by cell of a grid with edge ~ one diameter: the major axis first (sort_order).
  double lo[3] = {p.x[0], p.y[0], p.z[0]}, hi[3] = {p.x[0], p.y[0], p.z[0]};
  double rmax = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    lo[0] = std::min(lo[0], p.x[i]), hi[0] = std::max(hi[0], p.x[i]);
    lo[1] = std::min(lo[1], p.y[i]), hi[1] = std::max(hi[1], p.y[i]);
    lo[2] = std::min(lo[2], p.z[i]), hi[2] = std::max(hi[2], p.z[i]);
    rmax = std::max(rmax, p.radius[i]);
  }
  // shift[a]: where axis a's cell index goes in the key (40: major, 20, 0: minor).
  int shift[3] = {0, 20, 40};  // zyx
  if (sort_order == SortOrder::longest_first) {
    int axes[3] = {2, 1, 0};  // ties keep z before y before x
    std::stable_sort(axes, axes + 3, [&](int a, int b) { return hi[a] - lo[a] > hi[b] - lo[b]; });
    for (int k = 0; k < 3; ++k) shift[axes[k]] = 40 - 20 * k;
  }
  const double inv = 1.0 / std::max(2.0 * rmax, 1e-12);
  std::vector<std::uint64_t> key(n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto cx = static_cast<std::uint64_t>(std::clamp((p.x[i] - lo[0]) * inv, 0.0, 1048575.0));
    const auto cy = static_cast<std::uint64_t>(std::clamp((p.y[i] - lo[1]) * inv, 0.0, 1048575.0));
    const auto cz = static_cast<std::uint64_t>(std::clamp((p.z[i] - lo[2]) * inv, 0.0, 1048575.0));
    key[i] = (cx << shift[0]) | (cy << shift[1]) | (cz << shift[2]);
  }
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::uint32_t a, std::uint32_t b) { return key[a] < key[b]; });
  std::vector<std::uint64_t>().swap(key);  // (peak memory: each temporary goes when done)
  std::vector<std::uint32_t> old_to_new(n);
  for (std::size_t k = 0; k < n; ++k) old_to_new[order[k]] = static_cast<std::uint32_t>(k);
  p.permute(order);
  std::vector<std::uint32_t>().swap(order);
  times_.other += seconds_since(t0);
  rebuild_neighbors(std::move(old_to_new));
}

void System::remove_particles(std::span<const std::uint8_t> flags) {
  require_whole_step("System::remove_particles");
  const std::size_t n = particles.size();
  std::vector<std::uint32_t> old_to_new(n, removed_slot);
  std::uint32_t w = 0;
  for (std::size_t i = 0; i < n; ++i)
    if (!flags[i]) old_to_new[i] = w++;
  neighbors.before_renumbering(particles);
  particles.remove_if(flags);
  rebuild_neighbors(std::move(old_to_new));
  compute_forces_frozen();
}

double System::kinetic_energy() const {
  require_whole_step("System::kinetic_energy");
  const Particles& p = particles;
  double e = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    e += 0.5 * p.mass[i] * (p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i] + p.vz[i] * p.vz[i]);
    const double ii = p.inverse_inertia(i);
    if (ii > 0.0)  // 0 marks a rotation-locked particle
      e += 0.5 / ii * (p.wx[i] * p.wx[i] + p.wy[i] * p.wy[i] + p.wz[i] * p.wz[i]);
  }
  return e;
}

}  // namespace tiltdem
