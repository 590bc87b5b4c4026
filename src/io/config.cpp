// Configuration: reading TOML and overrides against the schema, cross-key validation, output.
#include "io/config.hpp"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>

#include "io/presets.hpp"

namespace tiltdem {
namespace {

// ---------------------------------------------------------------------------------------------
// Small text helpers.

std::string lower(std::string_view s) {
  std::string r(s);
  for (char& c : r) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return r;
}

/// Levenshtein distance, case-insensitive.
std::size_t edit_distance(std::string_view a_in, std::string_view b_in) {
  const std::string a = lower(a_in), b = lower(b_in);
  std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t subst = prev[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1);
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, subst});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

/// Largest edit distance still offered as a suggestion for a word of this length.
std::size_t suggestion_limit(std::size_t length) {
  return std::max<std::size_t>(2, length / 3);
}

/// The closest of `candidates` to `word`, or "" if none is within suggestion_limit().
std::string closest(std::string_view word, const std::vector<std::string_view>& candidates) {
  std::string best;
  std::size_t best_d = suggestion_limit(word.size()) + 1;
  for (std::string_view c : candidates) {
    const std::size_t d = edit_distance(word, c);
    if (d < best_d) {
      best_d = d;
      best = std::string(c);
    }
  }
  return best;
}

std::string quote(std::string_view s) {
  std::string r = "\"";
  for (const char c : s) {
    switch (c) {
      case '"':
        r += "\\\"";
        break;
      case '\\':
        r += "\\\\";
        break;
      case '\n':
        r += "\\n";
        break;
      case '\t':
        r += "\\t";
        break;
      case '\r':
        r += "\\r";
        break;
      default:
        if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
          r += fmt::format("\\u{:04X}", static_cast<unsigned>(static_cast<unsigned char>(c)));
        } else {
          r += c;
        }
    }
  }
  return r + "\"";
}

std::string_view trim(std::string_view s) {
  const auto first = s.find_first_not_of(" \t\r\n");
  if (first == std::string_view::npos) return {};
  const auto last = s.find_last_not_of(" \t\r\n");
  return s.substr(first, last - first + 1);
}

/// Number of characters (UTF-8 code points) for aligning columns.
std::size_t display_width(std::string_view s) {
  std::size_t n = 0;
  for (const char c : s) {
    if ((static_cast<unsigned char>(c) & 0xC0) != 0x80) ++n;
  }
  return n;
}

std::string pad(std::string_view s, std::size_t width) {
  std::string r(s);
  for (std::size_t w = display_width(s); w < width; ++w) r += ' ';
  return r;
}

std::vector<std::string_view> section_names() {
  std::vector<std::string_view> seen;
  for (const KeySpec& s : config_schema()) {
    if (std::find(seen.begin(), seen.end(), s.section()) == seen.end()) seen.push_back(s.section());
  }
  return seen;
}

std::string section_list() {
  std::string r;
  for (std::string_view s : section_names()) r += (r.empty() ? "" : ", ") + std::string(s);
  return r;
}

// ---------------------------------------------------------------------------------------------
// Reading TOML nodes against a schema row.

/// The value of a node as the user wrote it, for messages.
std::string node_text(const toml::node& node) {
  if (node.is_table()) return "(a table)";
  if (const auto* s = node.as_string()) return quote(s->get());
  if (const auto* f = node.as_floating_point()) return to_toml_literal(f->get());
  if (const auto* a = node.as_array()) {
    std::string r = "[";
    for (std::size_t k = 0; k < a->size(); ++k) r += (k ? ", " : "") + node_text(*a->get(k));
    return r + "]";
  }
  std::ostringstream os;
  node.visit([&os](const auto& v) { os << v; });
  return os.str();
}

std::string node_kind(const toml::node& node) {
  switch (node.type()) {
    case toml::node_type::table:
      return "a table";
    case toml::node_type::array:
      return "a list";
    case toml::node_type::string:
      return "a string";
    case toml::node_type::integer:
      return "an integer";
    case toml::node_type::floating_point:
      return "a non-integer number";
    case toml::node_type::boolean:
      return "a boolean";
    default:
      return "a date/time";
  }
}

std::string location(std::string_view source, const toml::node& node) {
  const auto line = node.source().begin.line;
  if (line == 0) return std::string(source);
  return fmt::format("{}:{}", source, line);
}

