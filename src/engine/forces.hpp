#pragma once
/// \file The force loops, written once and instantiated per pair law (contact/laws.hpp).
///
/// Sphere-sphere pairs come from the half neighbour list; each pair is evaluated once and its
/// force applied to both particles (Newton 3). The accumulation order is fixed by the list (row i
/// in slot order, partners sorted), so the result is deterministic.
#include <algorithm>
#include <cmath>
#include <type_traits>
#include <utility>

#include "contact/cohesion.hpp"
#include "contact/laws.hpp"
#include "engine/system.hpp"

namespace tiltdem {

template <class Law>
void accumulate_pair_forces(const Law& law, const ContactParams& cp, Particles& p, NeighborList& nl,
                            std::span<const Wall> walls, ContactStats& st) {
  const std::size_t n = p.size();
  const double range = law.range();
  double* __restrict fx = p.fx.data();
  double* __restrict fy = p.fy.data();
  double* __restrict fz = p.fz.data();
  double* __restrict tx = p.tx.data();
  double* __restrict ty = p.ty.data();
  double* __restrict tz = p.tz.data();
  std::fill(p.fx.begin(), p.fx.end(), 0.0);
  std::fill(p.fy.begin(), p.fy.end(), 0.0);
  std::fill(p.fz.begin(), p.fz.end(), 0.0);
  std::fill(p.tx.begin(), p.tx.end(), 0.0);
  std::fill(p.ty.begin(), p.ty.end(), 0.0);
  std::fill(p.tz.begin(), p.tz.end(), 0.0);
  const double* __restrict px = p.x.data();
  const double* __restrict py = p.y.data();
  const double* __restrict pz = p.z.data();
  const double* __restrict rad = p.radius.data();
  const double* __restrict mass = p.mass.data();
  const std::uint32_t* __restrict partner = nl.partner.data();
  const std::uint32_t* __restrict offset = nl.offset.data();
  Vec3* __restrict hist = nl.xi.data();
  std::uint8_t* __restrict flg = nl.flags.data();

  std::uint64_t touching = 0, sliding = 0, bridges = 0, bonds = 0, active = 0;
  double max_overlap = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double xi_ = px[i], yi = py[i], zi = pz[i], ri = rad[i], mi = mass[i];
    const Vec3 vi = p.vel(i), wi = p.omega(i);
    double fxi = 0.0, fyi = 0.0, fzi = 0.0, txi = 0.0, tyi = 0.0, tzi = 0.0;
    for (std::uint32_t e = offset[i]; e < offset[i + 1]; ++e) {
      const std::uint32_t j = partner[e];
      const double dx = px[j] - xi_, dy = py[j] - yi, dz = pz[j] - zi;
      const double d2 = dx * dx + dy * dy + dz * dz;
      const double rsum = ri + rad[j];
      const double reach = rsum + range;
      if (d2 >= reach * reach) {
        if (flg[e]) {
          flg[e] = 0;  // out of range: contact and any bridge are gone
          hist[e] = Vec3{};
        }
        continue;
      }
      const double d = std::sqrt(d2);
      const double inv_d = 1.0 / d;
      PairKinematics k;
      k.n = {dx * inv_d, dy * inv_d, dz * inv_d};
      k.delta = rsum - d;
      const double mj = mass[j];
      k.m_eff = mi * mj / (mi + mj);
      const Vec3 wsum = ri * wi + rad[j] * p.omega(j);
      k.vc = (vi - p.vel(j)) + cross(wsum, k.n);
      k.r_i = ri;
      k.r_j = rad[j];
      k.r_h = 2.0 * ri * rad[j] / rsum;
      k.mu = cp.mu;
      PairForce out;
      if (!law.evaluate(cp, k, hist[e], flg[e], out)) continue;
      const std::uint8_t f = flg[e];
      touching += (f & pair_flag::touching) != 0;
      sliding += (f & pair_flag::sliding) != 0;
      bridges += (f & pair_flag::bridge) != 0;
      bonds += (f & pair_flag::bond) != 0;
      active += (f & (pair_flag::touching | pair_flag::bridge)) != 0;
      max_overlap = std::max(max_overlap, k.delta);
      fxi += out.force.x, fyi += out.force.y, fzi += out.force.z;
      txi += ri * out.arm.x, tyi += ri * out.arm.y, tzi += ri * out.arm.z;
      fx[j] -= out.force.x, fy[j] -= out.force.y, fz[j] -= out.force.z;
      tx[j] += k.r_j * out.arm.x, ty[j] += k.r_j * out.arm.y, tz[j] += k.r_j * out.arm.z;
    }
    fx[i] += fxi, fy[i] += fyi, fz[i] += fzi;
    tx[i] += txi, ty[i] += tyi, tz[i] += tzi;
  }

  // Sphere-wall pairs: same laws with R_j -> infinity and m_eff = m_i.
  std::uint64_t wall_touching = 0;
  const std::size_t nw = nl.wall_particle.size();
  for (std::size_t e = 0; e < nw; ++e) {
    const std::uint32_t i = nl.wall_particle[e];
    const Wall& w = walls[nl.wall_index[e]];
    const Vec3 pos = p.pos(i);
    const double ri = rad[i];
    const double dist = w.distance(pos);
    const bool below_top = pos.z <= w.top;
    if (!below_top || dist >= ri + range) {
      if (nl.wall_flags[e]) {
        nl.wall_flags[e] = 0;
        nl.wall_xi[e] = Vec3{};
      }
      continue;
    }
    PairKinematics k;
    k.n = -w.normal;
    k.delta = ri - dist;
    k.m_eff = mass[i];
    k.vc = p.vel(i) + cross(ri * p.omega(i), k.n);
    k.r_i = ri;
    k.r_j = 0.0;
    k.r_h = 2.0 * ri;
    k.mu = cp.mu_wall;
    PairForce out;
    if (!law.evaluate(cp, k, nl.wall_xi[e], nl.wall_flags[e], out)) continue;
    wall_touching += (nl.wall_flags[e] & pair_flag::touching) != 0;
    max_overlap = std::max(max_overlap, k.delta);
    fx[i] += out.force.x, fy[i] += out.force.y, fz[i] += out.force.z;
    tx[i] += ri * out.arm.x, ty[i] += ri * out.arm.y, tz[i] += ri * out.arm.z;
  }
  st.touching = touching;
  st.sliding = sliding;
  st.bridges = bridges;
  st.bonds = bonds;
  st.active = active;
  st.wall_touching = wall_touching;
  st.max_overlap = max_overlap;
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
