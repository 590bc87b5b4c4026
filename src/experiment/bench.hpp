#pragma once
// `tiltdem bench`: throughput of the time-stepping loop on a settled packing (SPEC §4, §7).
#include <cstdint>
#include <limits>
#include <string>

#include "engine/system.hpp"
#include "experiment/experiment.hpp"

namespace tiltdem {

struct BenchOptions {
  std::size_t n = 16000;
  std::uint64_t steps = 2000;
  int threads = 1;
  std::string model = "dry";  // dry | capillary (model A, default parameters, humidified)
  int tile = 1;               // N = tile^2 copies of a settled N/tile^2 packing side by side
  double tilt = 0.0;          // gravity tilted by this angle [deg] (0: the packing stays at rest)
  std::string export_dir;     // write packing.data + in.contact for the LAMMPS comparison
  std::string packing_cache;  // reuse/keep the settled packing here ("" = none)
  std::uint64_t seed = 1;
};

struct BenchResult {
  std::size_t n = 0;
  std::uint64_t steps = 0;
  double seconds = 0;
  double particle_steps_per_s = 0;
  PhaseTimes times;
  double contacts_per_particle = 0;
  double entries_per_particle = 0;  // half neighbour-list entries per particle
  std::uint64_t rebuilds = 0;
  std::uint64_t missed_contacts = 0;
  double prepare_seconds = 0;
  std::uint64_t bridges = 0;  // liquid bridges at the end (capillary model)
  double peak_rss_bytes = 0;  // peak resident set size of the process
  // With threads > 1: ThreadTeam::round_trip_ns after the timed loop (how far apart the cores
  // are; the two-thread speed-up depends on it); NaN otherwise.
  double round_trip_ns = std::numeric_limits<double>::quiet_NaN();
};

BenchResult run_bench(const BenchOptions& opt, const LogFn& log);

}  // namespace tiltdem
