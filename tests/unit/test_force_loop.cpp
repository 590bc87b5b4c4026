// The force loops skip the pairs that a law leaves idle: with capillary bridges that form on
// contact only, a pair within the bridge range that does not touch and has no bridge gets no
// force and keeps no state, so the loops do not evaluate it (engine/forces.hpp, skip_idle). The
// skip must change nothing: forces, torques, springs, flags and counts are compared byte for
// byte with a loop that evaluates every pair in range.
#include <gtest/gtest.h>

#include <cstring>
#include <numbers>
#include <type_traits>
#include <vector>

#include "contact/capillary.hpp"
#include "contact/cohesion.hpp"
#include "core/rng.hpp"
#include "core/units.hpp"
#include "engine/force_partition.hpp"
#include "engine/forces.hpp"
#include "engine/system.hpp"
#include "prepare/humidify.hpp"
#include "support/dem_scenes.hpp"

using namespace tiltdem;
using namespace tiltdem::test;

namespace {

/// Model A with the skip turned off: no batch form either, so the scalar loop evaluates every
/// pair within the range.
struct EvaluateEveryPair : CapillaryLinear {
  bool apart_without_state_is_idle() const { return false; }
};

struct Evaluated {
  System sys;
  ContactStats st;
};

/// Forces of the current state of `s` (copied) with `law`.
template <class Law>
Evaluated forces_with(const System& s, const Law& law, int threads) {
  Evaluated c{s, {}};
  ForcePartition part;
  accumulate_pair_forces(law, c.sys.contact, c.sys.particles, c.sys.neighbors, c.sys.walls, c.st,
                         part, threads);
  return c;
}

}  // namespace

TEST(ForceLoop, skipping_idle_pairs_changes_no_bit) {
  System s;
  Rng rng(5);
  random_packing(s.particles, 300, 0.5, 0.1, {0.0, 0.0, 0.0}, {7.0, 5.0, 12.0}, 0.0, rng);
  s.walls = closed_box(7.0, 5.0, 12.0);
  s.contact = contact_params(0.8, 0.4);
  s.dt = s.contact.collision_time(0.5 * 0.729) / 50.0;
  const Vec3 g{0.0, 0.0, -1e-3};
  s.initialize(g);
  for (int k = 0; k < 2500; ++k) s.step(g);
  CapillaryInputs in;
  in.range_ref_fraction = 0.1;  // a long range: many pairs within it and apart
  s.cohesion.capillary = make_capillary_params(in, glass_units());
  ASSERT_EQ(s.cohesion.capillary.form_on, BridgeFormation::contact);
  humidify(s);
  s.recompute_forces();

  std::size_t checked = 0, idle_max = 0, stretched_max = 0;
  for (int round = 0; round < 6; ++round) {
    // Pairs the loops skip now: within the range, apart, no state.
    std::size_t idle = 0, stretched = 0;
    const Particles& p = s.particles;
    const NeighborList& nl = s.neighbors;
    for (std::size_t i = 0; i + 1 < nl.offset.size(); ++i)
      for (std::uint32_t e = nl.offset[i]; e < nl.offset[i + 1]; ++e) {
        const std::uint32_t j = nl.partner[e];
        const double dist = norm(p.pos(j) - p.pos(i));
        const double gap = dist - p.radius[i] - p.radius[j];
        idle += gap > 0.0 && gap < nl.range && nl.flags[e] == 0;
        stretched += gap > 0.0 && (nl.flags[e] & pair_flag::bridge);
      }
    idle_max = std::max(idle_max, idle);
    stretched_max = std::max(stretched_max, stretched);
    dispatch_law(s.contact, s.cohesion, [&](const auto& law) {
      using Law = std::remove_cvref_t<decltype(law)>;
      if constexpr (std::is_same_v<typename Law::cohesion_type, CapillaryLinear>) {
        EvaluateEveryPair all;
        all.p = law.cohesion.p;
        const PairLaw<typename Law::tangential_type, EvaluateEveryPair> reference{all};
        for (const int threads : {1, 2}) {
          const Evaluated a = forces_with(s, law, threads);  // batched, skipping
          const Evaluated b = forces_with(s, reference, threads);
          for (const auto member : {&Particles::fx, &Particles::fy, &Particles::fz, &Particles::tx,
                                    &Particles::ty, &Particles::tz})
            EXPECT_TRUE(same_bytes(a.sys.particles.*member, b.sys.particles.*member)) << round;
          EXPECT_TRUE(same_bytes(a.sys.neighbors.xi, b.sys.neighbors.xi)) << round;
          EXPECT_TRUE(same_bytes(a.sys.neighbors.flags, b.sys.neighbors.flags)) << round;
          EXPECT_TRUE(same_bytes(a.sys.neighbors.wall_xi, b.sys.neighbors.wall_xi)) << round;
          EXPECT_EQ(a.st.touching, b.st.touching);
          EXPECT_EQ(a.st.bridges, b.st.bridges);
          EXPECT_EQ(a.st.active, b.st.active);
          EXPECT_EQ(a.st.max_overlap, b.st.max_overlap);
          ++checked;
        }
      }
    });
    // Shake the pile between rounds: contacts open and close, bridges stretch and rupture.
    for (std::size_t i = 0; i < s.particles.size(); ++i)
      s.particles.set_vel(
          i, s.particles.vel(i) + Vec3{rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02),
                                       rng.uniform(-0.02, 0.02)});
    for (int k = 0; k < 100; ++k) s.step(g);
  }
  std::printf(
      "[measured] up to %zu idle pairs skipped and %zu stretched bridges per evaluation, %zu "
      "evaluations compared\n",
      idle_max, stretched_max, checked);
  EXPECT_EQ(checked, 12u);
  EXPECT_GT(idle_max, 50u);       // the skip was exercised
  EXPECT_GT(stretched_max, 20u);  // next to pairs apart that must not be skipped
}
