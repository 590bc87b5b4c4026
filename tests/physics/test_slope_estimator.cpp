// T14 (PHYSICS.md §10): the surface-slope estimator recovers the angle β of a synthetic packing
// whose free surface is the plane z = a + x tan β, within 0.3°. Two kinds of packing: a random
// polydisperse packing compacted under the plane (rough at the grain scale) and a perfect
// fcc crystal cut by the plane (dense, terraced). Geometry of the paper: base 54 R̄ × 54 R̄,
// R̄ = 0.5 (D̄ = 1). For random surfaces the estimator's scatter from packing to packing is
// σ ≈ 0.05–0.09° (docs/measurements.md), so 0.3° is > 3σ: a real bias or mis-selection fails.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "core/particles.hpp"
#include "core/rng.hpp"
#include "experiment/measure.hpp"

using namespace tiltdem;

namespace {

constexpr double kMeanRadius = 0.5;
constexpr double kL = 54.0 * kMeanRadius;
constexpr double kTolDeg = 0.3;

double deg(double d) {
  return d * std::numbers::pi / 180.0;
}

struct Plane {
  double a, tan_beta;
  double height(double x) const { return a + x * tan_beta; }
  // Sphere (centre z, radius r) entirely below the plane: signed normal distance >= r.
  bool below(double x, double z, double r) const {
    return (height(x) - z) / std::sqrt(1.0 + tan_beta * tan_beta) >= r;
  }
};

// Uniform grid of buckets over the box, for neighbour search.
class Buckets {
 public:
  Buckets(double lx, double ly, double lz, double cell)
      : cell_(cell),
        nx_(static_cast<int>(lx / cell) + 1),
        ny_(static_cast<int>(ly / cell) + 1),
        nz_(static_cast<int>(lz / cell) + 1),
        items_(static_cast<std::size_t>(nx_ * ny_ * nz_)) {}

  void insert(std::size_t q, double x, double y, double z) {
    items_[flat(idx(x, nx_), idx(y, ny_), idx(z, nz_))].push_back(q);
  }
  template <class F>
  void for_neighbours(double x, double y, double z, F&& f) const {
    const int cx = idx(x, nx_), cy = idx(y, ny_), cz = idx(z, nz_);
    for (int i = std::max(cx - 1, 0); i <= std::min(cx + 1, nx_ - 1); ++i)
      for (int j = std::max(cy - 1, 0); j <= std::min(cy + 1, ny_ - 1); ++j)
        for (int k = std::max(cz - 1, 0); k <= std::min(cz + 1, nz_ - 1); ++k)
          for (std::size_t q : items_[flat(i, j, k)]) f(q);
  }

