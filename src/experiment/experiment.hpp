#pragma once
/// \file The whole tilting experiment ([Oger] §3.4): deposit -> settle -> (humidify) -> tilt,
/// with measurements, event detection, snapshots, checkpoints and output files. Only this layer
/// knows about tilting; the engine only sees a gravity vector per step.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "engine/system.hpp"
#include "experiment/events.hpp"
#include "experiment/measure.hpp"
#include "experiment/model.hpp"
#include "io/config.hpp"

namespace tiltdem {

/// What the progress display is told (SI, degrees).
struct ProgressInfo {
  std::string phase;      // "settle", "tilt", ...
  double fraction = 0;    // 0..1 of the phase
  double alpha = 0;       // tilt angle [deg]
  double sim_time = 0;    // [s]
  double eta_s = -1;      // wall-clock seconds left in the phase (<0 unknown)
  double throughput = 0;  // particle-steps per second
  std::size_t n = 0;
};
using ProgressFn = std::function<void(const ProgressInfo&)>;
using LogFn = std::function<void(const std::string&)>;

/// A run that failed at run time (instability, I/O): exit code 1.
class RunError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};
/// The run was interrupted by SIGINT/SIGTERM after writing a checkpoint.
class Interrupted : public std::runtime_error {
 public:
  explicit Interrupted(int sig) : std::runtime_error("interrupted"), signal(sig) {}
  int signal;
};

struct PrepareReport {
  std::size_t n = 0;
  double phi_before = 0, phi_after = 0;  // bulk solid fraction
  double coordination = 0;
  std::uint64_t settle_steps = 0;
  double settle_time_s = 0;
  double max_speed = 0;    // [m/s]
  double max_overlap = 0;  // [fraction of D̄]
  double floor_areal_fraction = 0;
  bool converged = false;
  double deposition_seconds = 0;  // wall clock
};

/// Builds a System for the model (walls, contact parameters, dt) with no particles; the neighbour
/// settings (sort interval and order) from cfg.
System make_system(const Model& model, const Config& cfg);
/// Powell deposition of the configured grains into `sys` (reduced units), returning diagnostics.
PrepareReport deposit(const Config& cfg, const Model& model, System& sys);
/// Bulk solid fraction and coordination of the current packing.
void packing_metrics(const Model& model, const System& sys, double& phi, double& z);

struct RunOptions {
  std::string out_dir;       // run directory (created)
  std::string packing_path;  // tilt this packing instead of preparing one
  bool overwrite = false;
  bool resume = false;
  int threads = 1;
  double checkpoint_interval_s = -1;  // wall clock; <0: from the config
  ProgressFn progress;
  LogFn log;
};

/// Runs the experiment into opt.out_dir; throws ConfigError (bad input), FileError, RunError,
/// Interrupted. Returns normally once every output file is written.
void run_experiment(const Config& cfg, const RunOptions& opt);

/// `tiltdem prepare`: deposit + settle, write the packing file (HDF5).
PrepareReport prepare_packing(const Config& cfg, const std::string& path, const LogFn& log,
                              const ProgressFn& progress);

/// Leaving box (PHYSICS §7.2): removes every sphere whose centre is past x = lx + R_i, appending
/// (t, alpha, id) to `ejected` for each; returns how many were removed.
std::size_t remove_ejected(System& sys, double lx, double t, double alpha,
                           std::vector<double>& ejected);

/// Loads a packing file into a System built for `model` (units converted if they differ).
void load_packing(const std::string& path, const Model& model, System& sys);

/// The avalanche detector's thresholds from the measure.* keys (PHYSICS §8.4–8.5).
DetectorConfig detector_config(const Config& cfg);

/// The detector's samples from a run's timeseries.csv (columns found by their header names), as
/// the run fed them: rows without a surface fit (theta_s = nan) are left out. The file holds 10
/// significant digits, so events detected from it match the run's to about 1e-8 (same samples).
/// Throws FileError naming the file, line and column when it is missing or damaged.
std::vector<EventSample> read_event_samples(const std::filesystem::path& timeseries);

}  // namespace tiltdem
