#include "prepare/packing_stats.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <numeric>
#include <stdexcept>

namespace tiltdem {

double Box3::volume() const {
  const double dx = hi.x - lo.x, dy = hi.y - lo.y, dz = hi.z - lo.z;
  return (dx > 0.0 && dy > 0.0 && dz > 0.0) ? dx * dy * dz : 0.0;
}

bool Box3::contains(const Vec3& p) const {
  return p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y && p.z >= lo.z && p.z <= hi.z;
}

namespace {

constexpr double kPi = std::numbers::pi;

// ∫ sqrt(rho² - x²) dx, x clamped to [-rho, rho].
double seg_primitive(double x, double rho) {
  x = std::clamp(x, -rho, rho);
  const double s = std::sqrt(std::max(0.0, rho * rho - x * x));
  return 0.5 * (x * s + rho * rho * std::asin(x / rho));
}

// Area of {x <= X, y <= Y} inside the disk of radius rho centred at the origin.
double quadrant_area(double X, double Y, double rho) {
  if (!(rho > 0.0) || X <= -rho || Y <= -rho) return 0.0;
  const double xc = std::min(X, rho);
  auto G = [rho](double x) { return seg_primitive(x, rho); };
  if (Y >= rho) return 2.0 * (G(xc) - G(-rho));
  const double a = std::sqrt(std::max(0.0, rho * rho - Y * Y));
  if (Y >= 0.0) {
    // Chord height 2s for |x| > a, Y + s for |x| < a.
    double area = 2.0 * (G(std::min(xc, -a)) - G(-rho));
    if (xc > -a) {
      const double hi = std::min(xc, a);
      area += Y * (hi + a) + G(hi) - G(-a);
    }
    if (xc > a) area += 2.0 * (G(xc) - G(a));
    return area;
  }
  if (xc <= -a) return 0.0;
  const double hi = std::min(xc, a);
  return Y * (hi + a) + G(hi) - G(-a);
}

// 16-point Gauss–Legendre nodes and weights on [-1, 1] (positive half).
constexpr std::array<double, 8> kGlX = {0.0950125098376374, 0.2816035507792589, 0.4580167776572274,
                                        0.6178762444026438, 0.7554044083550030, 0.8656312023878318,
                                        0.9445750230732326, 0.9894009349916499};
constexpr std::array<double, 8> kGlW = {0.1894506104550685, 0.1826034150449236, 0.1691565193950025,
                                        0.1495959888165767, 0.1246289712555339, 0.0951585116824928,
                                        0.0622535239386479, 0.0271524594117541};

template <class F>
double gauss16(F&& f, double a, double b) {
  const double m = 0.5 * (a + b), h = 0.5 * (b - a);
  double s = 0.0;
  for (int k = 0; k < 8; ++k) s += kGlW[k] * (f(m - h * kGlX[k]) + f(m + h * kGlX[k]));
  return s * h;
}

// Simple uniform cell grid over the bounding box of the centres, for pair searches.
struct PairGrid {
  Vec3 lo;
  double cs = 1.0;
  int nx = 1, ny = 1, nz = 1;
  std::vector<std::int32_t> head, next;

  PairGrid(const std::vector<Vec3>& c, double cell_size) : cs(cell_size) {
    if (c.empty()) return;
    Vec3 hi = c[0];
    lo = c[0];
    for (const auto& p : c) {
      lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)};
      hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
    }
    nx = static_cast<int>((hi.x - lo.x) / cs) + 1;
    ny = static_cast<int>((hi.y - lo.y) / cs) + 1;
    nz = static_cast<int>((hi.z - lo.z) / cs) + 1;
    head.assign(static_cast<std::size_t>(nx) * ny * nz, -1);
    next.assign(c.size(), -1);
    for (std::size_t i = 0; i < c.size(); ++i) {
      const std::size_t cell = index(ix(c[i].x), iy(c[i].y), iz(c[i].z));
      next[i] = head[cell];
      head[cell] = static_cast<std::int32_t>(i);
    }
  }
  int ix(double x) const { return std::clamp(static_cast<int>((x - lo.x) / cs), 0, nx - 1); }
  int iy(double y) const { return std::clamp(static_cast<int>((y - lo.y) / cs), 0, ny - 1); }
  int iz(double z) const { return std::clamp(static_cast<int>((z - lo.z) / cs), 0, nz - 1); }
  std::size_t index(int x, int y, int z) const {
    return (static_cast<std::size_t>(z) * ny + y) * nx + x;
  }
  // Calls f(j) for every point j in the cells overlapping the cube of half-side reach around p.
  template <class F>
  void near(const Vec3& p, double reach, F&& f) const {
    if (head.empty()) return;
    for (int z = iz(p.z - reach); z <= iz(p.z + reach); ++z)
      for (int y = iy(p.y - reach); y <= iy(p.y + reach); ++y)
        for (int x = ix(p.x - reach); x <= ix(p.x + reach); ++x)
          for (std::int32_t j = head[index(x, y, z)]; j >= 0; j = next[j]) f(j);
  }
};

}  // namespace

