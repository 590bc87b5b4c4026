#pragma once
/// \file The force loops, written once and instantiated per pair law (contact/laws.hpp).
///
/// Sphere-sphere pairs come from the half neighbour list; each pair is evaluated once and its
/// force applied to both particles (Newton 3). The accumulation order is fixed by the list and is
/// the same for any number of threads, so results are bitwise independent of the thread count:
///
///  - serial order (one thread): rows i in slot order; the force of entry (i, j) is subtracted
///    from j's accumulator as it is evaluated ("scatter"), i's own row is summed in a local and
///    added after the row. For particle k this sums: the contributions of the rows i < k in
///    increasing i, then its own row, then its walls (in wall-list order);
///  - threaded: rows are split into contiguous chunks (ForcePartition, rebuilt after every
///    neighbour build). A particle that receives a contribution from a row of an earlier chunk is
///    a "band" particle: the contributions of the first chunk that has it as a partner are
///    summed in place (ForcePartition::first: those rows come first in row order, so this is the
///    serial sum's beginning), every later one is stored per entry ("deferred"), and after a
///    barrier the gather continues that sum with the stored ones in row order, then its own row
///    sum — the serial order again. All other contributions scatter directly, since they come
///    from the thread's own rows only.
///
/// Walls and the second half kick of velocity Verlet are done per particle as soon as its pair
/// force is complete (right after its row, or after the gather for band particles): rows k > i
/// never read particle i (their partners are > k), so this is the serial result.
/// Docs: docs/performance.md.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <memory>
#include <type_traits>
#include <utility>
#include <vector>

#include "contact/batch_laws.hpp"
#include "contact/cohesion.hpp"
#include "contact/laws.hpp"
#include "core/parallel.hpp"
#include "core/thread_team.hpp"
#include "engine/batch_fill.hpp"
#include "engine/system.hpp"

// flatten inlines the whole law into the loops (the speed of the scalar path). Sanitizer builds
// leave inlining to the compiler: instrumented, flattened loops of every law take minutes to
// compile, and the arithmetic is the same either way (-ffp-contract=off).
#ifdef TILTDEM_SANITIZED
#define TILTDEM_FLATTEN
#else
#define TILTDEM_FLATTEN [[gnu::flatten]]
#endif

namespace tiltdem {

namespace detail {

/// Contact counts of one chunk; summed in chunk order (integers and max: exact).
struct ChunkStats {
  std::uint64_t touching = 0, sliding = 0, bridges = 0, bonds = 0, active = 0, wall_touching = 0;
  double max_overlap = 0.0;
};

/// Second half kick of velocity Verlet, done inside the force loop when `on`. With `freeze`,
/// the tangential springs of pairs that touch after the evaluation keep their previous value
/// (System::compute_forces_frozen: forces of the current state, no step taken).
struct KickParams {
  bool on = false;
  double h = 0.0;  // dt / 2
  Vec3 g{};
  bool freeze = false;
  bool zeroed = false;  // the force and torque arrays are zero already (System::step's drift)
  bool records_fresh = false;  // part.posr/kinr hold this state (System::step's drift wrote them)
  // The next step's first kick and drift of particles [a, b), called by the batched loop for
  // runs of finished rows right after their second kick (their data are then in cache; no later
  // row of a half list reads them, nor does another chunk's row: those read band particles
  // only), and, with chunks, by phase B for the particles it kicked. `slot`: the chunk (phase
  // A) or the piece (phase B), distinct among the calls that run at the same time. The scalar
  // loop does not call it (System::step, next_is_step, counts the particles it got: all or
  // none). The same operations as the drift pass of the next step: the same bits. The batched
  // loop leaves the rows' second half kick to it (kick_twice: that kick, then the next step's
  // first, in one pass over the particles; one thread, N = 16 000: the kick's own pass was 3 %
  // of the step); phase B kicks its particles itself (kick_twice false).
  void (*ahead)(void* ctx, std::size_t slot, std::uint32_t a, std::uint32_t b,
                bool kick_twice) = nullptr;
  void* ahead_ctx = nullptr;
};

/// Half kick of one particle: v += h (F/m + g), w += h T/I, with im = 1/m, ii = 1/I. The one
/// place of this arithmetic (System::step's first kick, kick_one, half_kick_range), so a
/// particle gets the same bits whichever loop kicks it.
[[gnu::always_inline]] inline void half_kick(double h, Vec3 g, double im, double ii, double& vx,
                                             double& vy, double& vz, double& wx, double& wy,
                                             double& wz, double fx, double fy, double fz, double tx,
                                             double ty, double tz) {
  vx += h * (fx * im + g.x);
  vy += h * (fy * im + g.y);
  vz += h * (fz * im + g.z);
  wx += h * tx * ii;
  wy += h * ty * ii;
  wz += h * tz * ii;
}

/// body(i, 1/m_i, 1/I_i) for i in [a, b): the stored inverses, or, where inv_mass is null
/// (Particles::computes_inverses), the ones computed as Particles::add stores them; one loop
/// each, so that both vectorize in the target clones that inline this.
template <class Body>
[[gnu::always_inline]] inline void for_each_inverse(std::size_t a, std::size_t b,
                                                    const double* __restrict inv_mass,
                                                    const double* __restrict inv_inertia,
                                                    const double* __restrict mass,
                                                    const double* __restrict radius, Body&& body) {
  if (inv_mass != nullptr) {
    for (std::size_t i = a; i < b; ++i) body(i, inv_mass[i], inv_inertia[i]);
  } else {
    for (std::size_t i = a; i < b; ++i)
      body(i, Particles::sphere_inv_mass(mass[i]),
           Particles::sphere_inv_inertia(mass[i], radius[i]));
  }
}

/// The arrays of the second half kick.
struct KickArrays {
  double *vx, *vy, *vz, *wx, *wy, *wz;
  const double *fx, *fy, *fz, *tx, *ty, *tz;
  const double *inv_mass, *inv_inertia;  // null: computed (Particles::computes_inverses)
  const double *mass, *radius;
};
inline KickArrays kick_arrays(Particles& p) {
  const bool stored = !p.computes_inverses();
  return {p.vx.data(),
          p.vy.data(),
          p.vz.data(),
          p.wx.data(),
          p.wy.data(),
          p.wz.data(),
          p.fx.data(),
          p.fy.data(),
          p.fz.data(),
          p.tx.data(),
          p.ty.data(),
          p.tz.data(),
          stored ? p.inv_mass.data() : nullptr,
          stored ? p.inv_inertia.data() : nullptr,
          p.mass.data(),
          p.radius.data()};
}
/// The second half kick of particles [a, b): PairLoop::kick_one's arithmetic, element-wise, on
/// vectors (engine/system.cpp; compiled for AVX-512, AVX2 and baseline x86-64).
void half_kick_range(std::size_t a, std::size_t b, double h, const Vec3& g, const KickArrays& k);

/// The force loop over rows [row0, row1) and their walls. `Parallel`: rows of one chunk of a
/// ForcePartition (contributions to band particles deferred, band particles' own sums, walls and
/// kicks left to `gather_band`).
template <class Law, bool Parallel>
struct PairLoop {
  const Law& law;
  const ContactParams cp;  // a copy: the compiler keeps it in registers
  Particles& p;
  NeighborList& nl;
  std::span<const Wall> walls;
  ForcePartition& part;
  KickParams kick;

