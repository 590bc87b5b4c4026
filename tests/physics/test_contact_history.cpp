// PHYSICS §10 T4 (history rotation) and T5 (Coulomb truncation), on the pair law itself and on a
// sphere sliding in a System.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>

#include "contact/laws.hpp"
#include "engine/system.hpp"
#include "support/dem_scenes.hpp"

using namespace tiltdem;
using namespace tiltdem::test;

namespace {

constexpr double eps = std::numeric_limits<double>::epsilon();

/// Rotation by angle a about e_z.
Vec3 rot_z(const Vec3& v, double a) {
  return {std::cos(a) * v.x - std::sin(a) * v.y, std::sin(a) * v.x + std::cos(a) * v.y, v.z};
}

struct RigidRotation {
  Vec3 xi;       // stored displacement after the rotation
  Vec3 f_first;  // force on i at the first evaluation
  Vec3 f_last;   // force on i after the rotation by 90 degrees
  double max_xi_dot_n = 0.0;
  double max_dmag = 0.0;  // largest relative change of |xi| over the run
};

/// Two touching spheres (overlap 0.01, no damping) whose normal turns from e_x to e_y about e_z
/// in `steps` equal increments, with no relative motion at the contact (v_c = 0): the pair law
/// is called once per increment, as the force loop would.
template <HistoryRotation Rotation>
RigidRotation rotate_pair(const Vec3& xi0, int steps) {
  ContactParams cp = contact_params(1.0, 10.0);  // mu large: the spring never slides
  cp.dt = 0.05;
  const PairLaw<CundallStrack<Rotation, CoulombVariant::lammps>> law;
  PairKinematics k;
  k.delta = 0.01;
  k.m_eff = 0.5;
  k.vc = Vec3{};
  k.r_i = k.r_j = 0.5;
  k.r_h = 0.5;
  k.mu = cp.mu;
  RigidRotation out;
  Vec3 xi = xi0;
  std::uint8_t flags = pair_flag::touching;
  const double mag0 = norm(xi0);
  for (int s = 0; s <= steps; ++s) {
    const double a = 0.5 * std::numbers::pi * s / steps;
    k.n = {std::cos(a), std::sin(a), 0.0};
    PairForce f;
    law.evaluate(cp, k, xi, flags, f);
    if (s == 0) out.f_first = f.force;
    out.f_last = f.force;
    out.max_xi_dot_n = std::max(out.max_xi_dot_n, std::abs(dot(xi, k.n)) / mag0);
    out.max_dmag = std::max(out.max_dmag, std::abs(norm(xi) / mag0 - 1.0));
  }
  out.xi = xi;
  return out;
}

}  // namespace

// ---- T4 ----------------------------------------------------------------------------------

// xi in the plane of the rotation (along e_y = axis x n): the projection onto each new tangent
// plane is exactly along the rotated vector, so xi and the force turn with the pair.
TEST(HistoryRotation, xi_in_rotation_plane_turns_with_the_pair) {
  const Vec3 xi0{0.0, 3e-3, 0.0};
  for (const int steps : {10, 1000, 100000}) {
    const RigidRotation r = rotate_pair<HistoryRotation::rescale>(xi0, steps);
    const Vec3 expected = rot_z(xi0, 0.5 * std::numbers::pi);
    std::printf(
        "[measured] T4 in-plane, %d steps: |xi| rel change %.1e, xi.n/|xi| %.1e, "
        "|xi - R xi0|/|xi0| %.1e\n",
        steps, r.max_dmag, r.max_xi_dot_n, norm(r.xi - expected) / norm(xi0));
    EXPECT_LT(r.max_dmag, 1e-10);
    EXPECT_LT(r.max_xi_dot_n, 1e-12);
    EXPECT_LT(norm(r.xi - expected), 1e-10 * norm(xi0));
    // The whole force (normal and tangential) turns with the pair.
    const Vec3 f_expected = rot_z(r.f_first, 0.5 * std::numbers::pi);
    EXPECT_LT(norm(r.f_last - f_expected), 1e-10 * norm(r.f_first));
  }
}

