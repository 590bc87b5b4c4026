#include "support/dem_scenes.hpp"

#include <cmath>
#include <limits>

namespace tiltdem::test {

Wall plane(const Vec3& normal, double offset) {
  Wall w;
  w.normal = normal;
  w.offset = offset;
  return w;
}

std::vector<Wall> closed_box(double lx, double ly, double lz) {
  Box box;
  box.lx = lx;
  box.ly = ly;
  box.height = lz;
  std::vector<Wall> walls = box.walls();
  Wall lid = plane({0.0, 0.0, -1.0}, -lz);
  lid.name = "lid";
  walls.push_back(lid);
  return walls;
}

std::size_t random_packing(Particles& p, std::size_t n, double r_mean, double dispersion,
                           const Vec3& lo, const Vec3& hi, double max_overlap, Rng& rng) {
  const std::size_t first = p.size();
  const int max_tries = 10000;
  for (std::size_t k = 0; k < n; ++k) {
    const double r = r_mean * (1.0 + dispersion * rng.uniform(-1.0, 1.0));
    bool placed = false;
    for (int t = 0; t < max_tries && !placed; ++t) {
      const Vec3 c{rng.uniform(lo.x + r, hi.x - r), rng.uniform(lo.y + r, hi.y - r),
                   rng.uniform(lo.z + r, hi.z - r)};
      bool ok = true;
      for (std::size_t j = first; j < p.size() && ok; ++j) {
        const double d = norm(c - p.pos(j));
        ok = p.radius[j] + r - d <= max_overlap;
      }
      if (ok) {
        p.add(c, r, unit_density, static_cast<std::int64_t>(p.size()));
        placed = true;
      }
    }
    if (!placed) break;
  }
  return p.size() - first;
}

ContactParams contact_params(double e, double mu) {
  ContactParams cp;
  cp.kn = 1.0;
  cp.kt = 2.0 / 7.0;
  cp.set_restitution(e);
  cp.mu = mu;
  cp.mu_wall = mu;
  return cp;
}

Energies energies(const System& s, const Vec3& g) {
  const Particles& p = s.particles;
  Energies e;
  for (std::size_t i = 0; i < p.size(); ++i) {
    e.kinetic += 0.5 * p.mass[i] * norm2(p.vel(i));
    if (p.inv_inertia[i] > 0.0) e.kinetic += 0.5 / p.inv_inertia[i] * norm2(p.omega(i));
    e.gravity -= p.mass[i] * dot(g, p.pos(i));
  }
  const NeighborList& nl = s.neighbors;
  const double kn = s.contact.kn, kt = s.contact.kt;
  for (std::size_t i = 0; i + 1 < nl.offset.size(); ++i) {
    for (std::uint32_t k = nl.offset[i]; k < nl.offset[i + 1]; ++k) {
      const std::uint32_t j = nl.partner[k];
      const double delta = p.radius[i] + p.radius[j] - norm(p.pos(j) - p.pos(i));
      if (delta > 0.0) e.normal_spring += 0.5 * kn * delta * delta;
      e.tangential_spring += 0.5 * kt * norm2(nl.xi[k]);
    }
  }
  for (std::size_t k = 0; k < nl.wall_particle.size(); ++k) {
    const std::uint32_t i = nl.wall_particle[k];
    const Wall& w = s.walls[nl.wall_index[k]];
    const double delta = p.radius[i] - w.distance(p.pos(i));
    if (delta > 0.0 && p.z[i] <= w.top) e.normal_spring += 0.5 * kn * delta * delta;
    e.tangential_spring += 0.5 * kt * norm2(nl.wall_xi[k]);
  }
  return e;
}

std::vector<std::size_t> slots_by_id(const Particles& p) {
  std::vector<std::size_t> slot(p.size(), std::numeric_limits<std::size_t>::max());
  for (std::size_t k = 0; k < p.size(); ++k) slot[static_cast<std::size_t>(p.id[k])] = k;
  return slot;
}

Vec3 momentum(const Particles& p) {
  Vec3 m;
  for (std::size_t i = 0; i < p.size(); ++i) m += p.mass[i] * p.vel(i);
  return m;
}

Units glass_units() {
  const double d = 1e-3, rho = 2500.0, g = 9.81;
  const double m = std::numbers::pi / 6.0 * d * d * d * rho;
  return Units::from_physical(d, rho, 2e5 * m * g / d);
}

}  // namespace tiltdem::test
