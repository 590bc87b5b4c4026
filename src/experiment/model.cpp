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
  cp.coulomb = cfg.str("contact.coulomb_variant") == "liggghts" ? CoulombVariant::liggghts
                                                                : CoulombVariant::lammps;

  // Time step from the collision time of the two smallest spheres (PHYSICS §2.3).
  const double d_min_red = (1.0 - m.dispersion) / (1.0 + m.dispersion);
  const double m_min_red = std::pow(d_min_red, 3);  // mass of the smallest sphere / M_max
  m.tc = cp.collision_time(0.5 * m_min_red);
  const double frac = cfg.num("time.dt_fraction");
  if (frac > 0.1 && !cfg.flag("time.force"))
    throw ConfigError(
        cfg.problem("time.dt_fraction",
                    fmt::format("dt = t_c/{:.3g} is too large for the stiffness (t_c = {:.4g} s)",
                                1.0 / frac, m.tc * u.time),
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

  // Cohesion.
  const std::string& model_name = cfg.str("capillary.model");
  m.capillary_model = model_name;
  CapillaryInputs& in = m.capillary_inputs;
  in.model = model_name == "linear"        ? CapillaryModel::linear
             : model_name == "exponential" ? CapillaryModel::exponential
             : model_name == "willett"     ? CapillaryModel::willett
             : model_name == "mikami"      ? CapillaryModel::mikami
                                           : CapillaryModel::none;
  in.humidity = cfg.num("capillary.humidity");
  in.surface_tension = cfg.num("capillary.surface_tension");
  in.contact_angle = cfg.num("capillary.contact_angle") * deg;
  in.temperature = cfg.num("capillary.temperature");
  in.molar_volume = cfg.num("capillary.molar_volume");
  const std::vector<double> alpha = cfg.list("capillary.alpha");
  for (std::size_t k = 0; k < 3 && k < alpha.size(); ++k) in.alpha[k] = alpha[k];
  in.norm_length = cfg.num("capillary.norm_length");
  in.range_convention = cfg.str("capillary.range_convention") == "derjaguin"
                            ? RangeConvention::derjaguin
                            : RangeConvention::paper;
  in.range_scale = cfg.num("capillary.range_scale");
  in.range_ref_fraction = cfg.num("capillary.range_ref_fraction");
  in.range_ref_humidity = cfg.num("capillary.range_ref_humidity");
  in.mean_radius = 0.5 * m.d_mean;
  in.min_radius = 0.5 * m.d_mean * (1.0 - m.dispersion);
  in.strength_scale = effective_strength_scale(cfg);
  in.bridge_volume = cfg.num("capillary.bridge_volume");
  in.form_on = cfg.str("capillary.form_on") == "distance" ? BridgeFormation::distance
                                                          : BridgeFormation::contact;
  in.walls = cfg.flag("capillary.walls");
  const std::string& cn = cfg.str("capillary.coulomb_normal");
  in.coulomb_normal = cn == "total"      ? CoulombNormal::total
                      : cn == "jkr_like" ? CoulombNormal::jkr_like
                                         : CoulombNormal::contact;
  m.humidify_distant = cfg.flag("capillary.distant_bridges_at_humidify");
  if (in.model != CapillaryModel::none) {
    try {
      m.cohesion.capillary = make_capillary_params(in, u);
    } catch (const std::invalid_argument& e) {
      throw ConfigError(cfg.problem("capillary.model", e.what(), "", "see docs/humidity.md"));
    }
    const double r_mean_red = m.r_mean;
    const double fm = m.cohesion.capillary.model == CapillaryModel::linear
                          ? m.cohesion.capillary.fm_per_rh * r_mean_red
                          : m.cohesion.capillary.f0_per_rh * r_mean_red;
    const double weight = (m.m_mean / u.mass) * m.g_reduced;
    m.bond_number = fm / weight;
    m.range_fraction = m.cohesion.capillary.delta0 / r_mean_red;
    m.bridge_work = 0.5 * fm * m.cohesion.capillary.delta0 / (weight * 2.0 * r_mean_red);
    // Resolution of the capillary range by the time step (PHYSICS §5.7).
    const double r_min = r_mean_red * (1.0 - m.dispersion);
    const double m_min = std::pow(d_min_red, 3);
    // Typical separation speed of bridged pairs: avalanche surface flow in our runs is ~1 cm/s
    // (mean speeds ~1 mm/s), far below the free-fall scale sqrt(g D) = 0.1 m/s.
    const double v_typ = cfg.num("capillary.resolution_speed") / u.velocity();
    const CapillaryResolution res =
        check_capillary_resolution(m.cohesion.capillary, m.dt, r_min, m_min, v_typ);
    if (!res.ok()) {
      std::string msg;
      for (const auto& p : res.problems) msg += (msg.empty() ? "" : "; ") + p;
      throw ConfigError(cfg.problem("capillary.range_ref_fraction",
                                    "capillary range not resolved by the time step: " + msg, "",
                                    "increase the range or decrease time.dt_fraction"));
    }
  }
  if (cfg.flag("bonds.enabled")) {
    m.cohesion.bond = make_bond_params(cfg.num("bonds.strength"), u, cp.kn);
    m.bonds_at_humidify = cfg.str("bonds.form_at") == "humidify";
  }
  return m;
}

std::string Model::header_line() const {
  return fmt::format(
      "groups: kappa={:.4g} e={:.3g} mu={:.3g} mu_wall={:.3g} Omega*sqrt(D/g)={:.3g} L/D={:.3g} "
      "W/D={:.3g} H/D={:.3g} sigma_R={:.3g} dt=t_c/{:.3g}",
      kappa, restitution, mu, mu_wall, omega_group, box.lx / (2 * r_mean), box.ly / (2 * r_mean),
      box.height / (2 * r_mean), dispersion, tc / dt);
}

std::string Model::cohesion_line() const {
  if (!humid()) return "cohesion: none (dry)";
  const CapillaryParams& c = cohesion.capillary;
  return fmt::format(
      "cohesion: capillary model {}, RH={:.3g}: Bo=f_m/(m g)={:.4g} eps=delta0/R={:.4g} "
      "w=f_m delta0/(2 m g D)={:.4g}; r_K={:.4g} nm, f_m/f_0={:.4g}, range scale S={:.4g}, "
      "f_scale={:.3g}{}",
      capillary_model, capillary_inputs.humidity, bond_number, range_fraction, bridge_work,
      c.kelvin_radius_si * 1e9, c.fm_ratio, c.range_scale, capillary_inputs.strength_scale,
      cohesion.bond.enabled ? ", bonds on" : "");
}

std::string Model::describe() const {
  return fmt::format(
      "model: D={:.4g} m, rho={:.4g} kg/m3, k_n={:.4g} N/m, g={:.4g} m/s2, t_c={:.4g} s, "
      "dt={:.4g} s; reduced units: length {:.4g} m, mass {:.4g} kg, time {:.4g} s",
      d_mean, density, kn, g, tc * units.time, dt * units.time, units.length, units.mass,
      units.time);
}

}  // namespace tiltdem
