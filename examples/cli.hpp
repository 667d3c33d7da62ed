// Shared pieces of the bboxpred command line: option parsing and track columns.
#pragma once

#include <bboxpred/csv.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/pvlstm.hpp>

#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace bboxpred::cli {

/// `--name value` options and `--flag` switches; anything else is an error naming it.
class Args {
 public:
  Args(int argc, char** argv, std::set<std::string> valued, std::set<std::string> flags) {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (flags.count(a)) {
        flags_.insert(a);
      } else if (valued.count(a)) {
        if (i + 1 >= argc) throw Error(std::string(argv[0]) + ": option " + a + " needs a value");
        values_[a] = argv[++i];
      } else {
        throw Error(std::string(argv[0]) + ": unknown argument '" + a + "' (see bboxpred --help)");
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
    if (!v) throw Error(command_ + ": " + k + " is required");
    return *v;
  }
  /// A positive integer option, or `fallback` when absent.
  long positive(const std::string& k, long fallback) const {
    const auto v = get(k);
    if (!v) return fallback;
    std::size_t used = 0;
    long x = 0;
    try {
      x = std::stol(*v, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != v->size() || x <= 0) throw Error(command_ + ": " + k + " wants a positive integer, not '" + *v + "'");
    return x;
  }

 private:
  std::string command_;
  std::map<std::string, std::string> values_;
  std::set<std::string> flags_;
};

/// Model options from --task / --horizon.
inline LoadOptions loadOptions(const Args& a) {
  LoadOptions o;
  if (const auto t = a.get("--task")) o.task = parseTask(*t, "--task");
  if (a.get("--horizon")) o.horizon = a.positive("--horizon", 0);
  o.bf16Weights = a.flag("--bf16");
  return o;
}

/// Every row's boxes of a list column, as 6 x T matrices; at least `minSteps` each.
template <typename Scalar>
std::vector<TrackBatch<Scalar>> readTracks(const CsvTable& t, const std::string& column, Eigen::Index minSteps) {
  const std::size_t c = t.requireColumn(column);
  std::vector<TrackBatch<Scalar>> out;
  out.reserve(t.rows.size());
  for (std::size_t r = 0; r < t.rows.size(); ++r) {
    out.push_back(parseNestedList<Scalar>(t.rows[r][c], 6, t.where(r, c)));
    if (out.back().cols() < minSteps)
      throw Error(t.where(r, c) + ": a track of " + std::to_string(out.back().cols()) + " box(es); at least " +
                  std::to_string(minSteps) + " are needed");
  }
  return out;
}

int runPredict(int argc, char** argv);
int runEvaluate(int argc, char** argv);
int runBench(int argc, char** argv);

}  // namespace bboxpred::cli
