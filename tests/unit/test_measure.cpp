// Unit tests of the per-snapshot observables (src/experiment/measure.hpp): surface selection and
// fit on hand-built configurations, kinetic energies and class counts computed by hand, and the
// dβ/dα finite difference.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <stdexcept>
#include <vector>

#include "core/particles.hpp"
#include "experiment/measure.hpp"

using namespace tiltdem;

namespace {

constexpr double kR = 0.5;  // mean radius; D̄ = 1
constexpr double kPi = std::numbers::pi;

// Box 12 × 2 (in D̄): wall exclusion 1 leaves [1, 11], i.e. 10 bins of width 1, and 2 columns.
constexpr double kLx = 12.0, kLy = 2.0;

// One column of `layers` touching spheres, added bottom up: the top sphere (centre height top_z)
// is appended last.
void add_column(Particles& p, double x, double y, double top_z, int layers = 3) {
  for (int k = layers - 1; k >= 0; --k) p.add({x, y, top_z - 2.0 * kR * k}, kR, 1.0);
}

}  // namespace

TEST(SurfaceSlope, layout_of_bins_and_columns) {
  Particles p;
  add_column(p, 5.5, 0.5, 3.0);
  const SurfaceFit fit = surface_slope(p, kLx, kLy, kR);
  EXPECT_EQ(fit.n_bins_total, 10u);
  EXPECT_EQ(fit.n_columns, 2u);
  // A base that is not a multiple of the bin width: bins are stretched to cover [e, Lx − e].
  const SurfaceFit odd = surface_slope(p, 12.4, 2.9, kR);
  EXPECT_EQ(odd.n_bins_total, 10u);  // round(10.4 / 1)
  EXPECT_EQ(odd.n_columns, 3u);      // round(2.9 / 1)
}

TEST(SurfaceSlope, selects_the_topmost_spheres_and_fits_their_line) {
  Particles p;
  std::vector<std::size_t> tops;
  for (int b = 0; b < 10; ++b)
    for (double y : {0.5, 1.5}) {
      const double x = 1.5 + b, top = 4.0 + 0.2 * x;
      add_column(p, x, y, top);
      tops.push_back(p.size() - 1);
    }
  const SurfaceFit fit = surface_slope(p, kLx, kLy, kR);
  ASSERT_TRUE(fit.valid);
  EXPECT_EQ(fit.n_bins, 10u);
  EXPECT_EQ(fit.n_surface, tops.size());
  for (std::size_t i : tops) EXPECT_EQ(fit.surface[i], 1) << i;
  EXPECT_NEAR(fit.slope, 0.2, 1e-12);
  EXPECT_NEAR(fit.intercept, 4.0, 1e-12);
  EXPECT_NEAR(fit.beta_deg, std::atan(0.2) * 180.0 / kPi, 1e-10);
  EXPECT_LT(fit.residual, 1e-12);
}

TEST(SurfaceSlope, selection_depth_is_inclusive_and_configurable) {
  Particles p;
  // Bin 0 (x in [1, 2)): top at z + R = 3.5; a neighbour exactly R̄ lower (z + R = 3.0) and one
  // just below that.
  p.add({1.5, 0.5, 3.0}, kR, 1.0);
  p.add({1.2, 0.5, 2.5}, kR, 1.0);
  p.add({1.8, 0.5, 2.5 - 1e-9}, kR, 1.0);
  add_column(p, 10.5, 0.5, 3.0);  // a second bin so the fit is defined
  SurfaceFit fit = surface_slope(p, kLx, kLy, kR);
  EXPECT_EQ(fit.surface[0], 1);
  EXPECT_EQ(fit.surface[1], 1);
  EXPECT_EQ(fit.surface[2], 0);
  EXPECT_DOUBLE_EQ(fit.bin_h[0], 2.75);  // mean z of the two selected
  EXPECT_DOUBLE_EQ(fit.bin_x[0], 1.35);  // mean x of the two selected
  SurfaceParams deep;
  deep.depth = 2.0;
  fit = surface_slope(p, kLx, kLy, kR, deep);
  EXPECT_EQ(fit.surface[2], 1);
}

