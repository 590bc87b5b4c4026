// PHYSICS §10 T3 and the frictional single-sphere benchmarks: static friction and sliding on an
// incline with rotation locked, rolling without slipping, oblique impacts (gross sliding and
// sticking; cf. Chung & Ooi 2011 tests 6-7).
//
// Units: D = 1, m = 1, k_n = 1; gravity g0 = 1/kappa with kappa = k_n D / (m g) = 2e5 (PHYSICS
// §1), so one physical second for D = 1 mm is sqrt(kappa g / D) = 44 294 time units. The incline is
// emulated by tilting gravity by psi on a horizontal floor (equivalent, PHYSICS §4).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "engine/system.hpp"
#include "support/dem_scenes.hpp"

using namespace tiltdem;
using namespace tiltdem::test;

namespace {

constexpr double kappa = 2e5;
constexpr double g0 = 1.0 / kappa;
const double one_second = std::sqrt(kappa * 9.81 / 1e-3);  // time units per physical second

double deg(double d) {
  return d * std::numbers::pi / 180.0;
}

/// One sphere (m = 1, R = 0.5) resting on the floor z = 0 at its equilibrium overlap, gravity
/// g0 (sin psi, 0, -cos psi); dt = t_c / 50 for the sphere-wall pair.
struct Incline {
  System s;
  Vec3 g;
};

void setup_incline(Incline& inc, double psi, double mu, bool lock_rotation,
                   CoulombVariant variant = CoulombVariant::lammps) {
  System& s = inc.s;
  inc.g = g0 * Vec3{std::sin(psi), 0.0, -std::cos(psi)};
  const double r = 0.5;
  const double delta_eq = g0 * std::cos(psi);  // m g cos(psi) / k_n
  s.particles.add({0.0, 0.0, r - delta_eq}, r, unit_density);
  if (lock_rotation) s.particles.inv_inertia[0] = 0.0;
  s.walls = {plane({0.0, 0.0, 1.0}, 0.0)};
  s.contact = contact_params(0.8, mu);
  s.contact.coulomb = variant;
  s.dt = s.contact.collision_time(s.particles.mass[0]) / 50.0;
  s.initialize(inc.g);
}

void run_for(System& s, const Vec3& g, double duration) {
  const auto steps = static_cast<long>(std::ceil(duration / s.dt));
  for (long k = 0; k < steps; ++k) s.step(g);
}

/// Mean acceleration along x between t_settle and t_settle + window (exact for constant a).
double measured_acceleration(Incline& inc, double t_settle, double window) {
  run_for(inc.s, inc.g, t_settle);
  const double v1 = inc.s.particles.vx[0], t1 = inc.s.time;
  run_for(inc.s, inc.g, window);
  return (inc.s.particles.vx[0] - v1) / (inc.s.time - t1);
}

}  // namespace

// ---- T3: rotation locked -----------------------------------------------------------------

TEST(StaticFriction, locked_sphere_sticks_when_tan_psi_below_mu) {
  const double mu = 0.4;
  for (const double ratio : {0.5, 0.95}) {  // tan(psi) / mu
    for (const auto variant : {CoulombVariant::lammps, CoulombVariant::liggghts}) {
      Incline inc;
      const double psi = std::atan(ratio * mu);
      setup_incline(inc, psi, mu, true, variant);
      // The tangential spring has to load up to m g sin(psi) (xi = 3.5 g0 sin(psi), a few 1e-6 D);
      // let that transient die out, then require the sphere to stay put for one second.
      run_for(inc.s, inc.g, 3000.0);
      const Vec3 x_ref = inc.s.particles.pos(0);
      run_for(inc.s, inc.g, one_second);
      const double disp = norm(inc.s.particles.pos(0) - x_ref);
      std::printf(
          "[measured] stick tan(psi)/mu = %.2f variant %d: settling shift %.3e D (spring "
          "%.3e D), displacement in 1 s = %.3e D\n",
          ratio, static_cast<int>(variant), x_ref.x, g0 * std::sin(psi) / inc.s.contact.kt, disp);
      EXPECT_LT(disp, 1e-6) << "tan(psi)/mu = " << ratio;
      ASSERT_EQ(inc.s.neighbors.wall_flags.size(), 1u);
      EXPECT_EQ(inc.s.neighbors.wall_flags[0] & pair_flag::sliding, 0);
      // The friction force balances the downhill weight.
      EXPECT_NEAR(inc.s.particles.fx[0], -g0 * std::sin(psi), 1e-9 * g0);
    }
  }
}

