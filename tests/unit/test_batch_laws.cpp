// The SIMD batch form of the pair laws (contact/batch_laws.hpp) gives, lane by lane, bitwise the
// result of the scalar law (contact/laws.hpp, cohesion.hpp) with the kinematics the force loop
// builds (engine/forces.hpp), for every supported law, every SIMD width this CPU has, pairs and
// walls, over random states that reach every branch (contact or not, sliding or not, frame
// rotation or not, bridges forming, holding, rupturing).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

#include "contact/batch_laws.hpp"
#include "contact/capillary.hpp"
#include "contact/cohesion.hpp"
#include "contact/laws.hpp"
#include "core/units.hpp"

using namespace tiltdem;

namespace {

bool same(double a, double b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}

/// One random pair state: geometry, velocities, spring, flags.
struct Case {
  double dx, dy, dz, ri, rj, mi, mj, dv[3], ws[3], xi[3];
  std::uint8_t flags;
};

Case random_case(std::mt19937_64& rng, double range) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), r(0.45, 0.55);
  Case c{};
  c.ri = r(rng);
  c.rj = r(rng);
  c.mi = c.ri * c.ri * c.ri * 8.0;
  c.mj = c.rj * c.rj * c.rj * 8.0;
  // Distance: overlapping, just touching, or separated within (and a bit beyond) the range.
  const double rsum = c.ri + c.rj;
  const double d =
      rsum * (1.0 + 0.004 * u(rng)) + (u(rng) > 0.5 ? range * 1.2 * (u(rng) + 1.0) / 2 : 0.0);
  double nx = u(rng), ny = u(rng), nz = u(rng);
  const double l = std::sqrt(nx * nx + ny * ny + nz * nz) + 1e-300;
  c.dx = d * nx / l, c.dy = d * ny / l, c.dz = d * nz / l;
  const double vs = u(rng) > 0.8 ? 1.0 : 0.01;  // some fast pairs (sliding)
  for (int k = 0; k < 3; ++k) {
    c.dv[k] = vs * u(rng);
    c.ws[k] = vs * u(rng);
    c.xi[k] = (u(rng) > 0.3 ? 1e-3 : 1e-6) * u(rng);
  }
  if (u(rng) > 0.9) c.dv[0] = c.dv[1] = c.dv[2] = c.ws[0] = c.ws[1] = c.ws[2] = 0.0;  // at rest
  if (u(rng) > 0.9) c.xi[0] = c.xi[1] = c.xi[2] = 0.0;
  c.flags = static_cast<std::uint8_t>((u(rng) > 0.0 ? pair_flag::touching : 0) |
                                      (u(rng) > 0.0 ? pair_flag::bridge : 0) |
                                      (u(rng) > 0.6 ? pair_flag::sliding : 0));
  return c;
}

/// law.evaluate on kinematics k with the case's spring and flags; force and arm exactly +0 where
/// the pair does not interact (what the batch lanes hold).
template <class Law>
void evaluate_reference(const Law& law, const ContactParams& cp, const PairKinematics& k,
                        const Case& c, Vec3& xi, std::uint8_t& flags, bool& hit, Vec3& f,
                        Vec3& arm) {
  xi = {c.xi[0], c.xi[1], c.xi[2]};
  flags = c.flags;
  PairForce out;
  hit = law.evaluate(cp, k, xi, flags, out);
  f = hit ? out.force : Vec3{};
  arm = hit ? out.arm : Vec3{};
}

