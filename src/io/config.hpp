#pragma once
// Run configuration: one data-driven schema of keys (config_schema.cpp), values resolved from the
// schema defaults, then a TOML file or an embedded preset, then `--set key=value` overrides.
//
// Every key has a full dotted name ("contact.friction"), a type, an SI unit, a default, an
// allowed range and a one-line meaning. Adding a key is one row in config_schema.cpp; the
// parser, the type and range checks, `to_toml()`, `describe()` and docs/configuration.md all
// follow from that row.
//
// Checks happen in two stages. Each value is checked against its own row (type, range, allowed
// values) when it is read; rules that involve several keys are checked by `validate()`, which the
// caller runs once all overrides are applied. Checks that need the engine (dt against t_c, a box
// too small for N, capillary range against dt) are the engine's; it reports them with
// `Config::problem()` and `ConfigError` so that every configuration error reads the same.
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace tiltdem {

/// One thing wrong with a configuration, in the form the user sees it.
struct ConfigProblem {
  std::string where;    ///< "run.toml:12", "--set", "presets/demo.toml:7", "default"
  std::string key;      ///< full dotted key ("contact.friction"); empty for syntax errors
  std::string value;    ///< the offending value as written; may be empty
  std::string problem;  ///< what is wrong
  std::string allowed;  ///< the allowed range or values; may be empty
  std::string fix;      ///< how to fix it
  /// "where: key = value: problem; allowed: ... . Fix: ..."
  std::string message() const;
};

/// A refused configuration. what() lists every problem found, one per line.
class ConfigError : public std::runtime_error {
 public:
  explicit ConfigError(const std::string& message);
  explicit ConfigError(ConfigProblem problem);
  explicit ConfigError(std::vector<ConfigProblem> problems);
  /// The problems behind the message (empty when built from a bare message).
  const std::vector<ConfigProblem>& problems() const { return problems_; }

 private:
  std::vector<ConfigProblem> problems_;
};

enum class KeyType {
  real,       ///< double
  integer,    ///< std::int64_t
  boolean,    ///< bool
  text,       ///< free string
  choice,     ///< string from a fixed list of allowed values
  real_list,  ///< fixed-length list of doubles
};

using ConfigValue = std::variant<double, std::int64_t, bool, std::string, std::vector<double>>;

/// One row of the schema.
struct KeySpec {
  static constexpr double inf = std::numeric_limits<double>::infinity();

  std::string_view name;  ///< full dotted name, "section.key"
  KeyType type = KeyType::real;
  std::string_view unit;  ///< SI unit, "1" when dimensionless, or a stated reference scale
  ConfigValue default_value;
  double min = -inf;  ///< range of real / integer keys
  bool min_inclusive = true;
  double max = inf;
  bool max_inclusive = true;
  /// A value outside [min, max] that is still accepted and has its own meaning (stated in
  /// `meaning`), e.g. 0 = "derive from another key".
  std::optional<double> special;
  std::vector<std::string_view> choices;  ///< allowed values of choice keys
  std::size_t list_size = 0;              ///< length of real_list keys
  std::string_view meaning;               ///< one line

  std::string_view section() const;  ///< "contact"
  std::string_view leaf() const;     ///< "friction"
  /// Allowed values in words: "(0, 1]", "[0, inf) or -1", "history | no_history", "3 numbers".
  std::string allowed_text() const;
  /// "a number", "an integer", "true or false", "a string", "one of: ...", "a list of 3 numbers".
  std::string type_text() const;
};

/// The schema: every key, in the order they are documented and written.
const std::vector<KeySpec>& config_schema();
/// The row for a key, or nullptr if there is no such key.
const KeySpec* find_key_spec(std::string_view name);
/// The closest schema key to a misspelt one (edit distance over full dotted names and over the
/// last component), or "" when nothing is close.
std::string suggest_key(std::string_view name);

/// A value written as TOML (strings quoted, floats always with '.' or exponent, shortest form
/// that reads back to the same double).
std::string to_toml_literal(const ConfigValue& value);

class Config {
 public:
  /// Every key at its schema default.
  Config();

  /// Defaults, then the embedded preset `name` (see preset_names()).
  static Config from_preset(std::string_view name);
  /// Defaults, then the TOML file at `path`.
  static Config from_file(const std::string& path);
  /// Defaults, then `text`; `source_name` names it in error messages (a path or "<string>").
  static Config from_toml_string(std::string_view text, std::string_view source_name);
  /// A path to an existing file, else the name of a preset; refuses with the list of presets.
  static Config load(std::string_view path_or_preset);

  /// Applies TOML text on top of the current values (keys it names become explicitly set).
  void merge_toml_string(std::string_view text, std::string_view source_name);
  /// Applies one "section.key=value" override; the value is read according to the key's type
  /// (numbers as in TOML, lists as "[a, b, c]" or "a,b,c", strings and choices with or without
  /// quotes).
  void apply_override(std::string_view assignment);

  /// Cross-key rules (tilt end > start, box size in diameters, pendular limit of the linear
  /// capillary model, bridge volume for volume-based laws, dt_fraction vs time.force, ...).
  /// Throws ConfigError listing every broken rule.
  void validate() const;
  /// Accepted but suspicious combinations (a key that has no effect given another key).
  std::vector<std::string> warnings() const;

  // Typed getters. A key that is not in the schema, or a getter of the wrong type, is a
  // programming error: std::logic_error.
  double num(std::string_view key) const;
  std::int64_t integer(std::string_view key) const;
  bool flag(std::string_view key) const;
  const std::string& str(std::string_view key) const;  ///< text and choice keys
  std::vector<double> list(std::string_view key) const;

  /// The value as TOML text ("0.4", "\"history\"", "[1.0, -0.555, 0.346]").
  std::string value_text(std::string_view key) const;
  /// True when the key was given explicitly (file, preset or override), false at its default.
  bool is_set(std::string_view key) const;
  /// Where the value came from: "default", "run.toml:12", "presets/demo.toml:7", "--set".
  const std::string& origin(std::string_view key) const;
  /// Sources applied so far, in order ("presets/demo.toml", "--set contact.friction=0.3").
  const std::vector<std::string>& sources() const { return sources_; }

  /// A problem about `key` in this configuration, with its current value and origin filled in:
  /// for checks done outside this class (the engine's), `throw ConfigError(cfg.problem(...))`.
  ConfigProblem problem(std::string_view key, std::string problem, std::string allowed,
                        std::string fix) const;

  /// Every key, resolved, as TOML that loads back to the same values.
  std::string to_toml() const;
  /// Table for `tiltdem config show`: key, value, unit, default, origin, meaning.
  std::string describe() const;

 private:
  struct Entry {
    ConfigValue value;
    std::string origin;  // empty = default
  };
  std::size_t index_of(std::string_view key) const;  // logic_error if unknown
  const ConfigValue& get(std::string_view key, KeyType type) const;

  std::vector<Entry> entries_;  // parallel to config_schema()
  std::vector<std::string> sources_;
};

/// Resolved values of keys whose default means "take it from another key" and that need nothing
/// but the configuration to resolve. (contact.stiffness = 0 and capillary.range_scale = 0 need
/// grain masses and the capillary law, so the engine resolves those.)
/// contact.wall_friction, with -1 meaning contact.friction.
double effective_wall_friction(const Config& cfg);
/// capillary.strength_scale, with 0 meaning "from capillary.calibration" (physical: 1,
/// paper-heavy-mass: 1e-3, PHYSICS §5.8).
double effective_strength_scale(const Config& cfg);
/// Box extents [m] (x, y, z), converting from mean radii when box.unit = mean_radius.
std::vector<double> box_extent_m(const Config& cfg);

/// Names of the presets shipped in the executable, sorted.
std::vector<std::string> preset_names();
/// The one-line `[preset] description` of a preset; ConfigError if there is no such preset.
std::string preset_description(std::string_view name);

/// The key table of docs/configuration.md (Markdown), generated from the schema.
std::string schema_markdown();

}  // namespace tiltdem
