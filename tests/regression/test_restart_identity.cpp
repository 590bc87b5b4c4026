// Restart identity at the library level (SPEC §6: a resumed run gives the same result as an
// uninterrupted one, bitwise). Run A steps 2k times; run B steps k times, is written with
// store_system + write_state_file, read back with read_state_file + restore_system into a fresh
// System built the same way, and steps k more times: every particle array, force, torque and
// neighbour-list array (pair and wall history, flags, build positions) is bitwise that of A.
// The scene: 300 polydisperse spheres dropped with random velocities into a closed box, friction,
// gravity turning like the tilt protocol, several neighbour rebuilds and spatial re-sorts
// (sort_interval 2) on each side of the restart; dry, and with the capillary law (bridges that
// outlive their contact are history only the state file carries).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <numbers>
#include <string>
#include <vector>

#include "contact/capillary.hpp"
#include "contact/cohesion.hpp"
#include "core/rng.hpp"
#include "engine/system.hpp"
#include "io/h5file.hpp"
#include "io/state_io.hpp"
#include "prepare/humidify.hpp"
#include "support/dem_scenes.hpp"
#include "support/subprocess.hpp"

using namespace tiltdem;
using namespace tiltdem::test;

namespace {

constexpr int pre_roll = 1500;  // steps from the drop to a pile with many contacts, still moving
constexpr int k_steps = 1000;   // steps on each side of the restart

/// Gravity of step `step`, |g| = 5e-3 (reduced), turning about y by 0.002 deg a step (20 deg at
/// the restart, like a tilt under way).
Vec3 gravity_at(std::uint64_t step) {
  const double a = (0.002 * static_cast<double>(step) + 12.0) * std::numbers::pi / 180.0;
  return {5e-3 * std::sin(a), 0.0, -5e-3 * std::cos(a)};
}

/// The linear capillary law at RH = 0.7 for 1 mm glass beads (kappa = 2e5), the bridge force
/// scaled up to matter at this scene's gravity (the pile still moves and some bridges outlive
/// their contact at the restart).
CapillaryParams capillary_params() {
  CapillaryInputs in;
  in.humidity = 0.7;
  in.strength_scale = 20.0;
  return make_capillary_params(in, glass_units());
}

/// A System with walls, contact law, dt, sorting and cohesion set and no particles ("built the
/// same way" for the run and for the restored copy). Cohesion comes first: the neighbour range
/// that restore_system rebuilds with is the law's.
System empty_system(bool capillary) {
  System s;
  s.walls = closed_box(6.0, 6.0, 14.0);
  s.contact = contact_params(0.8, 0.4);
  s.dt = s.contact.collision_time(0.5 * 0.729) / 50.0;
  s.sort_interval = 2;
  if (capillary) s.cohesion.capillary = capillary_params();
  return s;
}

System start(bool capillary) {
  System s = empty_system(capillary);
  Rng rng(21);
  Particles& p = s.particles;
  random_packing(p, 300, 0.5, 0.1, {0.0, 0.0, 0.0}, {6.0, 6.0, 14.0}, 0.0, rng);
  for (std::size_t i = 0; i < p.size(); ++i) {
    p.set_vel(i, {rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03)});
    p.set_omega(i, {rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03)});
  }
  s.initialize(gravity_at(0));
  for (int k = 0; k < pre_roll; ++k) s.step(gravity_at(s.step_count + 1));
  if (capillary) {
    humidify(s);  // bridges for the contacts of the pile that have none yet
  }
  return s;
}

void advance(System& s, int steps) {
  for (int k = 0; k < steps; ++k) s.step(gravity_at(s.step_count + 1));
}

