#pragma once
/// \file Capillary (pendular liquid-bridge) adhesion, PHYSICS §5.
///
/// Two layers:
///  - `capillary::` free functions: the formulas in SI units, pure (no state), for the tests, the
///    tables of docs/humidity.md and the run header;
///  - `CapillaryParams`: everything the cohesion policies (contact/cohesion.hpp) need, in the
///    engine's reduced units, precomputed once per run by `make_capillary_params` so that per pair
///    only the pair's radii enter (model A: f_m = fm_per_rh * R_h, one constant range delta0).
///
/// Sign convention: a capillary force is the magnitude (>= 0) of an attraction along n.
/// Gap s = -delta (> 0: separated). R_h = 2 R_i R_j / (R_i + R_j) (2 R_i for a wall).
#include <array>
#include <cstdint>
#include <numbers>
#include <string>
#include <vector>

#include "core/units.hpp"

namespace tiltdem {

/// Which bridge force law (PHYSICS §5.2 model A = linear, §5.4 B, C, D).
enum class CapillaryModel : std::uint8_t { none, linear, exponential, willett, mikami };
/// Physical zero-force gap of the linear law (PHYSICS §5.2): (f_m/f_0) r_K or 2 r_K cos(theta).
enum class RangeConvention : std::uint8_t { paper, derjaguin };
/// When a bridge forms (PHYSICS §5.5.1): at contact (hysteresis, default) or within the rupture
/// distance (LIGGGHTS washino-like, no hysteresis).
enum class BridgeFormation : std::uint8_t { contact, distance };
/// Normal force entering the Coulomb limit mu F_n,c (PHYSICS §5.6).
enum class CoulombNormal : std::uint8_t { contact, total, jkr_like };

namespace capillary {

inline constexpr double gas_constant = 8.314462618;  // J/(mol K)

/// Kelvin radius r_K = gamma V_m / (R T ln(1/RH)) [m] (cylindrical-meniscus convention,
/// PHYSICS §5.1). 0 for RH <= 0, +inf for RH >= 1.
double kelvin_radius(double rh, double surface_tension, double molar_volume, double temperature);

/// Harmonic-mean radius 2 r1 r2 / (r1 + r2).
inline double harmonic_radius(double r1, double r2) {
  return 2.0 * r1 * r2 / (r1 + r2);
}

/// Contact adhesion force f_0 = 2 pi gamma cos(theta) R_h [N] (Derjaguin limit, PHYSICS §5.1).
inline double contact_force(double surface_tension, double cos_theta, double r_h) {
  return 2.0 * std::numbers::pi * surface_tension * cos_theta * r_h;
}

/// Charlaix-Crassous fit alpha0 + alpha1 sqrt(x) + alpha2 x ([Oger] Eq. 13 with x = r_K/l_n,
/// PHYSICS §0 A4), unclamped.
double charlaix_fit(double x, const std::array<double, 3>& alpha);

/// f_m / f_0 of model A before the strength scale: the fit at x = r_K / l_n, clamped to [0, 1].
double fm_ratio(double kelvin_radius, double norm_length, const std::array<double, 3>& alpha);

/// Physical zero-force gap delta_0,phys [m] of model A (PHYSICS §5.2).
double physical_range(RangeConvention convention, double fm_ratio, double kelvin_radius,
                      double cos_theta);

/// Model A force of an existing bridge at gap s: f_m for s <= 0, f_m (1 - s/delta0) for
/// 0 < s < delta0, 0 beyond. Any consistent unit system.
double linear_force(double s, double f_m, double delta0);

/// Lian-Thornton-Adams rupture distance (1 + theta/2) V^(1/3) (theta in rad), models B and D.
double lian_rupture_distance(double volume, double theta);

/// Model B (Richefeu et al. 2006): kappa R exp(-s/lambda), kappa = 2 pi gamma cos(theta),
/// R = sqrt(r1 r2), lambda = c r^(-1/2) sqrt(V/R_h), r = max(r1/r2, r2/r1); s <= 0 gives the
/// s = 0 value; 0 at and beyond the Lian rupture distance.
double exponential_length(double r1, double r2, double volume, double c);
double exponential_force(double s, double r1, double r2, double surface_tension, double theta,
                         double volume, double c);

/// Model C (Willett et al. 2000, closed form): 2 pi R gamma cos(theta) / (1 + 1.05 s^ + 2.5 s^2),
/// s^ = s sqrt(R/V), R = R_h; 0 at and beyond the Willett rupture distance
/// R (1 + theta/2) (V*^(1/3) + 0.1 V*^(2/3)), V* = V/R^3.
double willett_rupture_distance(double r_h, double volume, double theta);
double willett_force(double s, double r_h, double surface_tension, double theta, double volume);

/// Model D (Mikami et al. 1998 as regressed by Soulie et al. 2006): pi gamma sqrt(r1 r2)
/// [C + exp(A s/R2 + B)], R2 = larger radius, V* = V/R2^3, A = -1.1 V*^-0.53,
/// B = (-0.148 ln V* - 0.96) theta^2 - 0.0082 ln V* + 0.48, C = 0.0018 ln V* + 0.078;
/// 0 at and beyond the Lian rupture distance.
double mikami_force(double s, double r1, double r2, double surface_tension, double theta,
                    double volume);

}  // namespace capillary

/// The capillary model of one run in SI units, as the configuration gives it.
struct CapillaryInputs {
  CapillaryModel model = CapillaryModel::linear;
  double humidity = 0.70;                                   // RH, fraction
  double surface_tension = 0.0728;                          // gamma [N/m] (water, 20 C)
  double contact_angle = 32.86 * std::numbers::pi / 180.0;  // theta [rad] (cos = 0.84)
  double temperature = 293.15;                              // T [K]
  double molar_volume = 18.05e-6;                           // V_m [m^3/mol]
  std::array<double, 3> alpha{1.0, -0.555, 0.346};          // [Oger] Eq. 13
  double norm_length = 1e-9;  // l_n [m] (PHYSICS §0 A4, paper-literal)
  RangeConvention range_convention = RangeConvention::paper;
  double range_scale = 0.0;          // S; 0 = derive from the reference below (PHYSICS §5.3)
  double range_ref_fraction = 0.02;  // eps_ref = delta0 / R_mean at RH_ref
  double range_ref_humidity = 0.70;  // RH_ref
  double mean_radius = 0.5e-3;       // R_mean [m]
  double min_radius = 0.0;           // smallest radius [m] (Willett range); 0 = mean_radius
  double strength_scale = 1.0;       // f_scale (PHYSICS §5.8), multiplies every model's force
  double bridge_volume = 0.0;        // V_b [m^3] (models B, C, D)
  double exponential_c = 0.9;        // c of model B's decay length [UNVERIFIED]
  BridgeFormation form_on = BridgeFormation::contact;
  bool walls = false;  // sphere-wall bridges (R_h = 2 R_i)
  CoulombNormal coulomb_normal = CoulombNormal::contact;
};

/// Everything the capillary cohesion policies read, in reduced units. Built once per run.
struct CapillaryParams {
  CapillaryModel model = CapillaryModel::none;
  BridgeFormation form_on = BridgeFormation::contact;
  CoulombNormal coulomb_normal = CoulombNormal::contact;
  bool walls = false;
  double theta = 0.0;      // contact angle [rad]
  double f0_per_rh = 0.0;  // f_scale 2 pi gamma cos(theta): f_0 = f0_per_rh * R_h
  // Model A.
  double fm_per_rh = 0.0;   // f_m = fm_per_rh * R_h
  double delta0 = 0.0;      // DEM range (the same for every pair)
  double inv_delta0 = 0.0;  // 1/delta0 (0 when delta0 = 0)
  // Models B-D.
  double volume = 0.0;             // V_b
  double lian_rupture = 0.0;       // (1 + theta/2) V^(1/3)
  double exp_length_coeff = 0.0;   // c sqrt(V): lambda = exp_length_coeff r^-1/2 / sqrt(R_h)
  double willett_rupture_a = 0.0;  // (1 + theta/2) V^(1/3)
  double willett_rupture_b = 0.0;  // (1 + theta/2) 0.1 V^(2/3): s_rupt = a + b / R_h
  double inv_sqrt_volume = 0.0;    // 1/sqrt(V)
  double mikami_prefactor = 0.0;   // f_scale pi gamma
  double log_volume = 0.0;         // ln V
  double max_range = 0.0;          // largest rupture distance of any pair (neighbour range)
  // For the run header and docs (SI / dimensionless), model A only.
  double kelvin_radius_si = 0.0;   // r_K [m]
  double fm_ratio = 0.0;           // f_m / f_0 before f_scale
  double range_phys_si = 0.0;      // delta0,phys [m]
  double range_scale = 0.0;        // S
  double delta0_over_rmean = 0.0;  // eps = delta0 / R_mean
};

/// Builds the reduced parameters. Throws std::invalid_argument (message names the key) for
/// inputs the chosen model cannot use: RH outside [0, 1), V_b <= 0 for models B-D, a
/// non-positive reference for the range scale, ...
CapillaryParams make_capillary_params(const CapillaryInputs& in, const Units& units);

/// Range amplification S = eps_ref R_mean / delta0,phys(RH_ref) (PHYSICS §5.3), model A.
double range_scale_from_reference(const CapillaryInputs& in);

/// One row of the model-A table of PHYSICS §5.2 / docs/humidity.md.
struct LinearModelRow {
  double humidity;           // RH
  double kelvin_radius;      // r_K [m]
  double fm_ratio;           // f_m / f_0 (before f_scale)
  double range_phys;         // delta0,phys [m]
  double delta0_over_rmean;  // S delta0,phys / R_mean
};
LinearModelRow linear_model_row(const CapillaryInputs& in, double humidity);
/// The table as Markdown (header + one row per humidity), in the digits of PHYSICS §5.2.
std::string linear_model_table(const CapillaryInputs& in, const std::vector<double>& humidities);
/// The data of [Oger] Fig. 9 for model A as CSV (docs/img/fig9_*.csv, tools/plot_capillary_law.py):
/// `versus_humidity`: rh, r_K [nm], f_m/f_0, delta0_phys [nm], delta0/R_mean (DEM), and the
/// slope of the force with separation (f_m/f_0)/(delta0/R_mean), for RH = 0.02, 0.04, ..., 0.70;
/// `versus_gap`: the force f/f_0 against the separation s/R_h (R_h = R_mean, equal spheres; the
/// DEM range, S applied) from -0.01 to 0.03 at RH 0.2 and 0.7 (s < 0: overlap, f = f_m).
std::string linear_model_csv_versus_humidity(const CapillaryInputs& in);
std::string linear_model_csv_versus_gap(const CapillaryInputs& in);

}  // namespace tiltdem
