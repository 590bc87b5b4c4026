#pragma once
// Per-contact state carried from step to step (and across neighbour rebuilds and re-sorting):
// the tangential spring displacement and a few flags. Cohesion laws use the flag bits.
#include <cstdint>

#include "core/vec3.hpp"

namespace tiltdem {

namespace pair_flag {
inline constexpr std::uint8_t touching = 1u << 0;  // overlapping at the last force evaluation
inline constexpr std::uint8_t bridge = 1u << 1;    // a liquid bridge exists
inline constexpr std::uint8_t bond = 1u << 2;      // an unbroken tensile bond exists
inline constexpr std::uint8_t sliding = 1u << 3;   // Coulomb cap active at the last evaluation
}  // namespace pair_flag

/// Flags that make a pair's state worth keeping when it is not touching.
inline constexpr std::uint8_t persistent_flags = pair_flag::bridge | pair_flag::bond;

}  // namespace tiltdem
