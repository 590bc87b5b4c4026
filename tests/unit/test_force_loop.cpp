// The force loops skip the pairs that a law leaves idle: with capillary bridges that form on
// contact only, a pair within the bridge range that does not touch and has no bridge gets no
// force and keeps no state, so the loops do not evaluate it (engine/forces.hpp, skip_idle). The
// skip must change nothing: forces, torques, springs, flags and counts are compared byte for
// byte with a loop that evaluates every pair in range. The batched loop itself is compared with
// the scalar loop on a dry pile at the end.
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <numbers>
#include <stdexcept>
#include <type_traits>
#include <utility>
#include <vector>

#include "contact/capillary.hpp"
#include "contact/cohesion.hpp"
#include "core/rng.hpp"
#include "core/units.hpp"
#include "engine/batch_fill.hpp"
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

/// forces_with on `threads` chunks whose boundaries split the rows' cost in proportions `share`.
template <class Law>
Evaluated forces_split(const System& s, const Law& law, int threads, std::vector<double> share) {
  Evaluated c{s, {}};
  ForcePartition part;
  part.share = std::move(share);
  accumulate_pair_forces(law, c.sys.contact, c.sys.particles, c.sys.neighbors, c.sys.walls, c.st,
                         part, threads);
  return c;
}

/// Walls, test contact parameters (e = 0.8, mu = 0.4), dt = t_c / 50, then 20 steps without
/// gravity.
void start_without_gravity(System& s, std::vector<Wall> walls) {
  s.walls = std::move(walls);
  s.contact = contact_params(0.8, 0.4);
  s.dt = s.contact.collision_time(0.5 * 0.729) / 50.0;
  const Vec3 g{0.0, 0.0, 0.0};
  s.initialize(g);
  for (int k = 0; k < 20; ++k) s.step(g);
}

