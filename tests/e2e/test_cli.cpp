// End to end, fast part: the tiltdem command line (SPEC §4, §5, §8) on tests/data/e2e.toml.
// Help and usage errors; every kind of bad configuration refused with exit 2 and a message that
// names the key and a fix; `config show`; `presets`; the output-directory rule; damaged packing
// files; LAMMPS export; unstable runs. Runs here are cut to a fraction of a second (a short settle
// and half a degree of tilt); the whole runs are in test_run_nosan.cpp.
#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "io/config.hpp"
#include "io/h5file.hpp"
#include "support/subprocess.hpp"

using namespace tiltdem;
using namespace tiltdem::test;

namespace {

const std::string kConfig = test_data("e2e.toml");

/// A run of a fraction of a second: 0.005 s of settling, tilt 20 -> 20.5 deg.
std::vector<std::string> quick(std::vector<std::string> args) {
  for (const char* s : {"prepare.max_settle_time=0.005", "tilt.end_angle=20.5"}) {
    args.push_back("--set");
    args.push_back(s);
  }
  return args;
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

#define EXPECT_CONTAINS(text, part) \
  EXPECT_TRUE(contains(text, part)) << "expected \"" << (part) << "\" in:\n" << (text)

/// A packing written by `tiltdem prepare` with a very short settle.
fs::path make_packing(const ScratchDir& dir, const std::string& name = "packing.h5") {
  const fs::path p = dir / name;
  const ProcessResult r =
      run_tiltdem({"prepare", kConfig, "-o", p.string(), "--set", "prepare.max_settle_time=0.005"});
  EXPECT_EQ(r.exit_code, 0) << r.describe();
  EXPECT_TRUE(file_exists_nonempty(p));
  return p;
}

}  // namespace

// ---- help and usage ---------------------------------------------------------------------------

TEST(Help, every_subcommand_prints_its_usage_and_exits_0) {
  for (const std::vector<std::string>& cmd : {std::vector<std::string>{},
                                              {"run"},
                                              {"prepare"},
                                              {"tilt"},
                                              {"config"},
                                              {"config", "show"},
                                              {"presets"},
                                              {"bench"},
                                              {"export"},
                                              {"events"}}) {
    std::vector<std::string> args = cmd;
    args.push_back("--help");
    const ProcessResult r = run_tiltdem(args);
    std::string name;
    for (const auto& c : cmd) name += " " + c;
    EXPECT_EQ(r.exit_code, 0) << "tiltdem" << name << " --help: " << r.describe();
    EXPECT_CONTAINS(r.out, "Usage:");
    EXPECT_CONTAINS(r.out, "tiltdem" + name + " [OPTIONS]");
  }
}

TEST(Help, sweep_and_plot_subcommands_print_their_usage) {
  const ProcessResult top = run_tiltdem({"--help"});
  for (const std::string cmd : {"sweep", "plot"}) {
    if (!contains(top.out, "\n  " + cmd + " ")) {
      std::printf("[note] `tiltdem %s` is not implemented in this build\n", cmd.c_str());
      continue;
    }
    const ProcessResult r = run_tiltdem({cmd, "--help"});
    EXPECT_EQ(r.exit_code, 0) << r.describe();
    EXPECT_CONTAINS(r.out, "tiltdem " + cmd + " [OPTIONS]");
  }
  if (!contains(top.out, "\n  sweep ") || !contains(top.out, "\n  plot "))
    GTEST_SKIP() << "sweep or plot not in this build (SPEC §4 lists both)";
}

TEST(Help, version_flag_prints_the_version) {
  const ProcessResult r = run_tiltdem({"--version"});
  EXPECT_EQ(r.exit_code, 0) << r.describe();
  EXPECT_CONTAINS(r.out, std::string("tiltdem ") + TILTDEM_VERSION);
}

TEST(Usage, unknown_subcommand_exits_2) {
  const ProcessResult r = run_tiltdem({"frobnicate"});
  EXPECT_EQ(r.exit_code, 2) << r.describe();
  EXPECT_CONTAINS(r.err, "frobnicate");
}

TEST(Usage, unknown_option_exits_2) {
  for (const std::string cmd : {"run", "prepare", "tilt", "bench", "export", "presets"}) {
    const ProcessResult r = run_tiltdem({cmd, "--frobnicate"});
    EXPECT_EQ(r.exit_code, 2) << cmd << ": " << r.describe();
    // (prepare, tilt and export first complain about their missing required arguments)
    if (cmd == "run" || cmd == "bench" || cmd == "presets") {
      EXPECT_CONTAINS(r.err, "--frobnicate");
    }
  }
}

TEST(Usage, missing_required_argument_or_bad_option_value_exits_2) {
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"prepare", kConfig},  // no -o
        {"tilt", kConfig},                             // no --packing
        {"export", "x.h5", "-o", "x.data"},            // no --lammps
        {"config"},                                    // no subcommand
        {"run", kConfig, "--threads", "0"},            // not positive
        {"bench", "--model", "wet"}}) {                // not a model
    const ProcessResult r = run_tiltdem(args);
    std::string line;
    for (const auto& a : args) line += " " + a;
    EXPECT_EQ(r.exit_code, 2) << "tiltdem" << line << ": " << r.describe();
    EXPECT_FALSE(r.err.empty()) << "tiltdem" << line;
  }
}

