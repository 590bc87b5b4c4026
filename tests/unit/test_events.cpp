// Unit tests of the avalanche / precursor detector (src/experiment/events.hpp) on synthetic time
// series whose onsets, stops and bursts are placed on known samples. Expected values are read
// from the same samples, so the comparisons are exact.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <functional>
#include <stdexcept>
#include <vector>

#include "experiment/events.hpp"
#include "experiment/measure.hpp"

using namespace tiltdem;

namespace {

constexpr double kDt = 0.01;     // s between samples
constexpr double kOmega = 2.0;   // °/s
constexpr double kQuiet = 5e-5;  // background ⟨|v|⟩, below v1 = 1e-4 m/s
constexpr std::int64_t kSurface = 750;

// A quiet tilt from α = 0 at 2 °/s: n samples, moved and ejected counts growing slowly.
struct Series {
  std::vector<EventSample> s;
  std::vector<double> beta;

  explicit Series(int n) : s(n), beta(n, 0.0) {
    for (int k = 0; k < n; ++k) {
      EventSample& e = s[k];
      e.t = k * kDt;
      e.alpha = kOmega * e.t;
      e.mean_speed = kQuiet;
      e.dbeta_dalpha = 0.0;
      e.n_moved = k / 10;
      e.n_ejected = k / 100;
      e.n_fast = 0;
      e.n_surface = kSurface;
    }
    update_theta();
  }
  // An avalanche on samples [k0, k1): fast flow, dβ/dα = 2, β rising by `rise` degrees.
  void avalanche(int k0, int k1, double rise = 4.0) {
    for (auto k = static_cast<std::size_t>(k0); k < s.size(); ++k) {
      const auto i = static_cast<int>(k);
      beta[k] += rise * (i < k1 ? static_cast<double>(i - k0 + 1) / (k1 - k0) : 1.0);
      if (i < k1) {
        s[k].mean_speed = 5e-3;
        s[k].dbeta_dalpha = 2.0;
        s[k].n_fast = 300;
      }
    }
    update_theta();
  }
  void each(int k0, int k1, const std::function<void(EventSample&)>& f) {
    for (int k = k0; k < k1; ++k) f(s[k]);
  }
  void update_theta() {
    for (std::size_t k = 0; k < s.size(); ++k)
      s[k].theta_s = surface_angle_deg(s[k].alpha, beta[k]);
  }
};

AvalancheDetector run(const Series& series, const DetectorConfig& c = {}) {
  AvalancheDetector d(c);
  for (const EventSample& e : series.s) d.push(e);
  return d;
}

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

}  // namespace

TEST(DetectorConfig, defaults_and_validation) {
  const DetectorConfig c;
  EXPECT_DOUBLE_EQ(c.v_on, 1e-3);
  EXPECT_DOUBLE_EQ(c.v_off, 2e-4);
  EXPECT_EQ(DetectorConfig::from_v1(1e-4), c);
  DetectorConfig bad = c;
  bad.v_off = 2.0 * bad.v_on;
  EXPECT_THROW(AvalancheDetector{bad}, std::invalid_argument);
  bad = c;
  bad.quiet_time = -1.0;
  EXPECT_THROW(AvalancheDetector{bad}, std::invalid_argument);
  bad = c;
  bad.v_on = NAN;
  EXPECT_THROW(AvalancheDetector{bad}, std::invalid_argument);
}

