#include "support/subprocess.hpp"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

extern char** environ;

namespace tiltdem::test {

namespace {

std::atomic<int> g_capture_counter{0};

/// NAME of a NAME=value entry.
std::string env_name(const std::string& entry) {
  return entry.substr(0, entry.find('='));
}

}  // namespace

std::string ProcessResult::describe() const {
  std::ostringstream s;
  if (term_signal != 0)
    s << "killed by signal " << term_signal;
  else
    s << "exit " << exit_code;
  s << "; stderr:\n" << err;
  return s.str();
}

Child::Child(std::vector<std::string> args, const fs::path& capture_dir, const fs::path& cwd,
             std::vector<std::string> env) {
  if (args.empty()) throw std::invalid_argument("Child: no program");
  const int k = g_capture_counter++;
  out_path_ = capture_dir / ("proc" + std::to_string(k) + ".stdout");
  err_path_ = capture_dir / ("proc" + std::to_string(k) + ".stderr");
  // Everything the child needs is prepared before fork (only async-signal-safe calls after it).
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> envs;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string entry(*e);
    bool replaced = false;
    for (const auto& x : env) replaced = replaced || env_name(x) == env_name(entry);
    if (!replaced) envs.push_back(entry);
  }
  for (const auto& x : env) envs.push_back(x);
  std::vector<char*> envp;
  for (auto& e : envs) envp.push_back(e.data());
  envp.push_back(nullptr);
  const std::string out = out_path_.string(), err = err_path_.string(), dir = cwd.string();
  const int fd_out = ::open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  const int fd_err = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  const int fd_in = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  if (fd_out < 0 || fd_err < 0 || fd_in < 0)
    throw std::runtime_error("Child: cannot create capture files in " + capture_dir.string());
  pid_ = ::fork();
  if (pid_ < 0) throw std::runtime_error(std::string("fork: ") + std::strerror(errno));
  if (pid_ == 0) {
    if (!dir.empty() && ::chdir(dir.c_str()) != 0) ::_exit(126);
    ::dup2(fd_in, STDIN_FILENO);
    ::dup2(fd_out, STDOUT_FILENO);
    ::dup2(fd_err, STDERR_FILENO);
    ::execve(argv[0], argv.data(), envp.data());
    ::_exit(127);
  }
  ::close(fd_out);
  ::close(fd_err);
  ::close(fd_in);
}

Child::~Child() {
  if (!running()) return;
  ::kill(pid_, SIGKILL);
  int status = 0;
  ::waitpid(pid_, &status, 0);
}

void Child::reap(int status) {
  done_ = true;
  status_ = status;
}

bool Child::running() {
  if (done_) return false;
  int status = 0;
  const pid_t r = ::waitpid(pid_, &status, WNOHANG);
  if (r == pid_) reap(status);
  return !done_;
}

void Child::signal(int sig) {
  if (running()) ::kill(pid_, sig);
}

ProcessResult Child::wait(std::chrono::seconds timeout) {
  if (!wait_until([&] { return !running(); }, timeout)) {
    ::kill(pid_, SIGKILL);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    reap(status);
    ADD_FAILURE() << "process " << pid_ << " still running after " << timeout.count()
                  << " s: killed";
  }
  ProcessResult r;
  if (WIFEXITED(status_)) {
    r.exit_code = WEXITSTATUS(status_);
  } else if (WIFSIGNALED(status_)) {
    r.term_signal = WTERMSIG(status_);
  }
  r.out = read_file(out_path_);
  r.err = read_file(err_path_);
  return r;
}

std::string Child::err_so_far() const {
  return read_file(err_path_);
}

ProcessResult run_process(std::vector<std::string> args, const fs::path& cwd,
                          std::vector<std::string> env) {
  ScratchDir capture("capture", false);
  Child c(std::move(args), capture.path(), cwd, std::move(env));
  return c.wait();
}

ScratchDir::ScratchDir(const std::string& tag, bool keep_on_failure)
    : keep_on_failure_(keep_on_failure) {
  std::string templ = (fs::temp_directory_path() / ("tiltdem-" + tag + "-XXXXXX")).string();
  if (::mkdtemp(templ.data()) == nullptr)
    throw std::runtime_error("mkdtemp " + templ + ": " + std::strerror(errno));
  path_ = templ;
}

ScratchDir::~ScratchDir() {
  if (keep_ || (keep_on_failure_ && ::testing::Test::HasFailure())) {
    std::fprintf(stderr, "[scratch] kept %s\n", path_.string().c_str());
    return;
  }
  std::error_code ec;
  fs::remove_all(path_, ec);
}

std::string read_file(const fs::path& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return {};
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

bool file_exists_nonempty(const fs::path& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec) && fs::file_size(path, ec) > 0;
}

void write_file(const fs::path& path, const std::string& content) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f << content;
  if (!f) throw std::runtime_error("cannot write " + path.string());
}

}  // namespace tiltdem::test
