#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "io/config.hpp"

using namespace tiltdem;

namespace {

/// The message of the ConfigError thrown by `f`, or a failure if none is thrown.
template <typename F>
std::string config_error(F&& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected a ConfigError";
  return {};
}

std::string error_of_toml(const std::string& text) {
  return config_error([&] { Config::from_toml_string(text, "test.toml"); });
}

std::string error_of_set(const std::string& assignment) {
  return config_error([&] {
    Config c;
    c.apply_override(assignment);
  });
}

std::string error_of_validate(const Config& c) {
  return config_error([&] { c.validate(); });
}

std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

bool contains(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

}  // namespace

TEST(ConfigSchema, names_are_unique_dotted_and_defaults_pass_their_own_checks) {
  const auto& schema = config_schema();
  ASSERT_GT(schema.size(), 70u);
  for (std::size_t i = 0; i < schema.size(); ++i) {
    const KeySpec& s = schema[i];
    EXPECT_NE(s.name.find('.'), std::string_view::npos) << s.name;
    EXPECT_FALSE(s.meaning.empty()) << s.name;
    EXPECT_FALSE(s.unit.empty()) << s.name;
    for (std::size_t j = i + 1; j < schema.size(); ++j) EXPECT_NE(s.name, schema[j].name);
  }
  // Defaults go through the same reader as user input: each must load back from TOML.
  for (const KeySpec& s : schema) {
    Config::from_toml_string(std::string(s.name) + " = " + to_toml_literal(s.default_value),
                             "defaults");
  }
}

TEST(Config, defaults_resolve_to_the_paper_values_and_validate) {
  const Config c;
  EXPECT_EQ(c.integer("grains.count"), 16000);
  EXPECT_DOUBLE_EQ(c.num("grains.diameter"), 1e-3);
  EXPECT_DOUBLE_EQ(c.num("grains.dispersion"), 0.05);
  EXPECT_DOUBLE_EQ(c.num("contact.kappa"), 2e5);
  EXPECT_DOUBLE_EQ(c.num("contact.restitution"), 0.8);
  EXPECT_DOUBLE_EQ(c.num("contact.friction"), 0.4);
  EXPECT_DOUBLE_EQ(c.num("contact.kt_over_kn"), 2.0 / 7.0);
  EXPECT_EQ(c.str("contact.tangential"), "history");
  EXPECT_TRUE(c.flag("contact.tension_cut"));
  EXPECT_EQ(c.str("capillary.model"), "none");
  EXPECT_EQ(c.list("capillary.alpha"), (std::vector<double>{1.0, -0.555, 0.346}));
  EXPECT_EQ(c.str("run.name"), "");
  EXPECT_FALSE(c.is_set("contact.friction"));
  EXPECT_EQ(c.origin("contact.friction"), "default");
  EXPECT_NO_THROW(c.validate());
  EXPECT_TRUE(c.warnings().empty());
}

TEST(Config, derived_values_follow_their_sentinels) {
  Config c;
  EXPECT_DOUBLE_EQ(effective_wall_friction(c), 0.4);
  c.apply_override("contact.wall_friction=0.2");
  EXPECT_DOUBLE_EQ(effective_wall_friction(c), 0.2);

  EXPECT_DOUBLE_EQ(effective_strength_scale(c), 1.0);
  c.apply_override("capillary.calibration=paper-heavy-mass");
  EXPECT_DOUBLE_EQ(effective_strength_scale(c), 1e-3);
  c.apply_override("capillary.strength_scale=0.5");
  EXPECT_DOUBLE_EQ(effective_strength_scale(c), 0.5);

  const auto box = box_extent_m(c);
  EXPECT_DOUBLE_EQ(box[0], 54 * 0.5e-3);
  EXPECT_DOUBLE_EQ(box[2], 40 * 0.5e-3);
  c.apply_override("box.unit=m");
  c.apply_override("box.length=0.03");
  EXPECT_DOUBLE_EQ(box_extent_m(c)[0], 0.03);
}

TEST(ConfigPresets, every_preset_loads_validates_and_has_a_description) {
  const auto names = preset_names();
  for (const char* expected :
       {"demo", "paper-dry", "paper-humid", "paper-leaving", "paper-equivalent"}) {
    EXPECT_NE(std::find(names.begin(), names.end(), expected), names.end()) << expected;
  }
  for (const std::string& name : names) {
    SCOPED_TRACE(name);
    const Config c = Config::from_preset(name);
    EXPECT_NO_THROW(c.validate());
    const std::string d = preset_description(name);
    EXPECT_FALSE(d.empty());
    EXPECT_EQ(d.find('\n'), std::string::npos);
    EXPECT_LE(d.size(), 100u);
  }
}

TEST(ConfigPresets, presets_hold_the_paper_setups) {
  const Config dry = Config::from_preset("paper-dry");
  EXPECT_EQ(dry.integer("grains.count"), 16000);
  EXPECT_DOUBLE_EQ(dry.num("grains.dispersion"), 0.05);
  EXPECT_DOUBLE_EQ(dry.num("box.length"), 54);
  EXPECT_DOUBLE_EQ(dry.num("box.width"), 54);
  EXPECT_DOUBLE_EQ(dry.num("box.height"), 40);
  EXPECT_EQ(dry.str("box.unit"), "mean_radius");
  EXPECT_DOUBLE_EQ(dry.num("contact.friction"), 0.4);
  EXPECT_DOUBLE_EQ(dry.num("contact.restitution"), 0.8);
  EXPECT_DOUBLE_EQ(dry.num("tilt.rate"), 2);
  EXPECT_EQ(dry.str("box.variant"), "retaining");
  EXPECT_EQ(dry.str("capillary.model"), "none");
  EXPECT_TRUE(dry.is_set("contact.friction"));
  EXPECT_EQ(dry.origin("contact.friction").rfind("presets/paper-dry.toml:", 0), 0u);

  const Config humid = Config::from_preset("paper-humid");
  EXPECT_DOUBLE_EQ(humid.num("tilt.rate"), 5);
  EXPECT_EQ(humid.str("capillary.model"), "linear");
  EXPECT_DOUBLE_EQ(humid.num("capillary.humidity"), 0.2);
  EXPECT_EQ(humid.str("box.variant"), "retaining");

  const Config leaving = Config::from_preset("paper-leaving");
  EXPECT_EQ(leaving.str("box.variant"), "leaving");
  EXPECT_EQ(leaving.str("capillary.model"), "linear");
  EXPECT_DOUBLE_EQ(leaving.num("capillary.humidity"), 0.2);

  const Config equivalent = Config::from_preset("paper-equivalent");
  EXPECT_DOUBLE_EQ(equivalent.num("contact.stiffness"), 1e5);
  EXPECT_DOUBLE_EQ(equivalent.num("grains.density"), 2500);

  const Config demo = Config::from_preset("demo");
  EXPECT_GE(demo.integer("grains.count"), 1500);
  EXPECT_LE(demo.integer("grains.count"), 2500);
  EXPECT_DOUBLE_EQ(demo.num("contact.kappa"), 1e4);
  EXPECT_DOUBLE_EQ(demo.num("tilt.rate"), 10);
  EXPECT_DOUBLE_EQ(demo.num("tilt.end_angle"), 34);
  EXPECT_GT(demo.num("tilt.hold_time"), 0.5);  // the avalanche must be able to stop
  EXPECT_DOUBLE_EQ(demo.num("contact.friction"), 0.4);
}

TEST(ConfigPresets, unknown_preset_is_refused_with_the_nearest_name) {
  const std::string m = config_error([] { Config::from_preset("paper-dri"); });
  EXPECT_TRUE(contains(m, "paper-dry")) << m;
  EXPECT_TRUE(contains(m, "no such preset")) << m;
}

TEST(ConfigUnknownKey, misspelt_key_suggests_the_nearest_valid_key) {
  const std::string m = error_of_toml("[contact]\nfricton = 0.3\n");
  EXPECT_TRUE(contains(m, "contact.fricton")) << m;
  EXPECT_TRUE(contains(m, "unknown key")) << m;
  EXPECT_TRUE(contains(m, "did you mean 'contact.friction'")) << m;
  EXPECT_TRUE(contains(m, "test.toml:2")) << m;
  EXPECT_EQ(suggest_key("contact.fricton"), "contact.friction");
}

TEST(ConfigUnknownKey, key_in_the_wrong_section_is_found_by_its_last_component) {
  EXPECT_EQ(suggest_key("friction"), "contact.friction");
  EXPECT_EQ(suggest_key("grains.friction"), "contact.friction");
  EXPECT_EQ(suggest_key("tilt.humidity"), "capillary.humidity");
  EXPECT_EQ(suggest_key("capilary.humidty"), "capillary.humidity");
  EXPECT_EQ(suggest_key("completely.unrelated_words"), "");
  const std::string m = error_of_toml("seed = 3\n");
  EXPECT_TRUE(contains(m, "did you mean 'run.seed'")) << m;
}

TEST(ConfigUnknownKey, misspelt_section_is_refused) {
  const std::string m = error_of_toml("[contct]\nfriction = 0.3\n");
  EXPECT_TRUE(contains(m, "contct.friction")) << m;
  EXPECT_TRUE(contains(m, "contact.friction")) << m;
  const std::string empty = error_of_toml("[contct]\n");
  EXPECT_TRUE(contains(empty, "unknown section")) << empty;
  EXPECT_TRUE(contains(empty, "[contact]")) << empty;
}

TEST(ConfigUnknownKey, every_problem_of_a_file_is_listed_at_once) {
  const std::string m =
      error_of_toml("[contact]\nfricton = 0.3\nrestitution = 2.0\n[grains]\ncount = \"many\"\n");
  EXPECT_TRUE(contains(m, "3 problems")) << m;
  EXPECT_TRUE(contains(m, "contact.fricton")) << m;
  EXPECT_TRUE(contains(m, "contact.restitution")) << m;
  EXPECT_TRUE(contains(m, "grains.count")) << m;
}

TEST(ConfigTypes, wrong_types_are_refused_naming_the_expected_type) {
  std::string m = error_of_toml("[contact]\nfriction = \"high\"\n");
  EXPECT_TRUE(contains(m, "contact.friction")) << m;
  EXPECT_TRUE(contains(m, "expected a number, got a string")) << m;
  EXPECT_TRUE(contains(m, "friction = 0.4")) << m;  // the fix shows the form

  m = error_of_toml("[grains]\ncount = 1.5\n");
  EXPECT_TRUE(contains(m, "expected an integer")) << m;

  m = error_of_toml("[contact]\ntension_cut = 1\n");
  EXPECT_TRUE(contains(m, "expected true or false")) << m;

  m = error_of_toml("[capillary]\nalpha = [1.0, 2.0]\n");
  EXPECT_TRUE(contains(m, "a list of 3 numbers")) << m;

  m = error_of_toml("[contact]\ntangential = 3\n");
  EXPECT_TRUE(contains(m, "history | no_history")) << m;

  m = error_of_toml("[contact.friction]\nvalue = 0.3\n");
  EXPECT_TRUE(contains(m, "got a table")) << m;
}

TEST(ConfigTypes, numbers_convert_where_no_information_is_lost) {
  const Config c = Config::from_toml_string(
      "[grains]\ncount = 2e3\n[contact]\nstiffness = 100000\n[capillary]\nalpha = [1, 0, 0]\n",
      "t");
  EXPECT_EQ(c.integer("grains.count"), 2000);
  EXPECT_DOUBLE_EQ(c.num("contact.stiffness"), 1e5);
  EXPECT_EQ(c.list("capillary.alpha"), (std::vector<double>{1, 0, 0}));
}

TEST(ConfigTypes, toml_syntax_error_names_the_line) {
  const std::string m = error_of_toml("[contact]\nfriction = = 0.3\n");
  EXPECT_TRUE(contains(m, "test.toml:2")) << m;
  EXPECT_TRUE(contains(m, "TOML syntax error")) << m;
}

TEST(ConfigRange, restitution_outside_zero_one_is_refused) {
  for (const char* v : {"0", "0.0", "1.5", "-0.1"}) {
    const std::string m = error_of_set(std::string("contact.restitution=") + v);
    EXPECT_TRUE(contains(m, "contact.restitution")) << m;
    EXPECT_TRUE(contains(m, "out of range; allowed: (0, 1]")) << m;
  }
  Config c;
  EXPECT_NO_THROW(c.apply_override("contact.restitution=1"));
}

TEST(ConfigRange, negative_friction_is_refused) {
  const std::string m = error_of_set("contact.friction=-0.1");
  EXPECT_TRUE(contains(m, "allowed: [0, inf)")) << m;
  Config c;
  EXPECT_NO_THROW(c.apply_override("contact.friction=0"));
}

TEST(ConfigRange, humidity_outside_zero_one_is_refused) {
  EXPECT_TRUE(contains(error_of_set("capillary.humidity=1"), "allowed: [0, 1)"));
  EXPECT_TRUE(contains(error_of_set("capillary.humidity=-0.01"), "out of range"));
}

TEST(ConfigRange, size_dispersion_beyond_three_tenths_is_refused) {
  EXPECT_TRUE(contains(error_of_set("grains.dispersion=0.31"), "allowed: [0, 0.3]"));
  EXPECT_TRUE(contains(error_of_set("grains.dispersion=-0.01"), "out of range"));
  Config c;
  EXPECT_NO_THROW(c.apply_override("grains.dispersion=0.3"));
  EXPECT_NO_THROW(c.apply_override("grains.dispersion=0"));
}

TEST(ConfigRange, fewer_than_one_grain_is_refused) {
  const std::string m = error_of_toml("[grains]\ncount = 0\n");
  EXPECT_TRUE(contains(m, "grains.count = 0")) << m;
  EXPECT_TRUE(contains(m, "allowed: [1, inf)")) << m;
}

TEST(ConfigRange, sentinel_values_outside_the_range_are_accepted) {
  Config c;
  EXPECT_NO_THROW(c.apply_override("contact.wall_friction=-1"));
  EXPECT_NO_THROW(c.apply_override("contact.stiffness=0"));
  EXPECT_TRUE(contains(error_of_set("contact.wall_friction=-0.5"), "[0, inf) or -1"));
  EXPECT_TRUE(contains(error_of_set("contact.stiffness=-1"), "(0, inf) or 0"));
}

TEST(ConfigRange, not_a_number_is_refused) {
  EXPECT_TRUE(contains(error_of_set("contact.friction=nan"), "not a finite number"));
  EXPECT_TRUE(contains(error_of_set("capillary.alpha=[1, nan, 0]"), "not a finite number"));
}

TEST(ConfigOverride, each_type_is_parsed_according_to_the_key) {
  Config c;
  c.apply_override("contact.friction=0.3");
  c.apply_override("contact.kappa = 1e4");
  c.apply_override("tilt.rate=.5");
  c.apply_override("grains.count=500");
  c.apply_override("time.force=true");
  c.apply_override("contact.tangential=no_history");
  c.apply_override("capillary.calibration=\"paper-heavy-mass\"");
  c.apply_override("run.name=humid sweep #3");
  c.apply_override("capillary.alpha=1,-0.5,0.3");
  c.apply_override("capillary.alpha=[1, -0.5, 0.25]");
  EXPECT_DOUBLE_EQ(c.num("contact.friction"), 0.3);
  EXPECT_DOUBLE_EQ(c.num("contact.kappa"), 1e4);
  EXPECT_DOUBLE_EQ(c.num("tilt.rate"), 0.5);
  EXPECT_EQ(c.integer("grains.count"), 500);
  EXPECT_TRUE(c.flag("time.force"));
  EXPECT_EQ(c.str("contact.tangential"), "no_history");
  EXPECT_EQ(c.str("capillary.calibration"), "paper-heavy-mass");
  EXPECT_EQ(c.str("run.name"), "humid sweep #3");
  EXPECT_EQ(c.list("capillary.alpha"), (std::vector<double>{1, -0.5, 0.25}));
  EXPECT_TRUE(c.is_set("contact.friction"));
  EXPECT_EQ(c.origin("contact.friction"), "--set");
  EXPECT_FALSE(c.is_set("contact.restitution"));
}

TEST(ConfigOverride, override_wins_over_the_file) {
  Config c = Config::from_preset("paper-dry");
  c.apply_override("contact.friction=0.6");
  EXPECT_DOUBLE_EQ(c.num("contact.friction"), 0.6);
  EXPECT_EQ(c.sources().back(), "--set contact.friction=0.6");
}

TEST(ConfigOverride, bad_overrides_are_refused) {
  EXPECT_TRUE(contains(error_of_set("contact.friction"), "key=value"));
  EXPECT_TRUE(contains(error_of_set("contact.fricton=0.3"), "did you mean 'contact.friction'"));
  EXPECT_TRUE(contains(error_of_set("grains.count=many"), "expected an integer"));
  EXPECT_TRUE(contains(error_of_set("time.force=yes"), "true or false"));
  EXPECT_TRUE(contains(error_of_set("capillary.alpha=1,2"), "a list of 3 numbers"));
  // A refused override leaves the configuration as it was.
  Config c;
  EXPECT_THROW(c.apply_override("contact.friction=-1"), ConfigError);
  EXPECT_DOUBLE_EQ(c.num("contact.friction"), 0.4);
  EXPECT_FALSE(c.is_set("contact.friction"));
}

TEST(ConfigChoice, enum_rejection_lists_the_allowed_values) {
  std::string m = error_of_set("capillary.model=linaer");
  EXPECT_TRUE(contains(m, "none | linear | exponential | willett | mikami")) << m;
  EXPECT_TRUE(contains(m, "did you mean \"linear\"")) << m;
  m = error_of_toml("[box]\nvariant = \"open\"\n");
  EXPECT_TRUE(contains(m, "retaining | leaving")) << m;
  EXPECT_TRUE(contains(m, "box.variant = \"open\"")) << m;
}

TEST(ConfigRoundTrip, to_toml_reloads_to_identical_values) {
  std::vector<Config> configs;
  configs.emplace_back();
  for (const std::string& name : preset_names()) configs.push_back(Config::from_preset(name));
  Config odd;
  odd.apply_override("contact.kt_over_kn=0.123456789012345678");
  odd.apply_override("capillary.norm_length=1.234e-9");
  odd.apply_override("run.name=quote \" backslash \\ tab\tend\nnext line");
  odd.apply_override("run.seed=9007199254740993");
  odd.apply_override("tilt.rate=3");
  odd.apply_override("capillary.alpha=[1e-300, -0.0, 2.5e10]");
  configs.push_back(odd);
  for (const Config& c : configs) {
    const Config back = Config::from_toml_string(c.to_toml(), "round-trip");
    for (const KeySpec& s : config_schema()) {
      EXPECT_EQ(back.value_text(s.name), c.value_text(s.name)) << s.name;
      EXPECT_TRUE(back.is_set(s.name)) << s.name;
    }
    EXPECT_EQ(back.str("run.name"), c.str("run.name"));
    EXPECT_EQ(back.num("contact.kt_over_kn"), c.num("contact.kt_over_kn"));
    EXPECT_EQ(back.integer("run.seed"), c.integer("run.seed"));
    EXPECT_EQ(back.to_toml().substr(back.to_toml().find("\n[")),
              c.to_toml().substr(c.to_toml().find("\n[")));
  }
}

TEST(ConfigValidate, linear_capillary_model_refuses_humidity_beyond_pendular_limit) {
  Config c = Config::from_preset("paper-humid");
  c.apply_override("capillary.humidity=0.8");
  const std::string m = error_of_validate(c);
  EXPECT_TRUE(contains(m, "capillary.humidity = 0.8")) << m;
  EXPECT_TRUE(contains(m, "pendular")) << m;
  EXPECT_TRUE(contains(m, "Fix: lower capillary.humidity")) << m;
  c.apply_override("capillary.humidity=0.75");
  EXPECT_NO_THROW(c.validate());
  c.apply_override("capillary.humidity=0");
  EXPECT_TRUE(contains(error_of_validate(c), "zero Kelvin radius"));
}

TEST(ConfigValidate, volume_based_capillary_laws_need_a_bridge_volume) {
  Config c;
  c.apply_override("capillary.model=willett");
  const std::string m = error_of_validate(c);
  EXPECT_TRUE(contains(m, "capillary.bridge_volume")) << m;
  c.apply_override("capillary.bridge_volume=5e-12");
  EXPECT_NO_THROW(c.validate());
}

TEST(ConfigValidate, tilt_must_end_above_its_start) {
  Config c;
  c.apply_override("tilt.start_angle=30");
  c.apply_override("tilt.end_angle=20");
  const std::string m = error_of_validate(c);
  EXPECT_TRUE(contains(m, "tilt.end_angle = 20.0")) << m;
  EXPECT_TRUE(contains(m, "--set")) << m;  // where the value came from
}

TEST(ConfigValidate, box_of_less_than_a_few_diameters_is_refused) {
  Config c;
  c.apply_override("box.width=4");
  const std::string m = error_of_validate(c);
  EXPECT_TRUE(contains(m, "box.width = 4.0")) << m;
  EXPECT_TRUE(contains(m, "largest diameters")) << m;
  EXPECT_TRUE(contains(m, "Fix: enlarge box.width")) << m;
  c.apply_override("box.unit=m");
  c.apply_override("box.width=0.02");
  c.apply_override("box.length=0.03");
  c.apply_override("box.height=0.02");
  EXPECT_NO_THROW(c.validate());
}

TEST(ConfigValidate, time_step_above_a_tenth_of_the_contact_time_needs_force) {
  Config c;
  c.apply_override("time.dt_fraction=0.2");
  EXPECT_TRUE(contains(error_of_validate(c), "time.force"));
  c.apply_override("time.force=true");
  EXPECT_NO_THROW(c.validate());
}

TEST(ConfigValidate, other_cross_key_rules) {
  Config bonds;
  bonds.apply_override("bonds.enabled=true");
  EXPECT_TRUE(contains(error_of_validate(bonds), "bonds.strength"));

  Config stop;
  stop.apply_override("measure.stop_velocity_factor=20");
  EXPECT_TRUE(contains(error_of_validate(stop), "onset_velocity_factor"));

  Config off;
  off.apply_override("measure.interval_time=0");
  off.apply_override("measure.interval_angle=0");
  EXPECT_TRUE(contains(error_of_validate(off), "time series off"));

  Config bins;
  bins.apply_override("box.length=12");
  bins.apply_override("measure.wall_exclusion=4");
  EXPECT_TRUE(contains(error_of_validate(bins), "surface bins"));
}

TEST(ConfigValidate, all_broken_rules_are_reported_together) {
  Config c;
  c.apply_override("tilt.end_angle=0.5");
  c.apply_override("tilt.start_angle=1");
  c.apply_override("time.dt_fraction=0.5");
  try {
    c.validate();
    FAIL() << "expected a ConfigError";
  } catch (const ConfigError& e) {
    ASSERT_EQ(e.problems().size(), 2u);
    EXPECT_EQ(e.problems()[0].key, "tilt.end_angle");
    EXPECT_EQ(e.problems()[1].key, "time.dt_fraction");
  }
}

TEST(ConfigMessages, errors_name_source_key_value_range_and_fix) {
  const std::string m = error_of_toml("[run]\nname = \"x\"\n[contact]\nrestitution = 1.5\n");
  EXPECT_TRUE(contains(m, "test.toml:4")) << m;
  EXPECT_TRUE(contains(m, "contact.restitution = 1.5")) << m;
  EXPECT_TRUE(contains(m, "allowed: (0, 1]")) << m;
  EXPECT_TRUE(contains(m, "Fix: use a value in (0, 1] (default 0.8")) << m;
}

TEST(ConfigMessages, engine_checks_report_through_config_problem) {
  Config c = Config::from_preset("demo");
  const ConfigError e(c.problem("grains.count", "the box holds at most 1000 such spheres",
                                "<= 1000 for this box", "enlarge the box or lower grains.count"));
  const std::string m = e.what();
  EXPECT_TRUE(contains(m, "presets/demo.toml:")) << m;
  EXPECT_TRUE(contains(m, "grains.count = 2000")) << m;
  EXPECT_TRUE(contains(m, "Fix: enlarge the box")) << m;
  const ConfigError d(Config().problem("grains.count", "p", "a", "f"));
  EXPECT_TRUE(contains(d.what(), "(default): grains.count = 16000")) << d.what();
}

TEST(ConfigMessages, warnings_flag_keys_without_effect) {
  Config c;
  c.apply_override("capillary.humidity=0.3");
  const auto w = c.warnings();
  ASSERT_EQ(w.size(), 1u);
  EXPECT_TRUE(contains(w[0], "capillary.humidity")) << w[0];
  EXPECT_TRUE(contains(w[0], "no effect")) << w[0];
  for (const std::string& name : preset_names()) {
    EXPECT_TRUE(Config::from_preset(name).warnings().empty()) << name;
  }
}

TEST(ConfigGetters, unknown_key_or_wrong_getter_is_a_logic_error) {
  const Config c;
  EXPECT_THROW(c.num("contact.fricton"), std::logic_error);
  EXPECT_THROW(c.num("grains.count"), std::logic_error);
  EXPECT_THROW(c.integer("contact.friction"), std::logic_error);
  EXPECT_THROW(c.flag("contact.friction"), std::logic_error);
  EXPECT_THROW(c.str("contact.friction"), std::logic_error);
  EXPECT_THROW(c.list("contact.friction"), std::logic_error);
  EXPECT_THROW(c.is_set("nope"), std::logic_error);
  EXPECT_NO_THROW(c.str("run.name"));
  EXPECT_NO_THROW(c.str("box.unit"));
}

TEST(ConfigFiles, file_and_load_read_files_or_presets) {
  const auto path = std::filesystem::temp_directory_path() / "tiltdem_test_config.toml";
  {
    std::ofstream out(path);
    out << "[contact]\nfriction = 0.25\n\n[tilt]\nrate = 4\n";
  }
  const Config f = Config::from_file(path.string());
  EXPECT_DOUBLE_EQ(f.num("contact.friction"), 0.25);
  EXPECT_EQ(f.origin("tilt.rate"), path.string() + ":5");
  EXPECT_DOUBLE_EQ(Config::load(path.string()).num("tilt.rate"), 4);
  EXPECT_EQ(Config::load("paper-dry").integer("grains.count"), 16000);
  {
    std::ofstream out(path);
    out << "[tilt]\nrate = -4\n";
  }
  const std::string m = config_error([&] { Config::from_file(path.string()); });
  EXPECT_TRUE(contains(m, path.string() + ":2")) << m;
  std::filesystem::remove(path);

  EXPECT_TRUE(contains(config_error([&] { Config::from_file(path.string()); }),
                       "cannot read the configuration file"));
  const std::string l = config_error([] { Config::load("paper-humd"); });
  EXPECT_TRUE(contains(l, "paper-humid")) << l;
}

TEST(ConfigDescribe, describe_lists_every_key_with_unit_default_and_meaning) {
  Config c = Config::from_preset("demo");
  c.apply_override("contact.friction=0.3");
  const std::string d = c.describe();
  for (const KeySpec& s : config_schema()) {
    EXPECT_TRUE(contains(d, std::string(s.name))) << s.name;
    EXPECT_TRUE(contains(d, std::string(s.meaning))) << s.name;
  }
  EXPECT_TRUE(contains(d, "kg/m^3"));
  EXPECT_TRUE(contains(d, "--set contact.friction=0.3"));
  EXPECT_TRUE(contains(d, "presets/demo.toml:"));
}

TEST(ConfigDocs, configuration_md_holds_the_generated_key_table) {
  // docs/configuration.md carries the table between two markers; regenerate it with
  //   TILTDEM_UPDATE_DOCS=1 build/unit_test_config --gtest_filter='ConfigDocs.*'
  const std::filesystem::path doc =
      std::filesystem::path(TILTDEM_SOURCE_DIR) / "docs" / "configuration.md";
  const std::string begin = "<!-- BEGIN GENERATED KEY TABLE -->\n";
  const std::string end = "<!-- END GENERATED KEY TABLE -->";
  std::string text = read_text(doc);
  const auto b = text.find(begin), e = text.find(end);
  ASSERT_NE(b, std::string::npos) << doc;
  ASSERT_NE(e, std::string::npos) << doc;
  const std::string current = text.substr(b + begin.size(), e - b - begin.size());
  const std::string expected = schema_markdown();
  const char* update = std::getenv("TILTDEM_UPDATE_DOCS");
  if (update != nullptr && std::string(update) == "1" && current != expected) {
    text.replace(b + begin.size(), e - b - begin.size(), expected);
    std::ofstream(doc, std::ios::binary) << text;
    return;
  }
  EXPECT_EQ(current, expected) << "docs/configuration.md is out of date with the schema; run "
                                  "TILTDEM_UPDATE_DOCS=1 build/unit_test_config";
  for (const KeySpec& s : config_schema()) {
    const std::string quoted = fmt::format("`{}`", s.name);
    EXPECT_TRUE(contains(text, quoted)) << s.name;
  }
}
