#pragma once
/// \file Stage 1 of the batched force loop (engine/forces.hpp) 8 list entries or lanes at a time
/// with AVX-512, and the per-particle records it reads (written by the drift of each step).
///
/// The scalar fill loads, for every list entry, x, y, z and R of both particles from four arrays
/// (the range test, ~35 instructions per entry), and then for every in-range entry 16 values from
/// 8 more arrays (the lane data), all with scalar loads and stores: ~60 % of a step. Here:
///  - test8: 8 entries share one pass; the two particles' (x, y, z, R) records are loaded as one
///    32-byte vector each and transposed in registers, the test is computed on 8 lanes, and the
///    in-range entries (index, partner, row, dx, dy, dz, spring, flags) are compressed into the
///    batch in entry order;
///  - lane_data8: 8 lanes share one pass; the two particles' (v, m, w, R) records are one 64-byte
///    vector each, transposed, and the lane data computed and stored as vectors.
/// The arithmetic is the scalar fill's, operation for operation (IEEE, -ffp-contract=off), so the
/// batch is the same bit for bit (tests/unit/test_force_loop.cpp compares the batched loop, with
/// and without these, with the scalar loop).
#include <cstddef>
#include <cstdint>

#include "core/vec3.hpp"

#if defined(__x86_64__) && !defined(TILTDEM_NO_SIMD_DISPATCH)
#include <immintrin.h>
#define TILTDEM_BATCH_FILL_AVX512 1
// The instruction sets of x86-64-v4 *added* to the file's own. ("arch=x86-64-v4" would replace
// them: in a -march=native build on a CPU with extensions outside v4, such as AMD's SSE4a and
// CLZERO, the intrinsics, compiled with the file's flags, could then not be inlined.)
#define TILTDEM_TARGET_V4                                                                 \
  target(                                                                                 \
      "sse3,ssse3,sse4.1,sse4.2,popcnt,cx16,sahf,avx,avx2,bmi,bmi2,f16c,fma,lzcnt,movbe," \
      "xsave,avx512f,avx512bw,avx512cd,avx512dq,avx512vl")
#endif

