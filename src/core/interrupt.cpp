#include "core/interrupt.hpp"

#include <signal.h>

#include <atomic>
#include <csignal>

namespace tiltdem {

namespace {
std::atomic<int> g_signal{0};
extern "C" void on_signal(int sig) {
  g_signal.store(sig);
}
}  // namespace

void install_interrupt_handlers() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  // A parent (`tiltdem sweep`) starts its children with these signals blocked, so that one
  // arriving before the handlers are in place waits instead of killing the process; it is
  // delivered to the handler here.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  sigprocmask(SIG_UNBLOCK, &set, nullptr);
}
bool interrupt_requested() {
  return g_signal.load() != 0;
}
int interrupt_signal() {
  return g_signal.load();
}
void request_interrupt(int sig) {
  g_signal.store(sig);
}
void clear_interrupt() {
  g_signal.store(0);
}

}  // namespace tiltdem