  /// Pairs apart with no state are skipped when the law leaves them idle (capillary bridges that
  /// form on contact only: the pairs within the bridge range that have none). The test is
  /// d^2 > (R_i + R_j)^2 (1 + 1e-12): a skipped pair certainly has delta = R_i + R_j - d <= 0 in
  /// the law's own arithmetic, so skipping it changes no sum and no state (bitwise).
  static constexpr double apart_margin = 1.0 + 1e-12;
  bool skip_idle() const {
    if constexpr (Law::cohesion_type::beyond_contact) {
      return law.apart_without_state_is_idle();
    } else {
      return false;  // range 0: the range test already drops every pair apart
    }
  }
  /// The range test of both loops: the pair is beyond the law's reach (its state, if any, is then
  /// reset), or apart with no state and skipped (`idle` = skip_idle()). Bitwise operators: the
  /// batched fill appends without branches.
  static bool out_of_reach(double d2, double rsum, double range, std::uint8_t flags, bool idle) {
    const double reach = rsum + range;
    return (d2 >= reach * reach) | (idle & (flags == 0) & (d2 > rsum * rsum * apart_margin));
  }

  void zero(std::size_t a, std::size_t b) const {
    for (auto* v : {&p.fx, &p.fy, &p.fz, &p.tx, &p.ty, &p.tz})
      std::fill(v->begin() + static_cast<std::ptrdiff_t>(a),
                v->begin() + static_cast<std::ptrdiff_t>(b), 0.0);
  }

  /// Geometry of wall entry e (particle i) into `touch`; false when the wall is out of the law's
  /// range, the entry's contact and bridge then gone (its state reset).
  bool wall_touch(std::uint32_t e, std::uint32_t i, double range, Wall::Touch& touch) const {
    touch = walls[nl.wall_index[e]].contact(p.pos(i));
    if (touch.gap_distance < p.radius[i] + range) return true;
    if (nl.wall_flags[e]) {
      nl.wall_flags[e] = 0;
      nl.wall_xi[e] = Vec3{};
    }
    return false;
  }

  /// Wall entry e (particle i): the same laws with R_j -> infinity and m_eff = m_i.
  TILTDEM_FLATTEN [[gnu::noinline]] void wall(std::uint32_t e, std::uint32_t i,
                                              ChunkStats& st) const {
    Wall::Touch touch;
    if (!wall_touch(e, i, law.range(), touch)) return;
    const double ri = p.radius[i];
    PairKinematics k;
    k.n = touch.n;
    k.delta = ri - touch.gap_distance;
    k.m_eff = p.mass[i];
    k.vc = p.vel(i) + cross(ri * p.omega(i), k.n);
    k.r_i = ri;
    k.r_j = 0.0;
    k.r_h = 2.0 * ri;
    k.mu = cp.mu_wall;
    PairForce out;
    const Vec3 before = nl.wall_xi[e];
    const bool hit = law.evaluate(cp, k, nl.wall_xi[e], nl.wall_flags[e], out);
    if (kick.freeze && (nl.wall_flags[e] & pair_flag::touching)) nl.wall_xi[e] = before;
    if (!hit) return;
    st.wall_touching += (nl.wall_flags[e] & pair_flag::touching) != 0;
    st.max_overlap = std::max(st.max_overlap, k.delta);
    p.fx[i] += out.force.x, p.fy[i] += out.force.y, p.fz[i] += out.force.z;
    p.tx[i] += ri * out.arm.x, p.ty[i] += ri * out.arm.y, p.tz[i] += ri * out.arm.z;
  }

  /// Walls of particle i (wall cursor `w` at its first entry or beyond).
  void walls_of(std::uint32_t i, std::uint32_t& w, std::uint32_t wall_end, ChunkStats& st) const {
    const std::uint32_t* wp = nl.wall_particle.data();
    while (w < wall_end && wp[w] < i) ++w;
    for (; w < wall_end && wp[w] == i; ++w) wall(w, i, st);
  }
  /// Walls of particle i, then the kick.
  void finish(std::uint32_t i, std::uint32_t& w, std::uint32_t wall_end, ChunkStats& st) const {
    walls_of(i, w, wall_end, st);
    kick_one(i);
  }

  /// The second half kick of particle i (when on).
  void kick_one(std::uint32_t i) const {
    if (kick.on)
      half_kick(kick.h, kick.g, p.inverse_mass(i), p.inverse_inertia(i), p.vx[i], p.vy[i], p.vz[i],
                p.wx[i], p.wy[i], p.wz[i], p.fx[i], p.fy[i], p.fz[i], p.tx[i], p.ty[i], p.tz[i]);
  }

