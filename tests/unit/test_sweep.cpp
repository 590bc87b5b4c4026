// Sweep planning and statistics (no child processes; the end-to-end test is e2e/test_sweep).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "experiment/sweep.hpp"
#include "io/config.hpp"

namespace tiltdem {
namespace {

namespace fs = std::filesystem;

const std::string kTiny = std::string(TILTDEM_SOURCE_DIR) + "/tests/data/tiny.toml";

TEST(SweepStats, StudentQuantileMatchesTables) {
  // Reference values: scipy.stats.t.ppf(0.975, df).
  EXPECT_NEAR(student_t975(1), 12.706204736174705, 1e-12);
  EXPECT_NEAR(student_t975(2), 4.302652729749464, 1e-12);
  EXPECT_NEAR(student_t975(3), 3.182446305284263, 1e-12);
  EXPECT_NEAR(student_t975(4), 2.7764451051977934, 1e-12);
  EXPECT_NEAR(student_t975(10), 2.2281388519862744, 1e-12);
  EXPECT_NEAR(student_t975(30), 2.0422724563012373, 1e-12);
  EXPECT_NEAR(student_t975(100), 1.9839715184496334, 1e-10);
  EXPECT_NEAR(student_t975(1000000), 1.959963984540054, 1e-6);
  EXPECT_TRUE(std::isnan(student_t975(0)));
}

TEST(SweepStats, MeanSampleStdAndHalfWidth) {
  const double nan = std::nan("");
  SampleStats s = sample_stats({1.0, nan, 2.0, 4.0});
  EXPECT_EQ(s.n, 3u);
  EXPECT_DOUBLE_EQ(s.mean, 7.0 / 3.0);
  const double sd = std::sqrt(((1 - 7.0 / 3) * (1 - 7.0 / 3) + (2 - 7.0 / 3) * (2 - 7.0 / 3) +
                               (4 - 7.0 / 3) * (4 - 7.0 / 3)) /
                              2);
  EXPECT_NEAR(s.std, sd, 1e-15);
  EXPECT_NEAR(s.ci95, 4.302652729749464 * sd / std::sqrt(3.0), 1e-12);
  s = sample_stats({5.0});
  EXPECT_EQ(s.n, 1u);
  EXPECT_EQ(s.mean, 5.0);
  EXPECT_TRUE(std::isnan(s.std));
  EXPECT_TRUE(std::isnan(s.ci95));
  s = sample_stats({nan});
  EXPECT_EQ(s.n, 0u);
  EXPECT_TRUE(std::isnan(s.mean));
}

TEST(SweepPlan, ProductOfValuesTimesSeedsWithSharedPackings) {
  SweepOptions o;
  o.config = kTiny;
  o.vary = {"tilt.rate=30,40,50", "contact.friction=0.3,0.5"};
  o.sets = {"run.seed=7"};
  o.seeds = 2;
  const SweepPlan p = plan_sweep(o);
  ASSERT_EQ(p.axes.size(), 2u);
  EXPECT_EQ(p.combos, 6u);
  ASSERT_EQ(p.runs.size(), 12u);
  EXPECT_EQ(p.base_seed, 7);
  // First axis outermost, seeds innermost.
  EXPECT_EQ(p.runs[0].name, "tilt.rate-30.0__contact.friction-0.3__seed-7");
  EXPECT_EQ(p.runs[1].name, "tilt.rate-30.0__contact.friction-0.3__seed-8");
  EXPECT_EQ(p.runs[2].name, "tilt.rate-30.0__contact.friction-0.5__seed-7");
  EXPECT_EQ(p.runs[11].name, "tilt.rate-50.0__contact.friction-0.5__seed-8");
  EXPECT_EQ(p.runs[0].sets, (std::vector<std::string>{"run.seed=7", "tilt.rate=30",
                                                      "contact.friction=0.3", "run.seed=7"}));
  // The friction changes the packing, the tilt rate does not: 2 frictions x 2 seeds.
  ASSERT_EQ(p.packings.size(), 4u);
  std::set<std::string> names;
  for (const auto& k : p.packings) names.insert(k.name);
  EXPECT_EQ(names, (std::set<std::string>{
                       "contact.friction-0.3__seed-7", "contact.friction-0.3__seed-8",
                       "contact.friction-0.5__seed-7", "contact.friction-0.5__seed-8"}));
  EXPECT_EQ(p.runs[0].packing, p.runs[4].packing);  // rate 30 and 40, same friction and seed
  EXPECT_NE(p.runs[0].packing, p.runs[1].packing);
  EXPECT_EQ(p.params(p.runs[2]).dump(), R"({"tilt.rate":30.0,"contact.friction":0.5})");
  EXPECT_EQ(p.combo_params(5).dump(), R"({"tilt.rate":50.0,"contact.friction":0.5})");
  // Each run's configuration holds its values.
  EXPECT_NE(p.runs[3].config_values.find("friction = 0.5"), std::string::npos);
}

TEST(SweepPlan, TypedValuesAndNoVary) {
  SweepOptions o;
  o.config = kTiny;
  o.vary = {"box.variant=retaining,leaving", "grains.count=150,200"};
  const SweepPlan p = plan_sweep(o);
  EXPECT_EQ(p.axes[0].values[1], "leaving");
  EXPECT_TRUE(p.axes[1].values[0].is_number_integer());
  EXPECT_EQ(p.runs[0].name, "box.variant-retaining__grains.count-150__seed-1");
  SweepOptions lists;
  lists.config = kTiny;
  lists.vary = {"capillary.alpha=[1,-0.555,0.346],[1, -0.5, 0.3]"};
  const SweepPlan l = plan_sweep(lists);
  ASSERT_EQ(l.axes[0].values.size(), 2u);
  EXPECT_EQ(l.axes[0].values[1].dump(), "[1.0,-0.5,0.3]");
  EXPECT_EQ(l.axes[0].texts[1], "[1, -0.5, 0.3]");
  EXPECT_EQ(l.runs[1].name, "capillary.alpha-_1.0_-0.5_0.3___seed-1");
  SweepOptions seeds_only;
  seeds_only.config = kTiny;
  seeds_only.seeds = 3;
  const SweepPlan q = plan_sweep(seeds_only);
  EXPECT_EQ(q.combos, 1u);
  ASSERT_EQ(q.runs.size(), 3u);
  EXPECT_EQ(q.runs[2].name, "seed-3");
  EXPECT_EQ(q.packings.size(), 3u);
}

TEST(SweepPlan, RefusesBadInput) {
  const auto plan = [](std::vector<std::string> vary, std::vector<std::string> sets = {}) {
    SweepOptions o;
    o.config = kTiny;
    o.vary = std::move(vary);
    o.sets = std::move(sets);
    return plan_sweep(o);
  };
  EXPECT_THROW(plan({"contact.kapa=1,2"}), ConfigError);
  EXPECT_THROW(plan({"contact.friction=-1"}), ConfigError);
  EXPECT_THROW(plan({"run.seed=1,2"}), ConfigError);
  EXPECT_THROW(plan({"tilt.rate=1,1"}), ConfigError);
  EXPECT_THROW(plan({"tilt.rate=1,,2"}), ConfigError);
  EXPECT_THROW(plan({"tilt.rate"}), ConfigError);
  EXPECT_THROW(plan({"tilt.rate=1", "tilt.rate=2"}), ConfigError);
  EXPECT_THROW(plan({"tilt.rate=1,2"}, {"tilt.rate=3"}), ConfigError);
  EXPECT_THROW(plan({"tilt.end_angle=10"}), ConfigError);  // end below the start angle
  try {
    plan({"contact.kapa=1,2"});
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("contact.kappa"), std::string::npos) << e.what();
  }
}

TEST(SweepPlan, PackingRelevantKeys) {
  for (const char* k : {"grains.count", "box.width", "prepare.max_settle_time", "contact.kappa",
                        "run.seed", "gravity.g", "time.dt_fraction"})
    EXPECT_TRUE(packing_relevant_key(k)) << k;
  for (const char* k : {"tilt.rate", "capillary.humidity", "measure.v1", "output.timeseries",
                        "bonds.strength", "run.name"})
    EXPECT_FALSE(packing_relevant_key(k)) << k;
}

TEST(SweepSummary, StatisticsFromSummaryFiles) {
  const fs::path dir =
      fs::temp_directory_path() / ("tiltdem_unit_sweep_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  SweepOptions o;
  o.config = kTiny;
  o.vary = {"tilt.rate=30,40"};
  o.seeds = 3;
  const SweepPlan p = plan_sweep(o);
  const auto write = [&](std::size_t i, const std::string& text) {
    fs::create_directories(dir / "runs" / p.runs[i].name);
    std::ofstream(dir / "runs" / p.runs[i].name / "summary.json") << text;
  };
  // Rate 30: three runs, one without avalanche; rate 40: one done, one failed, one pending.
  write(0, R"({"complete": true, "theta_m_deg": 30, "theta_r_deg": 25, "delta_theta_deg": 5,
    "avalanches": [{"theta_m_deg": 30, "theta_r_deg": 25, "n_moved": 10},
                   {"theta_m_deg": 28, "theta_r_deg": 26}, {"theta_m_deg": 29, "theta_r_deg": null}],
    "n_ejected": 0, "n_precursors": 2, "n_avalanches": 3})");
  write(1, R"({"complete": true, "theta_m_deg": 32, "theta_r_deg": 27, "delta_theta_deg": 5,
    "avalanches": [{"theta_m_deg": 32, "theta_r_deg": 27, "n_moved": 20}],
    "n_ejected": 1, "n_precursors": 4, "n_avalanches": 1})");
  write(2, R"({"complete": true, "theta_m_deg": null, "theta_r_deg": null,
    "delta_theta_deg": null, "avalanches": [], "n_ejected": 0, "n_precursors": 0,
    "n_avalanches": 0})");
  write(3, R"({"complete": true, "theta_m_deg": 31, "theta_r_deg": 26, "delta_theta_deg": 5,
    "avalanches": [{"theta_m_deg": 31, "theta_r_deg": 26, "n_moved": 5}],
    "n_ejected": 0, "n_precursors": 1, "n_avalanches": 1})");
  const std::vector<RunStatus> st = {RunStatus::done, RunStatus::done,   RunStatus::done,
                                     RunStatus::done, RunStatus::failed, RunStatus::pending};
  const std::string csv = sweep_summary_csv(p, dir.string(), st);
  fs::remove_all(dir);
  std::istringstream in(csv);
  std::vector<std::vector<std::string>> lines;
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::istringstream ls(line);
    for (std::string c; std::getline(ls, c, ',');) cells.push_back(c);
    lines.push_back(cells);
  }
  ASSERT_EQ(lines.size(), 3u) << csv;
  const auto& head = lines[0];
  ASSERT_EQ(head.size(), 4u + 9u * 4u);
  EXPECT_EQ(head[0], "tilt.rate");
  const auto cell = [&](std::size_t row, const std::string& col) {
    const auto it = std::find(head.begin(), head.end(), col);
    EXPECT_NE(it, head.end()) << col;
    return it == head.end() ? std::string()
                            : lines[row][static_cast<std::size_t>(it - head.begin())];
  };
  const auto num = [&](std::size_t row, const std::string& col) {
    const std::string t = cell(row, col);
    return t == "nan" ? std::nan("") : std::stod(t);
  };
  EXPECT_EQ(cell(1, "tilt.rate"), "30.0");
  EXPECT_EQ(cell(1, "n_runs"), "3");
  EXPECT_EQ(cell(1, "n_done"), "3");
  EXPECT_EQ(cell(1, "n_failed"), "0");
  EXPECT_EQ(cell(1, "theta_m_deg_n"), "2");
  EXPECT_DOUBLE_EQ(num(1, "theta_m_deg_mean"), 31.0);
  EXPECT_NEAR(num(1, "theta_m_deg_std"), std::sqrt(2.0), 1e-14);
  EXPECT_NEAR(num(1, "theta_m_deg_ci95"), 12.706204736174705, 1e-11);
  EXPECT_EQ(cell(1, "theta_m_succ_deg_n"), "1");  // only the first run had a second avalanche
  EXPECT_DOUBLE_EQ(num(1, "theta_m_succ_deg_mean"), 28.5);
  EXPECT_TRUE(std::isnan(num(1, "theta_m_succ_deg_std")));
  EXPECT_DOUBLE_EQ(num(1, "theta_r_succ_deg_mean"), 26.0);  // the null is left out
  EXPECT_DOUBLE_EQ(num(1, "n_moved_first_mean"), 15.0);
  EXPECT_EQ(cell(1, "n_precursors_n"), "3");
  EXPECT_DOUBLE_EQ(num(1, "n_precursors_mean"), 2.0);
  EXPECT_NEAR(num(1, "n_precursors_std"), 2.0, 1e-14);
  EXPECT_NEAR(num(1, "n_precursors_ci95"), 4.302652729749464 * 2.0 / std::sqrt(3.0), 1e-11);
  EXPECT_NEAR(num(1, "n_avalanches_mean"), 4.0 / 3.0, 1e-15);
  EXPECT_EQ(cell(2, "tilt.rate"), "40.0");
  EXPECT_EQ(cell(2, "n_runs"), "3");
  EXPECT_EQ(cell(2, "n_done"), "1");
  EXPECT_EQ(cell(2, "n_failed"), "1");
  EXPECT_EQ(cell(2, "theta_m_deg_n"), "1");
  EXPECT_DOUBLE_EQ(num(2, "theta_m_deg_mean"), 31.0);
  EXPECT_EQ(cell(2, "theta_m_deg_std"), "nan");
  EXPECT_EQ(cell(2, "theta_m_deg_ci95"), "nan");
}

}  // namespace
}  // namespace tiltdem

namespace tiltdem {
namespace {

TEST(SweepRun, AChildThatCannotStartIsAFailureNotACrash) {
  const fs::path dir = std::filesystem::temp_directory_path() /
                       ("tiltdem_unit_sweep_spawn_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  SweepOptions o;
  o.config = kTiny;
  o.seeds = 2;
  o.out_dir = dir.string();
  o.exe = (dir / "no-such-tiltdem").string();
  std::FILE* err = std::tmpfile();
  ASSERT_NE(err, nullptr);
  o.err = err;
  EXPECT_EQ(run_sweep(o), 1);
  std::fclose(err);
  std::ifstream in(dir / "sweep.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  ASSERT_EQ(j["runs"].size(), 2u);
  for (const auto& r : j["runs"]) EXPECT_EQ(r["status"], "failed") << r.dump();
  EXPECT_TRUE(fs::is_regular_file(dir / "runs" / "seed-1" / "error.txt"));
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace tiltdem
