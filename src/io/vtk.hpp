#pragma once
// ParaView-readable particle snapshots: VTK XML PolyData (.vtp, raw appended binary) and a .pvd
// collection index. Coordinates are written in SI in the box frame.
#include <cstdint>
#include <string>
#include <vector>

#include "core/vec3.hpp"

namespace tiltdem {

/// One named point-data array: 1 or 3 components, stored as float64, float32, int32 or uint8.
struct VtkField {
  std::string name;
  int components = 1;
  std::vector<double> values;  // size = n * components; written as Float64
};

struct VtkPoints {
  std::vector<Vec3> positions;  // SI
  std::vector<VtkField> fields;
};

/// Writes a .vtp file atomically (temporary file then rename). Throws std::runtime_error naming
/// the file on failure (e.g. a full disk).
void write_vtp(const std::string& path, const VtkPoints& pts);

/// Writes the walls of the box as quadrilaterals (SI, box frame).
void write_walls_vtp(const std::string& path, double lx, double ly, double height,
                     double downhill_top);

/// Collection index: (time or angle, relative file name) entries.
struct PvdEntry {
  double time;
  std::string file;
};
void write_pvd(const std::string& path, const std::vector<PvdEntry>& entries);

}  // namespace tiltdem
