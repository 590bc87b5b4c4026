#include "cli/plot.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

extern char** environ;

namespace tiltdem {

namespace fs = std::filesystem;

namespace {
constexpr const char* kPython = "/usr/bin/python3";
}

std::string find_plot_script() {
  std::vector<fs::path> candidates;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec && !exe.empty()) {
    candidates.push_back(exe.parent_path() / ".." / "tools" / "tiltdem_plot.py");
    candidates.push_back(exe.parent_path() / ".." / "share" / "tiltdem" / "tools" /
                         "tiltdem_plot.py");
  }
  candidates.push_back(fs::path(TILTDEM_SOURCE_DIR) / "tools" / "tiltdem_plot.py");
  for (const auto& c : candidates)
    if (fs::is_regular_file(c, ec)) return fs::weakly_canonical(c, ec).string();
  return {};
}

int exec_plot(const std::vector<std::string>& args) {
  if (::access(kPython, X_OK) != 0) {
    std::fprintf(stderr,
                 "tiltdem plot: error: %s not found; the figures need Debian's Python 3 with "
                 "matplotlib and numpy. Fix: apt-get install python3 python3-matplotlib "
                 "python3-numpy\n",
                 kPython);
    return 2;
  }
  {
    // Probe the modules first so that a missing one gets a clear message.
    const char* probe[] = {kPython, "-c", "import matplotlib, numpy", nullptr};
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&fa, 2, "/dev/null", O_WRONLY, 0);
    pid_t pid = -1;
    int ws = 0;
    const int rc =
        posix_spawn(&pid, kPython, &fa, nullptr, const_cast<char* const*>(probe), environ);
    posix_spawn_file_actions_destroy(&fa);
    while (rc == 0 && ::waitpid(pid, &ws, 0) < 0 && errno == EINTR) {
    }
    if (rc != 0 || !WIFEXITED(ws) || WEXITSTATUS(ws) != 0) {
      std::fprintf(stderr,
                   "tiltdem plot: error: %s cannot import matplotlib and numpy. Fix: apt-get "
                   "install python3-matplotlib python3-numpy\n",
                   kPython);
      return 2;
    }
  }
  const std::string script = find_plot_script();
  if (script.empty()) {
    std::fprintf(stderr,
                 "tiltdem plot: error: tools/tiltdem_plot.py not found next to the executable "
                 "(../tools/) nor in the source tree %s/tools/. Fix: run tiltdem from its build "
                 "or install tree, or run /usr/bin/python3 tools/tiltdem_plot.py DIR yourself\n",
                 TILTDEM_SOURCE_DIR);
    return 2;
  }
  std::vector<std::string> store = {kPython, script};
  store.insert(store.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& s : store) argv.push_back(s.data());
  argv.push_back(nullptr);
  std::fflush(stdout);
  std::fflush(stderr);
  ::execv(kPython, argv.data());
  std::fprintf(stderr, "tiltdem plot: error: cannot run %s: %s\n", kPython, std::strerror(errno));
  return 2;
}

}  // namespace tiltdem
