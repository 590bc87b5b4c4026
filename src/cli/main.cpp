// tiltdem: the command-line front end (SPEC §4). Exit codes: 0 success, 2 bad usage or bad
// input, 1 run-time failure, 128 + signal when interrupted (130 SIGINT, 143 SIGTERM).
#include <fmt/format.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "cli/plot.hpp"
#include "core/interrupt.hpp"
#include "experiment/bench.hpp"
#include "experiment/experiment.hpp"
#include "experiment/sweep.hpp"
#include "io/atomic_file.hpp"
#include "io/config.hpp"
#include "io/h5file.hpp"
#include "io/lammps_export.hpp"
#include "io/state_io.hpp"

using namespace tiltdem;

namespace {

/// Progress on a terminal: one rewritten line; otherwise a plain line every 10 s.
class ProgressDisplay {
 public:
  ProgressDisplay() : tty_(::isatty(STDERR_FILENO) != 0) {}
  void operator()(const ProgressInfo& p) {
    const auto now = std::chrono::steady_clock::now();
    if (!tty_ && now - last_ < std::chrono::seconds(10)) return;
    last_ = now;
    std::string eta = p.eta_s >= 0 ? fmt::format("{:.0f}s", p.eta_s) : std::string("?");
    const int width = 24;
    const int filled = static_cast<int>(p.fraction * width + 0.5);
    std::string bar(static_cast<std::size_t>(std::clamp(filled, 0, width)), '#');
    bar.resize(width, '.');
    const std::string line = fmt::format(
        "{:>6} [{}] {:5.1f}%  alpha {:6.2f} deg  t {:8.4f} s  ETA {:>6}  {:.3g} "
        "particle-steps/s",
        p.phase, bar, 100 * p.fraction, p.alpha, p.sim_time, eta, p.throughput);
    if (tty_)
      std::fprintf(stderr, "\r%s\033[K", line.c_str());
    else
      std::fprintf(stderr, "%s\n", line.c_str());
    dirty_ = tty_;
  }
  void finish() {
    if (dirty_) std::fputc('\n', stderr);
    dirty_ = false;
  }
  bool dirty_ = false;

 private:
  bool tty_;
  std::chrono::steady_clock::time_point last_{};
};

ProgressDisplay g_progress;

void log_line(const std::string& s) {
  g_progress.finish();
  std::fprintf(stderr, "%s\n", s.c_str());
}

Config load_config(const std::string& source, const std::vector<std::string>& sets,
                   bool force = false) {
  Config cfg = source.empty() ? Config::from_preset("demo") : Config::load(source);
  for (const auto& s : sets) cfg.apply_override(s);
  if (force) cfg.apply_override("time.force=true");  // --force (SPEC §8)
  cfg.validate();
  for (const auto& w : cfg.warnings()) log_line("warning: " + w);
  return cfg;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "tiltdem: DEM simulation of a slowly tilted box of grains, dry and humid "
      "(Oger et al., Granular Matter 15:629, 2013)"};
  app.require_subcommand(0, 1);
  app.set_version_flag("--version", std::string("tiltdem ") + TILTDEM_VERSION);

  std::string config_path, out_dir, packing_path;
  std::vector<std::string> sets;
  int threads = 1;
  bool resume = false, overwrite = false, force = false;
  const char* force_help = "run with time.dt_fraction > 0.1 (same as --set time.force=true)";

  auto* run = app.add_subcommand("run",
                                 "the whole experiment: deposit, settle, tilt, analyse "
                                 "(no CONFIG: the embedded `demo` preset)");
  run->add_option("config", config_path, "configuration file (TOML) or preset name");
  run->add_option("-o,--output", out_dir, "output directory")->default_str("runs/<name>");
  run->add_option("--set", sets, "override a key: section.key=value (repeatable)");
  run->add_option("--threads", threads, "threads")->check(CLI::PositiveNumber);
  run->add_flag("--resume", resume, "continue from the last checkpoint in the output directory");
  run->add_flag("--overwrite", overwrite, "replace an existing output directory");
  run->add_flag("--force", force, force_help);

