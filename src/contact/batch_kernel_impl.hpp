// The SIMD pair-law kernels of contact/batch_laws.hpp as templates over the lane count W, for
// the translation units that compile them: batch_laws.cpp (2 lanes, baseline x86-64, and every
// width of a -march=native build), batch_laws_avx2.cpp (4 lanes, -march=x86-64-v3) and
// batch_laws_avx512.cpp (8 lanes, -march=x86-64-v4). Each of those files is compiled whole for
// its instruction set rather than with per-function target attributes: the helpers then inline
// under the file's own flags (intrinsics included), and GCC allocates the kernel's registers for
// the wider set (session 19: capillary model A 8-14 % faster, docs/performance.md).
//
// Everything here is in an unnamed namespace on purpose: a file compiled for AVX-512 must not
// emit a shared (weak) copy of a function that the linker could then hand to a baseline caller.
//
// The files are compiled with -fno-math-errno (so that a lane-wise square root becomes one vector
// instruction; sqrt is correctly rounded either way) and -Wno-psabi (vector types are passed
// between always-inline helpers only).
//
// Every expression below is the scalar law's, operand for operand (see the comments naming the
// scalar code); multiplication and addition are commutative in IEEE arithmetic, so `n.x * s` for
// the scalar `s * n` is the same value.
#pragma once

#include <cstring>
#include <type_traits>

#include "contact/batch_laws.hpp"

#if defined(__AVX2__)
#include <immintrin.h>
#endif

