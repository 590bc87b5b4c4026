// PHYSICS §10 T7-T12: capillary bridges (Kelvin radius, force laws, life cycle through the engine,
// persistence across rebuilds, equilibrium of a hanging sphere, Newton 3 and energy).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "contact/capillary.hpp"
#include "contact/cohesion.hpp"
#include "engine/system.hpp"
#include "prepare/humidify.hpp"
#include "support/dem_scenes.hpp"

using namespace tiltdem;
using tiltdem::test::glass_units;  // 1 mm glass beads, kappa = 2e5 (PHYSICS §1)

namespace {

constexpr double pi = std::numbers::pi;
constexpr double rho_unit = 6.0 / pi;  // reduced density giving m = 1 for D = 1

/// The pair geometry a cohesion policy sees (no velocities).
PairKinematics pair_at_gap(double r_i, double r_j, double gap) {
  PairKinematics k{};
  k.n = {1.0, 0.0, 0.0};
  k.delta = -gap;
  k.m_eff = 1.0;
  k.r_i = r_i;
  k.r_j = r_j;
  k.r_h = r_j == 0.0 ? 2.0 * r_i : 2.0 * r_i * r_j / (r_i + r_j);
  k.mu = 0.4;
  return k;
}

/// Pair entry (slot i < slot j) of two particles given by id; nullptr if not listed.
std::uint8_t* pair_flags(System& s, std::int64_t id_a, std::int64_t id_b) {
  std::uint32_t a = 0, b = 0;
  for (std::size_t k = 0; k < s.particles.size(); ++k) {
    if (s.particles.id[k] == id_a) a = static_cast<std::uint32_t>(k);
    if (s.particles.id[k] == id_b) b = static_cast<std::uint32_t>(k);
  }
  if (a > b) std::swap(a, b);
  NeighborList& nl = s.neighbors;
  for (std::uint32_t e = nl.offset[a]; e < nl.offset[a + 1]; ++e)
    if (nl.partner[e] == b) return &nl.flags[e];
  return nullptr;
}

std::size_t slot_of(const System& s, std::int64_t id) {
  for (std::size_t k = 0; k < s.particles.size(); ++k)
    if (s.particles.id[k] == id) return k;
  return s.particles.size();
}

void make_kinematic(System& s) {
  for (std::size_t i = 0; i < s.particles.size(); ++i) {
    s.particles.inv_mass[i] = 0.0;  // velocities stay as imposed
    s.particles.inv_inertia[i] = 0.0;
  }
}

void set_contact(System& s, double e, double mu) {
  s.contact.kn = 1.0;
  s.contact.kt = 2.0 / 7.0;
  s.contact.mu = mu;
  s.contact.mu_wall = mu;
  s.contact.set_restitution(e);
}

CapillaryParams paper_literal(double rh, double strength_scale = 1.0) {
  CapillaryInputs in;
  in.humidity = rh;
  in.strength_scale = strength_scale;
  return make_capillary_params(in, glass_units());
}

}  // namespace

// ---- T7 ---------------------------------------------------------------------------------------

TEST(KelvinRadius, matches_reference_values_at_20C) {
  const CapillaryInputs in;
  const double rk5 =
      capillary::kelvin_radius(0.5, in.surface_tension, in.molar_volume, in.temperature);
  const double rk7 =
      capillary::kelvin_radius(0.7, in.surface_tension, in.molar_volume, in.temperature);
  EXPECT_NEAR(rk5 / 0.777e-9, 1.0, 0.002);
  EXPECT_NEAR(rk7 / 1.510e-9, 1.0, 0.002);
  EXPECT_EQ(capillary::kelvin_radius(0.0, 0.07, 1e-5, 293.0), 0.0);
}

// ---- T8 ---------------------------------------------------------------------------------------

// The table of PHYSICS §5.2 was computed with a Kelvin prefactor gamma V_m/(R T) = 0.5387 nm; the
// constants stated there (gamma = 0.0728 N/m, V_m = 18.05e-6 m^3/mol, T = 293.15 K) give
// 0.5391 nm, i.e. values 0.07 % higher, which moves the last printed digit of 7 entries (the table
// in docs/humidity.md is the one of the default constants). Here: every printed digit with the
// table's prefactor, and within 0.2 % (the T7 tolerance) with the default constants.
TEST(LinearModel, table_of_physics_5_2_to_the_printed_digits) {
  struct Row {
    double rh, rk_nm, ratio, phys_nm, eps;
  };
  const Row table[] = {
      {0.02, 0.138, 0.842, 0.116, 0.0018}, {0.10, 0.234, 0.813, 0.190, 0.0030},
      {0.20, 0.335, 0.795, 0.266, 0.0042}, {0.30, 0.447, 0.784, 0.351, 0.0055},
      {0.40, 0.588, 0.778, 0.457, 0.0072}, {0.50, 0.777, 0.780, 0.606, 0.0095},
      {0.60, 1.055, 0.795, 0.838, 0.0132}, {0.70, 1.510, 0.841, 1.269, 0.0200},
  };
  const CapillaryInputs in;  // paper-literal defaults
  CapillaryInputs table_in = in;
  table_in.molar_volume = 0.5387e-9 * capillary::gas_constant * in.temperature / in.surface_tension;
  for (const Row& t : table) {
    const LinearModelRow r = linear_model_row(table_in, t.rh);
    EXPECT_NEAR(r.kelvin_radius * 1e9, t.rk_nm, 0.0005 + 1e-12) << "RH " << t.rh;
    EXPECT_NEAR(r.fm_ratio, t.ratio, 0.0005 + 1e-12) << "RH " << t.rh;
    EXPECT_NEAR(r.range_phys * 1e9, t.phys_nm, 0.0005 + 1e-12) << "RH " << t.rh;
    EXPECT_NEAR(r.delta0_over_rmean, t.eps, 0.00005 + 1e-12) << "RH " << t.rh;
    const LinearModelRow d = linear_model_row(in, t.rh);
    EXPECT_NEAR(d.kelvin_radius * 1e9 / t.rk_nm, 1.0, 0.002) << "RH " << t.rh;
    EXPECT_NEAR(d.fm_ratio / t.ratio, 1.0, 0.002) << "RH " << t.rh;
    EXPECT_NEAR(d.range_phys * 1e9 / t.phys_nm, 1.0, 0.002) << "RH " << t.rh;
    EXPECT_NEAR(d.delta0_over_rmean / t.eps, 1.0, 0.03) << "RH " << t.rh;  // 2 digits printed
  }
  // S for R_mean = 0.5 mm: ~7.9e3 (PHYSICS §5.3).
  EXPECT_NEAR(range_scale_from_reference(in) / 7.9e3, 1.0, 0.01);
  // With l_n = R_mean the ratio is 0.9990-0.9997 (PHYSICS §0 A4).
  CapillaryInputs big = in;
  big.norm_length = 0.5e-3;
  for (double rh : {0.02, 0.7}) {
    const double r = linear_model_row(big, rh).fm_ratio;
    EXPECT_GE(r, 0.9990 - 5e-5);
    EXPECT_LE(r, 0.9997 + 5e-5);
  }
}

