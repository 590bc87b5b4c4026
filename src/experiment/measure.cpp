#include "experiment/measure.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

namespace tiltdem {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kAlphaTolerance = 1e-9;  // degrees; absorbs rounding of sampled tilt angles

double rad_to_deg(double r) {
  return r * 180.0 / std::numbers::pi;
}

std::size_t count_of(double length, double width) {
  const long k = std::lround(length / width);
  return k < 1 ? 1 : static_cast<std::size_t>(k);
}

// Regular layout of bins × columns over [x_lo, x_hi] × [0, ly]. cell() is -1 for a centre
// outside the x range (wall exclusion, ejected grains) or a non-finite position.
struct CellGrid {
  double x_lo, x_hi, bin_w, col_w;
  std::size_t n_bins, n_cols;

  long cell(double x, double y) const {
    if (!(x >= x_lo && x <= x_hi) || !std::isfinite(y)) return -1;
    const auto b = std::min(static_cast<std::size_t>((x - x_lo) / bin_w), n_bins - 1);
    const double cy = std::clamp(std::floor(y / col_w), 0.0, static_cast<double>(n_cols - 1));
    return static_cast<long>(b * n_cols + static_cast<std::size_t>(cy));
  }
  std::size_t bin_of(long cell_index) const {
    return static_cast<std::size_t>(cell_index) / n_cols;
  }
};

void mark_invalid(SurfaceFit& fit) {
  fit.valid = false;
  fit.beta_deg = fit.slope = fit.intercept = fit.residual = kNaN;
}

// Unweighted least squares h = a + b x over the bins; centred sums for conditioning.
void fit_line(SurfaceFit& fit) {
  const std::size_t n = fit.bin_x.size();
  fit.n_bins = n;
  if (n < 2) return mark_invalid(fit);
  double mx = 0.0, mh = 0.0;
  for (std::size_t k = 0; k < n; ++k) mx += fit.bin_x[k], mh += fit.bin_h[k];
  mx /= static_cast<double>(n);
  mh /= static_cast<double>(n);
  double sxx = 0.0, sxh = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    sxx += (fit.bin_x[k] - mx) * (fit.bin_x[k] - mx);
    sxh += (fit.bin_x[k] - mx) * (fit.bin_h[k] - mh);
  }
  if (!(sxx > 0.0)) return mark_invalid(fit);
  fit.valid = true;
  fit.slope = sxh / sxx;
  fit.intercept = mh - fit.slope * mx;
  fit.beta_deg = rad_to_deg(std::atan(fit.slope));
  double ss = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    const double r = fit.bin_h[k] - fit.intercept - fit.slope * fit.bin_x[k];
    ss += r * r;
  }
  fit.residual = std::sqrt(ss / static_cast<double>(n));
}

}  // namespace

SurfaceFit surface_slope(const Particles& p, double lx, double ly, double mean_radius,
                         const SurfaceParams& params) {
  if (!(lx > 0.0) || !(ly > 0.0) || !(mean_radius > 0.0))
    throw std::invalid_argument("surface_slope: box sides and mean radius must be positive");
  if (!(params.bin_width > 0.0) || !(params.column_width > 0.0) ||
      !(params.wall_exclusion >= 0.0) || !(params.depth >= 0.0))
    throw std::invalid_argument("surface_slope: bad SurfaceParams");

  const std::size_t n = p.size();
  SurfaceFit fit;
  fit.surface.assign(n, 0);
  const double exclusion = params.wall_exclusion * mean_radius;
  const double usable = lx - 2.0 * exclusion;
  if (!(usable > 0.0)) {
    mark_invalid(fit);
    return fit;
  }
  CellGrid grid{};
  grid.x_lo = exclusion;
  grid.x_hi = lx - exclusion;
  grid.n_bins = count_of(usable, params.bin_width * mean_radius);
  grid.n_cols = count_of(ly, params.column_width * mean_radius);
  grid.bin_w = usable / static_cast<double>(grid.n_bins);
  grid.col_w = ly / static_cast<double>(grid.n_cols);
  fit.n_bins_total = grid.n_bins;
  fit.n_columns = grid.n_cols;

  // Pass 1: top of each cell.
  std::vector<double> top(grid.n_bins * grid.n_cols, -std::numeric_limits<double>::infinity());
  for (std::size_t i = 0; i < n; ++i) {
    const long c = grid.cell(p.x[i], p.y[i]);
    if (c >= 0) top[c] = std::max(top[c], p.z[i] + p.radius[i]);
  }
  // Pass 2: topmost spheres of each cell, accumulated per bin.
  const double depth = params.depth * mean_radius;
  std::vector<double> sum_x(grid.n_bins, 0.0), sum_z(grid.n_bins, 0.0);
  std::vector<std::size_t> count(grid.n_bins, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const long c = grid.cell(p.x[i], p.y[i]);
    if (c < 0 || !(p.z[i] + p.radius[i] >= top[c] - depth)) continue;
    fit.surface[i] = 1;
    const std::size_t b = grid.bin_of(c);
    sum_x[b] += p.x[i];
    sum_z[b] += p.z[i];
    ++count[b];
    ++fit.n_surface;
  }
  for (std::size_t b = 0; b < grid.n_bins; ++b) {
    if (count[b] == 0) continue;
    fit.bin_x.push_back(sum_x[b] / static_cast<double>(count[b]));
    fit.bin_h.push_back(sum_z[b] / static_cast<double>(count[b]));
  }
  fit_line(fit);
  return fit;
}

