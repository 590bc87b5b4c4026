#include "prepare/tangent.hpp"

#include <algorithm>
#include <cmath>

namespace tiltdem {

namespace {

bool finite(const Vec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

// Packs two candidate points, drops non-finite ones and sorts by decreasing z. Two solutions of
// equal height (z differing by less than 1e-9 of their separation, e.g. both on the floor) keep
// the solver's order, which depends only on the order of the supports; callers rely on this to
// follow the same branch when they change r.
TangentSolutions make_pair_sorted(const Vec3& p0, const Vec3& p1, bool single) {
  TangentSolutions s;
  if (finite(p0)) s.p[s.count++] = p0;
  if (!single && finite(p1)) s.p[s.count++] = p1;
  if (s.count == 2 && s.p[1].z > s.p[0].z && (s.p[1].z - s.p[0].z) > 1e-9 * norm(s.p[1] - s.p[0])) {
    std::swap(s.p[0], s.p[1]);
  }
  return s;
}

// One Newton step on F_k(p) = |p - c_k|^2 - d_k^2 for three spheres, taken only when the residual
// exceeds 1e-13 d^2 (a distance error ~5e-14 d) and kept only if it reduces it. Trilateration can
// lose digits through cancellation in x, y and z^2; the step restores them where the Jacobian is
// well conditioned.
Vec3 polish_sss(const Vec3& p, const std::array<Vec3, 3>& c, const std::array<double, 3>& d) {
  std::array<Vec3, 3> g;
  std::array<double, 3> f;
  double res0 = 0.0;
  for (int k = 0; k < 3; ++k) {
    g[k] = p - c[k];
    f[k] = norm2(g[k]) - d[k] * d[k];
    res0 = std::max(res0, std::abs(f[k]));
  }
  if (res0 <= 1e-13 * d[0] * d[0]) return p;
  // Solve 2 G delta = -f with G rows g_k (Cramer's rule).
  const Vec3 c12 = cross(g[1], g[2]);
  const double det = dot(g[0], c12);
  const double scale = norm(g[0]) * norm(g[1]) * norm(g[2]);
  if (!(std::abs(det) > 1e-6 * scale)) return p;
  const Vec3 c20 = cross(g[2], g[0]);
  const Vec3 c01 = cross(g[0], g[1]);
  const Vec3 delta = (-0.5 / det) * (f[0] * c12 + f[1] * c20 + f[2] * c01);
  const Vec3 q = p + delta;
  double res1 = 0.0;
  for (int k = 0; k < 3; ++k) res1 = std::max(res1, std::abs(norm2(q - c[k]) - d[k] * d[k]));
  return (finite(q) && res1 < res0) ? q : p;
}

double cross2(double ax, double ay, double bx, double by) {
  return ax * by - ay * bx;
}

}  // namespace

TangentSolutions SssFrame::solve(double r, bool polish) const {
  double x, y, z;
  if (!coords(r, x, y, z)) return {};
  const Vec3 base = c_[0] + x * ex_ + y * ey_;
  Vec3 p0 = base + z * ez_;
  Vec3 p1 = base - z * ez_;
  if (polish) {
    const std::array<double, 3> ds = {R_[0] + r, R_[1] + r, R_[2] + r};
    p0 = polish_sss(p0, c_, ds);
    p1 = polish_sss(p1, c_, ds);
  }
  return make_pair_sorted(p0, p1, z == 0.0);
}

TangentSolutions tangent_sss(const SphereSupport& a, const SphereSupport& b, const SphereSupport& c,
                             double r) {
  return SssFrame(a, b, c).solve(r);
}

TangentSolutions tangent_ssp(const SphereSupport& a, const SphereSupport& b, const PlaneSupport& q,
                             double r) {
  const double d1 = a.R + r, d2 = b.R + r;
  if (!(d1 > 0.0 && d2 > 0.0)) return {};
  const Vec3 ab = b.c - a.c;
  const double D2 = norm2(ab);
  if (!(D2 > 1e-24 * d1 * d1)) return {};  // coincident centres
  const double D = std::sqrt(D2);
  const Vec3 u = ab / D;
  const double al = (d1 * d1 - d2 * d2 + D2) / (2.0 * D);
  const double rho2 = d1 * d1 - al * al;
  if (!(rho2 >= 0.0)) return {};
  const double rho = std::sqrt(rho2);
  const Vec3 cc = a.c + al * u;
  const double hp = q.offset + r;
  const Vec3 w = q.n - dot(q.n, u) * u;
  const double wn = norm(w);
  if (!(wn > 1e-10)) return {};  // plane normal along the line of centres: no or infinitely many
  if (!(rho > 1e-14 * d1)) {
    // The two spheres just touch: the circle is a point.
    if (std::abs(hp - dot(cc, q.n)) <= 1e-12 * d1) return make_pair_sorted(cc, cc, true);
    return {};
  }
  const Vec3 e1 = w / wn;
  const Vec3 e2 = cross(u, e1);
  const double cphi = (hp - dot(cc, q.n)) / (rho * wn);
  if (!(std::abs(cphi) <= 1.0)) return {};
  const double sphi = std::sqrt(std::max(0.0, 1.0 - cphi * cphi));
  const Vec3 mid = cc + (rho * cphi) * e1;
  if (sphi == 0.0) return make_pair_sorted(mid, mid, true);
  return make_pair_sorted(mid + (rho * sphi) * e2, mid - (rho * sphi) * e2, false);
}

TangentSolutions tangent_spp(const SphereSupport& a, const PlaneSupport& q1, const PlaneSupport& q2,
                             double r) {
  const double d1 = a.R + r;
  if (!(d1 > 0.0)) return {};
  const Vec3 t = cross(q1.n, q2.n);
  const double t2 = norm2(t);
  if (!(t2 > 1e-20)) return {};  // parallel planes
  const double h1 = q1.offset + r, h2 = q2.offset + r;
  const Vec3 p0 = (h1 * cross(q2.n, t) + h2 * cross(t, q1.n)) / t2;
  const Vec3 th = t / std::sqrt(t2);
  const Vec3 rel = a.c - p0;
  const double s0 = dot(th, rel);
  const double perp2 = norm2(rel - s0 * th);
  const double disc = d1 * d1 - perp2;
  if (!(disc >= 0.0)) return {};
  const double s = std::sqrt(disc);
  if (s == 0.0) return make_pair_sorted(p0 + s0 * th, p0, true);
  return make_pair_sorted(p0 + (s0 + s) * th, p0 + (s0 - s) * th, false);
}

std::optional<Vec3> tangent_ppp(const PlaneSupport& q1, const PlaneSupport& q2,
                                const PlaneSupport& q3, double r) {
  const Vec3 c23 = cross(q2.n, q3.n);
  const double det = dot(q1.n, c23);
  if (!(std::abs(det) > 1e-10)) return std::nullopt;
  const Vec3 p = ((q1.offset + r) * c23 + (q2.offset + r) * cross(q3.n, q1.n) +
                  (q3.offset + r) * cross(q1.n, q2.n)) /
                 det;
  if (!finite(p)) return std::nullopt;
  return p;
}

Vec3 contact_point(const SphereSupport& s, const Vec3& p) {
  const Vec3 d = p - s.c;
  const double n = norm(d);
  if (!(n > 0.0)) return s.c;
  return s.c + (s.R / n) * d;
}

Vec3 contact_point(const PlaneSupport& q, const Vec3& p, double r) {
  return p - r * q.n;
}

namespace {

// Barycentric coordinates of the vertical projection of p in the projected triangle q; false if
// the projected triangle is degenerate. scale is the longest projected edge from q[0].
bool projected_barycentric(const Vec3& p, const std::array<Vec3, 3>& q, std::array<double, 3>& l,
                           double& scale) {
  const double ax = q[1].x - q[0].x, ay = q[1].y - q[0].y;
  const double bx = q[2].x - q[0].x, by = q[2].y - q[0].y;
  const double area2 = cross2(ax, ay, bx, by);
  const double scale2 = std::max({ax * ax + ay * ay, bx * bx + by * by, 1e-300});
  scale = std::sqrt(scale2);
  if (!(std::abs(area2) > 1e-12 * scale2)) return false;
  const double px = p.x - q[0].x, py = p.y - q[0].y;
  l[1] = cross2(px, py, bx, by) / area2;
  l[2] = cross2(ax, ay, px, py) / area2;
  l[0] = 1.0 - l[1] - l[2];
  return true;
}

}  // namespace

double stability_margin(const Vec3& p, const std::array<Vec3, 3>& q) {
  std::array<double, 3> l{};
  double scale = 0.0;
  if (!projected_barycentric(p, q, l, scale)) return -1e300;
  return std::min({l[0], l[1], l[2]});
}

bool is_gravitationally_stable(const Vec3& p, const std::array<Vec3, 3>& q, double tol) {
  std::array<double, 3> l{};
  double scale = 0.0;
  if (!projected_barycentric(p, q, l, scale)) return false;
  if (!(l[0] >= -tol && l[1] >= -tol && l[2] >= -tol)) return false;
  // The support triangle must pass below p (the sphere rests on it rather than hanging under it).
  const double zt = l[0] * q[0].z + l[1] * q[1].z + l[2] * q[2].z;
  return zt <= p.z + tol * scale;
}

}  // namespace tiltdem
