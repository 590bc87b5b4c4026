#include "io/state_io.hpp"

#include <fmt/format.h>

#include <string>

namespace tiltdem {

namespace {

/// (x, y, z) triples in double, from double or float arrays.
template <class T>
std::vector<double> interleave(const std::vector<T>& a, const std::vector<T>& b,
                               const std::vector<T>& c) {
  std::vector<double> out(3 * a.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    out[3 * i] = a[i];
    out[3 * i + 1] = b[i];
    out[3 * i + 2] = c[i];
  }
  return out;
}

/// The inverse; float arrays get the nearest float (exact for what interleave wrote).
template <class T>
void split(const std::vector<double>& v, std::vector<T>& a, std::vector<T>& b, std::vector<T>& c) {
  const std::size_t n = v.size() / 3;
  a.resize(n), b.resize(n), c.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    a[i] = static_cast<T>(v[3 * i]);
    b[i] = static_cast<T>(v[3 * i + 1]);
    c[i] = static_cast<T>(v[3 * i + 2]);
  }
}

void store_pairs(const std::vector<NeighborList::PairRecord>& recs, const std::string& group,
                 StateData& out) {
  std::vector<std::uint64_t> ij(2 * recs.size());
  std::vector<double> xi(3 * recs.size());
  std::vector<std::uint8_t> fl(recs.size());
  for (std::size_t k = 0; k < recs.size(); ++k) {
    ij[2 * k] = recs[k].i;
    ij[2 * k + 1] = recs[k].j;
    xi[3 * k] = recs[k].xi.x;
    xi[3 * k + 1] = recs[k].xi.y;
    xi[3 * k + 2] = recs[k].xi.z;
    fl[k] = recs[k].flags;
  }
  out.put(group + "/pair", std::move(ij), 2);
  out.put(group + "/xi", std::move(xi), 3);
  out.put(group + "/flags", std::move(fl));
}

std::vector<NeighborList::PairRecord> load_pairs(const StateData& in, const std::string& group,
                                                 std::size_t n_particles, std::size_t n_other) {
  const auto& ij = in.get<std::uint64_t>(group + "/pair", 2);
  const auto& xi = in.get<double>(group + "/xi", 3);
  const auto& fl = in.get<std::uint8_t>(group + "/flags");
  const std::size_t m = fl.size();
  if (ij.size() != 2 * m || xi.size() != 3 * m)
    throw FileError(in.source, "inconsistent sizes in " + group,
                    "the file is damaged; use an earlier checkpoint");
  std::vector<NeighborList::PairRecord> recs(m);
  for (std::size_t k = 0; k < m; ++k) {
    if (ij[2 * k] >= n_particles || ij[2 * k + 1] >= n_other)
      throw FileError(in.source, "pair index out of range in " + group,
                      "the file is damaged; use an earlier checkpoint");
    recs[k] = {static_cast<std::uint32_t>(ij[2 * k]),
               static_cast<std::uint32_t>(ij[2 * k + 1]),
               {xi[3 * k], xi[3 * k + 1], xi[3 * k + 2]},
               fl[k]};
  }
  return recs;
}

}  // namespace

void store_system(const System& sys, StateData& out) {
  sys.require_whole_step("store_system");
  const Particles& p = sys.particles;
  out.put("/particles/position", interleave(p.x, p.y, p.z), 3);
  out.put("/particles/velocity", interleave(p.vx, p.vy, p.vz), 3);
  out.put("/particles/omega", interleave(p.wx, p.wy, p.wz), 3);
  out.put("/particles/force", interleave(p.fx, p.fy, p.fz), 3);
  out.put("/particles/torque", interleave(p.tx, p.ty, p.tz), 3);
  {
    std::vector<double> ref(3 * p.size());  // (exact: multiples of the quantum)
    for (std::size_t i = 0; i < p.size(); ++i) {
      const Vec3 r = p.reference(i);
      ref[3 * i] = r.x, ref[3 * i + 1] = r.y, ref[3 * i + 2] = r.z;
    }
    out.put("/particles/reference", std::move(ref), 3);
  }
  out.put("/particles/radius", p.radius);
  out.put("/particles/mass", p.mass);
  std::vector<double> im(p.size()), ii(p.size());
  for (std::size_t i = 0; i < p.size(); ++i)
    im[i] = p.inverse_mass(i), ii[i] = p.inverse_inertia(i);
  out.put("/particles/inv_mass", std::move(im));
  out.put("/particles/inv_inertia", std::move(ii));
  out.put("/particles/id", std::vector<std::int64_t>(p.id.begin(), p.id.end()));
  const NeighborList& nl = sys.neighbors;
  out.put("/contacts/build_position", interleave(nl.bx, nl.by, nl.bz), 3);
  store_pairs(nl.pair_records(), "/contacts", out);
  store_pairs(nl.wall_records(), "/walls", out);
  const Vec3 g = sys.gravity();
  out.put("/engine/gravity", std::vector<double>{g.x, g.y, g.z});
  out.set_attribute("/engine/time", sys.time);
  out.set_attribute("/engine/dt", sys.dt);
  out.set_attribute("/engine/step", static_cast<std::int64_t>(sys.step_count));
  out.set_attribute("/engine/rebuilds_since_sort",
                    static_cast<std::int64_t>(sys.rebuilds_since_sort()));
  out.put(
      "/engine/neighbor_stats",
      std::vector<std::uint64_t>{nl.stats.builds, nl.stats.missed_contacts, nl.stats.lost_states});
}

