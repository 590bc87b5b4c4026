#include "experiment/events.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace tiltdem {

namespace {

constexpr double kMagic = 7411.0;  // first value of a serialised detector
constexpr double kVersion = 1.0;

// Field lists, one per struct: the single source of the serialised order (used for writing and
// for reading, so the two cannot drift apart). A is T or const T.
template <class A, class F>
void visit_sample(A& s, F&& f) {
  f(s.t), f(s.alpha), f(s.theta_s), f(s.mean_speed), f(s.dbeta_dalpha);
  f(s.n_moved), f(s.n_ejected), f(s.n_fast), f(s.n_surface);
}

template <class A, class F>
void visit_avalanche(A& a, F&& f) {
  f(a.index), f(a.finished), f(a.t_onset), f(a.alpha_onset), f(a.theta_m), f(a.theta_s_peak);
  f(a.t_stop), f(a.alpha_stop), f(a.theta_r), f(a.delta_theta), f(a.duration), f(a.t_confirm);
  f(a.peak_mean_speed), f(a.peak_fast), f(a.n_moved), f(a.n_ejected);
}

template <class A, class F>
void visit_precursor(A& p, F&& f) {
  f(p.index), f(p.before_avalanche), f(p.finished), f(p.ended_by_onset);
  f(p.t_start), f(p.alpha_start), f(p.theta_s_start), f(p.t_end), f(p.alpha_end);
  f(p.theta_s_end), f(p.t_peak), f(p.alpha_peak), f(p.peak_count), f(p.threshold);
  f(p.n_samples);
}

template <class A, class F>
void visit_config(A& c, F&& f) {
  f(c.v_on), f(c.dbeta_on), f(c.v_off), f(c.quiet_time), f(c.precursor_fraction);
  f(c.precursor_min_count);
}

// Scalars of DetectorState (the two event vectors are written after, with their lengths).
template <class A, class F>
void visit_state_scalars(A& s, F&& f) {
  f(s.have_sample);
  visit_sample(s.last, f);
  f(s.running), f(s.armed_seen), f(s.theta_s_peak), f(s.precursor_open);
  visit_precursor(s.open_precursor, f);
  visit_avalanche(s.current, f);
  f(s.moved_at_onset), f(s.ejected_at_onset);
  f(s.quiet), f(s.quiet_t), f(s.quiet_alpha), f(s.quiet_theta);
}

struct Writer {
  std::vector<double>& out;
  void operator()(double v) const { out.push_back(v); }
  void operator()(std::int64_t v) const { out.push_back(static_cast<double>(v)); }
  void operator()(bool v) const { out.push_back(v ? 1.0 : 0.0); }
};

struct Reader {
  std::span<const double> in;
  std::size_t pos = 0;

  double next() {
    if (pos >= in.size()) throw std::invalid_argument("AvalancheDetector: state too short");
    return in[pos++];
  }
  void operator()(double& v) { v = next(); }
  void operator()(std::int64_t& v) {
    const double d = next();
    if (!(std::fabs(d) <= 0x1.0p53) || d != std::floor(d))
      throw std::invalid_argument("AvalancheDetector: malformed integer in state");
    v = static_cast<std::int64_t>(d);
  }
  void operator()(bool& v) {
    const double d = next();
    if (d != 0.0 && d != 1.0) throw std::invalid_argument("AvalancheDetector: malformed flag");
    v = d == 1.0;
  }
  std::size_t count() {
    std::int64_t n = 0;
    (*this)(n);
    if (n < 0 || static_cast<std::size_t>(n) > in.size() - pos)
      throw std::invalid_argument("AvalancheDetector: bad count in state");
    return static_cast<std::size_t>(n);
  }
};

}  // namespace

DetectorConfig DetectorConfig::from_v1(double v1, double quiet_time) {
  DetectorConfig c;
  c.v_on = 10.0 * v1;
  c.v_off = 2.0 * v1;
  c.quiet_time = quiet_time;
  return c;
}

void DetectorConfig::validate() const {
  const bool finite = std::isfinite(v_on) && std::isfinite(v_off) && std::isfinite(dbeta_on) &&
                      std::isfinite(quiet_time) && std::isfinite(precursor_fraction);
  if (!finite || !(v_off > 0.0) || !(v_off <= v_on) || !(quiet_time >= 0.0) ||
      !(precursor_fraction >= 0.0) || precursor_min_count < 0)
    throw std::invalid_argument(
        "DetectorConfig: need finite values, 0 < v_off <= v_on, quiet_time >= 0, "
        "precursor_fraction >= 0, precursor_min_count >= 0");
}

