// PHYSICS §10 T1, T2: collision time and restitution of the linear spring-dashpot.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "engine/system.hpp"

using namespace tiltdem;

namespace {

struct Collision {
  double e_measured;
  double contact_time;
};

/// Head-on collision of two free spheres (no walls, no gravity). `mass_ratio` = m_j / m_i via
/// the radius of j. dt = t_c / steps_per_tc.
Collision head_on(double e, double steps_per_tc, double mass_ratio = 1.0, bool tension_cut = false,
                  double phase = 0.0) {
  System s;
  const double r_i = 0.5, r_j = 0.5 * std::cbrt(mass_ratio);
  const double rho = 6.0 / std::numbers::pi;  // m = 1 for D = 1
  s.particles.add({0.0, 0.0, 0.0}, r_i, rho);
  s.particles.add({r_i + r_j + 0.01 + phase * 1e-3, 0.0, 0.0}, r_j, rho);
  const double v0 = 1e-3;
  s.particles.vx = {v0, -v0 / mass_ratio};  // zero total momentum
  s.contact.kn = 1.0;
  s.contact.kt = 2.0 / 7.0;
  s.contact.mu = 0.0;
  s.contact.tension_cut = tension_cut;
  s.contact.set_restitution(e);
  const double m_eff =
      s.particles.mass[0] * s.particles.mass[1] / (s.particles.mass[0] + s.particles.mass[1]);
  const double tc = s.contact.collision_time(m_eff);
  s.dt = tc / steps_per_tc;
  s.initialize({});
  const double vrel0 = s.particles.vx[0] - s.particles.vx[1];
  bool in_contact = false;
  double t_start = 0.0, t_end = 0.0, prev_delta = -1.0, prev_t = 0.0;
  for (int k = 0; k < 1000000; ++k) {
    s.step({});
    const double d = s.particles.x[1] - s.particles.x[0];
    const double delta = r_i + r_j - d;
    if (!in_contact && delta > 0.0) {
      in_contact = true;  // interpolate the zero crossing of the overlap
      t_start = prev_t + (s.time - prev_t) * (-prev_delta) / (delta - prev_delta);
    } else if (in_contact && delta <= 0.0) {
      t_end = prev_t + (s.time - prev_t) * prev_delta / (prev_delta - delta);
      break;
    }
    prev_delta = delta;
    prev_t = s.time;
  }
  // Advance a little so the velocities are post-collision.
  for (int k = 0; k < 3; ++k) s.step({});
  const double vrel1 = s.particles.vx[0] - s.particles.vx[1];
  return {-vrel1 / vrel0, (t_end - t_start) / tc};
}

}  // namespace

TEST(CollisionTime, undamped_contact_lasts_pi_sqrt_meff_over_kn) {
  const Collision c = head_on(1.0, 500.0);
  EXPECT_NEAR(c.contact_time, 1.0, 0.005);
}

TEST(CollisionTime, damped_contact_lasts_tc_of_damped_oscillator) {
  const Collision c = head_on(0.8, 500.0);
  EXPECT_NEAR(c.contact_time, 1.0, 0.005);
}

TEST(Restitution, restitution_matches_input_e08_e09_at_tc_over_50) {
  for (double e : {0.8, 0.9}) {
    const Collision c = head_on(e, 50.0);
    std::printf("[measured] sphere-sphere e = %.2f: e_meas = %.5f\n", e, c.e_measured);
    EXPECT_NEAR(c.e_measured, e, 0.01 * e) << "e = " << e;
  }
}

TEST(Restitution, restitution_matches_input_e05_at_tc_over_100) {
  const Collision c = head_on(0.5, 100.0);
  std::printf("[measured] sphere-sphere e = 0.50: e_meas = %.5f\n", c.e_measured);
  EXPECT_NEAR(c.e_measured, 0.5, 0.005);
}

TEST(Restitution, unequal_masses_give_the_same_restitution) {
  for (double e : {0.5, 0.8, 0.9}) {
    const Collision c = head_on(e, e == 0.5 ? 100.0 : 50.0, 8.0);
    EXPECT_NEAR(c.e_measured, e, 0.01 * e) << "e = " << e;
  }
}

TEST(Restitution, tension_cut_raises_measured_restitution_as_computed) {
  EXPECT_NEAR(head_on(0.8, 50.0, 1.0, true).e_measured, 0.808, 0.003);
  EXPECT_NEAR(head_on(0.5, 100.0, 1.0, true).e_measured, 0.549, 0.005);
}

namespace {

/// Normal impact of a sphere (m = 1, R = 0.5) on the floor, no gravity; m_eff = m.
double wall_restitution(double e, double steps_per_tc, bool tension_cut = false) {
  System s;
  const double r = 0.5;
  s.particles.add({0.0, 0.0, r + 0.01}, r, 6.0 / std::numbers::pi);
  const double v0 = 1e-3;
  s.particles.vz = {-v0};
  Wall floor;
  floor.normal = {0.0, 0.0, 1.0};
  floor.offset = 0.0;
  s.walls = {floor};
  s.contact.kn = 1.0;
  s.contact.mu_wall = 0.0;
  s.contact.tension_cut = tension_cut;
  s.contact.set_restitution(e);
  s.dt = s.contact.collision_time(s.particles.mass[0]) / steps_per_tc;
  s.initialize({});
  bool touched = false;
  for (int k = 0; k < 1000000; ++k) {
    s.step({});
    const bool touching = s.particles.z[0] < r;
    touched = touched || touching;
    if (touched && !touching) break;
  }
  s.step({});
  return s.particles.vz[0] / v0;
}

}  // namespace

TEST(Restitution, sphere_wall_restitution_matches_input) {
  for (double e : {0.5, 0.8, 0.9}) {
    const double e_meas = wall_restitution(e, e == 0.5 ? 100.0 : 50.0);
    std::printf("[measured] sphere-wall e = %.2f: e_meas = %.5f\n", e, e_meas);
    EXPECT_NEAR(e_meas, e, 0.01 * e) << "e = " << e;
  }
}

TEST(Restitution, sphere_wall_with_tension_cut_as_sphere_sphere) {
  EXPECT_NEAR(wall_restitution(0.8, 50.0, true), 0.808, 0.003);
  EXPECT_NEAR(wall_restitution(0.5, 100.0, true), 0.549, 0.005);
}
