#pragma once
// Settling under gravity to the rest criterion of PHYSICS §7.1.6.
#include <cstdint>
#include <functional>

#include "engine/system.hpp"

namespace tiltdem {

struct SettleCriteria {
  double v_rest = 0;      // max |v| threshold (reduced)
  double ek_rest = 1e-8;  // threshold on E_k / (N m̄ g D̄)
  double ek_scale = 1;    // N m̄ g D̄ in reduced units
  double max_time = 0;    // give up once the simulated time (from t = 0) reaches this (reduced)
  int check_every = 200;  // steps between checks
};

struct SettleReport {
  std::uint64_t steps = 0;
  double time = 0;         // reduced
  double max_speed = 0;    // reduced
  double ek_norm = 0;      // E_k / (N m̄ g D̄)
  double max_overlap = 0;  // reduced
  bool converged = false;
  bool interrupted = false;
};

/// Steps `sys` under constant gravity `g` until both criteria hold (checked every
/// `check_every` steps), max_time passes, or `stop()` returns true.
SettleReport settle(System& sys, const Vec3& g, const SettleCriteria& c,
                    const std::function<bool()>& stop = {},
                    const std::function<void(const SettleReport&)>& progress = {});

double max_speed(const Particles& p);

}  // namespace tiltdem
