#pragma once
/// \file How the force loop is split over threads (engine/forces.hpp, docs/performance.md).
#include <cstdint>
#include <vector>

#include "engine/batch_fill.hpp"
#include "neighbor/neighbor_list.hpp"

namespace tiltdem {

/// A contribution to a band particle, stored by the row that computed it.
struct DeferredContribution {
  double f[3];  // the pair force on i (j receives -f)
  double t[3];  // torque on j: r_j * arm
  std::uint8_t active;
};

/// Own-row sums of a band particle.
struct RowSum {
  double f[3], t[3];
};

/// Rows are split into `chunks` contiguous ranges, one per thread. A particle that is the partner
/// of a row of an earlier chunk is a band particle: every contribution to it is stored in a slot
/// (in row order) and gathered after the other chunks' rows are done.
struct ForcePartition {
  std::uint64_t generation = ~std::uint64_t{0};
  std::size_t n = 0;
  int requested = 0;
  int chunks = 1;                          // 1: serial path (nothing below is used)
  std::vector<std::uint32_t> row_begin;    // chunks + 1 (rows = particles)
  std::vector<std::uint32_t> wall_begin;   // chunks + 1, into the wall list
  std::vector<std::uint32_t> band_begin;   // chunks + 1, into band_list
  std::vector<std::uint32_t> defer_begin;  // chunks + 1, into defer_slot
  std::vector<std::uint8_t> band;          // per particle: 1 for a band particle
  std::vector<std::uint32_t> band_list;    // band particles, ascending
  // chunks + 1: chunk c kicks rows [kick_begin[c], row_begin[c + 1]) in phase A (with its rows)
  // and the non-band rows [row_begin[c], kick_begin[c]) in phase B (gather_band). That prefix
  // ends 8-16 places past the chunk's last band particle: earlier chunks read the velocities of
  // band particles during phase A, and a kick of a neighbour in the same cache line would move
  // the line between the cores while they do.
  std::vector<std::uint32_t> kick_begin;
  // Phase B, piece g (gather_band): it gathers band particles [gather_begin[g],
  // gather_begin[g + 1]) of band_list, starting its wall cursor at gather_wall[g], and kicks the
  // prefix rows in particles [gather_row[g], gather_row[g + 1]). With `by_owner` (wants_packed:
  // N <= records_max_particles, the arrays stay in cache, and what costs is the cache lines that
  // move between the cores) piece g is chunk g's band and prefix, and chunk 0, which has no band,
  // kicks its rows from kick_end[0] on instead; otherwise (the arrays stream from memory: a second
  // pass over deferred rows costs more) the pieces are of about equal work, independent of the
  // chunks (whose band particles all lie in chunks 1..C-1). Any split gives the same results (every
  // particle's operations are its own).
  bool by_owner = false;
  std::vector<std::uint32_t> gather_begin;  // chunks + 1, into band_list
  std::vector<std::uint32_t> gather_row;    // chunks + 1, particle boundaries of the pieces
  std::vector<std::uint32_t> gather_wall;   // chunks, into the wall list
  std::vector<std::uint32_t> slot_begin;    // band_list.size() + 1: slots of each band particle
  // Per deferred entry, in entry order: its slot, or first_bit | b when its row lies in the
  // first chunk that contributes to band particle b (whose rows all come before the other
  // contributors' in row order): then the entry's share is summed straight into first[b], the
  // serial sum's beginning, and needs no slot (the gather starts from first[b]). Two threads,
  // N = 16 000: about half the deferred entries; those are the ones the other core would read.
  std::vector<std::uint32_t> defer_slot;
  static constexpr std::uint32_t first_bit = std::uint32_t{1} << 31;
  std::vector<std::uint32_t> defer_entry;  // per deferred entry, in entry order: the entry
  std::vector<DeferredContribution> slots;
  std::vector<RowSum> own;    // per band particle
  std::vector<RowSum> first;  // per band particle: its first contributing chunk's sum; zero
                              // between loops
  // The batched fill's records (engine/batch_fill.hpp), per particle, of this step; used when
  // `records` (set by the force loop from wants_records).
  std::vector<PosR> posr;  // (x, y, z, R)
  std::vector<KinR> kinr;  // (v, m, w, R)
  bool records = false;
  // With pack_sums: the partners' shares of the batched loop, per particle, one 48-byte line
  // segment instead of six arrays (the scatter's read-modify-writes touch one or two cache
  // lines, not six); folded into fx..tz after the particle's own row. Zero between loops.
  std::vector<RowSum> packed;
  bool pack_sums = false;  // the loop uses `packed` (set by the force loop from wants_packed)
  /// Largest N that uses the records: they add 96 bytes per particle to write and read every
  /// step (and `packed` 48 bytes), which pays while the particle arrays stay in cache (N = 16 000,
  /// one thread: +16 %) and costs beyond (N = 64 000: -10 % with one thread, -25 % with two;
  /// docs/performance.md).
  static constexpr std::size_t records_max_particles = 32768;
  /// The force loop of n particles uses the records: AVX-512, n <= records_max_particles (any
  /// thread count; each thread's drift writes the records of its own chunk).
  static bool wants_records(std::size_t n) {
    return n <= records_max_particles && batch_fill::avx512();
  }
  /// The force loop of n particles sums the partners' shares in `packed`: n <=
  /// records_max_particles, with or without the records (session 14, Zen 2 without the records:
  /// two threads +4.5 %, one thread unchanged; docs/performance.md).
  static bool wants_packed(std::size_t n);
  /// Tests: the loop without `packed` at any n (the path of large N), process-wide.
  static void disable_packed(bool off);