/// Every array of the two systems, bitwise; a failure names the array.
void expect_bitwise_identical(const System& a, const System& b) {
  const Particles &p = a.particles, &q = b.particles;
  const std::pair<const char*, std::vector<double> Particles::*> reals[] = {
      {"x", &Particles::x},
      {"y", &Particles::y},
      {"z", &Particles::z},
      {"vx", &Particles::vx},
      {"vy", &Particles::vy},
      {"vz", &Particles::vz},
      {"wx", &Particles::wx},
      {"wy", &Particles::wy},
      {"wz", &Particles::wz},
      {"fx", &Particles::fx},
      {"fy", &Particles::fy},
      {"fz", &Particles::fz},
      {"tx", &Particles::tx},
      {"ty", &Particles::ty},
      {"tz", &Particles::tz},
      {"radius", &Particles::radius},
      {"mass", &Particles::mass},
      {"inv_mass", &Particles::inv_mass},
      {"inv_inertia", &Particles::inv_inertia}};
  for (const auto& [name, member] : reals) EXPECT_TRUE(same_bytes(p.*member, q.*member)) << name;
  EXPECT_TRUE(same_bytes(p.id, q.id)) << "id";
  EXPECT_TRUE(same_bytes(p.x0, q.x0) && same_bytes(p.y0, q.y0) && same_bytes(p.z0, q.z0))
      << "reference positions";
  const NeighborList &m = a.neighbors, &n = b.neighbors;
  EXPECT_TRUE(same_bytes(m.offset, n.offset)) << "offset";
  EXPECT_TRUE(same_bytes(m.partner, n.partner)) << "partner";
  EXPECT_TRUE(same_bytes(m.xi, n.xi)) << "xi";
  EXPECT_TRUE(same_bytes(m.flags, n.flags)) << "flags";
  EXPECT_TRUE(same_bytes(m.wall_particle, n.wall_particle)) << "wall_particle";
  EXPECT_TRUE(same_bytes(m.wall_index, n.wall_index)) << "wall_index";
  EXPECT_TRUE(same_bytes(m.wall_xi, n.wall_xi)) << "wall_xi";
  EXPECT_TRUE(same_bytes(m.wall_flags, n.wall_flags)) << "wall_flags";
  EXPECT_TRUE(same_bytes(m.bx, n.bx) && same_bytes(m.by, n.by) && same_bytes(m.bz, n.bz))
      << "build positions";
  EXPECT_EQ(m.range, n.range);
  EXPECT_EQ(m.stats.builds, n.stats.builds);
  EXPECT_EQ(m.stats.missed_contacts, n.stats.missed_contacts);
  EXPECT_EQ(m.stats.lost_states, n.stats.lost_states);
  EXPECT_EQ(a.time, b.time);
  EXPECT_EQ(a.step_count, b.step_count);
  EXPECT_EQ(a.rebuilds_since_sort(), b.rebuilds_since_sort());
  EXPECT_EQ(std::memcmp(&a.gravity(), &b.gravity(), sizeof(Vec3)), 0) << "gravity";
  // And what a checkpoint would hold.
  StateData da, db;
  store_system(a, da);
  store_system(b, db);
  EXPECT_TRUE(bitwise_equal(da, db));
}

std::size_t count_flags(const std::vector<std::uint8_t>& flags, std::uint8_t bit) {
  std::size_t c = 0;
  for (auto f : flags) c += (f & bit) != 0;
  return c;
}

/// Bridged pairs whose spheres no longer touch (the state only history remembers).
std::size_t separated_bridges(const System& s) {
  const NeighborList& nl = s.neighbors;
  const Particles& p = s.particles;
  std::size_t c = 0;
  for (std::size_t i = 0; i + 1 < nl.offset.size(); ++i)
    for (std::uint32_t e = nl.offset[i]; e < nl.offset[i + 1]; ++e) {
      const std::uint32_t j = nl.partner[e];
      if ((nl.flags[e] & pair_flag::bridge) &&
          norm(p.pos(j) - p.pos(i)) > p.radius[i] + p.radius[j])
        ++c;
    }
  return c;
}

