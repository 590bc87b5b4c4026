// Verlet list: the pairs it holds are exactly those of a brute-force O(N^2) search, also after
// renumbering; the contact history follows each pair across rebuilds, permutations (sign flip
// when the pair is seen from the other side) and particle removal.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <map>
#include <numeric>
#include <set>
#include <utility>
#include <vector>

#include "contact/capillary.hpp"
#include "core/rng.hpp"
#include "core/units.hpp"
#include "engine/system.hpp"
#include "neighbor/neighbor_list.hpp"
#include "prepare/humidify.hpp"
#include "support/dem_scenes.hpp"

using namespace tiltdem;
using namespace tiltdem::test;

namespace {

using PairSet = std::set<std::pair<std::uint32_t, std::uint32_t>>;

/// Pairs (i < j) within R_i + R_j + range + skin, same arithmetic as the list's test.
PairSet brute_force_pairs(const Particles& p, double extra) {
  PairSet out;
  for (std::uint32_t i = 0; i < p.size(); ++i)
    for (std::uint32_t j = i + 1; j < p.size(); ++j) {
      const double dx = p.x[j] - p.x[i], dy = p.y[j] - p.y[i], dz = p.z[j] - p.z[i];
      const double rc = p.radius[i] + p.radius[j] + extra;
      if (dx * dx + dy * dy + dz * dz < rc * rc) out.insert({i, j});
    }
  return out;
}

PairSet brute_force_wall_pairs(const Particles& p, const std::vector<Wall>& walls, double extra) {
  PairSet out;
  for (std::uint32_t i = 0; i < p.size(); ++i)
    for (std::uint32_t w = 0; w < walls.size(); ++w)
      if (walls[w].distance(p.pos(i)) < p.radius[i] + extra) out.insert({i, w});
  return out;
}

PairSet list_pairs(const NeighborList& nl) {
  PairSet out;
  for (std::uint32_t i = 0; i + 1 < nl.offset.size(); ++i) {
    for (std::uint32_t e = nl.offset[i]; e < nl.offset[i + 1]; ++e) {
      EXPECT_GT(nl.partner[e], i);
      if (e > nl.offset[i]) {
        EXPECT_LT(nl.partner[e - 1], nl.partner[e]);  // sorted, unique
      }
      out.insert({i, nl.partner[e]});
    }
  }
  return out;
}

PairSet list_wall_pairs(const NeighborList& nl) {
  PairSet out;
  for (std::size_t e = 0; e < nl.wall_particle.size(); ++e)
    out.insert({nl.wall_particle[e], nl.wall_index[e]});
  return out;
}

/// Polydisperse random packing (radii 0.5 +- 15 %) with overlaps up to 0.1 in an 8^3 box.
void packing(Particles& p, std::uint64_t seed, std::size_t n = 400) {
  Rng rng(seed);
  random_packing(p, n, 0.5, 0.15, {0.0, 0.0, 0.0}, {8.0, 8.0, 8.0}, 0.1, rng);
}

std::vector<std::uint32_t> random_permutation(std::size_t n, Rng& rng) {
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  for (std::size_t k = n; k > 1; --k) std::swap(order[k - 1], order[rng.below(k)]);
  return order;
}

/// Applies `order` (new slot k <- old slot order[k]) and returns the old-to-new map.
std::vector<std::uint32_t> permute(Particles& p, const std::vector<std::uint32_t>& order) {
  std::vector<std::uint32_t> old_to_new(order.size());
  for (std::uint32_t k = 0; k < order.size(); ++k) old_to_new[order[k]] = k;
  p.permute(order);
  return old_to_new;
}

/// A distinct tangential displacement for each pair of ids (a < b), "as seen from a".
Vec3 canonical_xi(std::int64_t a, std::int64_t b) {
  return {1e-3 * static_cast<double>(a), 1e-6 * static_cast<double>(b), 1.0};
}
/// What the list must store for the entry (i, j), i < j in slots: the value seen from i.
Vec3 expected_xi(const Particles& p, std::uint32_t i, std::uint32_t j) {
  const std::int64_t a = p.id[i], b = p.id[j];
  return a < b ? canonical_xi(a, b) : -canonical_xi(b, a);
}
std::uint8_t canonical_flags(std::int64_t a, std::int64_t b) {
  return static_cast<std::uint8_t>((a * 31 + b) % 15 + 1);
}

void stamp_history(NeighborList& nl, const Particles& p) {
  for (std::uint32_t i = 0; i + 1 < nl.offset.size(); ++i)
    for (std::uint32_t e = nl.offset[i]; e < nl.offset[i + 1]; ++e) {
      const std::uint32_t j = nl.partner[e];
      nl.xi[e] = expected_xi(p, i, j);
      nl.flags[e] = canonical_flags(std::min(p.id[i], p.id[j]), std::max(p.id[i], p.id[j]));
    }
  for (std::size_t e = 0; e < nl.wall_particle.size(); ++e) {
    const std::int64_t a = p.id[nl.wall_particle[e]];
    nl.wall_xi[e] = canonical_xi(a, 1000 + nl.wall_index[e]);
    nl.wall_flags[e] = canonical_flags(a, nl.wall_index[e]);
  }
}

/// Checks that every entry holds the stamped state if its pair (by ids) was in `had`, else 0.
void check_history(const NeighborList& nl, const Particles& p,
                   const std::set<std::pair<std::int64_t, std::int64_t>>& had,
                   std::size_t& carried) {
  carried = 0;
  for (std::uint32_t i = 0; i + 1 < nl.offset.size(); ++i)
    for (std::uint32_t e = nl.offset[i]; e < nl.offset[i + 1]; ++e) {
      const std::uint32_t j = nl.partner[e];
      const std::int64_t a = std::min(p.id[i], p.id[j]), b = std::max(p.id[i], p.id[j]);
      if (had.count({a, b})) {
        ++carried;
        EXPECT_EQ(nl.xi[e], expected_xi(p, i, j)) << "ids " << a << ", " << b;
        EXPECT_EQ(nl.flags[e], canonical_flags(a, b));
      } else {
        EXPECT_EQ(nl.xi[e], Vec3{});
        EXPECT_EQ(nl.flags[e], 0);
      }
    }
}

std::set<std::pair<std::int64_t, std::int64_t>> id_pairs(const NeighborList& nl,
                                                         const Particles& p) {
  std::set<std::pair<std::int64_t, std::int64_t>> out;
  for (std::uint32_t i = 0; i + 1 < nl.offset.size(); ++i)
    for (std::uint32_t e = nl.offset[i]; e < nl.offset[i + 1]; ++e) {
      const std::uint32_t j = nl.partner[e];
      out.insert({std::min(p.id[i], p.id[j]), std::max(p.id[i], p.id[j])});
    }
  return out;
}

}  // namespace

