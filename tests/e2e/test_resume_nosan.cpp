// End to end: interrupted runs resume to the result of an uninterrupted one, byte for byte
// (SPEC §6, §8). Real signals are sent to a running `tiltdem run` of tests/data/e2e.toml:
//  - SIGINT in the middle of the tilt (once the snapshot at 24 deg is written), exit 130;
//  - SIGINT while settling (once the settle progress line is printed), exit 130;
//  - SIGTERM twice (the tilt, then the resumed run), exit 143, resumed from DIR/config.toml;
//  - SIGKILL while settling, resumed from the last periodic checkpoint;
//  - at an exact step in the middle of the first avalanche, through the program's test hook
//    TILTDEM_TEST_INTERRUPT_AT_STEP (as a SIGINT).
// The final timeseries.csv, events.csv, summary.json, snapshots and config.toml are compared with
// those of an uninterrupted run. Whole runs of a few seconds each: label nosan.
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "io/h5file.hpp"
#include "support/subprocess.hpp"

using namespace tiltdem;
using namespace tiltdem::test;
using namespace std::chrono_literals;

namespace {

const std::string kConfig = test_data("e2e.toml");
constexpr double kStart = 20.0, kEnd = 34.0;  // tilt angles of e2e.toml

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

#define EXPECT_CONTAINS(text, part) \
  EXPECT_TRUE(contains(text, part)) << "expected \"" << (part) << "\" in:\n" << (text)

/// The file's bytes; config.toml without its "# sources:" comment (it names where the values were
/// read from, which a resume from DIR/config.toml changes).
std::string result_bytes(const fs::path& dir, const std::string& name) {
  const std::string text = read_file(dir / name);
  if (name != "config.toml") return text;
  std::istringstream in(text);
  std::string line, kept;
  while (std::getline(in, line))
    if (line.rfind("# sources:", 0) != 0) kept += line + "\n";
  return kept;
}

/// Every result file of `ref` (snapshots included) is present in `dir` with the same bytes.
void expect_same_results(const fs::path& ref, const fs::path& dir) {
  std::vector<std::string> files = {"timeseries.csv", "events.csv", "summary.json",
                                    "snapshots.pvd",  "walls.vtp",  "config.toml"};
  std::size_t snaps = 0;
  for (const auto& e : fs::directory_iterator(ref / "snapshots")) {
    files.push_back("snapshots/" + e.path().filename().string());
    ++snaps;
  }
  std::size_t snaps_dir = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir / "snapshots")) ++snaps_dir;
  EXPECT_EQ(snaps, snaps_dir) << "snapshot count";
  for (const auto& f : files) {
    ASSERT_TRUE(file_exists_nonempty(dir / f)) << dir / f;
    EXPECT_TRUE(result_bytes(ref, f) == result_bytes(dir, f))
        << f << " of the resumed run differs from the uninterrupted one";
  }
}

/// The uninterrupted run.
fs::path reference_run(const ScratchDir& scratch) {
  const fs::path ref = scratch / "reference";
  const ProcessResult r = run_tiltdem({"run", kConfig, "-o", ref.string()});
  EXPECT_EQ(r.exit_code, 0) << r.describe();
  return ref;
}

struct Checkpoint {
  std::int64_t phase = 0;  // 1 settle, 2 tilt, 3 done
  double alpha = 0;
  std::int64_t step = 0;
};
Checkpoint read_checkpoint(const fs::path& dir) {
  const StateData d = read_state_file(dir / "checkpoints" / "checkpoint.h5", StateKind::checkpoint);
  return {d.attribute<std::int64_t>("/protocol/phase"), d.attribute<double>("/protocol/alpha"),
          d.attribute<std::int64_t>("/engine/step")};
}

/// Starts `tiltdem args`, waits until `ready()` (while it runs), sends `sig` and waits for the
/// exit. Fails the test if the run ends before it is ready.
template <class Ready>
ProcessResult interrupt(const ScratchDir& scratch, std::vector<std::string> args, Ready ready,
                        int sig) {
  args.insert(args.begin(), tiltdem_exe());
  Child child(args, scratch.path());
  const bool was_ready = wait_until([&] { return !child.running() || ready(child); }, 300s);
  EXPECT_TRUE(was_ready && child.running())
      << "the run ended (or hung) before it could be interrupted:\n"
      << child.err_so_far();
  child.signal(sig);
  return child.wait();
}

