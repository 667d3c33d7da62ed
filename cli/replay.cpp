// bboxpred replay: a tracker's detections CSV through bboxpred::Tracker, frame by
// frame, streamed: memory depends on the live tracks, not on the file's length.
#include "cli.hpp"

#include <bboxpred/detections_csv.hpp>
#include <bboxpred/tracker.hpp>
#include <bboxpred/tracks_csv.hpp>

#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <iostream>
#include <memory>
#include <sstream>
#include <unordered_map>

namespace bboxpred::cli {
namespace {

struct ReplayArgs {
  ModelOptions model;
  std::string detections, output, fps, maxGap, evictAfter;
  long capacity = 256, history = 256;
  bool capacityGiven = false, historyGiven = false;  // on the command line, not the defaults
  bool latency = false, json = false;
};

// Per-frame latencies in 1 % wide logarithmic bins from 10 ns: bounded memory for any
// number of frames, percentiles to 1 %.
class LatencyHistogram {
 public:
  void add(double seconds) {
    const double b = std::log(std::max(seconds, 1e-8) / 1e-8) / std::log(1.01);
    ++bins_[std::min(bins_.size() - 1, std::size_t(b))];
    max_ = std::max(max_, seconds);
    ++count_;
  }
  double percentile(double p) const {
    std::uint64_t seen = 0;
    const auto want = std::uint64_t(std::ceil(p * double(count_)));
    for (std::size_t b = 0; b < bins_.size(); ++b)
      if ((seen += bins_[b]) >= std::max<std::uint64_t>(want, 1)) return std::min(max_, 1e-8 * std::pow(1.01, double(b + 1)));
    return max_;
  }
  double max() const { return max_; }

 private:
  std::vector<std::uint64_t> bins_ = std::vector<std::uint64_t>(2400, 0);
  double max_ = 0;
  std::uint64_t count_ = 0;
};

// What replay counts, for the summary and --json.
struct ReplayStats {
  std::uint64_t rows = 0, frames = 0, predictions = 0, tracks = 0, maxActive = 0;
  double activeSum = 0, seconds = 0, firstTime = 0, lastTime = 0;
  LatencyHistogram latency;
};

double seconds(const std::string& v, const char* option) {
  try {
    return detail::parsePositive(v, option);
  } catch (const Error& e) {
    throw UsageError(e.what());
  }
}

TrackerOptions trackerOptions(const ReplayArgs& a) {
  TrackerOptions o;
  if (!a.fps.empty()) o.fps = seconds(a.fps, "--fps");
  if (!a.maxGap.empty()) o.maxGap = seconds(a.maxGap, "--max-gap");
  if (!a.evictAfter.empty()) o.evictAfter = seconds(a.evictAfter, "--evict-after");
  o.capacity = a.capacity;
  o.history = a.history;
  return o;
}

// The tracker's refusal `what` of its capacity or history (--max-tracks and --history
// here) as a UsageError naming the option behind it, both for the workspace's bound; a
// value the command line did not give is said to be the default.
UsageError trackerOptionError(const ReplayArgs& a, const std::string& what) {
  const auto option = [](const char* name, long v, bool given) {
    return std::string(name) + " " + std::to_string(v) + (given ? "" : " (the default)");
  };
  const std::string capacity = option("--max-tracks", a.capacity, a.capacityGiven);
  const std::string history = option("--history", a.history, a.historyGiven);
  if (what.rfind("Tracker: history", 0) == 0) return UsageError(history + ": " + what);
  if (what.find(" with history ") != std::string::npos) return UsageError(capacity + " with " + history + ": " + what);
  return UsageError(capacity + ": " + what);
}

// The command-line option behind a tracker's refusal, for its message.
std::string optionOf(const TrackError& e) {
  return e.reason().rfind("a new track beyond the capacity", 0) == 0 ? " (--max-tracks)" : "";
}

// Runs frames through the tracker, with the ids' text mapped to the tracker's numbers
// while their tracks live, and writes their predictions as CSV text.
template <typename Scalar>
class FrameRunner {
 public:
  FrameRunner(Tracker<Scalar>& tracker, const std::string& path) : tracker_(tracker), path_(path) {}

  const TrackerFrame<Scalar>& run(const DetectionFrame<Scalar>& d, std::string& text);

 private:
  std::int64_t intern(const std::string& id) {
    const auto [it, added] = numbers_.emplace(id, next_);
    if (added) names_.emplace(next_++, id);
    return it->second;
  }
  void forgetEvicted(const TrackerFrame<Scalar>& f);
  void append(std::string& text, const TrackerFrame<Scalar>& f, Eigen::Index i);

