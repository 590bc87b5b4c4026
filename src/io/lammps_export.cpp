#include "io/lammps_export.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numbers>
#include <stdexcept>

namespace tiltdem {

namespace {

/// Shortest text that reads back as exactly the double we hold.
std::string num(double v) {
  return fmt::format("{}", v);
}

/// Restitution of a linear spring-dashpot of damping ratio zeta (inverse of
/// ContactParams::damping_ratio; the contact is overdamped for zeta >= 1).
double restitution_of(double zeta) {
  if (zeta <= 0.0) return 1.0;
  if (zeta >= 1.0) return 0.0;
  return std::exp(-std::numbers::pi * zeta / std::sqrt(1.0 - zeta * zeta));
}

/// Damping ratio LAMMPS has for a pair of effective mass m (reduced) when its rate is gamma
/// (reduced): its dashpot is m*gamma, so zeta = m*gamma / (2 sqrt(m k_n)).
double lammps_zeta(double gamma, double m, double kn) {
  return 0.5 * gamma * std::sqrt(m / kn);
}

struct MassRange {
  double min = 1.0, mean = 1.0, max = 1.0;
};

MassRange mass_range(const Particles& p) {
  MassRange r;
  if (p.empty()) return r;
  r.min = std::numeric_limits<double>::infinity();
  r.max = 0.0;
  double sum = 0.0;
  for (double m : p.mass) {
    r.min = std::min(r.min, m);
    r.max = std::max(r.max, m);
    sum += m;
  }
  r.mean = sum / static_cast<double>(p.size());
  return r;
}

std::string input_lines(const ContactParams& cp, const Units& u, double skin_reduced, double g_si,
                        const Box& box, const MassRange& masses, bool polydisperse) {
  // The damping of tiltdem is b_n = 2 zeta sqrt(m_eff k_n), so the restitution is the same for
  // every pair. LAMMPS' gran/hooke styles take a rate gamma_n and use the dashpot m_eff*gamma_n,
  // which gives the same b_n only if gamma_n = b_n/m_eff = 2 zeta sqrt(k_n/m_eff): this depends
  // on m_eff, i.e. on the pair, and LAMMPS has one gamma_n for all pairs of a type. We take the
  // value of the mean pair (two spheres of the mean mass; a sphere of the mean mass on a wall).
  // For one size it is exact; otherwise small pairs are damped less than in tiltdem and large
  // ones more (the comment lines written below give the resulting restitution range).
  const double m_pair = 0.5 * masses.mean;
  const double m_wall = masses.mean;
  const LammpsCoefficients c = lammps_coefficients(cp, u, skin_reduced, m_pair, m_wall);
  const bool history = cp.tangential == TangentialModel::history;
  const char* style = history ? "hooke/history" : "hooke";
  const double zeta = cp.damping_factor / (2.0 * std::sqrt(cp.kn));

  std::string s;
  auto line = [&s](const std::string& l) {
    s += l;
    s += '\n';
  };
  line("# tiltdem contact law for LAMMPS (needs: units si, atom_style sphere; after read_data)");
  line(fmt::format("# tiltdem reduced units: length {} m, mass {} kg, time {} s", num(u.length),
                   num(u.mass), num(u.time)));
  line("# normal:     F_n = k_n delta + m_eff gamma_n v_n (tiltdem: b_n = 2 zeta sqrt(m_eff k_n))");
  line("# tangential: k_t xi + m_eff gamma_t v_t, capped at mu F_n; walls: same law, m_eff = m_i");
  line(fmt::format("# target restitution e = {:.6g} (zeta = {:.6g}) for every pair in tiltdem",
                   restitution_of(zeta), zeta));
  if (polydisperse) {
    line("# gamma_n = b_n/m_eff depends on m_eff; LAMMPS has one value: the mean pair's is used.");
    const double g_pair = c.gamman * u.time, g_wall = c.gamman_wall * u.time;
    line(
        fmt::format("# LAMMPS restitution sphere-sphere: {:.6g} (two smallest) .. {:.6g} (mean) .."
                    " {:.6g} (two largest)",
                    restitution_of(lammps_zeta(g_pair, 0.5 * masses.min, cp.kn)),
                    restitution_of(lammps_zeta(g_pair, m_pair, cp.kn)),
                    restitution_of(lammps_zeta(g_pair, 0.5 * masses.max, cp.kn))));
    line(
        fmt::format("# LAMMPS restitution sphere-wall:   {:.6g} (smallest) .. {:.6g} (mean) .."
                    " {:.6g} (largest)",
                    restitution_of(lammps_zeta(g_wall, masses.min, cp.kn)),
                    restitution_of(lammps_zeta(g_wall, m_wall, cp.kn)),
                    restitution_of(lammps_zeta(g_wall, masses.max, cp.kn))));
  } else {
    line("# gamma_n = b_n/m_eff for spheres of the largest size: exact for one size of sphere.");
  }
  if (history && cp.rotation == HistoryRotation::rescale) {
    line("# note: gran/hooke/history projects the tangential spring on the new contact plane");
    line("#   without keeping its length (tiltdem history_rotation=project_only); this run uses");
    line("#   rescale, which differs at second order in the contact rotation per step.");
  }
  if (history && cp.coulomb == CoulombVariant::liggghts) {
    line("# note: the LIGGGHTS Coulomb variant has no LAMMPS equivalent (LAMMPS variant used).");
  }
  if (cp.tension_cut) {
    line("# note: limit_damping cuts sphere-sphere tension; fix wall/gran of LAMMPS 29Sep2021 has");
    line("#   no such keyword, so a wall contact may pull slightly just before it opens.");
  }

  const std::string law =
      fmt::format("{} {} {} {} {}", num(c.kn), num(c.kt), num(c.gamman), num(c.gammat), num(c.xmu));
  const std::string wall_law =
      fmt::format("{} {} {} {} {} {}", num(c.kn), num(c.kt), num(c.gamman_wall), num(c.gammat_wall),
                  num(c.xmu_wall), c.dampflag);
  line(fmt::format("pair_style gran/{} {} {}{}", style, law, c.dampflag,
                   cp.tension_cut ? " limit_damping" : ""));
  line("pair_coeff * *");
  line("fix tiltdem_nve all nve/sphere");
  line(fmt::format("fix tiltdem_wall_x all wall/gran {} {} xplane 0 {}", style, wall_law,
                   num(box.lx * u.length)));
  line(fmt::format("fix tiltdem_wall_y all wall/gran {} {} yplane 0 {}", style, wall_law,
                   num(box.ly * u.length)));
  line(fmt::format("fix tiltdem_floor all wall/gran {} {} zplane 0 NULL", style, wall_law));
  line(fmt::format("fix tiltdem_gravity all gravity {} vector 0 0 -1", num(g_si)));
  line(fmt::format("neighbor {} bin", num(c.skin)));
  line("neigh_modify delay 0 every 1 check yes");
  line("comm_modify vel yes");
  line(fmt::format("timestep {}", num(c.dt)));
  return s;
}

}  // namespace

LammpsBounds lammps_bounds(const Particles& p, const Box& box, const Units& u) {
  double lo[3] = {0.0, 0.0, 0.0};
  double hi[3] = {box.lx, box.ly, box.height};
  double d_max = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double r = p.radius[i];
    const double c[3] = {p.x[i], p.y[i], p.z[i]};
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], c[k] - r);
      hi[k] = std::max(hi[k], c[k] + r);
    }
    d_max = std::max(d_max, 2.0 * r);
  }
  // A margin of one diameter outside the walls (atoms never reach a fixed boundary) and a
  // headroom above the pile; the top is shrink-wrapped anyway (boundary ... fm).
  const double margin = d_max > 0.0 ? d_max : 1.0;
  LammpsBounds b;
  for (int k = 0; k < 3; ++k) {
    b.lo[k] = (lo[k] - margin) * u.length;
    b.hi[k] = (hi[k] + margin) * u.length;
  }
  b.hi[2] = (hi[2] + std::max(2.0 * margin, 0.1 * hi[2])) * u.length;
  return b;
}