void restore_system(const StateData& in, System& sys) {
  Particles& p = sys.particles;
  p.clear();
  split(in.get<double>("/particles/position", 3), p.x, p.y, p.z);
  const std::size_t n = p.x.size();
  split(in.get<double>("/particles/velocity", 3), p.vx, p.vy, p.vz);
  split(in.get<double>("/particles/omega", 3), p.wx, p.wy, p.wz);
  split(in.get<double>("/particles/force", 3), p.fx, p.fy, p.fz);
  split(in.get<double>("/particles/torque", 3), p.tx, p.ty, p.tz);
  {
    // Rounded to the quantum (exact for what store_system wrote).
    const auto& ref = in.get<double>("/particles/reference", 3);
    const std::size_t m = ref.size() / 3;
    p.x0.resize(m), p.y0.resize(m), p.z0.resize(m);
    for (std::size_t i = 0; i < m; ++i)
      p.set_reference(i, {ref[3 * i], ref[3 * i + 1], ref[3 * i + 2]});
  }
  p.radius = in.get<double>("/particles/radius");
  p.mass = in.get<double>("/particles/mass");
  p.inv_mass = in.get<double>("/particles/inv_mass");
  p.inv_inertia = in.get<double>("/particles/inv_inertia");
  {
    const auto& ids = in.get<std::int64_t>("/particles/id");
    p.id.resize(ids.size());
    for (std::size_t i = 0; i < ids.size(); ++i) {
      if (ids[i] < 0 || ids[i] > Particles::max_id)
        throw FileError(in.source, fmt::format("particle id {} out of range", ids[i]),
                        fmt::format("ids are 0 ... {}; the file is damaged or not from tiltdem",
                                    Particles::max_id));
      p.id[i] = static_cast<std::int32_t>(ids[i]);
    }
  }
  for (const std::size_t s :
       {p.vx.size(), p.wx.size(), p.fx.size(), p.tx.size(), p.x0.size(), p.radius.size(),
        p.mass.size(), p.inv_mass.size(), p.inv_inertia.size(), p.id.size()})
    if (s != n)
      throw FileError(in.source, "particle arrays of different lengths",
                      "the file is damaged; use an earlier checkpoint");
  sys.apply_inverse_policy();  // (before the list is allocated)
  std::vector<double> bx, by, bz;
  split(in.get<double>("/contacts/build_position", 3), bx, by, bz);
  if (bx.size() != n)
    throw FileError(in.source, "build positions do not match the particle count",
                    "the file is damaged; use an earlier checkpoint");
  const auto pairs = load_pairs(in, "/contacts", n, n);
  const auto walls = load_pairs(in, "/walls", n, sys.walls.size());
  const auto& st = in.get<std::uint64_t>("/engine/neighbor_stats");
  if (st.size() == 3) sys.neighbors.stats = {st[0], st[1], st[2]};
  // The list was built with the cohesion law's range (sys.cohesion is set by the caller): rebuild
  // it with the same one, or the first step would see the range change and rebuild again.
  sys.neighbors.range = sys.law_range();
  sys.neighbors.restore(p, sys.walls, bx, by, bz, pairs, walls);
  const auto& g = in.get<double>("/engine/gravity");
  if (g.size() != 3)
    throw FileError(in.source, "/engine/gravity must hold 3 values", "the file is damaged");
  sys.set_gravity({g[0], g[1], g[2]});
  sys.time = in.attribute<double>("/engine/time");
  sys.step_count = static_cast<std::uint64_t>(in.attribute<std::int64_t>("/engine/step"));
  sys.set_rebuilds_since_sort(
      static_cast<std::uint64_t>(in.attribute<std::int64_t>("/engine/rebuilds_since_sort")));
  sys.contact.dt = sys.dt;
}

}  // namespace tiltdem
