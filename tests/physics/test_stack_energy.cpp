// PHYSICS §10 T6, last part: a resting stack under gravity shows no secular energy growth.
//
// The stack is a square pyramid of 30 unit spheres (4x4, 3x3, 2x2, 1 layers) in a 4 x 4 box, each
// sphere in the hollow of four below; the base layer touches the side walls. kappa = 2e5
// (g = 5e-6), dt = t_c/50. Energy = kinetic + gravitational + normal and tangential springs.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "engine/system.hpp"
#include "support/dem_scenes.hpp"

using namespace tiltdem;
using namespace tiltdem::test;

namespace {

const Vec3 gravity{0.0, 0.0, -5e-6};

void build_stack(System& s, double e, double mu) {
  const double h = 1.0 / std::numbers::sqrt2;  // layer spacing
  for (int layer = 0; layer < 4; ++layer) {
    const int m = 4 - layer;
    for (int a = 0; a < m; ++a)
      for (int b = 0; b < m; ++b)
        s.particles.add({0.5 + 0.5 * layer + a, 0.5 + 0.5 * layer + b, 0.5 + h * layer}, 0.5,
                        unit_density);
  }
  s.walls = closed_box(4.0, 4.0, 10.0);
  s.contact = contact_params(e, mu);
  s.dt = s.contact.collision_time(0.5) / 50.0;
  s.initialize(gravity);
}

}  // namespace

// Default dry physics (e = 0.8, mu = 0.4): after settling, 1e6 steps (1e5 in instrumented
// builds) without any energy injected: the total never rises above its value at the start of
// the run and the kinetic energy stays at round-off level (no jitter, no creep).
TEST(StackEnergy, resting_frictional_stack_has_no_secular_energy_growth) {
  System s;
  build_stack(s, 0.8, 0.4);
  for (int k = 0; k < 50000; ++k) s.step(gravity);  // settle: ~110 damping times
  const Energies ref = energies(s, gravity);
  const double elastic = ref.normal_spring + ref.tangential_spring;
  ASSERT_GT(elastic, 0.0);
  const long steps = 1000000 / long_run_divisor;
  double worst_growth = -1.0, worst_kinetic = 0.0;
  for (long k = 0; k < steps; ++k) {
    s.step(gravity);
    if (k % 10000 == 9999) {
      const Energies en = energies(s, gravity);
      worst_growth = std::max(worst_growth, en.total() - ref.total());
      worst_kinetic = std::max(worst_kinetic, en.kinetic);
    }
  }
  std::printf(
      "[measured] resting stack, %ld steps: elastic energy %.3e, max (E - E_ref) = %.2e, "
      "kinetic at start %.2e, max kinetic %.2e\n",
      steps, elastic, worst_growth, ref.kinetic, worst_kinetic);
  EXPECT_LE(worst_growth, 1e-6 * elastic);
  EXPECT_LE(worst_kinetic, 1e-12 * elastic);
  EXPECT_EQ(s.contact_stats().touching, 56u);
}

// Conservative stack (e = 1, mu = 0), released from zero overlaps: it vibrates for ever with
// oscillation energy E_osc = E_k + springs ~ 2e-9. Velocity Verlet keeps the total energy within
// a bounded band of O((omega dt)^2) = O(4e-3) E_osc with no drift; 2e5 steps (2e4 in
// instrumented builds) to keep the file fast (1e6 steps measured: |E - E0| < 3e-3 E_osc).
TEST(StackEnergy, elastic_stack_energy_stays_bounded) {
  System s;
  build_stack(s, 1.0, 0.0);
  const Energies e0 = energies(s, gravity);
  const long steps = 200000 / long_run_divisor;
  double worst = 0.0, osc = 0.0;
  long samples = 0;
  for (long k = 0; k < steps; ++k) {
    s.step(gravity);
    if (k % 500 == 499) {
      const Energies en = energies(s, gravity);
      worst = std::max(worst, std::abs(en.total() - e0.total()));
      osc += en.kinetic + en.normal_spring + en.tangential_spring;
      ++samples;
    }
  }
  osc /= static_cast<double>(samples);
  std::printf("[measured] elastic stack, %ld steps: E_osc = %.3e, max |E - E0| / E_osc = %.2e\n",
              steps, osc, worst / osc);
  EXPECT_LT(worst, 1e-2 * osc);
}

// Frictional but undamped stack (e = 1, mu = 0.4): tangential springs are conservative while
// sticking and slips dissipate, so the energy can only go down (within the integrator band):
// each window's mean stays at or below the previous one.
TEST(StackEnergy, elastic_frictional_stack_energy_does_not_grow) {
  System s;
  build_stack(s, 1.0, 0.4);
  const Energies e0 = energies(s, gravity);
  const long steps = 200000 / long_run_divisor, window = steps / 10;
  double sum = 0.0, osc = 0.0, previous_mean = 0.0;
  bool have_previous = false;
  for (long k = 0; k < steps; ++k) {
    s.step(gravity);
    if (k % 100 != 99) continue;
    const Energies en = energies(s, gravity);
    sum += en.total() - e0.total();
    osc += en.kinetic + en.normal_spring + en.tangential_spring;
    if ((k + 1) % window == 0) {
      const double samples = static_cast<double>(window / 100);
      const double mean = sum / samples, band = 4e-3 * osc / samples;
      if (have_previous) {
        EXPECT_LE(mean, previous_mean + band) << "window ending at step " << k + 1;
      }
      previous_mean = mean;
      have_previous = true;
      sum = osc = 0.0;
    }
  }
  const Energies end = energies(s, gravity);
  std::printf("[measured] elastic frictional stack, %ld steps: E_end - E0 = %.3e\n", steps,
              end.total() - e0.total());
  EXPECT_LT(end.total(), e0.total());
}
