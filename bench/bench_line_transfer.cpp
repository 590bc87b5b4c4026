/// What a cache line costs between two cores, by access pattern (docs/performance.md, "Session
/// 18"): a producer thread writes a stream of lines, a consumer thread then reads them (or reads
/// and writes them), in turns, and each side's time per line is printed. The two-thread force
/// loop's phases are made of such exchanges (the band's records, slots and sums), and on a
/// virtual machine whose two vCPUs sit on different CCDs the write to a line the other core has
/// only read is the expensive one.
///
///   build/bench_bench_line_transfer [lines]   (default 2048 lines of 64 bytes; two CPUs needed)
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <random>
#include <thread>
#include <vector>

namespace {

struct alignas(64) Line {
  double v[8];
};

double now_ns() {
  return std::chrono::duration<double, std::nano>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

void pin_to(int cpu) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  (void)sched_setaffinity(0, sizeof set, &set);  // (best effort)
}

struct Result {
  double producer_ns = 0.0, consumer_ns = 0.0;  // per line
};

/// `rounds` turns: the producer (this thread) writes every line in `order`, then the consumer
/// reads them (and, with consumer_writes, writes a word of each after reading it).
Result measure(std::vector<Line>& lines, const std::vector<std::size_t>& order,
               bool consumer_writes, int rounds) {
  std::atomic<int> turn{0};
  std::atomic<double> consumer_total{0.0};
  volatile double sink = 0.0;
  std::thread consumer([&] {
    pin_to(1);
    double total = 0.0;
    for (int r = 0; r < rounds; ++r) {
      while (turn.load(std::memory_order_acquire) != 2 * r + 1) std::this_thread::yield();
      const double t0 = now_ns();
      double s = 0.0;
      for (const std::size_t k : order) {
        s += lines[k].v[1];
        if (consumer_writes) lines[k].v[2] = 0.0;
      }
      sink = s;
      total += now_ns() - t0;
      turn.store(2 * r + 2, std::memory_order_release);
    }
    consumer_total.store(total);
  });
  pin_to(0);
  double producer = 0.0;
  for (int r = 0; r < rounds; ++r) {
    while (turn.load(std::memory_order_acquire) != 2 * r) std::this_thread::yield();
    const double t0 = now_ns();
    for (const std::size_t k : order)
      for (double& x : lines[k].v) x = static_cast<double>(r);
    producer += now_ns() - t0;
    turn.store(2 * r + 1, std::memory_order_release);
  }
  consumer.join();
  (void)sink;
  const double per = static_cast<double>(rounds) * static_cast<double>(order.size());
  return {producer / per, consumer_total.load() / per};
}

}  // namespace

int main(int argc, char** argv) {
  const std::size_t n = argc > 1 ? std::strtoul(argv[1], nullptr, 10) : 2048;
  if (n == 0 || std::thread::hardware_concurrency() < 2) {
    std::fprintf(stderr, "bench_line_transfer: needs two CPUs and at least one line\n");
    return 1;
  }
  std::vector<Line> lines(n);
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::printf("%zu lines of 64 bytes, producer on CPU 0, consumer on CPU 1; ns per line\n", n);
  for (const bool shuffled : {false, true}) {
    if (shuffled) std::shuffle(order.begin(), order.end(), std::mt19937{1});
    for (const bool writes : {false, true}) {
      const Result r = measure(lines, order, writes, 200);
      std::printf("%-8s consumer %-12s producer's write %6.1f   consumer %6.1f\n",
                  shuffled ? "random" : "stream", writes ? "reads+writes" : "reads", r.producer_ns,
                  r.consumer_ns);
    }
  }
  return 0;
}
