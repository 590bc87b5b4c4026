// Results do not depend on the number of threads (SPEC §7): the same run with 1, 2 and 3 threads
// gives bitwise the same particles, springs and flags, through neighbour rebuilds, spatial
// re-sorts, particle removal, capillary bridges (SIMD batch path) and bonds (scalar path).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <numbers>
#include <string>
#include <vector>

#include "contact/capillary.hpp"
#include "contact/cohesion.hpp"
#include "core/rng.hpp"
#include "core/units.hpp"
#include "engine/force_partition.hpp"
#include "engine/system.hpp"
#include "prepare/humidify.hpp"
#include "support/dem_scenes.hpp"

using namespace tiltdem;
using namespace tiltdem::test;

namespace {

const Vec3 gravity{0.0, 0.0, -1e-3};

/// 400 polydisperse spheres with random velocities dropped into an 8 x 6 box.
void make_pile(System& s, int threads) {
  Rng rng(21);
  Particles& p = s.particles;
  random_packing(p, 400, 0.5, 0.1, {0.0, 0.0, 0.0}, {8.0, 6.0, 14.0}, 0.0, rng);
  for (std::size_t i = 0; i < p.size(); ++i) {
    p.set_vel(i, {rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03)});
    p.set_omega(i, {rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03)});
  }
  s.walls = closed_box(8.0, 6.0, 14.0);
  s.contact = contact_params(0.8, 0.4);
  s.dt = s.contact.collision_time(0.5 * 0.729) / 50.0;
  s.sort_interval = 3;
  s.threads = threads;
  s.initialize(gravity);
}

/// Every state array of b equals a's, byte for byte.
void expect_identical(const System& a, const System& b, const std::string& what) {
  const Particles &p = a.particles, &q = b.particles;
  for (const auto member :
       {&Particles::x, &Particles::y, &Particles::z, &Particles::vx, &Particles::vy, &Particles::vz,
        &Particles::wx, &Particles::wy, &Particles::wz, &Particles::fx, &Particles::fy,
        &Particles::fz, &Particles::tx, &Particles::ty, &Particles::tz}) {
    EXPECT_TRUE(same_bytes(p.*member, q.*member)) << what;
  }
  EXPECT_TRUE(same_bytes(p.id, q.id)) << what;
  EXPECT_TRUE(same_bytes(a.neighbors.partner, b.neighbors.partner)) << what;
  EXPECT_TRUE(same_bytes(a.neighbors.xi, b.neighbors.xi)) << what;
  EXPECT_TRUE(same_bytes(a.neighbors.flags, b.neighbors.flags)) << what;
  EXPECT_TRUE(same_bytes(a.neighbors.wall_xi, b.neighbors.wall_xi)) << what;
  EXPECT_TRUE(same_bytes(a.neighbors.wall_flags, b.neighbors.wall_flags)) << what;
  const ContactStats &s = a.contact_stats(), &t = b.contact_stats();
  EXPECT_EQ(s.touching, t.touching) << what;
  EXPECT_EQ(s.sliding, t.sliding) << what;
  EXPECT_EQ(s.bridges, t.bridges) << what;
  EXPECT_EQ(s.bonds, t.bonds) << what;
  EXPECT_EQ(s.wall_touching, t.wall_touching) << what;
  EXPECT_EQ(s.max_overlap, t.max_overlap) << what;
  EXPECT_EQ(a.neighbors.stats.builds, b.neighbors.stats.builds) << what;
}

/// The scenario: a falling pile (dry), a removal of the top layer, then capillary model A with
/// wall bridges, then bonds on top (a law without a batch form). Calls `check` after each stage.
template <class F>
void scenario(System& s, int threads, F&& check) {
  const long div = 1;  // full length also under sanitizers: the pile must form (~4 s there)
  make_pile(s, threads);
  for (long k = 0; k < 2500 / div; ++k) s.step(gravity);
  check("dry pile");
  std::vector<std::uint8_t> remove(s.particles.size(), 0);
  for (std::size_t i = 0; i < remove.size(); ++i) remove[i] = s.particles.z[i] > 5.0;
  s.remove_particles(remove);
  for (long k = 0; k < 300 / div; ++k) s.step(gravity);
  check("after removal");
  CapillaryInputs in;
  in.walls = true;
  in.range_ref_fraction = 0.05;
  s.cohesion.capillary = make_capillary_params(in, glass_units());
  humidify(s);
  for (long k = 0; k < 1000 / div; ++k) s.step(k < 500 / div ? gravity : Vec3{3e-4, 0.0, -1e-3});
  check("capillary");
  s.cohesion.bond = make_bond_params(2e-2, glass_units());
  form_bonds(s);
  for (long k = 0; k < 500 / div; ++k) s.step(Vec3{3e-4, 0.0, -1e-3});
  check("bonds");
}

}  // namespace

TEST(Threads, results_are_bitwise_independent_of_the_thread_count) {
  // Reference: one thread, states recorded after each stage.
  std::vector<System> ref;
  System a;
  scenario(a, 1, [&](const std::string&) { ref.push_back(a); });
  std::printf(
      "[measured] %zu particles left, %llu builds, %llu contacts, %llu bridges, %llu "
      "bonds\n",
      a.particles.size(), static_cast<unsigned long long>(a.neighbors.stats.builds),
      static_cast<unsigned long long>(ref[1].contact_stats().touching),
      static_cast<unsigned long long>(ref[2].contact_stats().bridges),
      static_cast<unsigned long long>(a.contact_stats().bonds));
  EXPECT_GT(ref[1].contact_stats().touching, 200u);
  EXPECT_GT(ref[2].contact_stats().bridges, 200u);
  EXPECT_GT(a.neighbors.stats.builds, 10u);
  EXPECT_GT(a.contact_stats().bonds, 50u);
  // (defer: chunk 0 kicks its last 100 rows in phase B, ForcePartition::kick_end, whatever the
  // timings say; the bonds stage runs the scalar loop with them)
  for (const auto& [threads, defer] : {std::pair{2, 0u}, std::pair{3, 0u}, std::pair{2, 100u}}) {
    ForcePartition::defer_rows_for_tests(defer);
    System b;
    std::size_t stage = 0;
    scenario(b, threads, [&](const std::string& what) {
      expect_identical(ref[stage++], b,
                       what + ", " + std::to_string(threads) + " threads, " +
                           std::to_string(defer) + " deferred");
    });
    EXPECT_EQ(stage, ref.size());
  }
  ForcePartition::defer_rows_for_tests(0);
}

TEST(Threads, changing_the_thread_count_mid_run_changes_nothing) {
  System a, b;
  make_pile(a, 1);
  make_pile(b, 2);
  const long n = 1200;
  for (long k = 0; k < n; ++k) {
    if (k % 100 == 0) b.threads = 1 + static_cast<int>((k / 100) % 3);
    a.step(gravity);
    b.step(gravity);
  }
  expect_identical(a, b, "threads changed every 100 steps");
}
