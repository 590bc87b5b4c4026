#include "prepare/powell.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

#include "core/rng.hpp"

// Design (details, reasons and measurements in docs/deposition.md):
//
// * A "pocket" is a candidate resting place: three supports (spheres and/or box planes) plus a
//   branch (which of the two tangent solutions). Each pocket is created once, when its newest
//   support sphere is placed, and stores its tangent positions at up to three sample radii
//   (r_min, R̄, r_max) with one validity bit each (no overlap with the spheres present, inside
//   the box, stable, admissible height). It lives while at least one bit is set.
// * When a sphere is placed, every pocket of every neighbouring sphere is tested against it and
//   loses the bits it now overlaps (eager invalidation), so stored pockets stay meaningful.
// * Floor layer: pockets {a, b, floor}; random pocket, exact test with the sphere's radius,
//   until no pocket is left or n_fail consecutive failures.
// * Upper layers: pockets are binned by their lowest height; those reaching below the window
//   top h + Δ form the active list. An attempt picks a random active pocket, then a random
//   support sphere A of it, and tests (exactly, with the current radius) that pocket and every
//   other active pocket of A: the set of tangent positions touching A, as in PHYSICS.md §7.1
//   step 2. The first valid one (or the lowest, option) is taken. After n_fail consecutive
//   failed attempts the whole window is tested; it rises by Δ only if nothing fits (or at once,
//   with exhaust_window = false). An empty window jumps to the next non-empty one.
// * Admissible centre heights are [h - depth, h + Δ]; depth is infinite by default.

namespace tiltdem {

namespace {

constexpr std::uint32_t kNil = 0xffffffffu;
constexpr int kMaxSamples = 3;

enum class PocketState : std::uint8_t { Free, Pending, Active, DeadPending };

struct Pocket {
  std::array<int, 3> sup{};                             // spheres first, then planes
  std::array<std::uint32_t, 3> next{kNil, kNil, kNil};  // per-sphere list links (sphere slots)
  std::array<Vec3, kMaxSamples> q{};                    // tangent position at each sample radius
  double z_lo = 0.0, z_hi = 0.0;                        // height range over the samples
  std::int32_t active_pos = -1;
  std::uint8_t mask = 0;    // bit j: valid at sample radius j
  std::uint8_t solved = 0;  // bit j: a tangent position exists at sample radius j
  std::uint8_t branch = 0;  // tangent solution index
  PocketState state = PocketState::Free;
};

bool is_sphere(int code) {
  return code >= 0;
}

class Depositor {
 public:
  explicit Depositor(const DepositionParams& p);
  DepositionResult run();

 private:
  // --- geometry -------------------------------------------------------------------------
  double draw_radius() { return rbar_ * (1.0 + sigma_ * (2.0 * rng_.uniform() - 1.0)); }
  SphereSupport sphere(int i) const { return {c_[i], R_[i]}; }
  bool solve(const std::array<int, 3>& sup, double r, int branch, Vec3& out) const;
  bool inside_box(const Vec3& p, double r) const;
  bool stable(const std::array<int, 3>& sup, const Vec3& p, double r) const;
  bool overlaps_grid(const Vec3& p, double r) const;
  bool overlaps_neighbours(const Vec3& p, double r, std::size_t& last) const;
  // --- grid -----------------------------------------------------------------------------
  int cell_x(double x) const { return std::clamp(static_cast<int>(x / csx_), 0, nx_ - 1); }
  int cell_y(double y) const { return std::clamp(static_cast<int>(y / csy_), 0, ny_ - 1); }
  int cell_z(double z) const { return std::max(0, static_cast<int>(z / csz_)); }
  void grid_insert(int i);
  template <class F>
  void for_each_near(const Vec3& p, double reach, F&& f) const;
  void query_neighbours(int i);
  // --- pockets --------------------------------------------------------------------------
  std::uint32_t alloc_pocket();
  int slot_of(std::uint32_t pid, int s) const;
  void link(std::uint32_t pid);
  void unlink(std::uint32_t pid);
  void kill(std::uint32_t pid);
  void store_pocket(const Pocket& pk);
  void activate_bucket(long b);
  void try_supports(const std::array<int, 3>& sup, std::size_t& last);
  void generate(int s);
  bool pair_buried(int s, std::size_t k) const;
  void invalidate_near(int n);
  bool evaluate(std::uint32_t pid, double r, Vec3& p) const;
  std::uint8_t revalidate(std::uint32_t pid);
  std::uint8_t refresh_height(std::uint32_t pid);
  // --- phases ---------------------------------------------------------------------------
  void place(const Vec3& p, double r, const std::array<int, 3>& sup);
  void floor_phase();
  void start_upper_phase();
  void upper_phase();
  void raise_window_to(long k);
  // Admissible centre heights in the upper layers: [h - depth, min(h + Δ, max_height)].
  double floor_z() const { return h_ - depth_; }
  double ceiling() const { return std::min(h_ + dz_, zmax_); }
  bool attempt(std::uint32_t pid, double r, Vec3& p, std::array<int, 3>& sup);
  bool scan_window(double r, Vec3& p, std::array<int, 3>& sup);
  bool may_fit_window(const Pocket& pk, double r) const;