TEST(NeighborList, finds_exactly_the_brute_force_pairs_on_random_packings) {
  const std::vector<Wall> walls = closed_box(8.0, 8.0, 8.0);
  for (const std::uint64_t seed : {1u, 2u, 3u, 4u, 5u}) {
    Particles p;
    packing(p, seed);
    ASSERT_GT(p.size(), 300u);
    if (seed == 5) p.add({1e4, -3e3, 50.0}, 0.5, unit_density);  // runaway: coarse grid branch
    NeighborList nl;
    nl.skin = 0.1;
    nl.range = seed % 2 == 0 ? 0.05 : 0.0;
    nl.build(p, walls);
    const PairSet expected = brute_force_pairs(p, nl.range + nl.skin);
    EXPECT_GT(expected.size(), p.size());
    EXPECT_EQ(list_pairs(nl), expected) << "seed " << seed;
    EXPECT_EQ(list_wall_pairs(nl), brute_force_wall_pairs(p, walls, nl.range + nl.skin));
    EXPECT_EQ(nl.xi.size(), nl.partner.size());
    EXPECT_EQ(nl.flags.size(), nl.partner.size());
  }
}

TEST(NeighborList, finds_exactly_the_brute_force_pairs_after_renumbering) {
  const std::vector<Wall> walls = closed_box(8.0, 8.0, 8.0);
  for (const std::uint64_t seed : {11u, 12u, 13u}) {
    Particles p;
    packing(p, seed);
    NeighborList nl;
    nl.build(p, walls);
    Rng rng(seed);
    for (int round = 0; round < 3; ++round) {
      const auto old_to_new = permute(p, random_permutation(p.size(), rng));
      nl.build(p, walls, old_to_new);
      EXPECT_EQ(list_pairs(nl), brute_force_pairs(p, nl.range + nl.skin)) << "seed " << seed;
      EXPECT_EQ(list_wall_pairs(nl), brute_force_wall_pairs(p, walls, nl.range + nl.skin));
    }
  }
}

