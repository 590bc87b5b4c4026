// LAMMPS export (SPEC §2 interop, §7): the data file reads back, the coefficients are the SI
// values of our law, and, where LAMMPS is installed, LAMMPS run on the exported input follows the
// same trajectories as tiltdem's engine (so the input lines are the same law).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "engine/system.hpp"
#include "io/lammps_export.hpp"

using namespace tiltdem;
namespace fs = std::filesystem;

namespace {

constexpr double kDiameter = 1e-3;     // m
constexpr double kDensity = 2500.0;    // kg/m^3
constexpr double kStiffness = 2560.0;  // N/m
constexpr double kRestitution = 0.8;

/// Fresh scratch directory, removed at the end of the test.
struct ScratchDir {
  fs::path path;
  explicit ScratchDir(const std::string& tag) {
    path = fs::temp_directory_path() /
           ("tiltdem_lammps_" + tag + "_" + std::to_string(static_cast<long>(::getpid())));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

struct DataAtom {
  long id = 0;
  int type = 0;
  double diameter = 0, density = 0, x = 0, y = 0, z = 0;
  double v[6] = {};
};

struct DataFile {
  long natoms = -1;
  int ntypes = -1;
  double lo[3] = {}, hi[3] = {};
  std::map<long, DataAtom> atoms;
};

/// A small reader for the subset of the LAMMPS data format we write.
DataFile read_data(const fs::path& path) {
  std::ifstream in(path);
  DataFile d;
  std::string line;
  std::getline(in, line);  // title
  auto next_content = [&in, &line]() {
    while (std::getline(in, line))
      if (line.find_first_not_of(" \t\r") != std::string::npos) return true;
    return false;
  };
  while (next_content()) {
    std::istringstream ss(line);
    if (line.find("atoms") != std::string::npos && line.find("Atoms") == std::string::npos) {
      ss >> d.natoms;
    } else if (line.find("atom types") != std::string::npos) {
      ss >> d.ntypes;
    } else if (line.find("lo ") != std::string::npos) {
      double lo = 0, hi = 0;
      std::string name;
      ss >> lo >> hi >> name;
      const int k = name[0] - 'x';
      d.lo[k] = lo, d.hi[k] = hi;
    } else if (line.rfind("Atoms", 0) == 0) {
      for (long k = 0; k < d.natoms && next_content(); ++k) {
        std::istringstream row(line);
        DataAtom a;
        row >> a.id >> a.type >> a.diameter >> a.density >> a.x >> a.y >> a.z;
        d.atoms[a.id] = a;
      }
    } else if (line.rfind("Velocities", 0) == 0) {
      for (long k = 0; k < d.natoms && next_content(); ++k) {
        std::istringstream row(line);
        long id = 0;
        row >> id;
        for (double& c : d.atoms[id].v) row >> c;
      }
    }
  }
  return d;
}

/// Value of the whitespace-separated fields of the first line starting with `prefix`.
std::vector<std::string> fields_of(const std::string& text, const std::string& prefix) {
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(prefix, 0) != 0) continue;
    std::istringstream ss(line.substr(prefix.size()));
    std::vector<std::string> f;
    for (std::string w; ss >> w;) f.push_back(w);
    return f;
  }
  return {};
}

double zeta_of(double e) {
  const double l = std::log(e);
  return -l / std::sqrt(l * l + std::numbers::pi * std::numbers::pi);
}

/// Engine set-up shared by the tests: 1 mm glass spheres, k_n = 2560 N/m, e = 0.8,
/// dt = t_c/50 of two spheres. Positions/velocities are given in SI.
struct Case {
  Units u = Units::from_physical(kDiameter, kDensity, kStiffness);
  Box box;
  ContactParams cp;
  double skin = 0.1;
  double g_si = 9.81;

