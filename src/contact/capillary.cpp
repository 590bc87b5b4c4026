#include "contact/capillary.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace tiltdem {

namespace capillary {

double kelvin_radius(double rh, double surface_tension, double molar_volume, double temperature) {
  if (rh <= 0.0) return 0.0;
  if (rh >= 1.0) return std::numeric_limits<double>::infinity();
  return surface_tension * molar_volume / (gas_constant * temperature * std::log(1.0 / rh));
}

double charlaix_fit(double x, const std::array<double, 3>& alpha) {
  return alpha[0] + alpha[1] * std::sqrt(x) + alpha[2] * x;
}

double fm_ratio(double kelvin_radius, double norm_length, const std::array<double, 3>& alpha) {
  return std::clamp(charlaix_fit(kelvin_radius / norm_length, alpha), 0.0, 1.0);
}

double physical_range(RangeConvention convention, double fm_ratio, double kelvin_radius,
                      double cos_theta) {
  return convention == RangeConvention::paper ? fm_ratio * kelvin_radius
                                              : 2.0 * kelvin_radius * cos_theta;
}

double linear_force(double s, double f_m, double delta0) {
  if (s <= 0.0) return f_m;
  if (s >= delta0) return 0.0;
  return f_m * (1.0 - s / delta0);
}

double lian_rupture_distance(double volume, double theta) {
  return (1.0 + 0.5 * theta) * std::cbrt(volume);
}

double exponential_length(double r1, double r2, double volume, double c) {
  const double ratio = std::max(r1 / r2, r2 / r1);
  return c / std::sqrt(ratio) * std::sqrt(volume / harmonic_radius(r1, r2));
}

double exponential_force(double s, double r1, double r2, double surface_tension, double theta,
                         double volume, double c) {
  if (s >= lian_rupture_distance(volume, theta)) return 0.0;
  const double kappa = 2.0 * std::numbers::pi * surface_tension * std::cos(theta);
  const double f = kappa * std::sqrt(r1 * r2);
  if (s <= 0.0) return f;
  return f * std::exp(-s / exponential_length(r1, r2, volume, c));
}

double willett_rupture_distance(double r_h, double volume, double theta) {
  const double v = volume / (r_h * r_h * r_h);
  return r_h * (1.0 + 0.5 * theta) * (std::cbrt(v) + 0.1 * std::cbrt(v * v));
}

double willett_force(double s, double r_h, double surface_tension, double theta, double volume) {
  if (s >= willett_rupture_distance(r_h, volume, theta)) return 0.0;
  const double f0 = contact_force(surface_tension, std::cos(theta), r_h);
  if (s <= 0.0) return f0;
  const double sh = s * std::sqrt(r_h / volume);
  return f0 / (1.0 + 1.05 * sh + 2.5 * sh * sh);
}

double mikami_force(double s, double r1, double r2, double surface_tension, double theta,
                    double volume) {
  if (s >= lian_rupture_distance(volume, theta)) return 0.0;
  const double big = std::max(r1, r2);
  const double lv = std::log(volume / (big * big * big));
  const double a = -1.1 * std::pow(volume / (big * big * big), -0.53);
  const double b = (-0.148 * lv - 0.96) * theta * theta - 0.0082 * lv + 0.48;
  const double c = 0.0018 * lv + 0.078;
  const double sh = std::max(s, 0.0) / big;
  return std::numbers::pi * surface_tension * std::sqrt(r1 * r2) * (c + std::exp(a * sh + b));
}

}  // namespace capillary

namespace {

[[noreturn]] void bad(const std::string& what) {
  throw std::invalid_argument(what);
}

double linear_range_phys(const CapillaryInputs& in, double rh) {
  const double rk =
      capillary::kelvin_radius(rh, in.surface_tension, in.molar_volume, in.temperature);
  const double ratio = capillary::fm_ratio(rk, in.norm_length, in.alpha);
  return capillary::physical_range(in.range_convention, ratio, rk, std::cos(in.contact_angle));
}

}  // namespace

