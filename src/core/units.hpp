#pragma once
// Reduced units of [Oger] §3.3: length D (diameter of the largest sphere), mass M (mass of the
// largest sphere), time sqrt(M/K) with K the normal contact stiffness k_n. Everything inside the
// engine is in these units; configuration, outputs and files are SI. Convert only at interfaces.
#include <cmath>
#include <numbers>

namespace tiltdem {

struct Units {
  double length = 1.0;  // [m] per reduced length
  double mass = 1.0;    // [kg] per reduced mass
  double time = 1.0;    // [s] per reduced time

  /// Units from the largest diameter [m], grain density [kg/m^3] and normal stiffness [N/m].
  static Units from_physical(double d_max, double density, double k_n) {
    Units u;
    u.length = d_max;
    u.mass = std::numbers::pi / 6.0 * d_max * d_max * d_max * density;
    u.time = std::sqrt(u.mass / k_n);
    return u;
  }

  double velocity() const { return length / time; }
  double acceleration() const { return length / (time * time); }
  double force() const { return mass * length / (time * time); }
  double stiffness() const { return mass / (time * time); }  // N/m
  double damping() const { return mass / time; }             // N s/m
  double energy() const { return force() * length; }
  double density() const { return mass / (length * length * length); }
  double angular_velocity() const { return 1.0 / time; }
};

}  // namespace tiltdem
