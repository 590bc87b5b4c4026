// PHYSICS §10 T15: the tilting frame. Gravity is rotated in the box frame, g_box(α) =
// g (sin α, 0, −cos α) with α = Ω t; a free sphere follows the analytic box-frame trajectory and
// a sphere held on the floor (rotation locked, no sliding) feels exactly −m g_box(α) from it.
// Also the leaving box (PHYSICS §7.2): a sphere that passes the cut downhill wall is removed and
// counted exactly once.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>

#include "engine/system.hpp"
#include "experiment/experiment.hpp"
#include "experiment/model.hpp"
#include "io/config.hpp"

using namespace tiltdem;

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;

Model paper_model() {
  return build_model(Config::from_preset("paper-dry"));
}
}  // namespace

TEST(TiltingFrame, gravity_in_the_box_frame_is_g_sin_alpha_0_minus_g_cos_alpha) {
  const Model m = paper_model();
  for (double a : {0.0, 10.0, 21.8, 45.0, 90.0}) {
    const Vec3 g = m.gravity(a);
    EXPECT_NEAR(g.x, m.g_reduced * std::sin(a * kDeg), 1e-15 * m.g_reduced);
    EXPECT_EQ(g.y, 0.0);
    EXPECT_NEAR(g.z, -m.g_reduced * std::cos(a * kDeg), 1e-15 * m.g_reduced);
    EXPECT_NEAR(norm(g), m.g_reduced, 1e-14 * m.g_reduced);
  }
  // The reduced gravity is the SI one in the model's units.
  EXPECT_NEAR(m.g_reduced * m.units.acceleration(), 9.81, 1e-12);
}

TEST(TiltingFrame, free_sphere_follows_the_analytic_box_frame_trajectory) {
  const Model m = paper_model();
  System s;
  s.contact = m.contact;
  s.dt = m.dt;
  s.particles.add({100, 100, 100}, 0.45, 6.0 / std::numbers::pi);  // far from everything
  const double omega = 90.0 / 0.5 * kDeg * m.units.time;  // 90 deg in 0.5 s, rad per reduced time
  s.initialize(m.gravity(0.0));
  const double g = m.g_reduced;
  const int steps = static_cast<int>(0.5 / m.units.time / m.dt);
  double worst = 0.0;
  for (int k = 1; k <= steps; ++k) {
    const double t = k * m.dt;
    s.step(m.gravity(omega * t / kDeg));
    const double x = 100 + g * (t - std::sin(omega * t) / omega) / omega;
    const double z = 100 - g * (1 - std::cos(omega * t)) / (omega * omega);
    worst = std::max(worst, std::hypot(s.particles.x[0] - x, s.particles.z[0] - z));
  }
  // Fallen distance at the end ~ g t^2 / 2; velocity Verlet is second order in dt.
  const double T = steps * m.dt;
  EXPECT_LT(worst, 1e-6 * 0.5 * g * T * T);
  EXPECT_GT(0.5 * g * T * T, 100.0);  // the test really moved the sphere (in diameters)
}

TEST(TiltingFrame, sphere_held_on_the_floor_feels_minus_m_g_box) {
  Model m = paper_model();
  System s;
  s.contact = m.contact;
  s.contact.mu_wall = 1e6;  // no sliding
  s.dt = m.dt;
  Box box;
  box.lx = box.ly = 20;
  box.height = 20;
  s.walls = box.walls();
  const double r = 0.5;
  s.particles.add({10, 10, r}, r, 6.0 / std::numbers::pi);
  s.particles.inv_inertia[0] = 0.0;  // rotation locked
  s.initialize(m.gravity(0.0));
  const double mass = s.particles.mass[0];
  // Settle at alpha = 0, then tilt slowly to 40 degrees.
  const Vec3 g0 = m.gravity(0.0);
  for (int k = 0; k < 20000; ++k) s.step(g0);
  const double rate = 40.0 * m.units.time;  // 40 deg/s in deg per reduced time
  double alpha = 0.0;
  double worst = 0.0;
  while (alpha < 40.0) {
    alpha += rate * m.dt;
    s.step(m.gravity(alpha));
    const Vec3 f{s.particles.fx[0], s.particles.fy[0], s.particles.fz[0]};
    const Vec3 expect = -mass * m.gravity(alpha);
    worst = std::max(worst, norm(f - expect) / (mass * m.g_reduced));
  }
  EXPECT_LT(worst, 1e-3);  // quasi-static: only the tiny elastic oscillation remains
  EXPECT_LT(std::abs(s.particles.x[0] - 10.0), 1e-3);  // held in place
}

namespace {
/// A 10 x 5 R box whose downhill wall is a lip of height `top`, holding one sphere of radius 0.5
/// and mass 1 centred at `centre` (identity `id`), in the paper-dry contact law; top = infinity:
/// the full wall.
System lip_system(const Model& m, double top, const Vec3& centre, std::int64_t id = 1) {
  System s;
  s.contact = m.contact;
  s.dt = m.dt;
  Box box;
  box.lx = 10;
  box.ly = 5;
  box.height = 10;
  s.walls = box.walls();
  s.walls[wall_x1].top = top;
  s.particles.add(centre, 0.5, 6.0 / std::numbers::pi, id);
  return s;
}
}  // namespace

