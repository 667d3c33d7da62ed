// Shared pieces of the bboxpred command line: option parsing, threads, outputs.
#pragma once

#include <bboxpred/atomic_file.hpp>
#include <bboxpred/csv.hpp>
#include <bboxpred/python_literal.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/pvlstm.hpp>

#include <exception>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

namespace bboxpred::cli {

/// A bad command line: exit status 2 (bad input is a bboxpred::Error: 1).
struct UsageError : Error {
  using Error::Error;
};

/// --help or -h: the program prints its usage and exits 0.
struct HelpRequested {};

/// `--name value` options and `--flag` switches; anything else is an error naming it.
class Args {
 public:
  Args(int argc, char** argv, std::set<std::string> valued, std::set<std::string> flags) {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--help" || a == "-h") throw HelpRequested{};
      if (flags.count(a)) {
        flags_.insert(a);
      } else if (valued.count(a)) {
        if (i + 1 >= argc) throw UsageError(std::string(argv[0]) + ": option " + a + " needs a value");
        values_[a] = argv[++i];
        if (values_[a].empty()) throw UsageError(std::string(argv[0]) + ": option " + a + " needs a non-empty value");
      } else {
        throw UsageError(std::string(argv[0]) + ": unknown argument '" + a + "' (see bboxpred --help)");
      }
    }
    command_ = argv[0];
  }
  bool flag(const std::string& f) const { return flags_.count(f) != 0; }
  std::optional<std::string> get(const std::string& k) const {
    const auto it = values_.find(k);
    return it == values_.end() ? std::nullopt : std::optional<std::string>(it->second);
  }
  std::string require(const std::string& k) const {
    const auto v = get(k);
    if (!v) throw UsageError(command_ + ": " + k + " is required");
    return *v;
  }
  /// A positive integer option of at most `limit`, or `fallback` when absent.
  long positive(const std::string& k, long fallback, long limit = 1L << 30) const {
    const auto v = get(k);
    if (!v) return fallback;
    std::size_t used = 0;
    long x = 0;
    try {
      x = std::stol(*v, &used);
    } catch (const std::logic_error&) {
      used = 0;
    }
    if (used != v->size() || x <= 0) throw UsageError(command_ + ": " + k + " wants a positive integer, not '" + *v + "'");
    if (x > limit)
      throw UsageError(command_ + ": " + k + " " + *v + " exceeds the limit of " + std::to_string(limit));
    return x;
  }

 private:
  std::string command_;
  std::map<std::string, std::string> values_;
  std::set<std::string> flags_;
};

/// The --kernel option: a kernelName(), automatic when absent.
inline Kernel kernelOption(const std::optional<std::string>& v) {
  if (!v) return Kernel::automatic;
  try {
    return kernelFromName(*v, "--kernel");
  } catch (const Error& e) {
    throw UsageError(e.what());
  }
}

/// Model options from --task / --horizon / --bf16 / --kernel.
inline LoadOptions loadOptions(const Args& a) {
  LoadOptions o;
  if (const auto t = a.get("--task")) {
    try {
      o.task = parseTask(*t, "--task");
    } catch (const Error& e) {
      throw UsageError(e.what());
    }
  }
  if (a.get("--horizon")) o.horizon = a.positive("--horizon", 0, long(o.limits.maxSteps));
  o.bf16Weights = a.flag("--bf16");
  o.kernel = kernelOption(a.get("--kernel"));
  if (o.bf16Weights && a.flag("--double")) throw UsageError("--bf16 and --double: BF16 weights are for float models");
  return o;
}

/// Runs fn(i) for i in [0, n), fn(0) on the calling thread and the others on threads
/// of their own, and returns when all are done; rethrows the first exception. A
/// thread the system refuses is an Error (never std::terminate: the started threads
/// are joined first).
template <typename F>
void runThreads(std::size_t n, F&& fn) {
  std::vector<std::exception_ptr> errors(n);
  std::vector<std::thread> pool;
  pool.reserve(n);
  const auto guarded = [&](std::size_t i) {
    try {
      fn(i);
    } catch (...) {
      errors[i] = std::current_exception();
    }
  };
  std::string refused;
  for (std::size_t i = 1; i < n && refused.empty(); ++i) {
    try {
      pool.emplace_back(guarded, i);
    } catch (const std::system_error& e) {
      refused = "--threads " + std::to_string(n) + ": the system refused thread " + std::to_string(i + 1) + ": " + e.what();
    }
  }
  if (refused.empty()) guarded(0);
  for (auto& t : pool) t.join();
  if (!refused.empty()) throw Error(refused);
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

/// Removes an AtomicFile's temporary on SIGINT, SIGTERM and SIGHUP while it lives,
/// then lets the signal end the process as it would have.
class TemporaryGuard {
 public:
  explicit TemporaryGuard(const AtomicFile& f);
  ~TemporaryGuard();
  TemporaryGuard(const TemporaryGuard&) = delete;
  TemporaryGuard& operator=(const TemporaryGuard&) = delete;
};

int runPredict(int argc, char** argv);
int runEvaluate(int argc, char** argv);
int runBench(int argc, char** argv);

}  // namespace bboxpred::cli
