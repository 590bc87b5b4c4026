#include "neighbor/neighbor_list.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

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
/// flags) sorted by partner. Either the list's own arrays (no renumbering) or a remapped copy.
struct OldRows {
  const std::uint32_t* off = nullptr;
  const std::uint32_t* partner = nullptr;
  const Vec3* xi = nullptr;
  const std::uint8_t* flags = nullptr;
  std::size_t rows = 0;
  std::vector<std::uint32_t> own_off, own_partner;
  std::vector<Vec3> own_xi;
  std::vector<std::uint8_t> own_flags;
};

/// Counters of one chunk of rows.
struct BuildCounts {
  std::uint64_t missed = 0, lost = 0;
};

}  // namespace

void NeighborList::build(const Particles& p, std::span<const Wall> walls,
                         std::span<const std::uint32_t> old_to_new) {
  const std::size_t n = p.size();
  const bool first = built_n_ == static_cast<std::size_t>(-1) && offset.empty();
  const bool renumbered = !old_to_new.empty();
  const int chunks = static_cast<int>(
      std::clamp<std::size_t>(n / 64, 1, static_cast<std::size_t>(threads < 1 ? 1 : threads)));

  // 0. The build positions, rounded to float; everything below that decides which pairs are
  //    listed uses them (qx, qy, qz), never the exact positions.
  bx.assign(p.x.begin(), p.x.end());
  by.assign(p.y.begin(), p.y.end());
  bz.assign(p.z.begin(), p.z.end());
  const float* __restrict qx = bx.data();
  const float* __restrict qy = by.data();
  const float* __restrict qz = bz.data();

  // 1. The previous entries in the current numbering. Without renumbering the arrays are used
  //    in place; otherwise they are remapped (pairs seen from the other side flip xi) into rows
  //    of the new numbering, and the originals released before the new list is allocated.
  OldRows old;
  if (!renumbered) {
    old.off = offset.data();
    old.partner = partner.data();
    old.xi = xi.data();
    old.flags = flags.data();
    old.rows = offset.empty() ? 0 : offset.size() - 1;
  } else {
    const std::size_t old_rows = offset.empty() ? 0 : offset.size() - 1;
    old.own_off.assign(n + 1, 0);
    auto mapped = [&](std::size_t i, std::uint32_t e, std::uint32_t& a, std::uint32_t& b) {
      a = old_to_new[i];
      b = old_to_new[partner[e]];
      return a != removed_slot && b != removed_slot;
    };
    for (std::size_t i = 0; i < old_rows; ++i)
      for (std::uint32_t e = offset[i]; e < offset[i + 1]; ++e) {
        std::uint32_t a, b;
        if (mapped(i, e, a, b)) ++old.own_off[std::min(a, b) + 1];
      }
    for (std::size_t i = 0; i < n; ++i) old.own_off[i + 1] += old.own_off[i];
    const std::size_t m = old.own_off[n];
    old.own_partner.resize(m);
    old.own_xi.resize(m);
    old.own_flags.resize(m);
    std::vector<std::uint32_t> fill(old.own_off.begin(), old.own_off.end() - 1);
    for (std::size_t i = 0; i < old_rows; ++i)
      for (std::uint32_t e = offset[i]; e < offset[i + 1]; ++e) {
        std::uint32_t a, b;
        if (!mapped(i, e, a, b)) continue;
        Vec3 st = xi[e];
        if (a > b) {  // the pair is seen from the other side: n and v_t flip, so does xi
          std::swap(a, b);
          st = Vec3{} - st;  // = -st, but a zero state stays +0 (what a checkpoint restores)
        }
        const std::uint32_t k = fill[a]++;
        old.own_partner[k] = b;
        old.own_xi[k] = st;
        old.own_flags[k] = flags[e];
      }
    // Sort each row by partner (rows are short: insertion sort).
    for (std::size_t i = 0; i < n; ++i)
      for (std::uint32_t k = old.own_off[i] + 1; k < old.own_off[i + 1]; ++k)
        for (std::uint32_t q = k; q > old.own_off[i] && old.own_partner[q - 1] > old.own_partner[q];
             --q) {
          std::swap(old.own_partner[q - 1], old.own_partner[q]);
          std::swap(old.own_xi[q - 1], old.own_xi[q]);
          std::swap(old.own_flags[q - 1], old.own_flags[q]);
        }
    std::vector<std::uint32_t>().swap(offset);
    std::vector<std::uint32_t>().swap(partner);
    std::vector<Vec3>().swap(xi);
    std::vector<std::uint8_t>().swap(flags);
    old.off = old.own_off.data();
    old.partner = old.own_partner.data();
    old.xi = old.own_xi.data();
    old.flags = old.own_flags.data();
    old.rows = n;
  }

  // Old wall entries, sorted by (particle, wall) in the current numbering.
  struct OldWall {
    std::uint64_t key;
    Vec3 xi;
    std::uint8_t flags;
  };
  std::vector<OldWall> old_w;
  old_w.reserve(wall_particle.size());
  for (std::size_t e = 0; e < wall_particle.size(); ++e) {
    std::uint32_t a = wall_particle[e];
    if (renumbered) {
      a = old_to_new[a];
      if (a == removed_slot) continue;
    }
    old_w.push_back({pair_key(a, wall_index[e]), wall_xi[e], wall_flags[e]});
  }
  if (renumbered)
    std::sort(old_w.begin(), old_w.end(),
              [](const OldWall& u, const OldWall& v) { return u.key < v.key; });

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
  ThreadTeam::shared().run(chunks, [&](int t) {
    const auto u = static_cast<std::size_t>(t);
    std::vector<std::uint32_t>& out = found[u];
    out.reserve(static_cast<std::size_t>(
        1.1 * static_cast<double>(partner.size() + (renumbered ? old.own_partner.size() : 0)) *
            static_cast<double>(bounds[u + 1] - bounds[u]) /
            static_cast<double>(std::max<std::size_t>(n, 1)) +
        64));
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
  std::vector<std::uint32_t> new_partner(new_offset[n]);
  ThreadTeam::shared().run(chunks, [&](int t) {
    const auto u = static_cast<std::size_t>(t);
    std::copy(found[u].begin(), found[u].end(),
              new_partner.begin() + static_cast<std::ptrdiff_t>(new_offset[bounds[u]]));
    std::vector<std::uint32_t>().swap(found[u]);
  });
  std::vector<Vec3> new_xi(new_offset[n]);
  std::vector<std::uint8_t> new_flags(new_offset[n]);
  std::vector<BuildCounts> counts(static_cast<std::size_t>(chunks));
  ThreadTeam::shared().run(chunks, [&](int t) {
    const auto u = static_cast<std::size_t>(t);
    BuildCounts& cnt = counts[u];
    for (std::size_t i = bounds[u]; i < bounds[u + 1]; ++i) {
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
          new_xi[q] = old.xi[o];
          new_flags[q] = old.flags[o];
          ++o;
        } else {
          new_xi[q] = Vec3{};
          new_flags[q] = 0;
          if (!first) {
            const double dx = p.x[j] - p.x[i], dy = p.y[j] - p.y[i], dz = p.z[j] - p.z[i];
            const double rc = p.radius[i] + p.radius[j];
            if (dx * dx + dy * dy + dz * dz < rc * rc) ++cnt.missed;
          }
        }
      }
      for (; o < o1; ++o)
        if (old.flags[o] & persistent_flags) ++cnt.lost;
    }
  });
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

  // 4. Sphere-wall entries.
  std::vector<std::uint32_t> nwp;
  std::vector<std::uint8_t> nwi, nwf;
  std::vector<Vec3> nwx;
  std::size_t ow = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3 pos{qx[i], qy[i], qz[i]};
    for (std::size_t w = 0; w < walls.size(); ++w) {
      if (walls[w].distance(pos) >= p.radius[i] + cut_extra) continue;
      const std::uint64_t key =
          pair_key(static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(w));
      while (ow < old_w.size() && old_w[ow].key < key) ++ow;
      nwp.push_back(static_cast<std::uint32_t>(i));
      nwi.push_back(static_cast<std::uint8_t>(w));
      if (ow < old_w.size() && old_w[ow].key == key) {
        nwx.push_back(old_w[ow].xi);
        nwf.push_back(old_w[ow].flags);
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

  built_n_ = n;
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
  Particles at_build = p;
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
