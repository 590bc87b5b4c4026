#include "core/thread_team.hpp"

#include <algorithm>
#include <chrono>
#include <limits>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define TILTDEM_PAUSE() _mm_pause()
#else
#define TILTDEM_PAUSE() std::this_thread::yield()
#endif

namespace tiltdem {

namespace {

/// Waits until `done(a)` holds for the value of `a`, and returns that value: spins (a pause
/// between loads), then sleeps on the atomic (futex). The spin lasts up to spin_long_us while
/// this thread's recent waits were short (a core of its own: a futex wake-up would cost more
/// than the spin), and spin_us once they were long (the cores are shared with other work, and a
/// sleeper, woken with the scheduler's preference, gets back sooner than a spinner).
template <class T, class Done>
T await(const std::atomic<T>& a, Done&& done) {
  using Clock = std::chrono::steady_clock;
  thread_local double recent_us = 0.0;  // moving average of this thread's waits
  const auto start = Clock::now();
  const auto end = start + std::chrono::microseconds(recent_us < ThreadTeam::short_wait_us
                                                         ? ThreadTeam::spin_long_us
                                                         : ThreadTeam::spin_us);
  T v = a.load(std::memory_order_acquire);
  for (int k = 1; !done(v) && (k % 64 != 0 || Clock::now() < end); ++k) {
    TILTDEM_PAUSE();
    v = a.load(std::memory_order_acquire);
  }
  while (!done(v)) {
    a.wait(v, std::memory_order_acquire);
    v = a.load(std::memory_order_acquire);
  }
  const double us = std::chrono::duration<double, std::micro>(Clock::now() - start).count();
  recent_us = 0.75 * recent_us + 0.25 * us;
  return v;
}

}  // namespace

double ThreadTeam::round_trip_ns(int trips) {
  if (std::thread::hardware_concurrency() < 2) return std::numeric_limits<double>::quiet_NaN();
  if (trips < 1) trips = 1;
  // (a yield now and then: a partner that lost its core gets it back)
  const auto spin = [](int& k) {
    if (++k % 4096 == 0)
      std::this_thread::yield();
    else
      TILTDEM_PAUSE();
  };
  alignas(64) std::atomic<std::uint32_t> ball{0};
  std::atomic<bool> done{false};
  // The partner answers every odd value with the next even one.
  std::thread partner([&] {
    std::uint32_t want = 1;
    int k = 0;
    while (!done.load(std::memory_order_relaxed)) {
      if (ball.load(std::memory_order_acquire) == want) {
        ball.store(want + 1, std::memory_order_release);
        want += 2;
      } else {
        spin(k);
      }
    }
  });
  std::vector<double> batch;
  std::uint32_t v = 0;
  for (int b = 0; b < 5; ++b) {
    const auto t0 = std::chrono::steady_clock::now();
    for (int k = 0; k < trips; ++k) {
      ball.store(++v, std::memory_order_release);
      ++v;
      int w = 0;
      while (ball.load(std::memory_order_acquire) != v) spin(w);
    }
    batch.push_back(
        std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count() /
        trips);
  }
  done.store(true);
  partner.join();
  std::sort(batch.begin(), batch.end());
  return batch[batch.size() / 2];
}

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
  await(pending_, [](int left) { return left == 0; });
}

void ThreadTeam::worker(int index, std::uint32_t seen) {
  for (;;) {
    seen = await(epoch_, [&](std::uint32_t e) { return e != seen; });
    if (stop_.load()) return;
    if (index < n_) job_(ctx_, index);
    if (pending_.fetch_sub(1, std::memory_order_acq_rel) == 1) pending_.notify_one();
  }
}

}  // namespace tiltdem