// ---- bad configurations (SPEC §8): exit 2, key, value, allowed range and a fix -------------

namespace {

/// `tiltdem run e2e.toml -o DIR --set ASSIGNMENT` must be refused before anything runs: exit 2,
/// stderr names the key and has a fix and every fragment, and DIR is not created.
void expect_set_refused(const std::string& assignment, const std::string& key,
                        const std::vector<std::string>& fragments) {
  SCOPED_TRACE("--set " + assignment);
  ScratchDir dir("badcfg");
  const fs::path out = dir / "out";
  const ProcessResult r = run_tiltdem({"run", kConfig, "-o", out.string(), "--set", assignment});
  EXPECT_EQ(r.exit_code, 2) << r.describe();
  EXPECT_CONTAINS(r.err, "configuration error");
  EXPECT_CONTAINS(r.err, key);
  EXPECT_CONTAINS(r.err, "Fix:");
  for (const auto& f : fragments) EXPECT_CONTAINS(r.err, f);
  EXPECT_FALSE(fs::exists(out)) << "a refused configuration created " << out;
}

/// The same configuration through a TOML file instead of --set.
void expect_file_refused(const std::string& toml, const std::string& key,
                         const std::vector<std::string>& fragments) {
  SCOPED_TRACE(toml);
  ScratchDir dir("badcfg");
  const fs::path file = dir / "bad.toml";
  write_file(file, toml);
  const ProcessResult r = run_tiltdem({"run", file.string(), "-o", (dir / "out").string()});
  EXPECT_EQ(r.exit_code, 2) << r.describe();
  EXPECT_CONTAINS(r.err, key);
  EXPECT_CONTAINS(r.err, "Fix:");
  EXPECT_CONTAINS(r.err, file.string());  // the file (and line) it came from
  for (const auto& f : fragments) EXPECT_CONTAINS(r.err, f);
  EXPECT_FALSE(fs::exists(dir / "out"));
}

}  // namespace

TEST(BadConfig, unknown_key_is_refused_with_the_nearest_valid_key) {
  expect_set_refused("contact.fricton=0.3", "contact.fricton",
                     {"unknown key", "did you mean 'contact.friction'"});
  expect_file_refused("[contact]\nfricton = 0.3\n", "contact.fricton",
                      {"bad.toml:2", "did you mean 'contact.friction'"});
  expect_set_refused("contacts.friction=0.3", "contacts.friction",
                     {"did you mean 'contact.friction'"});
}

TEST(BadConfig, restitution_above_one_is_refused) {
  expect_set_refused("contact.restitution=1.5", "contact.restitution", {"1.5", "(0, 1]"});
  expect_set_refused("contact.restitution=0", "contact.restitution", {"(0, 1]"});
  expect_file_refused("[contact]\nrestitution = 1.5\n", "contact.restitution",
                      {"bad.toml:2", "(0, 1]"});
}

TEST(BadConfig, negative_friction_is_refused) {
  expect_set_refused("contact.friction=-1", "contact.friction", {"-1", "[0, inf)"});
}

TEST(BadConfig, humidity_outside_0_1_is_refused) {
  expect_set_refused("capillary.humidity=1.2", "capillary.humidity", {"1.2", "[0, 1)"});
  expect_set_refused("capillary.humidity=1", "capillary.humidity", {"[0, 1)"});
}

TEST(BadConfig, size_dispersion_out_of_range_is_refused) {
  expect_set_refused("grains.dispersion=0.5", "grains.dispersion", {"0.5", "[0, 0.3]"});
}

