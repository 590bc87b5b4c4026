#include "prepare/settle.hpp"

#include <algorithm>
#include <cmath>

namespace tiltdem {

double max_speed(const Particles& p) {
  double m = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i)
    m = std::max(m, p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i] + p.vz[i] * p.vz[i]);
  return std::sqrt(m);
}

SettleReport settle(System& sys, const Vec3& g, const SettleCriteria& c,
                    const std::function<bool()>& stop,
                    const std::function<void(const SettleReport&)>& progress) {
  SettleReport r;
  const double t0 = sys.time;
  const int every = std::max(1, c.check_every);
  while (true) {
    for (int k = 0; k < every; ++k) sys.step(g);
    r.steps += static_cast<std::uint64_t>(every);
    r.time = sys.time - t0;
    r.max_speed = max_speed(sys.particles);
    r.ek_norm = sys.kinetic_energy() / c.ek_scale;
    r.max_overlap = sys.contact_stats().max_overlap;
    if (progress) progress(r);
    if (r.max_speed < c.v_rest && r.ek_norm < c.ek_rest) {
      r.converged = true;
      break;
    }
    if (stop && stop()) {
      r.interrupted = true;
      break;
    }
    if (c.max_time > 0 && r.time >= c.max_time) break;
  }
  return r;
}

}  // namespace tiltdem
