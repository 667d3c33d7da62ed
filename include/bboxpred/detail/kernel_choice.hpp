// bboxpred — internals: the kernel choice (kernel.hpp's kernelInfo()). Its answer
// depends on the -march it is compiled with, so in compiled mode (detail/mode.hpp) it
// is compiled once into bboxpred::compiled; else kernel.hpp includes it.
#pragma once

#include <bboxpred/detail/isa.hpp>
#include <bboxpred/kernel.hpp>

#include <Eigen/Core>

#include <cstdlib>
#include <string>

namespace bboxpred {

namespace detail {

BBOXPRED_INLINE KernelInfo baselineKernel(int* rank) {
  constexpr int bits = 32 * int(Eigen::internal::packet_traits<float>::size);
  int r = 0;
  KernelInfo k{Kernel::baseline, "scalar", bits, false, BBOXPRED_AVX512VNNI == 1};
#if BBOXPRED_AVX512BF16
  k.name = "avx512bf16", k.bf16Inputs = true, r = 4;
#elif defined(EIGEN_VECTORIZE_AVX512)
  k.name = "avx512", r = 3;
#elif defined(EIGEN_VECTORIZE_AVX2) && defined(EIGEN_VECTORIZE_FMA)
  k.name = "avx2", r = 2;
#elif defined(EIGEN_VECTORIZE_AVX)
  k.name = "avx";
#elif defined(EIGEN_VECTORIZE_SSE4_2)
  k.name = "sse4.2";
#elif defined(EIGEN_VECTORIZE_SSE2)
  k.name = "sse2";
#elif defined(EIGEN_VECTORIZE_NEON)
  k.name = "neon";
#endif
  if (rank) *rank = r;
  return k;
}

}  // namespace detail

BBOXPRED_INLINE KernelInfo kernelInfo(Kernel requested) {
  if (int(requested) < int(Kernel::automatic) || int(requested) > int(Kernel::avx512bf16))
    throw Error("kernel = Kernel(" + std::to_string(int(requested)) + "): not a Kernel value");
  std::string source = "kernel";
  if (requested == Kernel::automatic) {
    const char* env = std::getenv("BBOXPRED_KERNEL");
    if (env && *env) {
      source = "BBOXPRED_KERNEL";
      requested = kernelFromName(env, source);
    }
  }
  int rank = 0;
  const KernelInfo base = detail::baselineKernel(&rank);
  if (requested == Kernel::baseline) return base;
#if BBOXPRED_X86_DISPATCH
  const detail::x86::CpuFeatures cpu = detail::x86::cpuFeatures();
  if (requested == Kernel::automatic) {
    const int best = cpu.avx512bf16 ? 4 : cpu.avx512 ? 3 : cpu.avx2 ? 2 : 0;
    if (best <= rank) return base;
    requested = best == 4 ? Kernel::avx512bf16 : best == 3 ? Kernel::avx512 : Kernel::avx2;
  }
  const bool has = requested == Kernel::avx2 ? cpu.avx2 : requested == Kernel::avx512 ? cpu.avx512 : cpu.avx512bf16;
  if (!has)
    throw Error(source + " = " + kernelName(requested) + ": this CPU cannot run it (it has " +
                (cpu.avx512bf16 ? "avx512bf16" : cpu.avx512 ? "avx512" : cpu.avx2 ? "avx2" : "none of the run-time kernels") +
                ")");
  const int bits = requested == Kernel::avx2 ? 256 : 512;
  return {requested, kernelName(requested), bits, requested == Kernel::avx512bf16,
          requested != Kernel::avx2 && cpu.avx512vnni};
#else
  if (requested == Kernel::automatic) return base;
  throw Error(source + " = " + kernelName(requested) +
              ": this build has no run-time x86 kernels (not x86 with GCC or Clang, or BBOXPRED_NO_DISPATCH)");
#endif
}

}  // namespace bboxpred