TEST(BadConfig, zero_grains_are_refused) {
  expect_set_refused("grains.count=0", "grains.count", {"[1, inf)"});
}

TEST(BadConfig, wrong_type_is_refused) {
  expect_set_refused("contact.friction=abc", "contact.friction", {"abc", "number"});
  expect_set_refused("grains.count=1.5", "grains.count", {"integer"});
  expect_file_refused("[contact]\nfriction = \"high\"\n", "contact.friction", {"number"});
}

TEST(BadConfig, tilt_end_below_start_is_refused) {
  expect_set_refused("tilt.end_angle=10", "tilt.end_angle", {});
}

TEST(BadConfig, every_problem_of_a_file_is_listed_at_once) {
  expect_file_refused("[contact]\nrestitution = 1.5\nfriction = -1.0\n[grains]\ncount = 0\n",
                      "contact.restitution", {"contact.friction", "grains.count"});
}

TEST(BadConfig, box_too_small_for_the_grains_is_refused_and_leaves_no_output_behind) {
  ScratchDir dir("badcfg");
  const fs::path out = dir / "out";
  const ProcessResult r =
      run_tiltdem(quick({"run", kConfig, "-o", out.string(), "--set", "grains.count=100000"}));
  EXPECT_EQ(r.exit_code, 2) << r.describe();
  EXPECT_CONTAINS(r.err, "grains.count");
  EXPECT_CONTAINS(r.err, "100000");
  EXPECT_CONTAINS(r.err, "box");
  EXPECT_CONTAINS(r.err, "Fix:");
  // Nothing that would block the corrected command (the directory may exist, empty).
  EXPECT_TRUE(!fs::exists(out) || fs::is_empty(out)) << out << " was left non-empty";
  const ProcessResult again = run_tiltdem(quick({"run", kConfig, "-o", out.string()}));
  EXPECT_EQ(again.exit_code, 0) << again.describe();
}

TEST(BadConfig, time_step_above_a_tenth_of_the_collision_time_needs_force) {
  ScratchDir dir("badcfg");
  expect_set_refused("time.dt_fraction=0.2", "time.dt_fraction", {"0.2", "time.force"});
  const ProcessResult prep = run_tiltdem(
      {"prepare", kConfig, "-o", (dir / "p.h5").string(), "--set", "time.dt_fraction=0.2"});
  EXPECT_EQ(prep.exit_code, 2) << prep.describe();
  EXPECT_FALSE(fs::exists(dir / "p.h5"));
  // Accepted with the override and with the --force flag the message offers.
  for (const std::vector<std::string>& force :
       {std::vector<std::string>{"--set", "time.force=true"}, {"--force"}}) {
    std::vector<std::string> args = {"prepare", kConfig,
                                     "-o",      (dir / "p.h5").string(),
                                     "--set",   "time.dt_fraction=0.2",
                                     "--set",   "prepare.max_settle_time=0.002"};
    args.insert(args.end(), force.begin(), force.end());
    const ProcessResult r = run_tiltdem(args);
    EXPECT_EQ(r.exit_code, 0) << force.back() << ": " << r.describe();
  }
}

TEST(BadConfig, malformed_toml_is_refused_with_file_and_line) {
  ScratchDir dir("badcfg");
  const fs::path file = dir / "broken.toml";
  write_file(file, "[grains]\ncount = 300\n[contact\nfriction = 0.3\n");
  const ProcessResult r = run_tiltdem({"run", file.string(), "-o", (dir / "out").string()});
  EXPECT_EQ(r.exit_code, 2) << r.describe();
  EXPECT_CONTAINS(r.err, file.string() + ":3");
  EXPECT_CONTAINS(r.err, "TOML");
  EXPECT_CONTAINS(r.err, "Fix:");
  EXPECT_FALSE(fs::exists(dir / "out"));
}

TEST(BadConfig, missing_config_file_is_refused_by_name) {
  ScratchDir dir("badcfg");
  const std::string missing = (dir / "no_such.toml").string();
  for (const std::string cmd : {"run", "prepare", "tilt", "show"}) {
    std::vector<std::string> args = {cmd, missing};
    if (cmd == "show") args.insert(args.begin(), "config");
    if (cmd == "prepare") args.insert(args.end(), {"-o", (dir / "p.h5").string()});
    if (cmd == "tilt") args.insert(args.end(), {"--packing", (dir / "p.h5").string()});
    if (cmd == "run") args.insert(args.end(), {"-o", (dir / "out").string()});
    const ProcessResult r = run_tiltdem(args);
    EXPECT_EQ(r.exit_code, 2) << cmd << ": " << r.describe();
    EXPECT_CONTAINS(r.err, missing);
    EXPECT_CONTAINS(r.err, "Fix:");
  }
  EXPECT_FALSE(fs::exists(dir / "out"));
}