TEST(LinearModel, contact_force_of_a_half_millimetre_sphere_pair) {
  EXPECT_NEAR(capillary::contact_force(0.0728, 0.84, 0.5e-3), 1.92e-4, 0.005e-4);
}

TEST(LinearModel, force_curve_is_flat_in_contact_and_linear_to_zero_at_delta0) {
  const Units u = glass_units();
  for (double rh : {0.2, 0.5, 0.7}) {
    const CapillaryParams p = paper_literal(rh);
    const CapillaryLinear law{p};
    const double r = 0.5e-3 / u.length;  // R = 0.5 mm
    const double f0 = capillary::contact_force(0.0728, std::cos(32.86 * pi / 180.0), 0.5e-3);
    const double ratio = p.fm_ratio;
    const double x[] = {-0.5, 0.0, 0.25, 0.5, 0.999, 1.0};
    const double expect[] = {1.0, 1.0, 0.75, 0.5, 0.001, 0.0};
    for (int c = 0; c < 6; ++c) {
      std::uint8_t flags = pair_flag::bridge;
      const PairKinematics k = pair_at_gap(r, r, x[c] * p.delta0);
      const double f = law.force(k, flags) * u.force();
      EXPECT_NEAR(f / f0, expect[c] * ratio, 1e-12) << "RH " << rh << " s/delta0 " << x[c];
      EXPECT_EQ((flags & pair_flag::bridge) != 0, x[c] < 1.0) << "s/delta0 " << x[c];
    }
    // The SI formula agrees with the policy.
    const double fm = ratio * f0;
    EXPECT_NEAR(capillary::linear_force(0.25 * p.range_scale * p.range_phys_si, fm,
                                        p.range_scale * p.range_phys_si) /
                    fm,
                0.75, 1e-12);
  }
}

TEST(LinearModel, derjaguin_range_is_two_kelvin_radii_cos_theta) {
  CapillaryInputs in;
  in.range_convention = RangeConvention::derjaguin;
  in.range_scale = 1.0;
  in.humidity = 0.5;
  const CapillaryParams p = make_capillary_params(in, glass_units());
  EXPECT_NEAR(p.range_phys_si / (2.0 * 0.777e-9 * 0.84), 1.0, 0.002);
  EXPECT_NEAR(p.delta0 * glass_units().length, p.range_phys_si, 1e-24);
}

TEST(LinearModel, strength_scale_scales_the_force_not_the_range) {
  const CapillaryParams a = paper_literal(0.4, 1.0), b = paper_literal(0.4, 1e-3);
  EXPECT_NEAR(b.fm_per_rh / a.fm_per_rh, 1e-3, 1e-15);
  EXPECT_EQ(a.delta0, b.delta0);
}

namespace {
struct AltCase {
  CapillaryModel model;
  double r1, r2;  // [m]
};
double alt_expected(CapillaryModel m, double s, double r1, double r2, double v) {
  // The formulas of PHYSICS §5.4 written out again, independently of the library.
  const double gamma = 0.0728, theta = 32.86 * pi / 180.0, ct = std::cos(theta);
  const double rh = 2.0 * r1 * r2 / (r1 + r2);
  const double lian = (1.0 + theta / 2.0) * std::cbrt(v);
  const double sp = std::max(s, 0.0);
  switch (m) {
    case CapillaryModel::exponential: {
      if (s >= lian) return 0.0;
      const double ratio = std::max(r1, r2) / std::min(r1, r2);
      const double lambda = 0.9 * std::pow(ratio, -0.5) * std::sqrt(v / rh);
      return 2.0 * pi * gamma * ct * std::sqrt(r1 * r2) * std::exp(-sp / lambda);
    }
    case CapillaryModel::willett: {
      const double vs = v / (rh * rh * rh);
      const double rupt =
          rh * (1.0 + theta / 2.0) * (std::pow(vs, 1.0 / 3.0) + 0.1 * std::pow(vs, 2.0 / 3.0));
      if (s >= rupt) return 0.0;
      const double sh = sp * std::sqrt(rh / v);
      return 2.0 * pi * rh * gamma * ct / (1.0 + 1.05 * sh + 2.5 * sh * sh);
    }
    case CapillaryModel::mikami: {
      if (s >= lian) return 0.0;
      const double big = std::max(r1, r2);
      const double vs = v / (big * big * big);
      const double a = -1.1 * std::pow(vs, -0.53);
      const double b =
          (-0.148 * std::log(vs) - 0.96) * theta * theta - 0.0082 * std::log(vs) + 0.48;
      const double c = 0.0018 * std::log(vs) + 0.078;
      return pi * gamma * std::sqrt(r1 * r2) * (c + std::exp(a * sp / big + b));
    }
    default:
      return 0.0;
  }
}
double alt_rupture(CapillaryModel m, double r1, double r2, double v) {
  const double theta = 32.86 * pi / 180.0;
  if (m == CapillaryModel::willett)
    return capillary::willett_rupture_distance(2.0 * r1 * r2 / (r1 + r2), v, theta);
  return capillary::lian_rupture_distance(v, theta);
}
}  // namespace

