// The 4-lane kernels, this whole file compiled for x86-64-v3 (AVX2, FMA; CMakeLists.txt), called
// by batch_laws.cpp's run-time dispatch on CPUs that have it (batch_kernel_impl.hpp says why a
// file of its own).
#include "contact/batch_kernel_impl.hpp"

#if !defined(__AVX2__)
#error "batch_laws_avx2.cpp must be compiled with -march=x86-64-v3 (CMakeLists.txt)"
#endif

namespace tiltdem::batch::isa {

template <class K, class B>
void run_avx2(const LawParams& p, B& b, std::size_t n) {
  run<4, K>(p, b, n);
}

#define TILTDEM_INSTANTIATE(kind, cap)                                                           \
  template void run_avx2<Kernel<TangentialKind::kind, cap>, PairBatch>(const LawParams&,         \
                                                                       PairBatch&, std::size_t); \
  template void run_avx2<Kernel<TangentialKind::kind, cap>, WallBatch>(const LawParams&,         \
                                                                       WallBatch&, std::size_t);
TILTDEM_FOR_EACH_KERNEL(TILTDEM_INSTANTIATE)
#undef TILTDEM_INSTANTIATE

}  // namespace tiltdem::batch::isa