  auto* prepare = app.add_subcommand("prepare", "deposit and settle a packing, write it to a file");
  prepare->add_option("config", config_path, "configuration file or preset")->required();
  prepare->add_option("-o,--output", packing_path, "packing file (HDF5)")->required();
  prepare->add_option("--set", sets, "override a key: section.key=value (repeatable)");
  prepare->add_flag("--force", force, force_help);

  auto* tilt = app.add_subcommand("tilt", "tilt an existing packing");
  tilt->add_option("config", config_path, "configuration file or preset")->required();
  tilt->add_option("--packing", packing_path, "packing file from `tiltdem prepare`")->required();
  tilt->add_option("-o,--output", out_dir, "output directory")->default_str("runs/<name>");
  tilt->add_option("--set", sets, "override a key: section.key=value (repeatable)");
  tilt->add_option("--threads", threads, "threads")->check(CLI::PositiveNumber);
  tilt->add_flag("--resume", resume, "continue from the last checkpoint");
  tilt->add_flag("--overwrite", overwrite, "replace an existing output directory");
  tilt->add_flag("--force", force, force_help);

  SweepOptions sopt;
  auto* sweep = app.add_subcommand(
      "sweep",
      "a parameter study: every combination of the --vary values times K seeds, run "
      "in parallel, resumable, summarised in DIR/summary.csv (docs/studies.md)");
  sweep->add_option("config", sopt.config, "configuration file or preset")->required();
  sweep
      ->add_option("--vary", sopt.vary,
                   "a varied key and its values, section.key=v1,v2,... (repeatable; the runs "
                   "are the Cartesian product of the lists)")
      ->allow_extra_args(false);
  sweep->add_option("--seeds", sopt.seeds, "seeds per combination: run.seed + 0 .. K-1")
      ->check(CLI::PositiveNumber)
      ->default_val(1);
  sweep->add_option("-j,--jobs", sopt.jobs, "runs at once")
      ->check(CLI::PositiveNumber)
      ->default_str("number of cores");
  sweep->add_option("--threads", sopt.threads, "threads of each run")
      ->check(CLI::PositiveNumber)
      ->default_str("1; the number of cores with -j 1");
  sweep->add_option("-o,--output", sopt.out_dir, "sweep directory")->required();
  sweep
      ->add_option("--set", sopt.sets,
                   "override a key in every run: section.key=value (repeatable)")
      ->allow_extra_args(false);

  std::string plot_dir, plot_only;
  bool plot_runs = false, plot_quiet = false;
  auto* plot = app.add_subcommand("plot",
                                  "the figures of a run or a sweep as PNG (+ CSV of the "
                                  "plotted data) under DIR/figures/ (docs/figures.md)");
  plot->add_option("dir", plot_dir, "run or sweep directory")->required();
  plot->add_flag("--runs", plot_runs,
                 "sweep: also plot each finished run into runs/<name>/figures/");
  plot->add_option("--only", plot_only, "only these figures (file stems, comma-separated)");
  plot->add_flag("--quiet", plot_quiet, "print only problems");

  auto* cfgcmd = app.add_subcommand("config", "configuration tools");
  auto* show = cfgcmd->add_subcommand("show",
                                      "the fully resolved configuration with units, "
                                      "defaults and meanings");
  show->add_option("config", config_path, "configuration file or preset (default: demo)");
  show->add_option("--set", sets, "override a key");
  show->add_flag("--force", force, force_help);
  bool show_toml = false;
  show->add_flag("--toml", show_toml, "print as TOML instead of a table");
  cfgcmd->require_subcommand(1);

  auto* presets = app.add_subcommand("presets", "list the shipped presets");

