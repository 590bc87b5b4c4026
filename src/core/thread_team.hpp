#pragma once
/// \file A fixed team of worker threads for the step loop (fork-join, static work split).
///
/// Why not OpenMP's own team: with libgomp's default wait policy an idle thread spins for up to
/// ~10 ms before sleeping. On a shared 2-core machine (other processes running) a spinning thread
/// takes the core its partner needs, and a 16 000-sphere step with 2 threads ran 5x *slower*
/// than with one (measured, docs/performance.md). OMP_WAIT_POLICY=passive cures that but pays a
/// futex round trip per barrier on an idle machine. Here a waiting thread spins for at most
/// `spin_us` microseconds, then tests between yields of its core (sched_yield: another thread
/// that needs the core gets it) until `yield_us`, then sleeps on a futex (C++20 atomic wait):
/// fast when the machine is idle, harmless when it is not. (A wake-up from the futex took long
/// enough on a busy virtual machine that a 20 us limit alone cost two threads ~10 %; a longer
/// plain spin starved a second team sharing the cores. docs/performance.md, "Threads".)
///
/// Jobs must not throw. `run` from inside a job, or from two threads at once, runs the job on
/// the calling thread alone (same results: every user splits work independently of the team).
#include <atomic>
#include <cstdint>
#include <mutex>
#include <thread>
#include <type_traits>
#include <vector>

namespace tiltdem {

class ThreadTeam {
 public:
  /// The process-wide team.
  static ThreadTeam& shared();

  /// Calls f(k) for k = 0 .. n-1 concurrently (k = 0 on the calling thread) and returns when all
  /// calls have returned. n <= 1 calls f(0) directly.
  template <class F>
  void run(int n, F&& f) {
    if (n <= 1) {
      f(0);
      return;
    }
    std::unique_lock<std::mutex> lock(busy_, std::try_to_lock);
    if (!lock.owns_lock()) {  // nested or concurrent use: run serially, in order
      for (int k = 0; k < n; ++k) f(k);
      return;
    }
    using Fn = std::remove_reference_t<F>;
    dispatch(
        n, [](void* ctx, int k) { (*static_cast<Fn*>(ctx))(k); }, &f);
  }

  ThreadTeam(const ThreadTeam&) = delete;
  ThreadTeam& operator=(const ThreadTeam&) = delete;
  ~ThreadTeam();

  static constexpr int spin_us = 20;
  static constexpr int yield_us = 300;

 private:
  ThreadTeam() = default;
  using Job = void (*)(void*, int);
  void dispatch(int n, Job job, void* ctx);
  void worker(int index, std::uint32_t seen);

  std::mutex busy_;
  std::vector<std::thread> threads_;
  Job job_ = nullptr;
  void* ctx_ = nullptr;
  int n_ = 0;
  std::atomic<std::uint32_t> epoch_{0};  // bumped for every job
  std::atomic<int> pending_{0};          // workers still running the current job
  std::atomic<bool> stop_{false};
};

}  // namespace tiltdem