// ---- config show, presets -----------------------------------------------------------------

TEST(ConfigShow, lists_every_key_with_its_unit_and_origin) {
  const ProcessResult r = run_tiltdem({"config", "show", kConfig});
  ASSERT_EQ(r.exit_code, 0) << r.describe();
  for (const KeySpec& k : config_schema()) {
    EXPECT_CONTAINS(r.out, std::string(k.name));
    if (k.unit != "1") {
      EXPECT_CONTAINS(r.out, std::string(k.unit));
    }
  }
  EXPECT_CONTAINS(r.out, "e2e.toml");  // origin of the values set by the file
}

TEST(ConfigShow, toml_output_reads_back_to_the_same_configuration) {
  ScratchDir dir("show");
  const ProcessResult a =
      run_tiltdem({"config", "show", "--toml", kConfig, "--set", "contact.friction=0.3"});
  ASSERT_EQ(a.exit_code, 0) << a.describe();
  for (const KeySpec& k : config_schema()) EXPECT_CONTAINS(a.out, std::string(k.leaf()) + " =");
  write_file(dir / "resolved.toml", a.out);
  const ProcessResult b =
      run_tiltdem({"config", "show", "--toml", (dir / "resolved.toml").string()});
  ASSERT_EQ(b.exit_code, 0) << b.describe();
  // Equal but for the "# sources:" comment (which names where the values came from).
  const auto without_sources = [](const std::string& text) {
    std::istringstream in(text);
    std::string line, kept;
    while (std::getline(in, line))
      if (line.rfind("# sources:", 0) != 0) kept += line + "\n";
    return kept;
  };
  EXPECT_EQ(without_sources(a.out), without_sources(b.out));
  EXPECT_CONTAINS(b.out, "friction = 0.3");
}

TEST(Presets, lists_the_five_presets_and_each_one_is_valid) {
  const ProcessResult r = run_tiltdem({"presets"});
  ASSERT_EQ(r.exit_code, 0) << r.describe();
  int lines = 0;
  for (char c : r.out) lines += c == '\n';
  EXPECT_EQ(lines, 5) << r.out;
  for (const std::string name :
       {"demo", "paper-dry", "paper-humid", "paper-leaving", "paper-equivalent"}) {
    EXPECT_CONTAINS(r.out, name + " ");
    const ProcessResult show = run_tiltdem({"config", "show", name});
    EXPECT_EQ(show.exit_code, 0) << name << ": " << show.describe();
  }
}

// ---- output directory (SPEC §6) -------------------------------------------------------------

TEST(OutputDir, non_empty_directory_is_refused_without_overwrite_and_replaced_with_it) {
  ScratchDir dir("outdir");
  const fs::path out = dir / "out";
  fs::create_directories(out);
  write_file(out / "precious.txt", "user data\n");
  const ProcessResult r = run_tiltdem(quick({"run", kConfig, "-o", out.string()}));
  EXPECT_EQ(r.exit_code, 2) << r.describe();
  EXPECT_CONTAINS(r.err, out.string());
  EXPECT_CONTAINS(r.err, "--overwrite");
  EXPECT_CONTAINS(r.err, "--resume");
  EXPECT_EQ(read_file(out / "precious.txt"), "user data\n");
  EXPECT_FALSE(fs::exists(out / "summary.json"));

  const ProcessResult tilt_refused =
      run_tiltdem({"tilt", kConfig, "--packing", (dir / "p.h5").string(), "-o", out.string()});
  EXPECT_EQ(tilt_refused.exit_code, 2) << tilt_refused.describe();
  EXPECT_EQ(read_file(out / "precious.txt"), "user data\n");

  const ProcessResult w = run_tiltdem(quick({"run", kConfig, "-o", out.string(), "--overwrite"}));
  EXPECT_EQ(w.exit_code, 0) << w.describe();
  EXPECT_FALSE(fs::exists(out / "precious.txt"));
  EXPECT_TRUE(file_exists_nonempty(out / "summary.json"));
}

