#pragma once
// Running the tiltdem executable from tests: fork/exec with stdout and stderr captured to files
// (no pipe to fill up while a test polls), an exit code, and signals for interruption tests.
// Also a scratch directory per test and small file helpers.
#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace tiltdem::test {

namespace fs = std::filesystem;

/// Path of the built tiltdem binary (compile definition TILTDEM_EXE of every test target; inline
/// so that it is read in the test's own translation unit).
inline std::string tiltdem_exe() {
#ifdef TILTDEM_EXE
  return TILTDEM_EXE;
#else
  return "tiltdem";
#endif
}
/// A file under the source tree's tests/data/.
inline std::string test_data(const std::string& name) {
  return std::string(TILTDEM_SOURCE_DIR) + "/tests/data/" + name;
}

struct ProcessResult {
  int exit_code = -1;    // status of a normal exit; -1 when killed by a signal
  int term_signal = 0;   // the signal that killed it, 0 for a normal exit
  std::string out, err;  // everything written to stdout / stderr
  /// "exit 2" or "killed by signal 9", then stderr: for assertion messages.
  std::string describe() const;
};

/// A child process running `args` (args[0] is the program) in `cwd` with `env` added to the
/// environment (NAME=value); stdin is /dev/null, stdout/stderr go to files in `capture_dir`.
class Child {
 public:
  Child(std::vector<std::string> args, const fs::path& capture_dir, const fs::path& cwd = {},
        std::vector<std::string> env = {});
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;
  /// Kills (SIGKILL) and reaps the child if it is still running.
  ~Child();

  pid_t pid() const { return pid_; }
  /// True while the process has not exited (reaps it when it has).
  bool running();
  /// Sends a signal (the child must still be running).
  void signal(int sig);
  /// Waits for the exit (at most `timeout`, then SIGKILL) and returns the captured output.
  ProcessResult wait(std::chrono::seconds timeout = std::chrono::seconds(300));
  /// stderr written so far.
  std::string err_so_far() const;

 private:
  void reap(int status);
  pid_t pid_ = -1;
  bool done_ = false;
  int status_ = 0;
  fs::path out_path_, err_path_;
};

/// Runs `args` (args[0] is the program) in `cwd` and waits for it (at most 300 s).
ProcessResult run_process(std::vector<std::string> args, const fs::path& cwd = {},
                          std::vector<std::string> env = {});

/// Runs tiltdem with `args` (without the program name) in `cwd` and waits for it.
inline ProcessResult run_tiltdem(std::vector<std::string> args, const fs::path& cwd = {},
                                 std::vector<std::string> env = {}) {
  args.insert(args.begin(), tiltdem_exe());
  return run_process(std::move(args), cwd, std::move(env));
}

/// Polls `ready` every 5 ms until it is true (returns true) or `timeout` passes (false).
template <class Pred>
bool wait_until(Pred ready, std::chrono::milliseconds timeout) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < end) {
    if (ready()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return ready();
}

/// A fresh empty directory under the system temporary directory, removed by the destructor
/// unless keep() was called or (with keep_on_failure) the current test has failed, so that its
/// files can be inspected; the path is then printed.
class ScratchDir {
 public:
  explicit ScratchDir(const std::string& tag, bool keep_on_failure = true);
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  ~ScratchDir();
  const fs::path& path() const { return path_; }
  fs::path operator/(const std::string& name) const { return path_ / name; }
  void keep() { keep_ = true; }

 private:
  fs::path path_;
  bool keep_ = false;
  bool keep_on_failure_ = true;
};

/// The whole file as bytes ("" when it cannot be read).
std::string read_file(const fs::path& path);
bool file_exists_nonempty(const fs::path& path);
void write_file(const fs::path& path, const std::string& content);

}  // namespace tiltdem::test
