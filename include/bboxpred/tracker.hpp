// bboxpred — predictions from a tracker's stream: each id's observations resampled to
// the model's time base, and every complete track of a frame in one model call.
// The rule is docs/streaming.md's; timestamps are seconds, boxes are the model's
// (metres, camera frame in 3D; pixels in 2D).
#pragma once

#include <bboxpred/detail/id_table.hpp>
#include <bboxpred/detail/shortest.hpp>
#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/prediction.hpp>
#include <bboxpred/pvlstm.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

/// What a Tracker does with a new id when `capacity` tracks are already live.
enum class TrackOverflow {
  Refuse,  ///< the frame is an Error naming the id; the tracker's state is unchanged
  DropNew  ///< the id is left out of that frame and counted (Tracker::dropped())
};

/// The Error of a refused Tracker::update(): the id it concerns, if one, the frame's
/// timestamp and the reason, apart, so that a caller can name its own row or id.
class TrackError : public Error {
 public:
  TrackError(std::optional<std::int64_t> id, double timestamp, const std::string& reason, bool observed = false)
      : Error("Tracker::update: " + (id ? "id " + std::to_string(*id) + " at timestamp " : std::string("timestamp ")) +
              detail::shortest(timestamp) + ": " + reason),
        id_(id), timestamp_(timestamp), reason_(reason), observed_(observed) {}
  const std::optional<std::int64_t>& id() const { return id_; }
  double timestamp() const { return timestamp_; }
  const std::string& reason() const { return reason_; }
  /// True for an overflowing prediction: the frame's observations (and evictions,
  /// Tracker::frame().evicted()) were kept. False for every other refusal, which
  /// changes nothing.
  bool observed() const { return observed_; }

 private:
  std::optional<std::int64_t> id_;
  double timestamp_;
  std::string reason_;
  bool observed_;
};

/// A Tracker's time base and bounds. Δ = 1 / fps below.
struct TrackerOptions {
  std::optional<double> fps;         ///< the model's rate, Hz; default: the model's config().fps
  std::optional<double> maxGap;      ///< s: observations farther apart cut the track; default 2Δ
  std::optional<double> evictAfter;  ///< s unseen before a track is dropped; default (T - 1)Δ + maxGap
  Eigen::Index observe = 0;          ///< T, points of a history; 0: the model's config().observe
  Eigen::Index horizon = 0;          ///< future steps; 0: the model's config().horizon
  Eigen::Index capacity = 256;       ///< live tracks at most (<= Limits::maxTracks)
  Eigen::Index history = 256;        ///< observations kept per track, oldest dropped first (<= Limits::maxSteps)
  TrackOverflow overflow = TrackOverflow::Refuse;
  int threads = 1;  ///< of the model's workspace: 1 or 2 (PVLSTM::makeWorkspace)
};

/// One frame's predictions, in the Tracker's memory: valid until its next update().
/// Track i of size() has the future boxes boxes().middleCols(i * horizon(), horizon())
/// at the timestamps futureTimestamp(0 .. horizon() - 1), in the order of the frame's ids.
template <typename Scalar>
class TrackerFrame {
 public:
  double timestamp() const { return timestamp_; }
  Eigen::Index size() const { return n_; }
  Eigen::Index horizon() const { return horizon_; }
  std::int64_t id(Eigen::Index i) const { return ids_[std::size_t(i)]; }
  /// t + (step + 1)Δ, s.
  double futureTimestamp(Eigen::Index step) const { return timestamp_ + double(step + 1) * delta_; }
  /// D x (size() * horizon()), pedestrian-major (prediction.hpp).
  auto boxes() const { return out_.boxes.leftCols(n_ * horizon_); }
  /// 3 x (size() * horizon()), or empty without an attribute head.
  auto attributes() const { return out_.attributes.leftCols(out_.attributes.cols() ? n_ * horizon_ : 0); }
  /// 2 x (size() * horizon()), or empty without a crossing head.
  auto crossing() const { return out_.crossing.leftCols(out_.crossing.cols() ? n_ * horizon_ : 0); }
  /// D x (size() * horizon()) standard deviations of the boxes' coordinates
  /// (Prediction::std), or empty for a model without "uncertainty".
  auto std() const { return out_.std.leftCols(out_.std.cols() ? n_ * horizon_ : 0); }
  /// Prediction::intention's rule on track i, at the model's crossing threshold.
  int intention(Eigen::Index i) const {
    if (!out_.crossing.cols() || i < 0 || i >= n_) throw Error("TrackerFrame::intention: no crossing head, or i out of range");
    return crossingState(out_.crossing.col(i * horizon_ + horizon_ - 1), threshold_);
  }
  /// The histories the predictions came from: D x (size() * observe), pedestrian-major,
  /// on the model's time base (each track's points t - kΔ, k = T-1 .. 0).
  auto observed() const { return batch_.leftCols(n_ * observe_); }
  /// The ids dropped by eviction in this update (before its observations were added).
  const std::vector<std::int64_t>& evicted() const { return evicted_; }

