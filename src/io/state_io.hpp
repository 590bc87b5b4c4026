#pragma once
/// \file Engine state <-> state files (io/h5file.hpp). The layout is documented in
/// docs/formats.md. Particles are stored in their memory order together with the neighbour
/// list's build positions and every non-zero pair state, so that a restored System continues
/// bitwise identically.
#include "engine/system.hpp"
#include "io/h5file.hpp"

namespace tiltdem {

/// Writes particles, pair states, engine counters under /particles, /contacts, /walls, /engine.
void store_system(const System& sys, StateData& out);
/// Restores what store_system wrote into `sys` (whose walls, contact parameters and dt are
/// already set from the model). Throws FileError naming the file if arrays are missing or have
/// inconsistent sizes.
void restore_system(const StateData& in, System& sys);

}  // namespace tiltdem