AvalancheDetector::AvalancheDetector(const DetectorConfig& config) : config_(config) {
  config_.validate();
}

std::int64_t AvalancheDetector::precursor_threshold(std::int64_t n_surface) const {
  // The 1e-9 keeps products that are integers up to rounding (0.01 · 800) from rounding up.
  const double scaled =
      std::ceil(config_.precursor_fraction * static_cast<double>(n_surface) - 1e-9);
  const auto n = static_cast<std::int64_t>(scaled);
  return n > config_.precursor_min_count ? n : config_.precursor_min_count;
}

void AvalancheDetector::push(const EventSample& s) {
  if (state_.have_sample && !(s.t > state_.last.t))
    throw std::invalid_argument("AvalancheDetector: sample times must increase strictly");
  if (state_.running)
    push_running(s);
  else
    push_armed(s);
  state_.last = s;
  state_.have_sample = true;
}

void AvalancheDetector::push_armed(const EventSample& s) {
  DetectorState& st = state_;
  st.theta_s_peak = st.armed_seen ? std::fmax(st.theta_s_peak, s.theta_s) : s.theta_s;
  st.armed_seen = true;

  if (s.mean_speed > config_.v_on && s.dbeta_dalpha > config_.dbeta_on) {
    if (st.precursor_open) close_precursor(true);
    Avalanche& a = st.current;
    a = Avalanche{};
    a.index = static_cast<std::int64_t>(st.avalanches.size());
    a.t_onset = s.t;
    a.alpha_onset = s.alpha;
    a.theta_m = s.theta_s;
    a.theta_s_peak = st.theta_s_peak;
    a.peak_mean_speed = s.mean_speed;
    a.peak_fast = s.n_fast;
    st.moved_at_onset = s.n_moved;
    st.ejected_at_onset = s.n_ejected;
    st.running = true;
    st.quiet = false;
    return;
  }

  const std::int64_t threshold = precursor_threshold(s.n_surface);
  if (s.n_fast < threshold) {
    if (st.precursor_open) close_precursor(false);
    return;
  }
  Precursor& p = st.open_precursor;
  if (!st.precursor_open) {
    p = Precursor{};
    p.index = static_cast<std::int64_t>(st.precursors.size());
    p.before_avalanche = static_cast<std::int64_t>(st.avalanches.size());
    p.t_start = s.t;
    p.alpha_start = s.alpha;
    p.theta_s_start = s.theta_s;
    p.threshold = threshold;
    st.precursor_open = true;
  }
  p.t_end = s.t;
  p.alpha_end = s.alpha;
  p.theta_s_end = s.theta_s;
  ++p.n_samples;
  if (s.n_fast > p.peak_count || p.n_samples == 1) {
    p.peak_count = s.n_fast;
    p.t_peak = s.t;
    p.alpha_peak = s.alpha;
  }
}

void AvalancheDetector::push_running(const EventSample& s) {
  DetectorState& st = state_;
  Avalanche& a = st.current;
  a.peak_mean_speed = std::fmax(a.peak_mean_speed, s.mean_speed);
  if (s.n_fast > a.peak_fast) a.peak_fast = s.n_fast;

  if (!(s.mean_speed < config_.v_off)) {
    st.quiet = false;
    return;
  }
  if (!st.quiet) {
    st.quiet = true;
    st.quiet_t = s.t;
    st.quiet_alpha = s.alpha;
    st.quiet_theta = s.theta_s;
  }
  // Relative tolerance so that sampled clocks (t = k·Δt) reach the quiet time exactly.
  const double eps = 1e-9 * (config_.quiet_time + std::fabs(s.t));
  if (s.t - st.quiet_t >= config_.quiet_time - eps) stop(s);
}

void AvalancheDetector::stop(const EventSample& s) {
  DetectorState& st = state_;
  Avalanche& a = st.current;
  a.finished = true;
  a.t_stop = st.quiet_t;
  a.alpha_stop = st.quiet_alpha;
  a.theta_r = st.quiet_theta;
  a.delta_theta = a.theta_m - a.theta_r;
  a.duration = a.t_stop - a.t_onset;
  a.t_confirm = s.t;
  a.n_moved = s.n_moved - st.moved_at_onset;
  a.n_ejected = s.n_ejected - st.ejected_at_onset;
  st.avalanches.push_back(a);
  st.running = false;
  st.quiet = false;
  st.armed_seen = false;  // re-arm: θ_s peak and precursors start afresh with the next sample
}