/// Forces, torques, springs, flags (pairs and walls) and contact counts of a and b are the same,
/// byte for byte.
void expect_same(const Evaluated& a, const Evaluated& b, int round) {
  for (const auto member : {&Particles::fx, &Particles::fy, &Particles::fz, &Particles::tx,
                            &Particles::ty, &Particles::tz})
    EXPECT_TRUE(same_bytes(a.sys.particles.*member, b.sys.particles.*member)) << round;
  EXPECT_TRUE(same_bytes(a.sys.neighbors.xi, b.sys.neighbors.xi)) << round;
  EXPECT_TRUE(same_bytes(a.sys.neighbors.flags, b.sys.neighbors.flags)) << round;
  EXPECT_TRUE(same_bytes(a.sys.neighbors.wall_xi, b.sys.neighbors.wall_xi)) << round;
  EXPECT_TRUE(same_bytes(a.sys.neighbors.wall_flags, b.sys.neighbors.wall_flags)) << round;
  EXPECT_EQ(a.st.touching, b.st.touching) << round;
  EXPECT_EQ(a.st.sliding, b.st.sliding) << round;
  EXPECT_EQ(a.st.bridges, b.st.bridges) << round;
  EXPECT_EQ(a.st.active, b.st.active) << round;
  EXPECT_EQ(a.st.wall_touching, b.st.wall_touching) << round;
  EXPECT_EQ(a.st.max_overlap, b.st.max_overlap) << round;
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
          expect_same(a, b, round);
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

namespace {

/// The dry law without its batch form: the scalar loop, entry by entry.
struct ScalarOnly : NoCohesion {};

}  // namespace

// The batched loop (rows cut into batches, the range test 8 entries at a time where the CPU has
// AVX-512, engine/batch_fill.hpp, and without it) against the scalar loop, byte for byte, for 1
// and 2 threads: on
// grains around a big sphere, whose row is longer than a batch, shaken (contacts open, close and
// end between evaluations).
TEST(ForceLoop, batched_loop_is_bitwise_the_scalar_loop) {
  System s;
  Rng rng(11);
  // A big sphere in the middle, a middle-sized one on it, grains placed at random around them,
  // most touching the big one (overlaps up to 0.05 D), no gravity. The big sphere's row is longer
  // than a batch, the middle one's longer than the 16 places a row fills without a loop.
  // (Radius 8: a shell of ~340 grains, more than a batch's 256 entries.)
  const Vec3 centre{12.0, 12.0, 12.0};
  s.particles.add(centre, 8.0, unit_density, 0);
  s.particles.add(centre + Vec3{0.0, 0.0, 9.95}, 2.0, unit_density, 1);  // a row of 17..256
  const auto place = [&](const Vec3& at, double radius, std::size_t upto) {
    for (int tries = 0; tries < 20000 && s.particles.size() < upto; ++tries) {
      const double r = 0.5 * (1.0 + 0.1 * rng.uniform(-1.0, 1.0));
      const Vec3 u{rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)};
      if (norm(u) < 1e-3 || norm(u) > 1.0) continue;
      const Vec3 c = at + (radius + r - 0.05 + rng.uniform(0.0, 0.3)) / norm(u) * u;
      bool ok = true;
      for (std::size_t j = 0; j < s.particles.size() && ok; ++j)
        ok = norm(c - s.particles.pos(j)) > s.particles.radius[j] + r - 0.05;
      if (ok) s.particles.add(c, r, unit_density, static_cast<std::int64_t>(s.particles.size()));
    }
  };
  place(s.particles.pos(1), 2.0, 60);  // around the middle sphere first: its row holds them all
  place(centre, 8.0, 700);
  start_without_gravity(s, closed_box(24.0, 24.0, 22.0));  // the top wall cuts the middle one
  const Vec3 g{0.0, 0.0, 0.0};

  std::size_t checked = 0, longest_row = 0, ended = 0, middle_row = 0, wall_touching = 0;
  for (int round = 0; round < 4; ++round) {
    const NeighborList& nl = s.neighbors;
    for (std::size_t i = 0; i + 1 < nl.offset.size(); ++i) {
      const std::size_t len = nl.offset[i + 1] - nl.offset[i];
      longest_row = std::max(longest_row, len);
      if (len < batch::PairBatch::capacity) middle_row = std::max(middle_row, len);
    }
    dispatch_dry_law(s.contact, [&](const auto& law) {
      using Law = std::remove_cvref_t<decltype(law)>;
      if constexpr (std::is_same_v<typename Law::cohesion_type, NoCohesion>) {
        static_assert(batch::BatchOf<Law>::supported);
        const PairLaw<typename Law::tangential_type, ScalarOnly> reference{ScalarOnly{}};
        static_assert(!batch::BatchOf<std::remove_cvref_t<decltype(reference)>>::supported);
        // negative: without the AVX-512 test; each with and without the packed partner sums
        for (const int threads : {1, 2, -1, -2})
          for (const bool packed : {true, false}) {
            batch_fill::disable_avx512(threads < 0);
            ForcePartition::disable_packed(!packed);
            const Evaluated a = forces_with(s, law, std::abs(threads));
            batch_fill::disable_avx512(false);
            ForcePartition::disable_packed(false);
            const Evaluated b = forces_with(s, reference, std::abs(threads));
            expect_same(a, b, round);
            ++checked;
            wall_touching = std::max<std::size_t>(wall_touching, b.st.wall_touching);
            // entries whose contact ended since the last step (state reset by the range test)
            for (std::size_t e = 0; e < nl.flags.size(); ++e)
              ended += nl.flags[e] != 0 && b.sys.neighbors.flags[e] == 0;
          }
      }
    });
    // Shake, then move the grains without evaluating forces: the next evaluation finds contacts
    // that have ended (their state is reset by the range test) and new ones.
    for (int k = 0; k < 2; ++k) s.step(g);
    for (std::size_t i = 0; i < s.particles.size(); ++i) {
      const Vec3 v = s.particles.vel(i) +
                     Vec3{rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1)};
      s.particles.set_vel(i, v);
      s.particles.set_pos(i, s.particles.pos(i) + 3.0 * s.dt * v);
    }
  }
  std::printf(
      "[measured] longest rows %zu and %zu entries, %zu contacts ended, up to %zu wall contacts, "
      "%zu evaluations compared\n",
      longest_row, middle_row, ended, wall_touching, checked);
  EXPECT_EQ(checked, 32u);
  EXPECT_GT(longest_row, batch::PairBatch::capacity);  // a row cut into batches
  EXPECT_GT(middle_row, 16u);                          // and one longer than 16 entries
  EXPECT_GT(ended, 0u);                                // the reset path ran
  EXPECT_GT(wall_touching, 0u);                        // and the wall loop
}