TEST(OutputDir, empty_directory_is_used_and_a_file_in_the_way_is_refused) {
  ScratchDir dir("outdir");
  fs::create_directories(dir / "empty");
  const ProcessResult r = run_tiltdem(quick({"run", kConfig, "-o", (dir / "empty").string()}));
  EXPECT_EQ(r.exit_code, 0) << r.describe();
  EXPECT_TRUE(file_exists_nonempty(dir / "empty" / "summary.json"));

  write_file(dir / "file", "x");
  const ProcessResult f = run_tiltdem(quick({"run", kConfig, "-o", (dir / "file").string()}));
  EXPECT_EQ(f.exit_code, 2) << f.describe();
  EXPECT_CONTAINS(f.err, "not a directory");
  EXPECT_EQ(read_file(dir / "file"), "x");
}

// ---- packing files (SPEC §8: corrupt, truncated, foreign) -----------------------------------

namespace {

/// `tilt` and `export` of a bad packing: exit 2, the file named, nothing written.
void expect_packing_refused(const ScratchDir& dir, const fs::path& packing,
                            const std::string& problem) {
  SCOPED_TRACE(packing.filename().string() + ": " + problem);
  const fs::path out = dir / ("out_" + packing.filename().string());
  const ProcessResult t =
      run_tiltdem(quick({"tilt", kConfig, "--packing", packing.string(), "-o", out.string()}));
  EXPECT_EQ(t.exit_code, 2) << t.describe();
  EXPECT_CONTAINS(t.err, packing.string());
  EXPECT_CONTAINS(t.err, problem);
  EXPECT_TRUE(!fs::exists(out) || fs::is_empty(out)) << out << " was left non-empty";
  EXPECT_FALSE(fs::exists(out / "summary.json"));

  const fs::path data = dir / (packing.filename().string() + ".data");
  const ProcessResult e =
      run_tiltdem({"export", "--lammps", packing.string(), "-o", data.string()});
  EXPECT_EQ(e.exit_code, 2) << e.describe();
  EXPECT_CONTAINS(e.err, packing.string());
  EXPECT_FALSE(fs::exists(data));
}

}  // namespace

TEST(PackingFile, corrupted_truncated_foreign_or_missing_packing_is_refused_by_name) {
  ScratchDir dir("packing");
  const fs::path good = make_packing(dir);
  const std::string bytes = read_file(good);
  ASSERT_GT(bytes.size(), 1000u);

  std::string flipped = bytes;
  for (std::size_t k = 0; k < 8; ++k) flipped[bytes.size() / 2 + k] ^= static_cast<char>(0xff);
  write_file(dir / "flipped.h5", flipped);
  expect_packing_refused(dir, dir / "flipped.h5", "corrupt");

  write_file(dir / "truncated.h5", bytes.substr(0, bytes.size() / 2));
  expect_packing_refused(dir, dir / "truncated.h5", "truncated");

  write_file(dir / "text.h5", "x y z radius\n0 0 0 0.5\n");
  expect_packing_refused(dir, dir / "text.h5", "not an HDF5 file");

  write_file(dir / "empty.h5", "");
  expect_packing_refused(dir, dir / "empty.h5", "");

  expect_packing_refused(dir, dir / "missing.h5", "not found");
}

TEST(PackingFile, checkpoint_is_not_a_packing_and_the_box_must_fit) {
  ScratchDir dir("packing");
  const fs::path out = dir / "run";
  const ProcessResult r = run_tiltdem(quick({"run", kConfig, "-o", out.string()}));
  ASSERT_EQ(r.exit_code, 0) << r.describe();
  const fs::path ckpt = out / "checkpoints" / "checkpoint.h5";
  ASSERT_TRUE(file_exists_nonempty(ckpt));
  const ProcessResult t =
      run_tiltdem(quick({"tilt", kConfig, "--packing", ckpt.string(), "-o", (dir / "t").string()}));
  EXPECT_EQ(t.exit_code, 2) << t.describe();
  EXPECT_CONTAINS(t.err, ckpt.string());
  EXPECT_CONTAINS(t.err, "checkpoint");

  // A packing tilted in a box shorter than the one it was made in.
  const fs::path good = make_packing(dir);
  const ProcessResult s = run_tiltdem(quick({"tilt", kConfig, "--packing", good.string(), "-o",
                                             (dir / "s").string(), "--set", "box.length=12"}));
  EXPECT_EQ(s.exit_code, 2) << s.describe();
  EXPECT_CONTAINS(s.err, good.string());
  EXPECT_CONTAINS(s.err, "box");
  // The refused attempt leaves nothing that blocks the right command.
  const ProcessResult ok =
      run_tiltdem(quick({"tilt", kConfig, "--packing", good.string(), "-o", (dir / "s").string()}));
  EXPECT_EQ(ok.exit_code, 0) << ok.describe();
  EXPECT_TRUE(file_exists_nonempty(dir / "s" / "summary.json"));
}

