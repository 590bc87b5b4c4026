// PHYSICS §10 T6: energy conservation of the integrator and contact laws.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "core/rng.hpp"
#include "engine/system.hpp"
#include "support/dem_scenes.hpp"

using namespace tiltdem;
using namespace tiltdem::test;

namespace {

/// Relative kinetic-energy change of one elastic head-on collision of two spheres (masses 1 and
/// mass_ratio), dt = t_c / 50, contact onset at fraction `phase` of a step.
double head_on_energy_error(double phase, double mass_ratio) {
  System s;
  const double r_i = 0.5, r_j = 0.5 * std::cbrt(mass_ratio);
  const double v0 = 1e-3;
  s.contact = contact_params(1.0, 0.0);
  const double m_j = mass_ratio;
  s.dt = s.contact.collision_time(m_j / (1.0 + m_j)) / 50.0;
  const double closing = v0 * (1.0 + 1.0 / mass_ratio);
  s.particles.add({0.0, 0.0, 0.0}, r_i, unit_density);
  s.particles.add({r_i + r_j + 0.01 + phase * closing * s.dt, 0.0, 0.0}, r_j, unit_density);
  s.particles.vx = {v0, -v0 / mass_ratio};
  s.initialize({});
  const double e0 = s.kinetic_energy();
  bool touched = false;
  for (int k = 0; k < 100000; ++k) {
    s.step({});
    const bool touching = s.particles.x[1] - s.particles.x[0] < r_i + r_j;
    touched = touched || touching;
    if (touched && !touching) break;
  }
  s.step({});
  return (s.kinetic_energy() - e0) / e0;
}

}  // namespace

TEST(EnergyConservation, elastic_head_on_collision_loses_less_than_1e_4) {
  Rng rng(20130629);
  double worst = 0.0;
  for (int k = 0; k < 40; ++k) {
    const double phase = rng.uniform();
    const double mass_ratio = k % 2 == 0 ? 1.0 : 8.0;
    const double err = head_on_energy_error(phase, mass_ratio);
    worst = std::max(worst, std::abs(err));
    EXPECT_LT(std::abs(err), 1e-4) << "phase " << phase << " mass ratio " << mass_ratio;
  }
  std::printf("[measured] T6 head-on: worst |dE_k|/E_k over 40 onset phases = %.2e\n", worst);
}

// ---- elastic gas -------------------------------------------------------------------------

namespace {

/// Number of steps of the gas run: the acceptance target, 1e5 (a tenth of it in instrumented
/// builds, with the same tolerance).
constexpr long gas_steps = 100000 / long_run_divisor;

}  // namespace

// 1000 spheres (5 % polydisperse) in a closed box at volume fraction 0.1, e = 1, mu = 0, no
// gravity, elastic walls: total energy (kinetic + overlap springs) is conserved to 1e-3.
TEST(EnergyConservation, elastic_gas_in_box_keeps_energy_within_1e_3) {
  System s;
  const double l = 17.4;  // 1000 * pi/6 / l^3 = 0.1
  Rng rng(7);
  const std::size_t n =
      random_packing(s.particles, 1000, 0.5, 0.05, {0.0, 0.0, 0.0}, {l, l, l}, 0.0, rng);
  ASSERT_EQ(n, 1000u);
  for (std::size_t i = 0; i < n; ++i)
    s.particles.set_vel(
        i, {rng.uniform(-1e-2, 1e-2), rng.uniform(-1e-2, 1e-2), rng.uniform(-1e-2, 1e-2)});
  s.walls = closed_box(l, l, l);
  s.contact = contact_params(1.0, 0.0);
  const double r_min = 0.5 * 0.95, m_min = std::pow(2.0 * r_min, 3.0);
  s.dt = s.contact.collision_time(0.5 * m_min) / 50.0;
  s.initialize({});
  const double e0 = energies(s, {}).total();
  double worst = 0.0;
  std::uint64_t contacts_seen = 0;
  for (long k = 0; k < gas_steps; ++k) {
    s.step({});
    contacts_seen += s.contact_stats().touching;
    if (k % 1000 == 999) worst = std::max(worst, std::abs(energies(s, {}).total() / e0 - 1.0));
  }
  const double final_err = energies(s, {}).total() / e0 - 1.0;
  std::printf(
      "[measured] T6 gas: %ld steps, %.0f pair-contact steps, worst |dE|/E = %.2e, "
      "final %.2e, %llu neighbour builds\n",
      gas_steps, static_cast<double>(contacts_seen), worst, final_err,
      static_cast<unsigned long long>(s.neighbors.stats.builds));
  EXPECT_GT(contacts_seen, static_cast<std::uint64_t>(gas_steps));  // it is a colliding gas
  EXPECT_LT(worst, 1e-3);
  EXPECT_EQ(s.neighbors.stats.missed_contacts, 0u);
}