TEST(AvalancheDetector, single_avalanche_onset_and_stop) {
  Series sr(1600);
  sr.avalanche(1000, 1100);
  const AvalancheDetector d = run(sr);
  ASSERT_EQ(d.avalanches().size(), 1u);
  EXPECT_FALSE(d.running());
  const Avalanche& a = d.avalanches()[0];
  const EventSample &on = sr.s[1000], &quiet = sr.s[1100], &confirm = sr.s[1120];
  EXPECT_TRUE(a.finished);
  EXPECT_EQ(a.index, 0);
  EXPECT_EQ(a.t_onset, on.t);
  EXPECT_EQ(a.alpha_onset, on.alpha);
  EXPECT_EQ(a.theta_m, on.theta_s);
  EXPECT_EQ(a.theta_s_peak, sr.s[999].theta_s);  // θ_s grows with α until the flow starts
  EXPECT_EQ(a.t_stop, quiet.t);                  // stop = start of the quiet period ...
  EXPECT_EQ(a.alpha_stop, quiet.alpha);
  EXPECT_EQ(a.theta_r, quiet.theta_s);
  EXPECT_EQ(a.t_confirm, confirm.t);  // ... confirmed 0.2 s (20 samples) later
  EXPECT_EQ(a.delta_theta, on.theta_s - quiet.theta_s);
  EXPECT_EQ(a.duration, quiet.t - on.t);
  EXPECT_EQ(a.n_moved, confirm.n_moved - on.n_moved);
  EXPECT_EQ(a.n_ejected, confirm.n_ejected - on.n_ejected);
  EXPECT_EQ(a.peak_mean_speed, 5e-3);
  EXPECT_EQ(a.peak_fast, 300);
  EXPECT_NEAR(a.theta_m, 20.0 - 0.04, 1e-9);  // α = 20°, β already 4/100 of the rise
  EXPECT_NEAR(a.theta_r, 22.0 - 4.0, 1e-9);
  EXPECT_TRUE(d.precursors().empty());
  const EventResult r = d.finalize();
  EXPECT_EQ(r.avalanches, d.avalanches());
}

TEST(AvalancheDetector, onset_needs_speed_and_slope_change_together) {
  Series sr(800);
  sr.each(100, 200, [](EventSample& e) { e.mean_speed = 5e-3; });   // fast, surface unchanged
  sr.each(300, 400, [](EventSample& e) { e.dbeta_dalpha = 3.0; });  // slope change, quiet
  sr.each(500, 600, [](EventSample& e) {
    e.mean_speed = 5e-3;
    e.dbeta_dalpha = NAN;  // derivative not yet defined
  });
  // Thresholds are strict: exactly v_on or exactly dbeta_on is not enough.
  sr.each(650, 700, [](EventSample& e) {
    e.mean_speed = 1e-3;
    e.dbeta_dalpha = 3.0;
  });
  sr.each(700, 750, [](EventSample& e) {
    e.mean_speed = 5e-3;
    e.dbeta_dalpha = 0.5;
  });
  const AvalancheDetector d = run(sr);
  EXPECT_TRUE(d.avalanches().empty());
  EXPECT_FALSE(d.running());
  // A negative dβ/dα (surface steepening) never triggers: the sign is part of the criterion.
  Series neg(400);
  neg.each(100, 200, [](EventSample& e) {
    e.mean_speed = 5e-3;
    e.dbeta_dalpha = -2.0;
  });
  EXPECT_TRUE(run(neg).finalize().avalanches.empty());
}

TEST(AvalancheDetector, stop_needs_a_continuous_quiet_period) {
  Series sr(1600);
  sr.avalanche(1000, 1200);
  // A lull of 19 samples (0.18 s) inside the flow does not end it.
  sr.each(1050, 1069, [](EventSample& e) { e.mean_speed = 1e-4; });
  // Speed exactly v_off is not quiet.
  sr.each(1200, 1210, [](EventSample& e) { e.mean_speed = 2e-4; });
  const AvalancheDetector d = run(sr);
  ASSERT_EQ(d.avalanches().size(), 1u);
  const Avalanche& a = d.avalanches()[0];
  EXPECT_EQ(a.t_stop, sr.s[1210].t);
  EXPECT_EQ(a.theta_r, sr.s[1210].theta_s);
  EXPECT_EQ(a.t_confirm, sr.s[1230].t);
}

TEST(AvalancheDetector, quiet_time_is_configurable) {
  Series sr(1600);
  sr.avalanche(1000, 1100);
  DetectorConfig c;
  c.quiet_time = 0.5;
  const Avalanche a = run(sr, c).avalanches().at(0);
  EXPECT_EQ(a.t_stop, sr.s[1100].t);
  EXPECT_EQ(a.t_confirm, sr.s[1150].t);
  c.quiet_time = 0.0;  // the first quiet sample stops it
  EXPECT_EQ(run(sr, c).avalanches().at(0).t_confirm, sr.s[1100].t);
}

