#pragma once
/// \file Switching cohesion on in a dry packing (PHYSICS §5.5.6, [Oger] §2.3 and §3.2).
///
/// Packings are built dry. When humidity is switched on (set `System::cohesion` first), every
/// pair in contact gets a liquid bridge; from then on bridges follow their life cycle (they also
/// form by themselves at every new contact). Bonds are created the same way at the stage the
/// protocol chooses.
#include <cstddef>

#include "engine/system.hpp"

namespace tiltdem {

struct HumidifyReport {
  std::size_t pair_bridges = 0;  // sphere-sphere bridges created
  std::size_t wall_bridges = 0;  // sphere-wall bridges created (only with capillary walls on)
  std::size_t total() const { return pair_bridges + wall_bridges; }
};

/// Creates a bridge for every pair in contact under `sys.cohesion.capillary`; with
/// `include_distant`, also for every separated pair closer than its rupture distance (YADE
/// createDistantMeniscii; off by default). Makes the neighbour list current first (the range of
/// the capillary law may have just grown) and recomputes the forces after. Pairs that already
/// have a bridge are not counted. Does nothing for capillary model none.
HumidifyReport humidify(System& sys, bool include_distant = false);

/// Bonds every sphere-sphere pair in contact (when `sys.cohesion.bond.enabled`; otherwise does
/// nothing) and recomputes the forces. Returns the number of bonds created.
std::size_t form_bonds(System& sys);

}  // namespace tiltdem
