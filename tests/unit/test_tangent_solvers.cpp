// Tangent-position solvers of the Powell deposition (PHYSICS.md §7.1 step 3): constructed cases
// with a known answer, residuals, ordering, and degenerate inputs that must not crash or give NaN.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/rng.hpp"
#include "prepare/tangent.hpp"

using namespace tiltdem;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Vec3 random_unit(Rng& rng) {
  for (;;) {
    const Vec3 v{rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)};
    const double n = norm(v);
    if (n > 0.1 && n <= 1.0) return v / n;
  }
}

bool finite(const Vec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

double sphere_residual(const Vec3& p, const SphereSupport& s, double r) {
  return std::abs(norm(p - s.c) - (s.R + r));
}

double plane_residual(const Vec3& p, const PlaneSupport& q, double r) {
  return std::abs(dot(q.n, p) - q.offset - r);
}

double closest(const TangentSolutions& s, const Vec3& p) {
  double d = std::numeric_limits<double>::infinity();
  for (int k = 0; k < s.count; ++k) d = std::min(d, norm(s.p[k] - p));
  return d;
}

void expect_none_and_finite(const TangentSolutions& s) {
  EXPECT_EQ(s.count, 0);
  for (int k = 0; k < s.count; ++k) EXPECT_TRUE(finite(s.p[k]));
}

}  // namespace

TEST(TangentSSS, recovers_constructed_position_with_residual_below_1e_12) {
  Rng rng(7);
  int tested = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const Vec3 p{rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0, 5)};
    const double r = rng.uniform(0.7, 1.3);
    std::array<SphereSupport, 3> s;
    for (auto& sk : s) {
      sk.R = rng.uniform(0.7, 1.3);
      sk.c = p - (sk.R + r) * random_unit(rng);
    }
    // Skip nearly collinear centres (ill-conditioned by construction).
    const Vec3 nrm = cross(s[1].c - s[0].c, s[2].c - s[0].c);
    if (norm(nrm) < 0.05) continue;
    ++tested;
    const TangentSolutions sol = tangent_sss(s[0], s[1], s[2], r);
    ASSERT_GE(sol.count, 1);
    EXPECT_LT(closest(sol, p), 1e-9) << "trial " << trial;
    for (int k = 0; k < sol.count; ++k) {
      for (const auto& sk : s) EXPECT_LT(sphere_residual(sol.p[k], sk, r), 1e-12);
    }
    if (sol.count == 2) {
      EXPECT_GE(sol.p[0].z, sol.p[1].z - 1e-12);
    }
  }
  EXPECT_GT(tested, 1500);
}

TEST(TangentSSS, upper_solution_of_three_touching_spheres_on_a_plane) {
  // Three unit spheres at the corners of an equilateral triangle of side 2 in z = 0; a unit
  // sphere resting on them sits at height 2 sqrt(2/3) above the centroid.
  const double h = std::sqrt(3.0);
  const SphereSupport a{{0, 0, 0}, 1}, b{{2, 0, 0}, 1}, c{{1, h, 0}, 1};
  const TangentSolutions sol = tangent_sss(a, b, c, 1.0);
  ASSERT_EQ(sol.count, 2);
  const Vec3 up = *sol.upper();
  EXPECT_NEAR(up.x, 1.0, 1e-14);
  EXPECT_NEAR(up.y, h / 3.0, 1e-14);
  EXPECT_NEAR(up.z, 2.0 * std::sqrt(2.0 / 3.0), 1e-14);
  EXPECT_NEAR(sol.p[1].z, -up.z, 1e-14);
}