/// Scalar reference: the kinematics of PairLoop::rows, then law.evaluate.
template <class Law>
void scalar(const Law& law, const ContactParams& cp, const Case& c, Vec3& xi, std::uint8_t& flags,
            bool& hit, Vec3& f, Vec3& ti, Vec3& tj) {
  const double d2 = c.dx * c.dx + c.dy * c.dy + c.dz * c.dz;
  const double d = std::sqrt(d2);
  const double inv_d = 1.0 / d;
  PairKinematics k;
  k.n = {c.dx * inv_d, c.dy * inv_d, c.dz * inv_d};
  const double rsum = c.ri + c.rj;
  k.delta = rsum - d;
  k.m_eff = c.mi * c.mj / (c.mi + c.mj);
  const Vec3 wsum{c.ws[0], c.ws[1], c.ws[2]};
  k.vc = Vec3{c.dv[0], c.dv[1], c.dv[2]} + cross(wsum, k.n);
  k.r_i = c.ri;
  k.r_j = c.rj;
  k.r_h = 2.0 * c.ri * c.rj / rsum;
  k.mu = cp.mu;
  Vec3 arm;
  evaluate_reference(law, cp, k, c, xi, flags, hit, f, arm);
  ti = c.ri * arm;
  tj = c.rj * arm;
}

/// Scalar reference for a wall: the kinematics of PairLoop::wall (n, delta given).
template <class Law>
void scalar_wall(const Law& law, const ContactParams& cp, const Case& c, const Vec3& n,
                 double delta, Vec3& xi, std::uint8_t& flags, bool& hit, Vec3& f, Vec3& ti) {
  PairKinematics k;
  k.n = n;
  k.delta = delta;
  k.m_eff = c.mi;
  const Vec3 w{c.ws[0], c.ws[1], c.ws[2]};  // here: the angular velocity
  k.vc = Vec3{c.dv[0], c.dv[1], c.dv[2]} + cross(c.ri * w, k.n);
  k.r_i = c.ri;
  k.r_j = 0.0;
  k.r_h = 2.0 * c.ri;
  k.mu = cp.mu_wall;
  Vec3 arm;
  evaluate_reference(law, cp, k, c, xi, flags, hit, f, arm);
  ti = c.ri * arm;
}

struct Tally {
  std::size_t lanes = 0, hits = 0, touching = 0, sliding = 0, bridges = 0;
};