void AvalancheDetector::close_precursor(bool ended_by_onset) {
  DetectorState& st = state_;
  st.open_precursor.finished = true;
  st.open_precursor.ended_by_onset = ended_by_onset;
  st.precursors.push_back(st.open_precursor);
  st.precursor_open = false;
}

EventResult AvalancheDetector::finalize() const {
  const DetectorState& st = state_;
  EventResult r{st.avalanches, st.precursors};
  if (st.running) {
    Avalanche a = st.current;
    a.finished = false;
    a.t_stop = st.quiet ? st.quiet_t : st.last.t;
    a.alpha_stop = st.quiet ? st.quiet_alpha : st.last.alpha;
    a.theta_r = st.quiet ? st.quiet_theta : st.last.theta_s;
    a.delta_theta = a.theta_m - a.theta_r;
    a.duration = a.t_stop - a.t_onset;
    a.t_confirm = st.last.t;
    a.n_moved = st.last.n_moved - st.moved_at_onset;
    a.n_ejected = st.last.n_ejected - st.ejected_at_onset;
    r.avalanches.push_back(a);
  }
  if (st.precursor_open) {
    Precursor p = st.open_precursor;
    p.finished = false;
    r.precursors.push_back(p);
  }
  return r;
}

std::vector<double> AvalancheDetector::to_values() const {
  std::vector<double> out;
  Writer w{out};
  w(kMagic), w(kVersion);
  visit_config(config_, w);
  visit_state_scalars(state_, w);
  w(static_cast<std::int64_t>(state_.avalanches.size()));
  for (const Avalanche& a : state_.avalanches) visit_avalanche(a, w);
  w(static_cast<std::int64_t>(state_.precursors.size()));
  for (const Precursor& p : state_.precursors) visit_precursor(p, w);
  return out;
}

AvalancheDetector AvalancheDetector::from_values(const DetectorConfig& config,
                                                 std::span<const double> values) {
  Reader r{values};
  if (r.next() != kMagic || r.next() != kVersion)
    throw std::invalid_argument("AvalancheDetector: not a detector state (or other version)");
  DetectorConfig stored;
  visit_config(stored, r);
  if (!(stored == config))
    throw std::invalid_argument("AvalancheDetector: state was saved with other thresholds");
  AvalancheDetector d(config);
  DetectorState& st = d.state_;
  visit_state_scalars(st, r);
  st.avalanches.resize(r.count());
  for (Avalanche& a : st.avalanches) visit_avalanche(a, r);
  st.precursors.resize(r.count());
  for (Precursor& p : st.precursors) visit_precursor(p, r);
  if (r.pos != values.size()) throw std::invalid_argument("AvalancheDetector: trailing values");
  return d;
}

EventResult detect_events(std::span<const EventSample> samples, const DetectorConfig& config) {
  AvalancheDetector d(config);
  for (const EventSample& s : samples) d.push(s);
  return d.finalize();
}

std::string events_csv(const EventResult& ev) {
  std::ostringstream s;
  s.precision(10);
  s << "type,index,finished,t_start_s,alpha_start_deg,theta_start_deg,t_end_s,alpha_end_deg,"
       "theta_end_deg,duration_s,theta_m_deg,theta_r_deg,delta_theta_deg,n_moved,n_ejected,"
       "peak_fast\n";
  for (const Avalanche& a : ev.avalanches)
    s << "avalanche," << a.index << ',' << a.finished << ',' << a.t_onset << ',' << a.alpha_onset
      << ',' << a.theta_m << ',' << a.t_stop << ',' << a.alpha_stop << ',' << a.theta_r << ','
      << a.duration << ',' << a.theta_m << ',' << a.theta_r << ',' << a.delta_theta << ','
      << a.n_moved << ',' << a.n_ejected << ',' << a.peak_fast << '\n';
  for (const Precursor& p : ev.precursors)
    s << "precursor," << p.index << ',' << p.finished << ',' << p.t_start << ',' << p.alpha_start
      << ',' << p.theta_s_start << ',' << p.t_end << ',' << p.alpha_end << ',' << p.theta_s_end
      << ',' << (p.t_end - p.t_start) << ",,,,,," << p.peak_count << '\n';
  return s.str();
}

}  // namespace tiltdem