  // flatten: the law (evaluate, tangential force, hooks) is inlined into the loop.
  TILTDEM_FLATTEN void rows(std::uint32_t row0, std::uint32_t row1, std::uint32_t wall0,
                            std::uint32_t wall1, std::uint32_t band0, std::uint32_t band1,
                            std::uint32_t defer0, std::uint32_t kick0, std::uint32_t kick1,
                            ChunkStats& st) const {
    const double range = law.range();
    const bool idle = skip_idle();
    double* __restrict fx = p.fx.data();
    double* __restrict fy = p.fy.data();
    double* __restrict fz = p.fz.data();
    double* __restrict tx = p.tx.data();
    double* __restrict ty = p.ty.data();
    double* __restrict tz = p.tz.data();
    const double* __restrict px = p.x.data();
    const double* __restrict py = p.y.data();
    const double* __restrict pz = p.z.data();
    const double* __restrict vx = p.vx.data();
    const double* __restrict vy = p.vy.data();
    const double* __restrict vz = p.vz.data();
    const double* __restrict wx = p.wx.data();
    const double* __restrict wy = p.wy.data();
    const double* __restrict wz = p.wz.data();
    const double* __restrict rad = p.radius.data();
    const double* __restrict mass = p.mass.data();
    const std::uint32_t* __restrict partner = nl.partner.data();
    const std::uint32_t* __restrict offset = nl.offset.data();
    Vec3* __restrict hist = nl.xi.data();
    std::uint8_t* __restrict flg = nl.flags.data();
    [[maybe_unused]] const std::uint8_t* __restrict band = part.band.data();
    [[maybe_unused]] const std::uint32_t* __restrict band_list = part.band_list.data();
    [[maybe_unused]] const std::uint32_t* __restrict defer_slot = part.defer_slot.data();
    [[maybe_unused]] DeferredContribution* __restrict slots = part.slots.data();
    [[maybe_unused]] RowSum* __restrict first = part.first.data();
    std::uint32_t bc = band0, dc = defer0, w = wall0;

    std::uint64_t touching = 0, sliding = 0, bridges = 0, bonds = 0, active = 0;
    double max_overlap = 0.0;
    for (std::uint32_t i = row0; i < row1; ++i) {
      const double xi_ = px[i], yi = py[i], zi = pz[i], ri = rad[i], mi = mass[i];
      const Vec3 vi{vx[i], vy[i], vz[i]}, wi{wx[i], wy[i], wz[i]};
      double fxi = 0.0, fyi = 0.0, fzi = 0.0, txi = 0.0, tyi = 0.0, tzi = 0.0;
      const std::uint32_t e1 = offset[i + 1];
      for (std::uint32_t e = offset[i]; e < e1; ++e) {
        const std::uint32_t j = partner[e];
        const double dx = px[j] - xi_, dy = py[j] - yi, dz = pz[j] - zi;
        const double d2 = dx * dx + dy * dy + dz * dz;
        const double rj = rad[j];
        const double rsum = ri + rj;
        PairKinematics k;
        PairForce out;
        bool hit = false;
        if (out_of_reach(d2, rsum, range, flg[e], idle)) {
          if (flg[e]) {
            flg[e] = 0;  // out of range: contact and any bridge are gone
            hist[e] = Vec3{};
          }
        } else {
          const double d = std::sqrt(d2);
          const double inv_d = 1.0 / d;
          k.n = {dx * inv_d, dy * inv_d, dz * inv_d};
          k.delta = rsum - d;
          const double mj = mass[j];
          k.m_eff = mi * mj / (mi + mj);
          const Vec3 wsum = ri * wi + rj * Vec3{wx[j], wy[j], wz[j]};
          k.vc = (vi - Vec3{vx[j], vy[j], vz[j]}) + cross(wsum, k.n);
          k.r_i = ri;
          k.r_j = rj;
          k.r_h = 2.0 * ri * rj / rsum;
          k.mu = cp.mu;
          const Vec3 before = hist[e];
          hit = law.evaluate(cp, k, hist[e], flg[e], out);
          if (kick.freeze && (flg[e] & pair_flag::touching)) hist[e] = before;
        }
        if constexpr (Parallel) {
          if (band[j]) {
            const std::uint32_t slot = defer_slot[dc++];
            if (slot & ForcePartition::first_bit) {
              if (hit) {
                RowSum& q = first[slot & ~ForcePartition::first_bit];
                q.f[0] -= out.force.x, q.f[1] -= out.force.y, q.f[2] -= out.force.z;
                q.t[0] += rj * out.arm.x, q.t[1] += rj * out.arm.y, q.t[2] += rj * out.arm.z;
              }
            } else {
              DeferredContribution& s = slots[slot];
              s.active = hit;
              if (hit) {
                s.f[0] = out.force.x, s.f[1] = out.force.y, s.f[2] = out.force.z;
                s.t[0] = rj * out.arm.x, s.t[1] = rj * out.arm.y, s.t[2] = rj * out.arm.z;
              }
            }
            if (!hit) continue;
          }
        }
        if (!hit) continue;
        const std::uint8_t f = flg[e];
        touching += (f & pair_flag::touching) != 0;
        sliding += (f & pair_flag::sliding) != 0;
        bridges += (f & pair_flag::bridge) != 0;
        bonds += (f & pair_flag::bond) != 0;
        active += (f & (pair_flag::touching | pair_flag::bridge)) != 0;
        max_overlap = std::max(max_overlap, k.delta);
        fxi += out.force.x, fyi += out.force.y, fzi += out.force.z;
        txi += ri * out.arm.x, tyi += ri * out.arm.y, tzi += ri * out.arm.z;
        if constexpr (Parallel) {
          if (band[j]) continue;
        }
        fx[j] -= out.force.x, fy[j] -= out.force.y, fz[j] -= out.force.z;
        tx[j] += rj * out.arm.x, ty[j] += rj * out.arm.y, tz[j] += rj * out.arm.z;
      }
      if constexpr (Parallel) {
        if (bc < band1 && band_list[bc] == i) {
          part.own[bc++] = RowSum{{fxi, fyi, fzi}, {txi, tyi, tzi}};
          continue;  // walls and kick after the gather
        }
      }
      fx[i] += fxi, fy[i] += fyi, fz[i] += fzi;
      tx[i] += txi, ty[i] += tyi, tz[i] += tzi;
      walls_of(i, w, wall1, st);
      if (i >= kick0 && i < kick1) kick_one(i);  // (the others: gather_band)
    }
    st.touching += touching;
    st.sliding += sliding;
    st.bridges += bridges;
    st.bonds += bonds;
    st.active += active;
    st.max_overlap = std::max(st.max_overlap, max_overlap);
  }

  /// Indices of the lanes of a batch, and the own-row sums of its rows.
  static constexpr std::size_t batch_rows = 256;  // rows per batch at most
  struct LaneIndex {
    // (+ 8: the SIMD range test stores whole vectors past the last lane)
    std::uint32_t e[batch::PairBatch::capacity + 8];  // entry
    std::uint32_t j[batch::PairBatch::capacity + 8];  // partner
    std::uint32_t r[batch::PairBatch::capacity + 8];  // row, relative to the batch's first row
    std::uint32_t slot[batch::PairBatch::capacity];   // deferred slot or none (Parallel)
    std::uint32_t row_of[batch::PairBatch::capacity + 16];  // fill: row of each entry
    RowSum acc[batch_rows + 1];                             // own-row sums
  };
  static constexpr std::uint32_t no_slot = ~std::uint32_t{0};
  static constexpr std::uint32_t row_span = 16;  // places of LaneIndex::row_of one row writes
  /// Where stage 1 resumes: row i, entry e, deferred-entry cursor dc.
  struct FillCursor {
    std::uint32_t i, e, dc;
  };