template <class Law>
void check_law(const char* name, const Law& law, const ContactParams& cp, Tally& tally) {
  using K = batch::KernelOf<Law>;
  static_assert(batch::BatchOf<Law>::supported);
  const batch::LawParams lp = batch::law_params(law, cp);
  std::mt19937_64 rng(12345);
  const double range = law.range();
  for (const int width : {2, 4, 8}) {
    if (width > batch::native_width()) continue;
    for (int round = 0; round < 40; ++round) {
      const std::size_t n = 1 + static_cast<std::size_t>(rng() % batch::PairBatch::capacity);
      std::vector<Case> cases(n);
      auto b = std::make_unique<batch::PairBatch>();
      auto wb = std::make_unique<batch::WallBatch>();
      std::vector<Vec3> wn(n);
      std::vector<double> wd(n);
      for (std::size_t k = 0; k < n; ++k) {
        const Case c = cases[k] = random_case(rng, range);
        b->dx[k] = c.dx, b->dy[k] = c.dy, b->dz[k] = c.dz;
        b->ri[k] = c.ri, b->rj[k] = c.rj, b->mi[k] = c.mi, b->mj[k] = c.mj;
        b->dvx[k] = c.dv[0], b->dvy[k] = c.dv[1], b->dvz[k] = c.dv[2];
        b->wsx[k] = c.ws[0], b->wsy[k] = c.ws[1], b->wsz[k] = c.ws[2];
        b->xix[k] = c.xi[0], b->xiy[k] = c.xi[1], b->xiz[k] = c.xi[2];
        b->flags[k] = c.flags;
        // Wall: the pair's direction as the normal, overlap from the pair's gap.
        const double d = std::sqrt(c.dx * c.dx + c.dy * c.dy + c.dz * c.dz);
        wn[k] = {c.dx / d, c.dy / d, c.dz / d};
        wd[k] = (c.ri + c.rj - d) * 0.5;
        wb->nx[k] = wn[k].x, wb->ny[k] = wn[k].y, wb->nz[k] = wn[k].z;
        wb->delta[k] = wd[k];
        wb->ri[k] = c.ri, wb->mi[k] = c.mi;
        wb->vx[k] = c.dv[0], wb->vy[k] = c.dv[1], wb->vz[k] = c.dv[2];
        wb->wsx[k] = c.ri * c.ws[0], wb->wsy[k] = c.ri * c.ws[1], wb->wsz[k] = c.ri * c.ws[2];
        wb->xix[k] = c.xi[0], wb->xiy[k] = c.xi[1], wb->xiz[k] = c.xi[2];
        wb->flags[k] = c.flags;
      }
      ASSERT_TRUE(batch::evaluate_width<K>(width, lp, *b, n));
      ASSERT_TRUE(batch::evaluate_width<K>(width, lp, *wb, n));
      std::uint64_t touching = 0, sliding = 0, bridges = 0, wall_touching = 0;
      double max_overlap = 0.0, wall_max_overlap = 0.0;
      for (std::size_t k = 0; k < n; ++k) {
        Vec3 xi, f, ti, tj;
        std::uint8_t flags = 0;
        bool hit = false;
        scalar(law, cp, cases[k], xi, flags, hit, f, ti, tj);
        const auto msg = [&] {
          return testing::Message() << name << " width " << width << " lane " << k;
        };
        EXPECT_EQ(b->hit[k] != 0, hit) << msg();
        EXPECT_EQ(static_cast<std::uint8_t>(b->flags[k]), flags) << msg();
        EXPECT_TRUE(same(b->xix[k], xi.x) && same(b->xiy[k], xi.y) && same(b->xiz[k], xi.z))
            << msg();
        EXPECT_TRUE(same(b->fx[k], f.x) && same(b->fy[k], f.y) && same(b->fz[k], f.z)) << msg();
        EXPECT_TRUE(same(b->tix[k], ti.x) && same(b->tiy[k], ti.y) && same(b->tiz[k], ti.z))
            << msg();
        EXPECT_TRUE(same(b->tjx[k], tj.x) && same(b->tjy[k], tj.y) && same(b->tjz[k], tj.z))
            << msg();
        if (hit) {
          touching += (flags & pair_flag::touching) != 0;
          sliding += (flags & pair_flag::sliding) != 0;
          bridges += (flags & pair_flag::bridge) != 0;
          const double delta = cases[k].ri + cases[k].rj -
                               std::sqrt(cases[k].dx * cases[k].dx + cases[k].dy * cases[k].dy +
                                         cases[k].dz * cases[k].dz);
          max_overlap = std::max(max_overlap, delta);
        }
        ++tally.lanes;
        tally.hits += hit;
        tally.touching += hit && (flags & pair_flag::touching);
        tally.sliding += hit && (flags & pair_flag::sliding);
        tally.bridges += hit && (flags & pair_flag::bridge);
        // Wall.
        Vec3 wxi, wf, wti;
        std::uint8_t wflags = 0;
        bool whit = false;
        scalar_wall(law, cp, cases[k], wn[k], wd[k], wxi, wflags, whit, wf, wti);
        EXPECT_EQ(wb->hit[k] != 0, whit) << msg() << " (wall)";
        EXPECT_EQ(static_cast<std::uint8_t>(wb->flags[k]), wflags) << msg() << " (wall)";
        EXPECT_TRUE(same(wb->xix[k], wxi.x) && same(wb->xiy[k], wxi.y) && same(wb->xiz[k], wxi.z))
            << msg() << " (wall)";
        EXPECT_TRUE(same(wb->fx[k], wf.x) && same(wb->fy[k], wf.y) && same(wb->fz[k], wf.z))
            << msg() << " (wall)";
        EXPECT_TRUE(same(wb->tix[k], wti.x) && same(wb->tiy[k], wti.y) && same(wb->tiz[k], wti.z))
            << msg() << " (wall)";
        if (whit) {
          wall_touching += (wflags & pair_flag::touching) != 0;
          wall_max_overlap = std::max(wall_max_overlap, wd[k]);
        }
      }
      EXPECT_EQ(b->touching, touching) << name;
      EXPECT_EQ(b->sliding, sliding) << name;
      EXPECT_EQ(b->bridges, bridges) << name;
      EXPECT_TRUE(same(b->max_overlap, max_overlap)) << name;
      EXPECT_EQ(wb->touching, wall_touching) << name;
      EXPECT_TRUE(same(wb->max_overlap, wall_max_overlap)) << name;
    }
  }
}

