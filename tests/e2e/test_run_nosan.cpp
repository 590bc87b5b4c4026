// End to end, whole runs of tests/data/e2e.toml (a few seconds each in Release; label nosan):
// every output file of SPEC §6 with its content checked, bitwise determinism (SPEC §8: the same
// configuration and seed, two threads, the resolved config.toml), and `prepare` + `tilt`.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "io/h5file.hpp"
#include "support/subprocess.hpp"

using namespace tiltdem;
using namespace tiltdem::test;

namespace {

const std::string kConfig = test_data("e2e.toml");

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

#define EXPECT_CONTAINS(text, part) \
  EXPECT_TRUE(contains(text, part)) << "expected \"" << (part) << "\" in:\n" << (text)

std::vector<std::string> split(const std::string& line, char sep) {
  std::vector<std::string> f;
  std::string cur;
  std::istringstream in(line);
  while (std::getline(in, cur, sep)) f.push_back(cur);
  if (!line.empty() && line.back() == sep) f.emplace_back();
  return f;
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) out.push_back(line);
  return out;
}

/// Files that must come out identical from two equal runs (relative to the run directory).
std::vector<std::string> result_files(const fs::path& dir) {
  std::vector<std::string> files = {"timeseries.csv", "events.csv", "summary.json",
                                    "snapshots.pvd",  "walls.vtp",  "config.toml"};
  for (const auto& e : fs::directory_iterator(dir / "snapshots"))
    files.push_back("snapshots/" + e.path().filename().string());
  return files;
}

/// The file's bytes; for config.toml without its "# sources:" comment, which names the files
/// the values were read from (not part of the configuration).
std::string result_bytes(const fs::path& dir, const std::string& name) {
  const std::string text = read_file(dir / name);
  if (name != "config.toml") return text;
  std::string kept;
  for (const auto& line : lines_of(text))
    if (line.rfind("# sources:", 0) != 0) kept += line + "\n";
  return kept;
}

void expect_same_results(const fs::path& a, const fs::path& b) {
  const auto files = result_files(a);
  EXPECT_EQ(files.size(), result_files(b).size());
  for (const auto& f : files) {
    ASSERT_TRUE(file_exists_nonempty(b / f)) << b / f;
    EXPECT_TRUE(result_bytes(a, f) == result_bytes(b, f))
        << f << " differs between " << a << " and " << b;
  }
}

/// Leftover temporary files of atomic writes anywhere under `dir`.
std::vector<std::string> temporaries(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (contains(e.path().filename().string(), ".tmp")) out.push_back(e.path().string());
  return out;
}

}  // namespace