  explicit Case(double steps_per_tc = 50.0) {
    cp.kn = 1.0;
    cp.kt = 2.0 / 7.0;
    cp.set_restitution(kRestitution);
    cp.mu = 0.4;
    cp.mu_wall = 0.3;
    cp.rotation = HistoryRotation::project_only;  // what gran/hooke/history does
    cp.dt = cp.collision_time(0.5) / steps_per_tc;
    box.lx = box.ly = 20.0;
    box.height = 20.0;
  }
  void add(Particles& p, const Vec3& x_si, double d_si, const Vec3& v_si, const Vec3& w_si) const {
    const double rho = kDensity / u.density();
    const std::size_t i = p.add((1.0 / u.length) * x_si, 0.5 * d_si / u.length, rho);
    p.set_vel(i, (1.0 / u.velocity()) * v_si);
    p.set_omega(i, (1.0 / u.angular_velocity()) * w_si);
  }
};

/// State of one atom, SI: x y z vx vy vz wx wy wz.
using State = std::array<double, 9>;
using Trajectory = std::map<long, std::map<long, State>>;  // step -> id (LAMMPS id) -> state

struct TiltdemRun {
  Trajectory trajectory;
  long sliding_steps = 0;        // steps with some contact (sphere or wall) at the Coulomb cap
  long first_tensile_step = -1;  // first step at which a wall contact pulls (no tension cut)
};

TiltdemRun run_tiltdem(const Case& c, const Particles& start, long steps, long every) {
  System s;
  s.particles = start;
  s.walls = c.box.walls();
  s.contact = c.cp;
  s.dt = c.cp.dt;
  s.neighbors.skin = c.skin;
  const Vec3 g{0.0, 0.0, -c.g_si / c.u.acceleration()};
  s.initialize(g);
  TiltdemRun run;
  auto record = [&](long step) {
    const Particles& p = s.particles;
    const double L = c.u.length, V = c.u.velocity(), W = c.u.angular_velocity();
    for (std::size_t i = 0; i < p.size(); ++i)
      run.trajectory[step][p.id[i] + 1] = {p.x[i] * L,  p.y[i] * L,  p.z[i] * L,
                                           p.vx[i] * V, p.vy[i] * V, p.vz[i] * V,
                                           p.wx[i] * W, p.wy[i] * W, p.wz[i] * W};
  };
  record(0);
  for (long k = 1; k <= steps; ++k) {
    s.step(g);
    bool sliding = s.contact_stats().sliding > 0;
    for (std::uint8_t f : s.neighbors.wall_flags) sliding |= (f & pair_flag::sliding) != 0;
    run.sliding_steps += sliding;
    // A lone sphere on the floor: the contact force is the floor's normal force.
    const Particles& p = s.particles;
    if (run.first_tensile_step < 0 && p.size() == 1 && p.z[0] < p.radius[0] && p.fz[0] < 0.0)
      run.first_tensile_step = k;
    if (k % every == 0) record(k);
  }
  return run;
}

std::string lammps_executable() {
  if (const char* env = std::getenv("TILTDEM_LMP")) return env;
  return "/usr/bin/lmp";
}

/// Runs LAMMPS on the exported packing and input lines; returns its dumped trajectory.
Trajectory run_lammps(const Case& c, const Particles& start, long steps, long every,
                      const std::string& tag, bool polydisperse_lines = false) {
  ScratchDir dir(tag);
  write_lammps_data((dir.path / "packing.data").string(), start, c.box, c.u);
  {
    std::ofstream in(dir.path / "in.test");
    in << lammps_preamble_lines() << "read_data packing.data\n"
       << (polydisperse_lines ? lammps_input_lines(c.cp, c.u, c.skin, c.g_si, c.box, start)
                              : lammps_input_lines(c.cp, c.u, c.skin, c.g_si, c.box))
       << "dump d all custom " << every << " dump.txt id x y z vx vy vz omegax omegay omegaz\n"
       << "dump_modify d format float %.17g sort id\n"
       << "thermo 0\n"
       << "run " << steps << "\n";
  }
  const std::string cmd = "cd '" + dir.path.string() + "' && OMP_NUM_THREADS=1 '" +
                          lammps_executable() +
                          "' -in in.test -log log.lammps -screen none -nocite > lmp.out 2>&1";
  const int rc = std::system(cmd.c_str());
  if (rc != 0) {
    std::stringstream ss;
    for (const char* name : {"log.lammps", "lmp.out"}) {  // lmp.out: MPI start-up errors
      std::ifstream f(dir.path / name);
      ss << "--- " << name << ":\n";
      if (f && f.peek() != std::ifstream::traits_type::eof()) ss << f.rdbuf();
      ss << "\n";
    }
    ADD_FAILURE() << "LAMMPS failed (" << rc << "):\n" << ss.str();
    return {};
  }
  Trajectory t;
  std::ifstream dump(dir.path / "dump.txt");
  std::string line;
  long step = -1, natoms = 0;
  while (std::getline(dump, line)) {
    if (line == "ITEM: TIMESTEP") {
      dump >> step;
    } else if (line == "ITEM: NUMBER OF ATOMS") {
      dump >> natoms;
    } else if (line.rfind("ITEM: ATOMS", 0) == 0) {
      for (long k = 0; k < natoms; ++k) {
        long id = 0;
        State st{};
        dump >> id;
        for (double& v : st) dump >> v;
        t[step][id] = st;
      }
    }
  }
  return t;
}

/// Largest difference between two trajectories, positions relative to 1 mm, velocities to 1 m/s,
/// angular velocities to 1000 rad/s.
double max_difference(const Trajectory& a, const Trajectory& b) {
  double worst = 0.0;
  const double scale[3] = {1e-3, 1.0, 1e3};
  EXPECT_EQ(a.size(), b.size());
  for (const auto& [step, atoms] : a) {
    const auto it = b.find(step);
    if (it == b.end()) {
      ADD_FAILURE() << "step " << step << " missing";
      return INFINITY;
    }
    for (const auto& [id, s] : atoms) {
      const auto jt = it->second.find(id);
      if (jt == it->second.end()) {
        ADD_FAILURE() << "atom " << id << " missing at step " << step;
        return INFINITY;
      }
      for (int k = 0; k < 9; ++k)
        worst = std::max(worst, std::abs(s[k] - jt->second[k]) / scale[k / 3]);
    }
  }
  return worst;
}

bool have_lammps() {
  return fs::exists(lammps_executable());
}

}  // namespace

