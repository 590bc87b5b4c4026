#pragma once
/// \file Cohesion policies for `PairLaw<Tangential, Cohesion>` (contact/laws.hpp).
///
/// Capillary bridges (PHYSICS §5): `CapillaryLinear` (model A, the default, [Oger] §5.1),
/// `CapillaryExponential` (B, Richefeu/Soulie), `CapillaryWillett` (C), `CapillaryMikami` (D).
/// They share one bridge life cycle (PHYSICS §5.5), `CapillaryBridge<Shape>`:
///  - a bridge forms when the pair touches (delta > 0) and has none (flag `bridge`); with
///    form_on = distance also when the gap is below the rupture distance;
///  - it persists through separation; its force is the shape's F(s), F(s <= 0) = F(0) (constant
///    in contact, continuous at s = 0);
///  - it ruptures (flag cleared, force 0) when s reaches the rupture distance, and re-forms only
///    at the next contact;
///  - sphere-wall bridges only when enabled (R_h = 2 R_i; models B-D use an equivalent pair of
///    equal spheres of radius R_h, a [choice] documented in docs/humidity.md).
/// The capillary force is added unclamped to the (clamped) contact force by PairLaw; the Coulomb
/// limit uses F_n,c per `CoulombNormal` (PHYSICS §5.6).
///
/// Bonds ([Oger] §3.2): `TensileBond<Inner>` — an intact bond (flag `bond`, created by
/// `form_bonds`, prepare/humidify.hpp) keeps the contact spring-dashpot acting in tension and
/// beyond contact, caps the tangential spring-dashpot at the strength instead of mu F_n, and breaks
/// when the tension or the tangential force would exceed the strength; the pair then follows the
/// dry law (with `Inner`, e.g. a capillary bridge, unchanged) from that same step on.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "contact/capillary.hpp"
#include "contact/laws.hpp"
#include "contact/pair_state.hpp"

namespace tiltdem {

// ---- bridge force shapes (reduced units; s >= 0 is the gap, s = 0 in contact) --------------

/// Radii a bridge law sees: the pair's, or for a wall an equivalent pair of equal spheres of
/// radius R_h = 2 R_i (so that F(0) = 2 pi gamma cos(theta) R_h as for model A).
struct BridgeRadii {
  double a, b;
};
inline BridgeRadii bridge_radii(const PairKinematics& k) {
  return k.is_wall() ? BridgeRadii{k.r_h, k.r_h} : BridgeRadii{k.r_i, k.r_j};
}

/// Model A: f_m (1 - s/delta0), PHYSICS §5.2.
struct LinearShape {
  static double rupture(const CapillaryParams& p, const PairKinematics&) { return p.delta0; }
  static double force(const CapillaryParams& p, const PairKinematics& k, double s) {
    return p.fm_per_rh * k.r_h * (1.0 - s * p.inv_delta0);
  }
};

/// Model B: f_0' exp(-s/lambda), f_0' = f_scale 2 pi gamma cos(theta) sqrt(R1 R2),
/// lambda = c r^(-1/2) sqrt(V/R_h), PHYSICS §5.4 B.
struct ExponentialShape {
  static double rupture(const CapillaryParams& p, const PairKinematics&) { return p.lian_rupture; }
  static double force(const CapillaryParams& p, const PairKinematics& k, double s) {
    const BridgeRadii r = bridge_radii(k);
    const double f = p.f0_per_rh * std::sqrt(r.a * r.b);
    if (s <= 0.0) return f;
    const double ratio = std::max(r.a / r.b, r.b / r.a);
    const double lambda = p.exp_length_coeff / std::sqrt(ratio * k.r_h);
    return f * std::exp(-s / lambda);
  }
};

/// Model C: f_0 / (1 + 1.05 s^ + 2.5 s^^2), s^ = s sqrt(R_h/V), PHYSICS §5.4 C.
struct WillettShape {
  static double rupture(const CapillaryParams& p, const PairKinematics& k) {
    return p.willett_rupture_a + p.willett_rupture_b / k.r_h;
  }
  static double force(const CapillaryParams& p, const PairKinematics& k, double s) {
    const double sh = s * std::sqrt(k.r_h) * p.inv_sqrt_volume;
    return p.f0_per_rh * k.r_h / (1.0 + sh * (1.05 + 2.5 * sh));
  }
};

/// Model D: f_scale pi gamma sqrt(R1 R2) [C + exp(A s/R2 + B)], PHYSICS §5.4 D.
struct MikamiShape {
  static double rupture(const CapillaryParams& p, const PairKinematics&) { return p.lian_rupture; }
  static double force(const CapillaryParams& p, const PairKinematics& k, double s) {
    const BridgeRadii r = bridge_radii(k);
    const double big = std::max(r.a, r.b);
    const double lv = p.log_volume - 3.0 * std::log(big);  // ln V*
    const double a = -1.1 * std::exp(-0.53 * lv);
    const double b = (-0.148 * lv - 0.96) * p.theta * p.theta - 0.0082 * lv + 0.48;
    const double c = 0.0018 * lv + 0.078;
    return p.mikami_prefactor * std::sqrt(r.a * r.b) * (c + std::exp(a * s / big + b));
  }
};

// ---- capillary policies -----------------------------------------------------------------------

template <class Shape>
struct CapillaryBridge {
  static constexpr bool beyond_contact = true;
  CapillaryParams p{};