// The load balance (ForcePartition::adapt) moves the chunk boundaries; every split must give the
// same bits as one thread, and the adaptation must move work away from the slower chunk.
namespace {
/// 1200 spheres on a cubic lattice of spacing 0.98 with radii 0.5 (1 +- 0.02) and positions
/// jittered by up to 0.01 (most neighbours touch), random velocities, in a closed box, after 20
/// steps without gravity.
void make_dense_pile(System& s) {
  Rng rng(21);
  for (int z = 0; z < 12; ++z)
    for (int y = 0; y < 10; ++y)
      for (int x = 0; x < 10; ++x) {
        const Vec3 c{0.6 + 0.98 * x + rng.uniform(-0.01, 0.01),
                     0.6 + 0.98 * y + rng.uniform(-0.01, 0.01),
                     0.6 + 0.98 * z + rng.uniform(-0.01, 0.01)};
        const std::size_t i = s.particles.size();
        s.particles.add(c, 0.5 * (1.0 + rng.uniform(-0.02, 0.02)), unit_density,
                        static_cast<std::int64_t>(i));
        s.particles.set_vel(
            i, {rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01)});
      }
  start_without_gravity(s, closed_box(11.0, 11.0, 13.0));
}
}  // namespace

TEST(ForceLoop, every_split_of_the_rows_gives_the_same_bits) {
  System s;
  make_dense_pile(s);
  dispatch_dry_law(s.contact, [&](const auto& law) {
    const Evaluated one = forces_with(s, law, 1);
    std::printf("[measured] %zu spheres, %llu touching pairs\n", s.particles.size(),
                static_cast<unsigned long long>(one.st.touching));
    EXPECT_GT(one.st.touching, 1000u);
    for (const auto& share : std::vector<std::vector<double>>{
             {0.5, 0.5}, {0.25, 0.75}, {0.75, 0.25}, {0.2, 0.3, 0.5}, {0.5, 0.4, 0.1}}) {
      const Evaluated split = forces_split(s, law, static_cast<int>(share.size()), share);
      expect_same(one, split, static_cast<int>(share.size() * 100 + share[0] * 100));
    }
  });
}

TEST(ForceLoop, the_load_balance_moves_rows_to_the_faster_chunk) {
  System s;
  make_dense_pile(s);
  ForcePartition part;
  part.update(s.neighbors, s.particles.size(), 2);
  ASSERT_EQ(part.chunks, 2);
  const std::uint32_t boundary = part.row_begin[1];
  // Chunk 0 takes twice as long per unit of cost: its share goes towards 1/3, halfway per
  // adaptation, and the layout follows at the next update.
  const auto run = [&](double t0, double t1) {
    for (std::uint32_t k = 0; k < ForcePartition::adapt_steps; ++k) {
      part.busy[0].seconds += t0 * part.work[0];
      part.busy[1].seconds += t1 * part.work[1];
      part.adapt();
    }
  };
  run(2.0, 1.0);
  EXPECT_TRUE(part.rebalance);
  EXPECT_NEAR(part.share[0], 0.5 * 0.5 + 0.5 / 3.0, 1e-12);
  part.update(s.neighbors, s.particles.size(), 2);
  EXPECT_FALSE(part.rebalance);
  EXPECT_LT(part.row_begin[1], boundary);
  for (int k = 0; k < 10; ++k) {
    run(2.0, 1.0);
    part.update(s.neighbors, s.particles.size(), 2);
  }
  EXPECT_NEAR(part.share[0], 1.0 / 3.0, 0.005);  // (it stops once a step would be < 0.002)
  // Equal speeds: no change, no new layout.
  for (int k = 0; k < 10; ++k) run(1.0, 1.0);
  part.update(s.neighbors, s.particles.size(), 2);
  const double settled = part.share[0];
  run(1.0, 1.0);
  EXPECT_FALSE(part.rebalance);
  EXPECT_DOUBLE_EQ(part.share[0], settled);
  // A chunk 100 times slower: the share stops at half the equal one.
  for (int k = 0; k < 20; ++k) run(100.0, 1.0);
  EXPECT_NEAR(part.share[0], 0.25, 1e-12);
}

