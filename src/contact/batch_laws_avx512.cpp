// The 8-lane kernels, this whole file compiled for x86-64-v4 (AVX-512; CMakeLists.txt), called
// by batch_laws.cpp's run-time dispatch on CPUs that have it (batch_kernel_impl.hpp says why a
// file of its own).
#include "contact/batch_kernel_impl.hpp"

#if !defined(__AVX512F__) || !defined(__AVX512DQ__) || !defined(__AVX512VL__)
#error "batch_laws_avx512.cpp must be compiled with -march=x86-64-v4 (CMakeLists.txt)"
#endif

#define TILTDEM_KERNEL_NAME run_avx512
#define TILTDEM_KERNEL_WIDTH 8
TILTDEM_KERNEL_FILE_BODY