TEST(TangentSSS, frame_matches_solver_at_several_radii) {
  Rng rng(11);
  for (int trial = 0; trial < 200; ++trial) {
    std::array<SphereSupport, 3> s;
    for (auto& sk : s) sk = {{rng.uniform(0, 3), rng.uniform(0, 3), rng.uniform(0, 1)}, 1.0};
    const SssFrame frame(s[0], s[1], s[2]);
    for (const double r : {0.85, 1.0, 1.15}) {
      const TangentSolutions ref = tangent_sss(s[0], s[1], s[2], r);
      const TangentSolutions fs = frame.solve(r);
      ASSERT_EQ(ref.count, fs.count);
      Vec3 up;
      ASSERT_EQ(frame.upper(r, up), ref.count > 0);
      if (ref.count == 0) continue;
      EXPECT_LT(norm(ref.p[0] - fs.p[0]), 1e-15);
      if (ref.count == 2 && ref.p[0].z - ref.p[1].z > 1e-6) {
        EXPECT_LT(norm(up - ref.p[0]), 1e-12);
      }
    }
  }
}

TEST(TangentSSS, degenerate_supports_give_no_solution_and_no_nan) {
  const SphereSupport a{{0, 0, 0}, 1}, b{{2, 0, 0}, 1}, c{{1, 1, 0}, 1};
  // Coincident centres.
  expect_none_and_finite(tangent_sss(a, a, c, 1.0));
  expect_none_and_finite(tangent_sss(a, b, b, 1.0));
  // Collinear centres.
  expect_none_and_finite(tangent_sss(a, b, {{4, 0, 0}, 1}, 1.0));
  expect_none_and_finite(tangent_sss(a, b, {{1, 1e-14, 0}, 1}, 1.0));
  // Too far apart to be touched together.
  expect_none_and_finite(tangent_sss(a, {{10, 0, 0}, 1}, {{5, 8, 0}, 1}, 1.0));
  // Radius so negative that a distance R + r is not positive.
  expect_none_and_finite(tangent_sss(a, b, c, -2.0));
  // NaN and infinite input.
  expect_none_and_finite(tangent_sss({{kNaN, 0, 0}, 1}, b, c, 1.0));
  expect_none_and_finite(tangent_sss(a, b, c, kNaN));
  expect_none_and_finite(
      tangent_sss(a, {{std::numeric_limits<double>::infinity(), 0, 0}, 1}, c, 1.0));
}

TEST(TangentSSP, recovers_constructed_position_with_residual_below_1e_12) {
  Rng rng(3);
  int tested = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const Vec3 p{rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0, 5)};
    const double r = rng.uniform(0.7, 1.3);
    const PlaneSupport q{random_unit(rng), 0.0};
    const PlaneSupport plane{q.n, dot(q.n, p) - r};
    std::array<SphereSupport, 2> s;
    for (auto& sk : s) {
      sk.R = rng.uniform(0.7, 1.3);
      sk.c = p - (sk.R + r) * random_unit(rng);
    }
    const Vec3 u = s[1].c - s[0].c;
    if (norm(u) < 0.2 || norm(cross(u / norm(u), plane.n)) < 0.2) continue;
    ++tested;
    const TangentSolutions sol = tangent_ssp(s[0], s[1], plane, r);
    ASSERT_GE(sol.count, 1);
    EXPECT_LT(closest(sol, p), 1e-9) << "trial " << trial;
    for (int k = 0; k < sol.count; ++k) {
      for (const auto& sk : s) EXPECT_LT(sphere_residual(sol.p[k], sk, r), 1e-12);
      EXPECT_LT(plane_residual(sol.p[k], plane, r), 1e-12);
    }
  }
  EXPECT_GT(tested, 1000);
}

TEST(TangentSSP, two_floor_spheres_give_two_floor_positions_in_a_fixed_order) {
  const PlaneSupport floor{{0, 0, 1}, 0};
  const SphereSupport a{{0, 0, 1}, 1}, b{{2, 0, 1}, 1};
  Vec3 first_prev;
  for (const double r : {0.9, 1.0, 1.1}) {
    const TangentSolutions sol = tangent_ssp(a, b, floor, r);
    ASSERT_EQ(sol.count, 2);
    for (int k = 0; k < 2; ++k) {
      EXPECT_NEAR(sol.p[k].z, r, 1e-14);
      EXPECT_NEAR(sol.p[k].x, 1.0, 1e-14);
    }
    // Same branch first for every r (the order depends only on the supports).
    if (r > 0.9) {
      EXPECT_GT(sol.p[0].y * first_prev.y, 0.0);
    }
    first_prev = sol.p[0];
  }
}

