#include "contact/cohesion.hpp"

#include <fmt/format.h>

#include <cmath>
#include <stdexcept>

namespace tiltdem {

BondParams make_bond_params(double strength_si, const Units& units, double kn_reduced) {
  if (!(strength_si > 0.0))
    throw std::invalid_argument(
        fmt::format("bonds.strength = {} N must be > 0 when bonds are enabled", strength_si));
  BondParams b;
  b.enabled = true;
  b.strength = strength_si / units.force();
  b.range = 2.0 * b.strength / kn_reduced;
  return b;
}

namespace {

template <class F>
double with_shape(const CapillaryParams& p, F&& f) {
  switch (p.model) {
    case CapillaryModel::linear:
      return f(LinearShape{});
    case CapillaryModel::exponential:
      return f(ExponentialShape{});
    case CapillaryModel::willett:
      return f(WillettShape{});
    case CapillaryModel::mikami:
      return f(MikamiShape{});
    case CapillaryModel::none:
      break;
  }
  return 0.0;
}

}  // namespace

double capillary_rupture_distance(const CapillaryParams& p, const PairKinematics& k) {
  return with_shape(p, [&](auto shape) { return decltype(shape)::rupture(p, k); });
}

double capillary_contact_force(const CapillaryParams& p, const PairKinematics& k) {
  return with_shape(p, [&](auto shape) { return decltype(shape)::force(p, k, 0.0); });
}

double capillary_bridge_force(const CapillaryParams& p, const PairKinematics& k, double s) {
  return with_shape(p, [&](auto shape) {
    using S = decltype(shape);
    if (s >= S::rupture(p, k)) return 0.0;
    return S::force(p, k, std::max(s, 0.0));
  });
}

CapillaryResolution check_capillary_resolution(const CapillaryParams& p, double dt, double r_min,
                                               double m_min, double v_typ) {
  CapillaryResolution res;
  if (p.model == CapillaryModel::none) return res;
  // The smallest sphere pair, and the smallest sphere on a wall when wall bridges act.
  struct Case {
    PairKinematics k;
    double m_eff;
  };
  std::vector<Case> cases;
  PairKinematics k{};
  k.r_i = r_min;
  k.r_j = r_min;
  k.r_h = r_min;
  cases.push_back({k, 0.5 * m_min});
  if (p.walls) {
    k.r_j = 0.0;
    k.r_h = 2.0 * r_min;
    cases.push_back({k, m_min});
  }
  double worst_ratio = -1.0;  // smallest m_eff / k_cap
  for (const Case& c : cases) {
    const double f0 = capillary_contact_force(p, c.k);
    const double rupt = capillary_rupture_distance(p, c.k);
    if (!(f0 > 0.0) || !(rupt > 0.0)) continue;
    // Slope at s = 0+ (exact for the linear law; the other laws are steepest there).
    const double h = 1e-7 * rupt;
    const double kc = (f0 - capillary_bridge_force(p, c.k, h)) / h;
    if (!(kc > 0.0)) continue;
    const double ratio = c.m_eff / kc;
    if (worst_ratio < 0.0 || ratio < worst_ratio) {
      worst_ratio = ratio;
      res.k_cap = kc;
      res.dt_max = 0.1 * std::sqrt(ratio);
      res.decay_length = f0 / kc;
    }
  }
  if (worst_ratio < 0.0) return res;
  res.decay_min = 10.0 * v_typ * dt;
  const bool linear = p.model == CapillaryModel::linear;
  // Model A: k_cap ~ 1/delta0 and the decay length is delta0 ~ eps_ref. Models B-D: both scale
  // roughly with sqrt(V_b), so the factors on the volume are squared.
  const char* range_key = linear ? "capillary.range_ref_fraction (or capillary.range_scale)"
                                 : "capillary.bridge_volume";
  if (dt > res.dt_max) {
    res.problems.push_back(fmt::format(
        "capillary bridge stiffness k_cap = {:.4g} (reduced) needs dt <= 0.1 sqrt(m_eff/k_cap) = "
        "{:.4g}, but dt = {:.4g}: lower time.dt_fraction by a factor >= {:.3g}, or widen the "
        "range ({} by a factor >= {:.3g})",
        res.k_cap, res.dt_max, dt, dt / res.dt_max, range_key,
        std::pow(dt / res.dt_max, linear ? 2.0 : 4.0)));
  }
  if (res.decay_length < res.decay_min) {
    res.problems.push_back(fmt::format(
        "capillary range unresolved: the force decays over {:.4g} (reduced), less than "
        "10 v_typ dt = {:.4g}, so a separating pair crosses it in under 10 steps: raise {} by a "
        "factor >= {:.3g}, or lower time.dt_fraction by a factor >= {:.3g}",
        res.decay_length, res.decay_min, range_key,
        std::pow(res.decay_min / res.decay_length, linear ? 1.0 : 2.0),
        res.decay_min / res.decay_length));
  }
  return res;
}

}  // namespace tiltdem