/// Interrupted in the tilt: the second snapshot is written at alpha = 24 deg (e2e.toml sets
/// output.snapshot_angle_interval = 4 from the start angle 20), 10 of the tilt's 14 degrees before
/// its end, or earlier at an event. A mark in simulated angle, not in wall clock: the periodic
/// checkpoint (1 s of wall clock after the start) came within 0.5 deg of the end on a fast CI
/// machine.
auto tilt_under_way(const fs::path& out) {
  return [out](Child&) { return fs::exists(out / "snapshots" / "snap_00001.vtp"); };
}

}  // namespace

TEST(Resume, sigint_in_the_tilt_then_resume_gives_the_uninterrupted_result) {
  ScratchDir scratch("resume");
  const fs::path ref = reference_run(scratch);
  const fs::path out = scratch / "run";

  const ProcessResult r =
      interrupt(scratch, {"run", kConfig, "-o", out.string()}, tilt_under_way(out), SIGINT);
  ASSERT_EQ(r.exit_code, 130) << r.describe();
  EXPECT_CONTAINS(r.err, "interrupted");
  EXPECT_CONTAINS(r.err, "--resume");
  const Checkpoint c = read_checkpoint(out);
  EXPECT_EQ(c.phase, 2);
  EXPECT_GT(c.alpha, kStart);
  EXPECT_LT(c.alpha, kEnd);
  std::printf("[measured] SIGINT at alpha = %.3f deg (step %lld)\n", c.alpha,
              static_cast<long long>(c.step));
  // The partial outputs say they are partial.
  const nlohmann::json partial = nlohmann::json::parse(read_file(out / "summary.json"));
  EXPECT_EQ(partial.at("complete"), false);
  EXPECT_TRUE(read_file(out / "timeseries.csv") != read_file(ref / "timeseries.csv"));

  // Resuming with another configuration is refused and changes nothing.
  const std::string ckpt_bytes = read_file(out / "checkpoints" / "checkpoint.h5");
  const ProcessResult other = run_tiltdem(
      {"run", kConfig, "-o", out.string(), "--resume", "--set", "contact.friction=0.3"});
  EXPECT_EQ(other.exit_code, 2) << other.describe();
  EXPECT_CONTAINS(other.err, "differs");
  EXPECT_TRUE(read_file(out / "checkpoints" / "checkpoint.h5") == ckpt_bytes);

  const ProcessResult resumed = run_tiltdem({"run", kConfig, "-o", out.string(), "--resume"});
  ASSERT_EQ(resumed.exit_code, 0) << resumed.describe();
  expect_same_results(ref, out);
  // Nothing is lost: the log keeps the interrupted session and says where it resumed.
  const std::string log = read_file(out / "log.txt");
  EXPECT_CONTAINS(log, "deposit: 300 spheres");
  EXPECT_CONTAINS(log, "settle:");
  EXPECT_CONTAINS(log, "resume: from");
  EXPECT_CONTAINS(log, "done in");
}

TEST(Resume, sigint_while_settling_then_resume_gives_the_uninterrupted_result) {
  ScratchDir scratch("resume");
  const fs::path ref = reference_run(scratch);
  const fs::path out = scratch / "run";

  // The settle progress line is printed at its first rest check (200 steps of ~19 000).
  const ProcessResult r = interrupt(
      scratch, {"run", kConfig, "-o", out.string()},
      [](Child& c) { return contains(c.err_so_far(), "settle ["); }, SIGINT);
  ASSERT_EQ(r.exit_code, 130) << r.describe();
  const Checkpoint c = read_checkpoint(out);
  EXPECT_EQ(c.phase, 1);
  std::printf("[measured] SIGINT while settling at step %lld\n", static_cast<long long>(c.step));
  EXPECT_FALSE(fs::exists(out / "summary.json"));  // no results yet, so none that look complete

  const ProcessResult resumed = run_tiltdem({"run", kConfig, "-o", out.string(), "--resume"});
  ASSERT_EQ(resumed.exit_code, 0) << resumed.describe();
  expect_same_results(ref, out);
  EXPECT_CONTAINS(read_file(out / "log.txt"), "deposit: 300 spheres");
}