TEST(StaticFriction, locked_sphere_slides_with_acceleration_g_sin_minus_mu_cos) {
  const double mu = 0.4;
  for (const double psi : {deg(30.0), std::atan(1.2 * mu), deg(60.0)}) {
    for (const auto variant : {CoulombVariant::lammps, CoulombVariant::liggghts}) {
      Incline inc;
      setup_incline(inc, psi, mu, true, variant);
      const double a = measured_acceleration(inc, 100.0, 2000.0);
      const double expected = g0 * (std::sin(psi) - mu * std::cos(psi));
      std::printf("[measured] slide psi = %.2f deg variant %d: a / a_expected - 1 = %.2e\n",
                  psi * 180.0 / std::numbers::pi, static_cast<int>(variant), a / expected - 1.0);
      EXPECT_NEAR(a, expected, 0.01 * expected) << "psi = " << psi;
      EXPECT_NEAR(inc.s.particles.vy[0], 0.0, 1e-15);
    }
  }
}

// ---- free rotation on an incline -----------------------------------------------------------

TEST(RollingFriction, free_sphere_rolls_without_slipping_a_5_7_g_sin_psi) {
  const double mu = 0.4;
  // Rolling needs a friction force (2/7) m g sin(psi) <= mu m g cos(psi): tan(psi) < 7/2 mu.
  for (const double ratio : {0.3, 0.9}) {  // tan(psi) / (7/2 mu)
    Incline inc;
    const double psi = std::atan(ratio * 3.5 * mu);
    setup_incline(inc, psi, mu, false);
    const double a = measured_acceleration(inc, 500.0, 2000.0);
    const double expected = 5.0 / 7.0 * g0 * std::sin(psi);
    const Particles& p = inc.s.particles;
    // Contact point (bottom, -R e_z) velocity: v + omega x (-R e_z) = v_x - R w_y along x.
    const double slip = p.vx[0] - p.radius[0] * p.wy[0];
    std::printf("[measured] roll psi = %.2f deg: a / (5/7 g sin psi) - 1 = %.2e, slip/v = %.2e\n",
                psi * 180.0 / std::numbers::pi, a / expected - 1.0, slip / p.vx[0]);
    EXPECT_NEAR(a, expected, 0.01 * expected);
    EXPECT_LT(std::abs(slip), 1e-6 * p.vx[0]);
    ASSERT_EQ(inc.s.neighbors.wall_flags.size(), 1u);
    EXPECT_EQ(inc.s.neighbors.wall_flags[0] & pair_flag::sliding, 0);
  }
}

TEST(RollingFriction, free_sphere_slips_when_tan_psi_above_7_2_mu) {
  const double mu = 0.1;
  const double psi = std::atan(1.5 * 3.5 * mu);
  Incline inc;
  setup_incline(inc, psi, mu, false);
  const double t1 = 200.0, window = 2000.0;
  run_for(inc.s, inc.g, t1);
  const double v1 = inc.s.particles.vx[0], w1 = inc.s.particles.wy[0], time1 = inc.s.time;
  run_for(inc.s, inc.g, window);
  const double dt = inc.s.time - time1;
  const double a = (inc.s.particles.vx[0] - v1) / dt;
  const double alpha = (inc.s.particles.wy[0] - w1) / dt;
  const double a_exp = g0 * (std::sin(psi) - mu * std::cos(psi));
  const double alpha_exp = 2.5 * mu * g0 * std::cos(psi) / 0.5;  // R F_t / I
  EXPECT_NEAR(a, a_exp, 0.01 * a_exp);
  EXPECT_NEAR(alpha, alpha_exp, 0.01 * alpha_exp);
}

// ---- oblique impacts -----------------------------------------------------------------------