TEST(AlternativeModels, forces_at_sample_gaps_match_their_formulas) {
  const Units u = glass_units();
  const double v = 1e-12;  // V_b = 1e-3 mm^3
  const AltCase cases[] = {
      {CapillaryModel::exponential, 0.45e-3, 0.55e-3},
      {CapillaryModel::exponential, 0.5e-3, 0.5e-3},
      {CapillaryModel::willett, 0.45e-3, 0.55e-3},
      {CapillaryModel::willett, 0.5e-3, 0.5e-3},
      {CapillaryModel::mikami, 0.45e-3, 0.55e-3},
      {CapillaryModel::mikami, 0.5e-3, 0.5e-3},
  };
  for (const AltCase& c : cases) {
    CapillaryInputs in;
    in.model = c.model;
    in.bridge_volume = v;
    in.min_radius = 0.45e-3;
    const CapillaryParams p = make_capillary_params(in, u);
    const double rupt = alt_rupture(c.model, c.r1, c.r2, v);
    EXPECT_LE(rupt / u.length, p.max_range * (1.0 + 1e-12));
    const PairKinematics k0 = pair_at_gap(c.r1 / u.length, c.r2 / u.length, 0.0);
    const double rupt_red = capillary_rupture_distance(p, k0);
    EXPECT_NEAR(rupt_red * u.length / rupt, 1.0, 1e-12);
    for (double x : {-0.1, 0.0, 0.1, 0.5, 0.9, 0.999, 1.0, 1.2}) {
      const double s_red = x * rupt_red;
      const double want = x >= 1.0 ? 0.0 : alt_expected(c.model, s_red * u.length, c.r1, c.r2, v);
      std::uint8_t flags = pair_flag::bridge;
      const PairKinematics k = pair_at_gap(c.r1 / u.length, c.r2 / u.length, s_red);
      const double got = capillary_bridge_force(p, k, s_red) * u.force();
      double via_policy = 0.0;
      switch (c.model) {
        case CapillaryModel::exponential:
          via_policy = CapillaryExponential{p}.force(k, flags);
          break;
        case CapillaryModel::willett:
          via_policy = CapillaryWillett{p}.force(k, flags);
          break;
        default:
          via_policy = CapillaryMikami{p}.force(k, flags);
          break;
      }
      const double tol = 1e-10 * std::abs(want) + 1e-20;
      EXPECT_NEAR(got, want, tol) << int(c.model) << " s/s_rupt " << x;
      EXPECT_NEAR(via_policy * u.force(), want, tol) << int(c.model) << " s/s_rupt " << x;
      EXPECT_EQ((flags & pair_flag::bridge) != 0, x < 1.0) << int(c.model) << " x " << x;
    }
    // The SI functions agree too.
    const double s = 0.3 * rupt;
    double si = 0.0;
    if (c.model == CapillaryModel::exponential)
      si = capillary::exponential_force(s, c.r1, c.r2, 0.0728, p.theta, v, 0.9);
    if (c.model == CapillaryModel::willett)
      si = capillary::willett_force(s, 2.0 * c.r1 * c.r2 / (c.r1 + c.r2), 0.0728, p.theta, v);
    if (c.model == CapillaryModel::mikami)
      si = capillary::mikami_force(s, c.r1, c.r2, 0.0728, p.theta, v);
    EXPECT_NEAR(si, alt_expected(c.model, s, c.r1, c.r2, v), 1e-12 * si);
  }
}

TEST(AlternativeModels, equal_spheres_give_f0_at_contact_for_b_and_c) {
  const Units u = glass_units();
  for (CapillaryModel m : {CapillaryModel::exponential, CapillaryModel::willett}) {
    CapillaryInputs in;
    in.model = m;
    in.bridge_volume = 1e-12;
    const CapillaryParams p = make_capillary_params(in, u);
    const PairKinematics k = pair_at_gap(0.5, 0.5, 0.0);
    EXPECT_NEAR(capillary_contact_force(p, k) * u.force() / 1.92e-4, 1.0, 0.003);
  }
}

TEST(AlternativeModels, need_a_bridge_volume) {
  CapillaryInputs in;
  in.model = CapillaryModel::willett;
  EXPECT_THROW(make_capillary_params(in, glass_units()), std::invalid_argument);
}

// ---- life cycle at the policy level -------------------------------------------------------------