namespace tiltdem::batch {

namespace {

#define TILTDEM_AI [[gnu::always_inline]] inline

template <int W>
struct L {
  typedef double V __attribute__((vector_size(8 * W)));
  typedef long long M __attribute__((vector_size(8 * W)));
};

template <int W>
TILTDEM_AI typename L<W>::V load(const double* p) {
  typename L<W>::V v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
template <int W>
TILTDEM_AI typename L<W>::M loadm(const long long* p) {
  typename L<W>::M v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
template <int W>
TILTDEM_AI void store(double* p, typename L<W>::V v) {
  std::memcpy(p, &v, sizeof v);
}
template <int W>
TILTDEM_AI void storem(long long* p, typename L<W>::M v) {
  std::memcpy(p, &v, sizeof v);
}
/// Every lane = s (no arithmetic).
template <int W>
TILTDEM_AI typename L<W>::V bc(double s) {
  typename L<W>::V v;
  for (int k = 0; k < W; ++k) v[k] = s;
  return v;
}
template <int W>
TILTDEM_AI typename L<W>::M bcm(long long s) {
  typename L<W>::M v;
  for (int k = 0; k < W; ++k) v[k] = s;
  return v;
}
template <int W>
TILTDEM_AI typename L<W>::V vsqrt(typename L<W>::V a) {
  typename L<W>::V r;
  for (int k = 0; k < W; ++k) r[k] = __builtin_sqrt(a[k]);
  return r;
}
/// std::abs: clears the sign bit.
template <int W>
TILTDEM_AI typename L<W>::V vabs(typename L<W>::V a) {
  typename L<W>::M bits;
  std::memcpy(&bits, &a, sizeof a);
  bits &= bcm<W>(0x7fffffffffffffffLL);
  std::memcpy(&a, &bits, sizeof a);
  return a;
}
/// std::max(a, 0.0) = (a < 0.0) ? 0.0 : a.
template <int W>
TILTDEM_AI typename L<W>::V vmax0(typename L<W>::V a) {
  const typename L<W>::V zero = bc<W>(0.0);
  return (a < zero) ? zero : a;
}
/// m ? a : b.
template <int W>
TILTDEM_AI typename L<W>::V sel(typename L<W>::M m, typename L<W>::V a, typename L<W>::V b) {
  return m ? a : b;
}
/// Some lane set: the two halves OR-ed together, down to two lanes (a loop over the lanes
/// compiles to one extract and one OR per lane, ≈ 25 instructions at 8 lanes, twice per group).
template <int W>
TILTDEM_AI bool any(typename L<W>::M m) {
  if constexpr (W <= 2) {
    long long r = 0;
    for (int k = 0; k < W; ++k) r |= m[k];
    return r != 0;
  } else {
    typename L<W / 2>::M lo, hi;
    std::memcpy(&lo, &m, sizeof lo);
    std::memcpy(&hi, reinterpret_cast<const char*>(&m) + sizeof lo, sizeof hi);
    return any<W / 2>(lo | hi);
  }
}

#if defined(__AVX512F__)
// In a file compiled for AVX-512, one test of the mask (vptestmq, kortest) instead of the
// halves' ORs, a dependent chain of shuffles from the comparison's mask register back to a
// vector and down to a general register (perf annotate: its instructions held a quarter of the
// kernel's samples).
template <>
TILTDEM_AI bool any<8>(L<8>::M m) {
  __m512i v;
  std::memcpy(&v, &m, sizeof v);
  return _mm512_test_epi64_mask(v, v) != 0;
}
#endif
#if defined(__AVX2__)
template <>
TILTDEM_AI bool any<4>(L<4>::M m) {
  __m256i v;
  std::memcpy(&v, &m, sizeof v);
  return _mm256_testz_si256(v, v) == 0;
}
#endif

/// Tangential force of CundallStrack / CoulombNoHistory (laws.hpp), lanes.
template <int W, TangentialKind TK>
struct Tangent {
  using V = typename L<W>::V;
  using M = typename L<W>::M;
  V ftx, fty, ftz;
  M sliding;

  TILTDEM_AI Tangent(const LawParams& p, V& xix, V& xiy, V& xiz, V nx, V ny, V nz, V vtx, V vty,
                     V vtz, V bt, V f_crit) {
    const V zero = bc<W>(0.0);
    if constexpr (TK == TangentialKind::none) {
      // CoulombNoHistory::force
      const V v = vsqrt<W>(vtx * vtx + vty * vty + vtz * vtz);  // norm(vt)
      const M moving = v != zero;
      const V f = bt * v;
      const V mn = (f_crit < f) ? f_crit : f;  // std::min(f, f_crit)
      const V s = (-mn) / v;                   // -std::min(f, f_crit) / v
      ftx = sel<W>(moving, vtx * s, zero);
      fty = sel<W>(moving, vty * s, zero);
      ftz = sel<W>(moving, vtz * s, zero);
      sliding = moving & (f > f_crit);
    } else {
      constexpr bool rescale =
          TK == TangentialKind::rescale_lammps || TK == TangentialKind::rescale_liggghts;
      constexpr bool lammps =
          TK == TangentialKind::rescale_lammps || TK == TangentialKind::project_lammps;
      if constexpr (rescale) {
        // 1. xi into the tangent plane, magnitude kept.
        const V xn = xix * nx + xiy * ny + xiz * nz;  // dot(xi, n)
        const M rot = vabs<W>(xn) * p.kt > bc<W>(1e-10) * f_crit;
        if (any<W>(rot)) {
          const V mag2 = xix * xix + xiy * xiy + xiz * xiz;                    // norm2(xi)
          const V px = xix - nx * xn, py = xiy - ny * xn, pz = xiz - nz * xn;  // xi -= xn * n
          const V p2 = px * px + py * py + pz * pz;
          const V s = sel<W>(p2 > zero, vsqrt<W>(mag2 / p2), zero);
          xix = sel<W>(rot, px * s, xix);
          xiy = sel<W>(rot, py * s, xiy);
          xiz = sel<W>(rot, pz * s, xiz);
        }
        // 2. increment: xi += dt * vt
        xix = xix + vtx * p.dt;
        xiy = xiy + vty * p.dt;
        xiz = xiz + vtz * p.dt;
      } else {
        // project_only: xi += dt * vt; xi -= dot(xi, n) * n
        xix = xix + vtx * p.dt;
        xiy = xiy + vty * p.dt;
        xiz = xiz + vtz * p.dt;
        const V xn = xix * nx + xiy * ny + xiz * nz;
        xix = xix - nx * xn;
        xiy = xiy - ny * xn;
        xiz = xiz - nz * xn;
      }
      const V fc2 = f_crit * f_crit;
      if constexpr (lammps) {
        // 3. trial force -kt xi - bt vt; 4. cap, spring reset to reproduce the capped force.
        ftx = xix * p.neg_kt - vtx * bt;
        fty = xiy * p.neg_kt - vty * bt;
        ftz = xiz * p.neg_kt - vtz * bt;
        const V m2 = ftx * ftx + fty * fty + ftz * ftz;
        sliding = m2 > fc2;
        if (any<W>(sliding)) {
          const V s = f_crit / vsqrt<W>(m2);  // ft *= f_crit / mag
          const V cx = ftx * s, cy = fty * s, cz = ftz * s;
          // xi = -(1/kt) (ft + bt vt)
          xix = sel<W>(sliding, (cx + vtx * bt) * p.neg_inv_kt, xix);
          xiy = sel<W>(sliding, (cy + vty * bt) * p.neg_inv_kt, xiy);
          xiz = sel<W>(sliding, (cz + vtz * bt) * p.neg_inv_kt, xiz);
          ftx = sel<W>(sliding, cx, ftx);
          fty = sel<W>(sliding, cy, fty);
          ftz = sel<W>(sliding, cz, ftz);
        }
      } else {
        // LIGGGHTS: the spring force alone is capped; no damping when sliding.
        const V fsx = xix * p.neg_kt, fsy = xiy * p.neg_kt, fsz = xiz * p.neg_kt;
        const V m2 = fsx * fsx + fsy * fsy + fsz * fsz;
        sliding = m2 > fc2;
        ftx = fsx - vtx * bt;
        fty = fsy - vty * bt;
        ftz = fsz - vtz * bt;
        if (any<W>(sliding)) {
          const V s = f_crit / vsqrt<W>(m2);  // xi *= f_crit / sqrt(m2)
          const V cx = xix * s, cy = xiy * s, cz = xiz * s;
          xix = sel<W>(sliding, cx, xix);
          xiy = sel<W>(sliding, cy, xiy);
          xiz = sel<W>(sliding, cz, xiz);
          ftx = sel<W>(sliding, cx * p.neg_kt, ftx);  // -kt xi
          fty = sel<W>(sliding, cy * p.neg_kt, fty);
          ftz = sel<W>(sliding, cz * p.neg_kt, ftz);
        }
      }
    }
  }
};

/// PairLaw<Tangential, Cohesion>::evaluate for lanes [k, k + W) (forces.hpp builds the
/// kinematics the same way, laws.hpp evaluates).
/// Per-lane statistics accumulators of one kernel call.
template <int W>
struct Counts {
  typename L<W>::M t, s, b, o, a;
  typename L<W>::V mx;
};

template <int W, TangentialKind TK, bool Cap, class B>
TILTDEM_AI void lanes(const LawParams& p, B& b, std::size_t k, std::size_t n, Counts<W>& cnt) {
  using V = typename L<W>::V;
  using M = typename L<W>::M;
  constexpr bool wall = std::is_same_v<B, WallBatch>;
  const V zero = bc<W>(0.0);
  const M f_touching = bcm<W>(pair_flag::touching), f_sliding = bcm<W>(pair_flag::sliding);
  V nx, ny, nz, delta, m_eff, ri, rj, vcx, vcy, vcz, mu;
  [[maybe_unused]] V r_h;
  if constexpr (wall) {
    // PairLoop::wall: n = -normal, delta = R_i - dist, m_eff = m_i, vc = v_i + (R_i w_i) x n,
    // r_j = 0, r_h = 2 R_i, mu = mu_wall.
    nx = load<W>(b.nx + k), ny = load<W>(b.ny + k), nz = load<W>(b.nz + k);
    delta = load<W>(b.delta + k);
    ri = load<W>(b.ri + k);
    rj = zero;
    m_eff = load<W>(b.mi + k);
    const V wsx = load<W>(b.wsx + k), wsy = load<W>(b.wsy + k), wsz = load<W>(b.wsz + k);
    vcx = load<W>(b.vx + k) + (wsy * nz - wsz * ny);
    vcy = load<W>(b.vy + k) + (wsz * nx - wsx * nz);
    vcz = load<W>(b.vz + k) + (wsx * ny - wsy * nx);
    r_h = 2.0 * ri;
    mu = bc<W>(p.mu_wall);
  } else {
    // Kinematics (engine/forces.hpp PairLoop::rows).
    const V dx = load<W>(b.dx + k), dy = load<W>(b.dy + k), dz = load<W>(b.dz + k);
    ri = load<W>(b.ri + k), rj = load<W>(b.rj + k);
    const V d2 = dx * dx + dy * dy + dz * dz;
    const V d = vsqrt<W>(d2);
    const V inv_d = 1.0 / d;
    nx = dx * inv_d, ny = dy * inv_d, nz = dz * inv_d;
    const V rsum = ri + rj;
    delta = rsum - d;
    const V mi = load<W>(b.mi + k), mj = load<W>(b.mj + k);
    m_eff = mi * mj / (mi + mj);
    const V wsx = load<W>(b.wsx + k), wsy = load<W>(b.wsy + k), wsz = load<W>(b.wsz + k);
    // vc = (v_i - v_j) + cross(wsum, n)
    vcx = load<W>(b.dvx + k) + (wsy * nz - wsz * ny);
    vcy = load<W>(b.dvy + k) + (wsz * nx - wsx * nz);
    vcz = load<W>(b.dvz + k) + (wsx * ny - wsy * nx);
    if constexpr (Cap) r_h = 2.0 * ri * rj / rsum;
    mu = bc<W>(p.mu);
  }
  M flags = loadm<W>(b.flags + k);
  V xix = load<W>(b.xix + k), xiy = load<W>(b.xiy + k), xiz = load<W>(b.xiz + k);

  // Cohesion (PairLaw::evaluate: f_attr = cohesion.force(k, flags)).
  V f_attr = zero;
  bool cap_on = Cap;
  if constexpr (wall) cap_on = Cap && p.capillary_walls;  // `if (k.is_wall() && !p.walls)`
  if (cap_on) {
    // CapillaryBridge<LinearShape>::force
    const M bridge = bcm<W>(pair_flag::bridge);
    const V s = -delta;
    const V s_rupt = bc<W>(p.delta0);
    const M has = (flags & bridge) != bcm<W>(0);
    M forms = delta > zero;
    if (p.form_on == BridgeFormation::distance) forms |= s < s_rupt;
    flags |= ~has & forms & bridge;
    const M alive = has | forms;
    const M rupt = alive & (s >= s_rupt);
    flags &= ~(rupt & bridge);
    const V shape = (p.fm_per_rh * r_h) * (1.0 - vmax0<W>(s) * p.inv_delta0);
    const M live = alive & ~rupt;
    f_attr = sel<W>(live, shape, zero);
  }

  // PairLaw::evaluate_with.
  const M touching = delta > zero;
  // Out of contact: flags lose touching/sliding, xi = 0, the bridge force alone (if any).
  const M flags_nc = flags & ~(f_touching | f_sliding);
  const M hit_nc = ~(f_attr == zero);  // f_attr != 0 (NaN included), without GCC 12's per-lane !=
  // In contact.
  const V vn = vcx * nx + vcy * ny + vcz * nz;  // dot(vc, n)
  const V vtx = vcx - nx * vn, vty = vcy - ny * vn, vtz = vcz - nz * vn;
  const V bn = p.damping_factor * vsqrt<W>(m_eff);  // cp.bn(m_eff)
  const V fn_raw = p.kn * delta + bn * vn;          // normal_force
  const V fn = p.tension_cut ? vmax0<W>(fn_raw) : fn_raw;
  V f_crit;             // cohesion_hooks::tangential_cap
  if constexpr (Cap) {  // (the capillary policy's hook, also for walls without bridges)
    switch (p.coulomb_normal) {
      case CoulombNormal::total:
        f_crit = mu * vmax0<W>(fn - f_attr);
        break;
      case CoulombNormal::jkr_like: {
        const M has = (flags & bcm<W>(pair_flag::bridge)) != bcm<W>(0);
        const V fm = sel<W>(has, (p.fm_per_rh * r_h) * (1.0 - 0.0 * p.inv_delta0), zero);
        f_crit = mu * vabs<W>(fn - f_attr + 2.0 * fm);
        break;
      }
      case CoulombNormal::contact:
      default:
        f_crit = mu * vmax0<W>(fn);
        break;
    }
  } else {
    f_crit = mu * vmax0<W>(fn);
  }
  const V bt = p.bt_over_bn * bn;
  V cxix = xix, cxiy = xiy, cxiz = xiz;
  const Tangent<W, TK> t(p, cxix, cxiy, cxiz, nx, ny, nz, vtx, vty, vtz, bt, f_crit);
  const M flags_c = (flags & ~(f_sliding | f_touching)) | f_touching | (t.sliding & f_sliding);
  const V fnn = f_attr - fn;
  const V fcx = nx * fnn + t.ftx, fcy = ny * fnn + t.fty, fcz = nz * fnn + t.ftz;
  const V acx = ny * t.ftz - nz * t.fty;  // cross(n, ft)
  const V acy = nz * t.ftx - nx * t.ftz;
  const V acz = nx * t.fty - ny * t.ftx;

  const M hit = touching | hit_nc;
  const M fl = touching ? flags_c : flags_nc;
  // Force and arm of the interacting lanes; exactly +0 elsewhere (the engine adds them). Every
  // select is on one comparison (GCC 12 blends lane by lane, with branches, on `touching |
  // hit_nc`): lanes apart get the bridge force where hit_nc, else +0; the arm is +0 apart, and
  // R * (+0) = +0, so the torques need no select of their own.
  const V ffx = sel<W>(touching, fcx, sel<W>(hit_nc, nx * f_attr, zero));
  const V ffy = sel<W>(touching, fcy, sel<W>(hit_nc, ny * f_attr, zero));
  const V ffz = sel<W>(touching, fcz, sel<W>(hit_nc, nz * f_attr, zero));
  const V arx = sel<W>(touching, acx, zero), ary = sel<W>(touching, acy, zero);
  const V arz = sel<W>(touching, acz, zero);
  store<W>(b.fx + k, ffx);
  store<W>(b.fy + k, ffy);
  store<W>(b.fz + k, ffz);
  // torques R_i arm and R_j arm (the scalar `ri * out.arm.x`, `k.r_j * out.arm.x`)
  store<W>(b.tix + k, ri * arx);
  store<W>(b.tiy + k, ri * ary);
  store<W>(b.tiz + k, ri * arz);
  if constexpr (!wall) {
    store<W>(b.tjx + k, rj * arx);
    store<W>(b.tjy + k, rj * ary);
    store<W>(b.tjz + k, rj * arz);
  }
  store<W>(b.xix + k, sel<W>(touching, cxix, zero));
  store<W>(b.xiy + k, sel<W>(touching, cxiy, zero));
  store<W>(b.xiz + k, sel<W>(touching, cxiz, zero));
  storem<W>(b.flags + k, fl);
  storem<W>(b.hit + k, hit);
  // Statistics of the interacting lanes among the first n.
  typename L<W>::M lane;
  for (int q = 0; q < W; ++q) lane[q] = static_cast<long long>(k) + q;
  const M h = hit & (lane < bcm<W>(static_cast<long long>(n)));
  const M z = bcm<W>(0);
  cnt.t -= h & ((fl & f_touching) != z);
  cnt.s -= h & ((fl & f_sliding) != z);
  cnt.b -= h & ((fl & bcm<W>(pair_flag::bridge)) != z);
  cnt.o -= h & ((fl & bcm<W>(pair_flag::bond)) != z);
  cnt.a -= h & ((fl & bcm<W>(pair_flag::touching | pair_flag::bridge)) != z);
  cnt.mx = (h & (cnt.mx < delta)) ? delta : cnt.mx;  // std::max(max_overlap, delta)
}

template <int W, class K, class B>
TILTDEM_AI void run(const LawParams& p, B& b, std::size_t n) {
  Counts<W> cnt{bcm<W>(0), bcm<W>(0), bcm<W>(0), bcm<W>(0), bcm<W>(0), bc<W>(0.0)};
  // Four groups per iteration, and the file compiled with GCC's first scheduling pass
  // (-fschedule-insns, CMakeLists.txt): one group is one long chain of dependent operations (a
  // square root and a division at its head, another pair in the spring's rotation), so the
  // kernel waits on latencies; interleaving the groups' instructions hides part of them. Kernel
  // alone (bench_bench_kernels, Zen 2, 4 lanes, 3 interleaved rounds): 12.5-12.7 -> 12.0-12.1 ns
  // per lane (dry), 13.7-14.0 -> 13.2-13.3 (capillary A).
#pragma GCC unroll 4
  for (std::size_t k = 0; k < n; k += W) lanes<W, K::kind, K::capillary>(p, b, k, n, cnt);
  for (int q = 0; q < W; ++q) {
    b.touching += static_cast<std::uint64_t>(cnt.t[q]);
    if constexpr (std::is_same_v<B, PairBatch>) {
      b.sliding += static_cast<std::uint64_t>(cnt.s[q]);
      b.bridges += static_cast<std::uint64_t>(cnt.b[q]);
      b.bonds += static_cast<std::uint64_t>(cnt.o[q]);
      b.active += static_cast<std::uint64_t>(cnt.a[q]);
    }
    if (b.max_overlap < cnt.mx[q]) b.max_overlap = cnt.mx[q];  // std::max
  }
}

}  // namespace

}  // namespace tiltdem::batch

namespace tiltdem::batch::isa {
/// run<8, K> compiled for x86-64-v4 (batch_laws_avx512.cpp) and run<4, K> for x86-64-v3
/// (batch_laws_avx2.cpp), for the run-time dispatch of batch_laws.cpp; explicitly instantiated
/// there for every kernel of TILTDEM_FOR_EACH_KERNEL and both batch types.
template <class K, class B>
void run_avx512(const LawParams& p, B& b, std::size_t n);
template <class K, class B>
void run_avx2(const LawParams& p, B& b, std::size_t n);
}  // namespace tiltdem::batch::isa

/// X(kind, capillary) for every compiled kernel.
#define TILTDEM_FOR_EACH_KERNEL(X) \
  X(rescale_lammps, false)         \
  X(rescale_liggghts, false)       \
  X(project_lammps, false)         \
  X(project_liggghts, false)       \
  X(none, false)                   \
  X(rescale_lammps, true)          \
  X(rescale_liggghts, true)        \
  X(project_lammps, true)          \
  X(project_liggghts, true)        \
  X(none, true)

/// The body of a kernel file (batch_laws_avx512.cpp, batch_laws_avx2.cpp), which first defines
/// TILTDEM_KERNEL_NAME (run_avx512, run_avx2) and TILTDEM_KERNEL_WIDTH (8, 4): isa::NAME<K, B> is
/// run<W, K>, instantiated for every kernel of TILTDEM_FOR_EACH_KERNEL and both batch types.
#define TILTDEM_KERNEL_INSTANCE(kind, cap)                                         \
  template void TILTDEM_KERNEL_NAME<Kernel<TangentialKind::kind, cap>, PairBatch>( \
      const LawParams&, PairBatch&, std::size_t);                                  \
  template void TILTDEM_KERNEL_NAME<Kernel<TangentialKind::kind, cap>, WallBatch>( \
      const LawParams&, WallBatch&, std::size_t);
#define TILTDEM_KERNEL_FILE_BODY                                      \
  namespace tiltdem::batch::isa {                                     \
  template <class K, class B>                                         \
  void TILTDEM_KERNEL_NAME(const LawParams& p, B& b, std::size_t n) { \
    run<TILTDEM_KERNEL_WIDTH, K>(p, b, n);                            \
  }                                                                   \
  TILTDEM_FOR_EACH_KERNEL(TILTDEM_KERNEL_INSTANCE)                    \
  }
