// Run-time dispatch of the SIMD pair-law kernels (contact/batch_laws.hpp) and their 2-lane
// (SSE2) form; the kernels themselves are templates in batch_kernel_impl.hpp.
#include "contact/batch_kernel_impl.hpp"

namespace tiltdem::batch {

namespace {

// Run-time dispatch in the default x86-64 build: CMakeLists.txt compiles the 8- and 4-lane
// kernels in files of their own (batch_laws_avx512.cpp, batch_laws_avx2.cpp) and defines
// TILTDEM_KERNEL_ISA_FILES here. A -march=native build (TILTDEM_NATIVE) uses its own width
// directly, from this file.
#if defined(TILTDEM_KERNEL_ISA_FILES) && !defined(TILTDEM_NO_SIMD_DISPATCH)
#define TILTDEM_SIMD_DISPATCH 1
#endif
template <class K, class B>
void run2(const LawParams& p, B& b, std::size_t n) {
  run<2, K>(p, b, n);
}

template <class K, class B>
bool run_width(int width, const LawParams& p, B& b, std::size_t n) {
  if (width > native_width()) return false;
  switch (width) {
#if defined(TILTDEM_SIMD_DISPATCH)
    case 8:
      isa::run_avx512<K>(p, b, n);
      return true;
    case 4:
      isa::run_avx2<K>(p, b, n);
      return true;
#elif defined(__AVX512F__)
    case 8:
      run<8, K>(p, b, n);
      return true;
    case 4:
      run<4, K>(p, b, n);
      return true;
#elif defined(__AVX2__)
    case 4:
      run<4, K>(p, b, n);
      return true;
#endif
    case 2:
      run2<K>(p, b, n);
      return true;
    default:
      return false;
  }
}

}  // namespace

int native_width() {
#if defined(TILTDEM_SIMD_DISPATCH)
  static const int w = __builtin_cpu_supports("x86-64-v4")   ? 8
                       : __builtin_cpu_supports("x86-64-v3") ? 4
                                                             : 2;
  return w;
#elif defined(__AVX512F__)
  return 8;
#elif defined(__AVX2__)
  return 4;
#else
  return 2;
#endif
}

template <class K>
bool evaluate_width(int width, const LawParams& p, PairBatch& b, std::size_t n) {
  return run_width<K>(width, p, b, n);
}
template <class K>
bool evaluate_width(int width, const LawParams& p, WallBatch& b, std::size_t n) {
  return run_width<K>(width, p, b, n);
}
template <class K>
void evaluate(const LawParams& p, PairBatch& b, std::size_t n) {
  run_width<K>(native_width(), p, b, n);
}
template <class K>
void evaluate(const LawParams& p, WallBatch& b, std::size_t n) {
  run_width<K>(native_width(), p, b, n);
}

#define TILTDEM_KERNEL(kind, cap)                                                           \
  template void evaluate<Kernel<TangentialKind::kind, cap>>(const LawParams&, PairBatch&,   \
                                                            std::size_t);                   \
  template bool evaluate_width<Kernel<TangentialKind::kind, cap>>(int, const LawParams&,    \
                                                                  PairBatch&, std::size_t); \
  template void evaluate<Kernel<TangentialKind::kind, cap>>(const LawParams&, WallBatch&,   \
                                                            std::size_t);                   \
  template bool evaluate_width<Kernel<TangentialKind::kind, cap>>(int, const LawParams&,    \
                                                                  WallBatch&, std::size_t);
TILTDEM_FOR_EACH_KERNEL(TILTDEM_KERNEL)
#undef TILTDEM_KERNEL

}  // namespace tiltdem::batch