double range_scale_from_reference(const CapillaryInputs& in) {
  if (in.range_scale > 0.0) return in.range_scale;
  if (!(in.range_ref_humidity > 0.0 && in.range_ref_humidity < 1.0))
    bad(fmt::format("capillary.range_ref_humidity = {} must lie in (0, 1)", in.range_ref_humidity));
  if (!(in.range_ref_fraction > 0.0))
    bad(fmt::format("capillary.range_ref_fraction = {} must be > 0", in.range_ref_fraction));
  const double phys = linear_range_phys(in, in.range_ref_humidity);
  if (!(phys > 0.0) || !std::isfinite(phys))
    bad(fmt::format("capillary.range_ref_humidity = {} gives a zero or infinite physical range",
                    in.range_ref_humidity));
  return in.range_ref_fraction * in.mean_radius / phys;
}

LinearModelRow linear_model_row(const CapillaryInputs& in, double humidity) {
  LinearModelRow row{};
  row.humidity = humidity;
  row.kelvin_radius =
      capillary::kelvin_radius(humidity, in.surface_tension, in.molar_volume, in.temperature);
  row.fm_ratio = capillary::fm_ratio(row.kelvin_radius, in.norm_length, in.alpha);
  row.range_phys = capillary::physical_range(in.range_convention, row.fm_ratio, row.kelvin_radius,
                                             std::cos(in.contact_angle));
  row.delta0_over_rmean = range_scale_from_reference(in) * row.range_phys / in.mean_radius;
  return row;
}

std::string linear_model_table(const CapillaryInputs& in, const std::vector<double>& humidities) {
  std::string out =
      "| RH | r_K [nm] | f_m/f₀ | δ₀,phys [nm] | δ₀/R̄ (DEM) |\n|---|---|---|---|---|\n";
  for (const double rh : humidities) {
    const LinearModelRow r = linear_model_row(in, rh);
    out += fmt::format("| {:.2f} | {:.3f} | {:.3f} | {:.3f} | {:.4f} |\n", r.humidity,
                       r.kelvin_radius * 1e9, r.fm_ratio, r.range_phys * 1e9, r.delta0_over_rmean);
  }
  return out;
}