TEST(SurfaceSlope, columns_are_independent) {
  Particles p;
  // Same bin, two columns: a tall column and a short one. Each contributes its own top.
  add_column(p, 3.5, 0.5, 5.0);
  add_column(p, 3.5, 1.5, 2.0);
  add_column(p, 8.5, 0.5, 3.5);
  const SurfaceFit fit = surface_slope(p, kLx, kLy, kR);
  EXPECT_EQ(fit.n_surface, 3u);
  EXPECT_EQ(fit.surface[2], 1);  // top of the tall column (appended last of its three)
  EXPECT_EQ(fit.surface[5], 1);  // top of the short column
  EXPECT_DOUBLE_EQ(fit.bin_h[0], 3.5);
}

TEST(SurfaceSlope, wall_bins_are_excluded) {
  Particles p;
  for (int b = 0; b < 10; ++b) add_column(p, 1.5 + b, 0.5, 3.0);
  const SurfaceFit flat = surface_slope(p, kLx, kLy, kR);
  // Tall piles against both walls (centres within 2 R̄ of x = 0 and x = Lx) and an ejected grain.
  add_column(p, 0.5, 0.5, 9.0, 1);
  add_column(p, 11.5, 0.5, 9.0, 1);
  add_column(p, 12.6, 0.5, 9.0, 1);
  const SurfaceFit fit = surface_slope(p, kLx, kLy, kR);
  ASSERT_TRUE(fit.valid);
  EXPECT_EQ(fit.n_surface, flat.n_surface);
  EXPECT_EQ(fit.surface[p.size() - 1], 0);
  EXPECT_EQ(fit.surface[p.size() - 2], 0);
  EXPECT_EQ(fit.surface[p.size() - 3], 0);
  EXPECT_NEAR(fit.beta_deg, 0.0, 1e-12);
}

TEST(SurfaceSlope, grains_moved_downhill_give_positive_beta) {
  // Sign convention (docs/measurements.md): downhill is +x, so material carried downhill raises
  // the surface at large x, b > 0 and β > 0; θ_s = α − β drops.
  Particles p;
  for (int b = 0; b < 10; ++b) add_column(p, 1.5 + b, 0.5, b < 5 ? 2.0 : 3.0);
  const SurfaceFit fit = surface_slope(p, kLx, kLy, kR);
  EXPECT_GT(fit.beta_deg, 0.0);
  EXPECT_LT(surface_angle_deg(25.0, fit.beta_deg), 25.0);
  EXPECT_DOUBLE_EQ(surface_angle_deg(25.0, 3.0), 22.0);
}

TEST(SurfaceSlope, fewer_than_two_bins_is_invalid) {
  Particles p;
  add_column(p, 4.5, 0.5, 3.0);
  add_column(p, 4.6, 1.5, 3.0);
  const SurfaceFit fit = surface_slope(p, kLx, kLy, kR);
  EXPECT_FALSE(fit.valid);
  EXPECT_EQ(fit.n_bins, 1u);
  EXPECT_TRUE(std::isnan(fit.beta_deg));
  EXPECT_EQ(fit.n_surface, 2u);  // the mask is still filled
  const SurfaceFit none = surface_slope(Particles{}, kLx, kLy, kR);
  EXPECT_FALSE(none.valid);
  EXPECT_EQ(none.n_surface, 0u);
}

TEST(SurfaceSlope, rejects_bad_arguments) {
  Particles p;
  EXPECT_THROW(surface_slope(p, 0.0, kLy, kR), std::invalid_argument);
  EXPECT_THROW(surface_slope(p, kLx, kLy, -1.0), std::invalid_argument);
  SurfaceParams bad;
  bad.bin_width = 0.0;
  EXPECT_THROW(surface_slope(p, kLx, kLy, kR, bad), std::invalid_argument);
  // An exclusion wider than the box leaves no bin: invalid, not an error.
  SurfaceParams wide;
  wide.wall_exclusion = 20.0;
  EXPECT_FALSE(surface_slope(p, kLx, kLy, kR, wide).valid);
}

