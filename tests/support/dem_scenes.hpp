#pragma once
// Small scenes and measurements shared by the engine acceptance tests. Everything is in reduced
// units with D = 1 (R = 0.5), m = 1 for a sphere of diameter 1 (density 6/pi) and k_n = 1.
#include <cstdint>
#include <cstring>
#include <numbers>
#include <vector>

#include "core/rng.hpp"
#include "core/units.hpp"
#include "core/vec3.hpp"
#include "engine/system.hpp"
#include "geometry/walls.hpp"

namespace tiltdem::test {

/// Sanitizer and Debug builds run tens of times slower: long runs are shortened by this factor
/// there (tolerances unchanged); Release builds run the full acceptance length.
#if defined(__SANITIZE_ADDRESS__) || !defined(NDEBUG)
inline constexpr long long_run_divisor = 10;
#else
inline constexpr long long_run_divisor = 1;
#endif

/// Density that gives m = 1 to a sphere of diameter 1.
inline constexpr double unit_density = 6.0 / std::numbers::pi;

/// A plane wall through `offset * normal` with inward `normal` (unit).
Wall plane(const Vec3& normal, double offset);

/// Closed box [0, lx] x [0, ly] x [0, lz]: the five walls of geometry/walls.hpp plus a lid.
std::vector<Wall> closed_box(double lx, double ly, double lz);

/// Random sequential addition of `n` spheres with radii uniform in r_mean (1 +- dispersion) and
/// centres inside [lo, hi] (component-wise, centre at least R from each face). A trial position is
/// accepted when no overlap with earlier spheres exceeds `max_overlap`. Ids are 0..n-1. Returns the
/// number placed (less than n if the box is too full).
std::size_t random_packing(Particles& p, std::size_t n, double r_mean, double dispersion,
                           const Vec3& lo, const Vec3& hi, double max_overlap, Rng& rng);

/// Contact parameters of the tests: k_n = 1, k_t = 2/7, restitution e, friction mu (walls too).
ContactParams contact_params(double e, double mu);

/// Energies of a dry system (no cohesion): kinetic (translation + rotation, locked rotations
/// skipped), gravitational -sum m g.x, and elastic (1/2 k_n delta^2 for every overlapping pair or
/// wall contact, 1/2 k_t |xi|^2 for every stored tangential displacement).
struct Energies {
  double kinetic = 0.0, gravity = 0.0, normal_spring = 0.0, tangential_spring = 0.0;
  double total() const { return kinetic + gravity + normal_spring + tangential_spring; }
};
Energies energies(const System& s, const Vec3& g);

/// Slot of every id: slot_of[id] = slot (ids must be 0..n-1).
std::vector<std::size_t> slots_by_id(const Particles& p);

/// Total linear momentum.
Vec3 momentum(const Particles& p);

/// The two arrays are equal byte for byte (bitwise comparisons of states). (Empty arrays may
/// have no storage: memcmp must not see their null pointers.)
template <class T>
bool same_bytes(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

/// Reduced units of 1 mm glass spheres (2500 kg/m^3) with kappa = k_n D / (m g) = 2e5, the
/// presets' stiffness: what the cohesion tests convert their SI inputs with.
Units glass_units();

}  // namespace tiltdem::test