/// Checks a value of the right type against the row's range / allowed values.
std::optional<ConfigProblem> check_value(const KeySpec& spec, const ConfigValue& value) {
  ConfigProblem p;
  p.key = std::string(spec.name);
  p.value = to_toml_literal(value);
  p.allowed = spec.allowed_text();
  auto out_of_range = [&](double v) {
    if (spec.special && v == *spec.special) return false;
    const bool low = spec.min_inclusive ? v < spec.min : v <= spec.min;
    const bool high = spec.max_inclusive ? v > spec.max : v >= spec.max;
    return low || high;
  };
  const std::string default_text = to_toml_literal(spec.default_value);
  switch (spec.type) {
    case KeyType::real: {
      const double v = std::get<double>(value);
      if (!std::isfinite(v)) {
        p.problem = "not a finite number";
      } else if (out_of_range(v)) {
        p.problem = "out of range";
      } else {
        return std::nullopt;
      }
      p.fix = fmt::format("use a value in {} (default {}; {})", spec.allowed_text(), default_text,
                          spec.meaning);
      return p;
    }
    case KeyType::integer: {
      if (!out_of_range(static_cast<double>(std::get<std::int64_t>(value)))) return std::nullopt;
      p.problem = "out of range";
      p.fix = fmt::format("use an integer in {} (default {}; {})", spec.allowed_text(),
                          default_text, spec.meaning);
      return p;
    }
    case KeyType::choice: {
      const std::string& v = std::get<std::string>(value);
      if (std::find(spec.choices.begin(), spec.choices.end(), v) != spec.choices.end()) {
        return std::nullopt;
      }
      p.problem = "not an allowed value";
      const std::string near = closest(v, spec.choices);
      p.fix = fmt::format("{}write one of {} (default {})",
                          near.empty() ? "" : fmt::format("did you mean \"{}\"? ", near),
                          spec.allowed_text(), default_text);
      return p;
    }
    case KeyType::real_list: {
      for (const double v : std::get<std::vector<double>>(value)) {
        if (!std::isfinite(v)) {
          p.problem = "contains a value that is not a finite number";
          p.fix = fmt::format("give {} finite numbers, e.g. {} (the default)", spec.list_size,
                              default_text);
          return p;
        }
      }
      return std::nullopt;
    }
    case KeyType::boolean:
    case KeyType::text:
      return std::nullopt;
  }
  return std::nullopt;
}

/// Converts `node` to the row's type; on failure appends a problem and returns nullopt.
std::optional<ConfigValue> read_node(const KeySpec& spec, const toml::node& node,
                                     const std::string& where,
                                     std::vector<ConfigProblem>& problems) {
  std::optional<ConfigValue> v;
  switch (spec.type) {
    case KeyType::real:
      if (const auto* f = node.as_floating_point()) v = f->get();
      if (const auto* i = node.as_integer()) v = static_cast<double>(i->get());
      break;
    case KeyType::integer:
      if (const auto* i = node.as_integer()) v = i->get();
      if (const auto* f = node.as_floating_point()) {
        // 2e3 is accepted for 2000; 1.5 is not.
        const double x = f->get();
        if (std::isfinite(x) && std::trunc(x) == x && std::fabs(x) < 9.0e18) {
          v = static_cast<std::int64_t>(x);
        }
      }
      break;
    case KeyType::boolean:
      if (const auto* b = node.as_boolean()) v = b->get();
      break;
    case KeyType::text:
    case KeyType::choice:
      if (const auto* s = node.as_string()) v = s->get();
      break;
    case KeyType::real_list:
      if (const auto* a = node.as_array(); a != nullptr && a->size() == spec.list_size) {
        std::vector<double> xs;
        for (const toml::node& e : *a) {
          if (const auto* f = e.as_floating_point()) {
            xs.push_back(f->get());
          } else if (const auto* i = e.as_integer()) {
            xs.push_back(static_cast<double>(i->get()));
          } else {
            break;
          }
        }
        if (xs.size() == spec.list_size) v = std::move(xs);
      }
      break;
  }
  if (!v) {
    ConfigProblem p;
    p.where = where;
    p.key = std::string(spec.name);
    p.value = node_text(node);
    p.problem = fmt::format("wrong type: expected {}, got {}", spec.type_text(), node_kind(node));
    if (spec.type == KeyType::real_list && node.is_array()) {
      p.problem = fmt::format("wrong type: expected {}, got a list of {} entries", spec.type_text(),
                              node.as_array()->size());
    }
    p.allowed = spec.allowed_text();
    const std::string example = to_toml_literal(spec.default_value);
    if (where == "--set") {
      p.fix = fmt::format("write e.g. --set {}={} (the default)", spec.name, example);
    } else {
      p.fix = fmt::format(
          "write it like {} = {} (the default){}", spec.leaf(), example,
          spec.type == KeyType::choice || spec.type == KeyType::text ? ", with the quotes" : "");
    }
    problems.push_back(std::move(p));
    return std::nullopt;
  }
  if (auto p = check_value(spec, *v)) {
    p->where = where;
    problems.push_back(std::move(*p));
    return std::nullopt;
  }
  return v;
}

