// Parameter studies: plan, run (child processes), summarise. See sweep.hpp and docs/studies.md.
#include "experiment/sweep.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <spawn.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>
#include <thread>

#include "core/interrupt.hpp"
#include "experiment/model.hpp"
#include "io/atomic_file.hpp"
#include "io/config.hpp"
#include "io/h5file.hpp"
#include "io/state_io.hpp"

extern char** environ;

namespace tiltdem {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(" \t");
  return std::string(s.substr(b, e - b + 1));
}

/// Splits "a,b,[1,2],c" at the commas outside brackets.
std::vector<std::string> split_values(std::string_view text) {
  std::vector<std::string> out;
  int depth = 0;
  std::string cur;
  for (char c : text) {
    if (c == '[') ++depth;
    if (c == ']') depth = std::max(0, depth - 1);
    if (c == ',' && depth == 0) {
      out.push_back(trim(cur));
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(trim(cur));
  return out;
}

ConfigError sweep_error(std::string key, std::string value, std::string problem,
                        std::string allowed, std::string fix) {
  ConfigProblem p;
  p.where = "--vary";
  p.key = std::move(key);
  p.value = std::move(value);
  p.problem = std::move(problem);
  p.allowed = std::move(allowed);
  p.fix = std::move(fix);
  return ConfigError(std::move(p));
}

/// A value as the plotting tools write it: strings as they are, everything else as JSON.
std::string value_text(const nlohmann::json& v) {
  return v.is_string() ? v.get<std::string>() : v.dump();
}

/// A value as part of a directory name: [A-Za-z0-9._+-], anything else becomes '_'.
std::string name_part(const nlohmann::json& v) {
  std::string s = value_text(v);
  for (char& c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '+' ||
          c == '-'))
      c = '_';
  return s;
}

/// The value of `key` read back from a configuration, typed as the key is.
nlohmann::json typed_value(const Config& cfg, const KeySpec& spec) {
  const std::string key(spec.name);
  switch (spec.type) {
    case KeyType::real:
      return cfg.num(key);
    case KeyType::integer:
      return cfg.integer(key);
    case KeyType::boolean:
      return cfg.flag(key);
    case KeyType::text:
    case KeyType::choice:
      return cfg.str(key);
    case KeyType::real_list:
      return cfg.list(key);
  }
  return nullptr;
}

SweepAxis parse_axis(const std::string& item, const std::string& config) {
  const auto eq = item.find('=');
  if (eq == std::string::npos || trim(item.substr(eq + 1)).empty())
    throw sweep_error(trim(item.substr(0, eq)), "", "no values given", "key=v1,v2,...",
                      "write --vary section.key=v1,v2,...");
  SweepAxis a;
  a.key = trim(item.substr(0, eq));
  const KeySpec* spec = find_key_spec(a.key);
  if (spec == nullptr) {
    const std::string near = suggest_key(a.key);
    throw sweep_error(a.key, "", "unknown configuration key", "",
                      near.empty() ? "see `tiltdem config show` for the keys"
                                   : fmt::format("did you mean '{}'?", near));
  }
  if (a.key == "run.seed")
    throw sweep_error(a.key, "", "the seed is not varied with --vary", "",
                      "use --seeds K (seeds run.seed + 0 .. K-1; set the first with --set "
                      "run.seed=S)");
  if (a.key == "run.name")
    throw sweep_error(a.key, "", "run.name does not change a run", "",
                      "the runs are named by the sweep (DIR/runs/<name>)");
  for (const std::string& text : split_values(item.substr(eq + 1))) {
    if (text.empty())
      throw sweep_error(a.key, item.substr(eq + 1), "an empty value", "key=v1,v2,...",
                        "remove the extra comma");
    Config probe = Config::load(config);
    try {
      probe.apply_override(a.key + "=" + text);
    } catch (const ConfigError& e) {
      throw ConfigError(fmt::format("--vary {}: {}", item, e.what()));
    }
    nlohmann::json v = typed_value(probe, *spec);
    for (const auto& w : a.values)
      if (w == v)
        throw sweep_error(a.key, text, "the value is listed twice", "", "list each value once");
    a.values.push_back(std::move(v));
    a.texts.push_back(text);
  }
  return a;
}

std::string assignment_key(const std::string& set) {
  return trim(std::string_view(set).substr(0, set.find('=')));
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// The last `max_lines` lines (at most max_bytes) of a text file.
std::string tail_of(const fs::path& p, std::size_t max_lines, std::size_t max_bytes) {
  std::string t = read_text(p);
  if (t.size() > max_bytes) t = t.substr(t.size() - max_bytes);
  std::size_t pos = t.size(), lines = 0;
  if (pos > 0 && t[pos - 1] == '\n') --pos;  // the final line break ends the last line
  while (pos > 0 && lines < max_lines) {
    const auto nl = t.rfind('\n', pos - 1);
    ++lines;
    if (nl == std::string::npos) return t;
    pos = nl;
  }
  return lines < max_lines ? t : t.substr(pos + 1);
}

/// summary.json of a run, or null when missing or unreadable.
nlohmann::json read_summary(const fs::path& run_dir) {
  const fs::path p = run_dir / "summary.json";
  std::error_code ec;
  if (!fs::is_regular_file(p, ec)) return nullptr;
  try {
    return nlohmann::json::parse(read_text(p));
  } catch (const nlohmann::json::exception&) {
    return nullptr;
  }
}

bool summary_complete(const nlohmann::json& s) {
  return s.is_object() && s.contains("complete") && s["complete"].is_boolean() &&
         s["complete"].get<bool>();
}

/// A finite number at j[key], else NaN.
double number_at(const nlohmann::json& j, const char* key) {
  if (!j.is_object() || !j.contains(key)) return kNaN;
  const auto& v = j[key];
  if (!v.is_number()) return kNaN;
  const double x = v.get<double>();
  return std::isfinite(x) ? x : kNaN;
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) {
    if (c == '"') q += '"';
    q += c;
  }
  return q + "\"";
}

std::string csv_line(const std::vector<std::string>& fields) {
  std::string s;
  for (std::size_t i = 0; i < fields.size(); ++i) {
    if (i) s += ',';
    s += csv_field(fields[i]);
  }
  s += '\n';
  return s;
}

std::string num_text(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  return fmt::format("{}", x);
}

std::string duration_text(double s) {
  if (!(s >= 0) || !std::isfinite(s)) return "?";
  const auto t = static_cast<long long>(s + 0.5);
  if (t < 60) return fmt::format("{}s", t);
  if (t < 3600) return fmt::format("{}m{:02d}s", t / 60, t % 60);
  return fmt::format("{}h{:02d}m", t / 3600, (t % 3600) / 60);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Statistics

double student_t975(int df) {
  if (df < 1) return kNaN;
  if (df > 100000) return 1.959963984540054;
  // P(|T| < t) for integer df in closed form (Abramowitz & Stegun 26.7.3-4), then bisection.
  const auto two_sided = [df](double t) {
    const double th = std::atan(t / std::sqrt(static_cast<double>(df)));
    const double s = std::sin(th), c2 = std::cos(th) * std::cos(th);
    if (df % 2 == 1) {
      if (df == 1) return 2 * th / std::numbers::pi;
      double term = 1, sum = 1;
      for (int k = 2; k <= df - 3; k += 2) {
        term *= c2 * k / (k + 1);
        sum += term;
      }
      return 2 / std::numbers::pi * (th + s * std::cos(th) * sum);
    }
    double term = 1, sum = 1;
    for (int k = 1; k <= df - 3; k += 2) {
      term *= c2 * k / (k + 1);
      sum += term;
    }
    return s * sum;
  };
  double lo = 0, hi = 1000;
  for (int i = 0; i < 200 && hi - lo > 0; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (mid == lo || mid == hi) break;
    (two_sided(mid) < 0.95 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

SampleStats sample_stats(const std::vector<double>& x) {
  SampleStats r;
  r.mean = r.std = r.ci95 = kNaN;
  double sum = 0;
  for (double v : x)
    if (!std::isnan(v)) sum += v, ++r.n;
  if (r.n == 0) return r;
  r.mean = sum / static_cast<double>(r.n);
  if (r.n < 2) return r;
  double ss = 0;
  for (double v : x)
    if (!std::isnan(v)) ss += (v - r.mean) * (v - r.mean);
  r.std = std::sqrt(ss / static_cast<double>(r.n - 1));
  r.ci95 = student_t975(static_cast<int>(r.n - 1)) * r.std / std::sqrt(static_cast<double>(r.n));
  return r;
}

// ---------------------------------------------------------------------------------------------
// Plan

bool packing_relevant_key(std::string_view key) {
  if (key == "run.seed") return true;
  for (std::string_view s :
       {"grains.", "box.", "prepare.", "contact.", "gravity.", "time.", "neighbor."})
    if (key.starts_with(s)) return true;
  return false;
}

std::string config_values_text(const std::string& toml) {
  std::string out;
  std::istringstream in(toml);
  for (std::string line; std::getline(in, line);)
    if (!line.starts_with("#")) out += line + "\n";
  return out;
}

nlohmann::ordered_json SweepPlan::params(const SweepRun& r) const {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  for (std::size_t a = 0; a < axes.size(); ++a) j[axes[a].key] = axes[a].values[r.value[a]];
  return j;
}

nlohmann::ordered_json SweepPlan::combo_params(std::size_t combo) const {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  std::size_t rest = combo;
  std::vector<std::size_t> idx(axes.size());
  for (std::size_t a = axes.size(); a-- > 0;) {
    idx[a] = rest % axes[a].values.size();
    rest /= axes[a].values.size();
  }
  for (std::size_t a = 0; a < axes.size(); ++a) j[axes[a].key] = axes[a].values[idx[a]];
  return j;
}

SweepPlan plan_sweep(const SweepOptions& opt) {
  SweepPlan plan;
  if (opt.seeds < 1)
    throw ConfigError(
        fmt::format("--seeds {}: the number of seeds must be at least 1. Fix: "
                    "--seeds 1 or more.",
                    opt.seeds));
  std::error_code ec;
  plan.config =
      fs::is_regular_file(opt.config, ec) ? fs::canonical(opt.config).string() : opt.config;
  plan.sets = opt.sets;
  plan.seeds = opt.seeds;
  {
    Config base = Config::load(plan.config);
    for (const auto& s : opt.sets) base.apply_override(s);
    plan.base_seed = base.integer("run.seed");
  }
  for (const auto& item : opt.vary) {
    SweepAxis a = parse_axis(item, plan.config);
    for (const auto& b : plan.axes)
      if (b.key == a.key)
        throw sweep_error(a.key, "", "the key is varied twice", "",
                          "give all its values in one --vary key=v1,v2,...");
    for (const auto& s : opt.sets)
      if (assignment_key(s) == a.key)
        throw sweep_error(a.key, "", "the key is both set (--set) and varied (--vary)", "",
                          "drop one of them");
    plan.axes.push_back(std::move(a));
  }
  plan.combos = 1;
  for (const auto& a : plan.axes) {
    plan.combos *= a.values.size();
    if (plan.combos * static_cast<std::size_t>(plan.seeds) > 100000)
      throw ConfigError("the sweep has more than 100000 runs. Fix: vary fewer values.");
  }

  std::map<std::string, std::size_t> packing_index;
  std::map<std::string, std::size_t> names;
  for (std::size_t c = 0; c < plan.combos; ++c) {
    std::vector<std::size_t> idx(plan.axes.size());
    std::size_t rest = c;
    for (std::size_t a = plan.axes.size(); a-- > 0;) {
      idx[a] = rest % plan.axes[a].values.size();
      rest /= plan.axes[a].values.size();
    }
    for (int k = 0; k < plan.seeds; ++k) {
      SweepRun r;
      r.combo = c;
      r.value = idx;
      r.seed = plan.base_seed + k;
      std::string name, pname;
      std::vector<std::string> psets = opt.sets;
      r.sets = opt.sets;
      for (std::size_t a = 0; a < plan.axes.size(); ++a) {
        const SweepAxis& ax = plan.axes[a];
        const std::string part = ax.key + "-" + name_part(ax.values[idx[a]]);
        const std::string set = ax.key + "=" + ax.texts[idx[a]];
        name += part + "__";
        r.sets.push_back(set);
        if (packing_relevant_key(ax.key)) {
          pname += part + "__";
          psets.push_back(set);
        }
      }
      const std::string seed_set = fmt::format("run.seed={}", r.seed);
      r.sets.push_back(seed_set);
      psets.push_back(seed_set);
      r.name = name + fmt::format("seed-{}", r.seed);
      pname += fmt::format("seed-{}", r.seed);
      if (names.count(r.name))
        throw ConfigError(
            fmt::format("two runs of the sweep would both be named '{}' (values "
                        "that differ only in characters other than letters, "
                        "digits and . _ + -). Fix: vary distinct values.",
                        r.name));
      names[r.name] = plan.runs.size();

      Config cfg = Config::load(plan.config);
      for (const auto& s : r.sets) cfg.apply_override(s);
      try {
        cfg.validate();
        (void)build_model(cfg);  // the engine's checks (dt against t_c, box size, ...)
      } catch (const ConfigError& e) {
        throw ConfigError(fmt::format("run {} of the sweep is refused:\n{}", r.name, e.what()));
      }
      r.config_values = config_values_text(cfg.to_toml());

      auto it = packing_index.find(pname);
      if (it == packing_index.end()) {
        SweepPacking p;
        p.name = pname;
        p.sets = psets;
        Config pc = Config::load(plan.config);
        for (const auto& s : psets) pc.apply_override(s);
        p.config_values = config_values_text(pc.to_toml());
        it = packing_index.emplace(pname, plan.packings.size()).first;
        plan.packings.push_back(std::move(p));
      }
      r.packing = it->second;
      plan.runs.push_back(std::move(r));
    }
  }
  return plan;
}

const char* status_name(RunStatus s) {
  switch (s) {
    case RunStatus::pending:
      return "pending";
    case RunStatus::running:
      return "running";
    case RunStatus::done:
      return "done";
    case RunStatus::failed:
      return "failed";
    case RunStatus::interrupted:
      return "interrupted";
  }
  return "pending";
}

// ---------------------------------------------------------------------------------------------
// Summary

std::string sweep_summary_csv(const SweepPlan& plan, const std::string& dir,
                              const std::vector<RunStatus>& status) {
  // Statistic names and how to get each from one run's summary.json (NaN: no value).
  struct Stat {
    const char* name;
    double (*get)(const nlohmann::json&);
  };
  static const auto successive = [](const nlohmann::json& s, const char* key) {
    if (!s.contains("avalanches") || !s["avalanches"].is_array()) return kNaN;
    double sum = 0;
    int n = 0;
    const auto& av = s["avalanches"];
    for (std::size_t k = 1; k < av.size(); ++k) {
      const double v = number_at(av[k], key);
      if (!std::isnan(v)) sum += v, ++n;
    }
    return n > 0 ? sum / n : kNaN;
  };
  static const auto first_avalanche = [](const nlohmann::json& s, const char* key) {
    if (!s.contains("avalanches") || !s["avalanches"].is_array() || s["avalanches"].empty())
      return kNaN;
    return number_at(s["avalanches"][0], key);
  };
  static const Stat stats[] = {
      {"theta_m_deg", [](const nlohmann::json& s) { return number_at(s, "theta_m_deg"); }},
      {"theta_r_deg", [](const nlohmann::json& s) { return number_at(s, "theta_r_deg"); }},
      {"delta_theta_deg", [](const nlohmann::json& s) { return number_at(s, "delta_theta_deg"); }},
      {"theta_m_succ_deg", [](const nlohmann::json& s) { return successive(s, "theta_m_deg"); }},
      {"theta_r_succ_deg", [](const nlohmann::json& s) { return successive(s, "theta_r_deg"); }},
      {"n_moved_first", [](const nlohmann::json& s) { return first_avalanche(s, "n_moved"); }},
      {"n_ejected", [](const nlohmann::json& s) { return number_at(s, "n_ejected"); }},
      {"n_precursors", [](const nlohmann::json& s) { return number_at(s, "n_precursors"); }},
      {"n_avalanches", [](const nlohmann::json& s) { return number_at(s, "n_avalanches"); }},
  };
  std::string out;
  std::vector<std::string> head;
  for (const auto& a : plan.axes) head.push_back(a.key);
  head.insert(head.end(), {"n_runs", "n_done", "n_failed"});
  for (const Stat& st : stats)
    for (const char* suffix : {"_mean", "_std", "_ci95", "_n"})
      head.push_back(std::string(st.name) + suffix);
  out += csv_line(head);

  for (std::size_t c = 0; c < plan.combos; ++c) {
    std::vector<std::vector<double>> values(std::size(stats));
    std::size_t n_runs = 0, n_done = 0, n_failed = 0;
    for (std::size_t i = 0; i < plan.runs.size(); ++i) {
      const SweepRun& r = plan.runs[i];
      if (r.combo != c) continue;
      ++n_runs;
      if (status[i] == RunStatus::failed) ++n_failed;
      if (status[i] != RunStatus::done) continue;
      ++n_done;
      const nlohmann::json s = read_summary(fs::path(dir) / "runs" / r.name);
      for (std::size_t k = 0; k < std::size(stats); ++k) values[k].push_back(stats[k].get(s));
    }
    std::vector<std::string> row;
    const nlohmann::ordered_json params = plan.combo_params(c);
    for (const auto& [key, v] : params.items()) row.push_back(value_text(v));
    row.push_back(std::to_string(n_runs));
    row.push_back(std::to_string(n_done));
    row.push_back(std::to_string(n_failed));
    for (const auto& v : values) {
      const SampleStats s = sample_stats(v);
      row.push_back(num_text(s.mean));
      row.push_back(num_text(s.std));
      row.push_back(num_text(s.ci95));
      row.push_back(std::to_string(s.n));
    }
    out += csv_line(row);
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Running

namespace {

/// One child process with its output in a log file.
struct Child {
  pid_t pid = -1;
  bool is_packing = false;
  std::size_t index = 0;  // run or packing
  Clock::time_point start;
  std::vector<std::string> argv;
  fs::path log;
};

std::string command_text(const std::vector<std::string>& argv) {
  std::string s;
  for (const auto& a : argv) {
    if (!s.empty()) s += ' ';
    if (a.find_first_of(" \t\"'$\\") == std::string::npos && !a.empty())
      s += a;
    else {
      s += '\'';
      for (char c : a) s += c == '\'' ? std::string("'\\''") : std::string(1, c);
      s += '\'';
    }
  }
  return s;
}

/// Starts argv (a tiltdem command) with stdin from /dev/null, stdout + stderr appended to
/// `log`, OMP_NUM_THREADS = threads in its environment.
pid_t spawn(const std::vector<std::string>& argv, const fs::path& log, int threads) {
  std::vector<std::string> env_store;
  for (char** e = environ; *e != nullptr; ++e)
    if (!std::string_view(*e).starts_with("OMP_NUM_THREADS=")) env_store.emplace_back(*e);
  env_store.push_back(fmt::format("OMP_NUM_THREADS={}", threads));
  std::vector<char*> envp, args;
  for (auto& e : env_store) envp.push_back(e.data());
  envp.push_back(nullptr);
  std::vector<std::string> argv_store = argv;
  for (auto& a : argv_store) args.push_back(a.data());
  args.push_back(nullptr);

  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  // SIGINT and SIGTERM blocked until the child has installed its handlers
  // (install_interrupt_handlers unblocks them): a forwarded interrupt that comes early is held,
  // not fatal, so that the child still writes its checkpoint.
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t mask;
  sigprocmask(SIG_BLOCK, nullptr, &mask);
  sigaddset(&mask, SIGINT);
  sigaddset(&mask, SIGTERM);
  posix_spawnattr_setsigmask(&attr, &mask);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, args[0], &fa, &attr, args.data(), envp.data());
  posix_spawnattr_destroy(&attr);
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0)
    throw std::runtime_error(
        fmt::format("cannot start '{}': {}", argv_store[0], std::strerror(rc)));
  return pid;
}

void append_text(const fs::path& p, const std::string& s) {
  std::ofstream out(p, std::ios::app | std::ios::binary);
  out << s;
}

/// Progress display: one rewritten line on a terminal, else a line every 10 s and on changes.
class SweepDisplay {
 public:
  explicit SweepDisplay(std::FILE* f) : f_(f), tty_(::isatty(::fileno(f)) != 0) {}
  void log(const std::string& s) {
    clear();
    std::fprintf(f_, "%s\n", s.c_str());
    std::fflush(f_);
  }
  void status(const std::string& line, bool changed) {
    const auto now = Clock::now();
    if (tty_) {
      if (now - last_ < std::chrono::milliseconds(200) && !changed) return;
      std::fprintf(f_, "\r%s\033[K", line.c_str());
      dirty_ = true;
    } else {
      if (!changed && now - last_ < std::chrono::seconds(10)) return;
      std::fprintf(f_, "%s\n", line.c_str());
    }
    std::fflush(f_);
    last_ = now;
  }
  void clear() {
    if (dirty_) std::fputs("\r\033[K", f_);
    dirty_ = false;
  }

 private:
  std::FILE* f_;
  bool tty_;
  bool dirty_ = false;
  Clock::time_point last_{};
};

enum class PackingState { missing, preparing, ready, failed };

class SweepRunner {
 public:
  SweepRunner(const SweepOptions& opt, SweepPlan plan)
      : plan_(std::move(plan)), dir_(opt.out_dir), disp_(opt.err) {
    const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
    jobs_ = opt.jobs > 0 ? opt.jobs : static_cast<int>(hw);
    threads_ = opt.threads > 0 ? opt.threads : (jobs_ == 1 ? static_cast<int>(hw) : 1);
    exe_ = opt.exe;
    if (exe_.empty()) {
      std::error_code ec;
      exe_ = fs::read_symlink("/proc/self/exe", ec).string();
      if (ec || exe_.empty()) exe_ = "/proc/self/exe";
    }
  }
  ~SweepRunner() {
    if (lock_fd_ >= 0) ::close(lock_fd_);
  }
  SweepRunner(const SweepRunner&) = delete;
  SweepRunner& operator=(const SweepRunner&) = delete;
  int run();

 private:
  fs::path run_dir(std::size_t i) const { return dir_ / "runs" / plan_.runs[i].name; }
  fs::path packing_path(std::size_t p) const {
    return dir_ / "packings" / (plan_.packings[p].name + ".h5");
  }
  void check_directory();
  void scan();
  void launch_run(std::size_t i);
  void launch_packing(std::size_t p);
  bool launch_next();
  void finished(const Child& c, int wstatus);
  void fail_run(std::size_t i, const std::string& why, const fs::path& log);
  void write_state();
  /// write_state() while children run: a failure is reported, not thrown (the children go on
  /// and the next change writes again).
  void save();
  void show(bool changed);
  std::string child_outcome(int wstatus) const;

  SweepPlan plan_;
  fs::path dir_;
  SweepDisplay disp_;
  int jobs_ = 1, threads_ = 1;
  std::string exe_;
  std::vector<RunStatus> status_;
  std::vector<int> exit_code_;
  std::vector<double> wall_;
  std::vector<PackingState> packing_;
  std::vector<Child> children_;
  std::size_t skipped_ = 0;
  std::vector<double> durations_;  // wall seconds of the runs finished in this session
  Clock::time_point t0_ = Clock::now();
  bool stopping_ = false;
  int signal_ = 0;
  int lock_fd_ = -1;
};

void SweepRunner::check_directory() {
  std::error_code ec;
  if (fs::exists(dir_, ec) && !fs::is_directory(dir_, ec))
    throw ConfigError(
        fmt::format("output '{}' exists and is not a directory. Fix: choose "
                    "another -o DIR.",
                    dir_.string()));
  if (fs::is_directory(dir_, ec) && !fs::is_empty(dir_, ec) && !fs::exists(dir_ / "sweep.json", ec))
    throw ConfigError(
        fmt::format("'{}' is not empty and holds no sweep.json: it is not a "
                    "sweep directory. Fix: choose another -o DIR.",
                    dir_.string()));
  fs::create_directories(dir_ / "runs");
  fs::create_directories(dir_ / "packings");
  fs::create_directories(dir_ / "logs");
  // One sweep at a time in a directory: two would start the same runs twice.
  const fs::path lock = dir_ / ".lock";
  lock_fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_fd_ < 0)
    throw std::runtime_error(
        fmt::format("cannot create '{}': {}", lock.string(), std::strerror(errno)));
  if (::flock(lock_fd_, LOCK_EX | LOCK_NB) != 0)
    throw ConfigError(
        fmt::format("another `tiltdem sweep` is running in '{}'. Fix: wait for it "
                    "to finish (or stop it with Ctrl-C), then rerun.",
                    dir_.string()));
}

void SweepRunner::scan() {
  const std::size_t n = plan_.runs.size();
  status_.assign(n, RunStatus::pending);
  exit_code_.assign(n, -1);
  wall_.assign(n, kNaN);
  std::vector<std::string> mismatched;
  for (std::size_t i = 0; i < n; ++i) {
    const fs::path rd = run_dir(i);
    std::error_code ec;
    if (!fs::is_directory(rd, ec)) continue;
    const fs::path cfg = rd / "config.toml";
    if (fs::is_regular_file(cfg, ec) &&
        config_values_text(read_text(cfg)) != plan_.runs[i].config_values) {
      mismatched.push_back(plan_.runs[i].name);
      continue;
    }
    if (summary_complete(read_summary(rd)) && fs::is_regular_file(cfg, ec)) {
      status_[i] = RunStatus::done;
      ++skipped_;
    }
  }
  if (!mismatched.empty()) {
    std::string list;
    for (std::size_t k = 0; k < mismatched.size() && k < 5; ++k)
      list += "\n  " + (dir_ / "runs" / mismatched[k]).string();
    if (mismatched.size() > 5) list += fmt::format("\n  ... and {} more", mismatched.size() - 5);
    throw ConfigError(fmt::format(
        "{} run(s) in '{}' were made with another configuration than this sweep gives them "
        "(compare their config.toml):{}\nFix: repeat the sweep with the same CONFIG and --set "
        "options, or choose another -o DIR.",
        mismatched.size(), dir_.string(), list));
  }
  packing_.assign(plan_.packings.size(), PackingState::missing);
  for (std::size_t p = 0; p < plan_.packings.size(); ++p) {
    std::error_code ec;
    if (!fs::is_regular_file(packing_path(p), ec)) continue;
    try {
      const StateData d = read_state_file(packing_path(p), StateKind::packing);
      if (config_values_text(d.attribute<std::string>("/config")) ==
          plan_.packings[p].config_values)
        packing_[p] = PackingState::ready;
    } catch (const std::exception&) {
      // Unreadable or foreign: prepared again.
    }
  }
}

void SweepRunner::write_state() {
  nlohmann::ordered_json j;
  j["program"] = std::string("tiltdem ") + TILTDEM_VERSION;
  j["config"] = plan_.config;
  j["set"] = plan_.sets;
  nlohmann::ordered_json vary = nlohmann::ordered_json::object();
  for (const auto& a : plan_.axes) vary[a.key] = a.values;
  j["vary"] = vary;
  j["seeds"] = plan_.seeds;
  j["base_seed"] = plan_.base_seed;
  j["seed_rule"] = "run.seed + 0 .. seeds-1";
  j["jobs"] = jobs_;
  j["threads_per_run"] = threads_;
  nlohmann::ordered_json runs = nlohmann::ordered_json::array();
  for (std::size_t i = 0; i < plan_.runs.size(); ++i) {
    const SweepRun& r = plan_.runs[i];
    nlohmann::ordered_json e;
    e["name"] = r.name;
    e["params"] = plan_.params(r);
    e["seed"] = r.seed;
    e["status"] = status_name(status_[i]);
    e["packing"] = "packings/" + plan_.packings[r.packing].name + ".h5";
    if (exit_code_[i] >= 0) e["exit_code"] = exit_code_[i];
    if (!std::isnan(wall_[i])) e["wall_s"] = wall_[i];
    runs.push_back(std::move(e));
  }
  j["runs"] = runs;
  write_file_atomic((dir_ / "sweep.json").string(), j.dump(2) + "\n");
  write_file_atomic((dir_ / "summary.csv").string(),
                    sweep_summary_csv(plan_, dir_.string(), status_));
}

void SweepRunner::save() {
  try {
    write_state();
  } catch (const std::exception& e) {
    disp_.log(fmt::format("sweep: cannot write sweep.json / summary.csv: {}", e.what()));
  }
}

void SweepRunner::launch_packing(std::size_t p) {
  Child c;
  c.is_packing = true;
  c.index = p;
  c.argv = {exe_, "prepare", plan_.config, "-o", packing_path(p).string()};
  for (const auto& s : plan_.packings[p].sets) c.argv.insert(c.argv.end(), {"--set", s});
  c.log = dir_ / "logs" / ("prepare__" + plan_.packings[p].name + ".txt");
  append_text(c.log, fmt::format("=== tiltdem sweep: {}\n", command_text(c.argv)));
  c.start = Clock::now();
  try {
    c.pid = spawn(c.argv, c.log, threads_);
  } catch (const std::exception& e) {
    append_text(c.log, std::string("tiltdem sweep: ") + e.what() + "\n");
    packing_[p] = PackingState::failed;
    disp_.log(fmt::format("sweep: packing {} FAILED: {}", plan_.packings[p].name, e.what()));
    return;
  }
  packing_[p] = PackingState::preparing;
  children_.push_back(std::move(c));
}

void SweepRunner::launch_run(std::size_t i) {
  const SweepRun& r = plan_.runs[i];
  const fs::path rd = run_dir(i);
  std::error_code ec;
  fs::remove(rd / "error.txt", ec);
  Child c;
  c.index = i;
  c.argv = {exe_,
            "tilt",
            plan_.config,
            "--packing",
            packing_path(r.packing).string(),
            "-o",
            rd.string(),
            "--threads",
            std::to_string(threads_)};
  if (fs::is_regular_file(rd / "checkpoints" / "checkpoint.h5", ec))
    c.argv.push_back("--resume");
  else if (fs::is_directory(rd, ec) && !fs::is_empty(rd, ec))
    c.argv.push_back("--overwrite");  // broken before its first checkpoint: start again
  for (const auto& s : r.sets) c.argv.insert(c.argv.end(), {"--set", s});
  c.log = dir_ / "logs" / (r.name + ".txt");
  append_text(c.log, fmt::format("=== tiltdem sweep: {}\n", command_text(c.argv)));
  c.start = Clock::now();
  try {
    c.pid = spawn(c.argv, c.log, threads_);
  } catch (const std::exception& e) {
    append_text(c.log, std::string("tiltdem sweep: ") + e.what() + "\n");
    fail_run(i, e.what(), c.log);
    return;
  }
  status_[i] = RunStatus::running;
  children_.push_back(std::move(c));
}

/// Starts the first job that can start: a run whose packing is ready, else the packing of the
/// first pending run. Runs whose packing failed are failed here. Returns false if none.
bool SweepRunner::launch_next() {
  for (std::size_t i = 0; i < plan_.runs.size(); ++i) {
    if (status_[i] != RunStatus::pending) continue;
    const std::size_t p = plan_.runs[i].packing;
    if (packing_[p] == PackingState::ready) {
      launch_run(i);
      return true;
    }
    if (packing_[p] == PackingState::failed) {
      fail_run(i, fmt::format("its packing {} could not be prepared", packing_path(p).string()),
               dir_ / "logs" / ("prepare__" + plan_.packings[p].name + ".txt"));
      save();
      continue;
    }
  }
  for (std::size_t i = 0; i < plan_.runs.size(); ++i) {
    if (status_[i] != RunStatus::pending) continue;
    const std::size_t p = plan_.runs[i].packing;
    if (packing_[p] == PackingState::missing) {
      launch_packing(p);
      return true;
    }
  }
  return false;
}

std::string SweepRunner::child_outcome(int wstatus) const {
  if (WIFEXITED(wstatus)) return fmt::format("exit code {}", WEXITSTATUS(wstatus));
  if (WIFSIGNALED(wstatus)) return fmt::format("killed by signal {}", WTERMSIG(wstatus));
  return "ended";
}

void SweepRunner::fail_run(std::size_t i, const std::string& why, const fs::path& log) {
  status_[i] = RunStatus::failed;
  const fs::path rd = run_dir(i);
  std::error_code ec;
  fs::create_directories(rd, ec);
  std::string text = fmt::format("tiltdem sweep: run {} failed: {}\n", plan_.runs[i].name, why);
  if (!log.empty()) {
    text += fmt::format("--- last lines of {} ---\n", log.string());
    text += tail_of(log, 40, 8192);
  }
  try {
    write_file_atomic((rd / "error.txt").string(), text);
  } catch (const std::exception& e) {
    disp_.log(fmt::format("sweep: cannot write {}: {}", (rd / "error.txt").string(), e.what()));
  }
  disp_.log(fmt::format("sweep: run {} FAILED ({}); see {}", plan_.runs[i].name, why,
                        (rd / "error.txt").string()));
}

void SweepRunner::finished(const Child& c, int wstatus) {
  const double wall = std::chrono::duration<double>(Clock::now() - c.start).count();
  const bool ok = WIFEXITED(wstatus) && WEXITSTATUS(wstatus) == 0;
  const int code = WIFEXITED(wstatus) ? WEXITSTATUS(wstatus)
                                      : (WIFSIGNALED(wstatus) ? 128 + WTERMSIG(wstatus) : 1);
  const bool by_signal = code == 128 + SIGINT || code == 128 + SIGTERM;
  const bool interrupted = stopping_ && (by_signal || code == 128 + SIGKILL);
  if (c.is_packing) {
    const std::size_t p = c.index;
    std::error_code ec;
    if (ok && fs::is_regular_file(packing_path(p), ec)) {
      packing_[p] = PackingState::ready;
      disp_.log(
          fmt::format("sweep: packing {} prepared in {:.1f} s", plan_.packings[p].name, wall));
    } else if (interrupted) {
      packing_[p] = PackingState::missing;
    } else {
      packing_[p] = PackingState::failed;
      disp_.log(fmt::format("sweep: packing {} FAILED ({}); see {}", plan_.packings[p].name,
                            child_outcome(wstatus), c.log.string()));
    }
    return;
  }
  const std::size_t i = c.index;
  exit_code_[i] = code;
  wall_[i] = wall;
  if (ok && summary_complete(read_summary(run_dir(i)))) {
    status_[i] = RunStatus::done;
    durations_.push_back(wall);
    disp_.log(fmt::format("sweep: run {} done in {:.1f} s", plan_.runs[i].name, wall));
  } else if (interrupted) {
    status_[i] = RunStatus::interrupted;
  } else {
    fail_run(i,
             ok ? std::string("it exited normally but its summary.json is not complete")
                : child_outcome(wstatus),
             c.log);
  }
}

void SweepRunner::show(bool changed) {
  std::size_t done = 0, running = 0, failed = 0, pending = 0;
  for (RunStatus s : status_) {
    if (s == RunStatus::done) ++done;
    if (s == RunStatus::running) ++running;
    if (s == RunStatus::failed) ++failed;
    if (s == RunStatus::pending || s == RunStatus::interrupted) ++pending;
  }
  std::size_t preparing = 0;
  for (PackingState p : packing_) preparing += p == PackingState::preparing;
  // ETA: the mean wall time of the runs finished in this session, spread over the jobs.
  std::string eta = "?";
  if (!durations_.empty()) {
    double mean = 0;
    for (double d : durations_) mean += d;
    mean /= static_cast<double>(durations_.size());
    double work = static_cast<double>(pending) * mean;
    for (const Child& c : children_)
      if (!c.is_packing)
        work += std::max(0.0, mean - std::chrono::duration<double>(Clock::now() - c.start).count());
    const double width = static_cast<double>(std::max<std::size_t>(
        1, std::min<std::size_t>(static_cast<std::size_t>(jobs_), pending + running)));
    eta = duration_text(work / width);
  } else if (pending + running == 0) {
    eta = "0s";
  }
  const double el = std::chrono::duration<double>(Clock::now() - t0_).count();
  std::string line = fmt::format("sweep: {}/{} done ({} skipped), {} running, {} failed, {} to go",
                                 done, status_.size(), skipped_, running, failed, pending);
  if (preparing) line += fmt::format(", {} packing(s) preparing", preparing);
  line += fmt::format(" | elapsed {} ETA {}", duration_text(el), eta);
  if (stopping_) line += " | stopping";
  disp_.status(line, changed);
}

int SweepRunner::run() {
  check_directory();
  scan();
  write_state();
  disp_.log(fmt::format(
      "sweep: {} runs ({} combinations x {} seeds, seeds {}..{}), {} packings, {} job(s) x {} "
      "thread(s), into {}",
      plan_.runs.size(), plan_.combos, plan_.seeds, plan_.base_seed,
      plan_.base_seed + plan_.seeds - 1, plan_.packings.size(), jobs_, threads_, dir_.string()));
  if (skipped_) disp_.log(fmt::format("sweep: {} run(s) already finished, skipped", skipped_));
  bool killed = false;
  for (;;) {
    bool changed = false;
    if (interrupt_requested()) {
      if (!stopping_) {
        stopping_ = true;
        signal_ = interrupt_signal();
        disp_.log(
            fmt::format("sweep: interrupted (signal {}): stopping {} child process(es), "
                        "which write their checkpoints (interrupt again to kill them)",
                        signal_, children_.size()));
        for (const Child& c : children_) ::kill(c.pid, signal_);
      } else if (!killed) {
        killed = true;
        disp_.log("sweep: second interrupt: killing the child processes");
        for (const Child& c : children_) ::kill(c.pid, SIGKILL);
      }
      clear_interrupt();
      changed = true;
    }
    for (std::size_t k = 0; k < children_.size();) {
      int ws = 0;
      const pid_t r = ::waitpid(children_[k].pid, &ws, WNOHANG);
      if (r == children_[k].pid || (r < 0 && errno == ECHILD)) {
        const Child c = children_[k];
        children_.erase(children_.begin() + static_cast<std::ptrdiff_t>(k));
        finished(c, r < 0 ? (1 << 8) : ws);
        save();
        changed = true;
      } else {
        ++k;
      }
    }
    if (!stopping_)
      while (children_.size() < static_cast<std::size_t>(jobs_) && launch_next()) {
        save();
        changed = true;
      }
    if (children_.empty()) break;
    show(changed);
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  show(true);
  disp_.clear();
  write_state();
  std::size_t done = 0, failed = 0;
  for (RunStatus s : status_) done += s == RunStatus::done, failed += s == RunStatus::failed;
  disp_.log(
      fmt::format("sweep: {} of {} runs done, {} failed{}; table {}, figures: tiltdem "
                  "plot {}",
                  done, status_.size(), failed,
                  stopping_ ? ", interrupted (rerun the same command to continue)" : "",
                  (dir_ / "summary.csv").string(), dir_.string()));
  if (stopping_) return 128 + signal_;
  return failed ? 1 : 0;
}

}  // namespace

int run_sweep(const SweepOptions& opt) {
  SweepRunner runner(opt, plan_sweep(opt));
  return runner.run();
}

}  // namespace tiltdem