namespace tiltdem {

/// Position and radius of one particle, aligned for one vector load.
struct alignas(32) PosR {
  double x, y, z, r;
};

/// Velocity, mass, angular velocity and radius of one particle, aligned for one vector load.
struct alignas(64) KinR {
  double vx, vy, vz, m, wx, wy, wz, r;
};

namespace batch_fill {

/// The particle arrays the records are made of.
struct RecordSource {
  const double *x, *y, *z, *vx, *vy, *vz, *wx, *wy, *wz, *mass, *radius;
};

/// The records of particles [a, b).
inline void write_records(const RecordSource& s, std::size_t a, std::size_t b, PosR* posr,
                          KinR* kinr) {
  for (std::size_t i = a; i < b; ++i) {
    posr[i] = PosR{s.x[i], s.y[i], s.z[i], s.radius[i]};
    kinr[i] = KinR{s.vx[i], s.vy[i], s.vz[i], s.mass[i], s.wx[i], s.wy[i], s.wz[i], s.radius[i]};
  }
}

/// Inputs of a range test over the entries e0 + k, k in [0, n) of consecutive rows.
struct Entries {
  const PosR* posr;              // per particle
  const std::uint32_t* partner;  // partner of entry e0 + k: partner[k]
  const std::uint32_t* row_of;   // row of entry e0 + k relative to `base`: row_of[k]
  std::uint8_t* flags;           // flags of entry e0 + k: flags[k]
  Vec3* hist;                    // spring of entry e0 + k: hist[k]
  std::uint32_t base, e0;
  double range, apart_margin;
  bool idle;
};

/// Where the in-range entries go, appended from index c on.
struct Lanes {
  std::uint32_t *e, *j, *r;
  double *dx, *dy, *dz;
  double *xix, *xiy, *xiz;  // the entry's spring
  long long* flags;         // the entry's flags
};

/// True when the AVX-512 test runs: this CPU has AVX-512 and the test is not switched off.
bool avx512();
/// Switches the AVX-512 test off (`off`) or back on where the CPU has it (tests: the scalar
/// range test is then checked on this machine too).
void disable_avx512(bool off);

#ifdef TILTDEM_BATCH_FILL_AVX512
namespace detail {
// GCC vector types for the transposes (__builtin_shufflevector: GCC 12's _mm512_castpd256_pd512
// and _mm512_unpacklo_pd trip -Wmaybe-uninitialized on their undefined operand).
using V4 = double __attribute__((vector_size(32), may_alias));
using V8 = double __attribute__((vector_size(64), may_alias));

/// The 8 records at p[idx[0..7]] transposed into x, y, z, r vectors (lane q = record q).
__attribute__((TILTDEM_TARGET_V4, always_inline)) inline void load8(const PosR* p,
                                                                    const std::uint32_t* idx,
                                                                    __m512d& x, __m512d& y,
                                                                    __m512d& z, __m512d& r) {
  const V4* a[8];
  for (int q = 0; q < 8; ++q) a[q] = reinterpret_cast<const V4*>(&p[idx[q]].x);
  // z_q = records q and q + 4: [x y z r | x y z r]
  const V8 z0 = __builtin_shufflevector(*a[0], *a[4], 0, 1, 2, 3, 4, 5, 6, 7);
  const V8 z1 = __builtin_shufflevector(*a[1], *a[5], 0, 1, 2, 3, 4, 5, 6, 7);
  const V8 z2 = __builtin_shufflevector(*a[2], *a[6], 0, 1, 2, 3, 4, 5, 6, 7);
  const V8 z3 = __builtin_shufflevector(*a[3], *a[7], 0, 1, 2, 3, 4, 5, 6, 7);
  const V8 t0 = __builtin_shufflevector(z0, z1, 0, 8, 2, 10, 4, 12, 6, 14);  // x0 x1 z0 z1 | x4 ..
  const V8 t1 = __builtin_shufflevector(z0, z1, 1, 9, 3, 11, 5, 13, 7, 15);  // y0 y1 r0 r1 | y4 ..
  const V8 t2 = __builtin_shufflevector(z2, z3, 0, 8, 2, 10, 4, 12, 6, 14);  // x2 x3 z2 z3 | x6 ..
  const V8 t3 = __builtin_shufflevector(z2, z3, 1, 9, 3, 11, 5, 13, 7, 15);  // y2 y3 r2 r3 | y6 ..
  x = reinterpret_cast<__m512d>(__builtin_shufflevector(t0, t2, 0, 1, 8, 9, 4, 5, 12, 13));
  z = reinterpret_cast<__m512d>(__builtin_shufflevector(t0, t2, 2, 3, 10, 11, 6, 7, 14, 15));
  y = reinterpret_cast<__m512d>(__builtin_shufflevector(t1, t3, 0, 1, 8, 9, 4, 5, 12, 13));
  r = reinterpret_cast<__m512d>(__builtin_shufflevector(t1, t3, 2, 3, 10, 11, 6, 7, 14, 15));
}
}  // namespace detail
using detail::V8;

/// The row index of entries [e0, offset[i1]) of rows [base, i1) (each row whole, its first entry
/// at or after e0): row_of[e - e0] = row - base. Row r writes its index over 16 places from its
/// first entry on with one vector store, and the next row overwrites the excess; a row longer
/// than 16 entries is filled in full. row_of needs 16 places of slack.
__attribute__((TILTDEM_TARGET_V4)) inline void row_index(const std::uint32_t* offset,
                                                         std::uint32_t base, std::uint32_t i1,
                                                         std::uint32_t e0, std::uint32_t* row_of) {
  for (std::uint32_t r = base; r < i1; ++r) {
    const std::uint32_t first = (offset[r] > e0 ? offset[r] : e0) - e0;
    const std::uint32_t rel = r - base;
    _mm512_storeu_si512(row_of + first, _mm512_set1_epi32(static_cast<int>(rel)));
    const std::uint32_t last = offset[r + 1] - e0;
    if (last - first > 16) [[unlikely]]
      for (std::uint32_t k = first + 16; k < last; ++k) row_of[k] = rel;
  }
}

/// The range test of entries [0, n8) (n8 a multiple of 8): the in-range ones are appended from
/// lane `c` on (returns the new count), the state of the out-of-reach ones is reset (flags 0,
/// spring 0). Up to 7 places past the last appended lane are overwritten (the lane arrays have 8
/// places of slack). Deferred slots of band partners (threaded loop) are not its business: the
/// force loop matches them to the lanes afterwards (PairLoop::fill).
__attribute__((TILTDEM_TARGET_V4)) inline std::size_t test8(const Entries& in_ref, std::size_t n8,
                                                            const Lanes& lanes_ref, std::size_t c) {
  // Local copies, whose members stay in registers: the vector stores below may alias anything
  // (the intrinsics' types are may_alias), so members read through the references would be
  // reloaded after every store.
  const Entries in = in_ref;
  const Lanes out_lanes = lanes_ref;
  const __m512d range = _mm512_set1_pd(in.range), margin = _mm512_set1_pd(in.apart_margin);
  const __m256i base = _mm256_set1_epi32(static_cast<int>(in.base));
  const __m256i step = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  for (std::size_t k = 0; k < n8; k += 8) {
    const __m256i rel = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(in.row_of + k));
    alignas(32) std::uint32_t ii[8];
    _mm256_store_si256(reinterpret_cast<__m256i*>(ii), _mm256_add_epi32(rel, base));
    __m512d xi, yi, zi, ri, xj, yj, zj, rj;
    detail::load8(in.posr, ii, xi, yi, zi, ri);
    detail::load8(in.posr, in.partner + k, xj, yj, zj, rj);
    // scalar: dx = px[j] - xi, d2 = dx * dx + dy * dy + dz * dz, rsum = ri + rad[j]
    const __m512d dx = _mm512_sub_pd(xj, xi), dy = _mm512_sub_pd(yj, yi),
                  dz = _mm512_sub_pd(zj, zi);
    const __m512d d2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)),
                                     _mm512_mul_pd(dz, dz));
    const __m512d rsum = _mm512_add_pd(ri, rj);
    const __m512d reach = _mm512_add_pd(rsum, range);
    // out_of_reach: (d2 >= reach^2) | (idle & flags == 0 & d2 > rsum^2 margin)
    __mmask8 out = _mm512_cmp_pd_mask(d2, _mm512_mul_pd(reach, reach), _CMP_GE_OQ);
    const __m128i fl = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(in.flags + k));
    const __mmask16 has_state = _mm_test_epi8_mask(fl, fl);
    if (in.idle) {
      const __mmask8 apart =
          _mm512_cmp_pd_mask(d2, _mm512_mul_pd(_mm512_mul_pd(rsum, rsum), margin), _CMP_GT_OQ);
      out |= static_cast<__mmask8>(apart & ~has_state);
    }
    // A contact or bridge that ends here (rare): state reset.
    for (unsigned reset = out & has_state; reset != 0; reset &= reset - 1) {
      const unsigned q = static_cast<unsigned>(__builtin_ctz(reset));
      in.flags[k + q] = 0;
      in.hist[k + q] = Vec3{};
    }
    const __mmask8 keep = static_cast<__mmask8>(~out);
    const __m256i e = _mm256_add_epi32(_mm256_set1_epi32(static_cast<int>(in.e0 + k)), step);
    const __m256i j = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(in.partner + k));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out_lanes.e + c),
                        _mm256_maskz_compress_epi32(keep, e));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out_lanes.j + c),
                        _mm256_maskz_compress_epi32(keep, j));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out_lanes.r + c),
                        _mm256_maskz_compress_epi32(keep, rel));
    // Springs of the 8 entries (24 consecutive doubles) into x, y, z vectors, and the flags.
    const double* h = &in.hist[k].x;
    const V8 ha = reinterpret_cast<V8>(_mm512_loadu_pd(h));
    const V8 hb = reinterpret_cast<V8>(_mm512_loadu_pd(h + 8));
    const V8 hc = reinterpret_cast<V8>(_mm512_loadu_pd(h + 16));
    const V8 hx = __builtin_shufflevector(__builtin_shufflevector(ha, hb, 0, 3, 6, 9, 12, 15, 0, 0),
                                          hc, 0, 1, 2, 3, 4, 5, 10, 13);
    const V8 hy = __builtin_shufflevector(__builtin_shufflevector(ha, hb, 1, 4, 7, 10, 13, 0, 0, 0),
                                          hc, 0, 1, 2, 3, 4, 8, 11, 14);
    const V8 hz = __builtin_shufflevector(__builtin_shufflevector(ha, hb, 2, 5, 8, 11, 14, 0, 0, 0),
                                          hc, 0, 1, 2, 3, 4, 9, 12, 15);
    _mm512_storeu_pd(out_lanes.xix + c,
                     _mm512_maskz_compress_pd(keep, reinterpret_cast<__m512d>(hx)));
    _mm512_storeu_pd(out_lanes.xiy + c,
                     _mm512_maskz_compress_pd(keep, reinterpret_cast<__m512d>(hy)));
    _mm512_storeu_pd(out_lanes.xiz + c,
                     _mm512_maskz_compress_pd(keep, reinterpret_cast<__m512d>(hz)));
    _mm512_storeu_si512(out_lanes.flags + c,
                        _mm512_maskz_compress_epi64(keep, _mm512_maskz_cvtepu8_epi64(0xFF, fl)));
    _mm512_storeu_pd(out_lanes.dx + c, _mm512_maskz_compress_pd(keep, dx));
    _mm512_storeu_pd(out_lanes.dy + c, _mm512_maskz_compress_pd(keep, dy));
    _mm512_storeu_pd(out_lanes.dz + c, _mm512_maskz_compress_pd(keep, dz));
    c += static_cast<std::size_t>(__builtin_popcount(keep));
  }
  return c;
}

