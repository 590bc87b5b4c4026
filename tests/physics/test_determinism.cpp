// Reproducibility: the trajectory does not depend on the order of particles in memory (up to
// summation round-off), the same configuration gives a bitwise identical state, and the Verlet
// list never misses a contact in a dense agitated run.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numeric>
#include <vector>

#include "core/rng.hpp"
#include "engine/system.hpp"
#include "support/dem_scenes.hpp"

using namespace tiltdem;
using namespace tiltdem::test;

namespace {

const Vec3 gravity{0.0, 0.0, -1e-3};  // kappa = 1e3: a pile forms within a few thousand steps

/// 300 polydisperse spheres (radii 0.5 +- 10 %) dropped with random velocities into a 6 x 6 box,
/// e = 0.8, mu = 0.4. `order` (optional) permutes them in memory before the start.
void make_pile(System& s, std::uint64_t seed, const std::vector<std::uint32_t>& order = {}) {
  Rng rng(seed);
  Particles& p = s.particles;
  random_packing(p, 300, 0.5, 0.1, {0.0, 0.0, 0.0}, {6.0, 6.0, 14.0}, 0.0, rng);
  for (std::size_t i = 0; i < p.size(); ++i) {
    p.set_vel(i, {rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02)});
    p.set_omega(i, {rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02)});
  }
  if (!order.empty()) p.permute(order);
  s.walls = closed_box(6.0, 6.0, 14.0);
  s.contact = contact_params(0.8, 0.4);
  s.dt = s.contact.collision_time(0.5 * 0.729) / 50.0;
  s.initialize(gravity);
}

struct Deviation {
  double x = 0.0, v = 0.0, w = 0.0;  // max |difference| / scale (D, max |v|, max |omega|)
};

Deviation compare_by_id(const Particles& a, const Particles& b) {
  const auto sa = slots_by_id(a), sb = slots_by_id(b);
  double vmax = 0.0, wmax = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    vmax = std::max(vmax, norm(a.vel(i)));
    wmax = std::max(wmax, norm(a.omega(i)));
  }
  Deviation d;
  for (std::size_t id = 0; id < a.size(); ++id) {
    const std::size_t i = sa[id], j = sb[id];
    d.x = std::max(d.x, norm(a.pos(i) - b.pos(j)));
    d.v = std::max(d.v, norm(a.vel(i) - b.vel(j)) / vmax);
    d.w = std::max(d.w, norm(a.omega(i) - b.omega(j)) / wmax);
  }
  return d;
}

std::vector<std::uint32_t> random_order(std::size_t n, std::uint64_t seed) {
  Rng rng(seed);
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  for (std::size_t k = n; k > 1; --k) std::swap(order[k - 1], order[rng.below(k)]);
  return order;
}

// Summation-order differences (1e-16) are amplified by the chaotic dynamics of the pile, about
// x1000 per 1500 steps here (measured: 2e-13 after 1500 steps, 1e-10 after 3000, 2e-6 after
// 6000); 2500 steps (~50 collision times, >100 rebuilds) keep the comparison at ~1e-12.
constexpr int order_steps = 2500;

}  // namespace

TEST(Determinism, trajectory_does_not_depend_on_memory_order) {
  for (const int sort_interval : {0, 1}) {
    System a, b;
    a.sort_interval = b.sort_interval = sort_interval;
    make_pile(a, 5);
    make_pile(b, 5, random_order(a.particles.size(), 99));
    for (int k = 0; k < order_steps; ++k) {
      a.step(gravity);
      b.step(gravity);
    }
    const Deviation d = compare_by_id(a.particles, b.particles);
    std::printf(
        "[measured] memory order, sort_interval %d, %d steps: max dx/D %.1e, dv/vmax "
        "%.1e, dw/wmax %.1e (%llu and %llu builds, %llu contacts)\n",
        sort_interval, order_steps, d.x, d.v, d.w,
        static_cast<unsigned long long>(a.neighbors.stats.builds),
        static_cast<unsigned long long>(b.neighbors.stats.builds),
        static_cast<unsigned long long>(a.contact_stats().touching));
    EXPECT_LT(d.x, 1e-9);
    EXPECT_LT(d.v, 1e-9);
    EXPECT_LT(d.w, 1e-9);
    EXPECT_GT(a.neighbors.stats.builds, 10u);
    EXPECT_GT(a.contact_stats().touching, 100u);
  }
}

namespace {}  // namespace

TEST(Determinism, same_configuration_gives_bitwise_identical_state) {
  System a, b;
  a.sort_interval = b.sort_interval = 3;
  make_pile(a, 8);
  make_pile(b, 8);
  for (int k = 0; k < 3000; ++k) {
    a.step(gravity);
    b.step(gravity);
  }
  const Particles &p = a.particles, &q = b.particles;
  for (const auto member :
       {&Particles::x, &Particles::y, &Particles::z, &Particles::vx, &Particles::vy, &Particles::vz,
        &Particles::wx, &Particles::wy, &Particles::wz, &Particles::fx, &Particles::fy,
        &Particles::fz, &Particles::tx, &Particles::ty, &Particles::tz, &Particles::radius}) {
    EXPECT_TRUE(same_bytes(p.*member, q.*member));
  }
  EXPECT_TRUE(same_bytes(p.id, q.id));
  EXPECT_TRUE(same_bytes(a.neighbors.partner, b.neighbors.partner));
  EXPECT_TRUE(same_bytes(a.neighbors.xi, b.neighbors.xi));
  EXPECT_TRUE(same_bytes(a.neighbors.flags, b.neighbors.flags));
  EXPECT_TRUE(same_bytes(a.neighbors.wall_xi, b.neighbors.wall_xi));
  EXPECT_EQ(a.time, b.time);
}