void write_lammps_data(const std::string& path, const Particles& p, const Box& box,
                       const Units& u) {
  const LammpsBounds b = lammps_bounds(p, box, u);
  const std::size_t n = p.size();
  fmt::memory_buffer out;
  auto app = std::back_inserter(out);
  fmt::format_to(app,
                 "LAMMPS data file from tiltdem: {} spheres, SI units (units si, atom_style "
                 "sphere, boundary f f fm)\n\n",
                 n);
  fmt::format_to(app, "{} atoms\n1 atom types\n\n", n);
  const char* axis[3] = {"x", "y", "z"};
  for (int k = 0; k < 3; ++k)
    fmt::format_to(app, "{} {} {}lo {}hi\n", num(b.lo[k]), num(b.hi[k]), axis[k], axis[k]);
  if (n > 0) {
    constexpr std::int64_t max_id = std::numeric_limits<std::int32_t>::max();  // 32-bit tagint
    fmt::format_to(app, "\nAtoms # sphere\n\n");
    for (std::size_t i = 0; i < n; ++i) {
      if (p.id[i] < 0 || p.id[i] >= max_id)
        throw std::runtime_error(
            fmt::format("write_lammps_data: particle id {} does not fit a LAMMPS id", p.id[i]));
      const double d = 2.0 * p.radius[i] * u.length;
      const double density = p.mass[i] * u.mass / (std::numbers::pi / 6.0 * d * d * d);
      fmt::format_to(app, "{} 1 {} {} {} {} {}\n", p.id[i] + 1, num(d), num(density),
                     num(p.x[i] * u.length), num(p.y[i] * u.length), num(p.z[i] * u.length));
    }
    const double v = u.velocity(), w = u.angular_velocity();
    fmt::format_to(app, "\nVelocities\n\n");
    for (std::size_t i = 0; i < n; ++i)
      fmt::format_to(app, "{} {} {} {} {} {} {}\n", p.id[i] + 1, num(p.vx[i] * v), num(p.vy[i] * v),
                     num(p.vz[i] * v), num(p.wx[i] * w), num(p.wy[i] * w), num(p.wz[i] * w));
  }
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) throw std::runtime_error("write_lammps_data: cannot open " + path + " for writing");
  const bool ok = std::fwrite(out.data(), 1, out.size(), f) == out.size();
  if (std::fclose(f) != 0 || !ok)
    throw std::runtime_error("write_lammps_data: error while writing " + path);
}

