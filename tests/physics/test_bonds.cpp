// [Oger] §3.2 tensile-strength bonds: a bonded contact carries tension and a tangential
// spring-dashpot up to the strength, breaks above it, and then follows the dry law.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <stdexcept>

#include "contact/cohesion.hpp"
#include "engine/system.hpp"
#include "prepare/humidify.hpp"
#include "support/dem_scenes.hpp"

using namespace tiltdem;
using tiltdem::test::glass_units;

namespace {

constexpr double rho_unit = 6.0 / std::numbers::pi;  // m = 1 for D = 1

/// Two unit spheres along x with imposed velocities (1/m = 0), sphere 1 at +x.
struct BondedPair {
  System s;
  double sigma;
  BondedPair(double strength, double overlap, const CapillaryParams& cap = {}) : sigma(strength) {
    s.particles.add({0.0, 0.0, 0.0}, 0.5, rho_unit);
    s.particles.add({1.0 - overlap, 0.0, 0.0}, 0.5, rho_unit);
    s.contact.kn = 1.0;
    s.contact.kt = 2.0 / 7.0;
    s.contact.mu = 0.4;
    s.contact.set_restitution(0.8);
    const Units u = glass_units();
    s.cohesion.bond = make_bond_params(strength * u.force(), u, 1.0);
    s.cohesion.capillary = cap;
    s.dt = s.contact.collision_time(0.5) / 50.0;
    for (std::size_t i = 0; i < 2; ++i) s.particles.inv_mass[i] = s.particles.inv_inertia[i] = 0.0;
    s.initialize({});
  }
  double gap() const { return s.particles.x[1] - s.particles.x[0] - 1.0; }
  std::uint8_t flags() const { return s.neighbors.flags.at(0); }
  bool bonded() const { return (flags() & pair_flag::bond) != 0; }
  /// Normal force on sphere 1 along +x (> 0 repulsive, < 0 tension).
  double fn() const { return s.particles.fx[1]; }
  double ft() const { return std::hypot(s.particles.fy[1], s.particles.fz[1]); }
};

}  // namespace

TEST(BondParamsBuild, strength_in_reduced_units_and_range_for_the_neighbour_list) {
  const Units u = glass_units();
  const BondParams b = make_bond_params(1e-4, u, 1.0);
  EXPECT_TRUE(b.enabled);
  EXPECT_NEAR(b.strength * u.force(), 1e-4, 1e-18);
  EXPECT_DOUBLE_EQ(b.range, 2.0 * b.strength);
  EXPECT_THROW(make_bond_params(0.0, u, 1.0), std::invalid_argument);
}

TEST(TensileBond, form_bonds_needs_bonds_enabled_and_bonds_only_touching_pairs) {
  System s;
  s.particles.add({0.0, 0.0, 0.0}, 0.5, rho_unit);
  s.particles.add({1.0 - 1e-4, 0.0, 0.0}, 0.5, rho_unit);
  s.particles.add({0.0, 1.0 + 1e-4, 0.0}, 0.5, rho_unit);
  s.contact.set_restitution(0.8);
  s.dt = 0.05;
  s.initialize({});
  EXPECT_EQ(form_bonds(s), 0u);  // disabled
  s.cohesion.bond = make_bond_params(1e-4, glass_units(), 1.0);
  EXPECT_EQ(form_bonds(s), 1u);
  EXPECT_EQ(s.contact_stats().bonds, 1u);
  EXPECT_EQ(form_bonds(s), 0u);
}

TEST(TensileBond, holds_tension_below_the_strength_breaks_above_then_follows_the_dry_law) {
  const double sigma = 1e-3;
  BondedPair p(sigma, 0.2 * sigma);
  ASSERT_EQ(form_bonds(p.s), 1u);
  EXPECT_GE(p.s.interaction_range(), 2.0 * sigma);
  const double v = 1e-5, dt = p.s.dt;
  const double bn = p.s.contact.bn(0.5);

  // Pull to a gap where the spring tension is 0.9 sigma and hold there.
  p.s.particles.vx[1] = v;
  while (p.gap() < 0.9 * sigma) p.s.step({});
  p.s.particles.vx[1] = 0.0;
  for (int k = 0; k < 2000; ++k) p.s.step({});
  EXPECT_TRUE(p.bonded());
  EXPECT_NEAR(-p.fn() / (p.gap() * 1.0), 1.0, 1e-9);  // tension k_n s, beyond contact
  EXPECT_GT(-p.fn(), 0.89 * sigma);

  // Pull on: the bond breaks when the tension would exceed the strength.
  p.s.particles.vx[1] = v;
  double max_tension = 0.0, break_gap = -1.0;
  for (int k = 0; k < 100000 && break_gap < 0.0; ++k) {
    p.s.step({});
    if (p.bonded()) {
      max_tension = std::max(max_tension, -p.fn());
    } else {
      break_gap = p.gap();
      EXPECT_EQ(p.fn(), 0.0);  // dry law: nothing at a gap
    }
  }
  ASSERT_GT(break_gap, 0.0);
  EXPECT_LE(max_tension, sigma);
  EXPECT_GT(max_tension, sigma - (bn * v + 2.0 * v * dt));
  EXPECT_NEAR(break_gap, sigma - bn * v, 2.0 * v * dt);
  std::printf("[ measured ] max tension / strength = %.6f, break gap / (strength/k_n) = %.6f\n",
              max_tension / sigma, break_gap / sigma);

  // Back into contact and apart again: no tension any more, and no new bond.
  p.s.particles.vx[1] = -v;
  while (p.gap() > -0.2 * sigma) p.s.step({});
  p.s.particles.vx[1] = v;
  while (p.gap() < 1.5 * sigma) {
    p.s.step({});
    EXPECT_GE(p.fn(), 0.0);
    EXPECT_FALSE(p.bonded());
  }
}

