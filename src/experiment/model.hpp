#pragma once
/// \file The physical model of one run, derived once from the configuration: SI parameters, the
/// reduced units of [Oger] §3.3, the contact parameters and box in reduced units, the time step,
/// and the dimensionless groups of PHYSICS §1 that define the physics.
#include <string>

#include "contact/cohesion.hpp"
#include "contact/contact_params.hpp"
#include "core/units.hpp"
#include "core/vec3.hpp"
#include "geometry/walls.hpp"

namespace tiltdem {

class Config;

struct Model {
  // SI inputs (resolved).
  double d_mean = 1e-3;  // mean diameter D̄ [m]
  double dispersion = 0.05;
  double density = 2500;  // [kg/m^3]
  double g = 9.81;        // [m/s^2]
  double kn = 0;          // normal stiffness [N/m]
  double restitution = 0.8;
  double mu = 0.4, mu_wall = 0.4;
  double tilt_rate = 2.0;  // [deg/s]
  double m_mean = 0;       // mass of a sphere of diameter D̄ [kg]

  Units units;            // reduced units (D_max, M_max, sqrt(M/k_n))
  ContactParams contact;  // reduced
  Box box;                // reduced
  double dt = 0;          // reduced
  double tc = 0;          // collision time of the two smallest spheres, reduced
  double r_mean = 0;      // mean radius, reduced
  double g_reduced = 0;   // |g| in reduced units
  double skin = 0;        // Verlet skin, reduced

  // Cohesion (PHYSICS §5, paper §3.2), reduced units; capillary.model none = dry.
  CohesionSettings cohesion;
  CapillaryInputs capillary_inputs;  // SI inputs, for the header and docs
  std::string capillary_model = "none";
  bool humidify_distant = false;   // also bridge pairs with 0 < s < range at humidify
  bool bonds_at_humidify = false;  // bonds.form_at = humidify (else after settling)

  // Dimensionless groups (PHYSICS §1).
  double kappa = 0;           // k_n D̄ / (m̄ g)
  double omega_group = 0;     // Ω sqrt(D̄/g), Ω in rad/s
  double bond_number = 0;     // Bo = f_m / (m̄ g) for a pair of mean spheres (0 if dry)
  double range_fraction = 0;  // ε = δ₀ / R̄ (model A)
  double bridge_work = 0;     // w = ½ f_m δ₀ / (m̄ g D̄)
  bool humid() const { return cohesion.capillary.model != CapillaryModel::none; }

  /// Gravity in the box frame at tilt angle alpha [deg], reduced units (PHYSICS §4).
  Vec3 gravity(double alpha_deg) const;
  /// The one-line header of dimensionless groups printed when a run starts.
  std::string header_line() const;
  /// The cohesion groups (Bo, ε, w) and the capillary parameters, or "dry".
  std::string cohesion_line() const;
  /// A few lines with the SI values and the reduced units.
  std::string describe() const;
};

/// Builds the model; throws ConfigError for a bad combination (e.g. dt > t_c/10 without force).
Model build_model(const Config& cfg);

}  // namespace tiltdem