std::string lammps_preamble_lines() {
  return "units si\natom_style sphere\nboundary f f fm\n";
}

LammpsCoefficients lammps_coefficients(const ContactParams& cp, const Units& u, double skin_reduced,
                                       double m_pair, double m_wall) {
  if (!(cp.dt > 0.0))
    throw std::invalid_argument("lammps_coefficients: the contact time step dt is not set");
  if (!(m_pair > 0.0) || !(m_wall > 0.0))
    throw std::invalid_argument("lammps_coefficients: reference masses must be positive");
  LammpsCoefficients c;
  c.kn = cp.kn * u.stiffness();
  c.kt = cp.kt * u.stiffness();
  // gamma = b/m_eff with b_n = damping_factor sqrt(m_eff): a rate, reduced 1/time -> 1/s.
  c.gamman = cp.damping_factor / std::sqrt(m_pair) / u.time;
  c.gammat = cp.bt_over_bn * c.gamman;
  c.gamman_wall = cp.damping_factor / std::sqrt(m_wall) / u.time;
  c.gammat_wall = cp.bt_over_bn * c.gamman_wall;
  c.xmu = cp.mu;
  c.xmu_wall = cp.mu_wall;
  c.dampflag = cp.bt_over_bn > 0.0 ? 1 : 0;
  c.dt = cp.dt * u.time;
  c.skin = skin_reduced * u.length;
  return c;
}

std::string lammps_input_lines(const ContactParams& cp, const Units& u, double skin_reduced,
                               double g_si, const Box& box) {
  return input_lines(cp, u, skin_reduced, g_si, box, MassRange{}, false);
}

std::string lammps_input_lines(const ContactParams& cp, const Units& u, double skin_reduced,
                               double g_si, const Box& box, const Particles& p) {
  const MassRange m = mass_range(p);
  return input_lines(cp, u, skin_reduced, g_si, box, m, m.max > m.min);
}

}  // namespace tiltdem