Observables compute_observables(const Particles& p, std::span<const std::uint8_t> surface,
                                const ObservableParams& params) {
  const std::size_t n = p.size();
  if (!surface.empty() && surface.size() != n)
    throw std::invalid_argument("compute_observables: surface mask size differs from particles");
  if (p.x0.size() != n || p.y0.size() != n || p.z0.size() != n)
    throw std::invalid_argument("compute_observables: reference positions missing");
  Observables o;
  o.n = n;
  if (n == 0) return o;

  const double v1 = params.v1, v2 = 2.0 * params.v1;
  double mass_sum = 0.0, speed_sum = 0.0, speed_sum_surface = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double m = p.mass[i], r = p.radius[i];
    const double v2sum = p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i] + p.vz[i] * p.vz[i];
    const double w2sum = p.wx[i] * p.wx[i] + p.wy[i] * p.wy[i] + p.wz[i] * p.wz[i];
    const double e_rot = 0.5 * (0.4 * m * r * r) * w2sum;
    const double e = 0.5 * m * v2sum + e_rot;
    const double speed = std::sqrt(v2sum);
    const bool on_surface = !surface.empty() && surface[i] != 0;

    mass_sum += m;
    o.ek += e;
    o.ek_rot += e_rot;
    speed_sum += speed;
    o.max_speed = std::max(o.max_speed, speed);
    if (speed < v1)
      ++o.n_slow;
    else if (speed < v2)
      ++o.n_medium;
    else
      ++o.n_fast;
    if (on_surface) {
      ++o.n_surface;
      o.ek_surface += e;
      speed_sum_surface += speed;
      if (speed >= v2) ++o.n_fast_surface;
    }
    const double d = norm(p.displacement(i));
    o.sum_displacement += d;
    o.max_displacement = std::max(o.max_displacement, d);
    if (d > params.move_distance) ++o.n_moved;
  }
  const double nd = static_cast<double>(n);
  o.mean_mass = mass_sum / nd;
  o.mean_speed = speed_sum / nd;
  const double scale = o.mean_mass * params.gravity * 2.0 * params.mean_radius;
  o.ek_norm = o.ek / (nd * scale);
  if (o.n_surface > 0) {
    const double ns = static_cast<double>(o.n_surface);
    o.mean_speed_surface = speed_sum_surface / ns;
    o.ek_surface_norm = o.ek_surface / (ns * scale);
  }
  return o;
}

SlopeDerivative::SlopeDerivative(double window_deg) : window_(window_deg) {
  if (!(window_deg > 0.0)) throw std::invalid_argument("SlopeDerivative: window must be > 0");
}

double SlopeDerivative::push(double alpha_deg, double beta_deg) {
  // Drop samples that can no longer be the reference: the next one is already a window back.
  while (alpha_.size() >= 2 && alpha_deg - alpha_[1] >= window_ - kAlphaTolerance) {
    alpha_.pop_front();
    beta_.pop_front();
  }
  double d = kNaN;
  if (!alpha_.empty() && alpha_deg - alpha_.front() >= window_ - kAlphaTolerance)
    d = (beta_deg - beta_.front()) / (alpha_deg - alpha_.front());
  alpha_.push_back(alpha_deg);
  beta_.push_back(beta_deg);
  return d;
}

std::vector<double> SlopeDerivative::to_values() const {
  std::vector<double> v;
  v.reserve(2 + 2 * alpha_.size());
  v.push_back(window_);
  v.push_back(static_cast<double>(alpha_.size()));
  for (std::size_t k = 0; k < alpha_.size(); ++k) {
    v.push_back(alpha_[k]);
    v.push_back(beta_[k]);
  }
  return v;
}

SlopeDerivative SlopeDerivative::from_values(std::span<const double> values) {
  if (values.size() < 2) throw std::invalid_argument("SlopeDerivative: state too short");
  SlopeDerivative s(values[0]);
  const double count = values[1];
  if (!(count >= 0.0) || count != std::floor(count) ||
      values.size() != 2 + 2 * static_cast<std::size_t>(count))
    throw std::invalid_argument("SlopeDerivative: malformed state");
  for (std::size_t k = 0; k < static_cast<std::size_t>(count); ++k) {
    s.alpha_.push_back(values[2 + 2 * k]);
    s.beta_.push_back(values[3 + 2 * k]);
  }
  return s;
}

}  // namespace tiltdem