double disk_rectangle_area(double cx, double cy, double rho, double x0, double x1, double y0,
                           double y1) {
  if (!(rho > 0.0) || !(x1 > x0) || !(y1 > y0)) return 0.0;
  const double X0 = x0 - cx, X1 = x1 - cx, Y0 = y0 - cy, Y1 = y1 - cy;
  const double a = quadrant_area(X1, Y1, rho) - quadrant_area(X0, Y1, rho) -
                   quadrant_area(X1, Y0, rho) + quadrant_area(X0, Y0, rho);
  return std::clamp(a, 0.0, kPi * rho * rho);
}

double sphere_box_volume(const Vec3& c, double r, const Box3& b) {
  if (!(r > 0.0) || b.volume() <= 0.0) return 0.0;
  const double z0 = std::max(b.lo.z, c.z - r), z1 = std::min(b.hi.z, c.z + r);
  if (!(z1 > z0) || c.x + r <= b.lo.x || c.x - r >= b.hi.x || c.y + r <= b.lo.y ||
      c.y - r >= b.hi.y) {
    return 0.0;
  }
  const bool disk_inside =
      c.x - r >= b.lo.x && c.x + r <= b.hi.x && c.y - r >= b.lo.y && c.y + r <= b.hi.y;
  if (disk_inside) {
    // π ∫ (r² - (z - c.z)²) dz over [z0, z1].
    const double u0 = z0 - c.z, u1 = z1 - c.z;
    return kPi * (r * r * (u1 - u0) - (u1 * u1 * u1 - u0 * u0 * u0) / 3.0);
  }
  // Heights where the slice radius equals the distance to a side line or a corner.
  std::array<double, 24> brk{};
  int nb = 0;
  brk[nb++] = z0;
  brk[nb++] = z1;
  const std::array<double, 2> dxs = {c.x - b.lo.x, b.hi.x - c.x};
  const std::array<double, 2> dys = {c.y - b.lo.y, b.hi.y - c.y};
  auto add = [&](double d2) {
    if (d2 < r * r) {
      const double h = std::sqrt(r * r - d2);
      for (const double z : {c.z - h, c.z + h})
        if (z > z0 && z < z1) brk[nb++] = z;
    }
  };
  for (const double dx : dxs) add(dx * dx);
  for (const double dy : dys) add(dy * dy);
  for (const double dx : dxs)
    for (const double dy : dys) add(dx * dx + dy * dy);
  std::sort(brk.begin(), brk.begin() + nb);
  auto area = [&](double z) {
    const double rho2 = r * r - (z - c.z) * (z - c.z);
    if (!(rho2 > 0.0)) return 0.0;
    return disk_rectangle_area(c.x, c.y, std::sqrt(rho2), b.lo.x, b.hi.x, b.lo.y, b.hi.y);
  };
  // Near a breakpoint z_b the area behaves like |z - z_b|^{3/2}; the map z = a + (e - a) s(t),
  // s(t) = t²(3 - 2t), turns that into a smooth t⁴ behaviour that Gauss–Legendre integrates to
  // near machine precision.
  double v = 0.0;
  for (int k = 0; k + 1 < nb; ++k) {
    const double a = brk[k], e = brk[k + 1];
    if (!(e > a)) continue;
    const double len = e - a;
    auto mapped = [&](double t) {
      return area(a + len * t * t * (3.0 - 2.0 * t)) * 6.0 * t * (1.0 - t) * len;
    };
    v += gauss16(mapped, 0.0, 0.5) + gauss16(mapped, 0.5, 1.0);
  }
  return std::clamp(v, 0.0, 4.0 / 3.0 * kPi * r * r * r);
}

double top_surface_height(const std::vector<Vec3>& centres, const std::vector<double>& radii,
                          double lx, double ly, double column) {
  if (centres.empty() || !(column > 0.0)) return 0.0;
  const int nx = std::max(1, static_cast<int>(std::lround(lx / column)));
  const int ny = std::max(1, static_cast<int>(std::lround(ly / column)));
  std::vector<double> top(static_cast<std::size_t>(nx) * ny,
                          -std::numeric_limits<double>::infinity());
  for (std::size_t i = 0; i < centres.size(); ++i) {
    const int ix = std::clamp(static_cast<int>(centres[i].x / lx * nx), 0, nx - 1);
    const int iy = std::clamp(static_cast<int>(centres[i].y / ly * ny), 0, ny - 1);
    double& t = top[static_cast<std::size_t>(iy) * nx + ix];
    t = std::max(t, centres[i].z + radii[i]);
  }
  double sum = 0.0;
  std::size_t n = 0;
  for (const double t : top) {
    if (std::isfinite(t)) {
      sum += t;
      ++n;
    }
  }
  return n ? sum / static_cast<double>(n) : 0.0;
}