 private:
  template <typename, int>
  friend class Tracker;
  double timestamp_ = 0, delta_ = 0, threshold_ = 0.5;
  Eigen::Index n_ = 0, horizon_ = 0, observe_ = 0;
  TrackBatch<Scalar> batch_;  // D x capacity * T
  std::vector<std::int64_t> ids_, evicted_;
  Prediction<Scalar> out_;  // sized for the capacity
};

/// Turns a tracker's frames into PV-LSTM predictions over a shared, immutable model.
/// At a frame of timestamp t, an id's history is the T points t - kΔ, k = T-1 .. 0,
/// each the linear interpolation of the two observations that bracket it (an
/// observation within 1e-4 Δ of a point is that point). Consecutive observations more
/// than maxGap apart cut the track, which restarts at the later one. Every id of the
/// frame whose history is complete is predicted in one model call. Steady state (at
/// most `capacity` tracks and ids per frame): update() allocates nothing. One thread
/// per Tracker; any number of Trackers may share the model.
template <typename Scalar_, int Hidden = Eigen::Dynamic>
class Tracker {
 public:
  using Scalar = Scalar_;
  using Model = PVLSTM<Scalar, Hidden>;

  explicit Tracker(std::shared_ptr<const Model> model, const TrackerOptions& options = {});

  /// Adds one frame: `count` ids and their boxes (D x count, D = the model's box width)
  /// observed at `timestamp`, s. Throws TrackError naming the id and timestamp, leaving the
  /// state as it was, for a timestamp before the previous frame's, an id twice in the
  /// frame (or again at the same timestamp), a non-finite timestamp or box, a box of
  /// the wrong width, or a new id beyond the capacity under TrackOverflow::Refuse.
  const TrackerFrame<Scalar>& update(double timestamp, const std::int64_t* ids, Eigen::Index count,
                                     const Eigen::Ref<const TrackBatch<Scalar>>& boxes);
  const TrackerFrame<Scalar>& update(double timestamp, const std::vector<std::int64_t>& ids,
                                     const Eigen::Ref<const TrackBatch<Scalar>>& boxes) {
    return update(timestamp, ids.data(), Eigen::Index(ids.size()), boxes);
  }

  const Model& model() const { return *model_; }
  /// The last update()'s frame (after an overflow's TrackError too: its evictions).
  const TrackerFrame<Scalar>& frame() const { return frame_; }
  double fps() const { return 1 / delta_; }
  double maxGap() const { return maxGap_; }
  double evictAfter() const { return evictAfter_; }
  Eigen::Index observe() const { return T_; }
  Eigen::Index horizon() const { return H_; }
  Eigen::Index capacity() const { return capacity_; }
  Eigen::Index liveTracks() const { return Eigen::Index(live_.size()); }
  /// Observations of new ids left out under TrackOverflow::DropNew, since construction.
  std::uint64_t dropped() const { return dropped_; }
  /// Bytes the tracker allocated for its histories, batch and output (its workspace's
  /// included).
  double bytes() const { return bytes_; }

 private:
  void resolve(const TrackerOptions& o);
  void allocate();
  void validate(double t, const std::int64_t* ids, Eigen::Index count, const Eigen::Ref<const TrackBatch<Scalar>>& boxes);
  void evict(double t);
  void observe(double t, const std::int64_t* ids, Eigen::Index count, const Eigen::Ref<const TrackBatch<Scalar>>& boxes);
  bool history(int slot, double t, Eigen::Index c0);
  void predict(double t);

  double time(int slot, Eigen::Index j) const { return times_[std::size_t(slot * R_ + (head_[slot] + j) % R_)]; }
  auto box(int slot, Eigen::Index j) const { return obs_.col(slot * R_ + (head_[slot] + j) % R_); }

  std::shared_ptr<const Model> model_;
  TrackerOptions options_;
  double delta_ = 0, maxGap_ = 0, evictAfter_ = 0, tolerance_ = 0, bytes_ = 0;
  Eigen::Index T_ = 0, H_ = 0, D_ = 0, R_ = 0, capacity_ = 0;
  double last_ = -INFINITY;
  std::uint64_t dropped_ = 0;
  // Slot s holds a track's ring of observations: times_[s * R_ ...], obs_ columns s * R_ ...
  std::vector<double> times_, lastSeen_;
  std::vector<Eigen::Index> head_, count_;
  std::vector<std::int64_t> slotId_;
  TrackBatch<Scalar> obs_;
  std::vector<int> free_, live_, frameSlot_;
  std::vector<std::int64_t> sorted_;
  detail::IdTable table_;
  typename Model::Workspace ws_;
  TrackerFrame<Scalar> frame_;
};

template <typename Scalar_, int Hidden>
Tracker<Scalar_, Hidden>::Tracker(std::shared_ptr<const Model> model, const TrackerOptions& options)
    : model_(std::move(model)), options_(options) {
  if (!model_) throw Error("Tracker: no model (a null pointer)");
  resolve(options);
  detail::asError("Tracker", [&] { allocate(); });
}