  Tracker<Scalar>& tracker_;
  const std::string& path_;
  std::vector<std::int64_t> ids_;
  std::unordered_map<std::string, std::int64_t> numbers_;
  std::unordered_map<std::int64_t, std::string> names_;
  std::int64_t next_ = 0;
  std::string cell_;
};

template <typename Scalar>
const TrackerFrame<Scalar>& FrameRunner<Scalar>::run(const DetectionFrame<Scalar>& d, std::string& text) {
  ids_.clear();
  for (const std::string& id : d.ids) ids_.push_back(intern(id));
  const TrackerFrame<Scalar>* f = nullptr;
  try {
    f = &tracker_.update(d.timestamp, ids_, d.boxes.leftCols(d.size()));
  } catch (const TrackError& e) {
    // The tracker knows the ids by the numbers given here: name the row and the id's text.
    const auto i = e.id() ? std::find(ids_.begin(), ids_.end(), *e.id()) - ids_.begin() : -1;
    if (i >= 0 && i < d.size())
      throw Error(path_ + ": row " + std::to_string(d.rows[std::size_t(i)]) + " (id " + cellText(d.ids[std::size_t(i)]) +
                  ", timestamp " + detail::shortest(d.timestamp) + "): " + e.reason() + optionOf(e));
    throw Error(path_ + ": rows " + std::to_string(d.rows.front()) + "-" + std::to_string(d.rows.back()) +
                " (the frame at timestamp " + detail::shortest(d.timestamp) + "): " + e.reason() + optionOf(e));
  }
  for (Eigen::Index i = 0; i < f->size(); ++i) append(text, *f, i);
  forgetEvicted(*f);
  return *f;
}

template <typename Scalar>
void FrameRunner<Scalar>::forgetEvicted(const TrackerFrame<Scalar>& f) {
  for (const std::int64_t gone : f.evicted()) {
    // An id evicted and seen again in this frame restarted under the same number.
    if (std::find(ids_.begin(), ids_.end(), gone) != ids_.end()) continue;
    numbers_.erase(names_.at(gone));
    names_.erase(gone);
  }
}

template <typename Scalar>
void FrameRunner<Scalar>::append(std::string& text, const TrackerFrame<Scalar>& f, Eigen::Index i) {
  const Eigen::Index H = f.horizon();
  appendPythonFloat(text, f.timestamp());
  text += ',';
  appendCsvField(text, names_.at(f.id(i)));
  const auto list = [&](const auto& m) {
    text += ',';
    cell_.clear();
    appendNestedList(cell_, m.middleCols(i * H, H));
    appendCsvField(text, cell_);
  };
  list(f.boxes());
  if (f.attributes().size()) list(f.attributes());
  if (f.crossing().size()) {
    list(f.crossing());
    text += ',';
    text += char('0' + f.intention(i));
  }
  if (f.std().size()) list(f.std());
  text += '\n';
}

// Reads the detections a frame at a time into the tracker, writing as it goes.
template <typename Scalar>
void replayRows(CsvReader& in, Tracker<Scalar>& tracker, AtomicFile& out, ReplayStats& s) {
  const ModelConfig& config = tracker.model().config();
  DetectionsReader<Scalar> reader(in, config.boxDim(), tracker.capacity(),
                                  std::string("the model's task ") + taskName(config.task));
  FrameRunner<Scalar> runner(tracker, in.path());
  DetectionFrame<Scalar> frame;
  std::string text;
  while (reader.next(frame)) {
    const auto start = std::chrono::steady_clock::now();
    const auto& f = runner.run(frame, text);
    s.latency.add(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    if (s.frames++ == 0) s.firstTime = frame.timestamp;
    s.lastTime = frame.timestamp;
    s.rows += std::uint64_t(frame.size());
    s.predictions += std::uint64_t(f.size());
    s.activeSum += double(tracker.liveTracks());
    s.maxActive = std::max(s.maxActive, std::uint64_t(tracker.liveTracks()));
    out.write(text);
    text.clear();
  }
}

nlohmann::json summary(const ReplayArgs& a, const ReplayStats& s, double fps) {
  nlohmann::json j = {{"rows", s.rows},
                      {"frames", s.frames},
                      {"predictions", s.predictions},
                      {"fps", fps},
                      {"seconds", s.seconds},
                      {"frames_per_second", s.seconds > 0 ? double(s.frames) / s.seconds : 0.0},
                      {"stream_seconds", s.lastTime - s.firstTime},
                      {"active_tracks_mean", s.frames ? s.activeSum / double(s.frames) : 0.0},
                      {"active_tracks_max", s.maxActive}};
  if (a.latency)
    j["latency_us"] = {{"p50", 1e6 * s.latency.percentile(0.5)},
                       {"p99", 1e6 * s.latency.percentile(0.99)},
                       {"max", 1e6 * s.latency.max()}};
  return j;
}

template <typename Scalar>
int replayAs(const ReplayArgs& a) {
  const Limits limits;
  const auto model = std::make_shared<const PVLSTM<Scalar>>(loadModel<Scalar>(a.model, a.model.load()));
  Tracker<Scalar> tracker = [&] {
    try {
      return Tracker<Scalar>(model, trackerOptions(a));
    } catch (const Error& e) {
      const std::string what = e.what();
      if (what.rfind("Tracker: capacity", 0) != 0 && what.rfind("Tracker: history", 0) != 0) throw;
      throw trackerOptionError(a, what);
    }
  }();
  CsvReader in(a.detections, limits);
  AtomicFile out(a.output, {a.detections, a.model.weights});
  const TemporaryGuard guard(out);
  const ModelConfig& config = model->config();
  // The file's calibrated uncertainty, when it covers the horizon: predicted_std.
  const bool withStd = model->uncertainty() && tracker.horizon() <= model->uncertainty()->steps();
  if (model->uncertainty() && !withStd)
    note("bboxpred replay: no predicted_std: the uncertainty of " + a.model.weights + " is fitted for " +
         std::to_string(model->uncertainty()->steps()) + " steps, the horizon is " + std::to_string(tracker.horizon()));
  out.write("timestamp,id," + tracks_csv::predictionColumns(config.attribute(), config.crossing(), withStd) + "\n");
  ReplayStats s;
  const auto start = std::chrono::steady_clock::now();
  replayRows(in, tracker, out, s);
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (s.rows == 0) throw Error(a.detections + ": no data rows, only a header");
  out.commit();
  const nlohmann::json j = summary(a, s, tracker.fps());
  if (a.json) std::cout << j.dump(2) << "\n";
  {
    std::ostringstream line;
    line << "bboxpred replay: " << s.rows << " detections, " << s.frames << " frames, " << s.predictions
         << " predictions at " << tracker.fps() << " fps (horizon " << tracker.horizon() << "), " << describeWeights(*model)
         << " -> " << a.output;
    note(line.str());
  }
  if (a.latency && !a.json)
    std::cerr << "latency per frame: p50 " << fixed(j["latency_us"]["p50"], 1) << " us, p99 "
              << fixed(j["latency_us"]["p99"], 1) << " us, max " << fixed(j["latency_us"]["max"], 1)
              << " us; active tracks per frame: mean " << fixed(j["active_tracks_mean"], 1) << ", max " << s.maxActive
              << "\n";
  return 0;
}

}  // namespace

Command addReplay(CLI::App& top) {
  const auto a = std::make_shared<ReplayArgs>();
  CLI::App* app = addCommand(
      top, "replay", "predictions from a tracker's detections, frame by frame",
      "Reads a detections CSV (columns timestamp, seconds, and id, and the box columns x,y,z,w,h,d in 3D or x,y,w,h "
      "in 2D; other columns are ignored; the rows of a frame share a timestamp, and timestamps never decrease) "
      "through bboxpred::Tracker: each id's history is resampled to the model's time base (--fps, else the file's "
      "'fps'), and every id with a complete history is predicted. Writes timestamp, id, predicted_bounding_box (and "
      "predicted_attribute, or predicted_crossing and predicted_intention) per predicted (frame, id); the future "
      "boxes are at timestamp + k / fps, k = 1 .. horizon. docs/streaming.md has the rule.");
  a->model.declare(*app, true);
  addText(*app, "--detections", a->detections, "detections CSV")->required();
  addText(*app, "--output", a->output, "output CSV (written whole or not at all; never an input)")->required();
  addText(*app, "--fps", a->fps, "the model's time base, Hz, overriding the file's 'fps' metadata", "F");
  addText(*app, "--max-gap", a->maxGap, "seconds: observations farther apart cut a track (default 2 / fps)", "S");
  addText(*app, "--evict-after", a->evictAfter,
          "seconds unseen before a track is dropped (default (observe - 1) / fps + max-gap)", "S");
  const Limits limits;
  addCount(*app, "--max-tracks", a->capacity, "live tracks at most; a new track beyond is an error",
           long(limits.maxTracks), "Limits::maxTracks")
      ->capture_default_str();
  addCount(*app, "--history", a->history, "observations kept per track", long(limits.maxSteps), "Limits::maxSteps")
      ->capture_default_str();
  app->add_flag("--latency", a->latency, "print the per-frame latency percentiles and the active tracks per frame");
  app->add_flag("--json", a->json, "print the summary as JSON on standard output");
  return {app, [a, app] {
            a->capacityGiven = app->count("--max-tracks") > 0;
            a->historyGiven = app->count("--history") > 0;
            return a->model.useDouble ? replayAs<double>(*a) : replayAs<float>(*a);
          }};
}

}  // namespace bboxpred::cli