  DepositionParams prm_;
  double lx_, ly_, rbar_, sigma_, rmin_, rmax_, reach_, tol_, dz_, depth_, zmax_;
  std::array<double, kMaxSamples> samples_{};
  int ns_ = 1;
  Rng rng_;
  double r_next_ = 0.0;  // radius of the sphere being placed

  std::vector<Vec3> c_;
  std::vector<double> R_;
  std::vector<std::array<int, 3>> sup_;
  std::vector<std::uint32_t> list_head_;  // per sphere: first pocket using it

  double csx_, csy_, csz_;
  int nx_, ny_, nz_ = 0;
  std::vector<std::int32_t> cell_head_, cell_next_;

  std::vector<Pocket> pool_;
  std::vector<std::uint32_t> free_;
  std::vector<std::uint32_t> active_;
  std::vector<std::vector<std::uint32_t>> pending_;  // by window index
  std::size_t pending_count_ = 0;
  std::vector<std::uint32_t> init_list_;
  bool upper_ = false, init_mode_ = false;
  double h0_ = 0.0, h_ = -std::numeric_limits<double>::infinity();
  long k_ = 0;
  int fails_ = 0;

  // Neighbour scratch (filled by query_neighbours).
  std::vector<int> nb_id_;
  std::vector<Vec3> nb_c_;
  std::vector<double> nb_R_;
  std::vector<std::uint32_t> scratch_;
  std::vector<std::uint32_t> cand_;
  std::vector<std::pair<std::uint32_t, Vec3>> valid_;

