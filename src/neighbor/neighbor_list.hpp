#pragma once
/// \file Verlet neighbour list with contact history.
///
/// Half list in CSR form: row i holds the partners j > i within R_i + R_j + range + skin at the
/// last build, sorted by j. The pair state (tangential displacement, flags) is stored parallel to
/// the entries. A rebuild merges the old sorted entries into the new ones (linear merge), so
/// history survives rebuilds, re-sorting of particles in memory, and particle removal (pass an
/// old-to-new slot map). Sphere-wall pairs have their own list, (particle, wall) sorted, with
/// their own history.
#include <cstdint>
#include <span>
#include <vector>

#include "contact/pair_state.hpp"
#include "core/particles.hpp"
#include "core/vec3.hpp"
#include "geometry/walls.hpp"

namespace tiltdem {

inline constexpr std::uint32_t removed_slot = 0xFFFFFFFFu;

struct NeighborStats {
  std::uint64_t builds = 0;
  std::uint64_t missed_contacts = 0;  // touching pairs found at a rebuild that the old list lacked
  std::uint64_t lost_states = 0;      // pairs with persistent state dropped by a rebuild
};

class NeighborList {
 public:
  double skin = 0.1;   // Verlet skin (reduced length)
  double range = 0.0;  // interaction range beyond contact declared by the laws
  int threads = 1;     // threads for build (System sets it); the list does not depend on it
  /// Above this many particles a rebuild trades a little time for a lower memory peak: the old
  /// entries a rebuild has nothing to carry from are dropped first, and the old arrays go back
  /// to the system behind the merge (docs/performance.md, "Memory"). The list, its state and
  /// its counters are bitwise those of the plain rebuild (tests force both ways).
  std::size_t lean_above = 32768;

  // Sphere-sphere entries.
  std::vector<std::uint32_t> offset;   // size n + 1
  std::vector<std::uint32_t> partner;  // j of each entry
  std::vector<Vec3> xi;                // tangential displacement
  std::vector<std::uint8_t> flags;     // pair_flag bits
  // Sphere-wall entries.
  std::vector<std::uint32_t> wall_particle;
  std::vector<std::uint8_t> wall_index;
  std::vector<Vec3> wall_xi;
  std::vector<std::uint8_t> wall_flags;

  NeighborStats stats;

  /// Rebuilds the lists. `old_to_new` (optional) maps the slots of the previous build to the
  /// current ones (removed_slot for particles that were removed), when particles were re-sorted
  /// or removed since; state is carried along.
  void build(const Particles& p, std::span<const Wall> walls,
             std::span<const std::uint32_t> old_to_new = {});

  /// Carries the entries and their state over to new slots (`old_to_new`, removed_slot for
  /// particles removed; n particles now), in place: build(p, walls, old_to_new) in two steps, so
  /// that the caller may free the map before the new list is allocated. Rebuild before forces.
  void renumber(std::span<const std::uint32_t> old_to_new, std::size_t n);

  /// Call before the particles are permuted or removed and build() is given the slot map: a
  /// lean list (more than lean_above particles) drops its idle entries now, while the positions
  /// are still in its numbering, so that the permutation's copies come on a smaller list. The
  /// list must then be rebuilt before forces are computed (needs_rebuild() says so).
  void before_renumbering(const Particles& p);

  /// Largest squared displacement since the last build.
  double max_displacement2(const Particles& p) const;
  /// True when some particle moved more than half the skin since the last build.
  bool needs_rebuild(const Particles& p) const {
    return built_n_ != p.size() || max_displacement2(p) > 0.25 * skin * skin;
  }
  /// The same decision from a displacement the caller computed (System::step does it in the
  /// drift loop): n particles, largest squared displacement since the last build.
  bool needs_rebuild(std::size_t n, double max_disp2) const {
    return built_n_ != n || max_disp2 > 0.25 * skin * skin;
  }
  /// Counts builds (also those of restore); users of the entry layout compare it to know when
  /// the list changed.
  std::uint64_t generation() const { return generation_; }
  void invalidate() { built_n_ = static_cast<std::size_t>(-1); }

  /// Persistent state of one pair, for checkpoints: slots (i < j, or i and the wall index).
  struct PairRecord {
    std::uint32_t i, j;
    Vec3 xi;
    std::uint8_t flags;
  };
  /// Pairs whose state is not zero.
  std::vector<PairRecord> pair_records() const;
  std::vector<PairRecord> wall_records() const;
  /// Rebuilds exactly the list that was built from positions (bx, by, bz) (the build rounds them
  /// to float, which leaves the values a checkpoint stored as they are), then puts the given
  /// pair states back; with the build positions of a checkpoint this reproduces the list of the
  /// uninterrupted run, so a resumed run is bitwise identical.
  void restore(const Particles& p, std::span<const Wall> walls, std::span<const double> bx_,
               std::span<const double> by_, std::span<const double> bz_,
               std::span<const PairRecord> pairs, std::span<const PairRecord> wall_pairs);
  std::size_t size() const { return partner.size(); }
  std::size_t built_size() const { return built_n_; }

  // Positions at the last build, rounded to float: the list is built from these (not from the
  // exact positions) and the rebuild trigger measures displacements from them, so the Verlet
  // guarantee holds exactly as with double; 12 bytes per particle less (docs/performance.md).
  std::vector<float> bx, by, bz;

 private:
  std::size_t built_n_ = static_cast<std::size_t>(-1);
  std::uint64_t generation_ = 0;
  std::size_t entries_built_ = 0;  // entries of the last build
  /// Keeps only the entries a rebuild can carry something from: a pair state (flags or xi not
  /// all zero bits), or touching at the current positions (so that the missed-contact count
  /// sees them as listed); the freed tail goes back to the system. Positions in the list's
  /// numbering.
  void drop_idle_entries(const Particles& p);

  // Cell grid of a build (released at its end).
  std::vector<std::uint32_t> cell_start_, cell_items_;
};

}  // namespace tiltdem
