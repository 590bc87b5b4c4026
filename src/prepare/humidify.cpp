#include "prepare/humidify.hpp"

#include <cmath>

#include "contact/cohesion.hpp"

namespace tiltdem {

namespace {

/// The geometry a bridge law needs (no velocities).
PairKinematics pair_geometry(const Particles& p, std::uint32_t i, std::uint32_t j) {
  PairKinematics k{};
  const Vec3 d = p.pos(j) - p.pos(i);
  const double dist = norm(d);
  k.n = d / dist;
  k.r_i = p.radius[i];
  k.r_j = p.radius[j];
  k.delta = k.r_i + k.r_j - dist;
  k.r_h = capillary::harmonic_radius(k.r_i, k.r_j);
  return k;
}

PairKinematics wall_geometry(const Particles& p, std::uint32_t i, const Wall& w) {
  PairKinematics k{};
  const Wall::Touch touch = w.contact(p.pos(i));
  k.n = touch.n;
  k.r_i = p.radius[i];
  k.r_j = 0.0;
  k.delta = k.r_i - touch.gap_distance;
  k.r_h = 2.0 * k.r_i;
  return k;
}

}  // namespace

HumidifyReport humidify(System& sys, bool include_distant) {
  HumidifyReport rep;
  const CapillaryParams& cap = sys.cohesion.capillary;
  if (cap.model == CapillaryModel::none) return rep;
  sys.refresh_neighbors();
  NeighborList& nl = sys.neighbors;
  const Particles& p = sys.particles;
  auto wants_bridge = [&](const PairKinematics& k) {
    return k.delta > 0.0 || (include_distant && -k.delta < capillary_rupture_distance(cap, k));
  };
  const std::size_t rows = nl.offset.empty() ? 0 : nl.offset.size() - 1;
  for (std::size_t i = 0; i < rows; ++i) {
    for (std::uint32_t e = nl.offset[i]; e < nl.offset[i + 1]; ++e) {
      if (nl.flags[e] & pair_flag::bridge) continue;
      if (!wants_bridge(pair_geometry(p, static_cast<std::uint32_t>(i), nl.partner[e]))) continue;
      nl.flags[e] |= pair_flag::bridge;
      ++rep.pair_bridges;
    }
  }
  if (cap.walls) {
    for (std::size_t e = 0; e < nl.wall_particle.size(); ++e) {
      if (nl.wall_flags[e] & pair_flag::bridge) continue;
      const Wall& w = sys.walls[nl.wall_index[e]];
      const std::uint32_t i = nl.wall_particle[e];
      if (!wants_bridge(wall_geometry(p, i, w))) continue;
      nl.wall_flags[e] |= pair_flag::bridge;
      ++rep.wall_bridges;
    }
  }
  sys.recompute_forces();
  return rep;
}

std::size_t form_bonds(System& sys) {
  if (!sys.cohesion.bond.enabled) return 0;
  sys.refresh_neighbors();
  NeighborList& nl = sys.neighbors;
  const Particles& p = sys.particles;
  std::size_t made = 0;
  const std::size_t rows = nl.offset.empty() ? 0 : nl.offset.size() - 1;
  for (std::size_t i = 0; i < rows; ++i) {
    for (std::uint32_t e = nl.offset[i]; e < nl.offset[i + 1]; ++e) {
      if (nl.flags[e] & pair_flag::bond) continue;
      if (!(pair_geometry(p, static_cast<std::uint32_t>(i), nl.partner[e]).delta > 0.0)) continue;
      nl.flags[e] |= pair_flag::bond;
      ++made;
    }
  }
  sys.recompute_forces();
  return made;
}

}  // namespace tiltdem