// ---- data file ---------------------------------------------------------------------------

TEST(LammpsData, file_reads_back_with_ids_diameters_positions_in_si) {
  Case c;
  Particles p;
  c.add(p, {1e-3, 2e-3, 0.5e-3}, 1.0e-3, {0.1, -0.2, 0.3}, {10, 20, -30});
  c.add(p, {3e-3, 4e-3, 1.0e-3}, 0.9e-3, {0, 0, -1}, {0, 0, 0});
  c.add(p, {5e-3, 6e-3, 7.5e-3}, 0.8e-3, {1e-4, 0, 0}, {0, 5, 0});
  p.id = {7, 3, 11};  // stable ids need not be slot numbers
  ScratchDir dir("data");
  const fs::path file = dir.path / "packing.data";
  write_lammps_data(file.string(), p, c.box, c.u);
  const DataFile d = read_data(file);

  ASSERT_EQ(d.natoms, 3);
  EXPECT_EQ(d.ntypes, 1);
  ASSERT_EQ(d.atoms.size(), 3u);
  const double V = c.u.velocity(), W = c.u.angular_velocity();
  for (std::size_t i = 0; i < p.size(); ++i) {
    const auto it = d.atoms.find(p.id[i] + 1);
    ASSERT_NE(it, d.atoms.end()) << "id " << p.id[i];
    const DataAtom& a = it->second;
    EXPECT_EQ(a.type, 1);
    EXPECT_NEAR(a.diameter, 2.0 * p.radius[i] * kDiameter, 1e-18);
    // The density reproduces the mass exactly (here: the glass density itself).
    EXPECT_NEAR(a.density, kDensity, 1e-9);
    const double m_si = std::numbers::pi / 6.0 * std::pow(a.diameter, 3) * a.density;
    EXPECT_NEAR(m_si / (p.mass[i] * c.u.mass), 1.0, 1e-14);
    EXPECT_NEAR(a.x, p.x[i] * kDiameter, 1e-18);
    EXPECT_NEAR(a.y, p.y[i] * kDiameter, 1e-18);
    EXPECT_NEAR(a.z, p.z[i] * kDiameter, 1e-18);
    const double expect_v[6] = {p.vx[i] * V, p.vy[i] * V, p.vz[i] * V,
                                p.wx[i] * W, p.wy[i] * W, p.wz[i] * W};
    for (int k = 0; k < 6; ++k)
      EXPECT_NEAR(a.v[k], expect_v[k], 1e-12 * (1 + std::abs(expect_v[k])));
  }
  EXPECT_NEAR(d.atoms.at(8).v[0], 0.1, 1e-15);
  EXPECT_NEAR(d.atoms.at(8).v[5], -30.0, 1e-12);
  // The box encloses the five walls and every sphere, with headroom above the pile.
  EXPECT_LT(d.lo[0], 0.0);
  EXPECT_LT(d.lo[1], 0.0);
  EXPECT_LT(d.lo[2], 0.0);
  EXPECT_GT(d.hi[0], c.box.lx * kDiameter);
  EXPECT_GT(d.hi[1], c.box.ly * kDiameter);
  EXPECT_GT(d.hi[2], c.box.height * kDiameter);
  for (const auto& [id, a] : d.atoms) {
    EXPECT_GT(a.z - 0.5 * a.diameter, d.lo[2]) << id;
    EXPECT_LT(a.z + 0.5 * a.diameter, d.hi[2]) << id;
  }
}

