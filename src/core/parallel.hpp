#pragma once
/// \file Thin OpenMP helpers, so that the code builds (single-threaded) without OpenMP too
/// (-DTILTDEM_OPENMP=OFF). Parallel loops use `#pragma omp` directly; without OpenMP the pragmas
/// are ignored and these functions report one thread.
#include <cstddef>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace tiltdem {

/// Index of the calling thread inside a parallel region (0 outside one or without OpenMP).
inline int thread_index() {
#ifdef _OPENMP
  return omp_get_thread_num();
#else
  return 0;
#endif
}

/// Number of threads of the current parallel region (1 outside one or without OpenMP).
inline int team_size() {
#ifdef _OPENMP
  return omp_get_num_threads();
#else
  return 1;
#endif
}

/// Threads a System may use: at least 1, at most 1 without OpenMP.
inline int usable_threads(int requested) {
#ifdef _OPENMP
  return requested < 1 ? 1 : requested;
#else
  (void)requested;
  return 1;
#endif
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