TEST(AvalancheDetector, two_successive_avalanches) {
  Series sr(3000);
  sr.avalanche(1000, 1100, 4.0);
  sr.avalanche(2000, 2080, 3.0);
  const AvalancheDetector d = run(sr);
  ASSERT_EQ(d.avalanches().size(), 2u);
  const Avalanche &a = d.avalanches()[0], &b = d.avalanches()[1];
  EXPECT_EQ(a.index, 0);
  EXPECT_EQ(b.index, 1);
  EXPECT_EQ(b.t_onset, sr.s[2000].t);
  EXPECT_EQ(b.theta_m, sr.s[2000].theta_s);
  EXPECT_EQ(b.theta_r, sr.s[2080].theta_s);
  EXPECT_EQ(b.t_confirm, sr.s[2100].t);
  // The second θ_s peak is taken over the samples after re-arming only.
  EXPECT_EQ(b.theta_s_peak, sr.s[1999].theta_s);
  EXPECT_NEAR(b.theta_m - b.theta_r, (40.0 - 3.0 / 80.0 - 4.0) - (41.6 - 7.0), 1e-9);
  EXPECT_LT(a.theta_r, b.theta_m);
}

TEST(AvalancheDetector, precursor_burst_is_not_an_avalanche) {
  Series sr(1000);
  // 0.2 s of collective surface motion: fast grains, mean speed well below v_on, then quiet.
  sr.each(500, 520, [](EventSample& e) {
    e.mean_speed = 3e-4;
    e.n_fast = 20;
  });
  sr.s[510].n_fast = 45;
  const AvalancheDetector d = run(sr);
  EXPECT_TRUE(d.avalanches().empty());
  ASSERT_EQ(d.precursors().size(), 1u);
  const Precursor& p = d.precursors()[0];
  EXPECT_TRUE(p.finished);
  EXPECT_FALSE(p.ended_by_onset);
  EXPECT_EQ(p.before_avalanche, 0);
  EXPECT_EQ(p.t_start, sr.s[500].t);
  EXPECT_EQ(p.alpha_start, sr.s[500].alpha);
  EXPECT_EQ(p.theta_s_start, sr.s[500].theta_s);
  EXPECT_EQ(p.t_end, sr.s[519].t);  // last active sample
  EXPECT_EQ(p.alpha_end, sr.s[519].alpha);
  EXPECT_EQ(p.peak_count, 45);
  EXPECT_EQ(p.t_peak, sr.s[510].t);
  EXPECT_EQ(p.alpha_peak, sr.s[510].alpha);
  EXPECT_EQ(p.n_samples, 20);
  EXPECT_EQ(p.threshold, 8);  // ceil(1 % of 750)
}

TEST(AvalancheDetector, precursor_threshold_rounding_and_minimum) {
  const AvalancheDetector d;
  EXPECT_EQ(d.precursor_threshold(750), 8);
  EXPECT_EQ(d.precursor_threshold(800), 8);
  EXPECT_EQ(d.precursor_threshold(801), 9);
  EXPECT_EQ(d.precursor_threshold(10), 1);
  EXPECT_EQ(d.precursor_threshold(0), 1);  // the minimum of one grain
  DetectorConfig c;
  c.precursor_min_count = 5;
  EXPECT_EQ(AvalancheDetector(c).precursor_threshold(100), 5);
  // At the boundary: n_fast = N_prec is active, N_prec − 1 is not.
  Series sr(300);
  sr.each(100, 110, [](EventSample& e) { e.n_fast = 7; });
  sr.each(200, 210, [](EventSample& e) { e.n_fast = 8; });
  const AvalancheDetector r = run(sr);
  ASSERT_EQ(r.precursors().size(), 1u);
  EXPECT_EQ(r.precursors()[0].t_start, sr.s[200].t);
  EXPECT_EQ(r.precursors()[0].n_samples, 10);
}