TEST(LammpsData, box_grows_above_a_pile_higher_than_the_box) {
  Case c;
  Particles p;
  c.add(p, {1e-3, 1e-3, 30e-3}, 1e-3, {}, {});  // above the nominal height of 20 mm
  const LammpsBounds b = lammps_bounds(p, c.box, c.u);
  EXPECT_GT(b.hi[2], 30.5e-3 + 1e-3);
}

TEST(LammpsData, unwritable_path_throws) {
  Case c;
  Particles p;
  c.add(p, {1e-3, 1e-3, 1e-3}, 1e-3, {}, {});
  EXPECT_THROW(write_lammps_data("/nonexistent-dir/x.data", p, c.box, c.u), std::runtime_error);
}

// ---- coefficients ------------------------------------------------------------------------

TEST(LammpsInput, monodisperse_coefficients_equal_hand_computed_si_values) {
  Case c;
  c.cp.tension_cut = true;
  const std::string lines = lammps_input_lines(c.cp, c.u, c.skin, 9.81, c.box);

  // By hand, in SI: m = pi/6 D^3 rho; pair m_eff = m/2, wall m_eff = m.
  const double m = std::numbers::pi / 6.0 * std::pow(kDiameter, 3) * kDensity;  // 1.309e-6 kg
  const double zeta = zeta_of(kRestitution);                                    // 0.07085
  const double bn_pair = 2.0 * zeta * std::sqrt(0.5 * m * kStiffness);
  const double gamman = bn_pair / (0.5 * m);  // ~ 8862 1/s
  const double gamman_wall = 2.0 * zeta * std::sqrt(m * kStiffness) / m;
  const double w_pair = std::sqrt(kStiffness / (0.5 * m));
  const double tc = std::numbers::pi / std::sqrt(w_pair * w_pair - 0.25 * gamman * gamman);
  EXPECT_NEAR(gamman, 8862.0, 1.0);
  EXPECT_NEAR(tc, 5.0e-5, 0.1e-5);

  const auto pair = fields_of(lines, "pair_style gran/hooke/history ");
  ASSERT_EQ(pair.size(), 7u) << lines;
  EXPECT_NEAR(std::stod(pair[0]) / kStiffness, 1.0, 1e-13);
  EXPECT_NEAR(std::stod(pair[1]) / (2.0 / 7.0 * kStiffness), 1.0, 1e-13);
  EXPECT_NEAR(std::stod(pair[2]) / gamman, 1.0, 1e-13);
  EXPECT_NEAR(std::stod(pair[3]) / (0.5 * gamman), 1.0, 1e-13);
  EXPECT_EQ(std::stod(pair[4]), 0.4);
  EXPECT_EQ(pair[5], "1");
  EXPECT_EQ(pair[6], "limit_damping");

  for (const std::string fix : {"fix tiltdem_wall_x all wall/gran hooke/history ",
                                "fix tiltdem_wall_y all wall/gran hooke/history ",
                                "fix tiltdem_floor all wall/gran hooke/history "}) {
    const auto w = fields_of(lines, fix);
    ASSERT_EQ(w.size(), 9u) << fix << "\n" << lines;
    EXPECT_NEAR(std::stod(w[0]) / kStiffness, 1.0, 1e-13);
    EXPECT_NEAR(std::stod(w[1]) / (2.0 / 7.0 * kStiffness), 1.0, 1e-13);
    EXPECT_NEAR(std::stod(w[2]) / gamman_wall, 1.0, 1e-13);
    EXPECT_NEAR(std::stod(w[3]) / (0.5 * gamman_wall), 1.0, 1e-13);
    EXPECT_EQ(std::stod(w[4]), 0.3);
    EXPECT_EQ(w[5], "1");
  }
  const auto wx = fields_of(lines, "fix tiltdem_wall_x all wall/gran hooke/history ");
  EXPECT_EQ(wx[6], "xplane");
  EXPECT_EQ(std::stod(wx[7]), 0.0);
  EXPECT_NEAR(std::stod(wx[8]), 20e-3, 1e-15);
  const auto fl = fields_of(lines, "fix tiltdem_floor all wall/gran hooke/history ");
  EXPECT_EQ(fl[6], "zplane");
  EXPECT_EQ(fl[8], "NULL");

  EXPECT_NEAR(std::stod(fields_of(lines, "timestep ").at(0)) / (tc / 50.0), 1.0, 1e-12);
  EXPECT_NEAR(std::stod(fields_of(lines, "neighbor ").at(0)), 0.1e-3, 1e-18);
  EXPECT_EQ(fields_of(lines, "neighbor ").at(1), "bin");
  const auto grav = fields_of(lines, "fix tiltdem_gravity all gravity ");
  ASSERT_EQ(grav.size(), 5u);
  EXPECT_EQ(std::stod(grav[0]), 9.81);
  EXPECT_EQ(grav[4], "-1");
  EXPECT_EQ(fields_of(lines, "neigh_modify "),
            (std::vector<std::string>{"delay", "0", "every", "1", "check", "yes"}));
  EXPECT_EQ(fields_of(lines, "comm_modify "), (std::vector<std::string>{"vel", "yes"}));
  EXPECT_EQ(fields_of(lines, "fix tiltdem_nve all "), (std::vector<std::string>{"nve/sphere"}));
}

