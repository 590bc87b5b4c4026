#include "engine/force_partition.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstddef>

namespace tiltdem {

namespace {
std::atomic<bool> packed_switched_off{false};
std::atomic<std::uint32_t> forced_deferral{0};
}  // namespace

bool ForcePartition::wants_packed(std::size_t n) {
  return n <= records_max_particles && !packed_switched_off.load(std::memory_order_relaxed);
}

void ForcePartition::disable_packed(bool off) {
  packed_switched_off.store(off, std::memory_order_relaxed);
}

void ForcePartition::defer_rows_for_tests(std::uint32_t rows) {
  forced_deferral.store(rows, std::memory_order_relaxed);
}

void ForcePartition::update(const NeighborList& nl, std::size_t n_particles, int threads) {
  if (generation == nl.generation() && n == n_particles && requested == threads && !rebalance)
    return;
  rebalance = false;
  generation = nl.generation();
  n = n_particles;
  requested = threads;
  // Small systems: fewer chunks (at least 16 rows each); the results do not depend on it.
  const auto most = static_cast<std::size_t>(threads < 1 ? 1 : threads);
  chunks = static_cast<int>(std::clamp<std::size_t>(n / 16, 1, most));
  if (nl.offset.size() != n + 1) chunks = 1;  // no list for these particles
  band.clear(), band_list.clear(), slot_begin.clear(), defer_slot.clear(), defer_entry.clear();
  slots.clear(), own.clear(), first.clear();
  if (chunks <= 1) {
    chunks = 1;
    return;
  }
  const std::uint32_t* off = nl.offset.data();
  const std::uint32_t* partner = nl.partner.data();
  const auto C = static_cast<std::size_t>(chunks);
  // Chunk boundaries split entries + rows in the proportions `share`.
  if (share.size() != C) share.assign(C, 1.0 / static_cast<double>(C));
  if (busy.size() != C) {
    busy.assign(C, Busy{});
    timed = 0;
    deferred = 0;
  }
  row_begin.assign(C + 1, 0);
  const double total = static_cast<double>(off[n]) + static_cast<double>(n);
  std::size_t i = 0;
  double upto = 0.0;
  for (std::size_t c = 1; c < C; ++c) {
    upto += share[c - 1];
    const double target = total * upto;
    while (i < n && static_cast<double>(off[i]) + static_cast<double>(i) < target) ++i;
    row_begin[c] = static_cast<std::uint32_t>(i);
  }
  row_begin[C] = static_cast<std::uint32_t>(n);
  work.assign(C, 0.0);
  for (std::size_t c = 0; c < C; ++c)
    work[c] = static_cast<double>(off[row_begin[c + 1]] - off[row_begin[c]]) +
              static_cast<double>(row_begin[c + 1] - row_begin[c]);
  wall_begin.assign(C + 1, 0);
  for (std::size_t c = 0; c <= C; ++c)
    wall_begin[c] = static_cast<std::uint32_t>(
        std::lower_bound(nl.wall_particle.begin(), nl.wall_particle.end(), row_begin[c]) -
        nl.wall_particle.begin());
  // Band particles: partners of rows of an earlier chunk.
  band.assign(n, 0);
  for (std::size_t c = 0; c + 1 < C; ++c)
    for (std::uint32_t r = row_begin[c]; r < row_begin[c + 1]; ++r)
      for (std::uint32_t e = off[r]; e < off[r + 1]; ++e)
        if (partner[e] >= row_begin[c + 1]) band[partner[e]] = 1;
  for (std::uint32_t k = 0; k < n; ++k)
    if (band[k]) band_list.push_back(k);
  band_begin.assign(C + 1, 0);
  for (std::size_t c = 0; c <= C; ++c)
    band_begin[c] = static_cast<std::uint32_t>(
        std::lower_bound(band_list.begin(), band_list.end(), row_begin[c]) - band_list.begin());
  kick_begin.assign(C + 1, static_cast<std::uint32_t>(n));
  for (std::size_t c = 0; c < C; ++c) {
    kick_begin[c] = row_begin[c];
    if (band_begin[c + 1] > band_begin[c])
      kick_begin[c] = std::min((band_list[band_begin[c + 1] - 1] + 16) & ~7u, row_begin[c + 1]);
  }
  // Deferred entries: every entry whose partner is a band particle. Those of the partner's first
  // contributing chunk sum into `first`; the others get slots, grouped by partner in row order.
  auto band_index = [&](std::uint32_t k) {
    return static_cast<std::uint32_t>(std::lower_bound(band_list.begin(), band_list.end(), k) -
                                      band_list.begin());
  };
  // One pass over the list finds the deferred entries (defer_slot holding each one's band index
  // until the slots are known), every band particle's first contributing chunk and how many
  // entries of later chunks it has; a second pass over the deferred entries assigns the slots.
  const auto B = static_cast<std::uint32_t>(band_list.size());
  constexpr std::uint32_t unset = ~std::uint32_t{0};
  std::vector<std::uint32_t> first_chunk(B, unset);
  slot_begin.assign(B + 1, 0);
  defer_begin.assign(C + 1, 0);
  for (std::uint32_t k = 0; k < C; ++k) {
    defer_begin[k] = static_cast<std::uint32_t>(defer_slot.size());
    for (std::uint32_t r = row_begin[k]; r < row_begin[k + 1]; ++r)
      for (std::uint32_t e = off[r]; e < off[r + 1]; ++e)
        if (band[partner[e]]) {
          const std::uint32_t b = band_index(partner[e]);
          if (first_chunk[b] == unset) first_chunk[b] = k;
          if (first_chunk[b] != k) ++slot_begin[b + 1];
          defer_slot.push_back(b);
          defer_entry.push_back(e);
        }
  }
  defer_begin[C] = static_cast<std::uint32_t>(defer_slot.size());
  for (std::uint32_t b = 0; b < B; ++b) slot_begin[b + 1] += slot_begin[b];
  std::vector<std::uint32_t> fill(slot_begin.begin(), slot_begin.end() - 1);
  for (std::uint32_t k = 0; k < C; ++k)
    for (std::uint32_t dc = defer_begin[k]; dc < defer_begin[k + 1]; ++dc) {
      const std::uint32_t b = defer_slot[dc];
      defer_slot[dc] = first_chunk[b] == k ? first_bit | b : fill[b]++;
    }
  slots.resize(slot_begin.back());
  own.resize(B);
  first.assign(B, RowSum{});
  by_owner = wants_packed(n);
  if (by_owner) {
    // Phase B: piece g is chunk g's: its band and prefix, and the kicks of its rows from
    // kick_end[g] on (chunk 0, which has no band: its share of phase B, sized by adapt).
    gather_begin.assign(band_begin.begin(), band_begin.end());
    gather_row.assign(row_begin.begin(), row_begin.end());
  } else {
    // Phase B pieces: equal shares of (slots + 2 per band particle: its sum, walls and kick).
    const double gather_total = static_cast<double>(slot_begin[B]) + 2.0 * static_cast<double>(B);
    gather_begin.assign(C + 1, static_cast<std::uint32_t>(B));
    gather_begin[0] = 0;
    std::size_t b = 0;
    for (std::size_t g = 1; g < C; ++g) {
      const double target = gather_total * static_cast<double>(g) / static_cast<double>(C);
      while (b < B && static_cast<double>(slot_begin[b]) + 2.0 * static_cast<double>(b) < target)
        ++b;
      gather_begin[g] = static_cast<std::uint32_t>(b);
    }
    gather_row.assign(C + 1, static_cast<std::uint32_t>(n));
    gather_row[0] = 0;
    for (std::size_t g = 1; g < C; ++g)
      if (gather_begin[g] < B) gather_row[g] = band_list[gather_begin[g]];
  }
  set_kick_end();
  gather_wall.assign(C, 0);
  for (std::size_t g = 0; g < C; ++g)
    gather_wall[g] = static_cast<std::uint32_t>(
        std::lower_bound(nl.wall_particle.begin(), nl.wall_particle.end(), gather_row[g]) -
        nl.wall_particle.begin());
}

void ForcePartition::set_kick_end() {
  if (const std::uint32_t forced = forced_deferral.load(std::memory_order_relaxed); forced > 0)
    deferred = forced;
  kick_end.assign(row_begin.begin() + 1, row_begin.end());
  // (chunk 0 has no band, hence no prefix: its rows from kick_begin[0] = row_begin[0] on)
  if (by_owner) kick_end[0] -= std::min(deferred, max_deferred(row_begin[1] - row_begin[0]));
}

void ForcePartition::adapt() {
  const std::size_t C = busy.size();
  if (chunks <= 1 || C != static_cast<std::size_t>(chunks) || work.size() != C) return;
  if (++timed < adapt_steps) return;
  timed = 0;
  // Phase B: chunk 0's deferred kicks towards the longest gather of the others (the cost of a
  // deferred row from its last measurement, or a tenth of a phase-A row's at first: a kick and
  // a drift against a row's pairs).
  if (by_owner && kick_end.size() == C && C > 1) {
    double longest = 0.0;
    for (std::size_t c = 1; c < C; ++c) longest = std::max(longest, busy[c].gather);
    const std::uint32_t rows0 = row_begin[1] - row_begin[0];
    const std::uint32_t k0 = row_begin[1] - kick_end[0];
    const double per_row = k0 >= 64 ? busy[0].gather / static_cast<double>(k0)
                                    : 0.1 * busy[0].seconds / std::max(1u, rows0);
    if (per_row > 0.0) {
      const double next = static_cast<double>(k0) + 0.5 * (longest - busy[0].gather) / per_row;
      deferred = static_cast<std::uint32_t>(
          std::clamp(next, 0.0, static_cast<double>(max_deferred(rows0))));
      set_kick_end();
    }
  }
  for (Busy& b : busy) b.gather = 0.0;
  // Speed of each chunk (cost per second); the split with equal times gives each chunk a share
  // proportional to its speed.
  std::vector<double> speed(C, 0.0);
  double sum = 0.0;
  bool measured = true;
  for (std::size_t c = 0; c < C; ++c) {
    measured = measured && busy[c].seconds > 0.0 && work[c] > 0.0;
    if (measured) speed[c] = work[c] / busy[c].seconds;
    sum += speed[c];
    busy[c].seconds = 0.0;
  }
  if (!measured) return;  // (then every speed is > 0, and so is their sum)
  const double equal = 1.0 / static_cast<double>(C);
  std::vector<double> next(C);
  double norm = 0.0;
  for (std::size_t c = 0; c < C; ++c) {
    next[c] = std::clamp(0.5 * share[c] + 0.5 * speed[c] / sum, 0.5 * equal, 1.5 * equal);
    norm += next[c];
  }
  double moved = 0.0;
  for (std::size_t c = 0; c < C; ++c) {
    next[c] /= norm;
    moved = std::max(moved, std::abs(next[c] - share[c]));
  }
  if (moved > 0.002) {
    share = next;
    rebalance = true;
  }
}

}  // namespace tiltdem
