#include "io/vtk.hpp"

#include <algorithm>
#include <cstring>
#include <sstream>

#include "io/atomic_file.hpp"

namespace tiltdem {

namespace {

void append_block(std::string& blob, const void* data, std::uint64_t nbytes) {
  const char* h = reinterpret_cast<const char*>(&nbytes);
  blob.append(h, sizeof nbytes);
  blob.append(reinterpret_cast<const char*>(data), nbytes);
}

}  // namespace

void write_vtp(const std::string& path, const VtkPoints& pts) {
  const std::size_t n = pts.positions.size();
  std::ostringstream xml;
  std::string blob;
  xml << "<?xml version=\"1.0\"?>\n"
      << "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" "
         "header_type=\"UInt64\">\n"
      << "  <PolyData>\n"
      << "    <Piece NumberOfPoints=\"" << n
      << "\" NumberOfVerts=\"0\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n";
  xml << "      <PointData>\n";
  for (const VtkField& f : pts.fields) {
    xml << "        <DataArray type=\"Float64\" Name=\"" << f.name << "\" NumberOfComponents=\""
        << f.components << "\" format=\"appended\" offset=\"" << blob.size() << "\"/>\n";
    append_block(blob, f.values.data(), f.values.size() * sizeof(double));
  }
  xml << "      </PointData>\n";
  xml << "      <Points>\n"
      << "        <DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"appended\" "
         "offset=\""
      << blob.size() << "\"/>\n"
      << "      </Points>\n";
  {
    std::vector<double> xyz(3 * n);
    for (std::size_t i = 0; i < n; ++i) {
      xyz[3 * i] = pts.positions[i].x;
      xyz[3 * i + 1] = pts.positions[i].y;
      xyz[3 * i + 2] = pts.positions[i].z;
    }
    append_block(blob, xyz.data(), xyz.size() * sizeof(double));
  }
  xml << "    </Piece>\n  </PolyData>\n  <AppendedData encoding=\"raw\">\n   _";
  std::string out = xml.str();
  out += blob;
  out += "\n  </AppendedData>\n</VTKFile>\n";
  write_file_atomic(path, out);
}

void write_walls_vtp(const std::string& path, double lx, double ly, double height,
                     double downhill_top) {
  const double hx = std::min(height, downhill_top);
  const double p[][3] = {
      {0, 0, 0},       {lx, 0, 0},       {lx, ly, 0}, {0, ly, 0},  // floor 0-3
      {0, 0, height},  {0, ly, height},                            // x0 top 4-5
      {lx, 0, hx},     {lx, ly, hx},                               // x1 top 6-7
      {lx, 0, height}, {lx, ly, height},                           // 8-9 (y walls top at x1)
  };
  const int polys[][4] = {{0, 1, 2, 3}, {0, 3, 5, 4}, {1, 2, 7, 6}, {0, 1, 8, 4}, {3, 2, 9, 5}};
  std::ostringstream xml;
  xml << "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" "
         "byte_order=\"LittleEndian\">\n  <PolyData>\n    <Piece NumberOfPoints=\"10\" "
         "NumberOfPolys=\"5\">\n      <Points>\n        <DataArray type=\"Float64\" "
         "NumberOfComponents=\"3\" format=\"ascii\">\n";
  for (const auto& q : p) xml << "          " << q[0] << ' ' << q[1] << ' ' << q[2] << '\n';
  xml << "        </DataArray>\n      </Points>\n      <Polys>\n        <DataArray "
         "type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n";
  for (const auto& q : polys)
    xml << "          " << q[0] << ' ' << q[1] << ' ' << q[2] << ' ' << q[3] << '\n';
  xml << "        </DataArray>\n        <DataArray type=\"Int64\" Name=\"offsets\" "
         "format=\"ascii\">\n          4 8 12 16 20\n        </DataArray>\n      </Polys>\n"
         "    </Piece>\n  </PolyData>\n</VTKFile>\n";
  write_file_atomic(path, xml.str());
}

void write_pvd(const std::string& path, const std::vector<PvdEntry>& entries) {
  std::ostringstream xml;
  xml.precision(10);
  xml << "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n"
      << "  <Collection>\n";
  for (const PvdEntry& e : entries)
    xml << "    <DataSet timestep=\"" << e.time << "\" part=\"0\" file=\"" << e.file << "\"/>\n";
  xml << "  </Collection>\n</VTKFile>\n";
  write_file_atomic(path, xml.str());
}

}  // namespace tiltdem
