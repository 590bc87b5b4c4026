#include "engine/system.hpp"

#include <algorithm>
#include <numeric>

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
  sync_interaction_range();
  if (neighbors.needs_rebuild(particles)) rebuild_neighbors();
}

void System::initialize(const Vec3& gravity) {
  gravity_ = gravity;
  contact.dt = dt;
  neighbors.range = law_range();
  neighbors.invalidate();
  rebuild_neighbors();
  compute_forces_frozen();
}

void System::rebuild_neighbors(std::span<const std::uint32_t> old_to_new) {
  const auto t0 = Clock::now();
  neighbors.build(particles, walls, old_to_new);
  times_.neighbor += seconds_since(t0);
}

void System::compute_forces() {
  const auto t0 = Clock::now();
  dispatch_law(contact, cohesion, [&](const auto& law) {
    accumulate_pair_forces(law, contact, particles, neighbors, walls, stats_);
  });
  times_.forces += seconds_since(t0);
}

void System::compute_forces_frozen() {
  // Evaluating the laws advances the tangential springs (xi += v_t dt, re-capping of sliding
  // contacts); that belongs to a step. Here the forces of the current state are wanted: evaluate
  // with no increment and put the springs back. Flags (touching, bridges, bonds) do follow the
  // current configuration: a bridge stretched past its range by an edit ruptures.
  const std::vector<Vec3> xi = neighbors.xi, wall_xi = neighbors.wall_xi;
  contact.dt = 0.0;
  compute_forces();
  contact.dt = dt;
  for (std::size_t e = 0; e < xi.size(); ++e)
    if (neighbors.flags[e] & pair_flag::touching) neighbors.xi[e] = xi[e];
  for (std::size_t e = 0; e < wall_xi.size(); ++e)
    if (neighbors.wall_flags[e] & pair_flag::touching) neighbors.wall_xi[e] = wall_xi[e];
}

void System::recompute_forces() {
  contact.dt = dt;
  refresh_neighbors();
  compute_forces_frozen();
}

void System::step(const Vec3& gravity_next) {
  auto t0 = Clock::now();
  Particles& p = particles;
  const std::size_t n = p.size();
  const double h = 0.5 * dt;
  const Vec3 g = gravity_;
  // First half kick + drift.
  for (std::size_t i = 0; i < n; ++i) {
    const double im = p.inv_mass[i], ii = p.inv_inertia[i];
    p.vx[i] += h * (p.fx[i] * im + g.x);
    p.vy[i] += h * (p.fy[i] * im + g.y);
    p.vz[i] += h * (p.fz[i] * im + g.z);
    p.wx[i] += h * p.tx[i] * ii;
    p.wy[i] += h * p.ty[i] * ii;
    p.wz[i] += h * p.tz[i] * ii;
    p.x[i] += dt * p.vx[i];
    p.y[i] += dt * p.vy[i];
    p.z[i] += dt * p.vz[i];
  }
  times_.integrate += seconds_since(t0);

  sync_interaction_range();
  if (neighbors.needs_rebuild(particles)) {
    ++rebuilds_since_sort_;
    if (sort_interval > 0 && rebuilds_since_sort_ >= static_cast<std::uint64_t>(sort_interval)) {
      sort_spatially();  // rebuilds with remap
    } else {
      rebuild_neighbors();
    }
  }

  contact.dt = dt;
  compute_forces();

  t0 = Clock::now();
  gravity_ = gravity_next;
  const Vec3 g2 = gravity_;
  for (std::size_t i = 0; i < n; ++i) {
    const double im = p.inv_mass[i], ii = p.inv_inertia[i];
    p.vx[i] += h * (p.fx[i] * im + g2.x);
    p.vy[i] += h * (p.fy[i] * im + g2.y);
    p.vz[i] += h * (p.fz[i] * im + g2.z);
    p.wx[i] += h * p.tx[i] * ii;
    p.wy[i] += h * p.ty[i] * ii;
    p.wz[i] += h * p.tz[i] * ii;
  }
  time += dt;
  ++step_count;
  times_.integrate += seconds_since(t0);
}

void System::sort_spatially() {
  const auto t0 = Clock::now();
  Particles& p = particles;
  const std::size_t n = p.size();
  rebuilds_since_sort_ = 0;
  if (n == 0) return;
  // Sort by cell of a grid with edge ~ one diameter, z-major then y then x.
  double lo[3] = {p.x[0], p.y[0], p.z[0]};
  double rmax = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    lo[0] = std::min(lo[0], p.x[i]);
    lo[1] = std::min(lo[1], p.y[i]);
    lo[2] = std::min(lo[2], p.z[i]);
    rmax = std::max(rmax, p.radius[i]);
  }
  const double inv = 1.0 / std::max(2.0 * rmax, 1e-12);
  std::vector<std::uint64_t> key(n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto cx = static_cast<std::uint64_t>(std::clamp((p.x[i] - lo[0]) * inv, 0.0, 1048575.0));
    const auto cy = static_cast<std::uint64_t>(std::clamp((p.y[i] - lo[1]) * inv, 0.0, 1048575.0));
    const auto cz = static_cast<std::uint64_t>(std::clamp((p.z[i] - lo[2]) * inv, 0.0, 1048575.0));
    key[i] = (cz << 40) | (cy << 20) | cx;
  }
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::uint32_t a, std::uint32_t b) { return key[a] < key[b]; });
  std::vector<std::uint32_t> old_to_new(n);
  for (std::size_t k = 0; k < n; ++k) old_to_new[order[k]] = static_cast<std::uint32_t>(k);
  p.permute(order);
  times_.other += seconds_since(t0);
  rebuild_neighbors(old_to_new);
}

void System::remove_particles(std::span<const std::uint8_t> flags) {
  const std::size_t n = particles.size();
  std::vector<std::uint32_t> old_to_new(n, removed_slot);
  std::uint32_t w = 0;
  for (std::size_t i = 0; i < n; ++i)
    if (!flags[i]) old_to_new[i] = w++;
  particles.remove_if(flags);
  rebuild_neighbors(old_to_new);
  compute_forces_frozen();
}

double System::kinetic_energy() const {
  const Particles& p = particles;
  double e = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    e += 0.5 * p.mass[i] * (p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i] + p.vz[i] * p.vz[i]);
    if (p.inv_inertia[i] > 0.0)  // 0 marks a rotation-locked particle
      e += 0.5 / p.inv_inertia[i] * (p.wx[i] * p.wx[i] + p.wy[i] * p.wy[i] + p.wz[i] * p.wz[i]);
  }
  return e;
}

}  // namespace tiltdem
