#include "neighbor/neighbor_list.hpp"

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>

#include "core/memory.hpp"
#include "core/parallel.hpp"
#include "core/thread_team.hpp"

namespace tiltdem {

namespace {

std::uint64_t pair_key(std::uint32_t i, std::uint32_t j) {
  return (static_cast<std::uint64_t>(i) << 32) | j;
}

}  // namespace

double NeighborList::max_displacement2(const Particles& p) const {
  double m = 0.0;
  const std::size_t n = p.size();
  for (std::size_t i = 0; i < n; ++i) {
    const double dx = p.x[i] - bx[i], dy = p.y[i] - by[i], dz = p.z[i] - bz[i];
    m = std::max(m, dx * dx + dy * dy + dz * dz);
  }
  return m;
}

namespace {

/// The previous pair state, row by row in the current numbering: row i holds (partner, xi,
/// flags) sorted by partner (the list's own arrays, renumbered in place when needed).
struct OldRows {
  const std::uint32_t* off = nullptr;
  const std::uint32_t* partner = nullptr;
  const Vec3* xi = nullptr;
  const std::uint8_t* flags = nullptr;
  std::size_t rows = 0;
};

/// Counters of one chunk of rows.
struct BuildCounts {
  std::uint64_t missed = 0, lost = 0;
};

/// Gives the pages wholly inside [begin, end) back to the system; their contents are not read
/// again (the array is freed or overwritten afterwards), and the allocation itself stays.
void release_pages(const void* begin, const void* end) {
  static const auto page = static_cast<std::uintptr_t>(sysconf(_SC_PAGESIZE));
  const std::uintptr_t b = (reinterpret_cast<std::uintptr_t>(begin) + page - 1) & ~(page - 1);
  const std::uintptr_t e = reinterpret_cast<std::uintptr_t>(end) & ~(page - 1);
  if (e > b) madvise(reinterpret_cast<void*>(b), e - b, MADV_DONTNEED);
}

template <class T>
void release_tail(std::vector<T>& v, std::size_t keep) {
  release_pages(v.data() + keep, v.data() + v.size());
  v.resize(keep);  // shrinking writes nothing
}

/// Spheres i and j overlap at their exact positions, the radii sum widened by a factor
/// `widen` on its square: the missed-contact test of build() (widen 1), and the one that keeps
/// an idle entry in drop_idle_entries() (a little wider, so that it keeps at least those).
bool touching_now(const Particles& p, std::size_t i, std::size_t j, double widen = 1.0) {
  const double dx = p.x[j] - p.x[i], dy = p.y[j] - p.y[i], dz = p.z[j] - p.z[i];
  const double rc = p.radius[i] + p.radius[j];
  return dx * dx + dy * dy + dz * dz < rc * rc * widen;
}

bool zero_bits(const Vec3& v) {
  return (std::bit_cast<std::uint64_t>(v.x) | std::bit_cast<std::uint64_t>(v.y) |
          std::bit_cast<std::uint64_t>(v.z)) == 0;
}

}  // namespace

void NeighborList::drop_idle_entries(const Particles& p) {
  const std::size_t rows = offset.empty() ? 0 : offset.size() - 1;
  std::size_t w = 0;
  for (std::size_t i = 0; i < rows; ++i) {
    const std::uint32_t e0 = offset[i], e1 = offset[i + 1];
    offset[i] = static_cast<std::uint32_t>(w);
    for (std::uint32_t e = e0; e < e1; ++e) {
      bool keep = flags[e] != 0 || !zero_bits(xi[e]);
      const std::uint32_t j = partner[e];
      // Touching now (slightly wider than the missed-contact test: a kept idle entry merges as
      // the zero state it has, so keeping more than needed changes nothing).
      if (!keep && i < p.size() && j < p.size()) keep = touching_now(p, i, j, 1.0 + 1e-9);
      if (!keep) continue;
      partner[w] = j;
      xi[w] = xi[e];
      flags[w] = flags[e];
      ++w;
    }
  }
  if (rows > 0) offset[rows] = static_cast<std::uint32_t>(w);
  release_tail(partner, w);
  release_tail(xi, w);
  release_tail(flags, w);
  built_n_ = static_cast<std::size_t>(-1);  // no longer a list to compute forces with
  ++generation_;
}

void NeighborList::before_renumbering(const Particles& p) {
  if (p.size() > lean_above && !offset.empty() && built_n_ == p.size()) drop_idle_entries(p);
}

void NeighborList::renumber(std::span<const std::uint32_t> old_to_new, std::size_t n) {
  if (offset.empty()) return;  // never built: nothing to carry (the next build is a first one)
  const std::size_t old_rows = offset.size() - 1;
  const std::size_t m = partner.size();
  constexpr std::uint32_t gone = 0xFFFFFFFFu;
  std::vector<std::uint32_t> off(n + 1, 0), dest(m);
  // (a) Each entry as seen from its new lower slot; dest holds that row for now.
  for (std::size_t i = 0; i < old_rows; ++i)
    for (std::uint32_t e = offset[i]; e < offset[i + 1]; ++e) {
      std::uint32_t a = old_to_new[i], b = old_to_new[partner[e]];
      if (a == removed_slot || b == removed_slot) {
        dest[e] = gone;
        continue;
      }
      if (a > b) {  // the pair is seen from the other side: n and v_t flip, so does xi
        std::swap(a, b);
        xi[e] = Vec3{} - xi[e];  // = -xi, but a zero state stays +0 (what a checkpoint restores)
      }
      partner[e] = b;
      dest[e] = a;
      ++off[a + 1];
    }
  for (std::size_t i = 0; i < n; ++i) off[i + 1] += off[i];
  // (b) Destinations: rows in entry order, the removed entries after the kept ones.
  const std::uint32_t kept = off[n];
  std::uint32_t dropped = kept;
  for (std::size_t e = 0; e < m; ++e) dest[e] = dest[e] == gone ? dropped++ : off[dest[e]]++;
  for (std::size_t i = n; i > 0; --i) off[i] = off[i - 1];
  off[0] = 0;
  // (c) The permutation, cycle by cycle, in place.
  for (std::size_t e = 0; e < m; ++e)
    while (dest[e] != e) {
      const std::uint32_t k = dest[e];
      std::swap(partner[e], partner[k]);
      std::swap(xi[e], xi[k]);
      std::swap(flags[e], flags[k]);
      std::swap(dest[e], dest[k]);
    }
  std::vector<std::uint32_t>().swap(dest);
  release_tail(partner, kept);
  release_tail(xi, kept);
  release_tail(flags, kept);
  // (d) Each row sorted by partner (rows are short: insertion sort).
  for (std::size_t i = 0; i < n; ++i)
    for (std::uint32_t k = off[i] + 1; k < off[i + 1]; ++k)
      for (std::uint32_t q = k; q > off[i] && partner[q - 1] > partner[q]; --q) {
        std::swap(partner[q - 1], partner[q]);
        std::swap(xi[q - 1], xi[q]);
        std::swap(flags[q - 1], flags[q]);
      }
  offset = std::move(off);

  // Wall entries: renumbered, those of removed particles dropped, sorted by (particle, wall).
  struct OldWall {
    std::uint64_t key;
    Vec3 xi;
    std::uint8_t flags;
  };
  std::vector<OldWall> w;
  w.reserve(wall_particle.size());
  for (std::size_t e = 0; e < wall_particle.size(); ++e) {
    const std::uint32_t a = old_to_new[wall_particle[e]];
    if (a != removed_slot) w.push_back({pair_key(a, wall_index[e]), wall_xi[e], wall_flags[e]});
  }
  std::sort(w.begin(), w.end(), [](const OldWall& u, const OldWall& v) { return u.key < v.key; });
  for (std::size_t e = 0; e < w.size(); ++e) {
    wall_particle[e] = static_cast<std::uint32_t>(w[e].key >> 32);
    wall_index[e] = static_cast<std::uint8_t>(w[e].key);
    wall_xi[e] = w[e].xi;
    wall_flags[e] = w[e].flags;
  }
  wall_particle.resize(w.size());
  wall_index.resize(w.size());
  wall_xi.resize(w.size());
  wall_flags.resize(w.size());
  built_n_ = static_cast<std::size_t>(-1);  // (as after drop_idle_entries: rebuild first)
  ++generation_;
}

void NeighborList::build(const Particles& p, std::span<const Wall> walls,
                         std::span<const std::uint32_t> old_to_new) {
  const std::size_t n = p.size();
  const bool first = built_n_ == static_cast<std::size_t>(-1) && offset.empty();
  const bool renumbered = !old_to_new.empty();
  const bool lean = n > lean_above;
  const int chunks = static_cast<int>(
      std::clamp<std::size_t>(n / 64, 1, static_cast<std::size_t>(threads < 1 ? 1 : threads)));
  // Sizes the new partner lists (a dropped list has fewer entries than it will have again).
  const std::size_t old_entries = std::max(partner.size(), entries_built_);

  // 0. The build positions, rounded to float; everything below that decides which pairs are
  //    listed uses them (qx, qy, qz), never the exact positions.
  bx.assign(p.x.begin(), p.x.end());
  by.assign(p.y.begin(), p.y.end());
  bz.assign(p.z.begin(), p.z.end());
  const float* __restrict qx = bx.data();
  const float* __restrict qy = by.data();
  const float* __restrict qz = bz.data();

  // 1. The previous entries in the current numbering: the list's own arrays, after a lean
  //    list dropped its idle entries (here, or in before_renumbering()), and renumbered in place
  //    (renumber()) when slots moved.
  if (lean && !renumbered && built_n_ != static_cast<std::size_t>(-1)) drop_idle_entries(p);
  if (renumbered) renumber(old_to_new, n);
  OldRows old;
  old.off = offset.data();
  old.partner = partner.data();
  old.xi = xi.data();
  old.flags = flags.data();
  old.rows = offset.empty() ? 0 : offset.size() - 1;

  // 2. Cell grid over the particles' bounding box, cell edge >= largest cutoff.
  double rmax = 0.0;
  double lo[3] = {std::numeric_limits<double>::max(), std::numeric_limits<double>::max(),
                  std::numeric_limits<double>::max()};
  double hi[3] = {-lo[0], -lo[1], -lo[2]};
  for (std::size_t i = 0; i < n; ++i) {
    rmax = std::max(rmax, p.radius[i]);
    const double x = qx[i], y = qy[i], z = qz[i];
    lo[0] = std::min(lo[0], x), hi[0] = std::max(hi[0], x);
    lo[1] = std::min(lo[1], y), hi[1] = std::max(hi[1], y);
    lo[2] = std::min(lo[2], z), hi[2] = std::max(hi[2], z);
  }
  const double cut_extra = range + skin;
  const double cell = std::max(2.0 * rmax + cut_extra, 1e-12);
  long nc[3] = {1, 1, 1};
  if (n > 0) {
    for (int d = 0; d < 3; ++d) {
      const double ext = hi[d] - lo[d];
      nc[d] = std::clamp(static_cast<long>(ext / cell), 1L, 1L << 20);
    }
    // Keep the grid size bounded (a runaway particle must not allocate a huge grid).
    while (static_cast<double>(nc[0]) * nc[1] * nc[2] > 8.0 * static_cast<double>(n) + 64) {
      for (int d = 0; d < 3; ++d) nc[d] = std::max(1L, nc[d] / 2);
    }
  }
  const double inv[3] = {nc[0] / std::max(hi[0] - lo[0], 1e-300),
                         nc[1] / std::max(hi[1] - lo[1], 1e-300),
                         nc[2] / std::max(hi[2] - lo[2], 1e-300)};
  auto cell_coord = [&](double v, int d) {
    return std::clamp(static_cast<long>((v - lo[d]) * inv[d]), 0L, nc[d] - 1);
  };
  const std::size_t ncell = static_cast<std::size_t>(nc[0] * nc[1] * nc[2]);
  cell_start_.assign(ncell + 1, 0);
  {
    std::vector<std::uint32_t> cell_of(n);
    for (std::size_t i = 0; i < n; ++i) {
      const long c =
          (cell_coord(qz[i], 2) * nc[1] + cell_coord(qy[i], 1)) * nc[0] + cell_coord(qx[i], 0);
      cell_of[i] = static_cast<std::uint32_t>(c);
      ++cell_start_[c + 1];
    }
    for (std::size_t c = 0; c < ncell; ++c) cell_start_[c + 1] += cell_start_[c];
    cell_items_.resize(n);
    std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
    for (std::size_t i = 0; i < n; ++i)
      cell_items_[fill[cell_of[i]]++] = static_cast<std::uint32_t>(i);
  }

  // 3. New rows: (a) the partners of every row, chunks of rows in parallel; (b) exact-size
  //    arrays, each row merged with its old state. The list does not depend on the chunking.
  const std::vector<std::size_t> bounds = even_split(n, chunks);
  std::vector<std::uint32_t> new_offset(n + 1, 0);
  std::vector<std::vector<std::uint32_t>> found(static_cast<std::size_t>(chunks));
  // Reserved here, not in the workers: their arenas would keep the freed pages.
  for (std::size_t u = 0; u < found.size(); ++u) {
    // A lean list's first chunk reserves room for all the rows: the others are appended to it
    // (pages not yet written cost no memory).
    const double share = lean && u == 0 ? 1.0
                                        : static_cast<double>(bounds[u + 1] - bounds[u]) /
                                              static_cast<double>(std::max<std::size_t>(n, 1));
    found[u].reserve(static_cast<std::size_t>(1.1 * static_cast<double>(old_entries) * share + 64));
  }
  ThreadTeam::shared().run(chunks, [&](int t) {
    const auto u = static_cast<std::size_t>(t);
    std::vector<std::uint32_t>& out = found[u];
    std::vector<std::uint32_t> row;
    for (std::size_t i = bounds[u]; i < bounds[u + 1]; ++i) {
      row.clear();
      const long cx = cell_coord(qx[i], 0), cy = cell_coord(qy[i], 1), cz = cell_coord(qz[i], 2);
      const double xi_ = qx[i], yi = qy[i], zi = qz[i];
      for (long z = std::max(0L, cz - 1); z <= std::min(nc[2] - 1, cz + 1); ++z)
        for (long y = std::max(0L, cy - 1); y <= std::min(nc[1] - 1, cy + 1); ++y)
          for (long x = std::max(0L, cx - 1); x <= std::min(nc[0] - 1, cx + 1); ++x) {
            const std::size_t c = static_cast<std::size_t>((z * nc[1] + y) * nc[0] + x);
            for (std::uint32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
              const std::uint32_t j = cell_items_[k];
              if (j <= i) continue;
              const double dx = qx[j] - xi_, dy = qy[j] - yi, dz = qz[j] - zi;
              const double rc = p.radius[i] + p.radius[j] + cut_extra;
              if (dx * dx + dy * dy + dz * dz < rc * rc) row.push_back(j);
            }
          }
      std::sort(row.begin(), row.end());
      out.insert(out.end(), row.begin(), row.end());
      new_offset[i + 1] = static_cast<std::uint32_t>(row.size());
    }
  });
  for (std::size_t i = 0; i < n; ++i) new_offset[i + 1] += new_offset[i];
  // Peak memory: the cell grid and the per-chunk partner lists are released before the pair
  // state arrays are allocated (a first build then peaks at the final size).
  std::vector<std::uint32_t>().swap(cell_start_);
  std::vector<std::uint32_t>().swap(cell_items_);
  std::vector<std::uint32_t> new_partner;
  if (lean) {  // the first chunk's list, the others appended one by one and freed
    new_partner = std::move(found[0]);
    for (std::size_t u = 1; u < found.size(); ++u) {
      new_partner.insert(new_partner.end(), found[u].begin(), found[u].end());
      std::vector<std::uint32_t>().swap(found[u]);
    }
  } else {
    new_partner.resize(new_offset[n]);
    ThreadTeam::shared().run(chunks, [&](int t) {
      const auto u = static_cast<std::size_t>(t);
      std::copy(found[u].begin(), found[u].end(),
                new_partner.begin() + static_cast<std::ptrdiff_t>(new_offset[bounds[u]]));
      std::vector<std::uint32_t>().swap(found[u]);
    });
  }
  if (lean) release_free_memory();  // the grid, the chunks' lists and earlier temporaries
  // Each new row merged with its old state: rows of a chunk, or (lean) all rows in one pass that
  // appends to arrays not yet written and gives the old arrays' pages back behind it.
  std::vector<Vec3> new_xi;
  std::vector<std::uint8_t> new_flags;
  if (lean) {
    new_xi.reserve(new_offset[n]);
    new_flags.reserve(new_offset[n]);
  } else {
    new_xi.resize(new_offset[n]);
    new_flags.resize(new_offset[n]);
  }
  std::vector<BuildCounts> counts(static_cast<std::size_t>(chunks));
  auto merge_rows = [&](std::size_t i0, std::size_t i1, BuildCounts& cnt, auto&& put,
                        auto&& passed) {
    for (std::size_t i = i0; i < i1; ++i) {
      std::uint32_t q = new_offset[i];
      const std::uint32_t q1 = new_offset[i + 1];
      std::uint32_t o = 0, o1 = 0;
      if (i < old.rows) o = old.off[i], o1 = old.off[i + 1];
      for (; q < q1; ++q) {
        const std::uint32_t j = new_partner[q];
        while (o < o1 && old.partner[o] < j) {
          if (old.flags[o] & persistent_flags) ++cnt.lost;
          ++o;
        }
        if (o < o1 && old.partner[o] == j) {
          put(q, old.xi[o], old.flags[o]);
          ++o;
        } else {
          put(q, Vec3{}, std::uint8_t{0});
          if (!first && touching_now(p, i, j)) ++cnt.missed;
        }
      }
      for (; o < o1; ++o)
        if (old.flags[o] & persistent_flags) ++cnt.lost;
      passed(i, o1);
    }
  };
  if (lean) {
    std::size_t released = 0, released_rows = 0;
    merge_rows(
        0, n, counts[0],
        [&](std::uint32_t, const Vec3& x, std::uint8_t f) {
          new_xi.push_back(x);
          new_flags.push_back(f);
        },
        [&](std::size_t row, std::uint32_t done) {
          if (done < released + (1u << 14)) return;
          release_pages(old.partner + released, old.partner + done);
          release_pages(old.xi + released, old.xi + done);
          release_pages(old.flags + released, old.flags + done);
          release_pages(old.off + released_rows, old.off + row);
          released = done;
          released_rows = row;
        });
  } else {
    ThreadTeam::shared().run(chunks, [&](int t) {
      const auto u = static_cast<std::size_t>(t);
      merge_rows(
          bounds[u], bounds[u + 1], counts[u],
          [&](std::uint32_t q, const Vec3& x, std::uint8_t f) {
            new_xi[q] = x;
            new_flags[q] = f;
          },
          [](std::size_t, std::uint32_t) {});
    });
  }
  for (std::size_t i = n; i < old.rows; ++i)  // rows of particles that are gone
    for (std::uint32_t o = old.off[i]; o < old.off[i + 1]; ++o)
      if (old.flags[o] & persistent_flags) ++stats.lost_states;
  for (const BuildCounts& c : counts) {
    stats.missed_contacts += c.missed;
    stats.lost_states += c.lost;
  }
  offset = std::move(new_offset);
  partner = std::move(new_partner);
  xi = std::move(new_xi);
  flags = std::move(new_flags);
  old = OldRows{};

  // 4. Sphere-wall entries, merged with the old ones (sorted by particle, then wall).
  std::vector<std::uint32_t> nwp;
  std::vector<std::uint8_t> nwi, nwf;
  std::vector<Vec3> nwx;
  const std::size_t nw_guess = wall_particle.size() + wall_particle.size() / 8 + 16;
  nwp.reserve(nw_guess);
  nwi.reserve(nw_guess);
  nwf.reserve(nw_guess);
  nwx.reserve(nw_guess);
  const std::size_t n_old_w = wall_particle.size();
  auto old_key = [&](std::size_t e) { return pair_key(wall_particle[e], wall_index[e]); };
  std::size_t ow = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3 pos{qx[i], qy[i], qz[i]};
    for (std::size_t w = 0; w < walls.size(); ++w) {
      if (walls[w].distance(pos) >= p.radius[i] + cut_extra) continue;
      const std::uint64_t key =
          pair_key(static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(w));
      while (ow < n_old_w && old_key(ow) < key) ++ow;
      nwp.push_back(static_cast<std::uint32_t>(i));
      nwi.push_back(static_cast<std::uint8_t>(w));
      if (ow < n_old_w && old_key(ow) == key) {
        nwx.push_back(wall_xi[ow]);
        nwf.push_back(wall_flags[ow]);
        ++ow;
      } else {
        nwx.push_back(Vec3{});
        nwf.push_back(0);
      }
    }
  }
  wall_particle = std::move(nwp);
  wall_index = std::move(nwi);
  wall_xi = std::move(nwx);
  wall_flags = std::move(nwf);