/// The phase-B pieces of `part` cover the band and the particles in order: piece g's band
/// particles lie in its particle range, and its wall cursor starts there.
void expect_pieces_in_order(const ForcePartition& part, const System& s) {
  const auto C = static_cast<std::size_t>(part.chunks);
  const std::size_t B = part.band_list.size();
  ASSERT_EQ(part.gather_begin.size(), C + 1);
  ASSERT_EQ(part.kick_end.size(), C);
  EXPECT_EQ(part.gather_begin[0], 0u);
  EXPECT_EQ(part.gather_begin[C], B);
  EXPECT_EQ(part.gather_row[0], 0u);
  EXPECT_EQ(part.gather_row[C], s.particles.size());
  const auto& wp = s.neighbors.wall_particle;
  for (std::size_t g = 0; g < C; ++g) {
    ASSERT_LE(part.gather_begin[g], part.gather_begin[g + 1]);
    for (std::uint32_t b = part.gather_begin[g]; b < part.gather_begin[g + 1]; ++b) {
      EXPECT_GE(part.band_list[b], part.gather_row[g]);
      EXPECT_LT(part.band_list[b], part.gather_row[g + 1]);
    }
    const std::uint32_t w = part.gather_wall[g];
    EXPECT_TRUE(w == wp.size() || wp[w] >= part.gather_row[g]);
    EXPECT_TRUE(w == 0 || wp[w - 1] < part.gather_row[g]);
  }
}

// Phase B: each chunk gathers its own band and prefix (what its rows wrote stays on its core),
// and chunk 0, which has none, kicks its last rows there instead (at most 7/8 of them).
TEST(ForceLoop, each_chunk_gathers_its_own_band_and_chunk_0_kicks_in_phase_b) {
  System s;
  make_dense_pile(s);
  for (const int threads : {2, 3}) {
    ForcePartition part;
    part.update(s.neighbors, s.particles.size(), threads);
    ASSERT_EQ(part.chunks, threads);
    EXPECT_TRUE(part.by_owner);
    const std::size_t C = static_cast<std::size_t>(threads);
    ASSERT_GE(part.band_list.size(), 50u);  // (one lattice layer per boundary: 100)
    EXPECT_EQ(part.band_begin[1], 0u);      // chunk 0 holds no band particle
    expect_pieces_in_order(part, s);
    for (std::size_t g = 0; g < C; ++g) {
      EXPECT_EQ(part.gather_begin[g], part.band_begin[g]);
      EXPECT_EQ(part.gather_row[g], part.row_begin[g]);
      EXPECT_EQ(part.kick_end[g], part.row_begin[g + 1]);  // nothing deferred yet
    }
    // Chunk 0's phase B shorter than the others' gathers: it defers rows, in proportion.
    const auto run = [&](double b0, double b1) {
      for (std::uint32_t k = 0; k < ForcePartition::adapt_steps; ++k) {
        for (std::size_t c = 0; c < C; ++c) part.busy[c].seconds += 1.0;
        part.busy[0].gather += b0;
        for (std::size_t c = 1; c < C; ++c) part.busy[c].gather += b1;
        part.adapt();
      }
    };
    const std::uint32_t rows0 = part.row_begin[1];
    run(0.0, 0.08);  // (a deferred row: a tenth of a phase-A row, 1 / rows0 of it)
    const std::uint32_t k1 = part.row_begin[1] - part.kick_end[0];
    EXPECT_NEAR(k1, 0.5 * 0.08 / (0.1 / rows0), 1.0) << threads;
    ASSERT_GE(k1, 64u);            // (from here on the deferred rows' own time per row is used)
    run(0.03 * k1 / 200.0, 0.03);  // now 200 deferred rows' worth would take 0.03
    const std::uint32_t k2 = part.row_begin[1] - part.kick_end[0];
    EXPECT_NEAR(k2, k1 + 0.5 * (200.0 - k1), 1.0) << threads;
    for (int k = 0; k < 10; ++k) run(1.0, 0.0);  // far too long: back to none, never below
    EXPECT_EQ(part.kick_end[0], part.row_begin[1]);
    run(0.0, 1e3);  // at most 7/8 of the chunk
    EXPECT_EQ(part.row_begin[1] - part.kick_end[0], rows0 - rows0 / 8);
  }
}