TEST(Observables, kinetic_energy_by_hand) {
  Particles p;
  p.add({1, 1, 1}, 0.5, 6.0 / kPi);  // m = 1
  p.add({3, 1, 1}, 1.0, 6.0 / kPi);  // m = 8
  p.set_vel(0, {3.0, 4.0, 0.0});     // |v| = 5
  p.set_omega(0, {0.0, 0.0, 2.0});
  p.set_vel(1, {0.0, 0.0, -1.0});
  p.set_omega(1, {1.0, 0.0, 0.0});
  const double m0 = p.mass[0], m1 = p.mass[1];
  const double rot0 = 0.5 * 0.4 * m0 * 0.25 * 4.0, rot1 = 0.5 * 0.4 * m1 * 1.0 * 1.0;
  const double e0 = 0.5 * m0 * 25.0 + rot0, e1 = 0.5 * m1 * 1.0 + rot1;
  ObservableParams prm;
  prm.v1 = 0.1;
  prm.gravity = 2.0;
  prm.mean_radius = 0.5;
  const std::vector<std::uint8_t> surface = {0, 1};
  const Observables o = compute_observables(p, surface, prm);
  EXPECT_NEAR(m0, 1.0, 1e-14);
  EXPECT_EQ(o.n, 2u);
  EXPECT_EQ(o.n_surface, 1u);
  EXPECT_NEAR(o.ek, e0 + e1, 1e-12);
  EXPECT_NEAR(o.ek_rot, rot0 + rot1, 1e-12);
  EXPECT_NEAR(o.ek_surface, e1, 1e-12);
  EXPECT_NEAR(o.mean_mass, 0.5 * (m0 + m1), 1e-12);
  const double scale = o.mean_mass * 2.0 * 1.0;  // m̄ g D̄
  EXPECT_NEAR(o.ek_norm, (e0 + e1) / (2.0 * scale), 1e-12);
  EXPECT_NEAR(o.ek_surface_norm, e1 / scale, 1e-12);
  EXPECT_NEAR(o.mean_speed, 3.0, 1e-14);
  EXPECT_NEAR(o.mean_speed_surface, 1.0, 1e-14);
  EXPECT_NEAR(o.max_speed, 5.0, 1e-14);
  EXPECT_EQ(o.n_fast, 2u);
  EXPECT_EQ(o.n_fast_surface, 1u);
}

TEST(Observables, velocity_classes_at_their_boundaries) {
  Particles p;
  const std::vector<double> speeds = {0.0, 0.25, 0.5, 0.75, 1.0, 4.0};
  for (double s : speeds) p.set_vel(p.add({0, 0, 0}, 0.5, 1.0), {0.0, s, 0.0});
  ObservableParams prm;
  prm.v1 = 0.5;  // classes: [0, 0.5), [0.5, 1.0), [1.0, ∞)
  const Observables o = compute_observables(p, {}, prm);
  EXPECT_EQ(o.n_slow, 2u);    // 0, 0.25
  EXPECT_EQ(o.n_medium, 2u);  // 0.5 (= v1), 0.75
  EXPECT_EQ(o.n_fast, 2u);    // 1.0 (= 2 v1), 4.0
  EXPECT_EQ(o.n_slow + o.n_medium + o.n_fast, o.n);
  EXPECT_EQ(o.n_surface, 0u);
  EXPECT_EQ(o.mean_speed_surface, 0.0);
  EXPECT_EQ(o.ek_surface_norm, 0.0);
}