TEST(LammpsInput, polydisperse_damping_uses_the_mean_pair) {
  Case c;
  Particles p;
  for (double d : {1.0e-3, 0.9e-3, 0.8e-3}) c.add(p, {d, d, d}, d, {}, {});
  const std::string lines = lammps_input_lines(c.cp, c.u, c.skin, 9.81, c.box, p);
  double m_mean = 0.0;
  for (double m : p.mass) m_mean += m * c.u.mass / 3.0;
  const double zeta = zeta_of(kRestitution);
  const double gamman = 2.0 * zeta * std::sqrt(kStiffness / (0.5 * m_mean));
  const double gamman_wall = 2.0 * zeta * std::sqrt(kStiffness / m_mean);
  const auto pair = fields_of(lines, "pair_style gran/hooke/history ");
  ASSERT_GE(pair.size(), 6u);
  EXPECT_NEAR(std::stod(pair[2]) / gamman, 1.0, 1e-13);
  const auto w = fields_of(lines, "fix tiltdem_floor all wall/gran hooke/history ");
  ASSERT_GE(w.size(), 6u);
  EXPECT_NEAR(std::stod(w[2]) / gamman_wall, 1.0, 1e-13);
  EXPECT_NE(lines.find("# LAMMPS restitution sphere-sphere"), std::string::npos) << lines;
}