// Without the packed sums (the path of large N, whose arrays stream from memory) phase B is
// split over the threads in pieces of equal work, not by chunk: with two chunks every band
// particle lies in the second, which would gather alone.
TEST(ForceLoop, without_the_packed_sums_the_band_gather_is_split_in_pieces_of_equal_work) {
  System s;
  make_dense_pile(s);
  ForcePartition::disable_packed(true);
  for (const int threads : {2, 3}) {
    ForcePartition part;
    part.update(s.neighbors, s.particles.size(), threads);
    ASSERT_EQ(part.chunks, threads);
    EXPECT_FALSE(part.by_owner);
    const std::size_t C = static_cast<std::size_t>(threads), B = part.band_list.size();
    ASSERT_GE(B, 50u);
    expect_pieces_in_order(part, s);
    const double total = static_cast<double>(part.slot_begin[B]) + 2.0 * static_cast<double>(B);
    for (std::size_t g = 0; g < C; ++g) {
      const std::uint32_t b0 = part.gather_begin[g], b1 = part.gather_begin[g + 1];
      const double work = static_cast<double>(part.slot_begin[b1] - part.slot_begin[b0]) +
                          2.0 * static_cast<double>(b1 - b0);
      EXPECT_NEAR(work / total, 1.0 / static_cast<double>(C), 0.05) << threads << " " << g;
      EXPECT_EQ(part.kick_end[g], part.row_begin[g + 1]);  // no deferred kicks on this path
    }
  }
  ForcePartition::disable_packed(false);
}

// The deferred entries of a band particle: those of the first chunk with a row that has it as a
// partner are summed in place (first_bit | its band index), every later chunk's get slots, in row
// order within the particle's slot range; each slot is used once. (The bitwise tests cannot see a
// layout that happens to give the same sums; this one fails for one that puts the last
// contributing chunk in place, or any chunk but the first.)
TEST(ForceLoop, the_first_contributing_chunk_sums_its_band_shares_in_place) {
  System s;
  make_dense_pile(s);
  const auto n = static_cast<std::uint32_t>(s.particles.size());
  for (const auto& share : std::vector<std::vector<double>>{{0.5, 0.5}, {0.2, 0.3, 0.5}}) {
    ForcePartition part;
    part.share = share;
    const auto C = static_cast<std::uint32_t>(share.size());
    part.update(s.neighbors, n, static_cast<int>(C));
    ASSERT_EQ(part.chunks, static_cast<int>(C));
    const std::size_t B = part.band_list.size();
    ASSERT_GE(B, 50u);
    const auto band_index = [&](std::uint32_t k) {
      return static_cast<std::uint32_t>(
          std::lower_bound(part.band_list.begin(), part.band_list.end(), k) -
          part.band_list.begin());
    };
    // The first contributing chunk of every band particle, from the list itself.
    std::vector<std::uint32_t> first_chunk(B, C);
    for (std::uint32_t c = 0; c < C; ++c)
      for (std::uint32_t r = part.row_begin[c]; r < part.row_begin[c + 1]; ++r)
        for (std::uint32_t e = s.neighbors.offset[r]; e < s.neighbors.offset[r + 1]; ++e) {
          const std::uint32_t j = s.neighbors.partner[e];
          if (part.band[j]) first_chunk[band_index(j)] = std::min(first_chunk[band_index(j)], c);
        }
    std::vector<std::uint32_t> next_slot(part.slot_begin.begin(), part.slot_begin.end() - 1);
    std::size_t in_place = 0, later_first = 0;
    for (std::uint32_t c = 0; c < C; ++c)
      for (std::uint32_t dc = part.defer_begin[c]; dc < part.defer_begin[c + 1]; ++dc) {
        const std::uint32_t e = part.defer_entry[dc], v = part.defer_slot[dc];
        const std::uint32_t b = band_index(s.neighbors.partner[e]);
        ASSERT_GE(e, s.neighbors.offset[part.row_begin[c]]);
        ASSERT_LT(e, s.neighbors.offset[part.row_begin[c + 1]]);
        if (c == first_chunk[b]) {
          ASSERT_EQ(v, ForcePartition::first_bit | b) << C << " chunk " << c;
          ++in_place;
          later_first += c > 0;
        } else {
          ASSERT_EQ(v & ForcePartition::first_bit, 0u) << C << " chunk " << c;
          ASSERT_EQ(v, next_slot[b]++) << C << " chunk " << c;  // in row order, each once
        }
      }
    for (std::size_t b = 0; b < B; ++b) EXPECT_EQ(next_slot[b], part.slot_begin[b + 1]);
    EXPECT_EQ(part.slots.size(), part.slot_begin[B]);
    EXPECT_EQ(part.first.size(), B);
    std::printf(
        "[measured] %u chunks: %zu band particles, %zu entries summed in place, %zu slots\n", C, B,
        in_place, part.slots.size());
    EXPECT_GT(in_place, 0u);
    EXPECT_GT(part.slots.size(), 0u);
    if (C == 3) {
      EXPECT_GT(later_first, 0u);  // a band particle whose first chunk is not chunk 0
    }
  }
}

