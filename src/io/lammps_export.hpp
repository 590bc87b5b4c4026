#pragma once
/// \file Export of a packing and of the contact law to LAMMPS, for side-by-side checks (SPEC §7).
///
/// Two pieces, meant to be used together (see docs/lammps.md):
///  - a data file (`read_data`) with the spheres in SI units, atom_style sphere;
///  - the input lines that reproduce tiltdem's dry contact law with `pair_style gran/hooke/history`
///    (or `gran/hooke` for tangential=no_history), `fix wall/gran` for the five box walls, gravity
///    and the same time step and Verlet skin.
/// The data file must be read by an input that starts with `lammps_preamble_lines()`.
///
/// Everything tiltdem holds is in reduced units (core/units.hpp); everything written here is SI.
#include <array>
#include <string>

#include "contact/contact_params.hpp"
#include "core/particles.hpp"
#include "core/units.hpp"
#include "geometry/walls.hpp"

namespace tiltdem {

/// The simulation box of the data file [m]. x and y enclose the side walls with a margin, z starts
/// below the floor and ends above the pile (the upper z bound is shrink-wrapped with this value
/// as minimum, `boundary f f fm`, so a grain thrown upwards is never lost).
struct LammpsBounds {
  std::array<double, 3> lo{}, hi{};
};

/// Coefficients of the LAMMPS contact law, SI. LAMMPS' damping coefficients are rates [1/s]
/// multiplied by the pair's m_eff at run time: gamma = b / m_eff (see lammps_export.cpp).
struct LammpsCoefficients {
  double kn = 0.0, kt = 0.0;                    // [N/m]
  double gamman = 0.0, gammat = 0.0;            // sphere-sphere [1/s]
  double gamman_wall = 0.0, gammat_wall = 0.0;  // sphere-wall [1/s] (m_eff = m_i)
  double xmu = 0.0, xmu_wall = 0.0;
  int dampflag = 1;   // 1: tangential dashpot on
  double dt = 0.0;    // [s]
  double skin = 0.0;  // [m]
};

/// Bounds used by write_lammps_data for this packing (SI).
LammpsBounds lammps_bounds(const Particles& p, const Box& box, const Units& u);

/// Writes a LAMMPS data file (atom_style sphere, one atom type, SI): Atoms rows
/// `id type diameter density x y z` and Velocities rows `id vx vy vz wx wy wz`. LAMMPS ids are
/// tiltdem ids + 1 (LAMMPS ids start at 1). The density of each row reproduces the sphere's mass
/// exactly. Throws std::runtime_error when the file cannot be written or an id does not fit.
void write_lammps_data(const std::string& path, const Particles& p, const Box& box, const Units& u);

/// The lines an input needs before `read_data`: `units si`, `atom_style sphere`, the boundary.
std::string lammps_preamble_lines();

/// SI coefficients for damping rates taken at the reference masses m_pair (sphere-sphere m_eff)
/// and m_wall (sphere-wall m_eff), both reduced. Needs cp.dt > 0 (System::initialize sets it).
LammpsCoefficients lammps_coefficients(const ContactParams& cp, const Units& u, double skin_reduced,
                                       double m_pair, double m_wall);

/// Input lines reproducing the contact law, walls, gravity g_si [m/s^2] along -z, time step and
/// neighbour settings, to be placed after `read_data`. Damping rates for spheres of the unit mass
/// M (the largest sphere): exact for a monodisperse packing.
std::string lammps_input_lines(const ContactParams& cp, const Units& u, double skin_reduced,
                               double g_si, const Box& box);

/// As above, with the damping rates of the mean pair of this packing (m_eff = m̄/2 for spheres,
/// m̄ for walls) and comments giving the restitution LAMMPS then has for the extreme sizes.
/// Use this one for polydisperse packings.
std::string lammps_input_lines(const ContactParams& cp, const Units& u, double skin_reduced,
                               double g_si, const Box& box, const Particles& p);

}  // namespace tiltdem
