// PHYSICS.md §10 T13 — Powell sequential deposition (§7.1) and the packing statistics used to
// check it. Lengths in units of the mean radius R̄ = 1 (D̄ = 2).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <set>
#include <stdexcept>

#include "prepare/packing_stats.hpp"
#include "prepare/powell.hpp"

using namespace tiltdem;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kD = 2.0;  // mean diameter

DepositionParams box(double l, double sigma, std::size_t n, std::uint64_t seed = 1) {
  DepositionParams p;
  p.lx = p.ly = l;
  p.mean_radius = 1.0;
  p.dispersion = sigma;
  p.n_max = n;
  p.seed = seed;
  return p;
}

const Box3 kEverything{{-1e300, -1e300, -1e300}, {1e300, 1e300, 1e300}};

}  // namespace

// --- geometry of every placement, for the whole range of dispersions -----------------------

class DepositionGeometry : public ::testing::TestWithParam<double> {
 protected:
  void SetUp() override {
    prm_ = box(24.0, GetParam(), 4000);
    res_ = deposit_powell(prm_);
  }
  DepositionParams prm_;
  DepositionResult res_;
};

TEST_P(DepositionGeometry, places_the_requested_number_of_spheres) {
  EXPECT_EQ(res_.centres.size(), prm_.n_max);
  EXPECT_EQ(res_.radii.size(), prm_.n_max);
  EXPECT_EQ(res_.supports.size(), prm_.n_max);
}

TEST_P(DepositionGeometry, every_sphere_touches_three_earlier_supports_at_placement) {
  ASSERT_FALSE(res_.centres.empty());
  EXPECT_EQ(check_placement(res_, 0, prm_.lx, prm_.ly).n_supports, 1);  // the random first one
  double worst = 0.0;
  for (std::size_t i = 1; i < res_.centres.size(); ++i) {
    const PlacementCheck c = check_placement(res_, i, prm_.lx, prm_.ly);
    ASSERT_EQ(c.n_supports, 3) << "sphere " << i;
    ASSERT_TRUE(c.supports_precede) << "sphere " << i;
    worst = std::max(worst, c.max_residual);
  }
  EXPECT_LT(worst, 1e-9 * kD);
}

TEST_P(DepositionGeometry, every_upper_sphere_rests_stably_on_its_contact_triangle) {
  std::size_t on_triangle = 0;
  for (std::size_t i = res_.floor_count; i < res_.centres.size(); ++i) {
    const PlacementCheck c = check_placement(res_, i, prm_.lx, prm_.ly);
    ASSERT_TRUE(c.stable) << "sphere " << i << " margin " << c.margin;
    if (!c.rests_on_floor) {
      ++on_triangle;
      ASSERT_GE(c.margin, -1e-12) << "sphere " << i;
    }
  }
  EXPECT_GT(on_triangle, res_.centres.size() / 2);
}

TEST_P(DepositionGeometry, no_overlap_beyond_1e_9_diameter_and_inside_the_walls) {
  // Pairs whose gap is below -1e-9 D̄.
  const Coordination overl = coordination(res_.centres, res_.radii, -1e-9 * kD, kEverything);
  EXPECT_EQ(overl.n_contacts, 0u);
  const double tol = 1e-9 * kD;
  for (std::size_t i = 0; i < res_.centres.size(); ++i) {
    const Vec3 c = res_.centres[i];
    const double r = res_.radii[i];
    ASSERT_GE(c.x - r, -tol);
    ASSERT_GE(c.y - r, -tol);
    ASSERT_GE(c.z - r, -tol);
    ASSERT_LE(c.x + r, prm_.lx + tol);
    ASSERT_LE(c.y + r, prm_.ly + tol);
  }
}

TEST_P(DepositionGeometry, floor_layer_rests_on_the_floor_and_covers_the_base) {
  ASSERT_GT(res_.floor_count, 0u);
  for (std::size_t i = 0; i < res_.floor_count; ++i) {
    EXPECT_NEAR(res_.centres[i].z, res_.radii[i], 1e-12);
    const auto& s = res_.supports[i];
    EXPECT_TRUE(s[0] == kSupportFloor || s[1] == kSupportFloor || s[2] == kSupportFloor);
  }
  // Random sequential touching discs; the hexagonal maximum is π/(2√3) = 0.9069.
  EXPECT_GT(res_.floor_areal_fraction, 0.6);
  EXPECT_LT(res_.floor_areal_fraction, kPi / (2.0 * std::sqrt(3.0)));
}