ConfigProblem unknown_key_problem(std::string where, std::string name, std::string value) {
  ConfigProblem p;
  p.where = std::move(where);
  p.value = std::move(value);
  p.problem = "unknown key";
  const std::string near = suggest_key(name);
  p.fix = near.empty()
              ? fmt::format(
                    "remove it; the sections are {} and `tiltdem config show` lists "
                    "every key",
                    section_list())
              : fmt::format("did you mean '{}'? Rename it (`tiltdem config show` lists every key)",
                            near);
  p.key = std::move(name);
  return p;
}

struct PendingValue {
  std::size_t index;
  ConfigValue value;
  std::string origin;
};

/// A problem and the source line it is about, to report problems in the order of the file.
using LineProblem = std::pair<std::uint32_t, ConfigProblem>;

/// Walks a parsed table, converting every schema key and reporting every unknown one.
void collect(const toml::table& table, const std::string& prefix, std::string_view source,
             std::vector<PendingValue>& values, std::vector<LineProblem>& found) {
  const auto& schema = config_schema();
  for (auto&& [k, node] : table) {
    const std::string name =
        prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    const std::string where = location(source, node);
    const std::uint32_t line = node.source().begin.line;
    auto report = [&found](const toml::node& at, ConfigProblem p) {
      found.emplace_back(at.source().begin.line, std::move(p));
    };
    if (name == "preset") {
      // Metadata of preset files: [preset] description = "...". Not a configuration key.
      const toml::table* meta = node.as_table();
      if (meta == nullptr) {
        report(node, {where, name, node_text(node), "[preset] must be a table", "",
                      "write [preset] followed by description = \"...\""});
        continue;
      }
      for (auto&& [mk, mnode] : *meta) {
        if (mk.str() != "description" || !mnode.is_string()) {
          report(mnode, {location(source, mnode), "preset." + std::string(mk.str()),
                         node_text(mnode), "unknown preset metadata", "description = \"...\"",
                         "[preset] holds only description = \"one line\""});
        }
      }
      continue;
    }
    if (const KeySpec* spec = find_key_spec(name)) {
      std::vector<ConfigProblem> problems;
      if (auto v = read_node(*spec, node, where, problems)) {
        values.push_back({static_cast<std::size_t>(spec - schema.data()), std::move(*v), where});
      }
      for (ConfigProblem& p : problems) found.emplace_back(line, std::move(p));
      continue;
    }
    if (const toml::table* sub = node.as_table()) {
      if (sub->empty()) {
        ConfigProblem p = unknown_key_problem(where, name, "");
        p.problem = "unknown section";
        const std::string near = closest(name, section_names());
        p.fix = near.empty()
                    ? fmt::format("remove it; the sections are {}", section_list())
                    : fmt::format("did you mean [{}]? The sections are {}", near, section_list());
        report(node, std::move(p));
      }
      collect(*sub, name, source, values, found);
      continue;
    }
    report(node, unknown_key_problem(where, name, node_text(node)));
  }
}

toml::table parse_toml(std::string_view text, std::string_view source) {
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    ConfigProblem p;
    p.where = fmt::format("{}:{}:{}", source, e.source().begin.line, e.source().begin.column);
    p.problem = fmt::format("TOML syntax error: {}", e.description());
    p.fix = "correct the TOML at that line (key = value, strings in quotes, [section] headers)";
    throw ConfigError(std::move(p));
  }
}

/// Reads the text of a `--set` value as the row's type; on failure appends a problem.
std::optional<ConfigValue> read_override_value(const KeySpec& spec, std::string_view raw,
                                               std::vector<ConfigProblem>& problems) {
  auto checked = [&](ConfigValue v) -> std::optional<ConfigValue> {
    if (auto p = check_value(spec, v)) {
      p->where = "--set";
      problems.push_back(std::move(*p));
      return std::nullopt;
    }
    return v;
  };
  const bool is_string = spec.type == KeyType::text || spec.type == KeyType::choice;
  if (is_string && (raw.empty() || (raw.front() != '"' && raw.front() != '\''))) {
    // Strings and choices may be given bare: --set contact.tangential=no_history.
    return checked(std::string(raw));
  }
  const bool bare_list = spec.type == KeyType::real_list && (raw.empty() || raw.front() != '[');
  const std::string doc = bare_list ? fmt::format("v = [{}]", raw) : fmt::format("v = {}", raw);
  std::optional<toml::table> parsed;
  try {
    parsed = toml::parse(std::string_view(doc), std::string_view("--set"));
  } catch (const toml::parse_error&) {
    // Not TOML: a bare number may still be readable below.
  }
  if (parsed && parsed->size() == 1) return read_node(spec, *parsed->get("v"), "--set", problems);
  if (spec.type == KeyType::real) {
    // TOML refuses ".5" and "1."; a command line should not.
    double number = 0;
    const char* end = raw.data() + raw.size();
    const auto [ptr, ec] = std::from_chars(raw.data(), end, number);
    if (ec == std::errc() && ptr == end) return checked(number);
  }
  problems.push_back({"--set", std::string(spec.name), std::string(raw),
                      fmt::format("cannot read the value: expected {}", spec.type_text()),
                      spec.allowed_text(),
                      fmt::format("write e.g. --set {}={} (the default)", spec.name,
                                  to_toml_literal(spec.default_value))});
  return std::nullopt;
}

