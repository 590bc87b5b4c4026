#pragma once
// Packing statistics of a set of spheres in a box [0,lx]x[0,ly]x[0,∞): bulk solid fraction,
// coordination number and radial distribution function. Any consistent length unit.
//
// Solid fraction: the sampled region is an axis-aligned box; each sphere contributes the volume
// of its intersection with that box, computed by integrating the exact area of a disk ∩ rectangle
// over z with Gauss–Legendre quadrature on the pieces between the heights where the slice
// changes topology, each piece mapped to remove the endpoint singularity (relative error < 1e-10
// per sphere, checked against caps and octants; spheres fully inside or outside are exact).
#include <cstddef>
#include <vector>

#include "core/vec3.hpp"

namespace tiltdem {

struct Box3 {
  Vec3 lo, hi;
  double volume() const;
  bool contains(const Vec3& p) const;
};

/// Area of the disk (centre (cx, cy), radius rho) inside the rectangle [x0,x1]x[y0,y1] (exact).
double disk_rectangle_area(double cx, double cy, double rho, double x0, double x1, double y0,
                           double y1);
/// Volume of the sphere (c, r) inside the box b.
double sphere_box_volume(const Vec3& c, double r, const Box3& b);

/// Mean over columns (square, side `column`, tiling [0,lx]x[0,ly]) of the highest sphere top
/// z_i + R_i among the spheres whose centre lies in the column; empty columns are skipped.
double top_surface_height(const std::vector<Vec3>& centres, const std::vector<double>& radii,
                          double lx, double ly, double column);

struct BulkFractionParams {
  double margin = -1.0;  // distance kept from every wall and from the top; < 0: 3 mean diameters
  double column = -1.0;  // column width for the top surface; < 0: 1 mean diameter
};

struct BulkFraction {
  double phi = 0.0;  // solid volume / region volume
  Box3 region;       // x,y in [m, l - m], z in [m, top - m]
  double top = 0.0;  // top_surface_height
  double solid_volume = 0.0;
  std::size_t n_centres_inside = 0;
};

/// Solid fraction of the region more than `margin` from every wall (floor included) and below
/// top_surface_height − margin. phi = 0 and an empty region when the packing is too small.
BulkFraction bulk_solid_fraction(const std::vector<Vec3>& centres, const std::vector<double>& radii,
                                 double lx, double ly, const BulkFractionParams& prm = {});

struct Coordination {
  double mean = 0.0;                   // mean number of sphere–sphere contacts per counted sphere
  std::size_t n_spheres = 0;           // spheres counted (centre inside the region)
  std::size_t n_contacts = 0;          // pairs in contact (each once), all spheres
  std::vector<std::size_t> histogram;  // histogram[z] = counted spheres with z contacts
};

/// Two spheres are in contact when |c_i - c_j| - (R_i + R_j) <= gap_tol. Only spheres whose
/// centre lies in `region` are counted in the mean (pass a huge box for all); their partners may
/// lie anywhere.
Coordination coordination(const std::vector<Vec3>& centres, const std::vector<double>& radii,
                          double gap_tol, const Box3& region);

struct Rdf {
  std::vector<double> r;  // bin centres
  std::vector<double> g;
  std::size_t n_ref = 0;  // reference spheres (centre at least r_max inside the region)
  double density = 0.0;   // number density of centres in the region
};

/// g(r) for centre distances in [0, r_max) in `bins` bins: pair counts around the reference
/// spheres divided by n_ref · density · shell volume.
Rdf radial_distribution(const std::vector<Vec3>& centres, const Box3& region, double r_max,
                        int bins);

}  // namespace tiltdem
