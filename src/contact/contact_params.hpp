#pragma once
// Parameters of the contact laws, in reduced units (see core/units.hpp). Built once per run from
// the configuration; the laws read them but never change them.
#include <cmath>
#include <numbers>

namespace tiltdem {

enum class TangentialModel { history, no_history };
/// How the stored tangential displacement follows the contact plane (PHYSICS §3 step 1).
enum class HistoryRotation { rescale, project_only };
/// What the stored displacement becomes when the Coulomb cap is hit (PHYSICS §3 step 4).
enum class CoulombVariant { lammps, liggghts };

struct ContactParams {
  double kn = 1.0;              // normal stiffness
  double kt = 2.0 / 7.0;        // tangential stiffness
  double damping_factor = 0.0;  // b_n = damping_factor * sqrt(m_eff); = 2 zeta sqrt(k_n)
  double bt_over_bn = 0.5;      // b_t = bt_over_bn * b_n
  double mu = 0.4;              // sphere-sphere friction
  double mu_wall = 0.4;         // sphere-wall friction
  bool tension_cut = true;      // clamp the contact normal force at zero ([Oger] Eq. 3)
  TangentialModel tangential = TangentialModel::history;
  HistoryRotation rotation = HistoryRotation::rescale;
  CoulombVariant coulomb = CoulombVariant::lammps;
  double dt = 0.0;  // time step, used by the history increment

  /// zeta = -ln e / sqrt(ln^2 e + pi^2) (PHYSICS §2.2); e = 1 gives zero damping.
  static double damping_ratio(double restitution) {
    if (restitution >= 1.0) return 0.0;
    const double l = std::log(restitution);
    return -l / std::sqrt(l * l + std::numbers::pi * std::numbers::pi);
  }
  void set_restitution(double restitution) {
    damping_factor = 2.0 * damping_ratio(restitution) * std::sqrt(kn);
  }
  /// Normal damping coefficient for a pair of effective mass m_eff.
  double bn(double m_eff) const { return damping_factor * std::sqrt(m_eff); }
  /// Contact duration of a damped linear spring for effective mass m_eff (PHYSICS §2.3).
  double collision_time(double m_eff) const {
    const double b = bn(m_eff);
    const double w2 = kn / m_eff - (b / (2.0 * m_eff)) * (b / (2.0 * m_eff));
    return std::numbers::pi / std::sqrt(w2);
  }
};

}  // namespace tiltdem
