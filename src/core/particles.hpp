#pragma once
// Particle state: one owning structure of arrays. Every array has size() entries, indexed by the
// particle's current memory slot; `id` is the stable identity (slots change when particles are
// re-sorted in memory). All values are in the engine's reduced units (see units.hpp).
#include <cstdint>
#include <limits>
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
  // 1/m and 1/I, I = 2/5 m R^2 (solid sphere); 0 locks translation or rotation (tests). Empty
  // while the inverses are computed (computes_inverses()): 16 bytes per particle less.
  std::vector<double> inv_mass;
  std::vector<double> inv_inertia;
  // Cold state.
  std::vector<std::int32_t> id;  // 32 bits: 4 bytes per particle (state files keep 64-bit ids)
  // Reference position (start of tilt) for displacements, in 32-bit fixed point: integer
  // multiples of reference_quantum (12 bytes per particle less than doubles). Only measurements
  // read it; use reference(), displacement(), set_reference().
  std::vector<std::int32_t> x0, y0, z0;
  /// 2^-20 D: displacements are resolved to 9.5e-7 D, references cover |x| < 2048 D.
  static constexpr double reference_quantum = 0x1p-20;
  /// A coordinate in reference units (rounded to nearest; clamped to the 32-bit range).
  static std::int32_t to_reference_units(double c);

  /// The inverses of a solid sphere of mass m and radius r, as add() computes them.
  static double sphere_inv_mass(double m) { return 1.0 / m; }
  static double sphere_inv_inertia(double m, double r) { return 1.0 / (0.4 * m * r * r); }
  /// True when inv_mass and inv_inertia are not stored but computed from mass and radius
  /// (compute_inverses()).
  bool computes_inverses() const { return computed_inverses_; }
  double inverse_mass(std::size_t i) const {
    return computed_inverses_ ? sphere_inv_mass(mass[i]) : inv_mass[i];
  }
  double inverse_inertia(std::size_t i) const {
    return computed_inverses_ ? sphere_inv_inertia(mass[i], radius[i]) : inv_inertia[i];
  }
  /// Frees inv_mass and inv_inertia when every value is the one computed from mass and radius
  /// (bit for bit; none is locked), and computes them from then on; returns whether it did.
  bool compute_inverses();
  /// Stores inv_mass and inv_inertia again (the computed values).
  void store_inverses();

  std::size_t size() const { return x.size(); }
  bool empty() const { return x.empty(); }

  /// Appends a particle at rest; density is the grain density in reduced units. `pid` < 0: the
  /// slot number; std::out_of_range when the id does not fit 32 bits (ids are 0 ... 2^31 - 2).
  std::size_t add(const Vec3& pos, double r, double density, std::int64_t pid = -1);
  static constexpr std::int64_t max_id = std::numeric_limits<std::int32_t>::max() - 1;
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
  /// The reference position of particle i (a multiple of reference_quantum per coordinate).
  Vec3 reference(std::size_t i) const {
    return Vec3{x0[i] * reference_quantum, y0[i] * reference_quantum, z0[i] * reference_quantum};
  }
  /// Sets it to `r` rounded to the quantum.
  void set_reference(std::size_t i, const Vec3& r) {
    x0[i] = to_reference_units(r.x), y0[i] = to_reference_units(r.y),
    z0[i] = to_reference_units(r.z);
  }
  /// Position minus reference, both rounded to the quantum: exactly 0 right after
  /// set_reference_positions(), within sqrt(3)/2 quantum of the true displacement otherwise.
  Vec3 displacement(std::size_t i) const {
    const auto d = [](double c, std::int32_t r) {
      return static_cast<double>(std::int64_t{to_reference_units(c)} - r) * reference_quantum;
    };
    return Vec3{d(x[i], x0[i]), d(y[i], y0[i]), d(z[i], z0[i])};
  }

 private:
  bool computed_inverses_ = false;
};

}  // namespace tiltdem
