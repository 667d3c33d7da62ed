// bboxpred — the detections CSV of a tracker's stream (docs/streaming.md): columns
// `timestamp` (s) and `id`, and the box columns by name, x,y,z,w,h,d (3D, metres) or
// x,y,w,h (2D, pixels); other columns are ignored. The rows of a frame share a
// timestamp, and timestamps never decrease. Read a frame at a time.
#pragma once

#include <bboxpred/csv.hpp>
#include <bboxpred/detail/shortest.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/prediction.hpp>
#include <bboxpred/python_literal.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <string>
#include <unordered_map>
#include <vector>

namespace bboxpred {

/// The box columns of a detections CSV for boxes of `dim` numbers (6 or 4).
inline const std::vector<const char*>& detectionBoxColumns(Eigen::Index dim) {
  static const std::vector<const char*> box3{"x", "y", "z", "w", "h", "d"}, box2{"x", "y", "w", "h"};
  return dim == 4 ? box2 : box3;
}

/// One frame of a detections CSV: size() rows sharing `timestamp`.
template <typename Scalar>
struct DetectionFrame {
  double timestamp = 0;
  std::vector<std::string> ids;   ///< the id cells, each at most DetectionsReader::kMaxIdBytes
  std::vector<std::size_t> rows;  ///< their data rows (0-based)
  TrackBatch<Scalar> boxes;       ///< D x capacity; the first size() columns are the frame's
  Eigen::Index size() const { return Eigen::Index(ids.size()); }
};

namespace detail {

// A header with the box columns of the other dimension than `dim` is the other task's
// file: an Error naming its columns and `reader` (what takes boxes of `dim` numbers).
// A 2D reader would otherwise read x,y,w,h of a 3D file and ignore z and d.
inline void checkDetectionsDimension(const CsvReader& in, Eigen::Index dim, const std::string& reader) {
  const auto has = [&](const char* c) { return csvColumn(in.header(), c) >= 0; };
  const bool planar = has("x") && has("y") && has("w") && has("h");
  if (!planar) return;
  if (dim == 4 && has("z") && has("d"))
    throw Error(in.path() + ": the header has the 3D box columns x,y,z,w,h,d, but " + reader +
                " takes 2D boxes, x,y,w,h (a 3D detections file)");
  for (const char* c : {"z", "d"})
    if (dim == 6 && !has(c))
      throw Error(in.path() + ": the header has the 2D box columns x,y,w,h and no column '" + c + "', but " + reader +
                  " takes 3D boxes, x,y,z,w,h,d (a 2D detections file)");
}

}  // namespace detail

/// Reads a detections CSV a frame at a time. Every refusal is an Error naming the file,
/// line, row and column: a missing column, a header of the other dimension's box
/// columns (x,y,z,w,h,d for 2D boxes; x,y,w,h without z or d for 3D), a bad or
/// non-finite number, a timestamp before the previous row's, an id twice in a frame,
/// an id over kMaxIdBytes, a frame of more than `maxFrame` rows. `reader` names, in
/// the dimension's refusal, what takes the boxes (say "the model's task ..."). Memory:
/// the current frame.
template <typename Scalar>
class DetectionsReader {
 public:
  /// An id is held while its track lives: its text is bounded so that the live tracks
  /// bound the memory.
  static constexpr std::size_t kMaxIdBytes = 256;

  DetectionsReader(CsvReader& in, Eigen::Index dim, Eigen::Index maxFrame, const std::string& reader = "the reader")
      : in_(in), dim_(dim), maxFrame_(maxFrame), timestamp_(column("timestamp")), id_(column("id")) {
    detail::checkDetectionsDimension(in, dim, reader);
    for (const char* c : detectionBoxColumns(dim)) box_.push_back(column(c));
  }

  /// The next frame into `f` (its buffers reused); false at the end of the file.
  bool next(DetectionFrame<Scalar>& f) {
    f.ids.clear();
    f.rows.clear();
    if (f.boxes.rows() != dim_ || f.boxes.cols() < maxFrame_) f.boxes.resize(dim_, maxFrame_);
    seen_.clear();
    if (!pending_ && !read()) return false;
    f.timestamp = t_;
    do {
      add(f);
    } while (read() && t_ == f.timestamp);
    return true;
  }

 private:
  // Reads and checks one row into t_ / record_; false at the end.
  bool read() {
    pending_ = in_.next(record_);
    if (!pending_) return false;
    const double t = parseNumberCell<double>(record_.fields[timestamp_], in_.where(record_, timestamp_));
    if (rows_ && t < t_)
      throw Error(in_.where(record_, timestamp_) + ": timestamp " + detail::shortest(t) + " is before the previous row's, " + detail::shortest(t_) +
                  " (timestamps never decrease)");
    t_ = t;
    ++rows_;
    return true;
  }

  void add(DetectionFrame<Scalar>& f) {
    const std::string& id = record_.fields[id_];
    if (id.size() > kMaxIdBytes)
      throw Error(in_.where(record_, id_) + ": an id of " + std::to_string(id.size()) + " bytes, over the limit of " +
                  std::to_string(kMaxIdBytes));
    if (f.size() == maxFrame_)
      throw Error(in_.where(record_, id_) + ": a frame of more than " + std::to_string(maxFrame_) +
                  " detections, the live tracks' bound");
    const auto [at, fresh] = seen_.emplace(id, f.rows.size());
    if (!fresh)
      throw Error(in_.where(record_, id_) + ": id '" + shownId(id) + "' is twice in the frame at timestamp " +
                  detail::shortest(f.timestamp) + " (first at row " + std::to_string(f.rows[at->second]) + ")");
    for (std::size_t d = 0; d < box_.size(); ++d)
      f.boxes(Eigen::Index(d), f.size()) = parseNumberCell<Scalar>(record_.fields[box_[d]], in_.where(record_, box_[d]));
    f.ids.push_back(id);
    f.rows.push_back(record_.row);
  }

  // A column the reader uses, which must be named once (requireColumn refuses a second).
  std::size_t column(const char* name) const { return in_.requireColumn(name); }

  // The id as one inert line: control bytes shown as '?'.
  static std::string shownId(std::string id) {
    for (char& c : id)
      if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) c = '?';
    return id;
  }

  CsvReader& in_;
  Eigen::Index dim_, maxFrame_;
  std::size_t timestamp_, id_;
  std::vector<std::size_t> box_;
  CsvRecord record_;
  bool pending_ = false;
  double t_ = 0;
  std::size_t rows_ = 0;
  std::unordered_map<std::string, std::size_t> seen_;
};

}  // namespace bboxpred