TEST(NeighborList, history_is_carried_across_a_rebuild) {
  const std::vector<Wall> walls = closed_box(8.0, 8.0, 8.0);
  Particles p;
  packing(p, 21);
  NeighborList nl;
  nl.build(p, walls);
  stamp_history(nl, p);
  const auto before = id_pairs(nl, p);
  // Move everything a little so that some pairs leave and others enter the list.
  Rng rng(21);
  for (std::size_t i = 0; i < p.size(); ++i) {
    p.x[i] += rng.uniform(-0.08, 0.08);
    p.y[i] += rng.uniform(-0.08, 0.08);
    p.z[i] += rng.uniform(-0.08, 0.08);
  }
  nl.build(p, walls);
  EXPECT_EQ(list_pairs(nl), brute_force_pairs(p, nl.range + nl.skin));
  std::size_t carried = 0;
  check_history(nl, p, before, carried);
  EXPECT_GT(carried, 0u);
  EXPECT_LT(carried, nl.size());      // some pairs are new
  EXPECT_LT(carried, before.size());  // some pairs were dropped
}

TEST(NeighborList, history_follows_pair_across_permutation_with_sign_flip) {
  const std::vector<Wall> walls = closed_box(8.0, 8.0, 8.0);
  Particles p;
  packing(p, 31);
  NeighborList nl;
  nl.build(p, walls);
  stamp_history(nl, p);
  const auto before = id_pairs(nl, p);
  std::map<std::pair<std::int64_t, std::uint8_t>, Vec3> wall_before;
  for (std::size_t e = 0; e < nl.wall_particle.size(); ++e)
    wall_before[{p.id[nl.wall_particle[e]], nl.wall_index[e]}] = nl.wall_xi[e];
  Rng rng(31);
  std::size_t flipped = 0;
  for (int round = 0; round < 3; ++round) {
    const auto old_to_new = permute(p, random_permutation(p.size(), rng));
    nl.build(p, walls, old_to_new);
    std::size_t carried = 0;
    check_history(nl, p, before, carried);
    EXPECT_EQ(carried, before.size());  // nothing moved: every pair survives
    for (std::uint32_t i = 0; i + 1 < nl.offset.size(); ++i)
      for (std::uint32_t e = nl.offset[i]; e < nl.offset[i + 1]; ++e)
        flipped += p.id[i] > p.id[nl.partner[e]];
    for (std::size_t e = 0; e < nl.wall_particle.size(); ++e) {
      EXPECT_EQ(nl.wall_xi[e], (wall_before[{p.id[nl.wall_particle[e]], nl.wall_index[e]}]));
    }
    EXPECT_EQ(nl.wall_particle.size(), wall_before.size());
  }
  EXPECT_GT(flipped, 0u);  // the sign flip was exercised
}

TEST(NeighborList, removal_keeps_history_of_surviving_pairs) {
  const std::vector<Wall> walls = closed_box(8.0, 8.0, 8.0);
  Particles p;
  packing(p, 41);
  NeighborList nl;
  nl.build(p, walls);
  stamp_history(nl, p);
  const auto before = id_pairs(nl, p);
  std::vector<std::uint8_t> flags(p.size(), 0);
  std::vector<std::uint32_t> old_to_new(p.size(), removed_slot);
  std::uint32_t w = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    flags[i] = i % 5 == 2;
    if (!flags[i]) old_to_new[i] = w++;
  }
  p.remove_if(flags);
  nl.build(p, walls, old_to_new);
  EXPECT_EQ(list_pairs(nl), brute_force_pairs(p, nl.range + nl.skin));
  std::size_t carried = 0;
  check_history(nl, p, before, carried);
  EXPECT_EQ(carried, nl.size());  // every surviving pair was there before
  for (std::size_t e = 0; e < nl.wall_particle.size(); ++e) {
    EXPECT_EQ(nl.wall_xi[e], canonical_xi(p.id[nl.wall_particle[e]], 1000 + nl.wall_index[e]));
  }
}