TEST(LammpsInput, no_history_model_maps_to_gran_hooke_and_unset_dt_throws) {
  Case c;
  c.cp.tangential = TangentialModel::no_history;
  c.cp.tension_cut = false;
  const std::string lines = lammps_input_lines(c.cp, c.u, c.skin, 9.81, c.box);
  EXPECT_EQ(fields_of(lines, "pair_style gran/hooke ").size(), 6u) << lines;
  EXPECT_EQ(fields_of(lines, "fix tiltdem_floor all wall/gran hooke ").size(), 9u) << lines;
  c.cp.dt = 0.0;
  EXPECT_THROW(lammps_input_lines(c.cp, c.u, c.skin, 9.81, c.box), std::invalid_argument);
}

// ---- LAMMPS itself -----------------------------------------------------------------------

namespace {

struct Drop {
  double difference;   // max |LAMMPS - tiltdem|, scaled
  double restitution;  // LAMMPS' rebound speed / impact speed
};

/// A sphere thrown at 1 m/s onto the floor from 0.2 mm, run by LAMMPS and by tiltdem.
Drop drop_on_floor(double steps_per_tc) {
  Case c(steps_per_tc);
  c.cp.tension_cut = false;  // fix wall/gran of this LAMMPS has no tension cut
  Particles p;
  c.add(p, {10e-3, 10e-3, 0.7e-3}, 1e-3, {0, 0, -1.0}, {});
  const auto steps = static_cast<long>(0.4e-3 / (c.cp.dt * c.u.time));
  const Trajectory lmp = run_lammps(c, p, steps, 1, "drop");
  const Trajectory own = run_tiltdem(c, p, steps, 1).trajectory;
  if (lmp.empty()) return {INFINITY, 0.0};
  // Restitution from LAMMPS' own trajectory: free-flight speeds before and after the contact.
  double v_in = 0.0, v_out = 0.0;
  bool touched = false;
  for (const auto& [step, atoms] : lmp) {
    const State& s = atoms.at(1);
    if (s[2] < 0.5e-3) {
      touched = true;
    } else if (!touched) {
      v_in = s[5];
    } else if (v_out == 0.0) {
      v_out = s[5];
    }
  }
  EXPECT_TRUE(touched);
  return {max_difference(lmp, own), -v_out / v_in};
}

}  // namespace

TEST(LammpsRun, sphere_dropped_on_the_floor_follows_tiltdem_and_rebounds_with_e) {
  if (!have_lammps()) GTEST_SKIP() << "no LAMMPS at " << lammps_executable();
  // At the production step t_c/50 the trajectories coincide; the discrete restitution is within
  // the 1 % of PHYSICS T2. At t_c/1000 it is e itself, up to gravity during the contact
  // (g t_c / v ~ 7e-4).
  const Drop coarse = drop_on_floor(50.0);
  const Drop fine = drop_on_floor(1000.0);
  std::printf(
      "drop: max |LAMMPS - tiltdem| = %.3g / %.3g (scaled); LAMMPS restitution %.6f at "
      "t_c/50, %.6f at t_c/1000 (e = %.2f)\n",
      coarse.difference, fine.difference, coarse.restitution, fine.restitution, kRestitution);
  EXPECT_LT(coarse.difference, 1e-9);
  EXPECT_LT(fine.difference, 1e-9);
  EXPECT_NEAR(coarse.restitution, kRestitution, 0.01 * kRestitution);
  EXPECT_NEAR(fine.restitution, kRestitution, 1.5e-3);
}