  /// Stage 1: the in-range entries from `cur` on into the batch, until it is full, holds
  /// batch_rows rows, or the rows end (out-of-range entries are reset here). Returns the number
  /// of lanes; rows [row_base, cur.i) are complete afterwards, row cur.i may be partly in.
  /// Two passes: (a) the range test, appending without branches; (b) the lane data.
  std::size_t fill(FillCursor& cur, std::uint32_t row1, batch::PairBatch& b, LaneIndex& li) const {
    constexpr std::size_t cap = batch::PairBatch::capacity;
    const double range = law.range();
    const bool idle = skip_idle();
    const double* __restrict px = p.x.data();
    const double* __restrict py = p.y.data();
    const double* __restrict pz = p.z.data();
    const double* __restrict rad = p.radius.data();
    const std::uint32_t* __restrict partner = nl.partner.data();
    const std::uint32_t* __restrict offset = nl.offset.data();
    Vec3* __restrict hist = nl.xi.data();
    std::uint8_t* __restrict flg = nl.flags.data();
    [[maybe_unused]] const std::uint8_t* __restrict band = part.band.data();
    [[maybe_unused]] const std::uint32_t* __restrict defer_slot = part.defer_slot.data();
    [[maybe_unused]] DeferredContribution* __restrict slots = part.slots.data();
    std::size_t c = 0;
    const std::uint32_t base = cur.i, e0 = cur.e;
    std::uint32_t i = cur.i, dc = cur.dc;
    // (a) The rows: whole rows while their entries fit the batch; a row longer than the batch
    // alone is cut (its next `cap` entries).
    while (i < row1 && i - base < batch_rows && offset[i + 1] - e0 <= cap) ++i;
    const bool cut = i == base;
    const std::uint32_t e1 = cut ? e0 + static_cast<std::uint32_t>(cap) : offset[i];
    // The range test of entry e (row base + r, whose centre and radius are given), appended at
    // lane c without a branch.
    // `with_slots` (Parallel): the deferred slots of band partners are handled here, entry by
    // entry (otherwise by the merge below).
    // `rec`: the partner's position and radius from the records instead of the arrays (the same
    // values; with threads, the partner may be another core's band particle, whose records this
    // core reads anyway, and a line of the arrays read here would cost that core an
    // invalidation when it drifts the particle).
    const auto test = [&](std::uint32_t e, std::uint32_t r, double xi_, double yi, double zi,
                          double ri, bool with_slots, const PosR* rec) {
      const std::uint32_t j = partner[e];
      double xj, yj, zj, rj;
      if (rec != nullptr) {
        xj = rec[j].x, yj = rec[j].y, zj = rec[j].z, rj = rec[j].r;
      } else {
        xj = px[j], yj = py[j], zj = pz[j], rj = rad[j];
      }
      const double dx = xj - xi_, dy = yj - yi, dz = zj - zi;
      const double d2 = dx * dx + dy * dy + dz * dz;
      const double rsum = ri + rj;
      const std::uint8_t f = flg[e];
      const Vec3 h = hist[e];
      const bool out = out_of_reach(d2, rsum, range, f, idle);
      std::uint32_t slot = no_slot;
      if constexpr (Parallel) {
        if (with_slots && band[j]) slot = defer_slot[dc++];
      }
      // One branch, almost never taken: a contact or bridge that ends here. (The empty asm keeps
      // GCC from splitting the `&` into a branch on f != 0 first, which would go both ways at
      // random: most entries in reach touch, the others have no state.)
      unsigned ends = static_cast<unsigned>(out) & static_cast<unsigned>(f != 0);
      asm("" : "+r"(ends));
      if (__builtin_expect(ends, 0)) {
        flg[e] = 0;  // out of range: contact and any bridge are gone
        hist[e] = Vec3{};
      }
      if constexpr (Parallel) {
        if (out & ((slot & ForcePartition::first_bit) == 0)) slots[slot].active = 0;
      }
      li.e[c] = e, li.j[c] = j, li.r[c] = r;
      if constexpr (Parallel) li.slot[c] = slot;
      b.dx[c] = dx, b.dy[c] = dy, b.dz[c] = dz;
      // The spring and flags too, in the same pass (a lane that is not kept is overwritten by the
      // next; the reset above only happens to such a lane).
      b.xix[c] = h.x, b.xiy[c] = h.y, b.xiz[c] = h.z;
      b.flags[c] = f;
      c += !out;
    };
    bool tested = false;
#ifdef TILTDEM_BATCH_FILL_AVX512
    if (part.records) {
      // 8 entries at a time (engine/batch_fill.hpp), which need the row of each entry: row r
      // writes its index over `row_span` places from its first entry on, and the next row
      // overwrites the excess (a row longer than row_span gets a loop). The last ne % 8 entries
      // one by one.
      if (cut) {
        std::fill_n(li.row_of, cap, 0u);
      } else {
        static_assert(row_span == 16);  // one 64-byte store per row
        batch_fill::row_index(offset, base, i, e0, li.row_of);
      }
      const std::uint32_t ne = e1 - e0, n8 = ne & ~7u;
      const batch_fill::Entries in{part.posr.data(), partner + e0, li.row_of, flg + e0,
                                   hist + e0,        base,         e0,        range,
                                   apart_margin,     idle};
      const batch_fill::Lanes lanes{li.e, li.j,  li.r,  b.dx,  b.dy,
                                    b.dz, b.xix, b.xiy, b.xiz, b.flags};
      c = batch_fill::test8(in, n8, lanes, c);
      for (std::uint32_t k = n8; k < ne; ++k) {
        const std::uint32_t r = li.row_of[k], ii = base + r;
        test(e0 + k, r, px[ii], py[ii], pz[ii], rad[ii], false, part.posr.data());
      }
      if constexpr (Parallel) {
        // The entries of [e0, e1) with a band partner (defer_entry, in entry order) meet the
        // in-range lanes (in entry order too): a lane gets its slot, an entry out of range marks
        // its slot inactive. Most batches have none (they lie along the chunk boundaries).
        const std::uint32_t* __restrict de = part.defer_entry.data();
        const auto nd = static_cast<std::uint32_t>(part.defer_entry.size());
        if (dc < nd && de[dc] < e1) std::fill_n(li.slot, c, no_slot);
        std::size_t lane = 0;
        for (; dc < nd && de[dc] < e1; ++dc) {
          while (lane < c && li.e[lane] < de[dc]) ++lane;
          if (lane < c && li.e[lane] == de[dc]) {
            li.slot[lane] = defer_slot[dc];
          } else if ((defer_slot[dc] & ForcePartition::first_bit) == 0) {
            slots[defer_slot[dc]].active = 0;
          }
        }
      }
      tested = true;
    }
#endif
    if (!tested) {
      for (std::uint32_t ii = base; ii < (cut ? base + 1 : i); ++ii) {
        const double xi_ = px[ii], yi = py[ii], zi = pz[ii], ri = rad[ii];
        const std::uint32_t eb = std::max(offset[ii], e0), ee = std::min(offset[ii + 1], e1);
        for (std::uint32_t e = eb; e < ee; ++e) test(e, ii - base, xi_, yi, zi, ri, true, nullptr);
      }
    }
    cur = {i, e1, dc};
    // (b) Lane data.
    const double* __restrict vx = p.vx.data();
    const double* __restrict vy = p.vy.data();
    const double* __restrict vz = p.vz.data();
    const double* __restrict wx = p.wx.data();
    const double* __restrict wy = p.wy.data();
    const double* __restrict wz = p.wz.data();
    const double* __restrict mass = p.mass.data();
    std::size_t c8 = 0;  // lanes [0, c8) from the records, 8 at a time
#ifdef TILTDEM_BATCH_FILL_AVX512
    if (part.records) {
      c8 = c & ~std::size_t{7};
      const batch_fill::LaneData out{b.ri,  b.rj,  b.mi,  b.mj,  b.dvx,
                                     b.dvy, b.dvz, b.wsx, b.wsy, b.wsz};
      batch_fill::lane_data8(part.kinr.data(), base, li.r, li.j, c8, out);
    }
#endif
    // The other lanes one by one, given the partner's values: with the records (the last c % 8
    // lanes) from its record, as in the range test, otherwise from the arrays.
    const auto lane = [&](std::size_t k, std::uint32_t ii, double vxj, double vyj, double vzj,
                          double mj, double wxj, double wyj, double wzj, double rj) {
      const double ri = rad[ii];
      b.ri[k] = ri, b.rj[k] = rj, b.mi[k] = mass[ii], b.mj[k] = mj;
      b.dvx[k] = vx[ii] - vxj, b.dvy[k] = vy[ii] - vyj, b.dvz[k] = vz[ii] - vzj;
      // R_i w_i + R_j w_j, as the scalar `ri * wi + rj * wj`
      b.wsx[k] = ri * wx[ii] + rj * wxj;
      b.wsy[k] = ri * wy[ii] + rj * wyj;
      b.wsz[k] = ri * wz[ii] + rj * wzj;
    };
    if (part.records) {
      for (std::size_t k = c8; k < c; ++k) {
        const KinR& q = part.kinr[li.j[k]];
        lane(k, base + li.r[k], q.vx, q.vy, q.vz, q.m, q.wx, q.wy, q.wz, q.r);
      }
    } else {
      for (std::size_t k = c8; k < c; ++k) {
        const std::uint32_t j = li.j[k];
        lane(k, base + li.r[k], vx[j], vy[j], vz[j], mass[j], wx[j], wy[j], wz[j], rad[j]);
      }
    }
    return c;
  }