  if (lean) release_free_memory();  // the old arrays and the caller's temporaries (a re-sort's)
  built_n_ = n;
  entries_built_ = partner.size();
  ++generation_;
  ++stats.builds;
}

std::vector<NeighborList::PairRecord> NeighborList::pair_records() const {
  std::vector<PairRecord> out;
  const std::size_t rows = offset.empty() ? 0 : offset.size() - 1;
  for (std::size_t i = 0; i < rows; ++i)
    for (std::uint32_t e = offset[i]; e < offset[i + 1]; ++e)
      if (flags[e] != 0 || !(xi[e] == Vec3{}))
        out.push_back({static_cast<std::uint32_t>(i), partner[e], xi[e], flags[e]});
  return out;
}

std::vector<NeighborList::PairRecord> NeighborList::wall_records() const {
  std::vector<PairRecord> out;
  for (std::size_t e = 0; e < wall_particle.size(); ++e)
    if (wall_flags[e] != 0 || !(wall_xi[e] == Vec3{}))
      out.push_back({wall_particle[e], wall_index[e], wall_xi[e], wall_flags[e]});
  return out;
}

void NeighborList::restore(const Particles& p, std::span<const Wall> walls,
                           std::span<const double> bx_, std::span<const double> by_,
                           std::span<const double> bz_, std::span<const PairRecord> pairs,
                           std::span<const PairRecord> wall_pairs) {
  // build() reads the positions and radii only: a copy of those, not of every particle array
  // (at 10^6 spheres 120 B per particle less at the peak of a resume).
  Particles at_build;
  at_build.radius = p.radius;
  at_build.x.assign(bx_.begin(), bx_.end());
  at_build.y.assign(by_.begin(), by_.end());
  at_build.z.assign(bz_.begin(), bz_.end());
  const NeighborStats saved = stats;
  offset.clear();
  partner.clear();
  xi.clear();
  flags.clear();
  wall_particle.clear();
  wall_index.clear();
  wall_xi.clear();
  wall_flags.clear();
  built_n_ = static_cast<std::size_t>(-1);
  build(at_build, walls);
  stats = saved;
  for (const PairRecord& r : pairs) {
    if (r.i + 1 >= offset.size()) continue;
    const auto* b = partner.data() + offset[r.i];
    const auto* e = partner.data() + offset[r.i + 1];
    const auto* it = std::lower_bound(b, e, r.j);
    if (it == e || *it != r.j) {
      ++stats.lost_states;
      continue;
    }
    const std::size_t k = static_cast<std::size_t>(it - partner.data());
    xi[k] = r.xi;
    flags[k] = r.flags;
  }
  std::size_t k = 0;
  for (const PairRecord& r : wall_pairs) {
    while (k < wall_particle.size() &&
           (wall_particle[k] < r.i || (wall_particle[k] == r.i && wall_index[k] < r.j)))
      ++k;
    if (k < wall_particle.size() && wall_particle[k] == r.i && wall_index[k] == r.j) {
      wall_xi[k] = r.xi;
      wall_flags[k] = r.flags;
    } else {
      ++stats.lost_states;
    }
  }
}

}  // namespace tiltdem