namespace {

/// Velocities before and after an oblique impact, in the contact frame: normal component (> 0
/// approaching), tangential component of the centre velocity, and tangential velocity of the
/// contact point (relative velocities for a sphere-sphere impact).
struct Impact {
  double vn0, vt0, vn1, vt1, u0, u1;
  double spin1;  // contribution of the spins to u after the impact (u1 = vt1 + spin1)
  double e() const { return vn1 / vn0; }
};

/// A sphere (m = 1, R = 0.5, no spin) hits the floor with velocity (vt, 0, -vn), no gravity.
Impact wall_impact(const ContactParams& cp, double vn, double vt, double steps_per_tc,
                   double gap = 0.01) {
  System s;
  const double r = 0.5;
  s.particles.add({0.0, 0.0, r + gap}, r, unit_density);
  s.particles.set_vel(0, {vt, 0.0, -vn});
  s.walls = {plane({0.0, 0.0, 1.0}, 0.0)};
  s.contact = cp;
  s.dt = cp.collision_time(1.0) / steps_per_tc;
  s.initialize({});
  const Particles& p = s.particles;
  // Contact point of the sphere: x - R e_z; its velocity along x is v_x - R w_y.
  auto u = [&] { return p.vx[0] - r * p.wy[0]; };
  Impact im{vn, vt, 0.0, 0.0, u(), 0.0, 0.0};
  bool touched = false;
  for (long k = 0; k < 100000000; ++k) {
    s.step({});
    const bool touching = p.z[0] < r;
    touched = touched || touching;
    if (touched && !touching) break;
  }
  s.step({});  // one more so that the velocities are post-contact at full step
  im.vn1 = p.vz[0];
  im.vt1 = p.vx[0];
  im.u1 = u();
  im.spin1 = -r * p.wy[0];
  return im;
}

/// Two equal spheres (m = 1, R = 0.5, no spin) collide with relative velocity (vn, vt, 0), zero
/// total momentum, no gravity; they are placed so that the normal at first touch is e_x. The
/// normal turns during the contact by ~ vt t_c / D, which changes the normal/tangential split by
/// ~ (vt / vn) vt t_c / D relative; keep the velocities small for the frame to be fixed.
Impact sphere_impact(const ContactParams& cp, double vn, double vt, double steps_per_tc) {
  System s;
  const double r = 0.5;
  const double approach = 0.01 * r / vn;  // time to first touch
  s.particles.add({0.0, 0.0, 0.0}, r, unit_density);
  s.particles.add({2.0 * r + vn * approach, vt * approach, 0.0}, r, unit_density);
  s.particles.set_vel(0, {0.5 * vn, 0.5 * vt, 0.0});
  s.particles.set_vel(1, {-0.5 * vn, -0.5 * vt, 0.0});
  s.contact = cp;
  s.dt = cp.collision_time(0.5) / steps_per_tc;
  s.initialize({});
  const Particles& p = s.particles;
  // v_c = (v_0 - v_1) + (R w_0 + R w_1) x e_x; its y component is dv_y + R (w_0z + w_1z).
  auto u = [&] { return (p.vy[0] - p.vy[1]) + r * (p.wz[0] + p.wz[1]); };
  Impact im{vn, vt, 0.0, 0.0, u(), 0.0, 0.0};
  bool touched = false;
  for (long k = 0; k < 100000000; ++k) {
    s.step({});
    const bool touching = norm(p.pos(1) - p.pos(0)) < 2.0 * r;
    touched = touched || touching;
    if (touched && !touching) break;
  }
  s.step({});
  im.vn1 = p.vx[1] - p.vx[0];
  im.vt1 = p.vy[0] - p.vy[1];
  im.u1 = u();
  im.spin1 = r * (p.wz[0] + p.wz[1]);
  return im;
}

}  // namespace

// Gross sliding throughout the contact: the tangential impulse is mu times the normal impulse,
// so v_t' = v_t - mu (1 + e) v_n; sliding persists if v_t > 7/2 mu (1 + e) v_n (here 2.5 v_n).
TEST(ObliqueImpact, gross_sliding_rebound_vt_minus_mu_1_plus_e_vn) {
  const double mu = 0.4, e = 0.8, vn = 1e-6, vt = 5e-6;
  for (const auto variant : {CoulombVariant::lammps, CoulombVariant::liggghts}) {
    ContactParams cp = contact_params(e, mu);
    cp.coulomb = variant;
    for (const bool wall : {true, false}) {
      const Impact im = wall ? wall_impact(cp, vn, vt, 50.0) : sphere_impact(cp, vn, vt, 50.0);
      const double dvt = im.vt0 - im.vt1;
      // With the measured normal restitution (tension cut: 0.808, PHYSICS T2) the impulse ratio
      // is exactly mu whenever the cap is active.
      const double dvt_meas_e = mu * (1.0 + im.e()) * vn;
      const double dvt_nominal = mu * (1.0 + e) * vn;
      std::printf(
          "[measured] sliding impact %s variant %d: e = %.5f, dv_t / (mu (1+e_meas) v_n) - 1 = "
          "%.2e, dv_t / (mu (1+e) v_n) - 1 = %.2e, u'/u = %.4f\n",
          wall ? "wall" : "sphere", static_cast<int>(variant), im.e(), dvt / dvt_meas_e - 1.0,
          dvt / dvt_nominal - 1.0, im.u1 / im.u0);
      EXPECT_NEAR(dvt, dvt_meas_e, (wall ? 1e-12 : 1e-4) * dvt_meas_e);
      EXPECT_NEAR(dvt, dvt_nominal, 0.01 * dvt_nominal);
      EXPECT_GT(im.u1, 0.0);  // still sliding forwards at separation
      // Angular impulse about the centre: I dw = R m dv_t, so the spins change u by -5/2 dv_t
      // (sphere pair: each sphere contributes half of it). For the pair the normal turns by
      // vt t_c / D ~ 1e-5 during the contact, which is the tolerance of the fixed-frame split.
      EXPECT_NEAR(im.spin1, -2.5 * dvt, (wall ? 1e-9 : 1e-4) * dvt);
    }
  }
}