  DepositionStats stats_;
};

Depositor::Depositor(const DepositionParams& p)
    : prm_(p),
      lx_(p.lx),
      ly_(p.ly),
      rbar_(p.mean_radius),
      sigma_(p.dispersion),
      rmin_(p.mean_radius * (1.0 - p.dispersion)),
      rmax_(p.mean_radius * (1.0 + p.dispersion)),
      reach_(2.0 * rmax_),
      tol_(1e-12 * p.mean_radius),
      dz_(p.layer_thickness_fraction * p.mean_radius),
      depth_(p.window_depth_fraction * p.mean_radius),
      zmax_(p.max_height),
      rng_(p.seed) {
  if (sigma_ > 0.0) {
    samples_ = {rmin_, rbar_, rmax_};
    ns_ = 3;
  } else {
    samples_ = {rbar_, rbar_, rbar_};
    ns_ = 1;
  }
  // Cells at least 2 R_max wide: a sphere of radius r can only overlap spheres of the 27 cells
  // around its centre.
  const double cs = 2.0 * rmax_;
  nx_ = std::max(1, static_cast<int>(lx_ / cs));
  ny_ = std::max(1, static_cast<int>(ly_ / cs));
  csx_ = lx_ / nx_;
  csy_ = ly_ / ny_;
  csz_ = cs;
  // Reserve for n_max spheres, or for what max_height lets fit (n_max may be a loose bound).
  std::size_t n = p.n_max;
  if (std::isfinite(zmax_)) {
    const double fit =
        lx_ * ly_ * (zmax_ + 2.0 * rmax_) / (4.0 / 3.0 * std::numbers::pi * rmin_ * rmin_ * rmin_);
    n = std::min(n, static_cast<std::size_t>(fit) + 16);
  }
  c_.reserve(n);
  R_.reserve(n);
  sup_.reserve(n);
  list_head_.reserve(n);
  cell_next_.reserve(n);
}

// --- geometry ---------------------------------------------------------------------------

bool Depositor::solve(const std::array<int, 3>& sup, double r, int branch, Vec3& out) const {
  int nsph = 0;
  while (nsph < 3 && is_sphere(sup[nsph])) ++nsph;
  TangentSolutions s;
  switch (nsph) {
    case 3:
      s = tangent_sss(sphere(sup[0]), sphere(sup[1]), sphere(sup[2]), r);
      break;
    case 2:
      s = tangent_ssp(sphere(sup[0]), sphere(sup[1]), box_plane(sup[2], lx_, ly_), r);
      break;
    case 1:
      s = tangent_spp(sphere(sup[0]), box_plane(sup[1], lx_, ly_), box_plane(sup[2], lx_, ly_), r);
      break;
    default: {
      const auto p = tangent_ppp(box_plane(sup[0], lx_, ly_), box_plane(sup[1], lx_, ly_),
                                 box_plane(sup[2], lx_, ly_), r);
      if (!p || branch != 0) return false;
      out = *p;
      return true;
    }
  }
  if (branch >= s.count) return false;
  out = s.p[branch];
  return true;
}

bool Depositor::inside_box(const Vec3& p, double r) const {
  const double lo = r - tol_;
  return p.x >= lo && p.y >= lo && p.z >= lo && p.x <= lx_ - lo && p.y <= ly_ - lo;
}

bool Depositor::stable(const std::array<int, 3>& sup, const Vec3& p, double r) const {
  std::array<Vec3, 3> q;
  for (int m = 0; m < 3; ++m) {
    if (sup[m] == kSupportFloor) return true;  // resting on the floor
    q[m] = is_sphere(sup[m]) ? contact_point(sphere(sup[m]), p)
                             : contact_point(box_plane(sup[m], lx_, ly_), p, r);
  }
  return is_gravitationally_stable(p, q);
}

template <class F>
void Depositor::for_each_near(const Vec3& p, double reach, F&& f) const {
  const int x0 = cell_x(p.x - reach), x1 = cell_x(p.x + reach);
  const int y0 = cell_y(p.y - reach), y1 = cell_y(p.y + reach);
  const int z0 = cell_z(p.z - reach), z1 = std::min(nz_ - 1, cell_z(p.z + reach));
  for (int iz = z0; iz <= z1; ++iz)
    for (int iy = y0; iy <= y1; ++iy)
      for (int ix = x0; ix <= x1; ++ix) {
        const std::size_t cell = (static_cast<std::size_t>(iz) * ny_ + iy) * nx_ + ix;
        for (std::int32_t k = cell_head_[cell]; k >= 0; k = cell_next_[k]) {
          if (!f(k)) return;
        }
      }
}

bool Depositor::overlaps_grid(const Vec3& p, double r) const {
  bool hit = false;
  for_each_near(p, r + rmax_, [&](int k) {
    const double lim = r + R_[k] - tol_;
    if (norm2(p - c_[k]) < lim * lim) {
      hit = true;
      return false;
    }
    return true;
  });
  return hit;
}

bool Depositor::overlaps_neighbours(const Vec3& p, double r, std::size_t& last) const {
  const std::size_t n = nb_id_.size();
  if (last < n) {
    const double lim = r + nb_R_[last] - tol_;
    if (norm2(p - nb_c_[last]) < lim * lim) return true;
  }
  for (std::size_t k = 0; k < n; ++k) {
    const double lim = r + nb_R_[k] - tol_;
    if (norm2(p - nb_c_[k]) < lim * lim) {
      last = k;
      return true;
    }
  }
  return false;
}

// --- grid -------------------------------------------------------------------------------

void Depositor::grid_insert(int i) {
  const int iz = cell_z(c_[i].z);
  if (iz >= nz_) {
    nz_ = iz + 1;
    cell_head_.resize(static_cast<std::size_t>(nz_) * ny_ * nx_, -1);
  }
  const std::size_t cell =
      (static_cast<std::size_t>(iz) * ny_ + cell_y(c_[i].y)) * nx_ + cell_x(c_[i].x);
  cell_next_.push_back(cell_head_[cell]);
  cell_head_[cell] = i;
}

void Depositor::query_neighbours(int i) {
  nb_id_.clear();
  nb_c_.clear();
  nb_R_.clear();
  const Vec3 ci = c_[i];
  const double Ri = R_[i];
  for_each_near(ci, Ri + rmax_ + reach_, [&](int k) {
    if (k != i) {
      const double lim = Ri + R_[k] + reach_;
      if (norm2(c_[k] - ci) < lim * lim) {
        nb_id_.push_back(k);
        nb_c_.push_back(c_[k]);
        nb_R_.push_back(R_[k]);
      }
    }
    return true;
  });
}

// --- pockets ----------------------------------------------------------------------------

std::uint32_t Depositor::alloc_pocket() {
  if (!free_.empty()) {
    const std::uint32_t id = free_.back();
    free_.pop_back();
    return id;
  }
  pool_.emplace_back();
  return static_cast<std::uint32_t>(pool_.size() - 1);
}

int Depositor::slot_of(std::uint32_t pid, int s) const {
  const auto& sup = pool_[pid].sup;
  return sup[0] == s ? 0 : (sup[1] == s ? 1 : 2);
}

void Depositor::link(std::uint32_t pid) {
  Pocket& pk = pool_[pid];
  for (int m = 0; m < 3 && is_sphere(pk.sup[m]); ++m) {
    pk.next[m] = list_head_[pk.sup[m]];
    list_head_[pk.sup[m]] = pid;
  }
}

void Depositor::unlink(std::uint32_t pid) {
  for (int m = 0; m < 3 && is_sphere(pool_[pid].sup[m]); ++m) {
    const int s = pool_[pid].sup[m];
    std::uint32_t prev = kNil, cur = list_head_[s];
    while (cur != pid && cur != kNil) {
      prev = cur;
      cur = pool_[cur].next[slot_of(cur, s)];
    }
    if (cur == kNil) continue;  // not linked (cannot happen; defensive)
    const std::uint32_t after = pool_[pid].next[m];
    if (prev == kNil) {
      list_head_[s] = after;
    } else {
      pool_[prev].next[slot_of(prev, s)] = after;
    }
    pool_[pid].next[m] = kNil;
  }
}

void Depositor::kill(std::uint32_t pid) {
  unlink(pid);
  Pocket& pk = pool_[pid];
  if (pk.state == PocketState::Active) {
    const std::int32_t pos = pk.active_pos;
    const std::uint32_t last = active_.back();
    active_[pos] = last;
    pool_[last].active_pos = pos;
    active_.pop_back();
    pk.active_pos = -1;
    pk.state = PocketState::Free;
    free_.push_back(pid);
  } else if (pk.state == PocketState::Pending) {
    pk.state = PocketState::DeadPending;  // freed when its bucket is activated
    --pending_count_;
  }
}

void Depositor::store_pocket(const Pocket& proto) {
  const std::uint32_t pid = alloc_pocket();
  pool_[pid] = proto;
  ++stats_.pockets_created;
  link(pid);
  Pocket& pk = pool_[pid];
  if (init_mode_) {
    pk.state = PocketState::Pending;
    init_list_.push_back(pid);
    return;
  }
  const long b = upper_ ? static_cast<long>(std::floor((pk.z_lo - h0_) / dz_)) : 0;
  if (!upper_ || b <= k_) {
    pk.state = PocketState::Active;
    pk.active_pos = static_cast<std::int32_t>(active_.size());
    active_.push_back(pid);
  } else {
    pk.state = PocketState::Pending;
    if (static_cast<std::size_t>(b) >= pending_.size()) pending_.resize(b + 1);
    pending_[b].push_back(pid);
    ++pending_count_;
  }
}

void Depositor::activate_bucket(long b) {
  if (b < 0 || static_cast<std::size_t>(b) >= pending_.size()) return;
  auto& bucket = pending_[b];
  for (const std::uint32_t pid : bucket) {
    Pocket& pk = pool_[pid];
    if (pk.state == PocketState::DeadPending) {
      pk.state = PocketState::Free;
      free_.push_back(pid);
    } else {
      pk.state = PocketState::Active;
      pk.active_pos = static_cast<std::int32_t>(active_.size());
      active_.push_back(pid);
      --pending_count_;
    }
  }
  std::vector<std::uint32_t>().swap(bucket);
}

// Builds the pocket(s) of one support set: validity at each sample radius against the current
// neighbour list (which contains every sphere that can overlap a sphere touching sup[0]).
void Depositor::try_supports(const std::array<int, 3>& sup, std::size_t& last) {
  bool has_floor = false;
  for (int m = 0; m < 3; ++m) has_floor |= (sup[m] == kSupportFloor);
  // Both solutions are candidates only when both lie on the floor (equal heights); otherwise
  // the upper one (PHYSICS.md §7.1 step 3).
  const int n_branch = has_floor ? 2 : 1;
  const bool three_spheres = is_sphere(sup[2]);
  const SssFrame frame = three_spheres ? SssFrame(sphere(sup[0]), sphere(sup[1]), sphere(sup[2]))
                                       : SssFrame({}, {}, {});
  if (three_spheres && !frame.ok()) return;
  for (int br = 0; br < n_branch; ++br) {
    Pocket pk;
    pk.sup = sup;
    pk.branch = static_cast<std::uint8_t>(br);
    pk.z_lo = std::numeric_limits<double>::infinity();
    pk.z_hi = -std::numeric_limits<double>::infinity();
    // Largest radius first: three spheres that a sphere of radius r_max cannot touch together
    // cannot be touched by a smaller one either.
    for (int j = ns_ - 1; j >= 0; --j) {
      const double r = samples_[j];
      Vec3 q;
      if (three_spheres) {
        if (!frame.upper(r, q)) {  // screening only: no polish
          if (j == ns_ - 1) break;
          continue;
        }
      } else if (!solve(sup, r, br, q)) {
        continue;
      }
      pk.q[j] = q;
      pk.solved |= static_cast<std::uint8_t>(1u << j);
      pk.z_lo = std::min(pk.z_lo, q.z);
      pk.z_hi = std::max(pk.z_hi, q.z);
      if (!inside_box(q, r)) continue;
      if (upper_ && (q.z < floor_z() || q.z > zmax_)) continue;
      if (overlaps_neighbours(q, r, last)) continue;
      if (upper_ && !stable(sup, q, r)) continue;
      pk.mask |= static_cast<std::uint8_t>(1u << j);
    }
    if (pk.mask != 0) store_pocket(pk);
  }
}

// True when, at every sample radius r, the circle of centres touching both s and neighbour k
// lies inside one other neighbour inflated by r (or does not exist): then no pocket touching s
// and k can be valid at any sample radius, and k need not be paired with s.
bool Depositor::pair_buried(int s, std::size_t k) const {
  const Vec3 cs = c_[s];
  const Vec3 ck = nb_c_[k];
  const Vec3 dk = ck - cs;
  const double D2 = norm2(dk);
  if (!(D2 > 0.0)) return false;
  const double D = std::sqrt(D2);
  const Vec3 u = dk * (1.0 / D);
  const std::size_t n = nb_id_.size();
  std::size_t hint = 0;
  for (int j = 0; j < ns_; ++j) {
    const double r = samples_[j];
    const double ds = R_[s] + r, dkk = nb_R_[k] + r;
    const double al = (ds * ds - dkk * dkk + D2) / (2.0 * D);
    const double rho2 = ds * ds - al * al;
    if (!(rho2 >= 0.0)) continue;  // no common tangent position at this radius
    const double rho = std::sqrt(rho2);
    const Vec3 cc = cs + al * u;
    bool covered = false;
    for (std::size_t t = 0; t < n && !covered; ++t) {
      const std::size_t m = (hint + t) % n;
      if (m == k) continue;
      const Vec3 e = nb_c_[m] - cc;
      const double h = dot(e, u);
      const double w = std::sqrt(std::max(0.0, norm2(e) - h * h));
      const double lim = nb_R_[m] + r - tol_;
      if (lim > 0.0 && h * h + (rho + w) * (rho + w) < lim * lim) {
        covered = true;
        hint = m;
      }
    }
    if (!covered) return false;
  }
  return true;
}

// Creates the pockets in which sphere s is the newest support. Requires query_neighbours(s).
void Depositor::generate(int s) {
  const Vec3 cs = c_[s];
  const double Rs = R_[s];
  // Planes within reach of s (gap smaller than 2 r_max).
  std::array<int, 5> planes{};
  int np = 0;
  const std::array<int, 5> codes = {kSupportFloor, kSupportWallX0, kSupportWallX1, kSupportWallY0,
                                    kSupportWallY1};
  auto plane_gap = [&](int code, const Vec3& c, double R) {
    const PlaneSupport q = box_plane(code, lx_, ly_);
    return dot(q.n, c) - q.offset - R;
  };
  for (const int code : codes) {
    if (!upper_ && code == kSupportFloor) continue;  // implicit in the floor phase
    if (plane_gap(code, cs, Rs) < reach_) planes[np++] = code;
  }
  // Older neighbours are the partners (a pocket is created by its newest sphere), except those
  // whose contact circle with s is buried at every sample radius.
  scratch_.clear();
  for (std::size_t k = 0; k < nb_id_.size(); ++k) {
    if (nb_id_[k] < s && !pair_buried(s, k)) scratch_.push_back(static_cast<std::uint32_t>(k));
  }
  std::size_t last = 0;
  if (!upper_) {
    for (const std::uint32_t a : scratch_) try_supports({s, nb_id_[a], kSupportFloor}, last);
    for (int m = 0; m < np; ++m) try_supports({s, planes[m], kSupportFloor}, last);
    return;
  }
  const std::size_t np2 = scratch_.size();
  for (std::size_t a = 0; a < np2; ++a) {
    const std::size_t ia = scratch_[a];
    const Vec3 ca = nb_c_[ia];
    const double Ra = nb_R_[ia];
    for (std::size_t b = a + 1; b < np2; ++b) {
      const std::size_t ib = scratch_[b];
      const double lim = Ra + nb_R_[ib] + reach_;
      if (norm2(nb_c_[ib] - ca) >= lim * lim) continue;
      try_supports({s, nb_id_[ia], nb_id_[ib]}, last);
    }
    for (int m = 0; m < np; ++m) {
      if (plane_gap(planes[m], ca, Ra) < reach_) try_supports({s, nb_id_[ia], planes[m]}, last);
    }
  }
  for (int m = 0; m < np; ++m)
    for (int m2 = m + 1; m2 < np; ++m2) {
      const Vec3 n1 = box_plane(planes[m], lx_, ly_).n, n2 = box_plane(planes[m2], lx_, ly_).n;
      if (norm2(cross(n1, n2)) > 0.5) try_supports({s, planes[m], planes[m2]}, last);
    }
}

// Sphere n was just placed (query_neighbours(n) done): clear the sample bits it overlaps in the
// pockets of its neighbours; a pocket with no bit left is removed.
void Depositor::invalidate_near(int n) {
  const Vec3 cn = c_[n];
  const double Rn = R_[n];
  for (const int k : nb_id_) {
    scratch_.clear();
    for (std::uint32_t pid = list_head_[k]; pid != kNil; pid = pool_[pid].next[slot_of(pid, k)]) {
      Pocket& pk = pool_[pid];
      for (int j = 0; j < ns_; ++j) {
        if (!(pk.mask & (1u << j))) continue;
        const double lim = samples_[j] + Rn - tol_;
        if (norm2(pk.q[j] - cn) < lim * lim) pk.mask &= static_cast<std::uint8_t>(~(1u << j));
      }
      if (pk.mask == 0) scratch_.push_back(pid);
    }
    for (const std::uint32_t pid : scratch_) kill(pid);
  }
}

// Full validity test of a pocket for the actual radius r of the sphere to place.
bool Depositor::evaluate(std::uint32_t pid, double r, Vec3& p) const {
  const Pocket& pk = pool_[pid];
  if (!solve(pk.sup, r, pk.branch, p)) return false;
  if (upper_ && (p.z < floor_z() || p.z > ceiling())) return false;
  if (!inside_box(p, r)) return false;
  if (upper_ && !stable(pk.sup, p, r)) return false;
  return !overlaps_grid(p, r);
}

// Re-tests the sample bits against all spheres (pockets without sphere supports are not reached
// by invalidate_near).
std::uint8_t Depositor::revalidate(std::uint32_t pid) {
  Pocket& pk = pool_[pid];
  for (int j = 0; j < ns_; ++j) {
    if ((pk.mask & (1u << j)) && overlaps_grid(pk.q[j], samples_[j])) {
      pk.mask &= static_cast<std::uint8_t>(~(1u << j));
    }
  }
  return pk.mask;
}

// Clears the sample bits whose position is now below the lowest admissible centre height.
std::uint8_t Depositor::refresh_height(std::uint32_t pid) {
  Pocket& pk = pool_[pid];
  const double zlo = floor_z();
  for (int j = 0; j < ns_; ++j) {
    if ((pk.mask & (1u << j)) && pk.q[j].z < zlo) pk.mask &= static_cast<std::uint8_t>(~(1u << j));
  }
  // Heights between samples are bracketed by the extreme samples.
  if (pk.z_hi < zlo) pk.mask = 0;
  return pk.mask;
}

// --- phases -----------------------------------------------------------------------------

void Depositor::place(const Vec3& p, double r, const std::array<int, 3>& sup) {
  const int n = static_cast<int>(c_.size());
  c_.push_back(p);
  R_.push_back(r);
  sup_.push_back(sup);
  list_head_.push_back(kNil);
  grid_insert(n);
  query_neighbours(n);
  invalidate_near(n);
  generate(n);
}

void Depositor::floor_phase() {
  const std::size_t nmax = prm_.n_max;
  if (nmax == 0) return;
  double r = draw_radius();
  // The first sphere at a random place on the floor.
  const Vec3 first{rng_.uniform(r, lx_ - r), rng_.uniform(r, ly_ - r), r};
  // The four corners are pockets from the start.
  place(first, r, {kSupportFloor, kSupportNone, kSupportNone});
  for (const int wx : {kSupportWallX0, kSupportWallX1})
    for (const int wy : {kSupportWallY0, kSupportWallY1}) {
      Pocket pk;
      pk.sup = {wx, wy, kSupportFloor};
      for (int j = 0; j < ns_; ++j) {
        Vec3 q;
        if (!solve(pk.sup, samples_[j], 0, q)) continue;
        pk.q[j] = q;
        pk.solved |= static_cast<std::uint8_t>(1u << j);
        if (!overlaps_grid(q, samples_[j])) pk.mask |= static_cast<std::uint8_t>(1u << j);
      }
      pk.z_lo = rmin_;
      pk.z_hi = rmax_;
      if (pk.mask != 0) store_pocket(pk);
    }
  r = draw_radius();
  int fails = 0;
  while (c_.size() < nmax && !active_.empty()) {
    const std::uint32_t pid = active_[rng_.below(active_.size())];
    Vec3 p;
    if (evaluate(pid, r, p)) {
      const auto sup = pool_[pid].sup;
      place(p, r, sup);
      r = draw_radius();
      fails = 0;
      continue;
    }
    if (revalidate(pid) == 0) {
      kill(pid);
      continue;  // bookkeeping, not a failure
    }
    if (++fails >= prm_.n_fail) break;
  }
  r_next_ = r;
}

void Depositor::start_upper_phase() {
  // Drop the floor pockets and build the upper pockets of the floor layer.
  pool_.clear();
  free_.clear();
  active_.clear();
  std::fill(list_head_.begin(), list_head_.end(), kNil);
  upper_ = true;
  init_mode_ = true;
  h_ = -std::numeric_limits<double>::infinity();
  for (int s = 0; s < static_cast<int>(c_.size()); ++s) {
    query_neighbours(s);
    generate(s);
  }
  init_mode_ = false;
  if (init_list_.empty()) return;
  h0_ = std::numeric_limits<double>::infinity();
  for (const std::uint32_t pid : init_list_) h0_ = std::min(h0_, pool_[pid].z_lo);
  h_ = h0_;
  k_ = 0;
  stats_.first_window_base = h0_;
  for (const std::uint32_t pid : init_list_) {
    Pocket& pk = pool_[pid];
    const long b = static_cast<long>(std::floor((pk.z_lo - h0_) / dz_));
    if (b <= 0) {
      pk.state = PocketState::Active;
      pk.active_pos = static_cast<std::int32_t>(active_.size());
      active_.push_back(pid);
    } else {
      if (static_cast<std::size_t>(b) >= pending_.size()) pending_.resize(b + 1);
      pending_[b].push_back(pid);
      ++pending_count_;
    }
  }
  std::vector<std::uint32_t>().swap(init_list_);
}

void Depositor::raise_window_to(long k) {
  for (long b = k_ + 1; b <= k; ++b) activate_bucket(b);
  stats_.window_rises += static_cast<std::size_t>(k - k_);
  k_ = k;
  h_ = h0_ + static_cast<double>(k_) * dz_;
  fails_ = 0;
}

// One attempt (PHYSICS.md §7.1 step 2) from the randomly drawn active pocket pid: a random
// support sphere A of it; pid and the other active pockets touching A are tested with the radius
// r of the sphere to place.
bool Depositor::attempt(std::uint32_t pid, double r, Vec3& p, std::array<int, 3>& sup) {
  const Pocket& pk = pool_[pid];
  int nsph = 0;
  while (nsph < 3 && is_sphere(pk.sup[nsph])) ++nsph;
  const int A = pk.sup[rng_.below(static_cast<std::uint64_t>(nsph))];
  cand_.clear();
  cand_.push_back(pid);
  for (std::uint32_t q = list_head_[A]; q != kNil; q = pool_[q].next[slot_of(q, A)]) {
    if (q != pid && pool_[q].state == PocketState::Active) cand_.push_back(q);
  }
  bool found = false;
  for (const std::uint32_t q : cand_) {
    Vec3 x;
    ++stats_.evaluations;
    if (!evaluate(q, r, x)) continue;
    if (!found || x.z < p.z) {
      p = x;
      sup = pool_[q].sup;
      found = true;
    }
    if (!prm_.lowest_of_attempt) break;
  }
  return found;
}

// Cheap necessary test before an exact evaluation: the height at radius r, interpolated between
// the sample radii, is near the window.
bool Depositor::may_fit_window(const Pocket& pk, double r) const {
  const std::uint8_t all = static_cast<std::uint8_t>((1u << ns_) - 1u);
  if (pk.solved != all) return true;
  double z = pk.q[0].z;
  if (ns_ == 3) {
    z = r <= rbar_ ? pk.q[0].z + (pk.q[1].z - pk.q[0].z) * (r - rmin_) / (rbar_ - rmin_)
                   : pk.q[1].z + (pk.q[2].z - pk.q[1].z) * (r - rbar_) / (rmax_ - rbar_);
  }
  const double slack = 0.05 * rbar_;
  return z >= floor_z() - slack && z <= ceiling() + slack;
}

// Tests every active pocket; drops those entirely below the window. Picks a valid position at
// random (or the lowest one with lowest_of_attempt). False: the window holds no place for r.
bool Depositor::scan_window(double r, Vec3& p, std::array<int, 3>& sup) {
  ++stats_.window_scans;
  valid_.clear();
  for (std::size_t i = active_.size(); i-- > 0;) {
    const std::uint32_t pid = active_[i];
    if (refresh_height(pid) == 0) {
      kill(pid);  // moves an already visited pocket into slot i
      continue;
    }
    if (!may_fit_window(pool_[pid], r)) continue;
    Vec3 x;
    ++stats_.evaluations;
    if (evaluate(pid, r, x)) valid_.emplace_back(pid, x);
  }
  if (valid_.empty()) return false;
  std::size_t pick = 0;
  if (prm_.lowest_of_attempt) {
    for (std::size_t k = 1; k < valid_.size(); ++k)
      if (valid_[k].second.z < valid_[pick].second.z) pick = k;
  } else {
    pick = rng_.below(valid_.size());
  }
  p = valid_[pick].second;
  sup = pool_[valid_[pick].first].sup;
  return true;
}

void Depositor::upper_phase() {
  const std::size_t nmax = prm_.n_max;
  double r = r_next_;
  while (c_.size() < nmax && h_ < zmax_) {
    if (active_.empty()) {
      if (pending_count_ == 0) break;
      long b = k_ + 1;
      while (static_cast<std::size_t>(b) < pending_.size() && pending_[b].empty()) ++b;
      raise_window_to(b);
      continue;
    }
    Vec3 p;
    std::array<int, 3> sup{};
    bool found = false;
    if (fails_ < prm_.n_fail) {
      const std::uint32_t pid = active_[rng_.below(active_.size())];
      if (refresh_height(pid) == 0) {
        kill(pid);
        continue;  // bookkeeping, not an attempt
      }
      ++stats_.attempts;
      found = attempt(pid, r, p, sup);
      if (!found) {
        ++stats_.failed_attempts;
        ++fails_;
        continue;
      }
    } else if (prm_.exhaust_window) {
      found = scan_window(r, p, sup);
    }
    if (found) {
      place(p, r, sup);
      r = draw_radius();
      fails_ = 0;
      stats_.max_active_pockets = std::max(stats_.max_active_pockets, active_.size());
    } else {
      raise_window_to(k_ + 1);
    }
  }
  stats_.final_window_base = h_;
}

DepositionResult Depositor::run() {
  DepositionResult res;
  floor_phase();
  res.floor_count = c_.size();
  double area = 0.0;
  for (std::size_t i = 0; i < res.floor_count; ++i) area += R_[i] * R_[i];
  res.floor_areal_fraction = std::numbers::pi * area / (lx_ * ly_);
  if (c_.size() < prm_.n_max) {
    start_upper_phase();
    upper_phase();
  }
  res.centres = std::move(c_);
  res.radii = std::move(R_);
  res.supports = std::move(sup_);
  res.stats = stats_;
  return res;
}

}  // namespace

void validate(const DepositionParams& p) {
  auto fail = [](const std::string& key, double v, const std::string& allowed) {
    throw std::invalid_argument("deposition: " + key + " = " + std::to_string(v) +
                                " is out of range; allowed: " + allowed);
  };
  if (!(p.mean_radius > 0.0) || !std::isfinite(p.mean_radius))
    fail("mean_radius", p.mean_radius, "> 0");
  if (!(p.dispersion >= 0.0 && p.dispersion <= 0.3)) fail("dispersion", p.dispersion, "[0, 0.3]");
  const double dmax = 2.0 * p.mean_radius * (1.0 + p.dispersion);
  if (!(p.lx >= dmax) || !std::isfinite(p.lx)) fail("lx", p.lx, ">= 2 R_max");
  if (!(p.ly >= dmax) || !std::isfinite(p.ly)) fail("ly", p.ly, ">= 2 R_max");
  if (!(p.max_height > 0.0)) fail("max_height", p.max_height, "> 0");
  if (!(p.layer_thickness_fraction > 0.0) || !std::isfinite(p.layer_thickness_fraction))
    fail("layer_thickness_fraction", p.layer_thickness_fraction, "> 0");
  if (p.n_fail < 1) fail("n_fail", p.n_fail, ">= 1");
  if (!(p.window_depth_fraction >= 0.0))
    fail("window_depth_fraction", p.window_depth_fraction, ">= 0 (may be infinite)");
  if (p.n_max > 0x7fffffffu) fail("n_max", static_cast<double>(p.n_max), "< 2^31");
}

DepositionResult deposit_powell(const DepositionParams& p) {
  validate(p);
  Depositor d(p);
  return d.run();
}

PlaneSupport box_plane(int code, double lx, double ly) {
  switch (code) {
    case kSupportFloor:
      return {{0.0, 0.0, 1.0}, 0.0};
    case kSupportWallX0:
      return {{1.0, 0.0, 0.0}, 0.0};
    case kSupportWallX1:
      return {{-1.0, 0.0, 0.0}, -lx};
    case kSupportWallY0:
      return {{0.0, 1.0, 0.0}, 0.0};
    case kSupportWallY1:
      return {{0.0, -1.0, 0.0}, -ly};
    default:
      throw std::invalid_argument("box_plane: not a plane code: " + std::to_string(code));
  }
}

PlacementCheck check_placement(const DepositionResult& res, std::size_t i, double lx, double ly) {
  PlacementCheck pc;
  const Vec3 p = res.centres.at(i);
  const double r = res.radii.at(i);
  const auto& sup = res.supports.at(i);
  std::array<Vec3, 3> q;
  for (int m = 0; m < 3; ++m) {
    const int s = sup[m];
    if (s >= 0) {
      if (static_cast<std::size_t>(s) >= i) {
        pc.supports_precede = false;
        continue;
      }
      ++pc.n_supports;
      const SphereSupport ss{res.centres[s], res.radii[s]};
      pc.max_residual = std::max(pc.max_residual, std::abs(norm(p - ss.c) - (r + ss.R)));
      q[m] = contact_point(ss, p);
    } else if (s <= kSupportFloor && s >= kSupportWallY1) {
      ++pc.n_supports;
      const PlaneSupport pl = box_plane(s, lx, ly);
      pc.max_residual = std::max(pc.max_residual, std::abs(dot(pl.n, p) - pl.offset - r));
      q[m] = contact_point(pl, p, r);
      if (s == kSupportFloor) pc.rests_on_floor = true;
    }
  }
  if (pc.rests_on_floor) {
    pc.stable = true;
  } else if (pc.n_supports == 3) {
    pc.margin = stability_margin(p, q);
    pc.stable = is_gravitationally_stable(p, q);
  }
  return pc;
}

}  // namespace tiltdem
