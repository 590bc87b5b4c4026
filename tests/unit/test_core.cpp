#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <thread>
#include <vector>

#include "core/particles.hpp"
#include "core/rng.hpp"
#include "core/thread_team.hpp"

using namespace tiltdem;

TEST(Particles, permute_moves_every_field_together) {
  Particles p;
  for (int k = 0; k < 4; ++k) p.add({1.0 * k, 2.0 * k, 3.0 * k}, 0.5 + 0.1 * k, 1.0);
  p.vx = {0, 10, 20, 30};
  const std::vector<std::uint32_t> order = {2, 0, 3, 1};
  p.permute(order);
  for (std::size_t k = 0; k < 4; ++k) {
    EXPECT_EQ(p.id[k], order[k]);
    EXPECT_DOUBLE_EQ(p.x[k], 1.0 * order[k]);
    EXPECT_DOUBLE_EQ(p.vx[k], 10.0 * order[k]);
    EXPECT_DOUBLE_EQ(p.radius[k], 0.5 + 0.1 * order[k]);
  }
}

TEST(Particles, mass_and_inertia_of_a_solid_sphere) {
  Particles p;
  p.add({0, 0, 0}, 0.5, 6.0 / 3.141592653589793);  // m = 1 for D = 1
  EXPECT_NEAR(p.mass[0], 1.0, 1e-15);
  EXPECT_NEAR(1.0 / p.inv_inertia[0], 0.1, 1e-15);
}

// Ids are 32-bit in memory (4 bytes per particle, docs/performance.md "Memory").
TEST(Particles, ids_beyond_32_bits_are_refused) {
  Particles p;
  p.add({0, 0, 0}, 0.5, 1.0, Particles::max_id);
  EXPECT_EQ(p.id[0], Particles::max_id);
  EXPECT_THROW(p.add({1, 0, 0}, 0.5, 1.0, Particles::max_id + 1), std::out_of_range);
  EXPECT_THROW(p.add({1, 0, 0}, 0.5, 1.0, std::int64_t{1} << 40), std::out_of_range);
  EXPECT_EQ(p.size(), 1u);
}

// Reference positions are 32-bit fixed point (quantum q = 2^-20 D): exactly 0 displacement
// right after a reset at any position, within q per coordinate of the true displacement after,
// references within q/2 of the positions they were taken at; beyond +-2^31 q they saturate.
TEST(Particles, reference_positions_in_fixed_point) {
  constexpr double q = Particles::reference_quantum;
  Particles p;
  Rng rng(17);
  for (int k = 0; k < 2000; ++k)
    p.add({rng.uniform(-300, 300), rng.uniform(-300, 300), rng.uniform(0, 50)}, 0.5, 1.0);
  p.set_reference_positions();
  std::vector<Vec3> moved(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) {
    EXPECT_EQ(norm(p.displacement(i)), 0.0) << i;
    const Vec3 r = p.reference(i), d = r - p.pos(i);
    EXPECT_LE(std::max({std::abs(d.x), std::abs(d.y), std::abs(d.z)}), 0.5 * q) << i;
    moved[i] = {rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)};
    p.set_pos(i, p.pos(i) + moved[i]);
  }
  double worst = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3 e = p.displacement(i) - moved[i];
    worst = std::max({worst, std::abs(e.x), std::abs(e.y), std::abs(e.z)});
  }
  EXPECT_LE(worst, q * (1.0 + 1e-6));  // two roundings of q/2 (and the move's own rounding)
  EXPECT_GT(worst, 0.1 * q);           // (a quantum, not double precision)
  // Saturation far outside any box, and NaN, give the extreme reference, no undefined behaviour.
  constexpr std::int32_t top = std::numeric_limits<std::int32_t>::max();
  EXPECT_EQ(Particles::to_reference_units(1e6), top);
  EXPECT_EQ(Particles::to_reference_units(-1e6), -top);
  EXPECT_EQ(Particles::to_reference_units(std::nan("")), -top);
  EXPECT_EQ(Particles::to_reference_units(2047.0), std::int32_t{2047} << 20);
}

TEST(Rng, same_seed_same_stream_and_state_restores) {
  Rng a(42), b(42);
  for (int k = 0; k < 10; ++k) EXPECT_EQ(a.next(), b.next());
  auto s = a.state();
  const double u = a.uniform();
  b.set_state(s);
  EXPECT_EQ(u, b.uniform());
  EXPECT_GE(u, 0.0);
  EXPECT_LT(u, 1.0);
}

// Each job index runs exactly once per call, whichever way the workers wait for it: spinning (calls
// back to back, or a pause shorter than the long spin), or asleep on the futex (pauses longer than
// ThreadTeam::spin_long_us, which then also make the spins short).
TEST(ThreadTeam, every_index_runs_once_after_spins_and_sleeps) {
  ThreadTeam& team = ThreadTeam::shared();
  const std::chrono::microseconds pauses[] = {
      std::chrono::microseconds(0), std::chrono::microseconds(ThreadTeam::spin_us * 3),
      std::chrono::microseconds(ThreadTeam::spin_long_us * 4), std::chrono::microseconds(0)};
  for (const auto pause : pauses) {
    for (int n = 2; n <= 3; ++n) {
      for (int rep = 0; rep < 20; ++rep) {
        std::vector<std::atomic<int>> calls(static_cast<std::size_t>(n));
        team.run(n, [&](int k) { calls[static_cast<std::size_t>(k)].fetch_add(1); });
        for (int k = 0; k < n; ++k)
          ASSERT_EQ(calls[static_cast<std::size_t>(k)].load(), 1)
              << "n " << n << " index " << k << " pause " << pause.count() << " us";
        std::this_thread::sleep_for(pause);
      }
    }
  }
}

// The round trip of a cache line between two threads: a handshake that ends (a wrong one hangs
// or ends early with a time near zero) and a time between a few nanoseconds and a millisecond.
TEST(ThreadTeam, round_trip_between_two_threads_is_measured) {
  const double ns = ThreadTeam::round_trip_ns(2000);
  if (std::isnan(ns)) GTEST_SKIP() << "one CPU";
  std::printf("[measured] core-to-core round trip %.0f ns\n", ns);
  EXPECT_GT(ns, 2.0);
  EXPECT_LT(ns, 1e6);
}

// A run from inside a job runs its jobs on the calling thread, in order.
TEST(ThreadTeam, nested_run_is_serial_and_in_order) {
  ThreadTeam& team = ThreadTeam::shared();
  std::vector<std::vector<int>> order(2);
  std::vector<char> on_caller(2, 1);
  team.run(2, [&](int k) {
    const auto self = std::this_thread::get_id();
    const auto kk = static_cast<std::size_t>(k);
    team.run(3, [&](int j) {
      order[kk].push_back(j);
      if (std::this_thread::get_id() != self) on_caller[kk] = 0;
    });
  });
  for (std::size_t k = 0; k < 2; ++k) {
    EXPECT_EQ(order[k], (std::vector<int>{0, 1, 2})) << "outer job " << k;
    EXPECT_TRUE(on_caller[k]) << "outer job " << k;
  }
}