// Sticking regime with the default k_t = 2/7 k_n: the tangential and normal oscillation periods
// are equal for solid spheres (tangential effective mass 2/7 m), so the contact point performs
// exactly half a tangential oscillation during the contact and leaves with its tangential
// velocity reversed, u' = -u, i.e. v_t' = v_t - 4/7 u = 3/7 v_t (no initial spin). Undamped
// (e = 1), the ratio |F_t| / F_n = (k_t u)/(k_n v_n) is constant, so the contact sticks
// throughout if u < 7/2 mu v_n. This is what the linear spring model gives; the 5/7 rule is not.
TEST(ObliqueImpact, sticking_linear_spring_kt_2_7_kn_reverses_contact_velocity) {
  const double mu = 0.4, vn = 1e-3, vt = 0.2e-3;
  for (const double steps : {50.0, 500.0}) {
    for (const double phase : {0.0, 0.3, 0.7}) {  // contact onset within a step
      const double dt = contact_params(1.0, mu).collision_time(1.0) / steps;
      const double gap = 0.01 + phase * vn * dt;
      const Impact im = wall_impact(contact_params(1.0, mu), vn, vt, steps, gap);
      std::printf(
          "[measured] sticking impact kt = 2/7 kn, dt = tc/%g, phase %.1f: u'/u + 1 = %.2e, "
          "vt'/vt - 3/7 = %.2e\n",
          steps, phase, im.u1 / im.u0 + 1.0, im.vt1 / vt - 3.0 / 7.0);
      const double tol = steps == 50.0 ? 1e-3 : 1e-4;
      EXPECT_NEAR(im.u1 / im.u0, -1.0, tol);
      EXPECT_NEAR(im.vt1 / vt, 3.0 / 7.0, tol);
    }
  }
}

// Slip-to-roll (5/7) rule: in a tangentially stiff, well damped contact whose duration is many
// tangential periods (here omega_t = 5 omega_n, tangential damping ratio 0.7), the tangential
// oscillation dies out during the contact and the sphere leaves rolling: u' ~ 0, v_t' = 5/7 v_t,
// R w' = 5/7 v_t (rolling: the spin cancels v_t' at the contact point). (Pure Coulomb sliding that
// stops before separation gives the same result.)
TEST(ObliqueImpact, sticking_stiff_damped_tangential_contact_leaves_rolling_5_7) {
  const double mu = 0.4, vn = 1e-3, vt = 0.5e-3;  // 7/2 mu (1 + e) vn = 2.5 vn > vt
  ContactParams cp = contact_params(0.8, mu);
  const double m_t = 2.0 / 7.0;     // tangential effective mass of a sphere on a wall
  const double omega_t = 5.0;       // x omega_n = sqrt(k_n / m) = 1
  cp.kt = m_t * omega_t * omega_t;  // = 25 * 2/7 k_n
  const double bt = 2.0 * 0.7 * std::sqrt(cp.kt * m_t);
  cp.bt_over_bn = bt / cp.bn(1.0);
  const Impact im = wall_impact(cp, vn, vt, 500.0);
  std::printf(
      "[measured] stiff sticking impact: u'/u = %.2e, vt'/vt = %.6f, (u' - vt')/vt = %.6f\n",
      im.u1 / im.u0, im.vt1 / vt, im.spin1 / vt);
  EXPECT_LT(std::abs(im.u1), 1e-3 * std::abs(im.u0));
  EXPECT_NEAR(im.vt1 / vt, 5.0 / 7.0, 1e-3);
  EXPECT_NEAR(im.spin1 / vt, -5.0 / 7.0, 1e-3);
}

// A rotation-locked sphere (inv_inertia = 0) has no rotational kinetic energy (not 0 * inf).
TEST(StaticFriction, locked_sphere_kinetic_energy_is_translational) {
  Incline inc;
  setup_incline(inc, deg(30.0), 0.4, true);
  run_for(inc.s, inc.g, 100.0);
  const Particles& p = inc.s.particles;
  EXPECT_DOUBLE_EQ(inc.s.kinetic_energy(), 0.5 * p.mass[0] * norm2(p.vel(0)));
}
