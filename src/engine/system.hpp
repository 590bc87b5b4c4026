#pragma once
/// \file The step loop: particles, walls, neighbour list, contact laws, velocity Verlet.
///
/// The engine knows neither tilting nor formulas: the protocol sets the gravity vector for each
/// step, and the contact laws live in contact/. All quantities are in reduced units.
#include <array>
#include <chrono>
#include <cstdint>
#include <vector>

#include "contact/cohesion.hpp"
#include "contact/contact_params.hpp"
#include "core/particles.hpp"
#include "core/vec3.hpp"
#include "engine/force_partition.hpp"
#include "geometry/walls.hpp"
#include "neighbor/neighbor_list.hpp"

namespace tiltdem {

/// Wall-clock time per phase of the step loop (seconds).
struct PhaseTimes {
  double forces = 0.0, neighbor = 0.0, integrate = 0.0, other = 0.0;
  double total() const { return forces + neighbor + integrate + other; }
};

/// Per-step contact diagnostics gathered by the force loop.
struct ContactStats {
  std::uint64_t touching = 0;  // sphere-sphere pairs with overlap
  std::uint64_t sliding = 0;   // of those, at the Coulomb cap
  std::uint64_t wall_touching = 0;
  std::uint64_t bridges = 0;  // pairs with a liquid bridge
  std::uint64_t bonds = 0;    // pairs with an intact bond
  std::uint64_t active = 0;   // pairs touching or bridged ([Oger] §5.2.1, PHYSICS §5.5.8)
  double max_overlap = 0.0;   // largest overlap (reduced length)
};

namespace detail {
/// What a first kick + drift uses besides the particles: the last build's positions it measures
/// the displacement from (null when the list was not built for these particles) and the batched
/// fill's records it writes (null when the force loop does not use them).
struct DriftTargets {
  const float *bx = nullptr, *by = nullptr, *bz = nullptr;
  PosR* posr = nullptr;
  KinR* kinr = nullptr;
};
}  // namespace detail

class System {
 public:
  Particles particles;
  std::vector<Wall> walls;
  NeighborList neighbors;
  ContactParams contact;
  /// Capillary model and bonds (PHYSICS §5, [Oger] §3.2); default: dry. The neighbour range
  /// follows the law's range automatically (checked at initialize, step and recompute_forces).
  CohesionSettings cohesion;
  double dt = 0.0;
  double time = 0.0;
  std::uint64_t step_count = 0;
  int sort_interval = 20;  // rebuilds between spatial re-sorts (0: never re-sort)
  /// Axis order of the spatial re-sort (cells of edge one diameter, sorted by the major axis
  /// first). longest_first: the packing's longest extent is the major axis, so the cell layers
  /// that consecutive rows' partners span are the smallest (N = 10^6: +20 %; two threads: +13 %,
  /// fewer band particles between chunks; docs/performance.md); zyx: z, y, x (the order of the
  /// builds before session 7, whose trajectories it reproduces bit for bit).
  enum class SortOrder { longest_first, zyx };
  SortOrder sort_order = SortOrder::longest_first;
  /// Threads for the step loop and neighbour builds (core/thread_team.hpp). Results are bitwise
  /// the same for any value (docs/performance.md).
  int threads = 1;
  /// Up to this many particles 1/m and 1/I are stored; above, the kicks compute them (16 bytes
  /// per particle less where the step waits on memory; the same values, bit for bit). Applied by
  /// initialize() and restore_system().
  std::size_t inverses_stored_up_to = 32768;

