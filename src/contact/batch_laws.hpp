#pragma once
/// \file The pair laws of contact/laws.hpp and contact/cohesion.hpp, evaluated for a batch of
/// sphere-sphere pairs at once with SIMD lanes (docs/performance.md).
///
/// This is a lane-by-lane mirror of `PairLaw::evaluate` for the policies listed below: every
/// lane performs exactly the floating-point operations of the scalar law, in the same order, and
/// branches become selects. IEEE addition, multiplication, division and square root are correctly
/// rounded in every instruction set, so each lane is bitwise the scalar result (on any CPU, with
/// -ffp-contract=off). `tests/unit/test_batch_laws.cpp` checks that, branch by branch, for every
/// supported law and every SIMD width. **When a formula in laws.hpp or cohesion.hpp changes, the
/// mirror here must change with it** (the test fails otherwise).
///
/// Supported: tangential `CundallStrack<rescale | project_only, lammps | liggghts>` and
/// `CoulombNoHistory`; cohesion `NoCohesion` and `CapillaryLinear` (model A, all its options).
/// Other laws (bonds, capillary models B-D) use the scalar loop.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "contact/cohesion.hpp"
#include "contact/laws.hpp"

namespace tiltdem::batch {

/// A batch of pairs, structure of arrays. The engine fills the inputs (and xi, flags); the kernel
/// writes the outputs and updates xi and flags in place. Lanes [n, round_up(n, 8)) are computed
/// on whatever they hold and ignored.
struct PairBatch {
  static constexpr std::size_t capacity = 256;  // multiple of 8
  // Inputs: geometry (j minus i), radii, masses, relative velocity v_i - v_j,
  // wsum = R_i w_i + R_j w_j.
  // (dx, dy, dz + 8: the engine's SIMD range test stores whole vectors past the last lane)
  alignas(64) double dx[capacity + 8], dy[capacity + 8], dz[capacity + 8];
  alignas(64) double ri[capacity], rj[capacity], mi[capacity], mj[capacity];
  alignas(64) double dvx[capacity], dvy[capacity], dvz[capacity];
  alignas(64) double wsx[capacity], wsy[capacity], wsz[capacity];
  // State (in and out).
  alignas(64) double xix[capacity + 8], xiy[capacity + 8], xiz[capacity + 8];  // (+ 8: as dx)
  alignas(64) long long flags[capacity + 8];
  // Outputs: force on i, torques on i (R_i arm) and on j (R_j arm), arm = n x F_t; exactly +0
  // where the pair does not interact (hit = 0; all bits set where it does).
  alignas(64) double fx[capacity], fy[capacity], fz[capacity];
  alignas(64) double tix[capacity], tiy[capacity], tiz[capacity];
  alignas(64) double tjx[capacity], tjy[capacity], tjz[capacity];
  alignas(64) long long hit[capacity];
  // Counts over the interacting lanes, accumulated over calls (the engine zeroes them):
  // touching, sliding, bridge, bond, touching or bridge; largest overlap.
  std::uint64_t touching = 0, sliding = 0, bridges = 0, bonds = 0, active = 0;
  double max_overlap = 0.0;
};

/// A batch of sphere-wall pairs (the same laws with R_j -> infinity and m_eff = m_i).
struct WallBatch {
  static constexpr std::size_t capacity = 256;  // multiple of 8
  // Inputs: normal (-wall normal), overlap R_i - distance, R_i, m_i, v_i, R_i w_i.
  alignas(64) double nx[capacity], ny[capacity], nz[capacity], delta[capacity];
  alignas(64) double ri[capacity], mi[capacity];
  alignas(64) double vx[capacity], vy[capacity], vz[capacity];
  alignas(64) double wsx[capacity], wsy[capacity], wsz[capacity];
  alignas(64) double xix[capacity], xiy[capacity], xiz[capacity];
  alignas(64) long long flags[capacity];
  // Outputs: force and torque (R_i arm) on the sphere, exactly +0 where hit = 0.
  alignas(64) double fx[capacity], fy[capacity], fz[capacity];
  alignas(64) double tix[capacity], tiy[capacity], tiz[capacity];
  alignas(64) long long hit[capacity];
  // Interacting lanes that touch, largest overlap (accumulated; the engine zeroes them).
  std::uint64_t touching = 0;
  double max_overlap = 0.0;
};

/// Parameters the kernels read, copied from ContactParams and the cohesion policy.
struct LawParams {
  double kn, kt, dt, damping_factor, bt_over_bn, mu, mu_wall;
  double neg_kt;      // -kt (the scalar code's `-cp.kt`)
  double neg_inv_kt;  // -(1/kt) (the scalar code's `-(1.0 / cp.kt)`)
  bool tension_cut;
  // CapillaryLinear.
  double fm_per_rh, delta0, inv_delta0;
  BridgeFormation form_on;
  CoulombNormal coulomb_normal;
  bool capillary_walls;
};

/// Which tangential policy (compile time).
enum class TangentialKind {
  rescale_lammps,
  rescale_liggghts,
  project_lammps,
  project_liggghts,
  none
};
template <class T>
struct TangentialTraits {
  static constexpr bool supported = false;
};
template <HistoryRotation R, CoulombVariant C>
struct TangentialTraits<CundallStrack<R, C>> {
  static constexpr bool supported = true;
  static constexpr TangentialKind kind =
      R == HistoryRotation::rescale
          ? (C == CoulombVariant::lammps ? TangentialKind::rescale_lammps
                                         : TangentialKind::rescale_liggghts)
          : (C == CoulombVariant::lammps ? TangentialKind::project_lammps
                                         : TangentialKind::project_liggghts);
};
template <>
struct TangentialTraits<CoulombNoHistory> {
  static constexpr bool supported = true;
  static constexpr TangentialKind kind = TangentialKind::none;
};

template <class C>
struct CohesionTraits {
  static constexpr bool supported = false;
};
template <>
struct CohesionTraits<NoCohesion> {
  static constexpr bool supported = true;
  static constexpr bool capillary = false;
};
template <>
struct CohesionTraits<CapillaryLinear> {
  static constexpr bool supported = true;
  static constexpr bool capillary = true;
};

/// The batch form of a pair law: `Kernel<kind, capillary>` names one compiled kernel.
template <TangentialKind K, bool Capillary>
struct Kernel {
  static constexpr TangentialKind kind = K;
  static constexpr bool capillary = Capillary;
};

template <class Law>
struct BatchOf {
  static constexpr bool supported = false;
};
template <class T, class C>
struct BatchOf<PairLaw<T, C>> {
  static constexpr bool supported = TangentialTraits<T>::supported && CohesionTraits<C>::supported;
};

/// The kernel tag of a supported law.
template <class Law>
using KernelOf = Kernel<TangentialTraits<typename Law::tangential_type>::kind,
                        CohesionTraits<typename Law::cohesion_type>::capillary>;

template <class Law>
LawParams law_params(const Law& law, const ContactParams& cp) {
  LawParams p{};
  p.kn = cp.kn;
  p.kt = cp.kt;
  p.dt = cp.dt;
  p.damping_factor = cp.damping_factor;
  p.bt_over_bn = cp.bt_over_bn;
  p.mu = cp.mu;
  p.mu_wall = cp.mu_wall;
  p.neg_kt = -cp.kt;
  p.neg_inv_kt = -(1.0 / cp.kt);
  p.tension_cut = cp.tension_cut;
  if constexpr (CohesionTraits<typename Law::cohesion_type>::capillary) {
    const CapillaryParams& c = law.cohesion.p;
    p.fm_per_rh = c.fm_per_rh;
    p.delta0 = c.delta0;
    p.inv_delta0 = c.inv_delta0;
    p.form_on = c.form_on;
    p.coulomb_normal = c.coulomb_normal;
    p.capillary_walls = c.walls;
  }
  (void)law;
  return p;
}

/// Evaluates lanes [0, n) of `b` with kernel K. Picks the widest SIMD the CPU has (AVX-512: 8
/// lanes, AVX2: 4, else SSE2: 2); the results do not depend on the choice.
template <class K>
void evaluate(const LawParams& p, PairBatch& b, std::size_t n);

/// The same with a given width (2, 4 or 8); returns false when this CPU cannot run it (tests).
template <class K>
bool evaluate_width(int width, const LawParams& p, PairBatch& b, std::size_t n);

/// Sphere-wall lanes [0, n) of `b` (PairLoop::wall in engine/forces.hpp builds the same
/// kinematics one pair at a time).
template <class K>
void evaluate(const LawParams& p, WallBatch& b, std::size_t n);
template <class K>
bool evaluate_width(int width, const LawParams& p, WallBatch& b, std::size_t n);

/// Widest width the CPU supports (8, 4 or 2).
int native_width();

}  // namespace tiltdem::batch