// The missed-contact counter is not trivially zero: a pair that comes into contact without
// having been in the list is counted at the next build.
TEST(NeighborList, missed_contact_counter_detects_a_contact_outside_the_list) {
  Particles p;
  p.add({0.0, 0.0, 0.0}, 0.5, unit_density);
  p.add({3.0, 0.0, 0.0}, 0.5, unit_density);
  NeighborList nl;
  nl.build(p, {});
  EXPECT_EQ(nl.size(), 0u);
  p.x[1] = 0.99;  // a jump of 2 D: overlapping, never listed
  nl.build(p, {});
  EXPECT_EQ(nl.size(), 1u);
  EXPECT_EQ(nl.stats.missed_contacts, 1u);
}

// Renumbering a list that was never built carries nothing, and the build after it is a first
// build: touching pairs are not counted as missed.
TEST(NeighborList, renumbering_an_unbuilt_list_leaves_a_first_build) {
  Particles p;
  p.add({0.0, 0.0, 0.0}, 0.5, unit_density);
  p.add({0.99, 0.0, 0.0}, 0.5, unit_density);  // touching
  NeighborList nl;
  const std::vector<std::uint32_t> swap_slots{1, 0};
  nl.renumber(swap_slots, 2);
  nl.build(p, {});
  EXPECT_EQ(nl.size(), 1u);
  EXPECT_EQ(nl.stats.missed_contacts, 0u);
}

// ---- the same through System ---------------------------------------------------------------

namespace {

/// A pile settling under gravity (kappa = 1e3) with friction, so that contacts carry history:
/// 300 spheres placed at random in `box`, then `steps` steps.
void settling_pile(System& s, std::uint64_t seed, const Vec3& box = {6.0, 6.0, 12.0},
                   int steps = 3000) {
  Rng rng(seed);
  random_packing(s.particles, 300, 0.5, 0.1, {0.0, 0.0, 0.0}, box, 0.0, rng);
  s.walls = closed_box(box.x, box.y, box.z);
  s.contact = contact_params(0.8, 0.4);
  s.dt = s.contact.collision_time(0.5 * 0.729) / 50.0;
  s.initialize({0.0, 0.0, -1e-3});
  for (int k = 0; k < steps; ++k) s.step({0.0, 0.0, -1e-3});
}

std::map<std::pair<std::int64_t, std::int64_t>, Vec3> history_by_ids(const System& s) {
  const Particles& p = s.particles;
  const NeighborList& nl = s.neighbors;
  std::map<std::pair<std::int64_t, std::int64_t>, Vec3> out;
  for (std::uint32_t i = 0; i + 1 < nl.offset.size(); ++i)
    for (std::uint32_t e = nl.offset[i]; e < nl.offset[i + 1]; ++e) {
      const std::uint32_t j = nl.partner[e];
      if (nl.xi[e] == Vec3{}) continue;
      // Orientation: as seen from the lower id.
      if (p.id[i] < p.id[j])
        out[{p.id[i], p.id[j]}] = nl.xi[e];
      else
        out[{p.id[j], p.id[i]}] = -nl.xi[e];
    }
  return out;
}

}  // namespace

