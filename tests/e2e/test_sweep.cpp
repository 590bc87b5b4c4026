// End to end: `tiltdem sweep` (interrupt, resume, skip, failure record, summary.csv) and
// `tiltdem plot` on a sweep and on a single run, with the real executable (TILTDEM_EXE) on the
// tiny configuration tests/data/tiny.toml (a few seconds per run in Release).
#include <fcntl.h>
#include <gtest/gtest.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

const std::string kExe = TILTDEM_EXE;
const fs::path kSource = TILTDEM_SOURCE_DIR;
const std::string kTiny = (kSource / "tests" / "data" / "tiny.toml").string();

fs::path work_dir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("tiltdem_e2e_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

/// Starts argv with stdout and stderr appended to `log`; returns the pid.
pid_t start(const std::vector<std::string>& argv, const fs::path& log) {
  std::vector<std::string> store = argv;
  std::vector<char*> args;
  for (auto& a : store) args.push_back(a.data());
  args.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, args[0], &fa, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  EXPECT_EQ(rc, 0) << "cannot start " << argv[0];
  return rc == 0 ? pid : -1;
}

/// The exit code (128 + signal for a signal) of a child.
int wait_for(pid_t pid) {
  int ws = 0;
  while (::waitpid(pid, &ws, 0) < 0)
    if (errno != EINTR) return -1;
  if (WIFEXITED(ws)) return WEXITSTATUS(ws);
  if (WIFSIGNALED(ws)) return 128 + WTERMSIG(ws);
  return -1;
}

int run(const std::vector<std::string>& argv, const fs::path& log) {
  const pid_t pid = start(argv, log);
  return pid > 0 ? wait_for(pid) : -1;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

nlohmann::json read_json(const fs::path& p) {
  try {
    return nlohmann::json::parse(read_text(p));
  } catch (const nlohmann::json::exception&) {
    return nullptr;
  }
}

std::vector<std::string> split(const std::string& line, char sep) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : line) {
    if (c == sep) {
      out.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(cur);
  return out;
}

/// A CSV file without quoted fields: header, then rows as {column: text}.
std::vector<std::map<std::string, std::string>> read_csv(const fs::path& p,
                                                         std::vector<std::string>* header) {
  std::istringstream in(read_text(p));
  std::string line;
  std::getline(in, line);
  *header = split(line, ',');
  std::vector<std::map<std::string, std::string>> rows;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    const auto cells = split(line, ',');
    EXPECT_EQ(cells.size(), header->size()) << line;
    std::map<std::string, std::string> row;
    for (std::size_t i = 0; i < cells.size() && i < header->size(); ++i)
      row[(*header)[i]] = cells[i];
    rows.push_back(std::move(row));
  }
  return rows;
}

double parse_number(const std::string& s) {
  if (s == "nan") return std::nan("");
  return std::stod(s);
}

/// A valid PNG of at least 400 x 300 pixels: signature, IHDR first, IEND last.
void expect_png(const fs::path& p) {
  ASSERT_TRUE(fs::is_regular_file(p)) << p;
  const std::string b = read_text(p);
  ASSERT_GE(b.size(), 57u) << p;
  EXPECT_EQ(b.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << p;
  EXPECT_EQ(b.substr(12, 4), "IHDR") << p;
  const auto be32 = [&](std::size_t at) {
    std::uint32_t v = 0;
    for (std::size_t k = 0; k < 4; ++k) v = (v << 8) | static_cast<unsigned char>(b[at + k]);
    return v;
  };
  EXPECT_GE(be32(16), 400u) << p;
  EXPECT_GE(be32(20), 300u) << p;
  EXPECT_EQ(b.substr(b.size() - 8, 4), "IEND") << p;
}

bool check_plot_outputs(const fs::path& dir, const fs::path& log) {
  return run({"/usr/bin/python3", (kSource / "tools" / "check_plot_outputs.py").string(),
              dir.string(), "--quiet"},
             log) == 0;
}

// Independent of src/experiment/sweep.cpp: the statistics as docs/studies.md defines them.
double number(const nlohmann::json& j, const char* key) {
  if (!j.is_object() || !j.contains(key) || !j[key].is_number()) return std::nan("");
  return j[key].get<double>();
}

double statistic(const nlohmann::json& s, const std::string& name) {
  const nlohmann::json& av = s["avalanches"];
  if (name == "theta_m_deg" || name == "theta_r_deg" || name == "delta_theta_deg" ||
      name == "n_ejected" || name == "n_precursors" || name == "n_avalanches")
    return number(s, name.c_str());
  if (name == "n_moved_first") return av.empty() ? std::nan("") : number(av[0], "n_moved");
  const char* key = name == "theta_m_succ_deg" ? "theta_m_deg" : "theta_r_deg";
  double sum = 0;
  int n = 0;
  for (std::size_t k = 1; k < av.size(); ++k)
    if (!std::isnan(number(av[k], key))) sum += number(av[k], key), ++n;
  return n ? sum / n : std::nan("");
}

const std::vector<std::string> kStats = {"theta_m_deg",      "theta_r_deg",      "delta_theta_deg",
                                         "theta_m_succ_deg", "theta_r_succ_deg", "n_moved_first",
                                         "n_ejected",        "n_precursors",     "n_avalanches"};

void expect_close(double got, double want, const std::string& what) {
  if (std::isnan(want)) {
    EXPECT_TRUE(std::isnan(got)) << what << ": " << got << ", expected nan";
    return;
  }
  EXPECT_NEAR(got, want, 1e-9 * std::max(1.0, std::abs(want))) << what;
}

std::vector<std::string> sweep_cmd(const fs::path& dir, int jobs) {
  return {kExe,
          "sweep",
          kTiny,
          "--vary",
          "tilt.rate=30,40",
          "--seeds",
          "2",
          "-j",
          std::to_string(jobs),
          "-o",
          dir.string()};
}

std::map<std::string, std::string> statuses(const nlohmann::json& sweep) {
  std::map<std::string, std::string> s;
  if (sweep.is_object() && sweep["runs"].is_array())
    for (const auto& r : sweep["runs"]) s[r["name"].get<std::string>()] = r["status"];
  return s;
}

TEST(Sweep, InterruptResumeSkipSummaryAndPlots) {
  const fs::path w = work_dir("sweep");
  const fs::path dir = w / "study";
  const fs::path log = w / "log.txt";

  // 1. Start with one job at a time, interrupt once the first run has finished.
  const pid_t pid = start(sweep_cmd(dir, 1), log);
  ASSERT_GT(pid, 0);
  const auto t0 = Clock::now();
  bool one_done = false;
  while (!one_done && Clock::now() - t0 < std::chrono::seconds(120)) {
    for (const auto& [name, st] : statuses(read_json(dir / "sweep.json")))
      one_done = one_done || st == "done";
    if (!one_done) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(one_done) << "no run finished in 120 s\n" << read_text(log);
  // A second sweep in the same directory is refused while the first runs.
  EXPECT_EQ(run(sweep_cmd(dir, 1), w / "second.txt"), 2);
  EXPECT_NE(read_text(w / "second.txt").find("another `tiltdem sweep` is running"),
            std::string::npos)
      << read_text(w / "second.txt");
  ASSERT_EQ(::kill(pid, SIGINT), 0);
  ASSERT_EQ(wait_for(pid), 130) << read_text(log);

  nlohmann::json sweep = read_json(dir / "sweep.json");
  ASSERT_TRUE(sweep.is_object());
  EXPECT_EQ(sweep["seeds"], 2);
  ASSERT_EQ(sweep["vary"]["tilt.rate"], nlohmann::json::parse("[30.0, 40.0]"));
  auto st = statuses(sweep);
  ASSERT_EQ(st.size(), 4u);
  std::map<std::string, fs::file_time_type> done_mtime;
  std::set<std::string> interrupted;
  for (const auto& [name, s] : st) {
    EXPECT_NE(s, "failed") << name << "\n" << read_text(log);
    EXPECT_NE(s, "running") << name;
    if (s == "done") done_mtime[name] = fs::last_write_time(dir / "runs" / name / "summary.json");
    if (s == "interrupted") {
      interrupted.insert(name);
      EXPECT_TRUE(fs::exists(dir / "runs" / name / "checkpoints" / "checkpoint.h5")) << name;
    }
  }
  ASSERT_GE(done_mtime.size(), 1u);
  ASSERT_LT(done_mtime.size(), 4u) << "the interrupt came after the last run";

  // 2. The same command again (two jobs): the finished runs are skipped, the others done.
  ASSERT_EQ(run(sweep_cmd(dir, 2), log), 0) << read_text(log);
  sweep = read_json(dir / "sweep.json");
  st = statuses(sweep);
  for (const auto& [name, s] : st) EXPECT_EQ(s, "done") << name << "\n" << read_text(log);
  for (const auto& [name, t] : done_mtime)
    EXPECT_EQ(fs::last_write_time(dir / "runs" / name / "summary.json"), t)
        << name << " was run again";
  for (const auto& name : interrupted)
    EXPECT_NE(read_text(dir / "runs" / name / "log.txt").find("resume: from"), std::string::npos)
        << name << " was not resumed from its checkpoint";
  // One packing per seed, shared by both tilt rates.
  std::set<std::string> packings;
  for (const auto& e : fs::directory_iterator(dir / "packings"))
    packings.insert(e.path().filename().string());
  EXPECT_EQ(packings, (std::set<std::string>{"seed-1.h5", "seed-2.h5"}));
  for (const auto& r : sweep["runs"])
    EXPECT_EQ(r["packing"], "packings/seed-" + std::to_string(r["seed"].get<int>()) + ".h5");

  // 3. summary.csv against the runs' summary.json, recomputed here.
  std::vector<std::string> header;
  const auto rows = read_csv(dir / "summary.csv", &header);
  ASSERT_EQ(rows.size(), 2u);
  ASSERT_FALSE(header.empty());
  EXPECT_EQ(header[0], "tilt.rate");
  for (const auto& name : kStats)
    for (const char* suffix : {"_mean", "_std", "_ci95", "_n"})
      EXPECT_NE(std::find(header.begin(), header.end(), name + suffix), header.end())
          << name + suffix;
  const double t975_df1 = 12.706204736174705;  // Student t, 0.975 quantile, 1 degree of freedom
  const std::vector<std::string> rates = {"30.0", "40.0"};
  bool some_value = false;
  for (std::size_t c = 0; c < 2; ++c) {
    const auto& row = rows[c];
    EXPECT_EQ(row.at("tilt.rate"), rates[c]);
    EXPECT_EQ(row.at("n_runs"), "2");
    EXPECT_EQ(row.at("n_done"), "2");
    EXPECT_EQ(row.at("n_failed"), "0");
    std::vector<nlohmann::json> sums;
    for (int seed : {1, 2}) {
      const fs::path p = dir / "runs" /
                         ("tilt.rate-" + rates[c] + "__seed-" + std::to_string(seed)) /
                         "summary.json";
      sums.push_back(read_json(p));
      ASSERT_TRUE(sums.back().is_object()) << p;
      EXPECT_EQ(sums.back()["complete"], true) << p;
    }
    for (const auto& name : kStats) {
      std::vector<double> x;
      for (const auto& s : sums)
        if (!std::isnan(statistic(s, name))) x.push_back(statistic(s, name));
      const std::string what = name + " at tilt.rate " + rates[c];
      EXPECT_EQ(row.at(name + "_n"), std::to_string(x.size())) << what;
      const double mean = x.empty() ? std::nan("") : (x.size() == 1 ? x[0] : (x[0] + x[1]) / 2);
      const double sd = x.size() == 2 ? std::abs(x[0] - x[1]) / std::sqrt(2.0) : std::nan("");
      const double ci = x.size() == 2 ? t975_df1 * sd / std::sqrt(2.0) : std::nan("");
      expect_close(parse_number(row.at(name + "_mean")), mean, what + " mean");
      expect_close(parse_number(row.at(name + "_std")), sd, what + " std");
      expect_close(parse_number(row.at(name + "_ci95")), ci, what + " ci95");
      some_value = some_value || !x.empty();
    }
  }
  EXPECT_TRUE(some_value);

  // 4. A third time: nothing to do, nothing rewritten.
  std::map<std::string, fs::file_time_type> all_mtime;
  for (const auto& [name, s] : st)
    all_mtime[name] = fs::last_write_time(dir / "runs" / name / "summary.json");
  ASSERT_EQ(run(sweep_cmd(dir, 2), log), 0) << read_text(log);
  for (const auto& [name, t] : all_mtime)
    EXPECT_EQ(fs::last_write_time(dir / "runs" / name / "summary.json"), t) << name;

  // 5. Figures of the sweep.
  ASSERT_EQ(run({kExe, "plot", dir.string()}, log), 0) << read_text(log);
  std::vector<std::string> want = {"sweep_slope_vs_tilt", "sweep_kinetic_energy_vs_tilt",
                                   "sweep_displacement_vs_tilt", "sweep_active_contacts_vs_tilt"};
  bool any_avalanche = false, any_theta = false;
  for (const auto& [name, s] : st) {
    const auto j = read_json(dir / "runs" / name / "summary.json");
    any_avalanche = any_avalanche || !j["avalanches"].empty();
    any_theta = any_theta || j["theta_m_deg"].is_number();
  }
  if (any_avalanche) want.push_back("sweep_successive_avalanches");
  if (any_theta) want.push_back("angles_vs_tilt_rate");
  for (const auto& stem : want) {
    expect_png(dir / "figures" / (stem + ".png"));
    EXPECT_TRUE(fs::is_regular_file(dir / "figures" / (stem + ".csv"))) << stem;
  }
  EXPECT_TRUE(check_plot_outputs(dir, log)) << read_text(log);

  // 6. Figures of a single run (one of the sweep's run directories).
  const fs::path one = dir / "runs" / "tilt.rate-30.0__seed-1";
  ASSERT_EQ(run({kExe, "plot", one.string()}, log), 0) << read_text(log);
  std::vector<std::string> run_figs = {"slope_vs_tilt",           "dbeta_velocity_vs_tilt",
                                       "kinetic_energy_vs_tilt",  "displacement_vs_tilt",
                                       "active_contacts_vs_tilt", "velocity_classes_vs_tilt",
                                       "overview_vs_tilt",        "snapshot_velocity_classes"};
  if (!read_json(one / "summary.json")["avalanches"].empty())
    run_figs.push_back("successive_avalanches");
  for (const auto& stem : run_figs) {
    expect_png(one / "figures" / (stem + ".png"));
    EXPECT_TRUE(fs::is_regular_file(one / "figures" / (stem + ".csv"))) << stem;
  }
  EXPECT_TRUE(check_plot_outputs(one, log)) << read_text(log);
  EXPECT_TRUE(check_plot_outputs(dir, log)) << read_text(log);  // now with the run's figures

  if (!::testing::Test::HasFailure()) fs::remove_all(w);
}

TEST(Sweep, FailedRunIsRecordedAndDoesNotStopTheOthers) {
  const fs::path w = work_dir("sweep_fail");
  const fs::path dir = w / "study";
  const fs::path log = w / "log.txt";
  // kappa = 20 is far too soft: that run stops as unstable (or its packing fails); the other
  // finishes.
  ASSERT_EQ(run({kExe, "sweep", kTiny, "--vary", "contact.kappa=20,5000", "-j", "2", "-o",
                 dir.string(), "--set", "tilt.end_angle=23"},
                log),
            1)
      << read_text(log);
  const auto st = statuses(read_json(dir / "sweep.json"));
  EXPECT_EQ(st.at("contact.kappa-20.0__seed-1"), "failed");
  EXPECT_EQ(st.at("contact.kappa-5000.0__seed-1"), "done") << read_text(log);
  const std::string err = read_text(dir / "runs" / "contact.kappa-20.0__seed-1" / "error.txt");
  EXPECT_NE(err.find("failed"), std::string::npos) << err;
  EXPECT_GT(err.size(), 100u) << err;  // with the tail of the run's output
  std::vector<std::string> header;
  const auto rows = read_csv(dir / "summary.csv", &header);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].at("contact.kappa"), "20.0");
  EXPECT_EQ(rows[0].at("n_failed"), "1");
  EXPECT_EQ(rows[0].at("n_done"), "0");
  EXPECT_EQ(rows[0].at("n_avalanches_n"), "0");
  EXPECT_EQ(rows[0].at("n_avalanches_mean"), "nan");
  EXPECT_EQ(rows[1].at("n_done"), "1");
  EXPECT_EQ(rows[1].at("n_avalanches_n"), "1");
  EXPECT_EQ(rows[1].at("n_avalanches_std"), "nan");  // one sample: no spread
  if (!::testing::Test::HasFailure()) fs::remove_all(w);
}

TEST(Sweep, BadInputIsRefusedBeforeAnythingRuns) {
  const fs::path w = work_dir("sweep_bad");
  const fs::path log = w / "log.txt";
  const auto refused = [&](std::vector<std::string> extra, const fs::path& out) {
    std::vector<std::string> argv = {kExe, "sweep", kTiny, "-o", out.string()};
    argv.insert(argv.end(), extra.begin(), extra.end());
    return run(argv, log);
  };
  EXPECT_EQ(refused({"--vary", "contact.kapa=1e4,2e4"}, w / "a"), 2);
  EXPECT_EQ(refused({"--vary", "contact.restitution=0.5,2"}, w / "a"), 2);
  EXPECT_EQ(refused({"--vary", "run.seed=1,2"}, w / "a"), 2);
  EXPECT_EQ(refused({"--vary", "tilt.rate=30,30"}, w / "a"), 2);
  EXPECT_EQ(refused({"--vary", "tilt.rate=30,40", "--set", "tilt.rate=10"}, w / "a"), 2);
  EXPECT_EQ(refused({"--vary", "tilt.rate=30", "--seeds", "0"}, w / "a"), 2);
  EXPECT_FALSE(fs::exists(w / "a"));
  // A non-empty directory that is not a sweep is left alone.
  fs::create_directories(w / "b");
  std::ofstream(w / "b" / "notes.txt") << "mine\n";
  EXPECT_EQ(refused({"--vary", "tilt.rate=30"}, w / "b"), 2);
  EXPECT_EQ(read_text(w / "b" / "notes.txt"), "mine\n");
  const std::string out = read_text(log);
  EXPECT_NE(out.find("did you mean 'contact.kappa'"), std::string::npos) << out;
  EXPECT_NE(out.find("--seeds"), std::string::npos) << out;
  // `tiltdem plot` on something that is neither a run nor a sweep.
  EXPECT_EQ(run({kExe, "plot", (w / "nothing").string()}, log), 2);
  if (!::testing::Test::HasFailure()) fs::remove_all(w);
}

}  // namespace