// Killed (SIGKILL: no chance to write anything) while settling, after a periodic checkpoint: the
// run resumes from that checkpoint to the uninterrupted result. Settling is a long phase of a
// paper-scale run (tens of minutes), so it checkpoints on the wall-clock interval too.
TEST(Resume, killed_while_settling_resumes_from_the_periodic_checkpoint) {
  ScratchDir scratch("resume");
  const std::vector<std::string> often = {"--set", "output.checkpoint_interval=0.01"};
  auto args = [&](const fs::path& out) {
    std::vector<std::string> a = {"run", kConfig, "-o", out.string()};
    a.insert(a.end(), often.begin(), often.end());
    return a;
  };
  const fs::path ref = scratch / "reference";
  const ProcessResult r0 = run_tiltdem(args(ref));
  ASSERT_EQ(r0.exit_code, 0) << r0.describe();

  const fs::path out = scratch / "run";
  const fs::path cp = out / "checkpoints" / "checkpoint.h5";
  const ProcessResult r = interrupt(
      scratch, args(out), [&](Child&) { return fs::exists(cp) && read_checkpoint(out).phase == 1; },
      SIGKILL);
  EXPECT_EQ(r.term_signal, SIGKILL) << r.describe();
  const Checkpoint c = read_checkpoint(out);
  ASSERT_EQ(c.phase, 1);
  std::printf("[measured] killed while settling, last checkpoint at step %lld\n",
              static_cast<long long>(c.step));

  std::vector<std::string> resume = args(out);
  resume.push_back("--resume");
  const ProcessResult resumed = run_tiltdem(resume);
  ASSERT_EQ(resumed.exit_code, 0) << resumed.describe();
  expect_same_results(ref, out);
}

TEST(Resume, sigterm_twice_then_resume_from_config_toml_gives_the_uninterrupted_result) {
  ScratchDir scratch("resume");
  const fs::path ref = reference_run(scratch);
  const fs::path out = scratch / "run";
  const std::string resolved = (out / "config.toml").string();

  const ProcessResult first =
      interrupt(scratch, {"run", kConfig, "-o", out.string()}, tilt_under_way(out), SIGTERM);
  ASSERT_EQ(first.exit_code, 143) << first.describe();
  const Checkpoint c1 = read_checkpoint(out);
  EXPECT_EQ(c1.phase, 2);

  // Resumed from the run's own resolved configuration and interrupted again. The resumed run is
  // too short to catch with a real signal on an idle machine: the test hook delivers the second
  // SIGTERM halfway through the remaining tilt (on a fast machine the first signal can arrive
  // within a few thousand steps of the end, so no fixed offset is safe).
  // (The program checks for interrupts every 256 steps: the remaining tilt must hold two such
  // checks for one to lie between the midpoint and the end.)
  const std::int64_t last_step = read_checkpoint(ref).step;
  ASSERT_GE(last_step - c1.step, 2 * 256) << "the first SIGTERM left too little tilt to interrupt";
  const std::int64_t second_at = c1.step + (last_step - c1.step) / 2;
  const ProcessResult second =
      run_tiltdem({"run", resolved, "-o", out.string(), "--resume"}, {},
                  {"TILTDEM_TEST_INTERRUPT_AT_STEP=" + std::to_string(second_at),
                   "TILTDEM_TEST_INTERRUPT_SIGNAL=" + std::to_string(SIGTERM)});
  ASSERT_EQ(second.exit_code, 143) << second.describe();
  const Checkpoint c2 = read_checkpoint(out);
  EXPECT_EQ(c2.phase, 2);
  EXPECT_GT(c2.step, c1.step);
  EXPECT_LT(c2.alpha, kEnd);
  std::printf("[measured] SIGTERM at alpha = %.3f and %.3f deg\n", c1.alpha, c2.alpha);

  const ProcessResult resumed = run_tiltdem({"run", resolved, "-o", out.string(), "--resume"});
  ASSERT_EQ(resumed.exit_code, 0) << resumed.describe();
  expect_same_results(ref, out);
}

