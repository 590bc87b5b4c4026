#pragma once
/// \file Small helpers for splitting work over the threads of core/thread_team.hpp.
#include <cstddef>
#include <vector>

namespace tiltdem {

/// Threads a System may use: at least 1.
inline int usable_threads(int requested) {
  return requested < 1 ? 1 : requested;
}

/// Splits [0, n) into `parts` contiguous ranges of near-equal length: range k is
/// [bounds[k], bounds[k+1]).
inline std::vector<std::size_t> even_split(std::size_t n, int parts) {
  std::vector<std::size_t> b(static_cast<std::size_t>(parts) + 1);
  for (int k = 0; k <= parts; ++k)
    b[static_cast<std::size_t>(k)] =
        n * static_cast<std::size_t>(k) / static_cast<std::size_t>(parts);
  return b;
}

}  // namespace tiltdem
