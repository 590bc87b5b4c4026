#pragma once
// Avalanche and precursor detection over the measurement time series (PHYSICS.md §8.4–8.5).
// A small state machine fed one sample per output; its whole state is plain data that
// to_values()/from_values() store exactly, so a resumed run finds the same events.
// Definitions, defaults and the sign of dβ/dα are documented in docs/measurements.md.
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace tiltdem {

/// Thresholds, in the unit system of the samples (defaults: SI, v1 = 0.1 mm/s).
struct DetectorConfig {
  double v_on = 1.0e-3;                  ///< onset needs ⟨|v|⟩ > v_on (10 v1)
  double dbeta_on = 0.5;                 ///< ... and dβ/dα > dbeta_on
  double v_off = 2.0e-4;                 ///< stop once ⟨|v|⟩ < v_off (2 v1) ...
  double quiet_time = 0.2;               ///< ... continuously for at least this time
  double precursor_fraction = 0.01;      ///< N_prec = max(min_count, ceil(fraction · n_surface))
  std::int64_t precursor_min_count = 1;  ///< lower bound of N_prec

  /// The PHYSICS §8.4 thresholds from the velocity-class unit v1: v_on = 10 v1, v_off = 2 v1.
  static DetectorConfig from_v1(double v1, double quiet_time = 0.2);
  /// Throws std::invalid_argument unless 0 < v_off <= v_on, quiet_time >= 0, fraction >= 0,
  /// min_count >= 0 (all finite).
  void validate() const;
  bool operator==(const DetectorConfig&) const = default;
};

/// One measurement sample. Counts of moved and ejected grains are cumulative since the start of
/// the tilt; dbeta_dalpha may be NaN (not yet defined), which never satisfies the onset test.
struct EventSample {
  double t = 0.0;              ///< time
  double alpha = 0.0;          ///< tilt angle α, degrees
  double theta_s = 0.0;        ///< surface angle θ_s = α − β, degrees
  double mean_speed = 0.0;     ///< ⟨|v|⟩ over all grains
  double dbeta_dalpha = 0.0;   ///< SlopeDerivative output
  std::int64_t n_moved = 0;    ///< grains with |x − x0| > δ_move
  std::int64_t n_ejected = 0;  ///< grains removed by the leaving box so far
  std::int64_t n_fast = 0;     ///< grains with |v| >= 2 v1
  std::int64_t n_surface = 0;  ///< surface grains (scales N_prec)
  bool operator==(const EventSample&) const = default;
};

/// One avalanche. Stop values refer to the first sample of the quiet period that ended it (the
/// moment the flow died out); the quiet period is confirmed `quiet_time` later at t_confirm.
struct Avalanche {
  std::int64_t index = 0;  ///< 0, 1, ... in order of onset
  bool finished = false;   ///< false: still running at the end of the series (stop = provisional)
  double t_onset = 0.0, alpha_onset = 0.0;
  double theta_m = 0.0;       ///< θ_s at onset
  double theta_s_peak = 0.0;  ///< max θ_s from re-arming to onset (inclusive)
  double t_stop = 0.0, alpha_stop = 0.0;
  double theta_r = 0.0;      ///< θ_s at the start of the confirmed quiet period
  double delta_theta = 0.0;  ///< θ_m − θ_r
  double duration = 0.0;     ///< t_stop − t_onset
  double t_confirm = 0.0;    ///< end of the quiet period (re-arm time); last sample if unfinished
  double peak_mean_speed = 0.0;
  std::int64_t peak_fast = 0;  ///< max n_fast during the avalanche
  std::int64_t n_moved = 0;    ///< increase of the moved-grain count, onset → t_confirm
  std::int64_t n_ejected = 0;  ///< grains ejected, onset → t_confirm
  bool operator==(const Avalanche&) const = default;
};

/// A burst of fast grains while no avalanche runs: n_fast >= N_prec on consecutive samples.
/// The interval is closed on samples: [t_start, t_end] are the first and last active samples.
struct Precursor {
  std::int64_t index = 0;
  std::int64_t before_avalanche = 0;  ///< index of the avalanche that follows it
  bool finished = false;              ///< false: still active at the end of the series
  bool ended_by_onset = false;        ///< the burst ran into an avalanche onset
  double t_start = 0.0, alpha_start = 0.0, theta_s_start = 0.0;
  double t_end = 0.0, alpha_end = 0.0, theta_s_end = 0.0;
  double t_peak = 0.0, alpha_peak = 0.0;
  std::int64_t peak_count = 0;  ///< max n_fast in the burst
  std::int64_t threshold = 0;   ///< N_prec at the first sample
  std::int64_t n_samples = 0;
  bool operator==(const Precursor&) const = default;
};

/// The detector's complete state (plain data).
struct DetectorState {
  bool have_sample = false;
  EventSample last{};           ///< last sample fed
  bool running = false;         ///< an avalanche is in progress (`current`)
  bool armed_seen = false;      ///< at least one armed sample since re-arming
  double theta_s_peak = 0.0;    ///< max θ_s over those samples (valid once armed_seen)
  bool precursor_open = false;  ///< `open_precursor` is being extended
  Precursor open_precursor{};
  Avalanche current{};
  std::int64_t moved_at_onset = 0, ejected_at_onset = 0;
  bool quiet = false;  ///< running and ⟨|v|⟩ < v_off since quiet_t
  double quiet_t = 0.0, quiet_alpha = 0.0, quiet_theta = 0.0;
  std::vector<Avalanche> avalanches;  ///< finished
  std::vector<Precursor> precursors;  ///< closed
  bool operator==(const DetectorState&) const = default;
};

struct EventResult {
  std::vector<Avalanche> avalanches;
  std::vector<Precursor> precursors;
};

class AvalancheDetector {
 public:
  explicit AvalancheDetector(const DetectorConfig& config = {});

  /// Feeds the next sample; t must increase strictly (std::invalid_argument otherwise).
  void push(const EventSample& s);

  /// Everything found so far plus, flagged unfinished, an avalanche or precursor still open at
  /// the last sample. Does not change the state: calling it mid-run and continuing is fine.
  EventResult finalize() const;

  /// N_prec for a given number of surface grains.
  std::int64_t precursor_threshold(std::int64_t n_surface) const;

  const DetectorConfig& config() const { return config_; }
  const DetectorState& state() const { return state_; }
  bool running() const { return state_.running; }
  const std::vector<Avalanche>& avalanches() const { return state_.avalanches; }
  const std::vector<Precursor>& precursors() const { return state_.precursors; }

  /// Exact serialisation of configuration and state. from_values() throws std::invalid_argument
  /// on a malformed vector or when `config` differs from the stored one.
  std::vector<double> to_values() const;
  static AvalancheDetector from_values(const DetectorConfig& config,
                                       std::span<const double> values);

 private:
  void push_armed(const EventSample& s);
  void push_running(const EventSample& s);
  void close_precursor(bool ended_by_onset);
  void stop(const EventSample& s);

  DetectorConfig config_;
  DetectorState state_;
};

/// The events of these samples (a detector fed them in order, then finalized): what a run that
/// measured them found, or, with other thresholds, what it would have found (`tiltdem events`).
/// Throws std::invalid_argument where t does not increase.
EventResult detect_events(std::span<const EventSample> samples, const DetectorConfig& config);

/// events.csv (docs/formats.md): the avalanches, then the precursors, one row each.
std::string events_csv(const EventResult& ev);

}  // namespace tiltdem