namespace detail {
/// The 8 records at p[idx[0..7]] transposed: out[f] holds field f of records 0..7.
__attribute__((TILTDEM_TARGET_V4, always_inline)) inline void load8(const KinR* p,
                                                                    const std::uint32_t* idx,
                                                                    V8 (&out)[8]) {
  V8 a[8];
  for (int q = 0; q < 8; ++q) a[q] = *reinterpret_cast<const V8*>(&p[idx[q]].vx);
  V8 t[8], u[8];
  for (int q = 0; q < 8; q += 2) {  // even and odd fields of records q, q + 1
    t[q] = __builtin_shufflevector(a[q], a[q + 1], 0, 8, 2, 10, 4, 12, 6, 14);
    t[q + 1] = __builtin_shufflevector(a[q], a[q + 1], 1, 9, 3, 11, 5, 13, 7, 15);
  }
  for (int q = 0; q < 8; q += 4) {  // fields (0, 4), (2, 6), (1, 5), (3, 7) of 4 records
    u[q] = __builtin_shufflevector(t[q], t[q + 2], 0, 1, 8, 9, 4, 5, 12, 13);
    u[q + 1] = __builtin_shufflevector(t[q], t[q + 2], 2, 3, 10, 11, 6, 7, 14, 15);
    u[q + 2] = __builtin_shufflevector(t[q + 1], t[q + 3], 0, 1, 8, 9, 4, 5, 12, 13);
    u[q + 3] = __builtin_shufflevector(t[q + 1], t[q + 3], 2, 3, 10, 11, 6, 7, 14, 15);
  }
  out[0] = __builtin_shufflevector(u[0], u[4], 0, 1, 2, 3, 8, 9, 10, 11);
  out[4] = __builtin_shufflevector(u[0], u[4], 4, 5, 6, 7, 12, 13, 14, 15);
  out[2] = __builtin_shufflevector(u[1], u[5], 0, 1, 2, 3, 8, 9, 10, 11);
  out[6] = __builtin_shufflevector(u[1], u[5], 4, 5, 6, 7, 12, 13, 14, 15);
  out[1] = __builtin_shufflevector(u[2], u[6], 0, 1, 2, 3, 8, 9, 10, 11);
  out[5] = __builtin_shufflevector(u[2], u[6], 4, 5, 6, 7, 12, 13, 14, 15);
  out[3] = __builtin_shufflevector(u[3], u[7], 0, 1, 2, 3, 8, 9, 10, 11);
  out[7] = __builtin_shufflevector(u[3], u[7], 4, 5, 6, 7, 12, 13, 14, 15);
}
}  // namespace detail

