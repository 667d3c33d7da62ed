// bboxpred — the LSTM kernels a cell can run, and the forms its weights can take.
#pragma once

#include <bboxpred/detail/mode.hpp>
#include <bboxpred/error.hpp>

#include <string>

namespace bboxpred {

/// The gate and cell-update code an LSTM cell runs, chosen when the cell is built.
enum class Kernel {
  automatic,   ///< BBOXPRED_KERNEL from the environment when set, else the fastest here
  baseline,    ///< what the translation unit was compiled for (its -march), through Eigen
  avx2,        ///< x86 AVX2 + FMA, compiled with a target attribute and chosen at run time
  avx512,      ///< x86 AVX-512 (F, BW, DQ, VL), likewise
  avx512bf16,  ///< AVX-512 with BF16 products for BF16 weights (float weights: as avx512)
};

/// A kernel as it runs: which one, the instruction set's name, the float vector width,
/// whether BF16 weights multiply BF16-rounded inputs or are widened to float, and
/// whether int8 weights multiply in int8 (AVX512-VNNI, with the avx512 kernels on a CPU
/// that has it) or are widened to float (the same scheme, slower).
struct KernelInfo {
  Kernel kernel;
  const char* name;   ///< "avx512bf16", "avx512", "avx2", "avx", "sse4.2", "sse2", "neon" or "scalar"
  int floatBits;      ///< bits of a float vector register as used, 32 for scalar code
  bool bf16Inputs;    ///< BF16 weights: inputs and hidden state rounded to BF16 too
  bool int8Products;  ///< int8 weights: vpdpbusd products rather than widened weights
};

inline const char* kernelName(Kernel k) {
  switch (k) {
    case Kernel::automatic: return "automatic";
    case Kernel::baseline: return "baseline";
    case Kernel::avx2: return "avx2";
    case Kernel::avx512: return "avx512";
    case Kernel::avx512bf16: return "avx512bf16";
  }
  return "?";
}

/// The kernel named `name` (as kernelName() spells it); throws Error naming `what`
/// (an option or a variable) for any other text.
inline Kernel kernelFromName(const std::string& name, const std::string& what = "kernel") {
  for (Kernel k : {Kernel::automatic, Kernel::baseline, Kernel::avx2, Kernel::avx512, Kernel::avx512bf16})
    if (name == kernelName(k)) return k;
  // The value is echoed printable and short: it may come from anywhere (the environment).
  std::string shown;
  for (const char c : name.substr(0, 40)) shown += c >= 0x20 && c < 0x7f ? c : '?';
  if (name.size() > 40) shown += "...";
  throw Error(what + " = '" + shown + "': unknown kernel (automatic, baseline, avx2, avx512 or avx512bf16)");
}

namespace detail {
/// The compile-time kernel, named by the instruction set Eigen was compiled for, and its
/// rank among the run-time kernels (avx2 2, avx512 3, avx512bf16 4; 0 below AVX2).
BBOXPRED_INLINE KernelInfo baselineKernel(int* rank = nullptr);
}  // namespace detail

/// The kernel a float LSTM cell built with `requested` runs on this CPU. `automatic`
/// reads BBOXPRED_KERNEL (a kernelName()); unset, empty or "automatic", it takes the
/// widest run-time kernel the CPU has when that is wider than the baseline, else the
/// baseline. Throws Error for a kernel this CPU or this build cannot run (run-time
/// kernels exist on x86 with GCC or Clang, unless BBOXPRED_NO_DISPATCH is defined). In
/// compiled mode both are the library's (its -march decides the baseline), so that
/// every translation unit agrees. Double cells always run the baseline.
BBOXPRED_INLINE KernelInfo kernelInfo(Kernel requested = Kernel::automatic);

/// How an LSTM cell holds its weights. Bf16: every weight in BF16 (round to nearest
/// even), products accumulated in float. Int8: the recurrent weights (weight_hh) in
/// int8 with a scale per gate row, each hidden state quantized per step; the input
/// weights stay float. The reduced forms are for float cells.
enum class WeightsForm { Float, Bf16, Int8 };

inline const char* weightsFormName(WeightsForm f) {
  switch (f) {
    case WeightsForm::Float: return "float";
    case WeightsForm::Bf16: return "bf16";
    case WeightsForm::Int8: return "int8";
  }
  return "?";
}

/// Throws Error naming `where` for a WeightsForm cast from an integer out of its range.
inline void checkWeightsForm(WeightsForm f, const std::string& where) {
  if (int(f) < int(WeightsForm::Float) || int(f) > int(WeightsForm::Int8))
    throw Error(where + ": weights form = WeightsForm(" + std::to_string(int(f)) + "): not a WeightsForm value");
}

/// The form that a pair of yes/no switches asks for (a command line's --bf16 and --int8,
/// Python's bf16= and int8=); Error when both are set. `names` spells the two for the
/// message, e.g. "--bf16 and --int8".
inline WeightsForm weightsFormOf(bool bf16, bool int8, const std::string& names) {
  if (bf16 && int8) throw Error(names + ": give one reduced precision (BF16 and int8 exclude each other)");
  return bf16 ? WeightsForm::Bf16 : int8 ? WeightsForm::Int8 : WeightsForm::Float;
}

}  // namespace bboxpred

#ifndef BBOXPRED_COMPILED
#include <bboxpred/detail/kernel_choice.hpp>
#endif