  /// Recomputes the layout when the list was rebuilt (generation), the particle count or the
  /// thread count changed, or `adapt` asked for it.
  void update(const NeighborList& nl, std::size_t n_particles, int threads);

  // Load balance. The boundaries split a cost model (entries + rows of the chunk) in the
  // proportions `share`; `adapt` moves them towards equal measured times of the chunks' rows
  // (phase A), since a chunk's cost per entry varies with its contacts and walls (the bottom
  // of a pile has more of both) and with how fast its core runs at the moment (the vCPUs of a
  // shared machine do not). Any split gives the same results; only the time changes.
  struct alignas(64) Busy {
    double seconds = 0.0;  // phase A of this chunk since the last adaptation
    double gather = 0.0;   // phase B of its piece
  };
  // Chunk c kicks (and drifts ahead) its rows [kick_begin[c], kick_end[c]) in phase A and the
  // rest, [kick_end[c], row_begin[c + 1]), in phase B: with by_owner, chunk 0's last `deferred`
  // rows (at most 7/8 of them, `max_deferred`), which `adapt` sets so that its phase B lasts as
  // long as the other pieces' gathers (each gathers its own chunk's band: what its rows wrote
  // stays on its core); no others.
  std::vector<std::uint32_t> kick_end;  // chunks
  std::uint32_t deferred = 0;
  /// The most rows chunk 0 defers out of its rows0.
  static std::uint32_t max_deferred(std::uint32_t rows0) { return rows0 - rows0 / 8; }
  void set_kick_end();
  /// Tests: chunk 0 defers `rows` rows whatever the timings say (0: adapt decides), process-wide.
  static void defer_rows_for_tests(std::uint32_t rows);
  std::vector<double> share;  // chunks: fractions of the cost model, summing to 1
  std::vector<double> work;   // chunks: cost model of the present boundaries
  std::vector<Busy> busy;     // chunks: written by each chunk's thread
  std::uint32_t timed = 0;    // steps in `busy`
  bool rebalance = false;     // recompute the layout at the next update
  static constexpr std::uint32_t adapt_steps = 128;  // steps per adaptation
  /// Counts one timed step; every adapt_steps steps updates `share` (halfway to the split that
  /// would have given equal times, each share within [1/2, 3/2] of the equal one) and asks for
  /// a new layout when a share moved by more than 0.2 %.
  void adapt();
};

}  // namespace tiltdem