template <typename Scalar_, int Hidden>
void Tracker<Scalar_, Hidden>::resolve(const TrackerOptions& o) {
  const ModelConfig& c = model_->config();
  const Limits& limits = model_->limits();
  const double fps = o.fps ? *o.fps : c.fps;
  if (!(std::isfinite(fps) && fps > 0))
    throw Error(o.fps ? "Tracker: fps = " + detail::shortest(fps) + ": must be a finite positive rate, Hz"
                      : std::string("Tracker: the model has no 'fps' metadata (its time base): give TrackerOptions::fps (--fps)"));
  delta_ = 1 / fps;
  if (!std::isfinite(delta_)) throw Error("Tracker: fps = " + detail::shortest(fps) + ": too small, the step 1 / fps is infinite");
  T_ = o.observe ? o.observe : c.observe;
  if (T_ == 0) throw Error("Tracker: the model has no 'observe' metadata: give TrackerOptions::observe");
  if (T_ < 2) throw Error("Tracker: observe = " + std::to_string(T_) + ": a history needs at least 2 points");
  detail::checkLimit("Tracker: observe", T_, limits.maxSteps, "maxSteps");
  H_ = o.horizon ? o.horizon : c.horizon;
  detail::checkLimit("Tracker: horizon", H_, limits.maxSteps, "maxSteps");
  detail::checkLimit("Tracker: capacity", o.capacity, limits.maxTracks, "maxTracks");
  detail::checkLimit("Tracker: history", o.history, limits.maxSteps, "maxSteps");
  if (o.history < T_)
    throw Error("Tracker: history = " + std::to_string(o.history) + " observations cannot hold a history of observe = " +
                std::to_string(T_));
  const auto seconds = [](const std::optional<double>& v, double fallback, const char* name) {
    if (v && !(std::isfinite(*v) && *v > 0))
      throw Error(std::string("Tracker: ") + name + " = " + detail::shortest(*v) + ": must be a finite positive time, s");
    return v ? *v : fallback;
  };
  maxGap_ = seconds(o.maxGap, 2 * delta_, "maxGap");
  evictAfter_ = seconds(o.evictAfter, double(T_ - 1) * delta_ + maxGap_, "evictAfter");
  tolerance_ = 1e-4 * delta_;
  capacity_ = o.capacity;
  R_ = o.history;
  D_ = c.boxDim();
}

template <typename Scalar_, int Hidden>
void Tracker<Scalar_, Hidden>::allocate() {
  const ModelConfig& c = model_->config();
  const double rings = double(capacity_) * double(R_) * (2 * sizeof(double) + double(D_) * sizeof(Scalar));
  const double outputs = double(capacity_) * (double(T_) * double(D_) + double(H_) * (double(D_) + 3)) * sizeof(Scalar);
  bytes_ = rings + outputs + model_->workspaceBytes(capacity_, options_.threads);
  const std::uint64_t limit = model_->limits().maxWorkspaceBytes;
  if (bytes_ > double(limit))
    throw Error("Tracker: capacity " + std::to_string(capacity_) + " with history " + std::to_string(R_) + " takes " +
                std::to_string(std::uint64_t(bytes_) >> 20) + " MiB, over the limit of " + std::to_string(limit >> 20) +
                " MiB (Limits::maxWorkspaceBytes)");
  const auto cap = std::size_t(capacity_);
  times_.assign(cap * std::size_t(R_), 0);
  obs_.setZero(D_, capacity_ * R_);
  lastSeen_.assign(cap, 0);
  head_.assign(cap, 0);
  count_.assign(cap, 0);
  slotId_.assign(cap, 0);
  free_.resize(cap);
  for (std::size_t i = 0; i < cap; ++i) free_[i] = int(cap - 1 - i);
  live_.reserve(cap);
  frameSlot_.reserve(cap);
  sorted_.reserve(cap);
  table_ = detail::IdTable(cap);
  frame_.batch_.setZero(D_, capacity_ * T_);
  frame_.observe_ = T_;
  frame_.out_.boxes.setZero(D_, capacity_ * H_);
  frame_.out_.attributes.setZero(3, c.attribute() ? capacity_ * H_ : 0);
  frame_.out_.crossing.setZero(2, c.crossing() ? capacity_ * H_ : 0);
  const bool withStd = model_->uncertainty() && H_ <= model_->uncertainty()->steps();
  frame_.out_.std.setZero(D_, withStd ? capacity_ * H_ : 0);
  ws_ = model_->makeWorkspace(capacity_, options_.threads);
  frame_.ids_.reserve(cap);
  frame_.evicted_.reserve(cap);
  frame_.delta_ = delta_;
  frame_.threshold_ = c.crossingThreshold;
  frame_.horizon_ = H_;
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP

#include <bboxpred/detail/tracker_impl.hpp>