TEST(LeavingBox, a_sphere_past_the_cut_downhill_wall_is_removed_and_counted_once) {
  const Model m = paper_model();
  const double r = 0.5, rho = 6.0 / std::numbers::pi, lx = 10.0;
  // Cut at floor level: the lip's edge is flush with the floor.
  System s = lip_system(m, 0.0, {8.0, 2.5, r}, 7);  // will leave
  s.particles.add({2.0, 2.5, r}, r, rho, 8);        // stays
  s.particles.vx[0] = 1e-2;
  s.initialize(m.gravity(0.0));
  std::vector<double> ejected;
  std::size_t removed = 0;
  const Vec3 g = m.gravity(0.0);
  for (int k = 0; k < 200000 && removed == 0; ++k) {
    s.step(g);
    removed += remove_ejected(s, lx, s.time, 0.0, ejected);
  }
  ASSERT_EQ(removed, 1u);
  for (int k = 0; k < 1000; ++k) {
    s.step(g);
    removed += remove_ejected(s, lx, s.time, 0.0, ejected);
  }
  EXPECT_EQ(removed, 1u);  // exactly once
  ASSERT_EQ(ejected.size(), 3u);
  EXPECT_EQ(ejected[2], 7.0);
  ASSERT_EQ(s.particles.size(), 1u);
  EXPECT_EQ(s.particles.id[0], 8);
  // With the full-height wall the same sphere bounces back and stays.
  System t = lip_system(m, std::numeric_limits<double>::infinity(), {8.0, 2.5, r}, 7);
  t.particles.vx[0] = 1e-2;
  t.initialize(g);
  std::vector<double> none;
  std::size_t n2 = 0;
  for (int k = 0; k < 200000; ++k) {
    t.step(g);
    n2 += remove_ejected(t, lx, t.time, 0.0, none);
  }
  EXPECT_EQ(n2, 0u);
  EXPECT_LT(t.particles.x[0], lx);
}

TEST(LeavingBox, lip_contact_geometry_faces_and_edge) {
  Box box;
  box.lx = 10;
  box.ly = 5;
  box.height = 10;
  Wall lip = box.walls()[wall_x1];
  lip.top = 1.0;
  // Inner face: the centre inside, below the top.
  Wall::Touch t = lip.contact({9.6, 2.0, 0.5});
  EXPECT_EQ(t.n, (Vec3{1, 0, 0}));
  EXPECT_NEAR(t.gap_distance, 0.4, 1e-15);
  // Outer face: the centre past the plane, below the top (a grain that went over the lip).
  t = lip.contact({10.3, 2.0, 0.5});
  EXPECT_EQ(t.n, (Vec3{-1, 0, 0}));
  EXPECT_NEAR(t.gap_distance, 0.3, 1e-15);
  // Above the top: the edge line (x = 10, z = 1); a 3-4-5 triangle.
  t = lip.contact({10.3, 2.0, 1.4});
  EXPECT_NEAR(t.gap_distance, 0.5, 1e-15);
  EXPECT_NEAR(t.n.x, -0.6, 1e-15);
  EXPECT_EQ(t.n.y, 0.0);
  EXPECT_NEAR(t.n.z, -0.8, 1e-15);
  t = lip.contact({9.7, 2.0, 1.4});
  EXPECT_NEAR(t.n.x, 0.6, 1e-15);
  EXPECT_NEAR(t.n.z, -0.8, 1e-15);
  // A full wall keeps its plane, also for a centre outside (it pushes it back in).
  const Wall full = box.walls()[wall_x1];
  t = full.contact({10.3, 2.0, 5.0});
  EXPECT_EQ(t.n, (Vec3{1, 0, 0}));
  EXPECT_NEAR(t.gap_distance, -0.3, 1e-15);
}

TEST(LeavingBox, sphere_balanced_on_the_lip_edge_rests_at_the_static_overlap_m_g_over_k_n) {
  const Model m = paper_model();
  const double top = 3.0, r = 0.5;
  System s = lip_system(m, top, {10.0, 2.5, top + r});  // centre straight above the edge
  const Vec3 g = m.gravity(0.0);
  s.initialize(g);
  const double tc = std::numbers::pi / std::sqrt(s.contact.kn / s.particles.mass[0]);
  const int steps = static_cast<int>(200 * tc / s.dt);
  for (int k = 0; k < steps; ++k) s.step(g);
  const double overlap = top + r - s.particles.z[0];
  const double expected = s.particles.mass[0] * m.g_reduced / s.contact.kn;
  EXPECT_NEAR(overlap, expected, 1e-3 * expected);
  EXPECT_EQ(s.particles.x[0], 10.0);  // the edge force is vertical: no sideways push
  EXPECT_EQ(s.contact_stats().wall_touching, 1u);
}

TEST(LeavingBox, grain_tipped_over_the_lip_leaves_without_a_violent_overlap) {
  // A sphere sitting on the edge, nudged outwards, rolls over it and falls outside the box:
  // the outer face and the edge push it away; the largest overlap stays at the static scale.
  const Model m = paper_model();
  const double top = 3.0, r = 0.5;
  System s = lip_system(m, top, {10.05, 2.5, top + std::sqrt(r * r - 0.05 * 0.05)});
  const Vec3 g = m.gravity(30.0);  // tilted: gravity pulls downhill (+x)
  s.initialize(g);
  std::vector<double> ejected;
  double worst = 0.0;
  std::size_t removed = 0;
  for (int k = 0; k < 400000 && removed == 0; ++k) {
    s.step(g);
    worst = std::max(worst, s.contact_stats().max_overlap);
    removed += remove_ejected(s, 10.0, s.time, 30.0, ejected);
  }
  EXPECT_EQ(removed, 1u);
  const double static_overlap = m.g_reduced / s.contact.kn;  // m g / k_n for m = 1
  EXPECT_LT(worst, 10 * static_overlap);
}
