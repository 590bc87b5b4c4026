#pragma once
// Planar walls of the box. A wall is the half-space boundary {p : dot(p - origin, normal) = 0}
// with `normal` pointing into the box. A wall may have a finite height: it acts only on spheres
// whose centre is at z <= top (used for the downhill lip of the leaving-box variant).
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