  /// Prepares lists and initial forces; call after filling particles/walls/contact/dt.
  void initialize(const Vec3& gravity);
  /// One velocity-Verlet step; `gravity_next` is g at time + dt (the protocol may rotate it).
  /// next_is_step: the caller's next use of this System is another step(), nothing reads or
  /// changes its state in between. The step may then do the next step's first kick and drift
  /// inside its force loop, particle by particle as each is done (one thread: +1-3 % at N =
  /// 16 000, docs/performance.md "Session 15"; with threads, each drifts the particles it
  /// kicked, in phase A or B); the results are the same bits, but until that
  /// next step the state is half a step ahead (mid_step(); the calls that read or change the
  /// state throw std::logic_error then).
  void step(const Vec3& gravity_next, bool next_is_step = false);
  /// The state is half a step ahead (the last step had next_is_step; the next must be a step).
  bool mid_step() const { return ahead_; }
  /// Throws std::logic_error naming `what` when mid_step().
  void require_whole_step(const char* what) const;
  /// Current gravity vector (the one the last forces were combined with).
  const Vec3& gravity() const { return gravity_; }
  void set_gravity(const Vec3& g) { gravity_ = g; }
  std::uint64_t rebuilds_since_sort() const { return rebuilds_since_sort_; }
  void set_rebuilds_since_sort(std::uint64_t k) { rebuilds_since_sort_ = k; }

  /// Stores or computes the inverse masses and inertias as inverses_stored_up_to says (stored
  /// whenever some particle is locked, i.e. has an inverse that is not the computed one).
  void apply_inverse_policy();
  /// Reorders particles along the cell grid (improves memory locality); history is carried.
  void sort_spatially();
  /// Removes particles by flag (e.g. ejected over the downhill edge); history is carried.
  void remove_particles(std::span<const std::uint8_t> flags);
  /// Forces a neighbour rebuild at the next step (e.g. after moving particles by hand).
  void invalidate_neighbors() { neighbors.invalidate(); }
  /// Recomputes contact forces for the current state without advancing (after edits).
  void recompute_forces();
  /// Makes the neighbour list current for the present cohesion settings and positions (range,
  /// rebuild when needed); call before editing pair states by hand (e.g. humidify).
  void refresh_neighbors();

  const ContactStats& contact_stats() const { return stats_; }
  const PhaseTimes& phase_times() const { return times_; }
  void reset_phase_times() { times_ = {}; }

  /// Total kinetic energy, translational + rotational.
  double kinetic_energy() const;
  /// Largest cohesion range of the active laws (beyond contact).
  double interaction_range() const { return neighbors.range; }
  /// Range beyond contact of the law the current settings select.
  double law_range() const;

 private:
  /// How compute_forces runs.
  struct ForcePass {
    bool kick = false;    // also the second half kick with gravity_ (inside the force loop)
    bool freeze = false;  // springs of touching pairs keep their value (compute_forces_frozen)
    bool zeroed = false;  // the force arrays are zero already (step's drift cleared them)
    bool records_fresh = false;  // step's drift wrote the batched fill's records (ForcePartition)
    // The next step's first kick and drift inside the loop (detail::KickParams::ahead).
    void (*ahead)(void* ctx, std::size_t slot, std::uint32_t a, std::uint32_t b,
                  bool kick_twice) = nullptr;
    void* ahead_ctx = nullptr;
  };
  /// Where this state's first kick + drift looks and writes besides the particles.
  detail::DriftTargets drift_targets();
  /// Contact forces of the current state.
  void compute_forces(const ForcePass& pass);
  /// Forces of the current state without advancing the contact history (state restored).
  void compute_forces_frozen();
  /// Sets neighbors.range from the law; invalidates the list when it changes.
  void sync_interaction_range();
  void rebuild_neighbors();
  /// After particles moved to new slots (or were removed): the list renumbered, the map freed,
  /// then rebuilt.
  void rebuild_neighbors(std::vector<std::uint32_t>&& old_to_new);
  Vec3 gravity_{};
  bool ahead_ = false;     // mid_step(): the next step's first kick and drift are done
  double ahead_d2_ = 0.0;  // ... and their largest squared displacement since the last build
  ContactStats stats_;
  PhaseTimes times_;
  std::uint64_t rebuilds_since_sort_ = 0;
  ForcePartition partition_;  // threading layout of the force loop
};

}  // namespace tiltdem