TEST(BridgeLifeCycle, forms_only_at_contact_unless_form_on_distance) {
  CapillaryParams p = paper_literal(0.7);
  const PairKinematics apart = pair_at_gap(0.5, 0.5, 0.5 * p.delta0);
  const PairKinematics touch = pair_at_gap(0.5, 0.5, -1e-6);
  std::uint8_t flags = 0;
  EXPECT_EQ(CapillaryLinear{p}.force(apart, flags), 0.0);
  EXPECT_EQ(flags, 0);
  EXPECT_GT(CapillaryLinear{p}.force(touch, flags), 0.0);
  EXPECT_TRUE(flags & pair_flag::bridge);
  p.form_on = BridgeFormation::distance;
  flags = 0;
  EXPECT_NEAR(CapillaryLinear{p}.force(apart, flags), 0.5 * p.fm_per_rh * 0.5, 1e-18);
  EXPECT_TRUE(flags & pair_flag::bridge);
}

TEST(BridgeLifeCycle, wall_bridges_only_when_enabled_with_twice_the_radius) {
  CapillaryParams p = paper_literal(0.7);
  const PairKinematics wall = pair_at_gap(0.5, 0.0, -1e-6);
  std::uint8_t flags = 0;
  EXPECT_EQ(CapillaryLinear{p}.force(wall, flags), 0.0);
  EXPECT_EQ(flags, 0);
  p.walls = true;
  EXPECT_NEAR(CapillaryLinear{p}.force(wall, flags), p.fm_per_rh * 1.0, 1e-18);
  EXPECT_TRUE(flags & pair_flag::bridge);
}

TEST(BridgeLifeCycle, coulomb_normal_options) {
  CapillaryParams p = paper_literal(0.7);
  const PairKinematics k = pair_at_gap(0.5, 0.5, -1e-4);
  const double fm = p.fm_per_rh * 0.5, fn = 3.0 * fm;
  const std::uint8_t br = pair_flag::bridge;
  p.coulomb_normal = CoulombNormal::contact;
  EXPECT_DOUBLE_EQ(CapillaryLinear{p}.tangential_cap(k, br, fn, fm), 0.4 * fn);
  p.coulomb_normal = CoulombNormal::total;
  EXPECT_DOUBLE_EQ(CapillaryLinear{p}.tangential_cap(k, br, fn, fm), 0.4 * (fn - fm));
  EXPECT_DOUBLE_EQ(CapillaryLinear{p}.tangential_cap(k, br, 0.5 * fm, fm), 0.0);
  p.coulomb_normal = CoulombNormal::jkr_like;
  EXPECT_DOUBLE_EQ(CapillaryLinear{p}.tangential_cap(k, br, fn, fm), 0.4 * (fn + fm));
  EXPECT_DOUBLE_EQ(CapillaryLinear{p}.tangential_cap(k, 0, fn, 0.0), 0.4 * fn);
}

// ---- T9: hysteresis through the engine ----------------------------------------------------------

namespace {

/// Two spheres on the x axis, both with imposed velocities (1/m = 0: forces do not change them).
struct DrivenPair {
  System s;
  double r = 0.5;
  explicit DrivenPair(const CapillaryParams& cap, double gap) {
    s.particles.add({0.0, 0.0, 0.0}, r, rho_unit);
    s.particles.add({2.0 * r + gap, 0.0, 0.0}, r, rho_unit);
    set_contact(s, 0.8, 0.4);
    s.cohesion.capillary = cap;
    s.dt = s.contact.collision_time(0.5) / 50.0;
    make_kinematic(s);
    s.initialize({});
  }
  double gap() const { return s.particles.x[1] - s.particles.x[0] - 2.0 * r; }
  bool bridged() { return (*pair_flags(s, 0, 1) & pair_flag::bridge) != 0; }
  /// Attraction on sphere 1 along -x (valid where the pair does not touch).
  double attraction() const { return -s.particles.fx[1]; }
};

struct Separation {
  double work = 0.0;  // work done against the bridge from s = 0 to rupture
  double last_gap_with_force = 0.0;
  double first_gap_without = 0.0;
  bool monotone = true;  // attraction decreases with the gap
};

/// Pulls sphere 1 away at speed v from wherever it is until the gap exceeds `until`.
Separation pull_apart(DrivenPair& d, double v, double until) {
  Separation out;
  d.s.particles.vx[1] = v;
  double prev_gap = d.gap(), prev_f = -1.0;
  bool have_prev = false, ruptured = false;
  while (d.gap() < until) {
    d.s.step({});
    const double g = d.gap(), f = d.attraction();
    if (g > 0.0) {
      if (!have_prev) {
        out.work += f * g;  // partial first interval from s = 0
      } else {
        out.work += 0.5 * (f + prev_f) * (g - prev_gap);
        if (f > prev_f + 1e-30) out.monotone = false;
      }
      have_prev = true;
      if (f > 0.0) out.last_gap_with_force = g;
      if (f == 0.0 && !ruptured) {
        ruptured = true;
        out.first_gap_without = g;
      }
    }
    prev_gap = g;
    prev_f = f;
  }
  return out;
}

}  // namespace