TEST_P(DepositionGeometry, radii_are_uniform_within_the_dispersion_bounds) {
  const double s = GetParam();
  double mean = 0.0;
  for (const double r : res_.radii) {
    ASSERT_GE(r, 1.0 - s - 1e-15);
    ASSERT_LE(r, 1.0 + s + 1e-15);
    mean += r;
  }
  mean /= static_cast<double>(res_.radii.size());
  // Standard error of the mean of U[1-s, 1+s] over 4000 draws: s / sqrt(3 * 4000).
  EXPECT_NEAR(mean, 1.0, 5.0 * s / std::sqrt(3.0 * 4000.0) + 1e-15);
}

INSTANTIATE_TEST_SUITE_P(Dispersions, DepositionGeometry,
                         ::testing::Values(0.0, 0.05, 0.10, 0.15, 0.30));

// --- bulk solid fraction of the paper-size sample (54 R̄ square, 16 000 spheres) -------------

class BulkSolidFraction : public ::testing::TestWithParam<double> {};

TEST_P(BulkSolidFraction, paper_sample_bulk_fraction_between_0_57_and_0_61) {
  const DepositionParams p = box(54.0, GetParam(), 16000);
  const DepositionResult res = deposit_powell(p);
  ASSERT_EQ(res.centres.size(), p.n_max);
  const BulkFraction bf = bulk_solid_fraction(res.centres, res.radii, p.lx, p.ly);
  std::printf(
      "sigma=%.2f phi_bulk=%.4f (region %.1f x %.1f x %.1f, top %.2f, %zu centres), "
      "floor areal fraction %.4f\n",
      GetParam(), bf.phi, bf.region.hi.x - bf.region.lo.x, bf.region.hi.y - bf.region.lo.y,
      bf.region.hi.z - bf.region.lo.z, bf.top, bf.n_centres_inside, res.floor_areal_fraction);
  RecordProperty("phi_bulk", std::to_string(bf.phi));
  EXPECT_GT(bf.n_centres_inside, 5000u);
  EXPECT_GE(bf.phi, 0.57);
  EXPECT_LE(bf.phi, 0.61);
}

INSTANTIATE_TEST_SUITE_P(Dispersions, BulkSolidFraction, ::testing::Values(0.05, 0.10, 0.15));

TEST(Deposition, lowest_of_attempt_option_also_gives_bulk_fraction_in_range) {
  DepositionParams p = box(54.0, 0.10, 16000);
  p.lowest_of_attempt = true;
  const DepositionResult res = deposit_powell(p);
  ASSERT_EQ(res.centres.size(), p.n_max);
  const double phi = bulk_solid_fraction(res.centres, res.radii, p.lx, p.ly).phi;
  std::printf("lowest_of_attempt sigma=0.10 phi_bulk=%.4f\n", phi);
  EXPECT_GE(phi, 0.57);
  EXPECT_LE(phi, 0.61);
}

TEST(Deposition, bulk_coordination_is_six_for_three_contacts_per_placement) {
  // Every sphere above the floor layer brings exactly three contacts, so the mean number of
  // contacts is 6 up to accidental extra touches.
  const DepositionParams p = box(30.0, 0.10, 5000);
  const DepositionResult res = deposit_powell(p);
  const BulkFraction bf = bulk_solid_fraction(res.centres, res.radii, p.lx, p.ly);
  const Coordination z = coordination(res.centres, res.radii, 1e-9 * kD, bf.region);
  ASSERT_GT(z.n_spheres, 500u);
  EXPECT_GT(z.mean, 5.9);
  EXPECT_LT(z.mean, 6.2);
}

TEST(Deposition, radial_distribution_peaks_at_contact_and_tends_to_one) {
  const DepositionParams p = box(40.0, 0.05, 12000);
  const DepositionResult res = deposit_powell(p);
  const BulkFraction bf = bulk_solid_fraction(res.centres, res.radii, p.lx, p.ly);
  const Rdf g = radial_distribution(res.centres, bf.region, 4.0 * kD, 160);
  ASSERT_GT(g.n_ref, 100u);
  std::size_t peak = 0;
  for (std::size_t k = 0; k < g.g.size(); ++k)
    if (g.g[k] > g.g[peak]) peak = k;
  EXPECT_GT(g.r[peak], 0.95 * kD);
  EXPECT_LT(g.r[peak], 1.10 * kD);
  for (std::size_t k = 0; k < g.g.size(); ++k)
    if (g.r[k] < 0.85 * kD) {
      EXPECT_EQ(g.g[k], 0.0) << "r = " << g.r[k];  // no overlap
    }
  double tail = 0.0;
  int n = 0;
  for (std::size_t k = 0; k < g.g.size(); ++k) {
    if (g.r[k] > 3.0 * kD) {
      tail += g.g[k];
      ++n;
    }
  }
  EXPECT_NEAR(tail / n, 1.0, 0.1);
}