  BenchOptions bopt;
  auto* bench = app.add_subcommand("bench", "time-stepping throughput on a settled packing");
  bench->add_option("--n", bopt.n, "number of spheres")->check(CLI::PositiveNumber);
  bench->add_option("--steps", bopt.steps, "timed steps")->check(CLI::PositiveNumber);
  bench->add_option("--threads", bopt.threads, "threads")->check(CLI::PositiveNumber);
  bench->add_option("--model", bopt.model, "contact model")
      ->check(CLI::IsMember({"dry", "capillary"}));
  bench->add_option("--export-lammps", bopt.export_dir,
                    "write packing.data and in.contact for the LAMMPS comparison");
  bench->add_option("--packing-cache", bopt.packing_cache,
                    "reuse the settled packing from this file (written if missing)");
  bench->add_option("--seed", bopt.seed, "deposition seed");
  bench
      ->add_option("--tile", bopt.tile,
                   "build N from tile x tile copies of a settled N/tile^2 packing (the cache "
                   "holds that one), e.g. --n 1024000 --tile 8")
      ->check(CLI::PositiveNumber);
  bench->add_option("--tilt", bopt.tilt,
                    "tilt gravity by this angle [deg] during the timed steps (motion, rebuilds)");

  std::string events_dir, events_out;
  auto* events = app.add_subcommand(
      "events",
      "detect the avalanches and precursors of a run again from its timeseries.csv, e.g. with "
      "other measure.* thresholds; writes events.csv's table (docs/measurements.md)");
  events->add_option("dir", events_dir, "run directory (holds config.toml and timeseries.csv)")
      ->required();
  events->add_option("--set", sets, "override a threshold: measure.key=value (repeatable)");
  events->add_option("-o,--output", events_out, "write the table to this file")
      ->default_str("standard output");