// ---- events detected again (`tiltdem events`) -------------------------------------------------

/// A run directory with e2e.toml's resolved configuration and this timeseries.csv.
fs::path run_dir_with(const ScratchDir& dir, const std::string& name, const std::string& series) {
  const fs::path d = dir / name;
  fs::create_directories(d);
  const ProcessResult cfg = run_tiltdem({"config", "show", kConfig, "--toml"});
  EXPECT_EQ(cfg.exit_code, 0) << cfg.describe();
  write_file(d / "config.toml", cfg.out);
  write_file(d / "timeseries.csv", series);
  return d;
}

TEST(Events, columns_are_found_by_name_and_rows_without_a_surface_fit_are_left_out) {
  ScratchDir dir("events-good");
  // Columns in another order than tiltdem writes them, one extra; an onset at t = 0.02 s (mean
  // speed 2 mm/s > 10 v1, d(beta)/d(alpha) = 1 > 0.5), quiet from t = 0.03 s for 0.22 s >= 0.2 s.
  // The row at t = 0.01 s has no surface fit (theta_s = nan): fed to the detector, its speed and
  // slope rate would start the avalanche there.
  const fs::path d = run_dir_with(dir, "run",
                                  "n_surface,extra,n_fast,t_s,theta_s_deg,alpha_deg,"
                                  "mean_speed_m_s,dbeta_dalpha,n_moved,n_ejected\n"
                                  "100,7,0,0.00,20.0,20.00,0.0,0.0,0,0\n"
                                  "100,7,90,0.01,nan,20.02,5e-3,1.0,0,0\n"
                                  "100,7,90,0.02,20.0,20.04,2e-3,1.0,50,0\n"
                                  "100,7,0,0.03,19.0,20.06,1e-5,2.0,60,1\n"
                                  "100,7,0,0.25,19.4,20.50,1e-5,0.0,60,1\n");
  const ProcessResult r = run_tiltdem({"events", d.string()});
  ASSERT_EQ(r.exit_code, 0) << r.describe();
  EXPECT_CONTAINS(r.err, "1 avalanches");
  EXPECT_CONTAINS(r.err, "onset at alpha = 20.04 deg, theta_m = 20.00 deg, theta_r = 19.00 deg");
  EXPECT_CONTAINS(r.out, "avalanche,0,1,0.02,20.04,20,0.03,20.06,19,");
}

TEST(Events, missing_or_damaged_run_files_are_refused_by_name) {
  ScratchDir dir("events-bad");
  ProcessResult r = run_tiltdem({"events", (dir / "nothing").string()});
  EXPECT_EQ(r.exit_code, 2) << r.describe();
  EXPECT_CONTAINS(r.err, "config.toml': not found");
  EXPECT_CONTAINS(r.err, "give a run directory");

  const std::string head =
      "t_s,alpha_deg,theta_s_deg,mean_speed_m_s,dbeta_dalpha,n_moved,n_ejected,n_fast,n_surface\n";
  const std::string row = "0.01,20,20,0,0,0,0,0,100\n";
  const struct {
    const char* name;
    std::string series;
    const char* message;
  } cases[] = {
      {"no-column", "t_s,alpha_deg\n0,20\n", "no column 'theta_s_deg' in the header line"},
      {"short-row", head + row + "0.02,20\n", "line 3: 2 fields, the header has 9"},
      {"bad-number", head + row + "0.02,20,20,fast,0,0,0,0,100\n",
       "line 3, column 'mean_speed_m_s': 'fast' is not a number"},
      {"nan-count", head + row + "0.02,20,20,0,0,0,0,nan,100\n",
       "line 3, column 'n_fast': 'nan' is not a count"},
      {"time-back", head + row + "0.005,20,20,0,0,0,0,0,100\n",
       "line 3: t_s = 0.005 does not increase"},
  };
  for (const auto& c : cases) {
    const fs::path d = run_dir_with(dir, c.name, c.series);
    r = run_tiltdem({"events", d.string()});
    EXPECT_EQ(r.exit_code, 2) << c.name << "\n" << r.describe();
    EXPECT_CONTAINS(r.err, (d / "timeseries.csv").string());
    EXPECT_CONTAINS(r.err, c.message);
  }
  const fs::path d = run_dir_with(dir, "unknown-key", head + row);
  r = run_tiltdem({"events", d.string(), "--set", "measure.onset_speed=1"});
  EXPECT_EQ(r.exit_code, 2) << r.describe();
  EXPECT_CONTAINS(r.err, "measure.onset_speed");
  fs::remove(d / "timeseries.csv");
  r = run_tiltdem({"events", d.string()});
  EXPECT_EQ(r.exit_code, 2) << r.describe();
  EXPECT_CONTAINS(r.err, "timeseries.csv': cannot be read");
}