  /// Stage 3: the evaluated lanes in entry order: state written back, own-row sums, and the
  /// partner's share. Non-interacting lanes carry exact zeros: adding +0 leaves every sum as it
  /// is (a sum that starts at +0 is never -0), so no lane needs a branch. `Slots` (Parallel): the
  /// batch has lanes with a band partner (li.slot); most batches have none and skip the test.
  template <bool Packed, bool Slots>
  static void apply(std::size_t n, const batch::PairBatch& __restrict b,
                    const LaneIndex& __restrict li, RowSum* __restrict acc, double* __restrict fx,
                    double* __restrict fy, double* __restrict fz, double* __restrict tx,
                    double* __restrict ty, double* __restrict tz, RowSum* __restrict packed,
                    Vec3* __restrict hist, std::uint8_t* __restrict flg,
                    [[maybe_unused]] DeferredContribution* __restrict slots,
                    [[maybe_unused]] RowSum* __restrict first, bool freeze) {
    if (n == 0) return;
    // The own-row sums run in registers: lanes come in entry order, so a row's lanes are
    // consecutive and its sum is (((a + f_1) + f_2) + ...) exactly as with a sum in memory, but
    // without a store-to-load round trip between two lanes of one row. Only the first lane's row
    // can hold a partial sum (a row cut by the previous batch); every later row starts at +0,
    // which a bit mask gives without a branch (a branch on the row change mispredicts: rows have
    // 2-3 lanes). Every lane stores its row's running sum. Pairs of doubles: SSE2 registers.
    using v2d = double __attribute__((vector_size(16)));
    using v2u = std::uint64_t __attribute__((vector_size(16)));
    std::uint32_t cur = li.r[0];
    v2d s01 = {acc[cur].f[0], acc[cur].f[1]}, s2t = {acc[cur].f[2], acc[cur].t[0]};
    v2d s45 = {acc[cur].t[1], acc[cur].t[2]};
    for (std::size_t c = 0; c < n; ++c) {
      const std::uint32_t e = li.e[c], j = li.j[c], r = li.r[c];
      const std::uint64_t m = std::uint64_t{0} - static_cast<std::uint64_t>(r == cur);
      const v2u keep = {m, m};
      cur = r;
      const auto fl = static_cast<std::uint8_t>(b.flags[c]);
      if (!(freeze && (fl & pair_flag::touching))) hist[e] = Vec3{b.xix[c], b.xiy[c], b.xiz[c]};
      flg[e] = fl;
      const double f0 = b.fx[c], f1 = b.fy[c], f2 = b.fz[c];
      s01 = reinterpret_cast<v2d>(reinterpret_cast<v2u>(s01) & keep) + v2d{f0, f1};
      s2t = reinterpret_cast<v2d>(reinterpret_cast<v2u>(s2t) & keep) + v2d{f2, b.tix[c]};
      s45 = reinterpret_cast<v2d>(reinterpret_cast<v2u>(s45) & keep) + v2d{b.tiy[c], b.tiz[c]};
      RowSum& a = acc[r];
      a.f[0] = s01[0], a.f[1] = s01[1], a.f[2] = s2t[0];
      a.t[0] = s2t[1], a.t[1] = s45[0], a.t[2] = s45[1];
      if constexpr (Slots) {
        const std::uint32_t slot = li.slot[c];
        if (slot != no_slot) {
          if (slot & ForcePartition::first_bit) {  // (a lane that did not hit adds zeros)
            RowSum& q = first[slot & ~ForcePartition::first_bit];
            q.f[0] -= f0, q.f[1] -= f1, q.f[2] -= f2;
            q.t[0] += b.tjx[c], q.t[1] += b.tjy[c], q.t[2] += b.tjz[c];
          } else {
            DeferredContribution& s = slots[slot];
            s.active = b.hit[c] != 0;
            s.f[0] = f0, s.f[1] = f1, s.f[2] = f2;
            s.t[0] = b.tjx[c], s.t[1] = b.tjy[c], s.t[2] = b.tjz[c];
          }
          continue;
        }
      }
      if constexpr (Packed) {
        RowSum& q = packed[j];
        q.f[0] -= f0, q.f[1] -= f1, q.f[2] -= f2;
        q.t[0] += b.tjx[c], q.t[1] += b.tjy[c], q.t[2] += b.tjz[c];
      } else {
        fx[j] -= f0, fy[j] -= f1, fz[j] -= f2;
        tx[j] += b.tjx[c], ty[j] += b.tjy[c], tz[j] += b.tjz[c];
      }
    }
  }