TEST(AvalancheDetector, precursors_before_each_avalanche_and_one_running_into_it) {
  Series sr(3000);
  sr.each(400, 410, [](EventSample& e) { e.n_fast = 12; });
  sr.each(980, 1000, [](EventSample& e) { e.n_fast = 30; });  // runs into the onset at 1000
  sr.avalanche(1000, 1100);
  sr.each(1500, 1505, [](EventSample& e) { e.n_fast = 10; });  // before the second avalanche
  sr.avalanche(2000, 2100);
  const AvalancheDetector d = run(sr);
  ASSERT_EQ(d.avalanches().size(), 2u);
  ASSERT_EQ(d.precursors().size(), 3u);
  const auto& p = d.precursors();
  EXPECT_EQ(p[0].before_avalanche, 0);
  EXPECT_FALSE(p[0].ended_by_onset);
  EXPECT_EQ(p[1].before_avalanche, 0);
  EXPECT_TRUE(p[1].ended_by_onset);
  EXPECT_EQ(p[1].t_end, sr.s[999].t);
  EXPECT_EQ(p[2].before_avalanche, 1);
  EXPECT_EQ(p[2].index, 2);
  // The fast grains of the avalanche itself are not precursors.
  for (const Precursor& q : p) EXPECT_TRUE(q.t_end < sr.s[1000].t || q.t_start > sr.s[1120].t);
}

TEST(AvalancheDetector, unfinished_avalanche_at_the_end) {
  Series sr(1050);
  sr.avalanche(1000, 1100);  // the series stops inside the flow
  const AvalancheDetector d = run(sr);
  EXPECT_TRUE(d.running());
  EXPECT_TRUE(d.avalanches().empty());  // only finished ones
  const EventResult r = d.finalize();
  ASSERT_EQ(r.avalanches.size(), 1u);
  const Avalanche& a = r.avalanches[0];
  EXPECT_FALSE(a.finished);
  EXPECT_EQ(a.t_onset, sr.s[1000].t);
  EXPECT_EQ(a.t_stop, sr.s.back().t);
  EXPECT_EQ(a.theta_r, sr.s.back().theta_s);
  EXPECT_EQ(a.n_moved, sr.s.back().n_moved - sr.s[1000].n_moved);
  // Inside the quiet period: the provisional stop is where the quiet began.
  Series q(1110);
  q.avalanche(1000, 1100);
  const Avalanche b = run(q).finalize().avalanches.at(0);
  EXPECT_FALSE(b.finished);
  EXPECT_EQ(b.t_stop, q.s[1100].t);
  EXPECT_EQ(b.theta_r, q.s[1100].theta_s);
  EXPECT_EQ(b.t_confirm, q.s.back().t);
}

TEST(AvalancheDetector, open_precursor_at_the_end) {
  Series sr(300);
  sr.each(290, 300, [](EventSample& e) { e.n_fast = 9; });
  const AvalancheDetector d = run(sr);
  EXPECT_TRUE(d.precursors().empty());
  const EventResult r = d.finalize();
  ASSERT_EQ(r.precursors.size(), 1u);
  EXPECT_FALSE(r.precursors[0].finished);
  EXPECT_EQ(r.precursors[0].t_end, sr.s.back().t);
}

TEST(AvalancheDetector, finalize_does_not_change_the_state) {
  Series sr(2500);
  sr.each(500, 510, [](EventSample& e) { e.n_fast = 12; });
  sr.avalanche(1000, 1100);
  AvalancheDetector a, b;
  for (std::size_t k = 0; k < sr.s.size(); ++k) {
    a.push(sr.s[k]);
    b.push(sr.s[k]);
    if (k % 7 == 0) (void)b.finalize();
  }
  EXPECT_TRUE(same_bits(a.to_values(), b.to_values()));
}

TEST(AvalancheDetector, rejects_time_going_backwards) {
  AvalancheDetector d;
  EventSample e;
  e.t = 1.0;
  d.push(e);
  EXPECT_THROW(d.push(e), std::invalid_argument);
  e.t = 0.5;
  EXPECT_THROW(d.push(e), std::invalid_argument);
}