TEST(Run, writes_every_output_file_with_its_content) {
  ScratchDir dir("run");
  const fs::path out = dir / "out";
  const ProcessResult r = run_tiltdem({"run", kConfig, "-o", out.string()});
  ASSERT_EQ(r.exit_code, 0) << r.describe();
  // One-line header of the dimensionless groups (SPEC §4).
  EXPECT_CONTAINS(r.err, "groups: kappa=1e+04 e=0.8 mu=0.4");

  // config.toml: the resolved configuration, as stored in the checkpoint.
  const std::string config = read_file(out / "config.toml");
  EXPECT_CONTAINS(config, "count = 300");
  EXPECT_CONTAINS(config, "seed = 7");
  EXPECT_CONTAINS(config, "dt_fraction = 0.05");

  // log.txt: the whole story.
  const std::string log = read_file(out / "log.txt");
  for (const char* s :
       {"groups:", "model:", "deposit: 300 spheres", "settle:", "tilt: 20 -> 34", "done in"})
    EXPECT_CONTAINS(log, s);

  // timeseries.csv: the header names units; rows are complete numbers; alpha runs 20 -> 34.
  const auto ts = lines_of(read_file(out / "timeseries.csv"));
  ASSERT_GT(ts.size(), 100u);
  const auto header = split(ts[0], ',');
  EXPECT_EQ(header.size(), 30u);
  for (const char* col :
       {"t_s", "alpha_deg", "beta_deg", "theta_s_deg", "ek_J", "mean_speed_m_s", "max_speed_m_s",
        "sum_displacement_m", "max_overlap_D", "contacts", "coordination", "packing_fraction"})
    EXPECT_NE(std::find(header.begin(), header.end(), col), header.end()) << col;
  double prev_alpha = 0;
  for (std::size_t k = 1; k < ts.size(); ++k) {
    const auto f = split(ts[k], ',');
    ASSERT_EQ(f.size(), header.size()) << "line " << k + 1;
    for (const auto& v : f) {
      std::size_t used = 0;
      if (v != "nan") {
        EXPECT_NO_THROW((void)std::stod(v, &used)) << "line " << k + 1 << ": " << v;
      }
    }
    const double alpha = std::stod(f[1]);
    EXPECT_GE(alpha, prev_alpha) << "line " << k + 1;
    prev_alpha = alpha;
  }
  EXPECT_NEAR(std::stod(split(ts[1], ',')[1]), 20.0, 0.01);
  EXPECT_NEAR(prev_alpha, 34.0, 0.01);

  // events.csv: header and one row per event.
  const auto ev = lines_of(read_file(out / "events.csv"));
  ASSERT_GE(ev.size(), 1u);
  EXPECT_CONTAINS(ev[0], "type,index,finished,t_start_s");
  EXPECT_CONTAINS(ev[0], "theta_m_deg,theta_r_deg");
  for (std::size_t k = 1; k < ev.size(); ++k)
    EXPECT_EQ(split(ev[k], ',').size(), split(ev[0], ',').size()) << ev[k];

  // summary.json: complete, with the run's numbers.
  const nlohmann::json s = nlohmann::json::parse(read_file(out / "summary.json"));
  EXPECT_EQ(s.at("complete"), true);
  EXPECT_EQ(s.at("seed"), 7);
  EXPECT_EQ(s.at("n_grains"), 300);
  EXPECT_EQ(s.at("n_final"), 300);
  EXPECT_NEAR(s.at("final_alpha_deg").get<double>(), 34.0, 0.01);
  EXPECT_EQ(s.at("missed_contacts"), 0);
  EXPECT_TRUE(s.contains("theta_m_deg") && s.contains("theta_r_deg"));
  EXPECT_EQ(s.at("n_avalanches").get<std::size_t>(), s.at("avalanches").size());
  EXPECT_EQ(s.at("groups").at("dt_over_tc").get<double>(), 0.05);

  // snapshots.pvd + .vtp: every listed file exists and holds 300 points with the SPEC fields.
  const std::string pvd = read_file(out / "snapshots.pvd");
  const std::regex file_attr("file=\"([^\"]+)\"");
  int snapshots = 0;
  for (auto it = std::sregex_iterator(pvd.begin(), pvd.end(), file_attr);
       it != std::sregex_iterator(); ++it) {
    const fs::path vtp = out / (*it)[1].str();
    ASSERT_TRUE(file_exists_nonempty(vtp)) << vtp;
    const std::string v = read_file(vtp);
    EXPECT_CONTAINS(v, "<VTKFile");
    EXPECT_CONTAINS(v, "NumberOfPoints=\"300\"");
    for (const char* field : {"radius", "velocity", "speed", "omega", "velocity_class", "contacts",
                              "bridges", "displacement", "id"})
      EXPECT_CONTAINS(v, std::string("Name=\"") + field + "\"");
    ++snapshots;
  }
  EXPECT_GE(snapshots, 4);  // every 4 deg from 20 deg, plus events
  EXPECT_TRUE(file_exists_nonempty(out / "walls.vtp"));

  // checkpoints/checkpoint.h5: a valid checkpoint of the finished run, same configuration.
  const StateData d = read_state_file(out / "checkpoints" / "checkpoint.h5", StateKind::checkpoint);
  EXPECT_EQ(d.attribute<std::int64_t>("/protocol/phase"), 3);  // done
  EXPECT_EQ(d.attribute<std::string>("/config"), config);
  EXPECT_EQ(d.get<double>("/particles/radius").size(), 300u);

  EXPECT_TRUE(temporaries(out).empty()) << temporaries(out).front();
}

TEST(Run, same_configuration_gives_bitwise_identical_results) {
  ScratchDir dir("determinism");
  const ProcessResult a = run_tiltdem({"run", kConfig, "-o", (dir / "a").string()});
  ASSERT_EQ(a.exit_code, 0) << a.describe();
  const ProcessResult b = run_tiltdem({"run", kConfig, "-o", (dir / "b").string()});
  ASSERT_EQ(b.exit_code, 0) << b.describe();
  expect_same_results(dir / "a", dir / "b");

  // Two threads give the same result (SPEC §7: results independent of the thread count).
  const ProcessResult t =
      run_tiltdem({"run", kConfig, "-o", (dir / "t").string(), "--threads", "2"});
  ASSERT_EQ(t.exit_code, 0) << t.describe();
  expect_same_results(dir / "a", dir / "t");

  // The resolved config.toml of a run reruns it exactly (SPEC §5); shown on a shorter run
  // (--set overrides end up in config.toml too).
  const ProcessResult s = run_tiltdem({"run", kConfig, "-o", (dir / "s").string(), "--set",
                                       "tilt.end_angle=24", "--set", "contact.friction=0.5"});
  ASSERT_EQ(s.exit_code, 0) << s.describe();
  const ProcessResult c =
      run_tiltdem({"run", (dir / "s" / "config.toml").string(), "-o", (dir / "c").string()});
  ASSERT_EQ(c.exit_code, 0) << c.describe();
  expect_same_results(dir / "s", dir / "c");
}