TEST(Observables, displacement_and_moved_grains) {
  Particles p;
  for (int k = 0; k < 4; ++k) p.add({1.0 * k, 0, 0}, 0.5, 1.0);
  // Displacements are measured in the references' fixed point (Particles::reference_quantum,
  // tested in test_core.cpp); these positions and moves are multiples of it, hence exact.
  p.x[0] += 0.125;                 // exactly δ_move: not moved, > is required
  p.y[2] += 0.375, p.z[2] += 0.5;  // 0.625
  p.x[3] -= 2.0;
  ObservableParams prm;
  prm.move_distance = 0.125;
  const Observables o = compute_observables(p, {}, prm);
  EXPECT_EQ(o.n_moved, 2u);
  EXPECT_EQ(o.sum_displacement, 0.125 + 0.625 + 2.0);
  EXPECT_EQ(o.max_displacement, 2.0);
  p.set_reference_positions();
  const Observables again = compute_observables(p, {}, prm);
  EXPECT_EQ(again.n_moved, 0u);
  EXPECT_EQ(again.sum_displacement, 0.0);
}

TEST(Observables, empty_and_malformed_inputs) {
  Particles p;
  const Observables o = compute_observables(p, {}, ObservableParams{});
  EXPECT_EQ(o.n, 0u);
  EXPECT_EQ(o.ek, 0.0);
  p.add({0, 0, 0}, 0.5, 1.0);
  const std::vector<std::uint8_t> wrong = {1, 1};
  EXPECT_THROW(compute_observables(p, wrong, ObservableParams{}), std::invalid_argument);
  p.x0.clear();
  EXPECT_THROW(compute_observables(p, {}, ObservableParams{}), std::invalid_argument);
}

TEST(SlopeDerivative, linear_profile_and_window) {
  SlopeDerivative d(0.5);
  // β = 3 + 0.8 α sampled every 0.1°: NaN until 0.5° of history exist, then 0.8.
  for (int k = 0; k <= 40; ++k) {
    const double a = 0.1 * k;
    const double v = d.push(a, 3.0 + 0.8 * a);
    if (k < 5)
      EXPECT_TRUE(std::isnan(v)) << k;
    else
      EXPECT_NEAR(v, 0.8, 1e-9) << k;
  }
  EXPECT_LE(d.size(), 7u);  // bounded by one window of samples
}

TEST(SlopeDerivative, uses_the_latest_sample_a_full_window_back) {
  SlopeDerivative d(0.5);
  d.push(0.0, 0.0);
  d.push(0.3, 0.0);
  d.push(0.6, 1.0);                                                 // reference 0.0: (1 − 0)/0.6
  EXPECT_NEAR(d.push(0.9, 1.0), (1.0 - 0.0) / (0.9 - 0.3), 1e-12);  // reference 0.3
  EXPECT_NEAR(d.push(1.05, 2.0), (2.0 - 0.0) / (1.05 - 0.3), 1e-12);  // 0.6 is only 0.45 back
}

TEST(SlopeDerivative, stays_defined_during_a_rest) {
  SlopeDerivative d(0.5);
  for (int k = 0; k <= 10; ++k) d.push(0.1 * k, 0.0);
  // α stops at 1.0 while β jumps by 1°: the reference stays the sample at α = 0.5.
  EXPECT_NEAR(d.push(1.0, 1.0), 1.0 / 0.5, 1e-9);
  EXPECT_NEAR(d.push(1.0, 1.0), 1.0 / 0.5, 1e-9);
}

TEST(SlopeDerivative, serialised_state_continues_identically) {
  SlopeDerivative a(0.5);
  for (int k = 0; k < 17; ++k) a.push(0.07 * k, std::sin(0.3 * k));
  SlopeDerivative b = SlopeDerivative::from_values(a.to_values());
  EXPECT_EQ(b.window(), 0.5);
  for (int k = 17; k < 40; ++k) {
    const double va = a.push(0.07 * k, std::sin(0.3 * k));
    const double vb = b.push(0.07 * k, std::sin(0.3 * k));
    EXPECT_EQ(va, vb);
  }
  EXPECT_THROW(SlopeDerivative(0.0), std::invalid_argument);
  EXPECT_THROW(SlopeDerivative::from_values(std::vector<double>{0.5, 2.0, 1.0}),
               std::invalid_argument);
  EXPECT_THROW(SlopeDerivative::from_values(std::vector<double>{}), std::invalid_argument);
}
