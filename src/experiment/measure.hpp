#pragma once
// Per-snapshot observables of the tilting experiment (PHYSICS.md §8.1–8.3, §8.6): surface slope
// estimator, kinetic energies, mean speeds, velocity classes, displacements. Pure functions of the
// particle state, no engine dependency. Everything is in the box frame (base [0,Lx]x[0,Ly], floor
// z = 0, downhill = +x) and in whatever unit system the particles use; angles are in degrees.
// Definitions, defaults and the sign convention are documented in docs/measurements.md.
#include <cstddef>
#include <cstdint>
#include <deque>
#include <span>
#include <vector>

#include "core/particles.hpp"

namespace tiltdem {

/// Geometry of the surface-slope estimator, every length in multiples of the mean radius R̄.
struct SurfaceParams {
  double bin_width = 2.0;     ///< w_x: width of the bins along x
  double column_width = 2.0;  ///< width of the columns along y inside each bin
  double wall_exclusion =
      2.0;             ///< bins closer than this to the x-walls (x = 0, x = Lx) are dropped
  double depth = 1.0;  ///< a sphere is "topmost" if z_i + R_i >= z_top,cell - depth
};

/// Result of surface_slope(). `valid` is false when fewer than two bins hold surface grains; then
/// beta_deg, slope, intercept and residual are NaN (the surface mask is still filled).
struct SurfaceFit {
  bool valid = false;
  double beta_deg = 0.0;   ///< β = atan(b): surface angle w.r.t. the box base, degrees
  double slope = 0.0;      ///< b of h = a + b x
  double intercept = 0.0;  ///< a of h = a + b x (height at x = 0)
  double residual = 0.0;   ///< RMS of (h_b − a − b x_b) over the fitted bins
  std::size_t n_bins = 0;  ///< bins that entered the fit (those holding at least one surface grain)
  std::size_t n_bins_total = 0;       ///< bins laid out between the wall exclusions
  std::size_t n_columns = 0;          ///< columns per bin along y
  std::size_t n_surface = 0;          ///< number of surface grains (ones in `surface`)
  std::vector<std::uint8_t> surface;  ///< per particle slot: 1 if selected as a surface grain
  std::vector<double> bin_x;          ///< per fitted bin: mean x of its surface grains
  std::vector<double> bin_h;          ///< per fitted bin: mean z of its surface grains (h_b)
};

/// Surface slope estimator of PHYSICS §8.1 (see docs/measurements.md for the exact layout of bins
/// and columns). lx, ly: box base; mean_radius: R̄ that scales every length in `params`.
SurfaceFit surface_slope(const Particles& p, double lx, double ly, double mean_radius,
                         const SurfaceParams& params = {});

/// θ_s = α − β: angle of the free surface w.r.t. the horizontal (degrees).
constexpr double surface_angle_deg(double alpha_deg, double beta_deg) {
  return alpha_deg - beta_deg;
}

/// Thresholds and scales of compute_observables(), in the particles' unit system.
struct ObservableParams {
  double v1 = 1.0e-4;           ///< velocity-class unit (PHYSICS §8.3: 0.1 mm/s in SI)
  double move_distance = 1e-4;  ///< δ_move: a grain "moved" if |x − x0| > δ_move (0.1 D̄)
  double gravity = 9.81;        ///< |g|, for the normalised kinetic energy
  double mean_radius = 0.5e-3;  ///< R̄; D̄ = 2 R̄ in the normalisation
};

/// Observables of one snapshot; counts of surface grains refer to the mask given.
struct Observables {
  std::size_t n = 0;                ///< grains
  std::size_t n_surface = 0;        ///< surface grains (mask entries set)
  double ek = 0.0;                  ///< Σ ½ m|v|² + ½ I|ω|², I = 2/5 m R²
  double ek_rot = 0.0;              ///< rotational part of ek
  double ek_surface = 0.0;          ///< ek restricted to surface grains
  double ek_norm = 0.0;             ///< e_k = ek / (n m̄ g D̄)
  double ek_surface_norm = 0.0;     ///< ek_surface / (n_surface m̄ g D̄) (0 if no surface grain)
  double mean_mass = 0.0;           ///< m̄ over all grains
  double mean_speed = 0.0;          ///< ⟨|v|⟩ over all grains
  double mean_speed_surface = 0.0;  ///< ⟨|v|⟩ over surface grains (0 if none)
  double max_speed = 0.0;
  std::size_t n_slow = 0;          ///< |v| < v1
  std::size_t n_medium = 0;        ///< v1 <= |v| < 2 v1
  std::size_t n_fast = 0;          ///< |v| >= 2 v1
  std::size_t n_fast_surface = 0;  ///< surface grains with |v| >= 2 v1
  std::size_t n_moved = 0;         ///< |x − x0| > δ_move
  double sum_displacement = 0.0;   ///< Σ |x − x0|
  double max_displacement = 0.0;
};

/// All observables in one pass. `surface` is a per-slot mask (SurfaceFit::surface) or empty (no
/// surface grains). Throws std::invalid_argument if the mask or reference positions have the wrong
/// size.
Observables compute_observables(const Particles& p, std::span<const std::uint8_t> surface,
                                const ObservableParams& params);

/// dβ/dα by a backward finite difference over a tilt window (PHYSICS §8.1: 0.5°). Each push()
/// returns (β_n − β_k)/(α_n − α_k) with k the latest earlier sample such that α_n − α_k >= window
/// (to 1e-9 degree), or NaN while no such sample exists. During a rest (α constant) the reference
/// sample stays the one from the last window of tilt, so the value stays defined. Assumes α
/// non-decreasing; samples older than the reference are discarded, so memory stays bounded by one
/// window.
class SlopeDerivative {
 public:
  explicit SlopeDerivative(double window_deg = 0.5);

  double push(double alpha_deg, double beta_deg);
  double window() const { return window_; }
  std::size_t size() const { return alpha_.size(); }

  /// Exact state for checkpoints; from_values() throws std::invalid_argument on a malformed vector.
  std::vector<double> to_values() const;
  static SlopeDerivative from_values(std::span<const double> values);

 private:
  double window_;
  std::deque<double> alpha_, beta_;
};

}  // namespace tiltdem