// --- determinism, options and bad input ----------------------------------------------------

TEST(Deposition, same_seed_gives_identical_result) {
  const DepositionParams p = box(20.0, 0.15, 2500, 42);
  const DepositionResult a = deposit_powell(p);
  const DepositionResult b = deposit_powell(p);
  ASSERT_EQ(a.centres.size(), b.centres.size());
  for (std::size_t i = 0; i < a.centres.size(); ++i) {
    ASSERT_EQ(a.centres[i], b.centres[i]) << i;  // bitwise
    ASSERT_EQ(a.radii[i], b.radii[i]) << i;
    ASSERT_EQ(a.supports[i], b.supports[i]) << i;
  }
  EXPECT_EQ(a.floor_count, b.floor_count);
  const DepositionResult c = deposit_powell(box(20.0, 0.15, 2500, 43));
  EXPECT_NE(a.centres[10], c.centres[10]);
}

TEST(Deposition, max_height_caps_the_centres) {
  DepositionParams p = box(16.0, 0.10, 100000);
  p.max_height = 8.0;
  const DepositionResult res = deposit_powell(p);
  ASSERT_GT(res.centres.size(), 200u);
  EXPECT_LT(res.centres.size(), p.n_max);
  for (const auto& c : res.centres) EXPECT_LE(c.z, 8.0 + 1e-12);
  EXPECT_GE(res.stats.final_window_base, 8.0);
}

TEST(Deposition, literal_window_rules_run_and_keep_every_placement_valid) {
  // PHYSICS.md §7.1 read literally: window [h, h + Δ] and a rise after n_fail failures. This
  // variant can stall before n_max (docs/deposition.md); whatever it places must be valid.
  DepositionParams p = box(20.0, 0.10, 3000);
  p.exhaust_window = false;
  p.window_depth_fraction = 0.0;
  const DepositionResult res = deposit_powell(p);
  ASSERT_GT(res.centres.size(), res.floor_count);
  for (std::size_t i = 1; i < res.centres.size(); ++i) {
    const PlacementCheck c = check_placement(res, i, p.lx, p.ly);
    ASSERT_EQ(c.n_supports, 3);
    ASSERT_TRUE(c.stable);
    ASSERT_LT(c.max_residual, 1e-9 * kD);
  }
  EXPECT_EQ(coordination(res.centres, res.radii, -1e-9 * kD, kEverything).n_contacts, 0u);
}

TEST(Deposition, degenerate_sizes_are_handled) {
  EXPECT_TRUE(deposit_powell(box(10.0, 0.1, 0)).centres.empty());
  const DepositionResult one = deposit_powell(box(10.0, 0.1, 1));
  ASSERT_EQ(one.centres.size(), 1u);
  EXPECT_EQ(one.floor_count, 1u);
  // A box exactly one largest diameter wide: a single column.
  DepositionParams p = box(2.2, 0.1, 50);
  const DepositionResult col = deposit_powell(p);
  EXPECT_GE(col.centres.size(), 1u);
  EXPECT_EQ(coordination(col.centres, col.radii, -1e-9 * kD, kEverything).n_contacts, 0u);
}

TEST(Deposition, bad_parameters_are_refused_with_the_field_name) {
  auto refused = [](DepositionParams p, const std::string& key) {
    try {
      deposit_powell(p);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what()).find(key) != std::string::npos;
    }
    return false;
  };
  DepositionParams p = box(10.0, 0.1, 10);
  p.dispersion = 0.31;
  EXPECT_TRUE(refused(p, "dispersion"));
  p = box(10.0, 0.1, 10);
  p.mean_radius = -1.0;
  EXPECT_TRUE(refused(p, "mean_radius"));
  p = box(1.0, 0.1, 10);
  EXPECT_TRUE(refused(p, "lx"));
  p = box(10.0, 0.1, 10);
  p.ly = std::nan("");
  EXPECT_TRUE(refused(p, "ly"));
  p = box(10.0, 0.1, 10);
  p.n_fail = 0;
  EXPECT_TRUE(refused(p, "n_fail"));
  p = box(10.0, 0.1, 10);
  p.layer_thickness_fraction = 0.0;
  EXPECT_TRUE(refused(p, "layer_thickness_fraction"));
  p = box(10.0, 0.1, 10);
  p.window_depth_fraction = -1.0;
  EXPECT_TRUE(refused(p, "window_depth_fraction"));
}

// --- packing statistics against closed forms --------------------------------------------

