// The kernels of this build, checked: the ISA matrix's test that each -march compiles
// the baseline kernel it implies (CMakePresets.json, scripts/isa_matrix.sh,
// docs/platforms.md). CTest's kernel_probe runs it when BBOXPRED_EXPECT_KERNEL is set.
//
// usage: kernel_probe [BASELINE [RUN]]
//   BASELINE  the name kernelInfo(Kernel::baseline) must have (sse2, sse4.2, avx, avx2,
//             avx512, avx512bf16, neon, scalar)
//   RUN       the kernel a float cell built with Kernel::automatic must run, here and
//             in this environment, as test_pvlstm's models do: a name, `baseline` (the
//             baseline's), or `widest` (the widest run-time kernel this CPU has, else
//             the baseline: what automatic picks with BBOXPRED_KERNEL unset or
//             "automatic" when the baseline ranks below AVX2)
// Without arguments it only prints. Exit status 0 when both match, 1 when one does not
// (or the kernel cannot be resolved here), 2 on bad usage.
#include <bboxpred/lstm.hpp>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

using namespace bboxpred;

namespace {

std::string compiler() {
#if defined(__clang__)
  std::string s = "clang " __clang_version__;
#elif defined(__GNUC__)
  std::string s = "gcc " __VERSION__;
#else
  std::string s = "unknown compiler";
#endif
  while (!s.empty() && s.back() == ' ') s.pop_back();  // __clang_version__ may end in one
  return s;
}

std::string describe(const KernelInfo& k) {
  std::string s = std::string(k.name) + " (" + std::to_string(k.floatBits) + "-bit";
  if (k.bf16Inputs) s += ", BF16 inputs";
  if (k.int8Products) s += ", int8 products";
  return s + ")";
}

// The widest run-time kernel kernelInfo() accepts on this CPU, or nullptr when there is
// none (aarch64, BBOXPRED_NO_DISPATCH, a CPU without AVX2).
const char* widestRunTime() {
  for (Kernel k : {Kernel::avx512bf16, Kernel::avx512, Kernel::avx2}) {
    try {
      return kernelInfo(k).name;
    } catch (const Error&) {
    }
  }
  return nullptr;
}

// A baseline's place in the ranking of kernelInfo() (detail/kernel_choice.hpp): avx2 < avx512 < avx512bf16, every
// narrower baseline below all three.
int rank(const std::string& name) {
  if (name == "avx512bf16") return 4;
  if (name == "avx512") return 3;
  if (name == "avx2") return 2;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 3 || (argc > 1 && (!std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "--help")))) {
    std::fprintf(stderr, "usage: kernel_probe [BASELINE [RUN]] (RUN: a kernel name, baseline or widest)\n");
    return 2;
  }
  const char* env = std::getenv("BBOXPRED_KERNEL");
  const std::string envText = env ? std::string("BBOXPRED_KERNEL=") + env : "BBOXPRED_KERNEL unset";
  const KernelInfo base = kernelInfo(Kernel::baseline);
  KernelInfo run{};
  try {
    run = kernelInfo();
  } catch (const Error& e) {
    std::printf("kernel_probe: baseline %s, automatic: %s (%s), %s\n", describe(base).c_str(), e.what(),
                envText.c_str(), compiler().c_str());
    return 1;
  }
  // One line for scripts/isa_matrix.sh's summary (it reads it from CTest's log).
  std::printf("kernel_probe: baseline %s, automatic %s (%s), %s\n", describe(base).c_str(), describe(run).c_str(),
              envText.c_str(), compiler().c_str());

  int status = 0;
  if (argc > 1 && base.name != std::string(argv[1])) {
    std::printf("FAIL: the baseline kernel is %s, expected %s: this -march does not compile the kernel it implies\n",
                base.name, argv[1]);
    status = 1;
  }
  if (argc > 2) {
    std::string want = argv[2];
    if (want == "baseline") {
      want = base.name;
    } else if (want == "widest") {
      const char* w = widestRunTime();
      want = w && rank(w) > rank(base.name) ? w : base.name;
    }
    if (run.name != want) {
      std::printf("FAIL: the automatic kernel is %s with %s, expected %s (RUN '%s')\n", run.name, envText.c_str(),
                  want.c_str(), argv[2]);
      status = 1;
    }
  }
  return status;
}
