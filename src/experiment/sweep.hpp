#pragma once
/// \file Parameter studies (`tiltdem sweep`, SPEC §2 "studies", §4): the Cartesian product of
/// the varied values times K seeds, run as child processes of this executable, at most JOBS at
/// once, resumable, summarised in DIR/summary.csv. Layout and statistics: docs/studies.md.
///
/// A sweep has three parts, usable on their own:
///  - plan_sweep(): the runs and packings (names, --set lists, seeds); refuses bad input before
///    anything runs (ConfigError);
///  - run_sweep(): starts `tiltdem prepare` once per packing and `tiltdem tilt --packing` once
///    per run, skips finished runs, records failures, handles SIGINT/SIGTERM;
///  - sweep_summary_csv(): the statistics table from the runs' summary.json files.
#include <cstdint>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace tiltdem {

struct SweepOptions {
  std::string config;             ///< CONFIG file or preset name (a file is passed on absolute)
  std::vector<std::string> vary;  ///< "key=v1,v2,..." (each key at most once)
  std::vector<std::string> sets;  ///< --set overrides applied to every run, before the varied
  int seeds = 1;                  ///< K: seeds run.seed + 0 .. K-1
  int jobs = 0;                   ///< children at once; 0: number of cores
  int threads = 0;                ///< --threads of each run; 0: 1, or the cores when jobs = 1
  std::string out_dir;            ///< DIR
  std::string exe;                ///< executable of the children; empty: /proc/self/exe
  std::FILE* err = stderr;        ///< progress display and log lines
};

/// One varied key and its values, typed as the key is (number, integer, bool, string, list).
struct SweepAxis {
  std::string key;
  std::vector<nlohmann::json> values;
  std::vector<std::string> texts;  ///< each value as written (what the children get in --set)
};

struct SweepPacking {
  std::string name;               ///< file DIR/packings/<name>.h5
  std::vector<std::string> sets;  ///< --set list of `tiltdem prepare`
  std::string config_values;      ///< its resolved configuration (config_values_text)
};

struct SweepRun {
  std::string name;                ///< directory DIR/runs/<name>
  std::size_t combo = 0;           ///< index of its parameter combination
  std::vector<std::size_t> value;  ///< index into each axis' values
  std::int64_t seed = 0;
  std::size_t packing = 0;        ///< index into SweepPlan::packings
  std::vector<std::string> sets;  ///< --set list of `tiltdem tilt`
  std::string config_values;      ///< its resolved configuration (config_values_text)
};

struct SweepPlan {
  std::string config;  ///< as passed to the children
  std::vector<std::string> sets;
  std::vector<SweepAxis> axes;
  int seeds = 1;
  std::int64_t base_seed = 1;
  std::size_t combos = 1;      ///< product of the axes' sizes
  std::vector<SweepRun> runs;  ///< combination-major, seeds innermost
  std::vector<SweepPacking> packings;
  /// The parameters of a run as a JSON object {key: value} in axis order.
  nlohmann::ordered_json params(const SweepRun& r) const;
  nlohmann::ordered_json combo_params(std::size_t combo) const;
};

/// True for the keys that change the prepared packing (grains.*, box.*, prepare.*, contact.*,
/// gravity.*, time.*, neighbor.*, run.seed): runs that differ only in other keys share one.
bool packing_relevant_key(std::string_view key);

/// A configuration's values as `Config::to_toml()` writes them, without the comment lines (the
/// "# sources" line names the file and the --set options, which do not change the run).
std::string config_values_text(const std::string& toml);

/// Plans the sweep; throws ConfigError for bad input (unknown key, bad value, a run whose
/// configuration is refused, a key both in --set and --vary, --vary run.seed, ...).
SweepPlan plan_sweep(const SweepOptions& opt);

/// Runs the sweep into opt.out_dir. Returns the exit code: 0 all runs done, 1 some failed,
/// 128 + signal when interrupted. Throws ConfigError for bad input or a directory that holds
/// something else (another study, or runs made with another configuration).
int run_sweep(const SweepOptions& opt);

/// Run status as written to sweep.json.
enum class RunStatus { pending, running, done, failed, interrupted };
const char* status_name(RunStatus s);

/// DIR/summary.csv: one row per parameter combination, the statistics over the runs whose
/// status is done, read from DIR/runs/<name>/summary.json.
std::string sweep_summary_csv(const SweepPlan& plan, const std::string& dir,
                              const std::vector<RunStatus>& status);

/// Mean, sample standard deviation (ddof = 1), Student-t 95 % half-width, count.
struct SampleStats {
  std::size_t n = 0;
  double mean = 0, std = 0, ci95 = 0;  ///< NaN where undefined (n = 0; std and ci95: n < 2)
};
SampleStats sample_stats(const std::vector<double>& x);
/// The 0.975 quantile of Student's t distribution with df degrees of freedom (df >= 1).
double student_t975(int df);

}  // namespace tiltdem