/// Runs the restart comparison; `damage` (optional) edits the restored system before it steps on.
void restart_comparison(bool capillary, void (*damage)(System&) = nullptr) {
  System a = start(capillary);
  advance(a, 2 * k_steps);

  System b = start(capillary);
  advance(b, k_steps);
  const std::uint64_t builds_at_restart = b.neighbors.stats.builds;
  const std::vector<std::int32_t> order_at_restart = b.particles.id;
  const std::size_t touching = count_flags(b.neighbors.flags, pair_flag::touching);
  const std::size_t wall_touching = count_flags(b.neighbors.wall_flags, pair_flag::touching);
  std::size_t with_history = 0;
  for (std::size_t e = 0; e < b.neighbors.xi.size(); ++e)
    with_history += (b.neighbors.flags[e] & pair_flag::touching) && norm(b.neighbors.xi[e]) > 0;
  EXPECT_GT(touching, 100u);
  EXPECT_GT(wall_touching, 10u);
  EXPECT_GT(with_history, 50u) << "pairs with tangential history";
  if (capillary) {
    EXPECT_GT(count_flags(b.neighbors.flags, pair_flag::bridge), 100u);
    EXPECT_GT(separated_bridges(b), 5u);
  }
  std::printf(
      "[measured] at the restart (%s): %zu touching pairs, %zu wall contacts, %zu with "
      "tangential history, %zu bridges (%zu separated), %llu builds\n",
      capillary ? "capillary" : "dry", touching, wall_touching, with_history,
      count_flags(b.neighbors.flags, pair_flag::bridge), separated_bridges(b),
      static_cast<unsigned long long>(builds_at_restart));

  ScratchDir dir("restart");
  const fs::path file = dir / "state.h5";
  StateData out;
  out.kind = StateKind::checkpoint;
  out.created_by = "test_restart_identity";
  store_system(b, out);
  write_state_file(file, out);
  const StateData in = read_state_file(file, StateKind::checkpoint);
  EXPECT_TRUE(bitwise_equal(out, in));

  System c = empty_system(capillary);
  restore_system(in, c);
  if (damage) damage(c);
  advance(c, k_steps);

  // The second half spans several rebuilds and at least one re-sort of the particles.
  EXPECT_GE(c.neighbors.stats.builds - builds_at_restart, 4u);
  EXPECT_NE(c.particles.id, order_at_restart) << "no spatial re-sort after the restart";
  std::printf("[measured] after the restart: %llu more builds\n",
              static_cast<unsigned long long>(c.neighbors.stats.builds - builds_at_restart));
  if (damage) {
    EXPECT_FALSE(c.particles.x == a.particles.x) << "damaged restart still identical";
  } else {
    expect_bitwise_identical(a, c);
  }
}

}  // namespace

TEST(RestartIdentity, dry_frictional_state_continues_bitwise_after_a_state_file_round_trip) {
  restart_comparison(false);
}

TEST(RestartIdentity, capillary_state_continues_bitwise_after_a_state_file_round_trip) {
  restart_comparison(true);
}

// The comparison is sensitive to what the state file carries: dropping the tangential history
// (dry) or the bridges (capillary) at the restart changes the trajectory.
// State files keep 64-bit ids; one that does not fit the 32-bit ids in memory is refused by name.
TEST(RestartIdentity, state_file_with_an_id_beyond_32_bits_is_refused) {
  System s = empty_system(false);
  s.particles.add({2.0, 2.0, 1.0}, 0.5, 1.0);
  s.particles.add({3.5, 2.0, 1.0}, 0.5, 1.0);
  s.initialize(gravity_at(0));
  StateData d;
  store_system(s, d);
  d.source = "state.h5";
  System ok = empty_system(false);
  restore_system(d, ok);
  EXPECT_EQ(ok.particles.id, s.particles.id);
  d.put("/particles/id", std::vector<std::int64_t>{0, std::int64_t{1} << 33});
  System bad = empty_system(false);
  try {
    restore_system(d, bad);
    FAIL() << "an id of 2^33 was accepted";
  } catch (const FileError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("state.h5"), std::string::npos) << m;
    EXPECT_NE(m.find("particle id 8589934592 out of range"), std::string::npos) << m;
  }
}

TEST(RestartIdentity, restart_without_the_pair_history_diverges) {
  restart_comparison(false, [](System& s) {
    for (auto& x : s.neighbors.xi) x = {};
    for (auto& x : s.neighbors.wall_xi) x = {};
  });
  restart_comparison(true, [](System& s) {
    for (auto& f : s.neighbors.flags) f &= static_cast<std::uint8_t>(~pair_flag::bridge);
  });
}