TEST(LammpsRun, oblique_frictional_collision_of_two_spheres_matches_tiltdem) {
  if (!have_lammps()) GTEST_SKIP() << "no LAMMPS at " << lammps_executable();
  Case c;
  c.cp.tension_cut = true;  // limit_damping
  c.g_si = 0.0;
  Particles p;
  // A grazing impact of spinning spheres: the contact slides, then sticks.
  c.add(p, {9.4e-3, 10e-3, 10e-3}, 1e-3, {0.5, 0.05, 0.1}, {0, 0, 3000});
  c.add(p, {10.0e-3, 10.85e-3, 10e-3}, 1e-3, {-0.5, 0, 0}, {1000, 0, 0});
  const long steps = 400;
  const Trajectory lmp = run_lammps(c, p, steps, 5, "oblique");
  const TiltdemRun own = run_tiltdem(c, p, steps, 5);
  ASSERT_FALSE(lmp.empty());
  const double diff = max_difference(lmp, own.trajectory);
  const State& a = lmp.at(steps).at(1);
  std::printf(
      "oblique: max |LAMMPS - tiltdem| = %.3g (scaled), %ld sliding steps; after: "
      "v1 = (%.6f %.6f %.6f) w1 = (%.3f %.3f %.3f)\n",
      diff, own.sliding_steps, a[3], a[4], a[5], a[6], a[7], a[8]);
  EXPECT_LT(diff, 1e-9);
  // The collision happened, reached the Coulomb cap, and friction changed the spins.
  EXPECT_GT(own.sliding_steps, 10);
  EXPECT_LT(a[3], 0.45);
  EXPECT_LT(a[8], 2900.0);
}

TEST(LammpsRun, head_on_collision_restitution_is_e) {
  if (!have_lammps()) GTEST_SKIP() << "no LAMMPS at " << lammps_executable();
  Case c(1000.0);  // fine step: the restitution of the continuous law
  c.cp.tension_cut = false;
  c.g_si = 0.0;
  Particles p;
  c.add(p, {9.4e-3, 10e-3, 10e-3}, 1e-3, {0.5, 0, 0}, {});
  c.add(p, {10.6e-3, 10e-3, 10e-3}, 1e-3, {-0.5, 0, 0}, {});
  const auto steps = static_cast<long>(0.4e-3 / (c.cp.dt * c.u.time));
  const Trajectory lmp = run_lammps(c, p, steps, steps, "headon");
  ASSERT_TRUE(lmp.count(steps));
  const double e = -(lmp.at(steps).at(1)[3] - lmp.at(steps).at(2)[3]) / 1.0;
  std::printf("head-on: LAMMPS restitution %.6f (e = %.2f)\n", e, kRestitution);
  EXPECT_NEAR(e, kRestitution, 5e-4);
}

namespace {

/// A spinning sphere thrown obliquely onto the floor (wall friction, spring and Coulomb cap).
struct ObliqueFloor {
  Trajectory lammps;
  TiltdemRun tiltdem;
};
ObliqueFloor oblique_floor(double restitution) {
  Case c;
  c.cp.set_restitution(restitution);
  c.cp.tension_cut = false;
  Particles p;
  c.add(p, {10e-3, 10e-3, 0.7e-3}, 1e-3, {0.5, 0.2, -1.0}, {0, -5000, 300});
  const long steps = 400;
  return {run_lammps(c, p, steps, 1, "oblique_floor"), run_tiltdem(c, p, steps, 1)};
}

/// The part of a trajectory before `step`.
Trajectory before(const Trajectory& t, long step) {
  Trajectory out;
  for (const auto& [k, atoms] : t)
    if (k < step) out[k] = atoms;
  return out;
}

}  // namespace