/// Where the lane data go (PairBatch fields).
struct LaneData {
  double *ri, *rj, *mi, *mj, *dvx, *dvy, *dvz, *wsx, *wsy, *wsz;
};

/// Lane data of lanes [0, c8) (c8 a multiple of 8) from the records of their particles: lane k
/// has particles base + r[k] and j[k]. The scalar fill's arithmetic, operation for operation.
__attribute__((TILTDEM_TARGET_V4)) inline void lane_data8(const KinR* rec, std::uint32_t base,
                                                          const std::uint32_t* r,
                                                          const std::uint32_t* j, std::size_t c8,
                                                          const LaneData& out_ref) {
  const LaneData out = out_ref;  // (a local copy, as in test8)
  for (std::size_t k = 0; k < c8; k += 8) {
    alignas(32) std::uint32_t ii[8];
    for (int q = 0; q < 8; ++q) ii[q] = base + r[k + q];
    V8 a[8], b[8];
    detail::load8(rec, ii, a);
    detail::load8(rec, j + k, b);
    // fields: 0 vx, 1 vy, 2 vz, 3 m, 4 wx, 5 wy, 6 wz, 7 r
    const V8 ri = a[7], rj = b[7];
    *reinterpret_cast<V8*>(out.ri + k) = ri;
    *reinterpret_cast<V8*>(out.rj + k) = rj;
    *reinterpret_cast<V8*>(out.mi + k) = a[3];
    *reinterpret_cast<V8*>(out.mj + k) = b[3];
    *reinterpret_cast<V8*>(out.dvx + k) = a[0] - b[0];
    *reinterpret_cast<V8*>(out.dvy + k) = a[1] - b[1];
    *reinterpret_cast<V8*>(out.dvz + k) = a[2] - b[2];
    *reinterpret_cast<V8*>(out.wsx + k) = ri * a[4] + rj * b[4];
    *reinterpret_cast<V8*>(out.wsy + k) = ri * a[5] + rj * b[5];
    *reinterpret_cast<V8*>(out.wsz + k) = ri * a[6] + rj * b[6];
  }
}
#endif

}  // namespace batch_fill
}  // namespace tiltdem