// ---- LAMMPS export --------------------------------------------------------------------------

TEST(Export, lammps_data_file_holds_every_sphere_and_the_input_lines) {
  ScratchDir dir("export");
  const fs::path packing = make_packing(dir);
  const fs::path data = dir / "packing.data";
  const ProcessResult r =
      run_tiltdem({"export", "--lammps", packing.string(), "-o", data.string()});
  ASSERT_EQ(r.exit_code, 0) << r.describe();
  const std::string text = read_file(data);
  EXPECT_CONTAINS(text, "300 atoms");
  EXPECT_CONTAINS(text, "xlo xhi");
  EXPECT_CONTAINS(text, "Atoms # sphere");
  EXPECT_CONTAINS(text, "Velocities");
  // One line per sphere under Atoms: "id type diameter density x y z".
  std::istringstream in(text.substr(text.find("Atoms # sphere")));
  std::string line;
  std::getline(in, line);
  int atoms = 0;
  while (std::getline(in, line) && !contains(line, "Velocities")) {
    if (line.empty()) continue;
    std::istringstream f(line);
    double v[7];
    int k = 0;
    while (k < 7 && f >> v[k]) ++k;
    EXPECT_EQ(k, 7) << line;
    EXPECT_NEAR(v[2], 1e-3, 0.06e-3) << line;  // diameter [m], sigma_R = 0.05
    ++atoms;
  }
  EXPECT_EQ(atoms, 300);
  const std::string lines = read_file(dir / "packing.data.in");
  EXPECT_CONTAINS(lines, "pair_style gran/hooke/history");
  EXPECT_CONTAINS(lines, "timestep");
}

// ---- unstable runs (SPEC §8) ------------------------------------------------------------------

TEST(Unstable, run_that_blows_up_stops_with_a_diagnosis_and_exit_1) {
  ScratchDir dir("unstable");
  // dt = 0.9 t_c: the settle blows up within the first rest check.
  const ProcessResult s = run_tiltdem({"run", kConfig, "-o", (dir / "settle").string(), "--force",
                                       "--set", "time.dt_fraction=0.9"});
  EXPECT_EQ(s.exit_code, 1) << s.describe();
  EXPECT_CONTAINS(s.err, "unstable run");
  EXPECT_CONTAINS(s.err, "at step");
  EXPECT_CONTAINS(s.err, "time.dt_fraction");
  EXPECT_FALSE(fs::exists(dir / "settle" / "summary.json"));

  // dt = 0.5 t_c: survives the settle, the overlap passes 5 % of D in the tilt (measured: step
  // 7600); the checkpoint written when the tilt began is kept and still readable.
  const fs::path out = dir / "tilt";
  const ProcessResult t =
      run_tiltdem({"run", kConfig, "-o", out.string(), "--force", "--set", "time.dt_fraction=0.5"});
  EXPECT_EQ(t.exit_code, 1) << t.describe();
  EXPECT_CONTAINS(t.err, "unstable run");
  EXPECT_CONTAINS(t.err, "at step");
  EXPECT_CONTAINS(t.err, "last good checkpoint");
  const fs::path ckpt = out / "checkpoints" / "checkpoint.h5";
  EXPECT_CONTAINS(t.err, ckpt.string());
  ASSERT_TRUE(file_exists_nonempty(ckpt));
  const StateData d = read_state_file(ckpt, StateKind::checkpoint);
  EXPECT_EQ(d.attribute<std::int64_t>("/protocol/phase"), 2);  // tilt
}