 private:
  int idx(double v, int n) const { return std::clamp(static_cast<int>(v / cell_), 0, n - 1); }
  std::size_t flat(int i, int j, int k) const {
    return static_cast<std::size_t>((i * ny_ + j) * nz_ + k);
  }
  double cell_;
  int nx_, ny_, nz_;
  std::vector<std::vector<std::size_t>> items_;
};

// Random packing in a slab of normal thickness `thick` under the plane: radii uniform in
// R̄[0.95, 1.05], random centres at volume fraction `phi`, then Gauss–Seidel overlap removal with
// the plane, a parallel lower plane, the floor and the side walls as hard constraints. During the
// first 50 sweeps every grain is also pushed 0.02 R̄ towards the plane, which compacts the top
// layer against it (a well-defined planar surface, like a settled pile's); then relaxation goes on
// until no overlap exceeds 1 % of R̄. Returns the number of sweeps used in `sweeps`.
Particles random_packing(const Plane& plane, std::uint64_t seed, double phi, double thick,
                         int& sweeps) {
  Rng rng(seed);
  const double nz = 1.0 / std::sqrt(1.0 + plane.tan_beta * plane.tan_beta);
  const double top = plane.height(kL);
  const double volume = kL * kL * std::min(plane.height(kL / 2.0), thick / nz);
  const double v_mean = 4.0 / 3.0 * std::numbers::pi * std::pow(kMeanRadius, 3);
  const auto n = static_cast<std::size_t>(phi * volume / v_mean);
  Particles p;
  // Normal depth of a centre below the plane.
  auto depth = [&](std::size_t i) { return (plane.height(p.x[i]) - p.z[i]) * nz; };
  auto shift_along_normal = [&](std::size_t i, double up) {
    p.x[i] -= up * plane.tan_beta * nz;
    p.z[i] += up * nz;
  };
  auto project = [&](std::size_t i) {
    const double r = p.radius[i];
    if (depth(i) < r) shift_along_normal(i, depth(i) - r);
    if (depth(i) > thick - r) shift_along_normal(i, depth(i) - (thick - r));
    p.x[i] = std::clamp(p.x[i], r, kL - r);
    p.y[i] = std::clamp(p.y[i], r, kL - r);
    p.z[i] = std::max(p.z[i], r);
  };
  while (p.size() < n) {
    const double r = kMeanRadius * rng.uniform(0.95, 1.05);
    const double x = rng.uniform(r, kL - r), y = rng.uniform(r, kL - r), z = rng.uniform(r, top);
    const double d = (plane.height(x) - z) * nz;
    if (d >= r && d <= thick - r) p.add({x, y, z}, r, 1.0);
  }
  constexpr int kPushSweeps = 50;
  for (sweeps = 1; sweeps <= 3000; ++sweeps) {
    if (sweeps <= kPushSweeps)  // compact the grains against the plane
      for (std::size_t i = 0; i < p.size(); ++i) {
        shift_along_normal(i, 0.02 * kMeanRadius);
        project(i);
      }
    Buckets buckets(kL, kL, top, 2.0 * 1.05 * kMeanRadius);
    for (std::size_t i = 0; i < p.size(); ++i) buckets.insert(i, p.x[i], p.y[i], p.z[i]);
    double max_overlap = 0.0;
    for (std::size_t i = 0; i < p.size(); ++i) {
      buckets.for_neighbours(p.x[i], p.y[i], p.z[i], [&](std::size_t j) {
        if (j <= i) return;
        const double dx = p.x[j] - p.x[i], dy = p.y[j] - p.y[i], dz = p.z[j] - p.z[i];
        const double d = std::sqrt(dx * dx + dy * dy + dz * dz), s = p.radius[i] + p.radius[j];
        if (d >= s || d == 0.0) return;
        max_overlap = std::max(max_overlap, s - d);
        const double h = 0.51 * (s - d) / d;  // each moves half the overlap, 2 % over
        p.x[i] -= h * dx, p.y[i] -= h * dy, p.z[i] -= h * dz;
        p.x[j] += h * dx, p.y[j] += h * dy, p.z[j] += h * dz;
        project(i);
        project(j);
      });
    }
    if (sweeps > kPushSweeps && max_overlap < 0.01 * kMeanRadius) break;
  }
  return p;
}

// fcc crystal (spacing D̄, (111) planes horizontal) rotated by `spin` about z, cut by the plane.
Particles fcc_packing(const Plane& plane, double spin) {
  const double d = 2.0 * kMeanRadius, r = kMeanRadius;
  const double layer = d * std::sqrt(2.0 / 3.0), row = d * std::sqrt(3.0) / 2.0;
  const double c = std::cos(spin), s = std::sin(spin);
  const double top = plane.height(kL);
  const int n_lat = static_cast<int>(2.0 * kL / d) + 2;
  Particles p;
  for (int k = 0; r + k * layer <= top; ++k) {
    const double z = r + k * layer;
    // ABC stacking: shift each layer by one third of the triangle.
    const double ox = (k % 3) * d / 2.0, oy = (k % 3) * row / 3.0;
    for (int j = -n_lat; j <= n_lat; ++j)
      for (int i = -n_lat; i <= n_lat; ++i) {
        const double u = i * d + (j % 2 != 0 ? d / 2.0 : 0.0) + ox, v = j * row + oy;
        const double x = kL / 2.0 + c * u - s * v, y = kL / 2.0 + s * u + c * v;
        if (x < r || x > kL - r || y < r || y > kL - r) continue;
        if (plane.below(x, z, r)) p.add({x, y, z}, r, 1.0);
      }
  }
  return p;
}

void expect_recovers(const Particles& p, double beta_deg) {
  const SurfaceFit fit = surface_slope(p, kL, kL, kMeanRadius);
  ASSERT_TRUE(fit.valid);
  EXPECT_EQ(fit.n_bins_total, 25u);  // (54 − 2·2) R̄ / 2 R̄
  EXPECT_EQ(fit.n_bins, 25u);
  EXPECT_EQ(fit.n_columns, 27u);
  EXPECT_NEAR(fit.beta_deg, beta_deg, kTolDeg) << "N = " << p.size();
  // Surface grains: on the order of one or two per column.
  EXPECT_GT(fit.n_surface, fit.n_bins * fit.n_columns / 2);
  EXPECT_LT(fit.n_surface, fit.n_bins * fit.n_columns * 4);
}

}  // namespace

class SlopeEstimator : public ::testing::TestWithParam<double> {};

TEST_P(SlopeEstimator, recovers_beta_of_random_packing) {
  const double beta = GetParam();
  const Plane plane{10.0 * kMeanRadius, std::tan(deg(beta))};
  for (std::uint64_t seed : {1u, 2u}) {
    SCOPED_TRACE(seed);
    int sweeps = 0;
    const Particles p = random_packing(plane, seed, 0.5, 10.0 * kMeanRadius, sweeps);
    ASSERT_LE(sweeps, 3000) << "packing did not relax";
    expect_recovers(p, beta);
  }
}

TEST_P(SlopeEstimator, recovers_beta_of_cut_crystal) {
  const double beta = GetParam();
  const Plane plane{10.0 * kMeanRadius, std::tan(deg(beta))};
  for (double spin : {0.0, 0.3, 1.1}) {
    SCOPED_TRACE(spin);
    expect_recovers(fcc_packing(plane, spin), beta);
  }
}

INSTANTIATE_TEST_SUITE_P(T14, SlopeEstimator, ::testing::Values(0.0, 10.0, 30.0));