const EmbeddedPreset* find_preset(std::string_view name) {
  for (const EmbeddedPreset& p : embedded_presets()) {
    if (name == p.name) return &p;
  }
  return nullptr;
}

std::string preset_list() {
  std::string r;
  for (const std::string& n : preset_names()) r += (r.empty() ? "" : ", ") + n;
  return r;
}

ConfigProblem no_such_preset(std::string_view name) {
  std::vector<std::string> names = preset_names();
  std::vector<std::string_view> views(names.begin(), names.end());
  const std::string near = closest(name, views);
  ConfigProblem p;
  p.where = "preset";
  p.value = std::string(name);
  p.problem = "no such preset";
  p.allowed = preset_list();
  p.fix = near.empty() ? "use one of the presets (`tiltdem presets`)"
                       : fmt::format("did you mean '{}'?", near);
  return p;
}

std::string escape_cell(std::string_view s) {
  std::string r;
  for (const char c : s) {
    if (c == '|') r += '\\';
    r += c;
  }
  return r;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Errors.

std::string ConfigProblem::message() const {
  std::string m;
  if (!where.empty()) m += where + ": ";
  if (!key.empty()) {
    m += key;
    if (!value.empty()) m += " = " + value;
    m += ": ";
  } else if (!value.empty()) {
    m += "'" + value + "': ";
  }
  m += problem;
  if (!allowed.empty()) m += "; allowed: " + allowed;
  if (!fix.empty()) m += ". Fix: " + fix;
  return m;
}

namespace {
std::string join_problems(const std::vector<ConfigProblem>& problems) {
  if (problems.size() == 1) return "invalid configuration: " + problems.front().message();
  std::string m = fmt::format("invalid configuration ({} problems):", problems.size());
  for (const ConfigProblem& p : problems) m += "\n  - " + p.message();
  return m;
}
}  // namespace

ConfigError::ConfigError(const std::string& message) : std::runtime_error(message) {}

ConfigError::ConfigError(ConfigProblem problem)
    : ConfigError(std::vector<ConfigProblem>{std::move(problem)}) {}

ConfigError::ConfigError(std::vector<ConfigProblem> problems)
    : std::runtime_error(join_problems(problems)), problems_(std::move(problems)) {}

// ---------------------------------------------------------------------------------------------
// Schema-level helpers.

std::string suggest_key(std::string_view name) {
  const auto dot = name.rfind('.');
  const std::string_view section = dot == std::string_view::npos ? "" : name.substr(0, dot);
  const std::string_view leaf = dot == std::string_view::npos ? name : name.substr(dot + 1);
  std::string best;
  std::size_t best_score = std::string_view::npos;
  for (const KeySpec& s : config_schema()) {
    const std::size_t whole = edit_distance(name, s.name);
    const std::size_t by_leaf = edit_distance(leaf, s.leaf()) + (section == s.section() ? 0 : 1);
    const std::size_t score = std::min(whole, by_leaf);
    if (score < best_score) {
      best_score = score;
      best = std::string(s.name);
    }
  }
  if (best_score > suggestion_limit(leaf.size())) return {};
  return best;
}

std::string to_toml_literal(const ConfigValue& value) {
  struct Visitor {
    std::string operator()(double v) const {
      if (std::isnan(v)) return "nan";
      if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
      std::string s = fmt::format("{}", v);
      if (s.find_first_of(".eE") == std::string::npos) s += ".0";
      return s;
    }
    std::string operator()(std::int64_t v) const { return fmt::format("{}", v); }
    std::string operator()(bool v) const { return v ? "true" : "false"; }
    std::string operator()(const std::string& v) const { return quote(v); }
    std::string operator()(const std::vector<double>& v) const {
      std::string s = "[";
      for (std::size_t k = 0; k < v.size(); ++k) s += (k ? ", " : "") + (*this)(v[k]);
      return s + "]";
    }
  };
  return std::visit(Visitor{}, value);
}

// ---------------------------------------------------------------------------------------------
// Config.

Config::Config() {
  const auto& schema = config_schema();
  entries_.reserve(schema.size());
  for (const KeySpec& s : schema) entries_.push_back({s.default_value, {}});
}

Config Config::from_preset(std::string_view name) {
  const EmbeddedPreset* p = find_preset(name);
  if (p == nullptr) throw ConfigError(no_such_preset(name));
  Config c;
  c.merge_toml_string(p->toml, fmt::format("presets/{}.toml", p->name));
  return c;
}

Config Config::from_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    ConfigProblem p;
    p.where = path;
    p.problem = fmt::format("cannot read the configuration file ({})", std::strerror(errno));
    p.fix = "check the path, or name a preset (`tiltdem presets`)";
    throw ConfigError(std::move(p));
  }
  std::ostringstream text;
  text << in.rdbuf();
  Config c;
  c.merge_toml_string(text.str(), path);
  return c;
}