TEST(TensileBond, tangential_force_exceeds_coulomb_up_to_the_strength_then_breaks) {
  const double sigma = 1e-3;
  BondedPair p(sigma, 0.1 * sigma);  // F_n = 0.1 sigma, so mu F_n = 0.04 sigma
  ASSERT_EQ(form_bonds(p.s), 1u);
  const double mu_fn = 0.4 * 0.1 * sigma;
  // Shear by spinning sphere 1 about z: its contact point slides at v along y while the centres
  // (and so the overlap and F_n) stay put.
  const double v = 1e-5;
  const Vec3 spin{0.0, 0.0, v / 0.5};

  // Shear until |F_t| = 0.5 sigma > mu F_n, then hold: the bond keeps it.
  p.s.particles.set_omega(1, spin);
  while (p.ft() < 0.5 * sigma) {
    p.s.step({});
    ASSERT_TRUE(p.bonded());
  }
  EXPECT_GT(p.ft(), 10.0 * mu_fn);
  p.s.particles.set_omega(1, {});
  p.s.step({});
  const double held = p.ft();
  for (int k = 0; k < 2000; ++k) p.s.step({});
  EXPECT_TRUE(p.bonded());
  EXPECT_NEAR(p.ft() / held, 1.0, 1e-9);
  EXPECT_NEAR(p.fn() / (0.1 * sigma), 1.0, 1e-9);

  // Shear on: it breaks when F_t would exceed the strength, and slides at mu F_n after.
  p.s.particles.set_omega(1, spin);
  double max_ft = 0.0;
  bool broke = false;
  for (int k = 0; k < 100000 && !broke; ++k) {
    p.s.step({});
    if (p.bonded()) {
      max_ft = std::max(max_ft, p.ft());
    } else {
      broke = true;
    }
  }
  ASSERT_TRUE(broke);
  EXPECT_LE(max_ft, sigma * (1.0 + 1e-12));
  EXPECT_GT(max_ft, 0.99 * sigma);
  EXPECT_NEAR(p.ft() / mu_fn, 1.0, 1e-9);  // the break step already uses the dry cap
  for (int k = 0; k < 200; ++k) p.s.step({});
  EXPECT_NEAR(p.ft() / mu_fn, 1.0, 1e-9);
  EXPECT_TRUE(p.flags() & pair_flag::sliding);
  std::printf(
      "[ measured ] max |F_t| / strength while bonded = %.6f; after: |F_t| / mu F_n = %.9f\n",
      max_ft / sigma, p.ft() / mu_fn);
}

TEST(TensileBond, a_capillary_bridge_outlives_a_broken_bond) {
  CapillaryInputs in;
  const CapillaryParams cap = make_capillary_params(in, glass_units());
  const double sigma = 1e-3;  // breaks at s = 0.001 < delta0 = 0.01
  ASSERT_GT(cap.delta0, 2.0 * sigma);
  BondedPair p(sigma, 0.1 * sigma, cap);
  ASSERT_EQ(form_bonds(p.s), 1u);
  EXPECT_TRUE(p.flags() & pair_flag::bridge);
  EXPECT_EQ(p.s.interaction_range(), cap.delta0);
  const double fm = cap.fm_per_rh * 0.5;
  p.s.particles.vx[1] = 1e-5;
  while (p.bonded()) p.s.step({});
  ASSERT_GT(p.gap(), 0.0);
  ASSERT_LT(p.gap(), cap.delta0);
  EXPECT_TRUE(p.flags() & pair_flag::bridge);
  EXPECT_NEAR(-p.fn() / (fm * (1.0 - p.gap() / cap.delta0)), 1.0, 1e-9);
}