TEST(Hysteresis, bridge_forms_at_contact_holds_to_delta0_and_costs_half_fm_delta0) {
  const CapillaryParams cap = paper_literal(0.7);
  const double d0 = cap.delta0;
  DrivenPair d(cap, 0.5 * d0);
  const double v = d0 / (2000.0 * d.s.dt);
  const double fm = cap.fm_per_rh * 0.5;
  EXPECT_NEAR(d0 / 0.5, 0.02, 1e-12);  // eps_ref at RH_ref

  // Approach from s = delta0/2 without attraction until the first contact.
  d.s.particles.vx[1] = -v;
  while (d.gap() > 0.0) {
    EXPECT_EQ(d.attraction(), 0.0) << "gap " << d.gap();
    EXPECT_FALSE(d.bridged());
    d.s.step({});
  }
  EXPECT_TRUE(d.bridged());
  EXPECT_EQ(d.s.contact_stats().bridges, 1u);
  while (d.gap() > -0.5 * d0) d.s.step({});

  double ratios[2];
  for (int cycle = 0; cycle < 2; ++cycle) {
    const Separation sep = pull_apart(d, v, 1.2 * d0);
    EXPECT_FALSE(d.bridged());
    EXPECT_TRUE(sep.monotone);
    EXPECT_LT(sep.last_gap_with_force, d0);
    EXPECT_GT(sep.last_gap_with_force, d0 - 2.0 * v * d.s.dt);
    EXPECT_GE(sep.first_gap_without, d0);
    ratios[cycle] = sep.work / (0.5 * fm * d0);
    EXPECT_NEAR(ratios[cycle], 1.0, 0.01) << "cycle " << cycle;

    // Approach to s = 0.2 delta0 and back without touching: no bridge, no force.
    d.s.particles.vx[1] = -v;
    while (d.gap() > 0.2 * d0) {
      d.s.step({});
      EXPECT_EQ(d.attraction(), 0.0);
      EXPECT_FALSE(d.bridged());
    }
    d.s.particles.vx[1] = v;
    while (d.gap() < 1.2 * d0) {
      d.s.step({});
      EXPECT_EQ(d.attraction(), 0.0);
      EXPECT_FALSE(d.bridged());
    }
    // Re-contact re-creates the bridge.
    d.s.particles.vx[1] = -v;
    while (d.gap() > 0.0) d.s.step({});
    EXPECT_TRUE(d.bridged());
    while (d.gap() > -0.5 * d0) d.s.step({});
  }
  std::printf("[ measured ] work of separation / (f_m delta0 / 2) = %.8f, %.8f\n", ratios[0],
              ratios[1]);
}

// ---- T10: persistence across rebuilds and re-sorting --------------------------------------------

TEST(BridgePersistence, survives_rebuilds_and_resorting_below_delta0_and_ruptures_above) {
  const CapillaryParams cap = paper_literal(0.7);
  const double d0 = cap.delta0, r = 0.5;
  System s;
  // A row of well separated spheres at decreasing height (so spatial sorting reverses them), and
  // last in memory but lowest the bridged pair (ids 20, 21).
  for (int k = 0; k < 20; ++k)
    s.particles.add({3.0 * (k % 5), 3.0 * (k / 5), 20.0 - k}, r, rho_unit);
  s.particles.add({0.0, 0.0, -5.0}, r, rho_unit);
  s.particles.add({2.0 * r - 1e-4, 0.0, -5.0}, r, rho_unit);
  set_contact(s, 0.8, 0.4);
  s.dt = s.contact.collision_time(0.5) / 50.0;
  s.sort_interval = 1;  // re-sort at every rebuild
  make_kinematic(s);
  s.initialize({});  // dry
  EXPECT_EQ(s.interaction_range(), 0.0);
  s.cohesion.capillary = cap;  // humidity switched on
  const HumidifyReport rep = humidify(s);
  EXPECT_EQ(s.interaction_range(), cap.delta0);
  EXPECT_EQ(humidify(s).total(), 0u);  // nothing new the second time
  EXPECT_EQ(rep.pair_bridges, 1u);
  EXPECT_EQ(rep.wall_bridges, 0u);
  ASSERT_NE(pair_flags(s, 20, 21), nullptr);
  EXPECT_TRUE(*pair_flags(s, 20, 21) & pair_flag::bridge);

  auto set_gap = [&](double g) {
    const std::size_t a = slot_of(s, 20), b = slot_of(s, 21);
    s.particles.x[b] = s.particles.x[a] + 2.0 * r + g;
    s.recompute_forces();
  };
  const double fm = cap.fm_per_rh * 0.5;
  set_gap(0.99 * d0);
  const std::size_t slot_before = slot_of(s, 20);
  const std::uint64_t builds_before = s.neighbors.stats.builds;

  // Move everything rigidly by many skins: rebuilds with re-sorting, the gap unchanged.
  for (std::size_t i = 0; i < s.particles.size(); ++i) s.particles.set_vel(i, {0.01, 0.02, 0.015});
  for (int k = 0; k < 3000; ++k) s.step({});
  EXPECT_GT(s.neighbors.stats.builds, builds_before + 10);
  EXPECT_NE(slot_of(s, 20), slot_before);  // re-sorting did move the pair in memory
  EXPECT_EQ(s.neighbors.stats.lost_states, 0u);
  ASSERT_NE(pair_flags(s, 20, 21), nullptr);
  EXPECT_TRUE(*pair_flags(s, 20, 21) & pair_flag::bridge);
  const std::size_t b = slot_of(s, 21);
  EXPECT_NEAR(std::abs(s.particles.fx[b]) / (0.01 * fm), 1.0, 1e-5);
  EXPECT_EQ(s.contact_stats().bridges, 1u);

  // An explicit sort and an explicit rebuild keep it too.
  s.sort_spatially();
  s.invalidate_neighbors();
  s.recompute_forces();
  EXPECT_TRUE(*pair_flags(s, 20, 21) & pair_flag::bridge);

  // Just above delta0 it ruptures, and coming back to s < delta0 without contact does not
  // restore it.
  for (std::size_t i = 0; i < s.particles.size(); ++i) s.particles.set_vel(i, {});
  set_gap(1.001 * d0);
  EXPECT_FALSE(*pair_flags(s, 20, 21) & pair_flag::bridge);
  set_gap(0.5 * d0);
  EXPECT_FALSE(*pair_flags(s, 20, 21) & pair_flag::bridge);
  EXPECT_EQ(s.particles.fx[slot_of(s, 21)], 0.0);
}

