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

/// Spins until `pred()` holds or spin_us microseconds have passed, then yields the core between
/// tests until yield_us have passed; returns whether it holds.
template <class P>
bool spin_until(P&& pred) {
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  const auto spin_end = start + std::chrono::microseconds(ThreadTeam::spin_us);
  for (;;) {
    for (int k = 0; k < 64; ++k) {
      if (pred()) return true;
      TILTDEM_PAUSE();
    }
    if (Clock::now() >= spin_end) break;
  }
  const auto yield_end = start + std::chrono::microseconds(ThreadTeam::yield_us);
  for (;;) {
    if (pred()) return true;
    std::this_thread::yield();
    if (Clock::now() >= yield_end) return pred();
  }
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
  if (!spin_until([&] { return pending_.load(std::memory_order_acquire) == 0; })) {
    for (int left = pending_.load(std::memory_order_acquire); left != 0;
         left = pending_.load(std::memory_order_acquire))
      pending_.wait(left, std::memory_order_acquire);
  }
}

void ThreadTeam::worker(int index, std::uint32_t seen) {
  for (;;) {
    if (!spin_until([&] { return epoch_.load(std::memory_order_acquire) != seen; })) {
      for (std::uint32_t e = epoch_.load(std::memory_order_acquire); e == seen;
           e = epoch_.load(std::memory_order_acquire))
        epoch_.wait(e, std::memory_order_acquire);
    }
    seen = epoch_.load(std::memory_order_acquire);
    if (stop_.load()) return;
    if (index < n_) job_(ctx_, index);
    if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) pending_.notify_one();
  }
}

}  // namespace tiltdem
