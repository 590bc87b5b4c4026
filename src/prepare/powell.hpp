#pragma once
// Powell-type sequential deposition of spheres in a box (PHYSICS.md §7.1; Powell, Powder Technol.
// 25:45, 1980; [Oger] §3.4.1). Spheres are placed one at a time, without dynamics, each one
// touching three supports (spheres, side walls or the floor) and resting stably on them.
//
// Lengths are in any consistent unit (the caller chooses). The algorithm and its choices are
// described in docs/deposition.md.
#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "core/vec3.hpp"
#include "prepare/tangent.hpp"

namespace tiltdem {

/// Support codes stored in DepositionResult::supports: a value >= 0 is the index of a sphere
/// placed earlier; negative values are the box planes.
inline constexpr int kSupportFloor = -1;   // z = 0
inline constexpr int kSupportWallX0 = -2;  // x = 0
inline constexpr int kSupportWallX1 = -3;  // x = lx
inline constexpr int kSupportWallY0 = -4;  // y = 0
inline constexpr int kSupportWallY1 = -5;  // y = ly
inline constexpr int kSupportNone = -100;  // unused slot (only the very first sphere has these)

struct DepositionParams {
  double lx = 0.0,
         ly = 0.0;           // box base [0,lx]x[0,ly], floor z = 0, side walls x = 0, lx, y = 0, ly
  double mean_radius = 0.0;  // R̄
  double dispersion = 0.0;   // σ_R in [0, 0.3]: radii uniform in [R̄(1-σ), R̄(1+σ)]
  std::size_t n_max = 0;     // stop after this many spheres
  double max_height = std::numeric_limits<double>::infinity();  // or when the window base
                                                                // reaches this centre height
  double layer_thickness_fraction = 0.1;                        // window thickness Δ / R̄
  /// How far below the window base h a new centre may still go, / R̄. PHYSICS.md §7.1 reads
  /// [h, h + Δ] (depth 0); the default (infinite: the window is a rising ceiling) keeps the
  /// crevices that new spheres open just below h. See docs/deposition.md for measurements.
  double window_depth_fraction = std::numeric_limits<double>::infinity();
  int n_fail = 200;                // consecutive failed attempts before the window rises
  bool lowest_of_attempt = false;  // accept the lowest valid position of an attempt
  /// true: after n_fail consecutive failures every candidate of the window is tested and the
  /// window rises only if none fits (the n_fail -> infinity limit, default). false: the window
  /// rises after n_fail failures, literally as in PHYSICS.md §7.1 (can outrun the surface and
  /// leave voids; see docs/deposition.md).
  bool exhaust_window = true;
  std::uint64_t seed = 1;
};

/// Counters describing how the deposition went (diagnostics only).
struct DepositionStats {
  std::size_t attempts = 0;  // upper-layer attempts (one random support sphere each)
  std::size_t failed_attempts = 0;
  std::size_t evaluations = 0;         // exact tangent-position evaluations during attempts
  std::size_t pockets_created = 0;     // candidate positions stored
  std::size_t window_rises = 0;        // number of times h was raised by the window thickness
  std::size_t window_scans = 0;        // exhaustive tests of a window (exhaust_window)
  std::size_t max_active_pockets = 0;  // largest candidate list of a window
  double first_window_base = 0.0;
  double final_window_base = 0.0;
};

struct DepositionResult {
  std::vector<Vec3> centres;  // in placement order
  std::vector<double> radii;
  /// Per sphere, the three supports it touched when placed (codes above; sphere supports come
  /// first). Spheres [0, floor_count) form the floor layer: their supports are two spheres or
  /// side walls and the floor; sphere 0 is placed at random and has {floor, none, none}.
  std::vector<std::array<int, 3>> supports;
  double floor_areal_fraction = 0.0;  // Σ π r_i² / (lx ly) over the floor layer
  std::size_t floor_count = 0;
  DepositionStats stats;
};

/// Throws std::invalid_argument naming the offending field when the parameters are unusable.
void validate(const DepositionParams& p);

/// Runs the deposition. Deterministic for given parameters (including the seed).
DepositionResult deposit_powell(const DepositionParams& p);

/// The box plane with the given support code (kSupportFloor .. kSupportWallY1).
PlaneSupport box_plane(int code, double lx, double ly);

/// Geometry of one placement, recomputed from a result (used by the tests).
struct PlacementCheck {
  int n_supports = 0;            // valid support codes
  bool supports_precede = true;  // every sphere support was placed earlier
  double max_residual =
      0.0;  // max |distance - (r + R)| over the supports (|n·p - o - r| for planes)
  bool rests_on_floor = false;  // one support is the floor
  bool stable = false;  // on the floor, or the triangle criterion of is_gravitationally_stable
  double margin = 0.0;  // stability_margin of the contact triangle (0 for floor spheres)
};
PlacementCheck check_placement(const DepositionResult& res, std::size_t i, double lx, double ly);

}  // namespace tiltdem