TEST(PrepareTilt, one_packing_tilted_twice_gives_the_same_complete_run) {
  const std::vector<std::string> shorter = {"--set", "tilt.end_angle=27"};  // half the tilt
  ScratchDir dir("preptilt");
  const fs::path packing = dir / "packing.h5";
  const ProcessResult p = run_tiltdem({"prepare", kConfig, "-o", packing.string()});
  ASSERT_EQ(p.exit_code, 0) << p.describe();
  EXPECT_CONTAINS(p.err, "packing written to");
  const StateData d = read_state_file(packing, StateKind::packing);
  EXPECT_EQ(d.get<double>("/particles/radius").size(), 300u);

  for (const char* name : {"t1", "t2"}) {
    std::vector<std::string> args = {"tilt",           kConfig, "--packing",
                                     packing.string(), "-o",    (dir / name).string()};
    args.insert(args.end(), shorter.begin(), shorter.end());
    const ProcessResult t = run_tiltdem(args);
    ASSERT_EQ(t.exit_code, 0) << t.describe();
    EXPECT_CONTAINS(read_file(dir / name / "log.txt"), "packing: 300 spheres from");
    const nlohmann::json s = nlohmann::json::parse(read_file(dir / name / "summary.json"));
    EXPECT_EQ(s.at("complete"), true);
    EXPECT_EQ(s.at("n_grains"), 300);
    EXPECT_NEAR(s.at("final_alpha_deg").get<double>(), 27.0, 0.01);
    EXPECT_TRUE(file_exists_nonempty(dir / name / "timeseries.csv"));
    EXPECT_TRUE(file_exists_nonempty(dir / name / "checkpoints" / "checkpoint.h5"));
  }
  expect_same_results(dir / "t1", dir / "t2");
}

// `tiltdem events`: the detector run again over the time series. With the run's own thresholds it
// finds the run's events (events.csv) at the same samples — the same counts and indices, the
// values to the file's 10 digits; a stricter onset threshold finds no avalanche, where the run
// found one.
TEST(Events, detecting_a_run_again_finds_its_events_and_other_thresholds_change_them) {
  ScratchDir dir("events");
  const fs::path out = dir / "out";
  ASSERT_EQ(run_tiltdem({"run", kConfig, "-o", out.string()}).exit_code, 0);
  const auto run_rows = lines_of(read_file(out / "events.csv"));
  ASSERT_GE(run_rows.size(), 3u);
  ASSERT_EQ(run_rows[1].rfind("avalanche,0,", 0), 0u) << "the test needs an avalanche";

  const ProcessResult again = run_tiltdem({"events", out.string()});
  ASSERT_EQ(again.exit_code, 0) << again.describe();
  EXPECT_CONTAINS(again.err, "1 avalanches");
  const auto rows = lines_of(again.out);
  ASSERT_EQ(rows.size(), run_rows.size()) << again.out;
  EXPECT_EQ(rows[0], run_rows[0]);
  for (std::size_t k = 1; k < rows.size(); ++k) {
    const auto a = split(rows[k], ','), b = split(run_rows[k], ',');
    ASSERT_EQ(a.size(), b.size()) << rows[k];
    for (std::size_t c = 0; c < a.size(); ++c) {
      if (c < 3 || c >= 13 || a[c].empty() || b[c].empty())
        EXPECT_EQ(a[c], b[c]) << "row " << k << ", column " << c;  // type, counts, empty fields
      else
        EXPECT_NEAR(std::stod(a[c]), std::stod(b[c]), 1e-8) << "row " << k << ", column " << c;
    }
  }

  const fs::path strict = dir / "strict.csv";
  const ProcessResult r = run_tiltdem({"events", out.string(), "--set",
                                       "measure.onset_velocity_factor=1e6", "-o", strict.string()});
  ASSERT_EQ(r.exit_code, 0) << r.describe();
  EXPECT_CONTAINS(r.err, "0 avalanches");
  const std::string table = read_file(strict);
  EXPECT_EQ(table.find("avalanche,"), std::string::npos) << table;
  EXPECT_NE(table.find("precursor,0,"), std::string::npos) << table;
}