ContactParams params(bool tension_cut) {
  ContactParams cp;
  cp.set_restitution(0.8);
  cp.mu = 0.4;
  cp.mu_wall = 0.3;
  cp.dt = 0.05;
  cp.tension_cut = tension_cut;
  return cp;
}

CapillaryParams bridge_params(BridgeFormation form_on, CoulombNormal cn, bool walls) {
  const double d = 1e-3, rho = 2500.0;
  const double m = 3.14159265358979 / 6.0 * d * d * d * rho;
  const Units units = Units::from_physical(d, rho, 2e5 * m * 9.81 / d);
  CapillaryInputs in;
  in.form_on = form_on;
  in.coulomb_normal = cn;
  in.walls = walls;
  in.range_ref_fraction = 0.05;  // a wide range: many pairs beyond contact in the cases
  return make_capillary_params(in, units);
}

template <class C>
void check_tangentials(const char* cohesion, const C& c, Tally& t) {
  using HR = HistoryRotation;
  using CV = CoulombVariant;
  for (const bool cut : {true, false}) {
    const ContactParams cp = params(cut);
    std::string n = std::string(cohesion) + (cut ? " cut" : " no-cut");
    check_law((n + " rescale/lammps").c_str(),
              PairLaw<CundallStrack<HR::rescale, CV::lammps>, C>{c}, cp, t);
    check_law((n + " rescale/liggghts").c_str(),
              PairLaw<CundallStrack<HR::rescale, CV::liggghts>, C>{c}, cp, t);
    check_law((n + " project/lammps").c_str(),
              PairLaw<CundallStrack<HR::project_only, CV::lammps>, C>{c}, cp, t);
    check_law((n + " project/liggghts").c_str(),
              PairLaw<CundallStrack<HR::project_only, CV::liggghts>, C>{c}, cp, t);
    check_law((n + " no-history").c_str(), PairLaw<CoulombNoHistory, C>{c}, cp, t);
  }
}

}  // namespace

TEST(BatchLaws, lanes_are_bitwise_the_scalar_law_dry) {
  Tally t;
  check_tangentials("dry", NoCohesion{}, t);
  std::printf(
      "[measured] dry: %zu lanes (widths up to %d), %zu interacting, %zu touching, %zu "
      "sliding\n",
      t.lanes, batch::native_width(), t.hits, t.touching, t.sliding);
  EXPECT_GT(t.sliding, t.lanes / 50);
  EXPECT_LT(t.touching, t.lanes * 9 / 10);
}

TEST(BatchLaws, lanes_are_bitwise_the_scalar_law_capillary_model_A) {
  Tally t;
  for (const auto form : {BridgeFormation::contact, BridgeFormation::distance})
    for (const auto cn : {CoulombNormal::contact, CoulombNormal::total, CoulombNormal::jkr_like})
      for (const bool walls : {false, true})
        check_tangentials("capillary", CapillaryLinear{bridge_params(form, cn, walls)}, t);
  std::printf(
      "[measured] capillary: %zu lanes, %zu interacting, %zu touching, %zu sliding, %zu "
      "bridged\n",
      t.lanes, t.hits, t.touching, t.sliding, t.bridges);
  EXPECT_GT(t.bridges, t.lanes / 10);
  EXPECT_GT(t.hits, t.touching + t.lanes / 20);  // bridges beyond contact
}

TEST(BatchLaws, laws_without_a_batch_form_are_not_claimed) {
  EXPECT_FALSE(
      (batch::BatchOf<PairLaw<CundallStrack<HistoryRotation::rescale, CoulombVariant::lammps>,
                              TensileBond<NoCohesion>>>::supported));
  EXPECT_FALSE((batch::BatchOf<PairLaw<CoulombNoHistory, CapillaryWillett>>::supported));
  EXPECT_TRUE((batch::BatchOf<PairLaw<CoulombNoHistory, CapillaryLinear>>::supported));
}