Config Config::from_toml_string(std::string_view text, std::string_view source_name) {
  Config c;
  c.merge_toml_string(text, source_name);
  return c;
}

Config Config::load(std::string_view path_or_preset) {
  const std::string arg(path_or_preset);
  std::error_code ec;
  if (std::filesystem::is_regular_file(arg, ec)) return from_file(arg);
  if (find_preset(arg) != nullptr) return from_preset(arg);
  ConfigProblem p = no_such_preset(arg);
  p.where = "";
  p.problem = "neither a readable file nor a preset";
  p.allowed = "a TOML file, or a preset: " + preset_list();
  throw ConfigError(std::move(p));
}

void Config::merge_toml_string(std::string_view text, std::string_view source_name) {
  const toml::table table = parse_toml(text, source_name);
  std::vector<PendingValue> values;
  std::vector<LineProblem> found;
  collect(table, "", source_name, values, found);
  if (!found.empty()) {
    std::stable_sort(found.begin(), found.end(),
                     [](const LineProblem& a, const LineProblem& b) { return a.first < b.first; });
    std::vector<ConfigProblem> problems;
    for (LineProblem& f : found) problems.push_back(std::move(f.second));
    throw ConfigError(std::move(problems));
  }
  for (PendingValue& v : values) entries_[v.index] = {std::move(v.value), std::move(v.origin)};
  sources_.emplace_back(source_name);
}

void Config::apply_override(std::string_view assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string_view::npos) {
    throw ConfigError(ConfigProblem{"--set", "", std::string(assignment),
                                    "not of the form key=value", "",
                                    "write --set section.key=value, e.g. contact.friction=0.3"});
  }
  const std::string name(trim(assignment.substr(0, eq)));
  const std::string_view raw = trim(assignment.substr(eq + 1));
  const KeySpec* spec = find_key_spec(name);
  if (spec == nullptr) throw ConfigError(unknown_key_problem("--set", name, std::string(raw)));

  std::vector<ConfigProblem> problems;
  std::optional<ConfigValue> value = read_override_value(*spec, raw, problems);
  if (!problems.empty()) throw ConfigError(std::move(problems));
  entries_[static_cast<std::size_t>(spec - config_schema().data())] = {std::move(*value), "--set"};
  sources_.push_back(fmt::format("--set {}={}", name, raw));
}

std::size_t Config::index_of(std::string_view key) const {
  const KeySpec* spec = find_key_spec(key);
  if (spec == nullptr) {
    const std::string near = suggest_key(key);
    throw std::logic_error(fmt::format("Config: no key '{}' in the schema{}", key,
                                       near.empty() ? "" : " (did you mean '" + near + "'?)"));
  }
  return static_cast<std::size_t>(spec - config_schema().data());
}

const ConfigValue& Config::get(std::string_view key, KeyType type) const {
  const std::size_t i = index_of(key);
  const KeySpec& spec = config_schema()[i];
  const bool string_like = type == KeyType::text && spec.type == KeyType::choice;
  if (spec.type != type && !string_like) {
    throw std::logic_error(
        fmt::format("Config: key '{}' is {}, read with the wrong getter", key, spec.type_text()));
  }
  return entries_[i].value;
}

double Config::num(std::string_view key) const {
  return std::get<double>(get(key, KeyType::real));
}

std::int64_t Config::integer(std::string_view key) const {
  return std::get<std::int64_t>(get(key, KeyType::integer));
}

bool Config::flag(std::string_view key) const {
  return std::get<bool>(get(key, KeyType::boolean));
}

const std::string& Config::str(std::string_view key) const {
  return std::get<std::string>(get(key, KeyType::text));
}