  /// rows() for laws with a SIMD form (contact/batch_laws.hpp): the in-range entries of
  /// consecutive rows are gathered into a batch (stage 1), evaluated lane-parallel (stage 2) and
  /// applied in entry order (stage 3), which is exactly what rows() does entry by entry. Then the
  /// batch's complete rows are finished: own sum added (or stored, band rows), walls, and the
  /// kick of rows [kick0, kick1) (row0 <= kick0 <= kick1 <= row1; the others: gather_band).
  void rows_batched(std::uint32_t row0, std::uint32_t row1, std::uint32_t wall0,
                    std::uint32_t wall1, std::uint32_t band0, std::uint32_t band1,
                    std::uint32_t defer0, std::uint32_t kick0, std::uint32_t kick1,
                    std::size_t slot, ChunkStats& st, batch::PairBatch& b,
                    batch::WallBatch& wb) const {
    using K = batch::KernelOf<Law>;
    const batch::LawParams lp = batch::law_params(law, cp);
    LaneIndex li;
    for (RowSum& a : li.acc) a = RowSum{};
    const KickArrays ka = kick_arrays(p);
    RowSum* const packed = part.pack_sums ? part.packed.data() : nullptr;
    FillCursor cur{row0, row0 < row1 ? nl.offset[row0] : 0, defer0};
    std::uint32_t w = wall0, bc = band0;
    // (rows before kick0 are kicked, and drifted ahead, in phase B)
    std::uint32_t ahead_from = std::max(row0, kick0);
    constexpr std::uint32_t ahead_run = 256;
    while (cur.i < row1) {
      const std::uint32_t base = cur.i, dc0 = cur.dc;
      const std::size_t nlanes = fill(cur, row1, b, li);
      if (nlanes > 0) {
        batch::evaluate<K>(lp, b, nlanes);
        const auto stage3 = [&](auto slots) {
          constexpr bool S = decltype(slots)::value;
          if (packed != nullptr)
            apply<true, S>(nlanes, b, li, li.acc, nullptr, nullptr, nullptr, nullptr, nullptr,
                           nullptr, packed, nl.xi.data(), nl.flags.data(), part.slots.data(),
                           part.first.data(), kick.freeze);
          else
            apply<false, S>(nlanes, b, li, li.acc, p.fx.data(), p.fy.data(), p.fz.data(),
                            p.tx.data(), p.ty.data(), p.tz.data(), nullptr, nl.xi.data(),
                            nl.flags.data(), part.slots.data(), part.first.data(), kick.freeze);
        };
        // (a batch without deferred entries has no lane with a slot)
        if (Parallel && cur.dc != dc0)
          stage3(std::true_type{});
        else
          stage3(std::false_type{});
      }
      // Rows [base, cur.i) are complete; row cur.i may have begun (a row longer than a batch).
      for (std::uint32_t i = base; i < cur.i; ++i) {
        RowSum& a = li.acc[i - base];
        bool banded = false;
        if constexpr (Parallel) banded = bc < band1 && part.band_list[bc] == i;
        if (banded) {
          part.own[bc++] = a;
        } else if (packed != nullptr) {
          RowSum& q = packed[i];
          p.fx[i] = q.f[0] + a.f[0], p.fy[i] = q.f[1] + a.f[1], p.fz[i] = q.f[2] + a.f[2];
          p.tx[i] = q.t[0] + a.t[0], p.ty[i] = q.t[1] + a.t[1], p.tz[i] = q.t[2] + a.t[2];
          q = RowSum{};
        } else {
          p.fx[i] += a.f[0], p.fy[i] += a.f[1], p.fz[i] += a.f[2];
          p.tx[i] += a.t[0], p.ty[i] += a.t[1], p.tz[i] += a.t[2];
        }
        a = RowSum{};
      }
      walls_batched(base, cur.i, w, wall1, wb, lp);
      // (rows before kick0, band particles among them, and from kick1 on: gather_band)
      const std::uint32_t k0 = std::max(base, kick0), k1 = std::min(cur.i, kick1);
      if (kick.on && k0 < k1 && kick.ahead == nullptr) half_kick_range(k0, k1, kick.h, kick.g, ka);
      // (in runs of at least ahead_run particles: a call per batch costs more than it saves at
      // small N)
      if (kick.ahead != nullptr && k1 >= ahead_from + ahead_run) {
        kick.ahead(kick.ahead_ctx, slot, ahead_from, k1, kick.on);
        ahead_from = k1;
      }
      if (cur.i < row1 && cur.e != nl.offset[cur.i] && cur.i != base) {
        li.acc[0] = li.acc[cur.i - base];  // carry the cut row's partial sums
        li.acc[cur.i - base] = RowSum{};
      }
    }
    if (kick.ahead != nullptr && ahead_from < kick1)
      kick.ahead(kick.ahead_ctx, slot, ahead_from, kick1, kick.on);
    st.touching += b.touching;
    st.sliding += b.sliding;
    st.bridges += b.bridges;
    st.bonds += b.bonds;
    st.active += b.active;
    st.max_overlap = std::max(st.max_overlap, b.max_overlap);
    st.wall_touching += wb.touching;
    st.max_overlap = std::max(st.max_overlap, wb.max_overlap);
  }