BulkFraction bulk_solid_fraction(const std::vector<Vec3>& centres, const std::vector<double>& radii,
                                 double lx, double ly, const BulkFractionParams& prm) {
  if (centres.size() != radii.size()) throw std::invalid_argument("bulk_solid_fraction: sizes");
  BulkFraction out;
  if (centres.empty()) return out;
  const double dmean =
      2.0 * std::accumulate(radii.begin(), radii.end(), 0.0) / static_cast<double>(radii.size());
  const double m = prm.margin >= 0.0 ? prm.margin : 3.0 * dmean;
  const double col = prm.column > 0.0 ? prm.column : dmean;
  out.top = top_surface_height(centres, radii, lx, ly, col);
  out.region = {{m, m, m}, {lx - m, ly - m, out.top - m}};
  const double vol = out.region.volume();
  if (vol <= 0.0) {
    out.region = {};
    return out;
  }
  for (std::size_t i = 0; i < centres.size(); ++i) {
    out.solid_volume += sphere_box_volume(centres[i], radii[i], out.region);
    if (out.region.contains(centres[i])) ++out.n_centres_inside;
  }
  out.phi = out.solid_volume / vol;
  return out;
}

Coordination coordination(const std::vector<Vec3>& centres, const std::vector<double>& radii,
                          double gap_tol, const Box3& region) {
  if (centres.size() != radii.size()) throw std::invalid_argument("coordination: sizes");
  Coordination out;
  if (centres.empty()) return out;
  const double rmax = *std::max_element(radii.begin(), radii.end());
  const double reach = 2.0 * rmax + std::max(0.0, gap_tol);
  const PairGrid grid(centres, reach);
  std::vector<int> z(centres.size(), 0);
  for (std::size_t i = 0; i < centres.size(); ++i) {
    grid.near(centres[i], reach, [&](std::int32_t j) {
      if (static_cast<std::size_t>(j) <= i) return;
      const double lim = radii[i] + radii[j] + gap_tol;
      if (norm2(centres[j] - centres[i]) <= lim * lim) {
        ++z[i];
        ++z[j];
        ++out.n_contacts;
      }
    });
  }
  std::size_t sum = 0;
  for (std::size_t i = 0; i < centres.size(); ++i) {
    if (!region.contains(centres[i])) continue;
    ++out.n_spheres;
    sum += z[i];
    if (static_cast<std::size_t>(z[i]) >= out.histogram.size()) out.histogram.resize(z[i] + 1, 0);
    ++out.histogram[z[i]];
  }
  out.mean = out.n_spheres ? static_cast<double>(sum) / static_cast<double>(out.n_spheres) : 0.0;
  return out;
}

Rdf radial_distribution(const std::vector<Vec3>& centres, const Box3& region, double r_max,
                        int bins) {
  Rdf out;
  if (bins <= 0 || !(r_max > 0.0) || region.volume() <= 0.0) return out;
  const double dr = r_max / bins;
  out.r.resize(bins);
  out.g.assign(bins, 0.0);
  for (int k = 0; k < bins; ++k) out.r[k] = (k + 0.5) * dr;
  std::vector<Vec3> inside;
  for (const auto& p : centres)
    if (region.contains(p)) inside.push_back(p);
  out.density = static_cast<double>(inside.size()) / region.volume();
  const Box3 core{region.lo + Vec3{r_max, r_max, r_max}, region.hi - Vec3{r_max, r_max, r_max}};
  if (inside.empty() || core.volume() <= 0.0) return out;
  const PairGrid grid(inside, r_max);
  std::vector<double> count(bins, 0.0);
  for (std::size_t i = 0; i < inside.size(); ++i) {
    if (!core.contains(inside[i])) continue;
    ++out.n_ref;
    grid.near(inside[i], r_max, [&](std::int32_t j) {
      if (static_cast<std::size_t>(j) == i) return;
      const double d = norm(inside[j] - inside[i]);
      if (d < r_max) count[static_cast<std::size_t>(d / dr)] += 1.0;
    });
  }
  if (out.n_ref == 0 || out.density <= 0.0) return out;
  for (int k = 0; k < bins; ++k) {
    const double r0 = k * dr, r1 = (k + 1) * dr;
    const double shell = 4.0 / 3.0 * kPi * (r1 * r1 * r1 - r0 * r0 * r0);
    out.g[k] = count[k] / (static_cast<double>(out.n_ref) * out.density * shell);
  }
  return out;
}

}  // namespace tiltdem
