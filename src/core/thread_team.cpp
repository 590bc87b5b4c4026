#include "core/thread_team.hpp"

#include <chrono>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define TILTDEM_PAUSE() _mm_pause()
#else
#define TILTDEM_PAUSE() std::this_thread::yield()
#endif

namespace tiltdem {

namespace {

/// Waits until `pred()` holds: spins (with a pause between tests), then calls `sleep()`, which
/// returns once `pred()` holds. The spin lasts up to spin_long_us while this thread's recent
/// waits were short (a core of its own: a futex wake-up would cost more than the spin), and
/// spin_us once they were long (the cores are shared with other work, and a sleeper, woken
/// with the scheduler's preference, gets back sooner than a spinner).
template <class P, class S>
void await(P&& pred, S&& sleep) {
  using Clock = std::chrono::steady_clock;
  thread_local double recent_us = 0.0;  // moving average of this thread's waits
  const auto start = Clock::now();
  const int limit =
      recent_us < ThreadTeam::short_wait_us ? ThreadTeam::spin_long_us : ThreadTeam::spin_us;
  const auto end = start + std::chrono::microseconds(limit);
  bool held = false;
  while (!held) {
    for (int k = 0; k < 64 && !held; ++k) {
      held = pred();
      if (!held) TILTDEM_PAUSE();
    }
    if (!held && Clock::now() >= end) break;
  }
  if (!held) sleep();
  const double us = std::chrono::duration<double, std::micro>(Clock::now() - start).count();
  recent_us = 0.75 * recent_us + 0.25 * us;
}

}  // namespace

ThreadTeam& ThreadTeam::shared() {
  static ThreadTeam team;
  return team;
}

ThreadTeam::~ThreadTeam() {
  stop_.store(true);
  epoch_.fetch_add(1);
  epoch_.notify_all();
  for (auto& t : threads_) t.join();
}

void ThreadTeam::dispatch(int n, Job job, void* ctx) {
  while (static_cast<int>(threads_.size()) < n - 1) {
    const int index = static_cast<int>(threads_.size()) + 1;
    const std::uint32_t now = epoch_.load(std::memory_order_relaxed);
    threads_.emplace_back([this, index, now] { worker(index, now); });
  }
  job_ = job;
  ctx_ = ctx;
  n_ = n;
  pending_.store(static_cast<int>(threads_.size()), std::memory_order_relaxed);
  epoch_.fetch_add(1, std::memory_order_release);  // publishes job_, ctx_, n_
  epoch_.notify_all();
  job(ctx, 0);
  await([&] { return pending_.load(std::memory_order_acquire) == 0; },
        [&] {
          for (int left = pending_.load(std::memory_order_acquire); left != 0;
               left = pending_.load(std::memory_order_acquire))
            pending_.wait(left, std::memory_order_acquire);
        });
}

void ThreadTeam::worker(int index, std::uint32_t seen) {
  for (;;) {
    await([&] { return epoch_.load(std::memory_order_acquire) != seen; },
          [&] {
            for (std::uint32_t e = epoch_.load(std::memory_order_acquire); e == seen;
                 e = epoch_.load(std::memory_order_acquire))
              epoch_.wait(e, std::memory_order_acquire);
          });
    seen = epoch_.load(std::memory_order_acquire);
    if (stop_.load()) return;
    if (index < n_) job_(ctx_, index);
    if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) pending_.notify_one();
  }
}

}  // namespace tiltdem