  /// The wall entries of the non-band particles [a, b) (cursor w), batched, in wall-list order:
  /// what wall() does entry by entry.
  void walls_batched(std::uint32_t a, std::uint32_t b, std::uint32_t& w, std::uint32_t wall_end,
                     batch::WallBatch& wb, const batch::LawParams& lp) const {
    using K = batch::KernelOf<Law>;
    constexpr std::size_t cap = batch::WallBatch::capacity;
    const std::uint32_t* __restrict wp = nl.wall_particle.data();
    // (not __restrict: wall_touch resets out-of-range entries through nl)
    Vec3* wxi = nl.wall_xi.data();
    std::uint8_t* wfl = nl.wall_flags.data();
    [[maybe_unused]] const std::uint8_t* band = part.band.data();
    const double range = law.range();
    std::uint32_t lane_e[cap], lane_i[cap];
    while (w < wall_end && wp[w] < a) ++w;
    while (w < wall_end && wp[w] < b) {
      std::size_t c = 0;
      for (; w < wall_end && wp[w] < b && c < cap; ++w) {
        const std::uint32_t i = wp[w];
        if constexpr (Parallel) {
          if (band[i]) continue;  // gather_band does its walls
        }
        Wall::Touch touch;
        if (!wall_touch(w, i, range, touch)) continue;
        const double ri = p.radius[i];
        const Vec3 n = touch.n;
        lane_e[c] = w, lane_i[c] = i;
        wb.nx[c] = n.x, wb.ny[c] = n.y, wb.nz[c] = n.z;
        wb.delta[c] = ri - touch.gap_distance;
        wb.ri[c] = ri, wb.mi[c] = p.mass[i];
        wb.vx[c] = p.vx[i], wb.vy[c] = p.vy[i], wb.vz[c] = p.vz[i];
        wb.wsx[c] = ri * p.wx[i], wb.wsy[c] = ri * p.wy[i], wb.wsz[c] = ri * p.wz[i];
        const Vec3 h = wxi[w];
        wb.xix[c] = h.x, wb.xiy[c] = h.y, wb.xiz[c] = h.z;
        wb.flags[c] = wfl[w];
        ++c;
      }
      if (c == 0) continue;
      batch::evaluate<K>(lp, wb, c);
      for (std::size_t k = 0; k < c; ++k) {
        const std::uint32_t e = lane_e[k], i = lane_i[k];
        const auto fl = static_cast<std::uint8_t>(wb.flags[k]);
        if (!(kick.freeze && (fl & pair_flag::touching)))
          wxi[e] = Vec3{wb.xix[k], wb.xiy[k], wb.xiz[k]};
        wfl[e] = fl;
        p.fx[i] += wb.fx[k], p.fy[i] += wb.fy[k], p.fz[i] += wb.fz[k];
        p.tx[i] += wb.tix[k], p.ty[i] += wb.tiy[k], p.tz[i] += wb.tiz[k];
      }
    }
  }

  /// Rows [row0, row1) with the batched loop when the law has a SIMD form.
  void run_rows(std::uint32_t row0, std::uint32_t row1, std::uint32_t wall0, std::uint32_t wall1,
                std::uint32_t band0, std::uint32_t band1, std::uint32_t defer0, std::uint32_t kick0,
                std::uint32_t kick1, std::size_t slot, ChunkStats& st) const {
    if constexpr (batch::BatchOf<Law>::supported) {
      // Zeroed: the tail lanes of a first batch are computed on zeros.
      auto b = std::make_unique<batch::PairBatch>();
      auto wb = std::make_unique<batch::WallBatch>();
      rows_batched(row0, row1, wall0, wall1, band0, band1, defer0, kick0, kick1, slot, st, *b, *wb);
    } else {
      rows(row0, row1, wall0, wall1, band0, band1, defer0, kick0, kick1, st);
    }
  }

