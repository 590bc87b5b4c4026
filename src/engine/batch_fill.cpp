#include "engine/batch_fill.hpp"

#include <atomic>

namespace tiltdem::batch_fill {

namespace {
std::atomic<bool> switched_off{false};
}

bool avx512() {
#ifdef TILTDEM_BATCH_FILL_AVX512
  static const bool cpu = __builtin_cpu_supports("x86-64-v4");
  return cpu && !switched_off.load(std::memory_order_relaxed);
#else
  return false;
#endif
}

void disable_avx512(bool off) {
  switched_off.store(off, std::memory_order_relaxed);
}

}  // namespace tiltdem::batch_fill