std::vector<double> Config::list(std::string_view key) const {
  return std::get<std::vector<double>>(get(key, KeyType::real_list));
}

std::string Config::value_text(std::string_view key) const {
  return to_toml_literal(entries_[index_of(key)].value);
}

bool Config::is_set(std::string_view key) const {
  return !entries_[index_of(key)].origin.empty();
}

const std::string& Config::origin(std::string_view key) const {
  static const std::string by_default = "default";
  const Entry& e = entries_[index_of(key)];
  return e.origin.empty() ? by_default : e.origin;
}

ConfigProblem Config::problem(std::string_view key, std::string problem, std::string allowed,
                              std::string fix) const {
  return ConfigProblem{is_set(key) ? origin(key) : "(default)",
                       std::string(key),
                       value_text(key),
                       std::move(problem),
                       std::move(allowed),
                       std::move(fix)};
}

// ---------------------------------------------------------------------------------------------
// Cross-key rules.

void Config::validate() const {
  std::vector<ConfigProblem> problems;
  auto add = [&](std::string_view key, std::string what, std::string allowed, std::string fix) {
    problems.push_back(problem(key, std::move(what), std::move(allowed), std::move(fix)));
  };

  // Tilting must go somewhere.
  const double start = num("tilt.start_angle"), end = num("tilt.end_angle");
  if (!(end > start)) {
    add("tilt.end_angle", fmt::format("must be larger than tilt.start_angle = {}", start),
        fmt::format("(tilt.start_angle, 90] = ({}, 90]", start),
        "raise tilt.end_angle or lower tilt.start_angle");
  }

  // The box must hold a few of the largest grains in every direction.
  const double d_mean = num("grains.diameter");
  const double d_max = d_mean * (1 + num("grains.dispersion"));
  constexpr double min_diameters = 4;
  const std::vector<double> extent = box_extent_m(*this);
  const bool in_radii = str("box.unit") == "mean_radius";
  const char* dims[] = {"box.length", "box.width", "box.height"};
  for (int k = 0; k < 3; ++k) {
    if (extent[k] < min_diameters * d_max) {
      const double need = min_diameters * d_max / (in_radii ? d_mean / 2 : 1.0);
      add(dims[k],
          fmt::format("the box is {:.4g} m = {:.3g} largest diameters along this side", extent[k],
                      extent[k] / d_max),
          fmt::format(">= {} largest diameters D_mean(1+sigma_R) = {:.4g} {}", min_diameters, need,
                      in_radii ? "R_mean" : "m"),
          fmt::format("enlarge {} to at least {:.4g} (box.unit = {})", dims[k], need,
                      str("box.unit")));
    }
  }

  // Capillary laws.
  const std::string& model = str("capillary.model");
  constexpr double pendular_limit = 0.75;
  if (model == "linear") {
    const double rh = num("capillary.humidity");
    if (rh > pendular_limit) {
      add("capillary.humidity",
          "beyond the pendular regime where the linear (Kelvin-radius) capillary model holds "
          "(PHYSICS §5.7)",
          fmt::format("(0, {}] with capillary.model = linear", pendular_limit),
          fmt::format("lower capillary.humidity to at most {} (the paper stops at 0.7), or use a "
                      "bridge-volume law (capillary.model = willett with capillary.bridge_volume)",
                      pendular_limit));
    } else if (rh == 0) {
      add("capillary.humidity",
          "RH = 0 gives a zero Kelvin radius: a bridge with no range, whose contact force still "
          "acts",
          fmt::format("(0, {}] with capillary.model = linear", pendular_limit),
          "set capillary.humidity > 0 (the paper's quasi-dry case is 0.02), or "
          "capillary.model = none for a dry run");
    }
    if (num("capillary.range_ref_humidity") > pendular_limit) {
      add("capillary.range_ref_humidity",
          "beyond the pendular regime of the linear capillary model (PHYSICS §5.7)",
          fmt::format("(0, {}] with capillary.model = linear", pendular_limit),
          "use the default 0.7, or give capillary.range_scale directly");
    }
  }
  if ((model == "exponential" || model == "willett" || model == "mikami") &&
      num("capillary.bridge_volume") == 0) {
    const double example = 0.01 * std::numbers::pi / 6 * d_mean * d_mean * d_mean;
    add("capillary.bridge_volume", fmt::format("capillary.model = {} needs a bridge volume", model),
        "(0, inf) with this model",
        fmt::format("set capillary.bridge_volume in m^3, e.g. {:.3g} (1 % of a mean grain's "
                    "volume), or use capillary.model = linear",
                    example));
  }

  // Time step: more than t_c/10 only on request (SPEC §8).
  constexpr double dt_limit = 0.1;
  if (num("time.dt_fraction") > dt_limit && !flag("time.force")) {
    add("time.dt_fraction", "dt above t_c/10 does not resolve the contacts",
        fmt::format("(0, {}], or up to 1 with time.force = true", dt_limit),
        "lower time.dt_fraction (default 0.02 = t_c/50), or set time.force = true (--force) "
        "to run anyway");
  }

  if (flag("bonds.enabled") && num("bonds.strength") == 0) {
    add("bonds.strength", "bonds are enabled but have zero strength (they break at once)",
        "(0, inf) with bonds.enabled = true",
        "set bonds.strength in newtons, or bonds.enabled = false");
  }

  // Measurements.
  if (num("measure.stop_velocity_factor") >= num("measure.onset_velocity_factor")) {
    add("measure.stop_velocity_factor",
        fmt::format("must be below measure.onset_velocity_factor = {} (onset/stop hysteresis)",
                    num("measure.onset_velocity_factor")),
        fmt::format("(0, {})", num("measure.onset_velocity_factor")),
        "lower measure.stop_velocity_factor or raise measure.onset_velocity_factor");
  }
  if (num("measure.interval_time") == 0 && num("measure.interval_angle") == 0) {
    add("measure.interval_time", "time series off by both time and angle",
        "> 0 for measure.interval_time or measure.interval_angle",
        "set measure.interval_time (e.g. 0.01) or measure.interval_angle (e.g. 0.1)");
  }
  constexpr double min_bins = 3;
  const double length_r = extent[0] / (d_mean / 2);
  const double bins =
      (length_r - 2 * num("measure.wall_exclusion")) / num("measure.slope_bin_width");
  if (bins < min_bins) {
    add("measure.slope_bin_width",
        fmt::format("only {:.3g} surface bins fit along a {:.4g} R_mean box after the wall "
                    "exclusions; the slope fit needs {}",
                    std::max(bins, 0.0), length_r, min_bins),
        fmt::format("(box.length - 2 wall_exclusion)/slope_bin_width >= {}", min_bins),
        "lower measure.slope_bin_width or measure.wall_exclusion, or lengthen the box");
  }

  if (!problems.empty()) throw ConfigError(std::move(problems));
}

