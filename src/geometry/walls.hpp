#pragma once
// Planar walls of the box. A wall is the half-space boundary {p : dot(p - origin, normal) = 0}
// with `normal` pointing into the box. A wall may have a finite height `top` (the downhill lip of
// the leaving-box variant, a vertical wall): it is then a plate of zero thickness with an edge at
// z = top, which a sphere touches on either face or on the edge (Wall::contact).
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "core/vec3.hpp"

namespace tiltdem {

struct Wall {
  Vec3 normal;                                           // unit, into the box
  double offset = 0.0;                                   // dot(p, normal) = offset on the wall
  double top = std::numeric_limits<double>::infinity();  // acts only for centres with z <= top
  std::string name;

  /// Signed distance of point p from the wall plane (> 0 inside the box).
  double distance(const Vec3& p) const { return dot(p, normal) - offset; }

  /// Where a sphere centred at p would touch the wall: the unit vector `n` from the centre
  /// towards the contact point, and the distance `gap_distance` from the centre to that point
  /// (overlap = R - gap_distance).
  ///  - a wall of infinite height: n = -normal, gap_distance = distance(p) (a full wall pushes
  ///    a centre that got outside back in);
  ///  - a lip (finite top, normal horizontal), centre at z <= top: the face the centre is on
  ///    (inner face n = -normal, outer face n = +normal, gap_distance = |distance(p)|);
  ///  - a lip, centre above the top: the edge line (the closest point of the plane at z = top).
  /// A grain that rolls over the lip of a leaving box is so carried over the edge and, once past
  /// it, pushed away from the outer face, instead of meeting the plane from behind.
  struct Touch {
    Vec3 n;
    double gap_distance;
  };
  Touch contact(const Vec3& p) const {
    const double d = distance(p);
    if (!(top < std::numeric_limits<double>::infinity())) return {-normal, d};
    if (p.z <= top) return d >= 0.0 ? Touch{-normal, d} : Touch{normal, -d};
    const Vec3 edge{p.x - d * normal.x, p.y - d * normal.y, top};  // plane point at z = top
    const Vec3 u = edge - p;
    const double len = std::sqrt(dot(u, u));
    if (!(len > 0.0)) return {-normal, 0.0};
    return {(1.0 / len) * u, len};
  }
};

/// Box of base [0, lx] x [0, ly], floor z = 0, open top: floor, x = 0, x = lx, y = 0, y = ly.
struct Box {
  double lx = 1.0, ly = 1.0, height = 1.0;
  std::vector<Wall> walls() const;
};

enum WallIndex : int { wall_floor = 0, wall_x0 = 1, wall_x1 = 2, wall_y0 = 3, wall_y1 = 4 };

inline std::vector<Wall> Box::walls() const {
  return {
      {{0, 0, 1}, 0.0, std::numeric_limits<double>::infinity(), "floor"},
      {{1, 0, 0}, 0.0, std::numeric_limits<double>::infinity(), "x0"},
      {{-1, 0, 0}, -lx, std::numeric_limits<double>::infinity(), "x1 (downhill)"},
      {{0, 1, 0}, 0.0, std::numeric_limits<double>::infinity(), "y0"},
      {{0, -1, 0}, -ly, std::numeric_limits<double>::infinity(), "y1"},
  };
}

}  // namespace tiltdem
