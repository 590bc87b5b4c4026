// The 4-lane kernels, this whole file compiled for x86-64-v3 (AVX2, FMA; CMakeLists.txt), called
// by batch_laws.cpp's run-time dispatch on CPUs that have it (batch_kernel_impl.hpp says why a
// file of its own).
#include "contact/batch_kernel_impl.hpp"

#if !defined(__AVX2__)
#error "batch_laws_avx2.cpp must be compiled with -march=x86-64-v3 (CMakeLists.txt)"
#endif

#define TILTDEM_KERNEL_NAME run_avx2
#define TILTDEM_KERNEL_WIDTH 4
TILTDEM_KERNEL_FILE_BODY