TEST(PackingStats, disk_rectangle_area_matches_closed_forms) {
  const double r = 1.3;
  EXPECT_NEAR(disk_rectangle_area(0, 0, r, -5, 5, -5, 5), kPi * r * r, 1e-13);
  EXPECT_NEAR(disk_rectangle_area(0, 0, r, 0, 5, -5, 5), 0.5 * kPi * r * r, 1e-13);
  EXPECT_NEAR(disk_rectangle_area(0, 0, r, 0, 5, 0, 5), 0.25 * kPi * r * r, 1e-13);
  // Circular segment beyond the chord x = d.
  const double d = 0.4;
  const double seg = r * r * std::acos(d / r) - d * std::sqrt(r * r - d * d);
  EXPECT_NEAR(disk_rectangle_area(0, 0, r, d, 5, -5, 5), seg, 1e-13);
  EXPECT_EQ(disk_rectangle_area(0, 0, r, 2, 5, -5, 5), 0.0);
  // A small square well inside.
  EXPECT_NEAR(disk_rectangle_area(0.1, -0.2, r, -0.5, 0.5, -0.5, 0.5), 1.0, 1e-13);
}

TEST(PackingStats, sphere_box_volume_matches_closed_forms) {
  const double r = 0.9, v = 4.0 / 3.0 * kPi * r * r * r;
  const Box3 big{{-10, -10, -10}, {10, 10, 10}};
  EXPECT_NEAR(sphere_box_volume({0, 0, 0}, r, big), v, 1e-14);
  EXPECT_EQ(sphere_box_volume({0, 0, 20}, r, big), 0.0);
  // Half, quarter and eighth through the centre.
  EXPECT_NEAR(sphere_box_volume({0, 0, 0}, r, {{0, -10, -10}, {10, 10, 10}}), v / 2, 1e-10 * v);
  EXPECT_NEAR(sphere_box_volume({0, 0, 0}, r, {{0, 0, -10}, {10, 10, 10}}), v / 4, 1e-10 * v);
  EXPECT_NEAR(sphere_box_volume({0, 0, 0}, r, {{0, 0, 0}, {10, 10, 10}}), v / 8, 1e-10 * v);
  // Spherical caps cut by a side wall and by the bottom face: π h² (3r - h) / 3.
  for (const double d : {-0.7, -0.2, 0.3, 0.85}) {
    const double h = r - d;
    const double cap = kPi * h * h * (3 * r - h) / 3;
    EXPECT_NEAR(sphere_box_volume({0, 0, 0}, r, {{d, -10, -10}, {10, 10, 10}}), cap, 1e-10 * v)
        << d;
    EXPECT_NEAR(sphere_box_volume({0, 0, 0}, r, {{-10, -10, d}, {10, 10, 10}}), cap, 1e-10 * v)
        << d;
  }
  // Two perpendicular side walls off the centre: the sum over the four quadrant boxes is the
  // whole sphere.
  const double a = 0.35, b = -0.5;
  double sum = 0.0;
  for (const auto& bx : {Box3{{-10, -10, -10}, {a, b, 10}}, Box3{{a, -10, -10}, {10, b, 10}},
                         Box3{{-10, b, -10}, {a, 10, 10}}, Box3{{a, b, -10}, {10, 10, 10}}}) {
    sum += sphere_box_volume({0, 0, 0}, r, bx);
  }
  EXPECT_NEAR(sum, v, 1e-10 * v);
}

TEST(PackingStats, bulk_fraction_of_a_simple_cubic_lattice_is_pi_over_six) {
  // Unit spheres (D = 2) on a cubic lattice of spacing 2 filling a 30 x 30 x 20 box: every
  // region face lies on cell boundaries, so phi = π/6 exactly.
  std::vector<Vec3> c;
  std::vector<double> r;
  for (int k = 0; k < 10; ++k)
    for (int j = 0; j < 15; ++j)
      for (int i = 0; i < 15; ++i) {
        c.push_back({1.0 + 2 * i, 1.0 + 2 * j, 1.0 + 2 * k});
        r.push_back(1.0);
      }
  const BulkFraction bf = bulk_solid_fraction(c, r, 30.0, 30.0);
  EXPECT_NEAR(bf.top, 20.0, 1e-12);
  EXPECT_NEAR(bf.region.lo.x, 6.0, 1e-12);
  EXPECT_NEAR(bf.region.hi.z, 14.0, 1e-12);
  EXPECT_NEAR(bf.phi, kPi / 6.0, 1e-9);
  const Coordination z = coordination(c, r, 1e-9, {{5, 5, 5}, {25, 25, 15}});
  EXPECT_NEAR(z.mean, 6.0, 1e-12);
}
