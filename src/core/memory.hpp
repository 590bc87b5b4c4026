#pragma once
/// \file Giving freed heap memory back to the system.
#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace tiltdem {

/// Returns the free pages of the heap to the system. Reading a state file allocates and frees
/// tens of bytes per particle of temporaries (datasets, pair records); glibc keeps such pages,
/// and the particle arrays allocated afterwards add to them instead of reusing them: the peak
/// resident size then counts both (docs/performance.md, memory). Called after a file is loaded.
inline void release_free_memory() {
#if defined(__GLIBC__)
  malloc_trim(0);
#endif
}

}  // namespace tiltdem
