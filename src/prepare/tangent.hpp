#pragma once
// Tangent-position solvers for sequential (Powell-type) deposition, PHYSICS.md §7.1 step 3.
//
// A new sphere of radius r must touch three supports. A support is either a sphere (centre c,
// radius R: the new centre p lies at |p - c| = R + r) or a plane (unit normal n pointing into the
// domain, offset o: the plane is n·x = o and the new centre lies at n·p = o + r). The three cases
// {sphere, sphere, sphere}, {sphere, sphere, plane} and {sphere, plane, plane} each have zero, one
// or two solutions; {plane, plane, plane} (a corner) has at most one.
//
// Every solver returns its solutions sorted by decreasing z (the "upper" solution first; two
// solutions of equal height keep an order that depends only on the order of the supports). A
// degenerate configuration (coincident centres, collinear supports, parallel planes, a plane
// normal parallel to the line of two centres) or a configuration with no real solution returns
// count == 0. No solver produces NaN or throws.
#include <algorithm>
#include <array>
#include <cmath>
#include <optional>

#include "core/vec3.hpp"

namespace tiltdem {

struct SphereSupport {
  Vec3 c;
  double R = 0.0;
};

/// Plane n·x = offset; n is a unit vector pointing into the region where centres may lie.
struct PlaneSupport {
  Vec3 n;
  double offset = 0.0;
};

/// Up to two tangent positions, p[0].z >= p[1].z.
struct TangentSolutions {
  int count = 0;
  std::array<Vec3, 2> p{};

  std::optional<Vec3> upper() const {
    if (count == 0) return std::nullopt;
    return p[0];
  }
};

/// Centres at distance R_k + r from three sphere centres (trilateration).
TangentSolutions tangent_sss(const SphereSupport& a, const SphereSupport& b, const SphereSupport& c,
                             double r);
/// The part of tangent_sss that does not depend on r (a frame built on the three centres), for
/// evaluating the same supports at several radii. solve(r) equals tangent_sss(a, b, c, r);
/// polish = false skips the Newton refinement (residuals then ~1e-13 relative instead of ~1e-15).
class SssFrame {
 public:
  SssFrame(const SphereSupport& a, const SphereSupport& b, const SphereSupport& c)
      : c_{a.c, b.c, c.c}, R_{a.R, b.R, c.R} {
    const Vec3 ab = b.c - a.c;
    const double D2 = norm2(ab);
    const Vec3 ac = c.c - a.c;
    const double scale2 = std::max(D2, norm2(ac));
    if (!(D2 > 1e-24 * scale2) || !(scale2 > 0.0)) return;  // coincident centres
    const double D = std::sqrt(D2);
    ex_ = ab * (1.0 / D);
    const double i = dot(ex_, ac);
    const Vec3 t = ac - i * ex_;
    const double j2 = norm2(t);
    if (!(j2 > 1e-20 * scale2)) return;  // collinear centres
    const double j = std::sqrt(j2);
    ey_ = t * (1.0 / j);
    ez_ = cross(ex_, ey_);
    D2_ = D2;
    inv_2D_ = 0.5 / D;
    ij2_ = i * i + j2;
    inv_2j_ = 0.5 / j;
    i_over_j_ = i / j;
    ok_ = std::isfinite(D2_ + inv_2D_ + ij2_ + inv_2j_ + i_over_j_);
  }
  bool ok() const { return ok_; }
  TangentSolutions solve(double r, bool polish = true) const;
  /// The solution solve(r, false) lists first when the two differ in height; false if none.
  /// For screening many radii: no polishing, no sorting of equal-height pairs.
  bool upper(double r, Vec3& p) const {
    double x, y, z;
    if (!coords(r, x, y, z)) return false;
    if (ez_.z < 0.0) z = -z;
    p = c_[0] + x * ex_ + y * ey_ + z * ez_;
    return true;
  }

 private:
  // Position in the frame: p = c0 + x ex + y ey ± z ez (PHYSICS.md §7.1 step 3).
  bool coords(double r, double& x, double& y, double& z) const {
    if (!ok_) return false;
    const double d1 = R_[0] + r, d2 = R_[1] + r, d3 = R_[2] + r;
    if (!(d1 > 0.0 && d2 > 0.0 && d3 > 0.0)) return false;
    x = (d1 * d1 - d2 * d2 + D2_) * inv_2D_;
    y = (d1 * d1 - d3 * d3 + ij2_) * inv_2j_ - i_over_j_ * x;
    const double z2 = d1 * d1 - x * x - y * y;
    if (!(z2 >= 0.0)) return false;
    z = std::sqrt(z2);
    return true;
  }

  std::array<Vec3, 3> c_;
  std::array<double, 3> R_;
  Vec3 ex_, ey_, ez_;
  double D2_ = 0.0, inv_2D_ = 0.0, ij2_ = 0.0, inv_2j_ = 0.0, i_over_j_ = 0.0;
  bool ok_ = false;
};

/// Centres at distance R_k + r from two sphere centres and at distance r from a plane.
TangentSolutions tangent_ssp(const SphereSupport& a, const SphereSupport& b, const PlaneSupport& q,
                             double r);
/// Centres at distance R + r from one sphere centre and at distance r from two planes.
TangentSolutions tangent_spp(const SphereSupport& a, const PlaneSupport& q1, const PlaneSupport& q2,
                             double r);
/// Centre at distance r from three planes (a corner).
std::optional<Vec3> tangent_ppp(const PlaneSupport& q1, const PlaneSupport& q2,
                                const PlaneSupport& q3, double r);

/// Contact point of a sphere of radius r centred at p with a sphere support.
Vec3 contact_point(const SphereSupport& s, const Vec3& p);
/// Contact point of a sphere of radius r centred at p with a plane support.
Vec3 contact_point(const PlaneSupport& q, const Vec3& p, double r);

/// Gravitational stability of a sphere centred at p resting on three contact points q
/// (PHYSICS.md §7.1 step 2 (iii)): the vertical projection of p lies inside the horizontal
/// projection of the triangle q0 q1 q2 and the triangle passes below p there (the sphere rests
/// on its supports rather than hanging under them). `tol` is a relative tolerance on the
/// barycentric coordinates. A triangle whose horizontal projection is degenerate is unstable.
bool is_gravitationally_stable(const Vec3& p, const std::array<Vec3, 3>& q, double tol = 1e-12);

/// Smallest barycentric coordinate of the vertical projection of p in the projected triangle q
/// (>= 0 inside); -1e300 when the projected triangle is degenerate. Exposed for diagnostics.
double stability_margin(const Vec3& p, const std::array<Vec3, 3>& q);

}  // namespace tiltdem
