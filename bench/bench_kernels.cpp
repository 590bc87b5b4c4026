// The SIMD pair-law kernels alone (contact/batch_laws.hpp), on a synthetic batch of touching
// pairs: nanoseconds per lane of the dry law and of the capillary model A law, at the widest
// width this CPU runs. Isolates the law from the gather/scatter of the force loop
// (docs/performance.md). Run:
//   build/bench_bench_kernels
#include <benchmark/benchmark.h>

#include <cstring>
#include <memory>
#include <random>

#include "contact/batch_laws.hpp"

using namespace tiltdem;
using namespace tiltdem::batch;

namespace {

/// Touching pairs (overlap up to 1e-3 D), small relative motion, a spring in the old tangent
/// plane (x) of a normal turned slightly away from x, as in a moving pile, so that the law rotates
/// it (the springs are put back before every evaluation: the law writes them rotated).
void fill(PairBatch& b, std::mt19937& g, bool bridged) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (std::size_t k = 0; k < PairBatch::capacity; ++k) {
    b.dx[k] = 1.0 - 5e-4 * (1.0 + u(g)), b.dy[k] = 1e-4 * u(g), b.dz[k] = 1e-4 * u(g);
    b.ri[k] = b.rj[k] = 0.5, b.mi[k] = b.mj[k] = 1.0;
    b.dvx[k] = 1e-4 * u(g), b.dvy[k] = 1e-4 * u(g), b.dvz[k] = 1e-4 * u(g);
    b.wsx[k] = 1e-4 * u(g), b.wsy[k] = 1e-4 * u(g), b.wsz[k] = 1e-4 * u(g);
    b.xix[k] = 0.0, b.xiy[k] = 1e-5 * u(g), b.xiz[k] = 1e-5 * u(g);
    b.flags[k] = pair_flag::touching | (bridged ? pair_flag::bridge : 0);
  }
}

LawParams params() {
  LawParams p{};
  p.kn = 1.0, p.kt = 2.0 / 7.0, p.dt = 0.04, p.damping_factor = 0.1, p.bt_over_bn = 0.5;
  p.mu = p.mu_wall = 0.4, p.neg_kt = -p.kt, p.neg_inv_kt = -(1.0 / p.kt), p.tension_cut = true;
  p.fm_per_rh = 1e-6, p.delta0 = 2e-3, p.inv_delta0 = 500.0;
  p.form_on = BridgeFormation::contact, p.coulomb_normal = CoulombNormal::contact;
  return p;
}

template <bool Capillary>
void BM_PairKernel(benchmark::State& state) {
  using K = Kernel<TangentialKind::rescale_lammps, Capillary>;
  std::mt19937 g(1);
  auto b = std::make_unique<PairBatch>();
  const LawParams p = params();
  fill(*b, g, Capillary);
  const auto springs = std::make_unique<PairBatch>(*b);  // (the inputs the law overwrites)
  constexpr std::size_t bytes = sizeof b->xix;
  for (auto _ : state) {
    std::memcpy(b->xix, springs->xix, bytes);
    std::memcpy(b->xiy, springs->xiy, bytes);
    std::memcpy(b->xiz, springs->xiz, bytes);
    evaluate<K>(p, *b, PairBatch::capacity);
    benchmark::DoNotOptimize(b->fx);
  }
  state.counters["per_lane"] = benchmark::Counter(
      static_cast<double>(PairBatch::capacity),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  state.counters["width"] = native_width();
}

}  // namespace

BENCHMARK(BM_PairKernel<false>)->Name("PairKernel/dry");
BENCHMARK(BM_PairKernel<true>)->Name("PairKernel/capillary_A");
BENCHMARK_MAIN();
