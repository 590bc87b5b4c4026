#include "core/particles.hpp"

#include <numbers>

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
  const double m = 4.0 / 3.0 * std::numbers::pi * r * r * r * density;
  const double inertia = 0.4 * m * r * r;
  x.push_back(pos.x), y.push_back(pos.y), z.push_back(pos.z);
  for (auto* a : {&vx, &vy, &vz, &wx, &wy, &wz, &fx, &fy, &fz, &tx, &ty, &tz}) a->push_back(0.0);
  radius.push_back(r);
  mass.push_back(m);
  inv_mass.push_back(1.0 / m);
  inv_inertia.push_back(1.0 / inertia);
  id.push_back(pid >= 0 ? pid : static_cast<std::int64_t>(k));
  x0.push_back(pos.x), y0.push_back(pos.y), z0.push_back(pos.z);
  return k;
}

void Particles::clear() {
  for_each_array(*this, [](auto& a) { a.clear(); });
}

void Particles::reserve(std::size_t n) {
  for_each_array(*this, [n](auto& a) { a.reserve(n); });
}

void Particles::permute(std::span<const std::uint32_t> order) {
  for_each_array(*this, [&](auto& a) {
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

void Particles::set_reference_positions() {
  x0 = x;
  y0 = y;
  z0 = z;
}

}  // namespace tiltdem