TEST(TangentSSP, degenerate_cases_give_no_solution_and_no_nan) {
  const PlaneSupport floor{{0, 0, 1}, 0};
  // Line of centres along the plane normal: a circle parallel to the plane.
  expect_none_and_finite(tangent_ssp({{0, 0, 1}, 1}, {{0, 0, 3}, 1}, floor, 1.0));
  // Coincident centres.
  expect_none_and_finite(tangent_ssp({{0, 0, 1}, 1}, {{0, 0, 1}, 1}, floor, 1.0));
  // Spheres too far apart.
  expect_none_and_finite(tangent_ssp({{0, 0, 1}, 1}, {{9, 0, 1}, 1}, floor, 1.0));
  // Plane out of reach.
  expect_none_and_finite(tangent_ssp({{0, 0, 10}, 1}, {{2, 0, 10}, 1}, floor, 1.0));
  // Garbage.
  expect_none_and_finite(tangent_ssp({{kNaN, 0, 1}, 1}, {{2, 0, 1}, 1}, floor, 1.0));
  expect_none_and_finite(tangent_ssp({{0, 0, 1}, 1}, {{2, 0, 1}, 1}, {{0, 0, 0}, 0}, 1.0));
}

TEST(TangentSPP, recovers_constructed_position_with_residual_below_1e_12) {
  Rng rng(5);
  int tested = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const Vec3 p{rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0, 5)};
    const double r = rng.uniform(0.7, 1.3);
    const Vec3 n1 = random_unit(rng), n2 = random_unit(rng);
    if (norm(cross(n1, n2)) < 0.2) continue;
    const PlaneSupport q1{n1, dot(n1, p) - r}, q2{n2, dot(n2, p) - r};
    const SphereSupport s{{}, rng.uniform(0.7, 1.3)};
    const SphereSupport sph{p - (s.R + r) * random_unit(rng), s.R};
    ++tested;
    const TangentSolutions sol = tangent_spp(sph, q1, q2, r);
    ASSERT_GE(sol.count, 1);
    EXPECT_LT(closest(sol, p), 1e-9);
    for (int k = 0; k < sol.count; ++k) {
      EXPECT_LT(sphere_residual(sol.p[k], sph, r), 1e-12);
      EXPECT_LT(plane_residual(sol.p[k], q1, r), 1e-12);
      EXPECT_LT(plane_residual(sol.p[k], q2, r), 1e-12);
    }
  }
  EXPECT_GT(tested, 1500);
}

TEST(TangentSPP, sphere_in_a_vertical_corner_rests_on_a_sphere_below) {
  // Walls x = 0 and y = 0; a unit sphere at (1, 1, 1) supports another one above it.
  const PlaneSupport wx{{1, 0, 0}, 0}, wy{{0, 1, 0}, 0};
  const TangentSolutions sol = tangent_spp({{1, 1, 1}, 1}, wx, wy, 1.0);
  ASSERT_EQ(sol.count, 2);
  EXPECT_NEAR(sol.p[0].z, 3.0, 1e-14);
  EXPECT_NEAR(sol.p[1].z, -1.0, 1e-14);
}

TEST(TangentSPP, parallel_planes_or_out_of_reach_give_no_solution) {
  const PlaneSupport wx0{{1, 0, 0}, 0}, wx1{{-1, 0, 0}, -10}, wy{{0, 1, 0}, 0};
  expect_none_and_finite(tangent_spp({{5, 1, 1}, 1}, wx0, wx1, 1.0));
  expect_none_and_finite(tangent_spp({{5, 1, 1}, 1}, wx0, wx0, 1.0));
  expect_none_and_finite(tangent_spp({{8, 8, 1}, 1}, wx0, wy, 1.0));
  expect_none_and_finite(tangent_spp({{kNaN, 8, 1}, 1}, wx0, wy, 1.0));
}