  /// Phase B of chunk g (ForcePartition::gather_begin): its band particles' deferred
  /// contributions in row order, own row, walls and kick; then the kick of its prefix rows (before
  /// part.kick_begin[g]); with kick.ahead (batched laws: phase A drifted the other particles),
  /// the next step's first kick and drift of all those; then what phase A left of its rows'
  /// kicks (from part.kick_end[g] on: chunk 0's share of phase B). Every piece works on its own
  /// chunk's particles: the slots and own sums its rows wrote, the records its next rows read,
  /// stay on its core (docs/performance.md, "Session 18").
  void gather_band(std::size_t g, ChunkStats& st) const {
    std::uint32_t w = part.gather_wall[g];
    const auto wall_end = static_cast<std::uint32_t>(nl.wall_particle.size());
    for (std::uint32_t b = part.gather_begin[g]; b < part.gather_begin[g + 1]; ++b) {
      const std::uint32_t k = part.band_list[b];
      // (the first contributing chunk's entries, summed from +0 in row order: the beginning of
      // the serial sum)
      RowSum& q = part.first[b];
      double f0 = q.f[0], f1 = q.f[1], f2 = q.f[2], t0 = q.t[0], t1 = q.t[1], t2 = q.t[2];
      q = RowSum{};
      for (std::uint32_t s = part.slot_begin[b]; s < part.slot_begin[b + 1]; ++s) {
        const DeferredContribution& d = part.slots[s];
        if (!d.active) continue;
        // The serial code does fx[j] -= F, tx[j] += r_j arm: the same operations in that order.
        f0 -= d.f[0], f1 -= d.f[1], f2 -= d.f[2];
        t0 += d.t[0], t1 += d.t[1], t2 += d.t[2];
      }
      const RowSum& o = part.own[b];
      p.fx[k] = f0 + o.f[0], p.fy[k] = f1 + o.f[1], p.fz[k] = f2 + o.f[2];
      p.tx[k] = t0 + o.t[0], p.ty[k] = t1 + o.t[1], p.tz[k] = t2 + o.t[2];
      finish(k, w, wall_end, st);
    }
    const std::uint32_t lo = part.gather_row[g], hi = part.gather_row[g + 1];
    for (std::size_t c = 0; c < static_cast<std::size_t>(part.chunks); ++c) {
      const std::uint32_t a = std::max(lo, part.row_begin[c]);
      const std::uint32_t e = std::min(hi, part.kick_begin[c]);
      if (a >= e) continue;
      for (std::uint32_t i = a; i < e; ++i)
        if (!part.band[i]) kick_one(i);
      if constexpr (batch::BatchOf<Law>::supported) {
        if (kick.ahead != nullptr) kick.ahead(kick.ahead_ctx, g, a, e, false);
      }
    }
    // The rows whose kicks chunk g left to this phase (ForcePartition::kick_end): what its rows
    // would have done with them.
    const std::uint32_t a = part.kick_end[g], e = part.row_begin[g + 1];
    if (a >= e) return;
    if constexpr (batch::BatchOf<Law>::supported) {
      if (kick.ahead != nullptr) {
        kick.ahead(kick.ahead_ctx, g, a, e, kick.on);
        return;
      }
    }
    if (kick.on) half_kick_range(a, e, kick.h, kick.g, kick_arrays(p));
  }
};

}  // namespace detail

/// Contact forces and torques of the current state into p.fx..p.tz (and, with kick.on, the
/// second half kick), contact statistics into st. `threads` > 1 uses `part`.
template <class Law>
void accumulate_pair_forces(const Law& law, const ContactParams& cp, Particles& p, NeighborList& nl,
                            std::span<const Wall> walls, ContactStats& st, ForcePartition& part,
                            int threads, const detail::KickParams& kick = {}) {
  const auto n = static_cast<std::uint32_t>(p.size());
  const auto nw = static_cast<std::uint32_t>(nl.wall_particle.size());
  part.update(nl, n, threads);
  part.records = batch::BatchOf<Law>::supported && part.wants_records(n);
  if (part.records && !(kick.records_fresh && part.posr.size() == n)) {
    part.posr.resize(n);
    part.kinr.resize(n);
    batch_fill::write_records(
        {p.x.data(), p.y.data(), p.z.data(), p.vx.data(), p.vy.data(), p.vz.data(), p.wx.data(),
         p.wy.data(), p.wz.data(), p.mass.data(), p.radius.data()},
        0, n, part.posr.data(), part.kinr.data());
  }
  part.pack_sums = batch::BatchOf<Law>::supported && part.wants_packed(n);
  if (part.pack_sums) part.packed.resize(n);  // zero between loops
  std::vector<detail::ChunkStats> cs(static_cast<std::size_t>(part.chunks));
  if (part.chunks == 1) {
    const detail::PairLoop<Law, false> loop{law, cp, p, nl, walls, part, kick};
    if (!kick.zeroed) loop.zero(0, n);
    loop.run_rows(0, n, 0, nw, 0, 0, 0, 0, n, 0, cs[0]);
  } else {
    const detail::PairLoop<Law, true> loop{law, cp, p, nl, walls, part, kick};
    const int chunks = part.chunks;
    // Phase A: every chunk's rows; phase B (after all of A): band particles.
    ThreadTeam::shared().run(chunks, [&](int c) {
      const auto u = static_cast<std::size_t>(c);
      const auto t0 = std::chrono::steady_clock::now();
      if (!kick.zeroed) loop.zero(part.row_begin[u], part.row_begin[u + 1]);
      loop.run_rows(part.row_begin[u], part.row_begin[u + 1], part.wall_begin[u],
                    part.wall_begin[u + 1], part.band_begin[u], part.band_begin[u + 1],
                    part.defer_begin[u], part.kick_begin[u], part.kick_end[u], u, cs[u]);
      part.busy[u].seconds +=
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    });
    ThreadTeam::shared().run(chunks, [&](int c) {
      const auto u = static_cast<std::size_t>(c);
      const auto t0 = std::chrono::steady_clock::now();
      loop.gather_band(u, cs[u]);
      part.busy[u].gather +=
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    });
    part.adapt();
  }
  ContactStats out;
  for (const auto& c : cs) {
    out.touching += c.touching;
    out.sliding += c.sliding;
    out.bridges += c.bridges;
    out.bonds += c.bonds;
    out.active += c.active;
    out.wall_touching += c.wall_touching;
    out.max_overlap = std::max(out.max_overlap, c.max_overlap);
  }
  st = out;
}

/// Calls f with the cohesion policy selected by the run-time settings.
template <class F>
decltype(auto) dispatch_cohesion(const CohesionSettings& cs, F&& f) {
  auto bonded = [&](const auto& c) -> decltype(auto) {
    if (cs.bond.enabled) return f(TensileBond<std::remove_cvref_t<decltype(c)>>{cs.bond, c});
    return f(c);
  };
  switch (cs.capillary.model) {
    case CapillaryModel::linear:
      return bonded(CapillaryLinear{cs.capillary});
    case CapillaryModel::exponential:
      return bonded(CapillaryExponential{cs.capillary});
    case CapillaryModel::willett:
      return bonded(CapillaryWillett{cs.capillary});
    case CapillaryModel::mikami:
      return bonded(CapillaryMikami{cs.capillary});
    case CapillaryModel::none:
      break;
  }
  return bonded(NoCohesion{});
}

/// Calls f with the pair law selected by the run-time parameters: tangential law from the
/// contact parameters, cohesion from the settings (one switch per step, never per pair).
template <class F>
decltype(auto) dispatch_law(const ContactParams& cp, const CohesionSettings& cs, F&& f) {
  return dispatch_cohesion(cs, [&](const auto& c) -> decltype(auto) {
    using C = std::remove_cvref_t<decltype(c)>;
    using HR = HistoryRotation;
    using CV = CoulombVariant;
    if (cp.tangential == TangentialModel::no_history) return f(PairLaw<CoulombNoHistory, C>{c});
    if (cp.rotation == HR::rescale) {
      if (cp.coulomb == CV::lammps) return f(PairLaw<CundallStrack<HR::rescale, CV::lammps>, C>{c});
      return f(PairLaw<CundallStrack<HR::rescale, CV::liggghts>, C>{c});
    }
    if (cp.coulomb == CV::lammps)
      return f(PairLaw<CundallStrack<HR::project_only, CV::lammps>, C>{c});
    return f(PairLaw<CundallStrack<HR::project_only, CV::liggghts>, C>{c});
  });
}

/// The dry law (no cohesion) for the contact parameters.
template <class F>
decltype(auto) dispatch_dry_law(const ContactParams& cp, F&& f) {
  return dispatch_law(cp, CohesionSettings{}, std::forward<F>(f));
}

}  // namespace tiltdem
