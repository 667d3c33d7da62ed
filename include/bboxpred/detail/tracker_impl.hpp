// bboxpred — the Tracker's update (tracker.hpp): validate the whole frame, then evict,
// observe, resample and predict. Nothing here allocates in the steady state.
#pragma once

#include <bboxpred/tracker.hpp>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

template <typename Scalar_, int Hidden>
const TrackerFrame<Scalar_>& Tracker<Scalar_, Hidden>::update(double t, const std::int64_t* ids, Eigen::Index count,
                                                              const Eigen::Ref<const TrackBatch<Scalar>>& boxes) {
  return detail::asError("Tracker::update", [&]() -> const TrackerFrame<Scalar>& {
    validate(t, ids, count, boxes);
    last_ = t;
    frame_.timestamp_ = t;
    frame_.n_ = 0;
    frame_.ids_.clear();
    evict(t);
    observe(t, ids, count, boxes);
    predict(t);
    return frame_;
  });
}

// Every refusal of update(), before anything changes.
template <typename Scalar_, int Hidden>
void Tracker<Scalar_, Hidden>::validate(double t, const std::int64_t* ids, Eigen::Index count,
                                        const Eigen::Ref<const TrackBatch<Scalar>>& boxes) {
  if (!std::isfinite(t)) throw TrackError({}, t, "the timestamp is not finite");
  if (t < last_) throw TrackError({}, t, "before the previous frame's, " + detail::shortest(last_));
  // Where a double's spacing is coarser than the grid's tolerance, t - kΔ rounds to t and
  // one observation would pass for a whole history (nanoseconds given as seconds).
  const double at = std::fabs(t);
  if (std::nextafter(at, INFINITY) - at > tolerance_)
    throw TrackError({}, t, "a timestamp this large cannot resolve the model's step of " + detail::shortest(delta_) +
                                " s (its double spacing is " + detail::shortest(std::nextafter(at, INFINITY) - at) +
                                " s): timestamps are seconds");
  if (count < 0 || (count > 0 && !ids)) throw TrackError({}, t, "no ids for " + std::to_string(count) + " boxes");
  if (boxes.cols() != count)
    throw TrackError({}, t, std::to_string(count) + " ids but " + std::to_string(boxes.cols()) + " boxes");
  if (count && boxes.rows() != D_)
    throw TrackError(ids[0], t, "boxes of " + std::to_string(boxes.rows()) + " numbers, the model takes " + std::to_string(D_));
  for (Eigen::Index i = 0; i < count; ++i)
    if (!boxes.col(i).allFinite()) throw TrackError(ids[i], t, "non-finite box");
  sorted_.assign(ids, ids + count);  // within the reserved capacity unless the frame is larger
  std::sort(sorted_.begin(), sorted_.end());
  const auto twice = std::adjacent_find(sorted_.begin(), sorted_.end());
  if (twice != sorted_.end()) throw TrackError(*twice, t, "the id is twice in the frame");
  Eigen::Index evicted = 0, fresh = 0;
  for (const int s : live_) evicted += t - lastSeen_[std::size_t(s)] > evictAfter_ + tolerance_;
  for (Eigen::Index i = 0; i < count; ++i) {
    const int s = table_.find(ids[i]);
    if (s >= 0 && lastSeen_[std::size_t(s)] == t) throw TrackError(ids[i], t, "the id was already observed at that timestamp");
    const bool isNew = s < 0 || t - lastSeen_[std::size_t(s)] > evictAfter_ + tolerance_;
    if (isNew && Eigen::Index(live_.size()) - evicted + ++fresh > capacity_ && options_.overflow == TrackOverflow::Refuse)
      throw TrackError(ids[i], t, "a new track beyond the capacity of " + std::to_string(capacity_) + " live tracks");
  }
}

// Drops the tracks unseen for longer than evictAfter.
template <typename Scalar_, int Hidden>
void Tracker<Scalar_, Hidden>::evict(double t) {
  frame_.evicted_.clear();
  for (std::size_t k = 0; k < live_.size();) {
    const int s = live_[k];
    if (t - lastSeen_[std::size_t(s)] <= evictAfter_ + tolerance_) {
      ++k;
      continue;
    }
    frame_.evicted_.push_back(slotId_[std::size_t(s)]);
    table_.erase(slotId_[std::size_t(s)]);
    free_.push_back(s);
    live_[k] = live_.back();
    live_.pop_back();
  }
}