TEST(SystemHistory, remove_particles_keeps_history_of_surviving_pairs) {
  System s;
  settling_pile(s, 51);
  const auto before = history_by_ids(s);
  ASSERT_GT(before.size(), 100u);
  std::vector<std::uint8_t> flags(s.particles.size(), 0);
  std::set<std::int64_t> removed;
  for (std::size_t i = 0; i < flags.size(); ++i)
    if (s.particles.id[i] % 7 == 3) {
      flags[i] = 1;
      removed.insert(s.particles.id[i]);
    }
  s.remove_particles(flags);
  const auto after = history_by_ids(s);
  std::size_t survivors = 0;
  for (const auto& [ids, xi] : before) {
    if (removed.count(ids.first) || removed.count(ids.second)) {
      EXPECT_EQ(after.count(ids), 0u);
      continue;
    }
    ++survivors;
    ASSERT_EQ(after.count(ids), 1u);
    EXPECT_EQ(after.at(ids), xi) << "ids " << ids.first << ", " << ids.second;
  }
  EXPECT_GT(survivors, 50u);
  EXPECT_EQ(after.size(), survivors);
}

TEST(SystemHistory, sort_spatially_keeps_history_and_forces) {
  System s;
  settling_pile(s, 61);
  const auto before = history_by_ids(s);
  const auto slot0 = slots_by_id(s.particles);
  std::vector<Vec3> f0(s.particles.size());
  for (std::size_t i = 0; i < f0.size(); ++i)
    f0[i] = {s.particles.fx[slot0[i]], s.particles.fy[slot0[i]], s.particles.fz[slot0[i]]};
  s.sort_spatially();
  EXPECT_EQ(history_by_ids(s), before);
  const auto slot1 = slots_by_id(s.particles);
  for (std::size_t i = 0; i < f0.size(); ++i) {
    EXPECT_EQ((Vec3{s.particles.fx[slot1[i]], s.particles.fy[slot1[i]], s.particles.fz[slot1[i]]}),
              f0[i]);
  }
}

TEST(SystemHistory, recompute_forces_is_idempotent_and_keeps_history) {
  System s;
  settling_pile(s, 71);
  const auto before = history_by_ids(s);
  s.recompute_forces();
  const std::vector<double> fx = s.particles.fx, tz = s.particles.tz;
  s.recompute_forces();
  EXPECT_EQ(history_by_ids(s), before);
  EXPECT_EQ(s.particles.fx, fx);
  EXPECT_EQ(s.particles.tz, tz);
}

// The forces of initialize() are those of the given state: a contact that is sliding at t = 0
// still has xi = 0 afterwards (the first increment belongs to the first step).
TEST(SystemHistory, initialize_does_not_advance_history) {
  System s;
  s.particles.add({0.0, 0.0, 0.0}, 0.5, unit_density);
  s.particles.add({0.99, 0.0, 0.0}, 0.5, unit_density);
  s.particles.set_vel(0, {0.0, 1e-3, 0.0});
  s.contact = contact_params(0.8, 0.4);
  s.dt = 0.05;
  s.initialize({});
  ASSERT_EQ(s.neighbors.size(), 1u);
  EXPECT_EQ(s.neighbors.xi[0], Vec3{});
  // The damping part of the tangential force is there: F_t = -b_t v_t on sphere 0.
  const double bt = s.contact.bt_over_bn * s.contact.bn(0.5);
  EXPECT_DOUBLE_EQ(s.particles.fy[0], -bt * 1e-3);
  s.step({});
  // One increment with the half-step slip velocity (already slowed by ~1 % by the damping).
  EXPECT_NEAR(s.neighbors.xi[0].y, s.dt * 1e-3, 0.02 * s.dt * 1e-3);
}

