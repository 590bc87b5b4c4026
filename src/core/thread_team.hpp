#pragma once
/// \file A fixed team of worker threads for the step loop (fork-join, static work split).
///
/// Why not OpenMP's own team: with libgomp's default wait policy an idle thread spins for up to
/// ~10 ms before sleeping. On a shared 2-core machine (other processes running) a spinning thread
/// takes the core its partner needs, and a 16 000-sphere step with 2 threads ran 5x *slower*
/// than with one (measured, docs/performance.md). OMP_WAIT_POLICY=passive cures that but pays a
/// futex round trip per barrier on an idle machine. Here a waiting thread spins, then sleeps on
/// a futex (C++20 atomic wait): it spins up to `spin_long_us` while its recent waits were short
/// (the cores are its team's: a futex wake-up costs more than the spin, ~10 % of a two-thread
/// step on a busy virtual machine), and `spin_us` once they were long (the cores are shared: a
/// long spin there starved a second team, and yielding instead halved the speed beside two
/// busy processes). docs/performance.md, "Threads".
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

  /// The time for a cache line to go from this thread to a second one and back (ns; the median
  /// of 5 batches of `trips` round trips, both threads spinning). What every fork, join and
  /// shared line of a multi-threaded step pays; on a virtual machine it depends on where the
  /// host placed the vCPUs (2 vCPUs, session 16: 104 ns on one occasion, 320-400 ns on others,
  /// and the two-thread speed-up at N = 16 000 1.89 against 1.69; docs/performance.md).
  static double round_trip_ns(int trips = 20000);

  static constexpr int spin_us = 20;         // spin before sleeping after long waits
  static constexpr int spin_long_us = 300;   // ... after short ones
  static constexpr int short_wait_us = 200;  // recent waits shorter than this on average: short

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