// Interrupted at an exact step in the middle of the first avalanche (the program's test hook
// TILTDEM_TEST_INTERRUPT_AT_STEP acts as a SIGINT there): the detector's state in the middle of
// an event goes through the checkpoint.
TEST(Resume, interrupted_during_an_avalanche_resumes_to_the_same_events) {
  ScratchDir scratch("resume");
  const fs::path ref = reference_run(scratch);
  const nlohmann::json s = nlohmann::json::parse(read_file(ref / "summary.json"));
  ASSERT_GE(s.at("avalanches").size(), 1u) << "the reference run has no avalanche";
  const double onset = s.at("avalanches")[0].at("alpha_onset_deg").get<double>();
  const double stop = s.at("avalanches")[0].at("alpha_stop_deg").get<double>();
  const double alpha_cut = onset + 0.25 * (stop - onset);
  const StateData d = read_state_file(ref / "checkpoints" / "checkpoint.h5", StateKind::checkpoint);
  const double dt_s = d.attribute<double>("/engine/dt") * d.attribute<double>("/units/time");
  const auto settle_steps = s.at("packing").at("settle_steps").get<std::int64_t>();
  const auto step = settle_steps + static_cast<std::int64_t>((alpha_cut - kStart) / (20.0 * dt_s));

  const fs::path out = scratch / "run";
  const ProcessResult r = run_tiltdem({"run", kConfig, "-o", out.string()}, {},
                                      {"TILTDEM_TEST_INTERRUPT_AT_STEP=" + std::to_string(step)});
  ASSERT_EQ(r.exit_code, 130) << r.describe();
  const Checkpoint c = read_checkpoint(out);
  EXPECT_EQ(c.phase, 2);
  EXPECT_GT(c.alpha, onset);
  EXPECT_LT(c.alpha, stop);
  const StateData cd =
      read_state_file(out / "checkpoints" / "checkpoint.h5", StateKind::checkpoint);
  EXPECT_EQ(cd.attribute<std::int64_t>("/protocol/was_running"), 1);  // mid-avalanche
  std::printf("[measured] interrupted at alpha = %.3f deg (avalanche %.3f -> %.3f deg)\n", c.alpha,
              onset, stop);

  const ProcessResult resumed = run_tiltdem({"run", kConfig, "-o", out.string(), "--resume"});
  ASSERT_EQ(resumed.exit_code, 0) << resumed.describe();
  expect_same_results(ref, out);
}

TEST(Resume, finished_or_never_started_runs_resume_to_the_same_result) {
  ScratchDir scratch("resume");
  const std::vector<std::string> quick = {"--set", "prepare.max_settle_time=0.02", "--set",
                                          "tilt.end_angle=22"};
  auto run = [&](const fs::path& out, bool resume) {
    std::vector<std::string> args = {"run", kConfig, "-o", out.string()};
    args.insert(args.end(), quick.begin(), quick.end());
    if (resume) args.push_back("--resume");
    return run_tiltdem(args);
  };
  const fs::path ref = scratch / "reference";
  ASSERT_EQ(run(ref, false).exit_code, 0);

  // --resume of a directory without a checkpoint starts from the beginning.
  const fs::path fresh = scratch / "fresh";
  const ProcessResult f = run(fresh, true);
  ASSERT_EQ(f.exit_code, 0) << f.describe();
  EXPECT_CONTAINS(read_file(fresh / "log.txt"), "no checkpoint yet");
  expect_same_results(ref, fresh);

  // --resume of a finished run rewrites the same results.
  const ProcessResult again = run(ref, true);
  ASSERT_EQ(again.exit_code, 0) << again.describe();
  expect_same_results(fresh, ref);
}