TEST(AvalancheDetector, resume_from_serialised_state_gives_identical_results) {
  Series sr(3200);
  sr.each(400, 420, [](EventSample& e) { e.n_fast = 12; });
  sr.each(990, 1000, [](EventSample& e) { e.n_fast = 30; });
  sr.avalanche(1000, 1100);
  sr.avalanche(2000, 2150);
  sr.each(3150, 3200, [](EventSample& e) { e.n_fast = 9; });  // open at the end
  sr.each(0, 3200, [](EventSample& e) {
    if (e.t < 3.0) e.dbeta_dalpha = NAN;  // as SlopeDerivative gives before its first window
  });
  const AvalancheDetector whole = run(sr);
  const std::vector<double> whole_values = whole.to_values();
  // Cuts: before anything, inside a precursor, at the onset, inside the flow, inside the quiet
  // period, between avalanches, inside the final open precursor.
  for (std::size_t cut : {1u, 410u, 1000u, 1050u, 1110u, 1500u, 3160u}) {
    SCOPED_TRACE(cut);
    AvalancheDetector first;
    for (std::size_t k = 0; k < cut; ++k) first.push(sr.s[k]);
    const std::vector<double> saved = first.to_values();
    AvalancheDetector resumed = AvalancheDetector::from_values(DetectorConfig{}, saved);
    EXPECT_TRUE(same_bits(resumed.to_values(), saved));
    for (std::size_t k = cut; k < sr.s.size(); ++k) resumed.push(sr.s[k]);
    EXPECT_TRUE(same_bits(resumed.to_values(), whole_values));
    const EventResult a = whole.finalize(), b = resumed.finalize();
    EXPECT_EQ(a.avalanches, b.avalanches);
    EXPECT_EQ(a.precursors, b.precursors);
  }
  const EventResult r = whole.finalize();
  EXPECT_EQ(r.avalanches.size(), 2u);
  EXPECT_EQ(r.precursors.size(), 3u);
}

TEST(AvalancheDetector, from_values_rejects_bad_state) {
  Series sr(1200);
  sr.avalanche(1000, 1100);
  const std::vector<double> v = run(sr).to_values();
  DetectorConfig other;
  other.v_on = 2e-3;
  EXPECT_THROW(AvalancheDetector::from_values(other, v), std::invalid_argument);
  std::vector<double> cut(v.begin(), v.end() - 1);
  EXPECT_THROW(AvalancheDetector::from_values(DetectorConfig{}, cut), std::invalid_argument);
  std::vector<double> longer = v;
  longer.push_back(0.0);
  EXPECT_THROW(AvalancheDetector::from_values(DetectorConfig{}, longer), std::invalid_argument);
  std::vector<double> foreign = v;
  foreign[0] = 1.0;
  EXPECT_THROW(AvalancheDetector::from_values(DetectorConfig{}, foreign), std::invalid_argument);
  EXPECT_THROW(AvalancheDetector::from_values(DetectorConfig{}, std::vector<double>{}),
               std::invalid_argument);
}

TEST(AvalancheDetector, fed_by_the_slope_derivative) {
  // End to end with SlopeDerivative: β(α) jumps by 4° over 1° of tilt starting at α = 20°.
  Series sr(1600);
  SlopeDerivative der(0.5);
  const auto beta_of = [](double a) {
    return a < 20.0 ? 0.0 : (a < 21.0 ? 4.0 * (a - 20.0) : 4.0);
  };
  for (EventSample& e : sr.s) {
    const double beta = beta_of(e.alpha);
    e.theta_s = surface_angle_deg(e.alpha, beta);
    e.dbeta_dalpha = der.push(e.alpha, beta);
    if (e.alpha >= 20.0 - 1e-9 && e.alpha < 21.0 - 1e-9) e.mean_speed = 5e-3;
  }
  const AvalancheDetector d = run(sr);
  ASSERT_EQ(d.avalanches().size(), 1u);
  const Avalanche& a = d.avalanches()[0];
  // dβ/dα = 4 δα / 0.5 passes 0.5 once δα > 1/16°: at δα = 0.08°, the fifth sample of the flow.
  EXPECT_EQ(a.t_onset, sr.s[1004].t);
  EXPECT_NEAR(a.theta_m, 20.08 - 0.32, 1e-9);
  EXPECT_NEAR(a.theta_s_peak, 20.0, 1e-9);  // the last sample before the flow
  EXPECT_NEAR(a.theta_r, 21.0 - 4.0, 1e-9);
  EXPECT_NEAR(a.delta_theta, 2.76, 1e-9);
}