std::vector<std::string> Config::warnings() const {
  std::vector<std::string> w;
  const std::string& model = str("capillary.model");
  if (model == "none") {
    for (const char* k : {"capillary.humidity", "capillary.walls", "capillary.form_on",
                          "capillary.distant_bridges_at_humidify", "capillary.calibration",
                          "capillary.strength_scale", "capillary.bridge_volume"}) {
      if (is_set(k) && entries_[index_of(k)].value != find_key_spec(k)->default_value) {
        w.push_back(fmt::format("{} = {} ({}) has no effect with capillary.model = none", k,
                                value_text(k), origin(k)));
      }
    }
  } else {
    if (num("capillary.strength_scale") != 0 && is_set("capillary.calibration")) {
      w.push_back(fmt::format("capillary.strength_scale = {} overrides capillary.calibration = {}",
                              value_text("capillary.strength_scale"),
                              value_text("capillary.calibration")));
    }
    if (model == "linear" && num("capillary.bridge_volume") != 0) {
      w.push_back("capillary.bridge_volume is not used by capillary.model = linear");
    }
    if (model != "linear" && is_set("capillary.humidity")) {
      w.push_back(
          fmt::format("capillary.humidity is not used by capillary.model = {} (it takes "
                      "capillary.bridge_volume)",
                      model));
    }
    if (model == "linear" && num("capillary.range_scale") != 0 &&
        (is_set("capillary.range_ref_fraction") || is_set("capillary.range_ref_humidity"))) {
      w.push_back("capillary.range_ref_* are ignored because capillary.range_scale is set");
    }
  }
  if (num("contact.stiffness") != 0 && is_set("contact.kappa")) {
    w.push_back("contact.kappa is ignored because contact.stiffness is set");
  }
  if (!flag("bonds.enabled") && num("bonds.strength") != 0) {
    w.push_back("bonds.strength has no effect with bonds.enabled = false");
  }

  return w;
}

// ---------------------------------------------------------------------------------------------
// Output.

namespace {
/// The unit column of a key, with the box extents' unit resolved from box.unit.
std::string shown_unit(const KeySpec& s, const Config& cfg) {
  if (s.unit != "box.unit") return std::string(s.unit);
  return cfg.str("box.unit") == "m" ? "m" : "R_mean";
}
}  // namespace