  std::string export_out;
  auto* exp = app.add_subcommand("export", "export a packing to other programs");
  bool to_lammps = false;
  exp->add_flag("--lammps", to_lammps, "LAMMPS data file + input lines")->required();
  exp->add_option("packing", packing_path, "packing file")->required();
  exp->add_option("-o,--output", export_out, "output data file")->required();

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  install_interrupt_handlers();
  try {
    if (*plot) {
      std::vector<std::string> args = {plot_dir};
      if (plot_runs) args.push_back("--runs");
      if (!plot_only.empty()) args.insert(args.end(), {"--only", plot_only});
      if (plot_quiet) args.push_back("--quiet");
      return exec_plot(args);
    }
    if (*sweep) return run_sweep(sopt);
    if (*presets) {
      for (const auto& name : preset_names())
        std::printf("%-18s %s\n", name.c_str(), preset_description(name).c_str());
      return 0;
    }
    if (*show) {
      const Config cfg = load_config(config_path, sets, force);
      std::fputs((show_toml ? cfg.to_toml() : cfg.describe()).c_str(), stdout);
      return 0;
    }
    if (*prepare) {
      const Config cfg = load_config(config_path, sets, force);
      prepare_packing(cfg, packing_path, log_line, [](const ProgressInfo& p) { g_progress(p); });
      g_progress.finish();
      return 0;
    }
    if (*run || *tilt || argc == 1) {
      const Config cfg = load_config(config_path, sets, force);
      RunOptions opt;
      opt.out_dir = out_dir;
      if (opt.out_dir.empty()) {
        std::string name = cfg.str("run.name");
        if (name.empty())
          name = config_path.empty() ? "demo" : std::filesystem::path(config_path).stem().string();
        opt.out_dir = "runs/" + name;
      }
      opt.packing_path = *tilt ? packing_path : "";
      opt.resume = resume;
      opt.overwrite = overwrite;
      opt.threads = threads;
      opt.log = log_line;
      opt.progress = [](const ProgressInfo& p) { g_progress(p); };
      if (argc == 1)
        log_line(
            "tiltdem: no command given, running the embedded `demo` preset "
            "(see `tiltdem --help`)");
      run_experiment(cfg, opt);
      g_progress.finish();
      return 0;
    }
    if (*bench) {
      const BenchResult r = run_bench(bopt, log_line);
      const double total = r.times.total() > 0 ? r.times.total() : r.seconds;
      std::printf("tiltdem: %zu particles, %llu steps, %.4g particle-steps/s\n", r.n,
                  static_cast<unsigned long long>(r.steps), r.particle_steps_per_s);
      std::printf(
          "  wall %.3f s (setup %.1f s); forces %.1f %%, neighbour %.1f %%, integrate "
          "%.1f %%, other %.1f %%\n",
          r.seconds, r.prepare_seconds, 100 * r.times.forces / total,
          100 * r.times.neighbor / total, 100 * r.times.integrate / total,
          100 * r.times.other / total);
      std::printf(
          "  %.2f contacts per particle (%.2f list entries), %llu rebuilds, %llu missed "
          "contacts, threads %d, model %s",
          r.contacts_per_particle, r.entries_per_particle,
          static_cast<unsigned long long>(r.rebuilds),
          static_cast<unsigned long long>(r.missed_contacts), bopt.threads, bopt.model.c_str());
      if (bopt.model == "capillary")
        std::printf(", %llu bridges", static_cast<unsigned long long>(r.bridges));
      std::printf("\n  peak RSS %.1f MB, %.0f bytes per particle\n", r.peak_rss_bytes / 1e6,
                  r.peak_rss_bytes / static_cast<double>(r.n));
      if (!std::isnan(r.round_trip_ns))
        std::printf(
            "  core-to-core round trip %.0f ns (a cache line between two threads and back; "
            "the two-thread speed-up falls as it grows)\n",
            r.round_trip_ns);
      return 0;
    }
    if (*events) {
      const std::filesystem::path dir = events_dir, cfg_file = dir / "config.toml";
      if (!std::filesystem::is_regular_file(cfg_file))
        throw FileError(cfg_file, "not found",
                        "give a run directory of `tiltdem run` or `tiltdem tilt` (it holds the "
                        "resolved config.toml and timeseries.csv)");
      const Config cfg = load_config(cfg_file.string(), sets);
      if (cfg.num("tilt.rest_time") > 0)
        log_line(
            "warning: tilt.rest_time > 0: the run rested after each avalanche its own thresholds "
            "found; other thresholds see the same trajectory, rests included");
      const EventResult ev =
          detect_events(read_event_samples(dir / "timeseries.csv"), detector_config(cfg));
      const std::string table = events_csv(ev);
      if (events_out.empty())
        std::fputs(table.c_str(), stdout);
      else
        write_file_atomic(events_out, table);
      for (const Avalanche& a : ev.avalanches)
        log_line(fmt::format("avalanche {}: onset at alpha = {:.2f} deg, theta_m = {:.2f} deg, {}",
                             a.index + 1, a.alpha_onset, a.theta_m,
                             a.finished ? fmt::format("theta_r = {:.2f} deg", a.theta_r)
                                        : std::string("still flowing at the last sample")));
      log_line(
          fmt::format("{} avalanches, {} precursors", ev.avalanches.size(), ev.precursors.size()));
      return 0;
    }
    if (*exp) {
      const StateData d = read_state_file(packing_path, std::nullopt);
      const Config cfg =
          Config::from_toml_string(d.attribute<std::string>("/config"), packing_path + ":/config");
      const Model model = build_model(cfg);
      System sys = make_system(model, cfg);
      load_packing(packing_path, model, sys);
      write_lammps_data(export_out, sys.particles, model.box, model.units);
      const std::string in = export_out + ".in";
      write_file_atomic(in, lammps_input_lines(model.contact, model.units, sys.neighbors.skin,
                                               model.g, model.box, sys.particles));
      log_line(fmt::format("wrote {} and {}", export_out, in));
      return 0;
    }
  } catch (const ConfigError& e) {
    g_progress.finish();
    std::fprintf(stderr, "tiltdem: configuration error: %s\n", e.what());
    return 2;
  } catch (const FileError& e) {
    g_progress.finish();
    std::fprintf(stderr, "tiltdem: %s\n", e.what());
    return 2;
  } catch (const Interrupted& e) {
    g_progress.finish();
    std::fprintf(stderr,
                 "tiltdem: interrupted (signal %d); checkpoint written, continue with "
                 "--resume\n",
                 e.signal);
    return 128 + e.signal;
  } catch (const RunError& e) {
    g_progress.finish();
    std::fprintf(stderr, "tiltdem: run failed: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    g_progress.finish();
    std::fprintf(stderr, "tiltdem: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