TEST(BridgePersistence, humidify_can_bridge_distant_pairs) {
  const CapillaryParams cap = paper_literal(0.7);
  System s;
  s.particles.add({0.0, 0.0, 0.0}, 0.5, rho_unit);
  s.particles.add({1.0 + 0.5 * cap.delta0, 0.0, 0.0}, 0.5, rho_unit);
  s.particles.add({0.0, 3.0, 0.0}, 0.5, rho_unit);
  s.particles.add({1.0 + 1.5 * cap.delta0, 3.0, 0.0}, 0.5, rho_unit);
  set_contact(s, 0.8, 0.4);
  s.cohesion.capillary = cap;
  s.dt = s.contact.collision_time(0.5) / 50.0;
  s.initialize({});
  EXPECT_EQ(humidify(s).total(), 0u);
  EXPECT_EQ(humidify(s, true).total(), 1u);
  EXPECT_TRUE(*pair_flags(s, 0, 1) & pair_flag::bridge);
}

// ---- T11: a hanging sphere stays iff m g < f_m
// ---------------------------------------------------

namespace {

/// Sphere of mass 1 hanging under a ceiling wall (wall bridge) or under a sphere held fixed; g
/// along -z chosen so that m g = load * f_m. Returns the final gap and whether the bridge holds.
struct Hang {
  double gap;
  bool bridged;
  double vz;
};
Hang hang(double load, bool under_wall) {
  const Units u = glass_units();
  const double g = 9.81 / u.acceleration();
  const double r = 0.5;
  const double r_h = under_wall ? 2.0 * r : r;
  CapillaryInputs in;
  in.walls = under_wall;
  CapillaryParams cap = make_capillary_params(in, u);
  in.strength_scale = g / (load * cap.fm_per_rh * r_h);  // m = 1
  cap = make_capillary_params(in, u);
  const double fm = cap.fm_per_rh * r_h;
  EXPECT_NEAR(g / fm, load, 1e-12);

  System s;
  set_contact(s, 0.8, 0.4);
  s.cohesion.capillary = cap;
  s.sort_interval = 0;  // keep the slots: slot 0 is the sphere held in place
  const double top = 10.0;
  if (under_wall) {
    s.walls.push_back({{0.0, 0.0, -1.0}, -top, std::numeric_limits<double>::infinity(), "ceiling"});
    s.particles.add({0.0, 0.0, top - r + 1e-9}, r, rho_unit);
  } else {
    s.particles.add({0.0, 0.0, top + r}, r, rho_unit);         // held fixed (slot 0)
    s.particles.add({0.0, 0.0, top - r + 1e-9}, r, rho_unit);  // hanging (slot 1)
  }
  const std::size_t h = s.particles.size() - 1;
  s.dt = s.contact.collision_time(under_wall ? 1.0 : 0.5) / 50.0;
  s.initialize({0.0, 0.0, -g});
  for (int k = 0; k < 20000; ++k) {
    s.step({0.0, 0.0, -g});
    if (!under_wall) {  // the upper sphere is held in place (only gravity would move it)
      s.particles.set_pos(0, {0.0, 0.0, top + r});
      s.particles.set_vel(0, {});
    }
  }
  Hang out;
  out.gap = (top - s.particles.z[h]) - r;
  out.vz = s.particles.vz[h];
  if (under_wall) {
    out.bridged = false;
    for (std::size_t e = 0; e < s.neighbors.wall_particle.size(); ++e)
      out.bridged = out.bridged || (s.neighbors.wall_flags[e] & pair_flag::bridge);
  } else {
    const std::uint8_t* f = pair_flags(s, 0, 1);
    out.bridged = f && (*f & pair_flag::bridge);
  }
  return out;
}

}  // namespace

TEST(CapillaryEquilibrium, sphere_hangs_under_a_wall_iff_weight_below_fm) {
  const double d0 = paper_literal(0.7).delta0;
  for (double load : {0.9, 0.99}) {
    const Hang h = hang(load, true);
    EXPECT_TRUE(h.bridged) << load;
    EXPECT_LT(h.gap, 0.0) << load;  // still in contact
  }
  for (double load : {1.01, 1.1}) {
    const Hang h = hang(load, true);
    EXPECT_FALSE(h.bridged) << load;
    EXPECT_GT(h.gap, d0) << load;
    EXPECT_LT(h.vz, 0.0) << load;
  }
}

TEST(CapillaryEquilibrium, sphere_hangs_under_a_fixed_sphere_iff_weight_below_fm) {
  const double d0 = paper_literal(0.7).delta0;
  for (double load : {0.9, 0.99}) {
    const Hang h = hang(load, false);
    EXPECT_TRUE(h.bridged) << load;
    EXPECT_LT(h.gap, 0.0) << load;
  }
  for (double load : {1.01, 1.1}) {
    const Hang h = hang(load, false);
    EXPECT_FALSE(h.bridged) << load;
    EXPECT_GT(h.gap, d0) << load;
  }
}

// ---- T12: Newton 3, one visit per pair, no energy gain -----------------------------------------

