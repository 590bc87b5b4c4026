#pragma once
/// \file Contact laws as small stateless pieces composed at compile time.
///
/// A pair law is `PairLaw<Tangential, Cohesion>`: the linear spring-dashpot normal force
/// (PHYSICS §2, always present), a tangential policy (PHYSICS §3) and a cohesion policy (PHYSICS
/// §5; `NoCohesion` for dry grains). Each policy declares what it needs:
///  - `needs_history`: whether the stored tangential displacement is used;
///  - `range()`: how far beyond contact (gap s > 0) the law acts, so the neighbour list can
///    extend its cutoff.
/// A cohesion policy may also provide hooks (detected at compile time; defaults in brackets):
///  - `holds_contact(k, flags)`: the contact branch (spring, dashpot, tangential history) also
///    applies at delta <= 0, e.g. for an intact bond [false];
///  - `allow_tension(flags)`: the contact normal force is not clamped at zero [false];
///  - `tangential_cap(k, flags, fn, f_attr)`: the Coulomb limit F_crit [mu max(fn, 0)];
///  - `release(k, flags, fn, sliding)`: after the contact forces are known, whether the cohesive
///    state breaks under them (it clears its flag and returns true); the pair is then evaluated
///    again, in the same step, from the same history, without that state [false];
///  - `apart_without_state_is_idle()`: a pair that does not touch and has no state (flags 0,
///    hence xi = 0) gets no force and keeps no state, whatever its gap; the force loops then skip
///    such pairs without evaluating them [true].
/// Damping never depends on the cohesive force (PHYSICS §5.6).
/// The force loops (engine/forces.hpp) are written once and instantiated per law; there are no
/// per-pair virtual calls. Conventions (PHYSICS.md, header): n points from i to j, overlap
/// delta = R_i + R_j - d, v_c is the velocity of i's contact point relative to j's, forces are
/// the forces on i.
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "contact/contact_params.hpp"
#include "contact/pair_state.hpp"
#include "core/vec3.hpp"

namespace tiltdem {

/// Geometry and kinematics of one pair (sphere-sphere or sphere-wall) at the current step.
struct PairKinematics {
  Vec3 n;        // unit normal from i to j
  double delta;  // overlap (> 0 in contact), gap s = -delta
  double m_eff;  // effective mass (m_i for a wall)
  Vec3 vc;       // contact-point velocity of i relative to j
  double r_i;    // radius of i
  double r_j;    // radius of j (0 for a wall: it has no torque to receive)
  double r_h;    // harmonic-mean radius 2 R_i R_j / (R_i + R_j) (2 R_i for a wall)
  double mu;     // friction coefficient of this pair

  bool is_wall() const { return r_j == 0.0; }
};

/// Result of one pair evaluation. Torque on i is r_i * arm, on j is r_j * arm.
struct PairForce {
  Vec3 force;  // force on i (j receives -force)
  Vec3 arm;    // n x F_t
};

// ---- normal ------------------------------------------------------------------------------
/// Linear spring-dashpot F_n = k_n delta + b_n v_n (> 0 repulsive), PHYSICS §2.2; clamped at
/// zero when the tension cut is on (contact part only, never the cohesive part).
inline double normal_force(const ContactParams& cp, double delta, double vn, double bn,
                           bool allow_tension) {
  const double f = cp.kn * delta + bn * vn;
  return (cp.tension_cut && !allow_tension) ? std::max(f, 0.0) : f;
}

// ---- tangential --------------------------------------------------------------------------
/// Cundall-Strack spring with history and Coulomb cap (PHYSICS §3), frame rotation and cap
/// variant chosen at compile time.
template <HistoryRotation Rotation, CoulombVariant Variant>
struct CundallStrack {
  static constexpr bool needs_history = true;