// The re-sort's major axis: the packing's longest extent (sort_order longest_first), or z
// (zyx). Spheres at random in a 24 x 6 x 4 box: sorted longest first, the cell index along x never
// decreases from slot to slot; sorted zyx, the one along z never does (the history remap is the
// same for both: SystemHistory.sort_spatially_keeps_history_and_forces).
TEST(SystemHistory, sort_order_puts_the_longest_extent_first) {
  for (const auto order : {System::SortOrder::longest_first, System::SortOrder::zyx}) {
    System s;
    s.sort_order = order;
    settling_pile(s, 5, {24.0, 6.0, 4.0}, 0);  // (no steps: the spheres where they were placed)
    s.sort_spatially();
    const Particles& p = s.particles;
    double rmax = 0.0, lo[3] = {p.x[0], p.y[0], p.z[0]};
    for (std::size_t i = 0; i < p.size(); ++i) {
      rmax = std::max(rmax, p.radius[i]);
      lo[0] = std::min(lo[0], p.x[i]), lo[2] = std::min(lo[2], p.z[i]);
    }
    const bool x_major = order == System::SortOrder::longest_first;
    const std::vector<double>& c = x_major ? p.x : p.z;
    const double c0 = x_major ? lo[0] : lo[2];
    std::size_t steps_down = 0;
    const double inv = 1.0 / (2.0 * rmax);  // the sort's cell index
    for (std::size_t i = 1; i < p.size(); ++i)
      steps_down += std::floor((c[i] - c0) * inv) < std::floor((c[i - 1] - c0) * inv);
    EXPECT_EQ(steps_down, 0u) << (x_major ? "longest first" : "zyx");
    // and the other axis does go back and forth
    const std::vector<double>& o = x_major ? p.z : p.x;
    std::size_t back = 0;
    for (std::size_t i = 1; i < p.size(); ++i) back += o[i] < o[i - 1] - 1.0;
    EXPECT_GT(back, 10u);
  }
}

// ---- the lean rebuild (large lists, for the memory peak) ------------------------------------

// A lean rebuild drops the old entries without state before it merges, and renumbers in place:
// the list it ends with, state and counters included, must be bitwise that of the plain rebuild.
// A humid shaken pile (bridges: persistent state on pairs apart), re-sorted at every rebuild and
// with grains removed twice, run both ways side by side.
TEST(NeighborListLean, lean_rebuilds_give_the_plain_lists_bitwise) {
  System lean, plain;
  for (System* s : {&lean, &plain}) {
    Rng rng(17);
    random_packing(s->particles, 300, 0.5, 0.1, {0.0, 0.0, 0.0}, {7.0, 5.0, 12.0}, 0.0, rng);
    for (std::size_t i = 0; i < s->particles.size(); ++i)
      s->particles.set_vel(
          i, {rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03)});
    s->walls = closed_box(7.0, 5.0, 12.0);
    s->contact = contact_params(0.8, 0.4);
    s->dt = s->contact.collision_time(0.5 * 0.729) / 50.0;
    CapillaryInputs in;
    in.range_ref_fraction = 0.1;
    s->cohesion.capillary = make_capillary_params(in, glass_units());
    s->sort_interval = 1;  // every rebuild re-sorts (renumbered, in place)
  }
  lean.neighbors.lean_above = 0;
  const Vec3 g{0.0, 0.0, -1e-3};
  std::size_t dropped = 0, bridged_apart = 0;
  for (System* s : {&lean, &plain}) s->initialize(g);
  for (int k = 0; k < 3000; ++k) {
    if (k == 1200 || k == 2400) {  // removal: renumbered with gaps
      if (k == 1200)
        for (System* s : {&lean, &plain}) humidify(*s);
      std::vector<std::uint8_t> out(lean.particles.size(), 0);
      for (std::size_t i = 0; i < out.size(); ++i) out[i] = lean.particles.id[i] % 11 == k % 7;
      for (System* s : {&lean, &plain}) s->remove_particles(out);
    }
    if (k % 500 == 250) {  // an explicit drop: it removes idle entries and keeps the rest
      const std::size_t before = lean.neighbors.size();
      NeighborList probe = lean.neighbors;
      probe.lean_above = 0;
      probe.before_renumbering(lean.particles);
      dropped += before - probe.size();
      for (std::size_t i = 0; i + 1 < lean.neighbors.offset.size(); ++i)
        for (std::uint32_t e = lean.neighbors.offset[i]; e < lean.neighbors.offset[i + 1]; ++e) {
          const std::uint32_t j = lean.neighbors.partner[e];
          const Particles& p = lean.particles;
          const bool apart = norm(p.pos(j) - p.pos(i)) > p.radius[i] + p.radius[j];
          bridged_apart += apart && (lean.neighbors.flags[e] & pair_flag::bridge);
        }
      EXPECT_TRUE(probe.needs_rebuild(lean.particles));
    }
    for (System* s : {&lean, &plain}) s->step(g);
    if (k % 100 == 99) {
      ASSERT_TRUE(same_bytes(lean.particles.x, plain.particles.x)) << k;
      ASSERT_TRUE(same_bytes(lean.particles.wz, plain.particles.wz)) << k;
      ASSERT_TRUE(same_bytes(lean.neighbors.offset, plain.neighbors.offset)) << k;
      ASSERT_TRUE(same_bytes(lean.neighbors.partner, plain.neighbors.partner)) << k;
      ASSERT_TRUE(same_bytes(lean.neighbors.xi, plain.neighbors.xi)) << k;
      ASSERT_TRUE(same_bytes(lean.neighbors.flags, plain.neighbors.flags)) << k;
      ASSERT_TRUE(same_bytes(lean.neighbors.wall_xi, plain.neighbors.wall_xi)) << k;
    }
  }
  const NeighborStats &a = lean.neighbors.stats, &b = plain.neighbors.stats;
  EXPECT_EQ(a.builds, b.builds);
  EXPECT_EQ(a.missed_contacts, b.missed_contacts);
  EXPECT_EQ(a.lost_states, b.lost_states);
  std::printf(
      "[measured] lean vs plain: %llu builds, %zu entries dropped at the probes, %zu bridges "
      "apart, %llu missed, %llu lost\n",
      (unsigned long long)a.builds, dropped, bridged_apart, (unsigned long long)a.missed_contacts,
      (unsigned long long)a.lost_states);
  EXPECT_GT(a.builds, 20u);
  EXPECT_GT(dropped, 100u);       // the lean path did drop entries
  EXPECT_GT(bridged_apart, 10u);  // and had persistent state apart to keep
}