TEST(NewtonThird, bridged_pair_forces_cancel_and_the_pair_is_counted_once) {
  const CapillaryParams cap = paper_literal(0.7);
  for (double gap : {0.5 * cap.delta0, -0.3 * cap.delta0}) {
    System s;
    s.particles.add({0.1, 0.2, 0.3}, 0.5, rho_unit);
    s.particles.add({0.1 + (0.95 + gap) * 0.6, 0.2 + (0.95 + gap) * 0.8, 0.3}, 0.45, rho_unit);
    s.particles.set_vel(0, {1e-4, -2e-4, 3e-4});
    s.particles.set_omega(0, {1e-3, 0.0, -2e-3});
    set_contact(s, 0.8, 0.4);
    s.cohesion.capillary = cap;
    s.dt = 0.01;
    s.initialize({});
    humidify(s, true);
    ASSERT_EQ(s.neighbors.size(), 1u);
    EXPECT_EQ(s.contact_stats().bridges, 1u);
    const Particles& p = s.particles;
    EXPECT_EQ(p.fx[0] + p.fx[1], 0.0);
    EXPECT_EQ(p.fy[0] + p.fy[1], 0.0);
    EXPECT_EQ(p.fz[0] + p.fz[1], 0.0);
    if (gap > 0.0) {
      const double r_h = 2.0 * 0.5 * 0.45 / 0.95;
      const double f = std::hypot(p.fx[0], p.fy[0], p.fz[0]);
      EXPECT_NEAR(f / (cap.fm_per_rh * r_h * 0.5), 1.0, 1e-9);  // once, not twice
      EXPECT_GT(p.fx[0], 0.0);                                  // i pulled towards j
    }
  }
}

namespace {

struct EnergyRun {
  double e0 = 0.0, e_end = 0.0;
  double max_rise = 0.0;  // largest rise of E above its running minimum, / E0
  std::uint64_t max_bridges = 0;
  std::uint64_t formations = 0;
};

/// Mechanical energy: kinetic + elastic (1/2 k_n delta^2 per overlap) + bridge potential
/// U(s) = -f_m (delta0 - s)^2 / (2 delta0) for 0 < s < delta0, -f_m (delta0/2 - s) for s <= 0.
double mechanical_energy(System& s, const CapillaryParams& cap) {
  const Particles& p = s.particles;
  double e = s.kinetic_energy();
  NeighborList& nl = s.neighbors;
  for (std::size_t i = 0; i + 1 < nl.offset.size(); ++i) {
    for (std::uint32_t k = nl.offset[i]; k < nl.offset[i + 1]; ++k) {
      const std::uint32_t j = nl.partner[k];
      const double d = norm(p.pos(j) - p.pos(i));
      const double delta = p.radius[i] + p.radius[j] - d;
      if (delta > 0.0) e += 0.5 * s.contact.kn * delta * delta;
      if (nl.flags[k] & pair_flag::bridge) {
        const double rh = 2.0 * p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j]);
        const double fm = cap.fm_per_rh * rh, d0 = cap.delta0, gap = -delta;
        e += gap > 0.0 ? -0.5 * fm * (d0 - gap) * (d0 - gap) / d0 : -fm * (0.5 * d0 - gap);
      }
    }
  }
  for (std::size_t k = 0; k < nl.wall_particle.size(); ++k) {
    const std::uint32_t i = nl.wall_particle[k];
    const double delta = p.radius[i] - s.walls[nl.wall_index[k]].distance(p.pos(i));
    if (delta > 0.0) e += 0.5 * s.contact.kn * delta * delta;
  }
  return e;
}

EnergyRun closed_box(bool cohesive, int steps) {
  const CapillaryParams base = paper_literal(0.7);
  CapillaryInputs in;
  // Bridge work 1/2 f_m delta0 = 5 % of the mean kinetic energy of a grain.
  const double v0 = 0.004, w = 0.05 * 0.5 * v0 * v0;
  in.strength_scale = 2.0 * w / base.delta0 / (base.fm_per_rh * 0.5);
  CapillaryParams cap = make_capillary_params(in, glass_units());
  if (!cohesive) cap.model = CapillaryModel::none;

  System s;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const double l = 7.0;
  int placed = 0;
  for (int z = 0; z < 6 && placed < 200; ++z)
    for (int y = 0; y < 6 && placed < 200; ++y)
      for (int x = 0; x < 6 && placed < 200; ++x, ++placed) {
        const double rr = 0.45 + 0.05 * (0.5 + 0.5 * uni(rng));
        s.particles.add({0.6 + 1.15 * x, 0.6 + 1.15 * y, 0.6 + 1.15 * z}, rr, rho_unit);
        s.particles.set_vel(static_cast<std::size_t>(placed),
                            {v0 * uni(rng), v0 * uni(rng), v0 * uni(rng)});
      }
  Box box{l, l, l};
  s.walls = box.walls();
  s.walls.push_back({{0.0, 0.0, -1.0}, -l, std::numeric_limits<double>::infinity(), "lid"});
  set_contact(s, 1.0, 0.0);
  s.cohesion.capillary = cap;
  double m_min = 1e300;
  for (double m : s.particles.mass) m_min = std::min(m_min, m);
  s.dt = s.contact.collision_time(0.5 * m_min) / 50.0;
  s.initialize({});
  const CapillaryResolution res =
      check_capillary_resolution(cap, s.dt, 0.45, m_min, std::sqrt(3.0) * v0);
  EXPECT_TRUE(res.ok() || !cohesive);

  EnergyRun out;
  out.e0 = mechanical_energy(s, cap);
  double running_min = out.e0;
  std::uint64_t prev = 0;
  for (int k = 1; k <= steps; ++k) {
    s.step({});
    const std::uint64_t nb = s.contact_stats().bridges;
    if (nb > prev) out.formations += nb - prev;
    prev = nb;
    out.max_bridges = std::max(out.max_bridges, nb);
    if (k % 10 == 0) {
      const double e = mechanical_energy(s, cap);
      running_min = std::min(running_min, e);
      out.max_rise = std::max(out.max_rise, (e - running_min) / out.e0);
      out.e_end = e;
    }
  }
  return out;
}

}  // namespace