TEST(TangentPPP, corner_of_floor_and_two_walls) {
  const PlaneSupport fl{{0, 0, 1}, 0}, wx{{-1, 0, 0}, -5}, wy{{0, 1, 0}, 0};
  const auto p = tangent_ppp(fl, wx, wy, 0.5);
  ASSERT_TRUE(p.has_value());
  EXPECT_NEAR(p->x, 4.5, 1e-14);
  EXPECT_NEAR(p->y, 0.5, 1e-14);
  EXPECT_NEAR(p->z, 0.5, 1e-14);
  EXPECT_FALSE(tangent_ppp(fl, fl, wy, 0.5).has_value());
  EXPECT_FALSE(tangent_ppp(wx, {{1, 0, 0}, 0}, wy, 0.5).has_value());
}

TEST(Stability, sphere_on_three_spheres_is_stable_off_centre_is_not) {
  const double h = std::sqrt(3.0);
  const SphereSupport a{{0, 0, 0}, 1}, b{{2, 0, 0}, 1}, c{{1, h, 0}, 1};
  const Vec3 p = *tangent_sss(a, b, c, 1.0).upper();
  const std::array<Vec3, 3> q = {contact_point(a, p), contact_point(b, p), contact_point(c, p)};
  for (const auto& qk : q) EXPECT_NEAR(norm(qk - p), 1.0, 1e-14);  // on the new sphere's surface
  EXPECT_TRUE(is_gravitationally_stable(p, q));
  EXPECT_NEAR(stability_margin(p, q), 1.0 / 3.0, 1e-12);
  // The same contacts seen from a centre shifted outside the triangle.
  EXPECT_FALSE(is_gravitationally_stable(p + Vec3{3, 0, 0}, q));
  // Hanging under the three contact points.
  EXPECT_FALSE(is_gravitationally_stable(p - Vec3{0, 0, 5}, q));
}

TEST(Stability, degenerate_contact_triangle_is_unstable) {
  const Vec3 p{1, 0, 1};
  EXPECT_FALSE(is_gravitationally_stable(p, {Vec3{0, 0, 0}, Vec3{1, 0, 0}, Vec3{2, 0, 0}}));
  EXPECT_FALSE(is_gravitationally_stable(p, {Vec3{0, 0, 0}, Vec3{0, 0, 0}, Vec3{0, 0, 0}}));
  EXPECT_FALSE(is_gravitationally_stable(p, {Vec3{kNaN, 0, 0}, Vec3{1, 1, 0}, Vec3{2, 0, 0}}));
  EXPECT_LT(stability_margin(p, {Vec3{0, 0, 0}, Vec3{1, 0, 0}, Vec3{2, 0, 0}}), -1e100);
}

TEST(Stability, wall_contact_at_the_height_of_the_centre_is_accepted) {
  // Sphere against the wall x = 0, resting on two spheres further from the wall.
  const double r = 1.0;
  const PlaneSupport wall{{1, 0, 0}, 0};
  const SphereSupport a{{1.8, -1.0, 0.0}, 1}, b{{1.8, 1.0, 0.0}, 1};
  const TangentSolutions sol = tangent_ssp(a, b, wall, r);
  ASSERT_GE(sol.count, 1);
  const Vec3 p = sol.p[0];
  EXPECT_NEAR(p.x, 1.0, 1e-14);
  const std::array<Vec3, 3> q = {contact_point(a, p), contact_point(b, p),
                                 contact_point(wall, p, r)};
  EXPECT_NEAR(q[2].z, p.z, 1e-14);
  EXPECT_TRUE(is_gravitationally_stable(p, q));
}
