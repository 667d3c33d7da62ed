// bboxpred — internals: the bookkeeping of batch-mean aggregation (the public code's
// test loop), which no metric depends on. Tracks are numbered by their position in the
// whole evaluation set; batch b holds the indices [b B, (b + 1) B). Each batch's sums
// stay open until it holds B tracks, then join the complete sums; a partial batch at
// the end is never complete (DataLoader's drop_last=True).
#pragma once

#include <bboxpred/error.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cstdint>
#include <iterator>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace bboxpred {
namespace detail {

/// The open batches and the indices seen, for sums of type Sums (a `samples` count, an
/// add(const Sums&), and a constructor from the horizon).
template <typename Sums>
struct BatchGroups {
  using Ranges = std::vector<std::pair<Eigen::Index, Eigen::Index>>;
  std::map<Eigen::Index, Sums> open;  // incomplete batches, by batch number
  Ranges ranges;                      // indices seen, as sorted, coalesced [begin, end)

  /// Records the sample indices [b, e) in `ranges`; throws if any was already recorded.
  static void insertRange(Ranges& ranges, Eigen::Index b, Eigen::Index e) {
    auto pos = std::lower_bound(ranges.begin(), ranges.end(), std::make_pair(b, e));
    if ((pos != ranges.end() && pos->first < e) || (pos != ranges.begin() && std::prev(pos)->second > b))
      throw Error("batch-mean aggregation: sample indices " + std::to_string(b) + " .. " + std::to_string(e - 1) +
                  " were already added");
    pos = ranges.insert(pos, {b, e});
    if (pos != ranges.begin() && std::prev(pos)->second == pos->first) {  // coalesce with the neighbours
      std::prev(pos)->second = pos->second;
      pos = std::prev(ranges.erase(pos));
    }
    if (std::next(pos) != ranges.end() && std::next(pos)->first == pos->second) {
      pos->second = std::next(pos)->second;
      ranges.erase(std::next(pos));
    }
  }

  /// Moves batch `it` of `open` into `complete` once it holds batchSize tracks.
  static void closeIfComplete(std::map<Eigen::Index, Sums>& open, Sums& complete,
                              typename std::map<Eigen::Index, Sums>::iterator it, Eigen::Index batchSize) {
    if (it->second.samples > batchSize)
      throw Error("batch-mean aggregation: batch " + std::to_string(it->first) + " has " +
                  std::to_string(it->second.samples) + " tracks, more than the batch size");
    if (it->second.samples == batchSize) {
      complete.add(it->second);
      open.erase(it);
    }
  }

  /// f(sums, k0, k1) over the n tracks numbered from `first`, in runs [k0, k1) that each
  /// fall in one batch, whose sums f adds to; then closes each batch that is complete.
  template <typename F>
  void addRuns(Eigen::Index first, Eigen::Index n, Eigen::Index batchSize, Eigen::Index horizon, Sums& complete, F&& f) {
    for (Eigen::Index k = 0; k < n;) {
      const Eigen::Index batch = (first + k) / batchSize;
      const Eigen::Index end = std::min(n, (batch + 1) * batchSize - first);
      auto it = open.find(batch);
      if (it == open.end()) it = open.emplace(batch, Sums(horizon)).first;
      f(it->second, k, end);
      closeIfComplete(open, complete, it, batchSize);
      k = end;
    }
  }

  /// Adds `other`'s batches and indices (and its complete sums into `complete`). Checked
  /// on copies first: a throw leaves this and `complete` as they were.
  void merge(const BatchGroups& other, const Sums& otherComplete, Sums& complete, Eigen::Index batchSize,
             Eigen::Index horizon) {
    Ranges r = ranges;
    for (const auto& range : other.ranges) insertRange(r, range.first, range.second);
    std::map<Eigen::Index, Sums> o = open;
    Sums c = complete;
    c.add(otherComplete);
    for (const auto& kv : other.open) {
      auto it = o.find(kv.first);
      if (it == o.end()) it = o.emplace(kv.first, Sums(horizon)).first;
      it->second.add(kv.second);
      closeIfComplete(o, c, it, batchSize);
    }
    ranges = std::move(r);
    open = std::move(o);
    complete = std::move(c);
  }

  /// Tracks of the incomplete batches: those finalize drops.
  std::int64_t openSamples() const {
    std::int64_t n = 0;
    for (const auto& kv : open) n += kv.second.samples;
    return n;
  }

  /// Throws unless the indices seen are 0 .. N-1, each once.
  void requireCovered() const {
    if (ranges.empty() || (ranges.size() == 1 && ranges.front().first == 0)) return;
    std::string gaps;
    Eigen::Index at = 0;
    for (const auto& r : ranges) {
      if (r.first > at) gaps += (gaps.empty() ? "" : ", ") + std::string("missing ") + std::to_string(at) + " .. " +
                                std::to_string(r.first - 1);
      at = r.second;
    }
    throw Error("batch-mean aggregation: sample indices do not cover 0 .. N-1 (" + gaps + ")");
  }
};

}  // namespace detail
}  // namespace bboxpred