// Appends each id's observation to its ring: a new id takes a free slot, and a gap
// over maxGap restarts the track.
template <typename Scalar_, int Hidden>
void Tracker<Scalar_, Hidden>::observe(double t, const std::int64_t* ids, Eigen::Index count,
                                       const Eigen::Ref<const TrackBatch<Scalar>>& boxes) {
  frameSlot_.clear();
  for (Eigen::Index i = 0; i < count; ++i) {
    int s = table_.find(ids[i]);
    if (s < 0) {
      if (free_.empty()) {  // TrackOverflow::DropNew (validate() refused otherwise)
        ++dropped_;
        frameSlot_.push_back(-1);
        continue;
      }
      s = free_.back();
      free_.pop_back();
      live_.push_back(s);
      table_.insert(ids[i], s);
      slotId_[std::size_t(s)] = ids[i];
      count_[std::size_t(s)] = 0;
    } else if (t - lastSeen_[std::size_t(s)] > maxGap_ + tolerance_) {
      count_[std::size_t(s)] = 0;
    }
    auto& head = head_[std::size_t(s)];
    auto& n = count_[std::size_t(s)];
    if (n == 0) head = 0;
    if (n == R_) {
      head = (head + 1) % R_;
      --n;
    }
    const Eigen::Index at = s * R_ + (head + n) % R_;
    times_[std::size_t(at)] = t;
    obs_.col(at) = boxes.col(i);
    ++n;
    lastSeen_[std::size_t(s)] = t;
    frameSlot_.push_back(s);
  }
  for (std::size_t i = 0; i < frameSlot_.size(); ++i)
    if (frameSlot_[i] >= 0 && history(frameSlot_[i], t, frame_.n_ * T_)) {
      frame_.ids_.push_back(ids[i]);
      ++frame_.n_;
    }
}

// Writes slot's history at t into the frame's batch columns c0 .. c0 + T - 1; false (nothing
// meaningful written) when its observations do not reach back to t - (T - 1)Δ.
template <typename Scalar_, int Hidden>
bool Tracker<Scalar_, Hidden>::history(int slot, double t, Eigen::Index c0) {
  const Eigen::Index m = count_[std::size_t(slot)];
  if (t - double(T_ - 1) * delta_ < time(slot, 0) - tolerance_) return false;
  Eigen::Index j = 0;
  for (Eigen::Index k = T_ - 1; k >= 0; --k) {
    const double g = k ? t - double(k) * delta_ : t;
    while (j + 1 < m && time(slot, j + 1) <= g + tolerance_) ++j;
    auto out = frame_.batch_.col(c0 + T_ - 1 - k);
    if (g - time(slot, j) <= tolerance_) {
      out = box(slot, j);
    } else {  // time(j) < g < time(j + 1)
      const double w = (g - time(slot, j)) / (time(slot, j + 1) - time(slot, j));
      // In double: a float's rounding of pixel coordinates near 2000 px would show.
      const auto b0 = box(slot, j).template cast<double>();
      out = (b0 + w * (box(slot, j + 1).template cast<double>() - b0)).template cast<Scalar>();
    }
  }
  return true;
}

// The frame's complete histories in one model call.
template <typename Scalar_, int Hidden>
void Tracker<Scalar_, Hidden>::predict(double t) {
  const Eigen::Index n = frame_.n_;
  if (n == 0) return;
  const Eigen::Index cols = n * H_;
  Prediction<Scalar>& out = frame_.out_;
  PredictionRef<Scalar> ref{out.boxes.leftCols(cols), out.attributes.leftCols(out.attributes.cols() ? cols : 0),
                            out.crossing.leftCols(out.crossing.cols() ? cols : 0)};
  model_->predict(frame_.batch_.leftCols(n * T_), T_, H_, ws_, ref);
  if (out.std.cols()) predictStd<Scalar>(*model_->uncertainty(), frame_.batch_.leftCols(n * T_), T_, H_, out.std.leftCols(cols));
  // Finite inputs near the scalar's range can overflow inside the network: an Error
  // naming the id, never a non-finite box handed on.
  for (Eigen::Index i = 0; i < n; ++i)
    if (!ref.boxes.middleCols(i * H_, H_).allFinite() ||
        (ref.attributes.cols() && !ref.attributes.middleCols(i * H_, H_).allFinite()) ||
        (ref.crossing.cols() && !ref.crossing.middleCols(i * H_, H_).allFinite()))
      throw TrackError(frame_.ids_[std::size_t(i)], t,
                       "the prediction overflows (non-finite); the boxes are too large for the model", true);
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
