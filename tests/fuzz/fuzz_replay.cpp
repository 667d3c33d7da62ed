// bboxpred fuzzing — the bytes as a detections CSV (bboxpred/detections_csv.hpp) read
// a frame at a time into a bboxpred::Tracker over a small random model, as `bboxpred
// replay` does.
//
// Input layout: 1 option byte, then the CSV text.
//   bits 0    2D boxes (x,y,w,h) and a 2D model, else 3D (x,y,z,w,h,d)
//   bits 1-2  capacity: 1, 2, 4 or 64 live tracks
//   bit 3     TrackOverflow::DropNew, else Refuse
//   bits 4-5  fps: 2.5, 30, 1e-3 or 1e6 Hz
//   bit 6     history of observe (4) observations, else 32
//   bit 7     maxGap 1e-9 s (every gap cuts), else the default
// tools/make_fuzz_corpus.py writes seeds in this layout (replay/).
//
// Beyond "only bboxpred::Error escapes", checked (abort on a mismatch): a frame's
// predictions are finite and number at most its rows, each predicted id is one of the
// frame's, and the live tracks stay within the capacity.

#include <bboxpred/detections_csv.hpp>
#include <bboxpred/tracker.hpp>

#include "fuzz_common.hpp"

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <map>
#include <memory>
#include <string>

namespace {

std::shared_ptr<const bboxpred::PVLSTM<float>> model(bool is2D) {
  static const auto make = [](bool two) {
    bboxpred::ModelConfig c;
    c.task = two ? bboxpred::Task::Box2DIntention : bboxpred::Task::Box3DAttribute;
    c.hiddenSize = 3;
    c.horizon = 3;
    c.observe = 4;
    return std::make_shared<const bboxpred::PVLSTM<float>>(bboxpred::PVLSTM<float>::random(c, 1));
  };
  static const auto m3 = make(false), m2 = make(true);
  return is2D ? m2 : m3;
}

void replay(std::uint8_t opt, const std::string& text) {
  const bool is2D = opt & 1;
  bboxpred::TrackerOptions o;
  o.capacity = std::array<Eigen::Index, 4>{1, 2, 4, 64}[(opt >> 1) & 3];
  o.overflow = opt & 8 ? bboxpred::TrackOverflow::DropNew : bboxpred::TrackOverflow::Refuse;
  o.fps = std::array<double, 4>{2.5, 30, 1e-3, 1e6}[(opt >> 4) & 3];
  o.history = opt & 64 ? 4 : 32;
  if (opt & 128) o.maxGap = 1e-9;
  bboxpred::Limits limits;
  limits.maxRecordBytes = 1 << 16;
  bboxpred::CsvReader in(text, "fuzz.csv", limits);
  bboxpred::Tracker<float> tracker(model(is2D), o);
  bboxpred::DetectionsReader<float> reader(in, is2D ? 4 : 6, o.capacity);
  bboxpred::DetectionFrame<float> frame;
  std::map<std::string, std::int64_t> numbers;
  std::vector<std::int64_t> ids;
  while (reader.next(frame)) {
    ids.clear();
    for (const auto& id : frame.ids) ids.push_back(numbers.emplace(id, std::int64_t(numbers.size())).first->second);
    try {
      const auto& f = tracker.update(frame.timestamp, ids, frame.boxes.leftCols(frame.size()));
      if (f.size() > frame.size() || !f.boxes().allFinite() || tracker.liveTracks() > tracker.capacity()) std::abort();
      for (Eigen::Index i = 0; i < f.size(); ++i)
        if (std::find(ids.begin(), ids.end(), f.id(i)) == ids.end()) std::abort();
    } catch (const bboxpred::Error& e) {
      bboxpred_fuzz::note("update", e);  // a refused frame: the stream goes on
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  try {
    replay(data[0], std::string(reinterpret_cast<const char*>(data) + 1, size - 1));
  } catch (const bboxpred::Error& e) {
    bboxpred_fuzz::note("replay", e);
  }
  return 0;
}