// xi along the rotation axis stays tangent and unchanged.
TEST(HistoryRotation, xi_along_rotation_axis_is_unchanged) {
  const Vec3 xi0{0.0, 0.0, 3e-3};
  const RigidRotation r = rotate_pair<HistoryRotation::rescale>(xi0, 1000);
  EXPECT_LT(r.max_dmag, 1e-10);
  EXPECT_LT(r.max_xi_dot_n, 1e-12);
  EXPECT_LT(norm(r.xi - xi0), 1e-12 * norm(xi0));
}

// General xi (both components): |xi| and xi.n = 0 are kept exactly; the direction follows the
// pair to first order in the angle increment d: each projection shortens the in-plane component
// by cos d before the rescale, so after 90 degrees tan(angle to the axis) is off by a factor
// cos(d)^N ~ 1 - pi^2/(8N). The error therefore falls as 1/N (same algorithm as LAMMPS).
TEST(HistoryRotation, general_xi_keeps_magnitude_and_follows_pair_to_first_order) {
  const Vec3 xi0{0.0, 3e-3, 2e-3};
  const Vec3 expected = rot_z(xi0, 0.5 * std::numbers::pi);
  double previous_error = 0.0;
  for (const int steps : {1000, 10000}) {
    const RigidRotation r = rotate_pair<HistoryRotation::rescale>(xi0, steps);
    const double error = norm(r.xi - expected) / norm(xi0);
    const double bound = std::numbers::pi * std::numbers::pi / (8.0 * steps);
    std::printf(
        "[measured] T4 general xi, %d steps: |xi| rel change %.1e, xi.n/|xi| %.1e, "
        "direction error %.3e (pi^2/8N = %.3e)\n",
        steps, r.max_dmag, r.max_xi_dot_n, error, bound);
    EXPECT_LT(r.max_dmag, 1e-10);
    EXPECT_LT(r.max_xi_dot_n, 1e-12);
    EXPECT_LT(error, bound);
    if (previous_error > 0.0) {
      EXPECT_NEAR(previous_error / error, 10.0, 0.5);
    }
    previous_error = error;
  }
}

// The older project-only variant (option history_rotation=project_only) loses magnitude as
// cos(d)^N for xi in the rotation plane: ~ pi^2/(8N) relative after 90 degrees.
TEST(HistoryRotation, project_only_variant_shrinks_xi_as_cos_d_to_the_n) {
  const Vec3 xi0{0.0, 3e-3, 0.0};
  const int steps = 100;
  const RigidRotation r = rotate_pair<HistoryRotation::project_only>(xi0, steps);
  const double expected = std::pow(std::cos(0.5 * std::numbers::pi / steps), steps);
  EXPECT_NEAR(norm(r.xi) / norm(xi0), expected, 1e-12);
}

// ---- T5 ----------------------------------------------------------------------------------

namespace {

/// A pair in contact (fixed overlap, approaching slowly, damping on) driven with a tangential
/// slip velocity whose direction turns in the tangent plane; returns the worst deviations of
/// the capped force and of the stored xi over the sliding steps.
template <CoulombVariant Variant>
void check_coulomb_cap(int& sliding_steps, double& worst_cap, double& worst_xi) {
  ContactParams cp = contact_params(0.8, 0.4);
  cp.coulomb = Variant;
  cp.dt = 0.05;
  const PairLaw<CundallStrack<HistoryRotation::rescale, Variant>> law;
  PairKinematics k;
  k.n = {1.0, 0.0, 0.0};
  k.delta = 0.01;
  k.m_eff = 0.5;
  k.r_i = k.r_j = 0.5;
  k.r_h = 0.5;
  k.mu = cp.mu;
  const double bn = cp.bn(k.m_eff), bt = cp.bt_over_bn * bn;
  Vec3 xi;
  std::uint8_t flags = 0;
  sliding_steps = 0;
  worst_cap = worst_xi = 0.0;
  for (int s = 0; s < 2000; ++s) {
    const double a = 1e-3 * s;
    const double vn = 1e-4;
    k.vc = {vn, 2e-3 * std::cos(a), 2e-3 * std::sin(a)};
    PairForce f;
    law.evaluate(cp, k, xi, flags, f);
    // With n = e_x the normal part is exactly along x, so (y, z) is exactly F_t.
    const Vec3 ft{0.0, f.force.y, f.force.z};
    const Vec3 vt{0.0, k.vc.y, k.vc.z};
    const double fn = cp.kn * k.delta + bn * vn;
    EXPECT_DOUBLE_EQ(-f.force.x, fn);
    if (!(flags & pair_flag::sliding)) continue;
    ++sliding_steps;
    worst_cap = std::max(worst_cap, std::abs(norm(ft) / (cp.mu * fn) - 1.0));
    // The stored displacement reproduces the applied force in the variant's own form.
    const Vec3 from_xi = Variant == CoulombVariant::lammps ? -cp.kt * xi - bt * vt : -cp.kt * xi;
    const double scale = Variant == CoulombVariant::lammps ? norm(ft) + bt * norm(vt) : norm(ft);
    worst_xi = std::max(worst_xi, norm(from_xi - ft) / scale);
  }
}

}  // namespace

