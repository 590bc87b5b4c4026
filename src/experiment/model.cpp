#include "experiment/model.hpp"

#include <fmt/format.h>

#include <cmath>
#include <numbers>

#include "io/config.hpp"

namespace tiltdem {

namespace {
constexpr double deg = std::numbers::pi / 180.0;
}

Vec3 Model::gravity(double alpha_deg) const {
  const double a = alpha_deg * deg;
  return {g_reduced * std::sin(a), 0.0, -g_reduced * std::cos(a)};
}

Model build_model(const Config& cfg) {
  Model m;
  m.d_mean = cfg.num("grains.diameter");
  m.dispersion = cfg.num("grains.dispersion");
  m.density = cfg.num("grains.density");
  m.g = cfg.num("gravity.g");
  m.restitution = cfg.num("contact.restitution");
  m.mu = cfg.num("contact.friction");
  m.mu_wall = effective_wall_friction(cfg);
  m.tilt_rate = cfg.num("tilt.rate");
  m.m_mean = std::numbers::pi / 6.0 * std::pow(m.d_mean, 3) * m.density;
  const double stiffness = cfg.num("contact.stiffness");
  m.kn = stiffness > 0 ? stiffness : cfg.num("contact.kappa") * m.m_mean * m.g / m.d_mean;
  m.kappa = m.kn * m.d_mean / (m.m_mean * m.g);

  const double d_max = m.d_mean * (1.0 + m.dispersion);
  m.units = Units::from_physical(d_max, m.density, m.kn);
  const Units& u = m.units;

  ContactParams& cp = m.contact;
  cp.kn = 1.0;
  cp.kt = cfg.num("contact.kt_over_kn");
  cp.bt_over_bn = cfg.num("contact.bt_over_bn");
  cp.mu = m.mu;
  cp.mu_wall = m.mu_wall;
  cp.tension_cut = cfg.flag("contact.tension_cut");
  cp.set_restitution(m.restitution);
  const std::string& tang = cfg.str("contact.tangential");
  cp.tangential = tang == "no_history" ? TangentialModel::no_history : TangentialModel::history;
  cp.rotation = cfg.str("contact.history_rotation") == "project_only"
                    ? HistoryRotation::project_only
                    : HistoryRotation::rescale;
  cp.coulomb =
      cfg.str("contact.coulomb_variant") == "liggghts" ? CoulombVariant::liggghts : CoulombVariant::lammps;

  // Time step from the collision time of the two smallest spheres (PHYSICS §2.3).
  const double d_min_red = (1.0 - m.dispersion) / (1.0 + m.dispersion);
  const double m_min_red = std::pow(d_min_red, 3);  // mass of the smallest sphere / M_max
  m.tc = cp.collision_time(0.5 * m_min_red);
  const double frac = cfg.num("time.dt_fraction");
  if (frac > 0.1 && !cfg.flag("time.force"))
    throw ConfigError(cfg.problem(
        "time.dt_fraction",
        fmt::format("dt = t_c/{:.3g} is too large for the stiffness (t_c = {:.4g} s)", 1.0 / frac,
                    m.tc * u.time),
        "<= 0.1 (the paper uses 0.02)",
        "set time.dt_fraction <= 0.1, or pass --set time.force=true to run anyway"));
  m.dt = frac * m.tc;
  cp.dt = m.dt;

  m.r_mean = 0.5 * m.d_mean / u.length;
  m.g_reduced = m.g / u.acceleration();
  m.skin = cfg.num("neighbor.skin") * m.d_mean / u.length;
  const double unit_len = cfg.str("box.unit") == "m" ? 1.0 / u.length : m.r_mean;
  m.box.lx = cfg.num("box.length") * unit_len;
  m.box.ly = cfg.num("box.width") * unit_len;
  m.box.height = cfg.num("box.height") * unit_len;
  m.omega_group = m.tilt_rate * deg * std::sqrt(m.d_mean / m.g);
  return m;
}

std::string Model::header_line() const {
  return fmt::format(
      "groups: kappa={:.4g} e={:.3g} mu={:.3g} mu_wall={:.3g} Omega*sqrt(D/g)={:.3g} L/D={:.3g} "
      "W/D={:.3g} H/D={:.3g} sigma_R={:.3g} dt=t_c/{:.3g}",
      kappa, restitution, mu, mu_wall, omega_group, box.lx / (2 * r_mean), box.ly / (2 * r_mean),
      box.height / (2 * r_mean), dispersion, tc / dt);
}

std::string Model::describe() const {
  return fmt::format(
      "model: D={:.4g} m, rho={:.4g} kg/m3, k_n={:.4g} N/m, g={:.4g} m/s2, t_c={:.4g} s, "
      "dt={:.4g} s; reduced units: length {:.4g} m, mass {:.4g} kg, time {:.4g} s",
      d_mean, density, kn, g, tc * units.time, dt * units.time, units.length, units.mass,
      units.time);
}

}  // namespace tiltdem
