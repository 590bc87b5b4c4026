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
    // Checks fall on multiples of `every` in the global step count, so a run resumed from a
    // checkpoint takes its decisions at the same steps as an uninterrupted one.
    do {
      // (the state between two checks is read by no one: next_is_step, System::step)
      sys.step(g, (sys.step_count + 1) % static_cast<std::uint64_t>(every) != 0);
      ++r.steps;
    } while (sys.step_count % static_cast<std::uint64_t>(every) != 0);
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
    if (c.max_time > 0 && sys.time >= c.max_time) break;  // absolute: settling starts at t = 0
  }
  return r;
}

}  // namespace tiltdem
