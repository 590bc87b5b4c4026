#include "core/particles.hpp"

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

namespace tiltdem {

namespace {
template <class F>
void for_each_array(Particles& p, F&& f) {
  f(p.x), f(p.y), f(p.z), f(p.vx), f(p.vy), f(p.vz), f(p.wx), f(p.wy), f(p.wz);
  f(p.fx), f(p.fy), f(p.fz), f(p.tx), f(p.ty), f(p.tz);
  f(p.radius), f(p.mass), f(p.inv_mass), f(p.inv_inertia), f(p.id);
  f(p.x0), f(p.y0), f(p.z0);
}
}  // namespace

std::size_t Particles::add(const Vec3& pos, double r, double density, std::int64_t pid) {
  const std::size_t k = size();
  const std::int64_t v = pid >= 0 ? pid : static_cast<std::int64_t>(k);
  if (v > max_id)  // (checked first: a refused particle leaves every array as it was)
    throw std::out_of_range("Particles::add: particle id " + std::to_string(v) +
                            " does not fit 32 bits (at most " + std::to_string(max_id) + ")");
  const double m = 4.0 / 3.0 * std::numbers::pi * r * r * r * density;
  x.push_back(pos.x), y.push_back(pos.y), z.push_back(pos.z);
  for (auto* a : {&vx, &vy, &vz, &wx, &wy, &wz, &fx, &fy, &fz, &tx, &ty, &tz}) a->push_back(0.0);
  radius.push_back(r);
  mass.push_back(m);
  if (!computed_inverses_) {
    inv_mass.push_back(sphere_inv_mass(m));
    inv_inertia.push_back(sphere_inv_inertia(m, r));
  }
  id.push_back(static_cast<std::int32_t>(v));
  x0.push_back(to_reference_units(pos.x));
  y0.push_back(to_reference_units(pos.y));
  z0.push_back(to_reference_units(pos.z));
  return k;
}

void Particles::clear() {
  for_each_array(*this, [](auto& a) { a.clear(); });
  computed_inverses_ = false;
}

void Particles::reserve(std::size_t n) {
  for_each_array(*this, [&](auto& a) {
    const void* v = &a;
    if (!(computed_inverses_ && (v == &inv_mass || v == &inv_inertia))) a.reserve(n);
  });
}

bool Particles::compute_inverses() {
  if (computed_inverses_) return true;
  for (std::size_t i = 0; i < size(); ++i)
    if (inv_mass[i] != sphere_inv_mass(mass[i]) ||
        inv_inertia[i] != sphere_inv_inertia(mass[i], radius[i]))
      return false;
  std::vector<double>().swap(inv_mass);
  std::vector<double>().swap(inv_inertia);
  computed_inverses_ = true;
  return true;
}

void Particles::store_inverses() {
  if (!computed_inverses_) return;
  inv_mass.resize(size());
  inv_inertia.resize(size());
  for (std::size_t i = 0; i < size(); ++i) {
    inv_mass[i] = sphere_inv_mass(mass[i]);
    inv_inertia[i] = sphere_inv_inertia(mass[i], radius[i]);
  }
  computed_inverses_ = false;
}

void Particles::permute(std::span<const std::uint32_t> order) {
  for_each_array(*this, [&](auto& a) {
    if (a.empty()) return;  // inverses that are computed
    auto tmp = a;
    for (std::size_t k = 0; k < order.size(); ++k) a[k] = tmp[order[k]];
  });
}

void Particles::remove_if(std::span<const std::uint8_t> flags) {
  for_each_array(*this, [&](auto& a) {
    std::size_t w = 0;
    for (std::size_t k = 0; k < a.size(); ++k)
      if (!flags[k]) a[w++] = a[k];
    a.resize(w);
  });
}

std::int32_t Particles::to_reference_units(double c) {
  constexpr double hi = std::numeric_limits<std::int32_t>::max();
  const double u = std::nearbyint(c / reference_quantum);  // exact scaling by a power of two
  if (!(u > -hi)) return -std::numeric_limits<std::int32_t>::max();  // (and NaN)
  return u < hi ? static_cast<std::int32_t>(u) : std::numeric_limits<std::int32_t>::max();
}

void Particles::set_reference_positions() {
  for (std::size_t i = 0; i < size(); ++i) set_reference(i, pos(i));
}

}  // namespace tiltdem