// What a lean list keeps: entries with state and entries touching now, although the flags of
// the last force evaluation say apart (the missed-contact count must not see those as missed).
TEST(NeighborListLean, drop_keeps_state_and_pairs_touching_now) {
  for (const std::size_t lean_above : {std::size_t{0}, std::size_t{1000}}) {
    Particles p;
    p.add({0.0, 0.0, 0.0}, 0.5, unit_density);
    p.add({1.05, 0.0, 0.0}, 0.5, unit_density);  // within the skin, apart: idle, dropped
    p.add({0.0, 3.0, 0.0}, 0.5, unit_density);
    p.add({1.05, 3.0, 0.0}, 0.5, unit_density);  // apart, with a spring: kept
    p.add({0.0, 6.0, 0.0}, 0.5, unit_density);
    p.add({1.05, 6.0, 0.0}, 0.5, unit_density);  // apart, then moved into contact: kept
    NeighborList nl;
    nl.skin = 0.2;
    nl.lean_above = lean_above;
    nl.build(p, {});
    ASSERT_EQ(nl.size(), 3u);
    nl.xi[1] = {0.0, -0.0, 1e-3};
    p.x[5] = 0.99;
    NeighborList dropped = nl;
    dropped.lean_above = 0;
    dropped.before_renumbering(p);
    ASSERT_EQ(dropped.size(), 2u);
    EXPECT_EQ(dropped.partner[0], 3u);
    EXPECT_EQ(dropped.partner[1], 5u);
    EXPECT_EQ(dropped.offset, (std::vector<std::uint32_t>{0, 0, 0, 1, 1, 2, 2}));
    nl.build(p, {});
    EXPECT_EQ(nl.stats.missed_contacts, 0u) << "lean_above " << lean_above;
    ASSERT_EQ(nl.size(), 3u);
    EXPECT_EQ(nl.xi[1], (Vec3{0.0, 0.0, 1e-3}));
    // A zero state whose bits are not all zero is a state too (-0 survives, as a plain merge
    // carries it).
    nl.xi[0] = {-0.0, 0.0, 0.0};
    NeighborList signed_zero = nl;
    signed_zero.lean_above = 0;
    signed_zero.before_renumbering(p);
    EXPECT_EQ(signed_zero.size(), 3u);
  }
}