TEST(LammpsRun, elastic_oblique_impact_on_the_floor_matches_tiltdem) {
  if (!have_lammps()) GTEST_SKIP() << "no LAMMPS at " << lammps_executable();
  const ObliqueFloor r = oblique_floor(1.0);  // no dashpot: the wall contact never pulls
  ASSERT_FALSE(r.lammps.empty());
  const double diff = max_difference(r.lammps, r.tiltdem.trajectory);
  std::printf("elastic oblique floor: max |LAMMPS - tiltdem| = %.3g (scaled), %ld sliding steps\n",
              diff, r.tiltdem.sliding_steps);
  EXPECT_EQ(r.tiltdem.first_tensile_step, -1);
  EXPECT_GT(r.tiltdem.sliding_steps, 10);
  EXPECT_LT(diff, 1e-9);
}

TEST(LammpsRun, damped_oblique_impact_on_the_floor_matches_until_the_wall_contact_pulls) {
  if (!have_lammps()) GTEST_SKIP() << "no LAMMPS at " << lammps_executable();
  // Known difference: at the end of a damped contact the dashpot makes F_n < 0. Without a tension
  // cut both codes keep that pull, but tiltdem caps friction at mu*max(F_n, 0) = 0 while LAMMPS
  // uses mu*|F_n|; fix wall/gran of LAMMPS 29Sep2021 has no limit_damping to remove the pull.
  const ObliqueFloor r = oblique_floor(kRestitution);
  ASSERT_FALSE(r.lammps.empty());
  const long k = r.tiltdem.first_tensile_step;
  ASSERT_GT(k, 0);
  const double before_pull = max_difference(before(r.lammps, k), before(r.tiltdem.trajectory, k));
  const double overall = max_difference(r.lammps, r.tiltdem.trajectory);
  const State& a = r.lammps.rbegin()->second.at(1);
  const State& b = r.tiltdem.trajectory.rbegin()->second.at(1);
  std::printf(
      "damped oblique floor: max |LAMMPS - tiltdem| = %.3g before step %ld (pull), %.3g "
      "after; final vx %.6f vs %.6f m/s, wy %.3f vs %.3f rad/s\n",
      before_pull, k, overall, a[3], b[3], a[7], b[7]);
  EXPECT_LT(before_pull, 1e-9);
}

TEST(LammpsRun, unequal_spheres_get_the_restitution_predicted_for_the_mean_pair_damping) {
  if (!have_lammps()) GTEST_SKIP() << "no LAMMPS at " << lammps_executable();
  // The polydisperse caveat, quantified: with gamma_n of the mean pair, a pair of other m_eff
  // has zeta_LAMMPS = zeta sqrt(m_eff / m_mean_pair) and so another restitution than tiltdem's.
  Case c(1000.0);
  c.cp.tension_cut = false;
  c.g_si = 0.0;
  Particles p;
  c.add(p, {9.5e-3, 10e-3, 10e-3}, 1.0e-3, {0.5, 0, 0}, {});
  c.add(p, {10.5e-3, 10e-3, 10e-3}, 0.8e-3, {-0.5, 0, 0}, {});
  const auto steps = static_cast<long>(0.4e-3 / (c.cp.dt * c.u.time));
  const Trajectory lmp = run_lammps(c, p, steps, steps, "unequal", /*polydisperse_lines=*/true);
  const Trajectory own = run_tiltdem(c, p, steps, steps).trajectory;
  ASSERT_TRUE(lmp.count(steps));
  auto restitution = [&](const Trajectory& t) {
    return -(t.at(steps).at(1)[3] - t.at(steps).at(2)[3]) / 1.0;
  };
  const double m1 = p.mass[0], m2 = p.mass[1];
  const double m_eff = m1 * m2 / (m1 + m2), m_mean_pair = 0.25 * (m1 + m2);
  const double zeta = zeta_of(kRestitution) * std::sqrt(m_eff / m_mean_pair);
  const double predicted = std::exp(-std::numbers::pi * zeta / std::sqrt(1.0 - zeta * zeta));
  std::printf("unequal pair: LAMMPS e = %.5f (predicted %.5f), tiltdem e = %.5f\n",
              restitution(lmp), predicted, restitution(own));
  EXPECT_NEAR(restitution(lmp), predicted, 5e-4);
  EXPECT_NEAR(restitution(own), kRestitution, 5e-4);
}