  /// Largest rupture distance of any pair (the neighbour list extends its cutoff by it).
  double range() const { return p.max_range; }
  /// Gap at which this pair's bridge ruptures.
  double rupture_distance(const PairKinematics& k) const { return Shape::rupture(p, k); }
  /// Bridge force in contact (s <= 0), "f_m" of the pair.
  double contact_force(const PairKinematics& k) const { return Shape::force(p, k, 0.0); }

  /// Without a bridge, a pair apart gets none unless bridges form at a distance.
  bool apart_without_state_is_idle() const { return p.form_on != BridgeFormation::distance; }

  /// Attractive force of the pair's bridge; runs the life cycle on the `bridge` flag.
  double force(const PairKinematics& k, std::uint8_t& flags) const {
    if (k.is_wall() && !p.walls) return 0.0;
    const double s = -k.delta;
    const double s_rupt = Shape::rupture(p, k);
    if (!(flags & pair_flag::bridge)) {
      const bool forms = k.delta > 0.0 || (p.form_on == BridgeFormation::distance && s < s_rupt);
      if (!forms) return 0.0;
      flags |= pair_flag::bridge;
    }
    if (s >= s_rupt) {
      flags &= static_cast<std::uint8_t>(~pair_flag::bridge);
      return 0.0;
    }
    return Shape::force(p, k, std::max(s, 0.0));
  }

  /// Coulomb limit mu F_n,c (PHYSICS §5.6); fn is the clamped contact force.
  double tangential_cap(const PairKinematics& k, std::uint8_t flags, double fn,
                        double f_attr) const {
    switch (p.coulomb_normal) {
      case CoulombNormal::total:
        return k.mu * std::max(fn - f_attr, 0.0);
      case CoulombNormal::jkr_like: {
        const double fm = (flags & pair_flag::bridge) ? contact_force(k) : 0.0;
        return k.mu * std::abs(fn - f_attr + 2.0 * fm);
      }
      case CoulombNormal::contact:
        break;
    }
    return k.mu * std::max(fn, 0.0);
  }
};

using CapillaryLinear = CapillaryBridge<LinearShape>;
using CapillaryExponential = CapillaryBridge<ExponentialShape>;
using CapillaryWillett = CapillaryBridge<WillettShape>;
using CapillaryMikami = CapillaryBridge<MikamiShape>;

// ---- bonds ------------------------------------------------------------------------------------

/// Tensile bonds, reduced units.
struct BondParams {
  bool enabled = false;
  double strength = 0.0;  // tensile (and tangential) strength
  double range = 0.0;     // gap beyond which a bond is dropped by the neighbour loop
};

/// Bonds of strength `strength_si` [N]; the range 2 strength/k_n leaves room for the dashpot
/// (a bond holding in quasi-static tension breaks at the gap strength/k_n).
BondParams make_bond_params(double strength_si, const Units& units, double kn_reduced = 1.0);

template <class Inner = NoCohesion>
struct TensileBond {
  static constexpr bool beyond_contact = true;
  BondParams b{};
  Inner inner{};

