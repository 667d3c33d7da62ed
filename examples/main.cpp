// bboxpred: predict, evaluate and benchmark PV-LSTM pedestrian box forecasts.
#include "cli.hpp"

#include <csignal>
#include <cstring>
#include <iostream>
#include <iterator>
#include <new>

#include <unistd.h>

namespace {

// The temporary output of the running command, removed if a signal ends the process.
char temporaryPath[4096];
volatile std::sig_atomic_t temporaryArmed = 0;
// The signals that end a process by default; the guard catches those not ignored.
constexpr int kFatalSignals[] = {SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGXCPU, SIGUSR1, SIGUSR2, SIGALRM};
struct sigaction previous[sizeof kFatalSignals / sizeof kFatalSignals[0]];

extern "C" void removeTemporaryAndDie(int sig) {
  if (temporaryArmed) ::unlink(temporaryPath);
  std::signal(sig, SIG_DFL);
  std::raise(sig);
}

const char* kUsage = R"(usage: bboxpred <command> [options]

commands:
  predict  --weights W.safetensors --input tracks.csv --output out.csv
           [--task T] [--horizon N] [--batch B] [--threads N] [--double] [--bf16]
           [--kernel K]
      Future boxes for every row of the public repository's CSV (column
      bounding_box); writes row, predicted_bounding_box (and, for the attribute
      task, predicted_attribute) as Python list literals.
  evaluate --input tracks.csv (--predictions preds.csv | --weights W.safetensors
           | --baseline zero-velocity|constant-velocity) [--task T] [--horizon N]
           [--json] [--per-step] [--batch-mean B] [--attribute-target observed|future]
           [--double] [--bf16] [--kernel K]
      ADE, FDE, AIOU, FIOU (and action accuracy) against future_bounding_box.
  bench    [--weights W.safetensors] [--batch B] [--threads N] [--bf16] [--kernel K] [--json]
           [--hidden H] [--observe T] [--horizon N] [--seconds S]
      Per-pedestrian latency of the model on this machine (without --weights: random
      weights, H = 512, observe 4, predict 4, attribute head: the paper's nuScenes setting).

--task: 3D_bounding_box or 3D_bounding_box-attribute; --task and --horizon are
needed only when the weights file has no metadata for them. --double runs the model
in double precision; --bf16 keeps its LSTM weights in BF16 (faster, see
docs/bf16-accuracy.md). --kernel K picks the LSTM kernel (automatic, the default: the
BBOXPRED_KERNEL environment variable, else the fastest this CPU runs; baseline, avx2,
avx512, avx512bf16; see docs/platforms.md). bboxpred <command> --help for more.
)";

}  // namespace

namespace bboxpred::cli {

TemporaryGuard::TemporaryGuard(const AtomicFile& f) {
  const std::string& p = f.temporaryPath();
  if (p.size() >= sizeof temporaryPath) return;  // too long to record: a signal leaves it behind
  std::memcpy(temporaryPath, p.c_str(), p.size() + 1);
  temporaryArmed = 1;
  struct sigaction act {};
  act.sa_handler = removeTemporaryAndDie;
  sigemptyset(&act.sa_mask);
  for (std::size_t i = 0; i < std::size(kFatalSignals); ++i) {
    sigaction(kFatalSignals[i], nullptr, &previous[i]);
    // A signal the parent ignores (nohup, a background job) stays ignored.
    if (previous[i].sa_handler != SIG_IGN) sigaction(kFatalSignals[i], &act, nullptr);
  }
}

TemporaryGuard::~TemporaryGuard() {
  for (std::size_t i = 0; i < std::size(kFatalSignals); ++i) sigaction(kFatalSignals[i], &previous[i], nullptr);
  temporaryArmed = 0;
}

}  // namespace bboxpred::cli

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    std::cout << kUsage;
    return argc < 2 ? 2 : 0;
  }
  const std::string cmd = argv[1];
  // A closed standard output (`| head`) is an error to report, not a signal to die of.
  std::signal(SIGPIPE, SIG_IGN);
  // Likewise a file-size limit (ulimit -f): the write fails with EFBIG and is reported.
  std::signal(SIGXFSZ, SIG_IGN);
  const auto flushed = [&](int status) {
    std::cout.flush();
    if (std::cout) return status;
    std::cerr << "bboxpred " << cmd << ": error: cannot write to standard output\n";
    return status ? status : 1;
  };
  try {
    if (cmd == "predict") return flushed(bboxpred::cli::runPredict(argc - 1, argv + 1));
    if (cmd == "evaluate") return flushed(bboxpred::cli::runEvaluate(argc - 1, argv + 1));
    if (cmd == "bench") return flushed(bboxpred::cli::runBench(argc - 1, argv + 1));
  } catch (const bboxpred::cli::HelpRequested&) {
    std::cout << kUsage;
    return flushed(0);
  } catch (const bboxpred::cli::UsageError& e) {
    std::cerr << "bboxpred " << cmd << ": usage error: " << e.what() << "\n";
    return 2;
  } catch (const bboxpred::Error& e) {
    std::cerr << "bboxpred " << cmd << ": error: " << e.what() << "\n";
    return 1;
  } catch (const std::bad_alloc&) {
    std::cerr << "bboxpred " << cmd << ": error: out of memory\n";
    return 1;
  } catch (const std::exception& e) {  // a bug: the library throws only bboxpred::Error
    std::cerr << "bboxpred " << cmd << ": internal error: " << e.what() << "\n";
    return 3;
  }
  std::cerr << "bboxpred: unknown command '" << cmd << "'\n" << kUsage;
  return 2;
}