// Above System::inverses_stored_up_to the kicks compute 1/m and 1/I from mass and radius instead
// of reading them (16 bytes per particle less): the same trajectory bit for bit, 1 and 2 threads;
// a particle with a locked rotation (1/I = 0) keeps the stored inverses.
TEST(Determinism, computed_inverses_give_the_bitwise_same_trajectory) {
  for (const int threads : {1, 2}) {
    System a, b;
    a.threads = b.threads = threads;
    b.inverses_stored_up_to = 0;
    make_pile(a, 8);
    make_pile(b, 8);
    ASSERT_FALSE(a.particles.computes_inverses());
    ASSERT_TRUE(b.particles.computes_inverses());
    EXPECT_TRUE(b.particles.inv_mass.empty() && b.particles.inv_inertia.empty());
    for (int k = 0; k < 2000; ++k) {
      a.step(gravity);
      b.step(gravity);
    }
    const Particles &p = a.particles, &q = b.particles;
    for (const auto member :
         {&Particles::x, &Particles::y, &Particles::z, &Particles::vx, &Particles::vy,
          &Particles::vz, &Particles::wx, &Particles::wy, &Particles::wz, &Particles::fx,
          &Particles::fy, &Particles::fz, &Particles::tx, &Particles::ty, &Particles::tz}) {
      EXPECT_TRUE(same_bytes(p.*member, q.*member)) << threads;
    }
    EXPECT_TRUE(same_bytes(p.id, q.id));
    EXPECT_TRUE(same_bytes(a.neighbors.xi, b.neighbors.xi));
    EXPECT_EQ(a.kinetic_energy(), b.kinetic_energy());
    for (std::size_t i = 0; i < p.size(); ++i) {
      EXPECT_EQ(q.inverse_mass(i), p.inv_mass[i]);
      EXPECT_EQ(q.inverse_inertia(i), p.inv_inertia[i]);
    }
    // Stored again (a smaller system, or the policy changed): the same values.
    b.particles.store_inverses();
    EXPECT_TRUE(same_bytes(p.inv_mass, q.inv_mass));
    EXPECT_TRUE(same_bytes(p.inv_inertia, q.inv_inertia));
  }
  System c;
  c.inverses_stored_up_to = 0;
  Rng rng(3);
  random_packing(c.particles, 20, 0.5, 0.1, {0.0, 0.0, 0.0}, {4.0, 4.0, 8.0}, 0.0, rng);
  c.particles.inv_inertia[3] = 0.0;  // rotation locked
  c.walls = closed_box(4.0, 4.0, 8.0);
  c.contact = contact_params(0.8, 0.4);
  c.dt = c.contact.collision_time(0.5 * 0.729) / 50.0;
  c.initialize(gravity);
  EXPECT_FALSE(c.particles.computes_inverses());
  EXPECT_EQ(c.particles.inverse_inertia(3), 0.0);
}

// Dense agitated pile: every touching pair is always in the list (checked against a brute-force
// search every 25 steps) and the counter of contacts found outside the list stays 0.
TEST(Determinism, no_missed_contacts_in_a_dense_run) {
  System s;
  s.sort_interval = 5;
  make_pile(s, 13);
  const Particles& p = s.particles;
  std::uint64_t checked = 0;
  for (int k = 0; k < 6000; ++k) {
    s.step(gravity);
    if (k % 25 != 0) continue;
    // Pairs of the list, as a set of keys.
    std::vector<std::uint64_t> listed;
    const NeighborList& nl = s.neighbors;
    for (std::uint32_t i = 0; i + 1 < nl.offset.size(); ++i)
      for (std::uint32_t e = nl.offset[i]; e < nl.offset[i + 1]; ++e)
        listed.push_back((std::uint64_t{i} << 32) | nl.partner[e]);
    std::sort(listed.begin(), listed.end());
    for (std::uint32_t i = 0; i < p.size(); ++i)
      for (std::uint32_t j = i + 1; j < p.size(); ++j) {
        if (norm(p.pos(j) - p.pos(i)) >= p.radius[i] + p.radius[j]) continue;
        ++checked;
        EXPECT_TRUE(std::binary_search(listed.begin(), listed.end(), (std::uint64_t{i} << 32) | j))
            << "step " << k << " pair " << i << ", " << j;
      }
  }
  std::printf("[measured] dense run: %llu touching pairs checked, %llu builds, %llu missed\n",
              static_cast<unsigned long long>(checked),
              static_cast<unsigned long long>(s.neighbors.stats.builds),
              static_cast<unsigned long long>(s.neighbors.stats.missed_contacts));
  EXPECT_GT(checked, 50000u);
  EXPECT_GT(s.neighbors.stats.builds, 50u);
  EXPECT_EQ(s.neighbors.stats.missed_contacts, 0u);
}