  double range() const { return std::max(b.range, inner.range()); }
  double force(const PairKinematics& k, std::uint8_t& flags) const {
    if constexpr (Inner::beyond_contact) {
      return inner.force(k, flags);
    } else {
      return 0.0;
    }
  }
  bool holds_contact(const PairKinematics&, std::uint8_t flags) const {
    return (flags & pair_flag::bond) != 0;
  }
  /// A pair without state has no bond (bonds form only at a chosen stage, never in the loop).
  bool apart_without_state_is_idle() const {
    return cohesion_hooks::apart_without_state_is_idle(inner);
  }
  bool allow_tension(std::uint8_t flags) const { return (flags & pair_flag::bond) != 0; }
  double tangential_cap(const PairKinematics& k, std::uint8_t flags, double fn,
                        double f_attr) const {
    if (flags & pair_flag::bond) return b.strength;
    return cohesion_hooks::tangential_cap(inner, k, flags, fn, f_attr);
  }
  /// Breaks the bond when the tension exceeds the strength or the tangential trial force hit the
  /// strength cap.
  bool release(const PairKinematics&, std::uint8_t& flags, double fn, bool sliding) const {
    if (!(flags & pair_flag::bond)) return false;
    if (-fn <= b.strength && !sliding) return false;
    flags &= static_cast<std::uint8_t>(~pair_flag::bond);
    return true;
  }
};

// ---- run-time selection -----------------------------------------------------------------------

/// The cohesion of a run: a capillary model (none = dry) and optionally bonds on top.
struct CohesionSettings {
  CapillaryParams capillary{};
  BondParams bond{};

  bool any() const { return capillary.model != CapillaryModel::none || bond.enabled; }
};

/// Rupture distance and contact force of a pair under the run's capillary model (0 for none).
double capillary_rupture_distance(const CapillaryParams& p, const PairKinematics& k);
double capillary_contact_force(const CapillaryParams& p, const PairKinematics& k);
/// Force of an existing bridge at gap s (s <= 0: contact value; 0 at and beyond rupture).
double capillary_bridge_force(const CapillaryParams& p, const PairKinematics& k, double s);

// ---- resolution (PHYSICS §5.7) ----------------------------------------------------------------

/// Whether the gap branch of the bridge law is resolved by the time step.
struct CapillaryResolution {
  double k_cap = 0.0;         // |dF/ds| at s = 0+ of the stiffest bridge (= f_m/delta0, model A)
  double dt_max = 0.0;        // 0.1 sqrt(m_eff / k_cap)
  double decay_length = 0.0;  // F(0)/k_cap of that bridge (= delta0, model A)
  double decay_min = 0.0;     // 10 v_typ dt
  std::vector<std::string> problems;  // one message per violated requirement: key and fix
  bool ok() const { return problems.empty(); }
};

/// Checks dt <= 0.1 sqrt(m_eff/k_cap) and decay_length >= 10 v_typ dt for the smallest pair
/// (radius r_min, mass m_min each; also sphere-wall when wall bridges are on). Reduced units;
/// v_typ is a typical grain speed (e.g. sqrt(g D_mean)).
CapillaryResolution check_capillary_resolution(const CapillaryParams& p, double dt, double r_min,
                                               double m_min, double v_typ);

}  // namespace tiltdem
