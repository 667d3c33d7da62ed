// bboxpred — internals: what this translation unit is compiled for, and what the CPU it
// runs on can do (CPUID). The kernel table (lstm_kernel.hpp, x86_kernels.hpp) and the
// kernel choice (kernel_choice.hpp) read it; nothing here is a kernel.
#pragma once

#include <Eigen/Core>

// x86 kernels compiled with target attributes (GCC and Clang only).
#if (defined(__x86_64__) || defined(__i386__)) && (defined(__GNUC__) || defined(__clang__)) && \
    !defined(EIGEN_DONT_VECTORIZE)
#define BBOXPRED_X86_KERNELS 1
#include <cpuid.h>
#else
#define BBOXPRED_X86_KERNELS 0
#endif

// Run-time dispatch to them, unless BBOXPRED_NO_DISPATCH. A -march=native build with
// AVX512-BF16 still uses the BF16 product kernel as its baseline.
#if BBOXPRED_X86_KERNELS && !defined(BBOXPRED_NO_DISPATCH)
#define BBOXPRED_X86_DISPATCH 1
#else
#define BBOXPRED_X86_DISPATCH 0
#endif

// The AVX512-BF16 dot products in the baseline kernel; elsewhere BF16 weights are widened.
#if defined(__AVX512BF16__) && defined(EIGEN_VECTORIZE_AVX512) && !defined(BBOXPRED_NO_AVX512BF16) && \
    BBOXPRED_X86_KERNELS
#define BBOXPRED_AVX512BF16 1
#else
#define BBOXPRED_AVX512BF16 0
#endif

// The AVX512-VNNI int8 products in the baseline kernel; elsewhere int8 weights are widened.
#if defined(__AVX512VNNI__) && defined(EIGEN_VECTORIZE_AVX512) && !defined(BBOXPRED_NO_AVX512VNNI) && \
    BBOXPRED_X86_KERNELS
#define BBOXPRED_AVX512VNNI 1
#else
#define BBOXPRED_AVX512VNNI 0
#endif

namespace bboxpred {
namespace detail {

/// Run-time kernels exist in this build (LSTMCell dispatches to them).
constexpr bool kRunTimeKernels = BBOXPRED_X86_DISPATCH == 1;

#if BBOXPRED_X86_KERNELS
namespace x86 {

/// What this CPU and its operating system can run (CPUID and XGETBV).
struct CpuFeatures {
  bool avx2 = false;        ///< AVX2 and FMA, with the YMM state enabled
  bool avx512 = false;      ///< AVX-512 F, BW, DQ and VL, with the ZMM state enabled
  bool avx512bf16 = false;  ///< and AVX512-BF16
  bool avx512vnni = false;  ///< AVX-512 and AVX512-VNNI (int8 products)
};

inline CpuFeatures cpuFeatures() {
  CpuFeatures f;
  unsigned a = 0, b = 0, c = 0, d = 0;
  if (!__get_cpuid(1, &a, &b, &c, &d)) return f;
  const bool fma = c & (1u << 12), osxsave = c & (1u << 27), avx = c & (1u << 28);
  if (!osxsave || !avx) return f;
  unsigned lo = 0, hi = 0;
  __asm__("xgetbv" : "=a"(lo), "=d"(hi) : "c"(0));
  const bool ymm = (lo & 0x6u) == 0x6u, zmm = (lo & 0xe6u) == 0xe6u;
  if (!__get_cpuid_count(7, 0, &a, &b, &c, &d)) return f;
  f.avx2 = ymm && fma && (b & (1u << 5));
  const bool avx512 = (b & (1u << 16)) && (b & (1u << 17)) && (b & (1u << 30)) && (b & (1u << 31));
  f.avx512 = f.avx2 && zmm && avx512;
  f.avx512vnni = f.avx512 && (c & (1u << 11));
  if (f.avx512 && __get_cpuid_count(7, 1, &a, &b, &c, &d)) f.avx512bf16 = a & (1u << 5);
  return f;
}

}  // namespace x86
#endif

}  // namespace detail
}  // namespace bboxpred
