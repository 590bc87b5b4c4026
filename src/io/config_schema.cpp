// The one table of configuration keys. Adding a key = adding one row below (and using it).
// Units are SI; angles in degrees; humidity as a fraction. Lengths that scale with the grains are
// given in mean radii (R_mean = D_mean/2) or mean diameters (D_mean), as stated in the unit column.
// docs/configuration.md is checked against this table by tests/unit/test_config.cpp.
#include <fmt/format.h>

#include "io/config.hpp"

namespace tiltdem {
namespace {

constexpr double inf = KeySpec::inf;

struct Range {
  double min = -inf;
  double max = inf;
  bool min_inclusive = true;
  bool max_inclusive = true;
};
Range closed(double a, double b) {
  return {a, b, true, true};
}
Range open(double a, double b) {
  return {a, b, false, false};
}
Range left_open(double a, double b) {
  return {a, b, false, true};
}  // (a, b]
Range right_open(double a, double b) {
  return {a, b, true, false};
}  // [a, b)
Range at_least(double a) {
  return {a, inf, true, false};
}  // [a, inf)
Range above(double a) {
  return {a, inf, false, false};
}  // (a, inf)

KeySpec with_range(KeySpec s, Range r) {
  s.min = r.min;
  s.max = r.max;
  s.min_inclusive = r.min_inclusive;
  s.max_inclusive = r.max_inclusive;
  return s;
}

KeySpec real(std::string_view name, std::string_view unit, double def, Range r,
             std::string_view meaning, std::optional<double> special = std::nullopt) {
  KeySpec s;
  s.name = name;
  s.type = KeyType::real;
  s.unit = unit;
  s.default_value = def;
  s.special = special;
  s.meaning = meaning;
  return with_range(s, r);
}

KeySpec whole(std::string_view name, std::string_view unit, std::int64_t def, Range r,
              std::string_view meaning) {
  KeySpec s;
  s.name = name;
  s.type = KeyType::integer;
  s.unit = unit;
  s.default_value = def;
  s.meaning = meaning;
  return with_range(s, r);
}

KeySpec boolean(std::string_view name, bool def, std::string_view meaning) {
  KeySpec s;
  s.name = name;
  s.type = KeyType::boolean;
  s.unit = "-";
  s.default_value = def;
  s.meaning = meaning;
  return s;
}

KeySpec text(std::string_view name, std::string def, std::string_view meaning) {
  KeySpec s;
  s.name = name;
  s.type = KeyType::text;
  s.unit = "-";
  s.default_value = std::move(def);
  s.meaning = meaning;
  return s;
}

KeySpec choice(std::string_view name, std::string def, std::vector<std::string_view> choices,
               std::string_view meaning) {
  KeySpec s;
  s.name = name;
  s.type = KeyType::choice;
  s.unit = "-";
  s.default_value = std::move(def);
  s.choices = std::move(choices);
  s.meaning = meaning;
  return s;
}

KeySpec reals(std::string_view name, std::string_view unit, std::vector<double> def,
              std::string_view meaning) {
  KeySpec s;
  s.name = name;
  s.type = KeyType::real_list;
  s.unit = unit;
  s.list_size = def.size();
  s.default_value = std::move(def);
  s.meaning = meaning;
  return s;
}

std::vector<KeySpec> build_schema() {
  return {
      // --- run ---------------------------------------------------------------------------------
      whole("run.seed", "1", 1, at_least(0),
            "random seed (radii, deposition); same configuration and seed give identical results"),
      text("run.name", "", "free label copied into the outputs"),

      // --- grains ------------------------------------------------------------------------------
      whole("grains.count", "1", 16000, at_least(1), "number of spheres N"),
      real("grains.diameter", "m", 1e-3, above(0), "mean diameter D_mean = 2 R_mean"),
      real("grains.dispersion", "1", 0.05, closed(0, 0.3),
           "size dispersion sigma_R: radii uniform in [R_mean(1-sigma_R), R_mean(1+sigma_R)]"),
      real("grains.density", "kg/m^3", 2500, above(0),
           "grain density rho (true glass; the paper's typo'd mass is PHYSICS §0 A3)"),

      // --- contact -----------------------------------------------------------------------------
      real("contact.stiffness", "N/m", 0, above(0),
           "normal stiffness k_n; 0 = derive from contact.kappa", 0.0),
      real(
          "contact.kappa", "1", 2e5, above(0),
          "dimensionless stiffness kappa = k_n D_mean/(m_mean g), used when contact.stiffness = 0"),
      real("contact.restitution", "1", 0.8, left_open(0, 1),
           "normal restitution e (sets the normal dashpot from the pair's effective mass)"),
      real("contact.friction", "1", 0.4, at_least(0), "inter-particle Coulomb friction mu"),
      real("contact.wall_friction", "1", -1, at_least(0),
           "sphere-wall friction mu_w; -1 = same as contact.friction", -1.0),
      real("contact.kt_over_kn", "1", 2.0 / 7.0, left_open(0, 1),
           "tangential / normal stiffness k_t/k_n (2/7: LAMMPS default)"),
      real("contact.bt_over_bn", "1", 0.5, closed(0, 1),
           "tangential / normal dashpot b_t/b_n (1/2: LAMMPS default)"),
      choice("contact.tangential", "history", {"history", "no_history"},
             "tangential law: Cundall-Strack spring with history, or the paper's Eq. 5 "
             "(Coulomb-capped dashpot)"),
      choice("contact.history_rotation", "rescale", {"rescale", "project_only"},
             "frame rotation of the tangential spring: project and keep |xi| (LAMMPS granular), "
             "or project only (gran/hooke/history)"),
      choice(
          "contact.coulomb_variant", "lammps", {"lammps", "liggghts"},
          "spring reset when sliding: xi = -(F_t + b_t v_t)/k_t (lammps) or -F_t/k_t (liggghts)"),
      boolean("contact.tension_cut", true,
              "clamp the contact normal force at >= 0 (never the capillary force)"),

      // --- box ---------------------------------------------------------------------------------
      real("box.length", "box.unit", 54, above(0), "box extent along x (the downhill direction)"),
      real("box.width", "box.unit", 54, above(0), "box extent along y (the tilt axis)"),
      real("box.height", "box.unit", 40, above(0), "box side-wall height along z (open top)"),
      choice("box.unit", "mean_radius", {"mean_radius", "m"},
             "unit of box.length, box.width, box.height: mean radii R_mean, or metres"),
      choice("box.variant", "retaining", {"retaining", "leaving"},
             "retaining: closed box; leaving: downhill wall cut at the packing top, grains leave"),

      // --- time --------------------------------------------------------------------------------
      real("time.dt_fraction", "1", 0.02, left_open(0, 1),
           "time step as a fraction of the contact duration t_c (0.02 = t_c/50)"),
      boolean("time.force", false, "allow time.dt_fraction > 0.1 (dt > t_c/10)"),

      // --- neighbor ----------------------------------------------------------------------------
      real("neighbor.skin", "D_mean", 0.05, left_open(0, 5),
           "Verlet skin added to the contact/bridge cutoff"),
      whole("neighbor.sort_interval", "1", 20, at_least(0),
            "neighbour rebuilds between spatial re-sorts of the particles (0 = never sort)"),
      choice("neighbor.sort_order", "longest_first", {"longest_first", "zyx"},
             "axis order of the re-sort: the packing's longest extent first (faster), or z, y, x "
             "(the trajectories of builds before 2026-12-14 05:45)"),

      // --- prepare -----------------------------------------------------------------------------
      real("prepare.layer_thickness", "R_mean", 0.1, left_open(0, 2),
           "Powell deposition: thickness of the window for new centres"),
      whole("prepare.n_fail", "1", 200, at_least(1),
            "Powell deposition: consecutive failed placements before the window moves up"),
      choice("prepare.placement", "first", {"first", "lowest"},
             "Powell deposition: accept the first valid position of an attempt, or its lowest"),
      real("prepare.rest_velocity", "sqrt(g*D_mean)", 1e-3, above(0),
           "settling ends when max |v| is below this (and the energy criterion holds)"),
      real("prepare.rest_energy", "1", 1e-8, above(0),
           "settling ends when e_k = E_k/(N m_mean g D_mean) is below this"),
      real("prepare.max_settle_time", "s", 2.0, above(0),
           "longest settling; not at rest by then is an error"),
      real("prepare.humidify_relax_time", "s", 0.05, at_least(0),
           "relaxation after bridges are created (humid runs), before tilting"),

      // --- gravity -----------------------------------------------------------------------------
      real("gravity.g", "m/s^2", 9.81, above(0), "gravitational acceleration"),

      // --- tilt --------------------------------------------------------------------------------
      real("tilt.rate", "deg/s", 2, left_open(0, 360), "tilting rate Omega of gravity"),
      real("tilt.start_angle", "deg", 0, right_open(0, 90), "tilt angle at the start of tilting"),
      real("tilt.end_angle", "deg", 50, left_open(0, 90), "tilt angle at which tilting stops"),
      real("tilt.rest_time", "s", 0, at_least(0),
           "rest (angle held) after each avalanche stops, before tilting on; 0 = none"),
      real("tilt.hold_time", "s", 0, at_least(0),
           "hold the end angle this long after the tilt, so the last avalanche can finish"),

      // --- capillary ---------------------------------------------------------------------------
      choice("capillary.model", "none", {"none", "linear", "exponential", "willett", "mikami"},
             "capillary law: none (dry), linear (paper, PHYSICS §5.2), exponential (Richefeu), "
             "willett, mikami (Soulie)"),
      real("capillary.humidity", "1", 0.0, right_open(0, 1),
           "relative humidity RH (linear model: RH <= 0.75, pendular regime)"),
      real("capillary.surface_tension", "N/m", 0.0728, above(0),
           "liquid surface tension gamma (water, 20 C)"),
      real("capillary.contact_angle", "deg", 32.86, right_open(0, 90),
           "liquid/solid contact angle theta (cos = 0.84)"),
      real("capillary.temperature", "K", 293.15, above(0), "temperature T (Kelvin radius)"),
      real("capillary.molar_volume", "m^3/mol", 18.05e-6, above(0),
           "liquid molar volume V_m (Kelvin radius)"),
      reals("capillary.alpha", "1", {1.0, -0.555, 0.346},
            "coefficients (a0, a1, a2) of f_m/f_0 = a0 + a1 sqrt(x) + a2 x, x = r_K/norm_length"),
      real("capillary.norm_length", "m", 1e-9, above(0),
           "normalising length l_n of the Kelvin radius in the f_m fit (PHYSICS §0 A4)"),
      choice("capillary.range_convention", "paper", {"paper", "derjaguin"},
             "physical zero-force gap: (f_m/f_0) r_K (paper Eq. 14) or 2 r_K cos(theta)"),
      real("capillary.range_ref_fraction", "1", 0.02, left_open(0, 0.5),
           "DEM range / R_mean at capillary.range_ref_humidity; fixes the range scale S"),
      real("capillary.range_ref_humidity", "1", 0.70, open(0, 1),
           "humidity at which the DEM range equals range_ref_fraction R_mean"),
      real("capillary.range_scale", "1", 0, above(0),
           "range amplification S; 0 = derive from range_ref_fraction and range_ref_humidity", 0.0),
      real("capillary.strength_scale", "1", 0, above(0),
           "strength factor f_scale on f_m; 0 = from capillary.calibration", 0.0),
      choice("capillary.calibration", "physical", {"physical", "paper-heavy-mass"},
             "f_scale when strength_scale = 0: physical = 1, paper-heavy-mass = 1e-3 "
             "(PHYSICS §5.8)"),
      real("capillary.bridge_volume", "m^3", 0, above(0),
           "liquid bridge volume V_b (exponential, willett, mikami); 0 = not used", 0.0),
      real("capillary.resolution_speed", "m/s", 0.01, above(0),
           "separation speed the capillary range must be resolved for (PHYSICS §5.7: range >= 10 v "
           "dt)"),
      boolean("capillary.walls", false, "bridges between spheres and walls too"),
      choice("capillary.coulomb_normal", "contact", {"contact", "total", "jkr_like"},
             "normal force in the Coulomb limit: contact force, contact - capillary, or JKR-like"),
      choice("capillary.form_on", "contact", {"contact", "distance"},
             "a bridge forms at contact (hysteresis) or within the rupture distance"),
      boolean("capillary.distant_bridges_at_humidify", false,
              "when humidifying, also bridge pairs closer than the rupture distance"),

      // --- bonds -------------------------------------------------------------------------------
      boolean("bonds.enabled", false, "solid bonds with a tensile strength (paper §3.2)"),
      real("bonds.strength", "N", 0, at_least(0), "tensile strength of a bond (> 0 when enabled)"),
      choice("bonds.form_at", "settle", {"settle", "humidify"},
             "when bonds are created between contacting pairs"),

      // --- measure -----------------------------------------------------------------------------
      real("measure.interval_time", "s", 0.01, at_least(0),
           "time-series output every this much time (0 = off)"),
      real("measure.interval_angle", "deg", 0.1, at_least(0),
           "time-series output every this much tilt (0 = off)"),
      real("measure.slope_bin_width", "R_mean", 2.0, above(0),
           "width of the bins along x (and columns along y) of the surface fit"),
      real("measure.wall_exclusion", "R_mean", 2.0, at_least(0),
           "surface bins closer than this to the x walls are left out"),
      real("measure.surface_depth", "R_mean", 1.0, above(0),
           "surface grains: top within this of the column's topmost top"),
      real("measure.v1", "m/s", 1e-4, above(0), "velocity class unit v_1 (classes v_1, 2 v_1)"),
      real("measure.onset_velocity_factor", "1", 10, above(0),
           "avalanche onset needs mean |v| > this x v_1"),
      real("measure.onset_slope_rate", "1", 0.5, above(0),
           "avalanche onset needs d(beta)/d(alpha) > this"),
      real("measure.slope_rate_window", "deg", 0.5, above(0),
           "tilt interval of the finite difference d(beta)/d(alpha)"),
      real("measure.stop_velocity_factor", "1", 2, above(0),
           "avalanche stop needs mean |v| < this x v_1 ..."),
      real("measure.stop_duration", "s", 0.2, at_least(0), "... for at least this long"),
      real("measure.move_threshold", "D_mean", 0.1, above(0),
           "a grain has moved when displaced more than this since tilting began"),
      real("measure.precursor_fraction", "1", 0.01, left_open(0, 1),
           "precursor: more than this fraction of surface grains at |v| >= 2 v_1"),

      // --- output ------------------------------------------------------------------------------
      real("output.snapshot_angle_interval", "deg", 1.0, at_least(0),
           "particle snapshot every this much tilt (0 = off)"),
      real("output.snapshot_time_interval", "s", 0, at_least(0),
           "particle snapshot every this much simulated time (0 = off)"),
      boolean("output.snapshot_at_events", true, "particle snapshot at avalanche onset and stop"),
      real("output.checkpoint_interval", "s", 300, at_least(0),
           "checkpoint every this much wall-clock time (0 = only when interrupted)"),
      boolean("output.timeseries", true, "write timeseries.csv"),
  };
}

std::string bound_text(double v, KeyType type) {
  if (v == inf) return "inf";
  if (v == -inf) return "-inf";
  if (type == KeyType::integer) return fmt::format("{}", static_cast<std::int64_t>(v));
  return fmt::format("{}", v);
}

}  // namespace

const std::vector<KeySpec>& config_schema() {
  static const std::vector<KeySpec> schema = build_schema();
  return schema;
}

const KeySpec* find_key_spec(std::string_view name) {
  for (const KeySpec& s : config_schema()) {
    if (s.name == name) return &s;
  }
  return nullptr;
}

std::string_view KeySpec::section() const {
  return name.substr(0, name.find('.'));
}

std::string_view KeySpec::leaf() const {
  return name.substr(name.find('.') + 1);
}

std::string KeySpec::allowed_text() const {
  switch (type) {
    case KeyType::real:
    case KeyType::integer: {
      std::string r =
          fmt::format("{}{}, {}{}", min_inclusive && min != -inf ? '[' : '(', bound_text(min, type),
                      bound_text(max, type), max_inclusive && max != inf ? ']' : ')');
      if (special) r += fmt::format(" or {}", *special);
      return r;
    }
    case KeyType::boolean:
      return "true | false";
    case KeyType::text:
      return "any string";
    case KeyType::choice: {
      std::string r;
      for (std::string_view c : choices) {
        if (!r.empty()) r += " | ";
        r += c;
      }
      return r;
    }
    case KeyType::real_list:
      return fmt::format("a list of {} finite numbers", list_size);
  }
  return {};
}

std::string KeySpec::type_text() const {
  switch (type) {
    case KeyType::real:
      return "a number";
    case KeyType::integer:
      return "an integer";
    case KeyType::boolean:
      return "true or false";
    case KeyType::text:
      return "a string";
    case KeyType::choice:
      return "one of: " + allowed_text();
    case KeyType::real_list:
      return fmt::format("a list of {} numbers", list_size);
  }
  return {};
}

}  // namespace tiltdem