TEST(BridgeEnergy, closed_box_of_elastic_frictionless_cohesive_grains_never_gains_energy) {
  const EnergyRun dry = closed_box(false, 20000);
  const EnergyRun wet = closed_box(true, 20000);
  std::printf(
      "[ measured ] dry: max rise %.3e, end %.3e | wet: max rise %.3e, end %.3e, bridges formed "
      ">= %llu (max %llu at once)\n",
      dry.max_rise, (dry.e_end - dry.e0) / dry.e0, wet.max_rise, (wet.e_end - wet.e0) / wet.e0,
      static_cast<unsigned long long>(wet.formations),
      static_cast<unsigned long long>(wet.max_bridges));
  EXPECT_LT(std::abs(dry.e_end - dry.e0) / dry.e0, 1e-3);  // the integrator's own error
  EXPECT_GT(wet.formations, 50u);                          // bridges formed and broke
  EXPECT_LT(wet.max_rise, 1e-3);
  EXPECT_LT(wet.e_end, wet.e0);
}

// ---- §5.7 resolution ----------------------------------------------------------------------------

TEST(Resolution, flags_an_unresolved_capillary_range_and_names_the_key) {
  const CapillaryParams cap = paper_literal(0.7);
  const double dt = 0.05;
  CapillaryResolution ok = check_capillary_resolution(cap, dt, 0.5, 1.0, 1e-3);
  EXPECT_TRUE(ok.ok());
  EXPECT_NEAR(ok.k_cap / (cap.fm_per_rh * 0.5 / cap.delta0), 1.0, 1e-6);
  EXPECT_NEAR(ok.decay_length / cap.delta0, 1.0, 1e-6);
  EXPECT_NEAR(ok.dt_max, 0.1 * std::sqrt(0.5 / ok.k_cap), 1e-12);
  // Fast grains cross the range in a few steps.
  const CapillaryResolution fast = check_capillary_resolution(cap, dt, 0.5, 1.0, 0.1);
  ASSERT_EQ(fast.problems.size(), 1u);
  EXPECT_NE(fast.problems[0].find("capillary.range_ref_fraction"), std::string::npos);
  EXPECT_NE(fast.problems[0].find("time.dt_fraction"), std::string::npos);
  // A huge strength makes the bridge stiff.
  CapillaryParams stiff = paper_literal(0.7, 1e6);
  const CapillaryResolution st = check_capillary_resolution(stiff, dt, 0.5, 1.0, 1e-3);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.problems[0].find("dt <="), std::string::npos);
}

// ---- docs
// -----------------------------------------------------------------------------------------

TEST(HumidityDoc, table_in_docs_is_the_one_the_code_computes) {
  std::ifstream f(std::string(TILTDEM_SOURCE_DIR) + "/docs/humidity.md");
  ASSERT_TRUE(f.good());
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string table =
      linear_model_table(CapillaryInputs{}, {0.02, 0.10, 0.20, 0.30, 0.40, 0.50, 0.60, 0.70});
  EXPECT_NE(ss.str().find(table), std::string::npos) << "expected in docs/humidity.md:\n" << table;
}

// The data of docs/img/fig9_*.csv ([Oger] Fig. 9, drawn by tools/plot_capillary_law.py) is what
// the code computes. After a change of the law or its defaults, regenerate with
//   TILTDEM_UPDATE_DOCS=1 build/physics_test_capillary --gtest_filter='HumidityDoc.*'
TEST(HumidityDoc, fig9_data_in_docs_is_the_one_the_code_computes) {
  const std::string dir = std::string(TILTDEM_SOURCE_DIR) + "/docs/img/";
  const std::pair<std::string, std::string> files[] = {
      {"fig9_model_a_vs_humidity.csv", linear_model_csv_versus_humidity(CapillaryInputs{})},
      {"fig9_model_a_vs_gap.csv", linear_model_csv_versus_gap(CapillaryInputs{})}};
  const bool update = std::getenv("TILTDEM_UPDATE_DOCS") != nullptr;
  for (const auto& [name, want] : files) {
    if (update) {
      std::ofstream(dir + name) << want;
      continue;
    }
    std::ifstream f(dir + name);
    ASSERT_TRUE(f.good()) << dir + name;
    std::stringstream ss;
    ss << f.rdbuf();
    EXPECT_EQ(ss.str(), want) << name
                              << " is stale: TILTDEM_UPDATE_DOCS=1 build/physics_test_capillary "
                                 "--gtest_filter='HumidityDoc.*'";
  }
  // The curves are the law: f_m at contact, linear to 0 at delta0, monotone in RH of the range.
  const LinearModelRow a = linear_model_row(CapillaryInputs{}, 0.2);
  const LinearModelRow b = linear_model_row(CapillaryInputs{}, 0.7);
  EXPECT_LT(a.delta0_over_rmean, b.delta0_over_rmean);
  EXPECT_NEAR(b.delta0_over_rmean, 0.02, 1e-12);  // the reference fraction at RH_ref = 0.7
}
