#pragma once
// Particle state: one owning structure of arrays. Every array has size() entries, indexed by the
// particle's current memory slot; `id` is the stable identity (slots change when particles are
// re-sorted in memory). All values are in the engine's reduced units (see units.hpp).
#include <cstdint>
#include <span>
#include <vector>

#include "core/vec3.hpp"

namespace tiltdem {

struct Particles {
  // Hot state, read/written every step.
  std::vector<double> x, y, z;     // centre position
  std::vector<double> vx, vy, vz;  // translational velocity
  std::vector<double> wx, wy, wz;  // angular velocity
  std::vector<double> fx, fy,
      fz;  // force (sum of contact forces; gravity is added by the integrator)
  std::vector<double> tx, ty, tz;  // torque
  // Per-particle constants.
  std::vector<double> radius;
  std::vector<double> mass;
  std::vector<double> inv_mass;     // 1/m
  std::vector<double> inv_inertia;  // 1/I, I = 2/5 m R^2 (solid sphere)
  // Cold state.
  std::vector<std::int64_t> id;
  std::vector<double> x0, y0, z0;  // reference position (start of tilt) for displacements

  std::size_t size() const { return x.size(); }
  bool empty() const { return x.empty(); }

  /// Appends a particle at rest; density is the grain density in reduced units.
  std::size_t add(const Vec3& pos, double r, double density, std::int64_t pid = -1);
  void clear();
  void reserve(std::size_t n);

  Vec3 pos(std::size_t i) const { return {x[i], y[i], z[i]}; }
  Vec3 vel(std::size_t i) const { return {vx[i], vy[i], vz[i]}; }
  Vec3 omega(std::size_t i) const { return {wx[i], wy[i], wz[i]}; }
  void set_pos(std::size_t i, const Vec3& p) { x[i] = p.x, y[i] = p.y, z[i] = p.z; }
  void set_vel(std::size_t i, const Vec3& v) { vx[i] = v.x, vy[i] = v.y, vz[i] = v.z; }
  void set_omega(std::size_t i, const Vec3& w) { wx[i] = w.x, wy[i] = w.y, wz[i] = w.z; }

  /// Reorders all arrays so that new slot k holds old slot order[k].
  void permute(std::span<const std::uint32_t> order);
  /// Removes the particles whose flag is true, keeping the order of the others.
  void remove_if(std::span<const std::uint8_t> flags);
  /// Stores the current positions as the displacement reference.
  void set_reference_positions();
};

}  // namespace tiltdem