CapillaryParams make_capillary_params(const CapillaryInputs& in, const Units& u) {
  CapillaryParams p;
  p.model = in.model;
  p.form_on = in.form_on;
  p.coulomb_normal = in.coulomb_normal;
  p.walls = in.walls;
  if (in.model == CapillaryModel::none) return p;

  if (!(in.surface_tension > 0.0))
    bad(fmt::format("capillary.surface_tension = {} must be > 0", in.surface_tension));
  if (!(in.contact_angle >= 0.0 && in.contact_angle < 0.5 * std::numbers::pi))
    bad(fmt::format("capillary.contact_angle = {} deg must lie in [0, 90)",
                    in.contact_angle * 180.0 / std::numbers::pi));
  if (!(in.strength_scale > 0.0))
    bad(fmt::format("capillary.strength_scale = {} must be > 0", in.strength_scale));
  if (!(in.mean_radius > 0.0))
    bad(fmt::format("grains.diameter: mean radius {} m must be > 0", in.mean_radius));
  p.theta = in.contact_angle;
  const double cos_theta = std::cos(in.contact_angle);
  const double gamma = in.surface_tension / u.stiffness();  // reduced force / reduced length
  p.f0_per_rh = in.strength_scale * 2.0 * std::numbers::pi * gamma * cos_theta;
  const double r_min = (in.min_radius > 0.0 ? in.min_radius : in.mean_radius) / u.length;

  switch (in.model) {
    case CapillaryModel::linear: {
      if (!(in.humidity >= 0.0 && in.humidity < 1.0))
        bad(fmt::format("capillary.humidity = {} must lie in [0, 1)", in.humidity));
      if (!(in.norm_length > 0.0))
        bad(fmt::format("capillary.norm_length = {} m must be > 0", in.norm_length));
      p.kelvin_radius_si = capillary::kelvin_radius(in.humidity, in.surface_tension,
                                                    in.molar_volume, in.temperature);
      p.fm_ratio = capillary::fm_ratio(p.kelvin_radius_si, in.norm_length, in.alpha);
      p.range_phys_si =
          capillary::physical_range(in.range_convention, p.fm_ratio, p.kelvin_radius_si, cos_theta);
      p.range_scale = range_scale_from_reference(in);
      p.fm_per_rh = p.f0_per_rh * p.fm_ratio;
      p.delta0 = p.range_scale * p.range_phys_si / u.length;
      p.inv_delta0 = p.delta0 > 0.0 ? 1.0 / p.delta0 : 0.0;
      p.delta0_over_rmean = p.range_scale * p.range_phys_si / in.mean_radius;
      p.max_range = p.delta0;
      return p;
    }
    case CapillaryModel::exponential:
    case CapillaryModel::willett:
    case CapillaryModel::mikami:
      break;
    case CapillaryModel::none:
      return p;
  }
  if (!(in.bridge_volume > 0.0))
    bad(fmt::format("capillary.bridge_volume = {} m^3 must be > 0 for this capillary.model",
                    in.bridge_volume));
  if (in.model == CapillaryModel::exponential && !(in.exponential_c > 0.0))
    bad(fmt::format("exponential decay constant c = {} must be > 0", in.exponential_c));
  const double v = in.bridge_volume / (u.length * u.length * u.length);
  p.volume = v;
  p.lian_rupture = capillary::lian_rupture_distance(v, p.theta);
  p.exp_length_coeff = in.exponential_c * std::sqrt(v);
  p.willett_rupture_a = (1.0 + 0.5 * p.theta) * std::cbrt(v);
  p.willett_rupture_b = (1.0 + 0.5 * p.theta) * 0.1 * std::cbrt(v * v);
  p.inv_sqrt_volume = 1.0 / std::sqrt(v);
  p.mikami_prefactor = in.strength_scale * std::numbers::pi * gamma;
  p.log_volume = std::log(v);
  // Willett's rupture distance grows as R_h shrinks; the smallest R_h of any pair is r_min.
  p.max_range = in.model == CapillaryModel::willett
                    ? p.willett_rupture_a + p.willett_rupture_b / r_min
                    : p.lian_rupture;
  return p;
}

std::string linear_model_csv_versus_humidity(const CapillaryInputs& in) {
  std::string out =
      "rh,kelvin_radius_nm,fm_over_f0,delta0_phys_nm,delta0_over_rmean,slope_over_f0_per_rmean\n";
  for (int k = 1; k <= 35; ++k) {
    const LinearModelRow r = linear_model_row(in, 0.02 * k);
    out += fmt::format("{:.2f},{:.6g},{:.6g},{:.6g},{:.6g},{:.6g}\n", r.humidity,
                       r.kelvin_radius * 1e9, r.fm_ratio, r.range_phys * 1e9, r.delta0_over_rmean,
                       r.fm_ratio / r.delta0_over_rmean);
  }
  return out;
}

std::string linear_model_csv_versus_gap(const CapillaryInputs& in) {
  std::string out = "rh,s_over_rh,f_over_f0\n";
  for (const double rh : {0.2, 0.7}) {
    const LinearModelRow r = linear_model_row(in, rh);
    const double delta0 = r.delta0_over_rmean;  // over R_h = R_mean
    for (int k = -20; k <= 60; ++k) {
      const double s = 0.0005 * k;
      out += fmt::format("{:.1f},{:.4f},{:.6g}\n", rh, s,
                         capillary::linear_force(s, r.fm_ratio, delta0));
    }
  }
  return out;
}

}  // namespace tiltdem