TEST(CoulombTruncation, lammps_form_caps_at_mu_fn_and_xi_reproduces_force) {
  int n = 0;
  double cap = 0.0, xi = 0.0;
  check_coulomb_cap<CoulombVariant::lammps>(n, cap, xi);
  std::printf(
      "[measured] T5 LAMMPS: %d sliding steps, max ||F_t|/(mu F_n) - 1| = %.1e, "
      "max xi mismatch %.1e\n",
      n, cap, xi);
  EXPECT_GT(n, 1800);  // loading the spring to the cap takes mu k_n delta / (k_t |v_t| dt) = 140
  EXPECT_LE(cap, 4.0 * eps);
  EXPECT_LE(xi, 4.0 * eps);
}

TEST(CoulombTruncation, liggghts_form_caps_at_mu_fn_and_xi_reproduces_force) {
  int n = 0;
  double cap = 0.0, xi = 0.0;
  check_coulomb_cap<CoulombVariant::liggghts>(n, cap, xi);
  std::printf(
      "[measured] T5 LIGGGHTS: %d sliding steps, max ||F_t|/(mu F_n) - 1| = %.1e, "
      "max xi mismatch %.1e\n",
      n, cap, xi);
  EXPECT_GT(n, 1800);
  EXPECT_LE(cap, 4.0 * eps);
  EXPECT_LE(xi, 4.0 * eps);
}

// The same through the engine: a locked sphere sliding down an incline (tilted gravity on a
// floor); the floor contact force is (F_t,x, F_t,y, F_n).
TEST(CoulombTruncation, sliding_sphere_in_system_is_at_the_cap) {
  for (const auto variant : {CoulombVariant::lammps, CoulombVariant::liggghts}) {
    System s;
    const double g0 = 5e-6, psi = 0.5;  // tan(psi) = 0.546 > mu
    const Vec3 g = g0 * Vec3{std::sin(psi), 0.0, -std::cos(psi)};
    s.particles.add({0.0, 0.0, 0.5 - g0 * std::cos(psi)}, 0.5, unit_density);
    s.particles.inv_inertia[0] = 0.0;
    s.walls = {plane({0.0, 0.0, 1.0}, 0.0)};
    s.contact = contact_params(0.8, 0.4);
    s.contact.coulomb = variant;
    s.dt = s.contact.collision_time(1.0) / 50.0;
    s.initialize(g);
    for (int k = 0; k < 5000; ++k) s.step(g);
    const Particles& p = s.particles;
    ASSERT_EQ(s.neighbors.wall_flags.size(), 1u);
    ASSERT_TRUE(s.neighbors.wall_flags[0] & pair_flag::sliding);
    const Vec3 ft{p.fx[0], p.fy[0], 0.0};
    const double fn = p.fz[0];
    EXPECT_NEAR(norm(ft) / (0.4 * fn), 1.0, 4.0 * eps);
    // The force was evaluated with the half-step velocity v - dt/2 (F/m + g); F_t is along x.
    const double vt = p.vx[0] - 0.5 * s.dt * (p.fx[0] + g.x);
    const double bt = s.contact.bt_over_bn * s.contact.bn(1.0);
    const Vec3 xi = s.neighbors.wall_xi[0];
    if (variant == CoulombVariant::lammps) {
      EXPECT_NEAR(-s.contact.kt * xi.x - bt * vt, ft.x, 1e-12 * (norm(ft) + bt * vt));
    } else {
      EXPECT_NEAR(-s.contact.kt * xi.x, ft.x, 4.0 * eps * norm(ft));
    }
    EXPECT_EQ(xi.y, 0.0);
    EXPECT_EQ(xi.z, 0.0);
  }
}