// System::step(g, next_is_step): the next step's first kick and drift done inside the force loop
// give the same bits as the drift pass of the next step; in between, the state is half a step
// ahead and the calls that read it refuse.
TEST(StepAhead, the_next_drift_inside_the_force_loop_gives_the_same_bits) {
  // b fuses with 1, 2 and 3 threads (chunks: phase A drifts the rows it kicks, phase B the band
  // and the rows it kicks), a steps whole on one thread.
  // (defer: chunk 0 kicks its last rows in phase B, ForcePartition::kick_end; !packed: the path
  // of large N, whose phase B is split in pieces of equal work)
  struct Case {
    bool wet;
    int threads;
    std::uint32_t defer;
    bool packed;
  };
  for (const auto& [wet, threads, defer, packed] : std::vector<Case>{{false, 1, 0, true},
                                                                     {true, 1, 0, true},
                                                                     {false, 2, 0, true},
                                                                     {true, 2, 0, true},
                                                                     {false, 3, 0, true},
                                                                     {false, 2, 300, true},
                                                                     {true, 2, 300, true},
                                                                     {false, 3, 1000, true},
                                                                     {false, 2, 0, false},
                                                                     {true, 3, 0, false}}) {
    ForcePartition::defer_rows_for_tests(defer);
    ForcePartition::disable_packed(!packed);
    System a, b;
    make_dense_pile(a);
    make_dense_pile(b);
    b.threads = threads;
    if (wet) {
      CapillaryInputs in;
      in.range_ref_fraction = 0.1;
      for (System* s : {&a, &b}) {
        s->cohesion.capillary = make_capillary_params(in, glass_units());
        humidify(*s);
        s->recompute_forces();
      }
    }
    std::size_t fused = 0, compared = 0;
    for (int k = 0; k < 400; ++k) {
      // Tilted and turning, as in a tilt: every kick component matters, and each step's gravity
      // is the one after it.
      const Vec3 g{0.05 + 1e-4 * k, -0.02, -1.0};
      const bool next_is_step = k % 9 != 8;  // runs of fused steps, then one whole
      a.step(g);
      b.step(g, next_is_step);
      if (b.mid_step()) {
        ++fused;
        EXPECT_THROW((void)b.kinetic_energy(), std::logic_error);
        continue;
      }
      ++compared;
      for (auto member :
           {&Particles::x, &Particles::y, &Particles::z, &Particles::vx, &Particles::vy,
            &Particles::vz, &Particles::wx, &Particles::wy, &Particles::wz, &Particles::fx,
            &Particles::fy, &Particles::fz, &Particles::tx, &Particles::ty, &Particles::tz})
        ASSERT_TRUE(same_bytes(a.particles.*member, b.particles.*member))
            << wet << " " << threads << " " << k;
      ASSERT_TRUE(same_bytes(a.neighbors.xi, b.neighbors.xi)) << wet << " " << threads << " " << k;
      ASSERT_TRUE(same_bytes(a.neighbors.flags, b.neighbors.flags))
          << wet << " " << threads << " " << k;
      EXPECT_EQ(a.kinetic_energy(), b.kinetic_energy());
    }
    EXPECT_GT(fused, 300u) << threads;  // the batched loop fused them
    EXPECT_GT(compared, 40u);
    EXPECT_EQ(a.step_count, b.step_count);
  }
  ForcePartition::defer_rows_for_tests(0);
  ForcePartition::disable_packed(false);
}
