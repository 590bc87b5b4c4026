// Powell deposition throughput (SPEC.md §7: 16 000 spheres < 1 s, 10^6 spheres < 60 s, cost
// linear in N). Lengths in units of R̄. Run:
//   build/bench_bench_deposition --benchmark_filter=Paper      (16 000 spheres, 54 R̄ box)
//   build/bench_bench_deposition --benchmark_filter=Million    (10^6 spheres, 216 R̄ box)
//   build/bench_bench_deposition --benchmark_filter=Scaling    (same height, growing base)
#include <benchmark/benchmark.h>

#include "prepare/packing_stats.hpp"
#include "prepare/powell.hpp"

using namespace tiltdem;

namespace {

void run(benchmark::State& state, double side, std::size_t n, double sigma) {
  DepositionParams p;
  p.lx = p.ly = side;
  p.mean_radius = 1.0;
  p.dispersion = sigma;
  p.n_max = n;
  DepositionResult res;
  for (auto _ : state) {
    res = deposit_powell(p);
    benchmark::DoNotOptimize(res.centres.data());
  }
  state.counters["spheres"] = static_cast<double>(res.centres.size());
  state.counters["spheres_per_s"] = benchmark::Counter(
      static_cast<double>(res.centres.size()), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["phi_bulk"] = bulk_solid_fraction(res.centres, res.radii, side, side).phi;
  state.counters["floor_areal"] = res.floor_areal_fraction;
}

void BM_PaperSample(benchmark::State& state) {
  run(state, 54.0, 16000, static_cast<double>(state.range(0)) / 100.0);
}
BENCHMARK(BM_PaperSample)->Arg(5)->Arg(10)->Arg(15)->Unit(benchmark::kMillisecond);

void BM_Million(benchmark::State& state) {
  run(state, 216.0, 1000000, 0.05);
}
BENCHMARK(BM_Million)->Iterations(1)->Unit(benchmark::kSecond);

// Base side 54 k R̄ with 16 000 k² spheres: the same height, N growing as k².
void BM_Scaling(benchmark::State& state) {
  const double k = static_cast<double>(state.range(0));
  run(state, 54.0 * k, static_cast<std::size_t>(16000 * k * k), 0.05);
}
BENCHMARK(BM_Scaling)->Arg(1)->Arg(2)->Arg(4)->Iterations(1)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
