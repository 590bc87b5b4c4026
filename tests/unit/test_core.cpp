#include <gtest/gtest.h>

#include "core/particles.hpp"
#include "core/rng.hpp"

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
