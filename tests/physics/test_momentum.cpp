// Newton 3: the linear momentum of an isolated cluster (no walls, no gravity) is conserved to
// round-off while its grains collide with friction and damping.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/rng.hpp"
#include "engine/system.hpp"
#include "support/dem_scenes.hpp"

using namespace tiltdem;
using namespace tiltdem::test;

TEST(Momentum, isolated_frictional_cluster_conserves_linear_momentum_to_1e_12) {
  for (const std::uint64_t seed : {3u, 4u}) {
    System s;
    Rng rng(seed);
    // 80 spheres, radii 0.5 +- 15 %, overlaps up to 0.005 D, in a 6^3 cube around the origin.
    const std::size_t n =
        random_packing(s.particles, 80, 0.5, 0.15, {-3.0, -3.0, -3.0}, {3.0, 3.0, 3.0}, 0.005, rng);
    ASSERT_EQ(n, 80u);
    Particles& p = s.particles;
    const Vec3 drift{1e-3, -2e-3, 5e-4};
    double scale = 0.0;  // sum of |m v|
    for (std::size_t i = 0; i < n; ++i) {
      const Vec3 x = p.pos(i);
      const Vec3 v =
          drift - (3e-2 / std::max(norm(x), 0.1)) * x +
          Vec3{rng.uniform(-5e-3, 5e-3), rng.uniform(-5e-3, 5e-3), rng.uniform(-5e-3, 5e-3)};
      p.set_vel(i, v);
      p.set_omega(i,
                  {rng.uniform(-1e-2, 1e-2), rng.uniform(-1e-2, 1e-2), rng.uniform(-1e-2, 1e-2)});
      scale += p.mass[i] * norm(v);
    }
    s.contact = contact_params(0.8, 0.4);
    const double m_min = std::pow(0.85, 3.0);
    s.dt = s.contact.collision_time(0.5 * m_min) / 50.0;
    s.sort_interval = 2;
    s.initialize({});
    const Vec3 p0 = momentum(p);
    double worst = 0.0;
    std::uint64_t contact_steps = 0, sliding_steps = 0;
    for (int k = 0; k < 20000; ++k) {
      s.step({});
      contact_steps += s.contact_stats().touching;
      sliding_steps += s.contact_stats().sliding;
      if (k % 100 == 99) worst = std::max(worst, norm(momentum(p) - p0) / scale);
    }
    std::printf(
        "[measured] cluster seed %llu: %zu spheres, %llu pair-contact steps (%llu "
        "sliding), max |P - P0| / sum |m v| = %.2e\n",
        static_cast<unsigned long long>(seed), n, static_cast<unsigned long long>(contact_steps),
        static_cast<unsigned long long>(sliding_steps), worst);
    EXPECT_GT(contact_steps, 20000u);  // ~500 collisions of ~50 steps
    EXPECT_GT(sliding_steps, 5000u);
    EXPECT_LT(worst, 1e-12);
  }
}