  /// Updates the stored displacement xi and returns the tangential force on i.
  static Vec3 force(const ContactParams& cp, Vec3& xi, const Vec3& n, const Vec3& vt, double bt,
                    double f_crit, bool& sliding) {
    if constexpr (Rotation == HistoryRotation::rescale) {
      // 1. Keep xi in the tangent plane of the current normal, preserving its magnitude.
      const double xn = dot(xi, n);
      if (std::abs(xn) * cp.kt > 1e-10 * f_crit) {
        const double mag2 = norm2(xi);
        xi -= xn * n;
        const double p2 = norm2(xi);
        xi *= p2 > 0.0 ? std::sqrt(mag2 / p2) : 0.0;
      }
      xi += cp.dt * vt;  // 2. increment
    } else {
      // Older gran/hooke/history: increment, then project without rescaling.
      xi += cp.dt * vt;
      xi -= dot(xi, n) * n;
    }
    if constexpr (Variant == CoulombVariant::lammps) {
      Vec3 ft = -cp.kt * xi - bt * vt;  // 3. trial force
      const double m2 = norm2(ft);
      sliding = m2 > f_crit * f_crit;
      if (sliding) {  // 4. cap; the spring is reset so that it reproduces the capped force
        const double mag = std::sqrt(m2);
        ft *= f_crit / mag;
        xi = -(1.0 / cp.kt) * (ft + bt * vt);
      }
      return ft;
    } else {
      // LIGGGHTS: the spring force alone is compared with the cap; damping dropped when sliding.
      const Vec3 fs = -cp.kt * xi;
      const double m2 = norm2(fs);
      sliding = m2 > f_crit * f_crit;
      if (sliding) {
        xi *= f_crit / std::sqrt(m2);
        return -cp.kt * xi;
      }
      return fs - bt * vt;
    }
  }
};

/// [Oger] Eq. 5 read literally: Coulomb friction opposite to v_t, no spring (PHYSICS §3.2).
struct CoulombNoHistory {
  static constexpr bool needs_history = false;
  static Vec3 force(const ContactParams&, Vec3&, const Vec3&, const Vec3& vt, double bt,
                    double f_crit, bool& sliding) {
    const double v = norm(vt);
    if (v == 0.0) {
      sliding = false;
      return {};
    }
    const double f = bt * v;
    sliding = f > f_crit;
    return (-std::min(f, f_crit) / v) * vt;
  }
};

// ---- cohesion ----------------------------------------------------------------------------
/// Dry grains: no attraction, no range beyond contact.
struct NoCohesion {
  static constexpr bool beyond_contact = false;
  double range() const { return 0.0; }
  /// Attractive normal force magnitude on the pair, given the gap s = -delta; may update the
  /// bridge/bond flags. Called for touching pairs and for pairs whose flags say the law needs it.
  double force(const PairKinematics&, std::uint8_t&) const { return 0.0; }
};

// ---- cohesion hooks, with their defaults ---------------------------------------------------
namespace cohesion_hooks {
template <class C>
bool holds_contact(const C& c, const PairKinematics& k, std::uint8_t flags) {
  if constexpr (requires { c.holds_contact(k, flags); }) {
    return c.holds_contact(k, flags);
  } else {
    return false;
  }
}
template <class C>
bool allow_tension(const C& c, std::uint8_t flags) {
  if constexpr (requires { c.allow_tension(flags); }) {
    return c.allow_tension(flags);
  } else {
    return false;
  }
}
template <class C>
double tangential_cap(const C& c, const PairKinematics& k, std::uint8_t flags, double fn,
                      double f_attr) {
  if constexpr (requires { c.tangential_cap(k, flags, fn, f_attr); }) {
    return c.tangential_cap(k, flags, fn, f_attr);
  } else {
    return k.mu * std::max(fn, 0.0);
  }
}
template <class C>
bool apart_without_state_is_idle(const C& c) {
  if constexpr (requires { c.apart_without_state_is_idle(); }) {
    return c.apart_without_state_is_idle();
  } else {
    return true;
  }
}
template <class C>
bool release(const C& c, const PairKinematics& k, std::uint8_t& flags, double fn, bool sliding) {
  if constexpr (requires { c.release(k, flags, fn, sliding); }) {
    return c.release(k, flags, fn, sliding);
  } else {
    return false;
  }
}
}  // namespace cohesion_hooks

// ---- composition -------------------------------------------------------------------------
template <class Tangential, class Cohesion = NoCohesion>
struct PairLaw {
  using tangential_type = Tangential;
  using cohesion_type = Cohesion;
  Cohesion cohesion{};

  static constexpr bool needs_history = Tangential::needs_history;
  /// Largest gap at which this law can still act.
  double range() const { return cohesion.range(); }
  /// A pair apart (delta <= 0) with flags 0 is left as it is and gets no force (see the hook).
  bool apart_without_state_is_idle() const {
    return cohesion_hooks::apart_without_state_is_idle(cohesion);
  }

  /// Full pair evaluation. Returns false when the pair does not interact (nothing to add).
  /// `flags` and `xi` are the pair's persistent state.
  bool evaluate(const ContactParams& cp, const PairKinematics& k, Vec3& xi, std::uint8_t& flags,
                PairForce& out) const {
    double f_attr = 0.0;
    if constexpr (Cohesion::beyond_contact) {
      f_attr = cohesion.force(k, flags);
    }
    return evaluate_with(cp, k, xi, flags, f_attr, out);
  }

 private:
  bool evaluate_with(const ContactParams& cp, const PairKinematics& k, Vec3& xi,
                     std::uint8_t& flags, double f_attr, PairForce& out) const {
    const bool touching = k.delta > 0.0;
    if (!touching && !cohesion_hooks::holds_contact(cohesion, k, flags)) {
      flags &= static_cast<std::uint8_t>(~(pair_flag::touching | pair_flag::sliding));
      xi = Vec3{};  // PHYSICS §3 step 5: no tangential force out of contact
      if (f_attr == 0.0) return false;
      out.force = f_attr * k.n;
      out.arm = Vec3{};
      return true;
    }
    const double vn = dot(k.vc, k.n);
    const Vec3 vt = k.vc - vn * k.n;
    const double bn = cp.bn(k.m_eff);
    const double fn =
        normal_force(cp, k.delta, vn, bn, cohesion_hooks::allow_tension(cohesion, flags));
    bool sliding = false;
    const double f_crit = cohesion_hooks::tangential_cap(cohesion, k, flags, fn, f_attr);
    const Vec3 xi_before = xi;
    const Vec3 ft = Tangential::force(cp, xi, k.n, vt, cp.bt_over_bn * bn, f_crit, sliding);
    if (cohesion_hooks::release(cohesion, k, flags, fn, sliding)) {
      xi = xi_before;  // the broken state is gone: same step, dry law, same history
      return evaluate_with(cp, k, xi, flags, f_attr, out);
    }
    flags = static_cast<std::uint8_t>((flags & ~(pair_flag::sliding | pair_flag::touching)) |
                                      (touching ? pair_flag::touching : 0) |
                                      (sliding ? pair_flag::sliding : 0));
    out.force = (f_attr - fn) * k.n + ft;
    out.arm = cross(k.n, ft);
    return true;
  }
};

}  // namespace tiltdem