std::string Config::to_toml() const {
  const auto& schema = config_schema();
  std::string out =
      "# tiltdem configuration, fully resolved: every key, in SI units (angles in degrees).\n"
      "# Load it again with `tiltdem run THIS_FILE`.\n# sources: defaults";
  for (const std::string& s : sources_) {
    std::string one_line = s;  // a comment ends at a line break
    std::replace_if(
        one_line.begin(), one_line.end(), [](char c) { return c == '\n' || c == '\r'; }, ' ');
    out += " < " + one_line;
  }
  out += "\n";
  std::string_view section;
  for (std::size_t i = 0; i < schema.size(); ++i) {
    const KeySpec& s = schema[i];
    if (s.section() != section) {
      section = s.section();
      out += fmt::format("\n[{}]\n", section);
    }
    const std::string line = fmt::format("{} = {}", s.leaf(), to_toml_literal(entries_[i].value));
    out += fmt::format("{}  # [{}] {}\n", pad(line, 44), shown_unit(s, *this), s.meaning);
  }
  return out;
}

std::string Config::describe() const {
  const auto& schema = config_schema();
  struct Row {
    std::string cells[5];
    std::string_view meaning;
  };
  std::vector<Row> rows;
  rows.push_back({{"key", "value", "unit", "default", "from"}, "meaning"});
  for (std::size_t i = 0; i < schema.size(); ++i) {
    const KeySpec& s = schema[i];
    rows.push_back({{std::string(s.name), to_toml_literal(entries_[i].value), shown_unit(s, *this),
                     to_toml_literal(s.default_value), origin(s.name)},
                    s.meaning});
  }
  std::size_t width[5] = {0, 0, 0, 0, 0};
  for (const Row& r : rows) {
    for (int c = 0; c < 5; ++c) width[c] = std::max(width[c], display_width(r.cells[c]));
  }
  std::string out = "sources: defaults";
  for (const std::string& s : sources_) out += " < " + s;
  out += "\n";
  std::string_view section = "key";
  for (const Row& r : rows) {
    const std::string_view this_section =
        std::string_view(r.cells[0]).substr(0, r.cells[0].find('.'));
    if (this_section != section) {
      out += "\n";
      section = this_section;
    }
    std::string line;
    for (int c = 0; c < 5; ++c) line += pad(r.cells[c], width[c] + 2);
    out += line + std::string(r.meaning) + "\n";
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Derived values and presets.

double effective_wall_friction(const Config& cfg) {
  const double mu_w = cfg.num("contact.wall_friction");
  return mu_w < 0 ? cfg.num("contact.friction") : mu_w;
}

double effective_strength_scale(const Config& cfg) {
  const double f = cfg.num("capillary.strength_scale");
  if (f > 0) return f;
  return cfg.str("capillary.calibration") == "paper-heavy-mass" ? 1e-3 : 1.0;
}

std::vector<double> box_extent_m(const Config& cfg) {
  const double scale = cfg.str("box.unit") == "m" ? 1.0 : cfg.num("grains.diameter") / 2;
  return {cfg.num("box.length") * scale, cfg.num("box.width") * scale,
          cfg.num("box.height") * scale};
}

std::vector<std::string> preset_names() {
  std::vector<std::string> names;
  for (const EmbeddedPreset& p : embedded_presets()) names.emplace_back(p.name);
  std::sort(names.begin(), names.end());
  return names;
}

std::string preset_description(std::string_view name) {
  const EmbeddedPreset* p = find_preset(name);
  if (p == nullptr) throw ConfigError(no_such_preset(name));
  const toml::table t = parse_toml(p->toml, fmt::format("presets/{}.toml", p->name));
  return std::string(t["preset"]["description"].value_or(std::string_view{}));
}

std::string schema_markdown() {
  std::string out;
  std::string_view section;
  for (const KeySpec& s : config_schema()) {
    if (s.section() != section) {
      section = s.section();
      out += fmt::format(
          "\n### [{}]\n\n| key | type | unit | default | allowed | meaning |\n"
          "|---|---|---|---|---|---|\n",
          section);
    }
    const char* type = "";
    switch (s.type) {
      case KeyType::real:
        type = "float";
        break;
      case KeyType::integer:
        type = "int";
        break;
      case KeyType::boolean:
        type = "bool";
        break;
      case KeyType::text:
        type = "string";
        break;
      case KeyType::choice:
        type = "enum";
        break;
      case KeyType::real_list:
        type = "list of floats";
        break;
    }
    out += fmt::format("| `{}` | {} | {} | `{}` | {} | {} |\n", s.name, type, escape_cell(s.unit),
                       escape_cell(to_toml_literal(s.default_value)), escape_cell(s.allowed_text()),
                       escape_cell(s.meaning));
  }
  return out;
}

}  // namespace tiltdem
