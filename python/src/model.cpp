// bboxpred._core's models: PVLSTM (load, predict, workspaces, the self-test), Tracker
// (a tracker's stream of boxes) and the baselines zero_velocity() and
// constant_velocity(). No model code of its own: it checks and converts the arrays
// (conversions.hpp) and calls the library with the GIL released.
#include "conversions.hpp"

#include <bboxpred/baselines.hpp>
#include <bboxpred/metrics.hpp>  // detail::numberText, the metrics' words for a number
#include <bboxpred/pvlstm.hpp>
#include <bboxpred/tracker.hpp>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <type_traits>
#include <unordered_map>
#include <utility>
#include <vector>

using bboxpred::Error;
using namespace bboxpred::python;

namespace {

// ---- baselines ----------------------------------------------------------------------

/// checkFitsFloat of obs [N, T, D], naming the pedestrian and step.
void checkObservedFitsFloat(const py::array& obs, const std::string& what) {
  const py::ssize_t t = obs.shape(1), dim = obs.shape(2);
  checkFitsFloat(obs, what, [&](py::ssize_t i) {
    return "pedestrian " + std::to_string(i / dim / t) + ", step " + std::to_string(i / dim % t) + " (0-based)";
  });
}

template <typename S>
CArray<S> observedAs(const py::array& obs) {
  CArray<S> c = contiguous<S>(obs, "obs");
  const S* d = c.data();
  const py::ssize_t t = obs.shape(1), dim = obs.shape(2);
  for (py::ssize_t i = 0; i < c.size(); ++i)
    if (!std::isfinite(d[i]))
      throw Error("obs: non-finite value for pedestrian " + std::to_string(i / dim / t) + ", step " +
                  std::to_string(i / dim % t) + " (0-based)");
  return c;
}

py::array checkedObserved(const py::object& obs) {
  const py::array a = numeric(obs, "obs");
  checkTracks(a, "obs");
  return a;
}

template <typename S, typename Predictor>
py::array runBaseline(const py::array& obs, py::ssize_t horizon, const Predictor& p, const char* who) {
  bboxpred::detail::checkLimit(std::string(who) + ": horizon", horizon, bboxpred::Limits().maxSteps, "maxSteps");
  const CArray<S> in = observedAs<S>(obs);
  const py::ssize_t n = obs.shape(0), t = obs.shape(1), dim = obs.shape(2);
  py::array_t<S> out = allocate<S>({n, horizon, dim}, who);
  {
    py::gil_scoped_release release;
    MutMap<S> o(out.mutable_data(), static_cast<Eigen::Index>(dim), static_cast<Eigen::Index>(n * horizon));
    p.predict(mapBatch(in), static_cast<Eigen::Index>(t), static_cast<Eigen::Index>(horizon), o);
  }
  return std::move(out);
}

py::array zeroVelocity(const py::object& obs, py::ssize_t horizon, bool clamp) {
  const py::array a = checkedObserved(obs);
  if (isFloat32(a)) {
    bboxpred::ZeroVelocity<float>::Options o;
    o.clampXY = clamp;
    return runBaseline<float>(a, horizon, bboxpred::ZeroVelocity<float>(o), "zero_velocity");
  }
  bboxpred::ZeroVelocity<double>::Options o;
  o.clampXY = clamp;
  return runBaseline<double>(a, horizon, bboxpred::ZeroVelocity<double>(o), "zero_velocity");
}

template <typename S>
py::array constantVelocityAs(const py::array& a, py::ssize_t horizon, py::ssize_t window, bool extrapolateSize,
                             bool clamp) {
  typename bboxpred::ConstantVelocity<S>::Options o;
  o.window = static_cast<Eigen::Index>(window);
  o.extrapolateSize = extrapolateSize;
  o.clampXY = clamp;
  return runBaseline<S>(a, horizon, bboxpred::ConstantVelocity<S>(o), "constant_velocity");
}

py::array constantVelocity(const py::object& obs, py::ssize_t horizon, py::ssize_t window, bool extrapolateSize,
                           bool clamp) {
  const py::array a = checkedObserved(obs);
  return isFloat32(a) ? constantVelocityAs<float>(a, horizon, window, extrapolateSize, clamp)
                      : constantVelocityAs<double>(a, horizon, window, extrapolateSize, clamp);
}

// ---- the model ----------------------------------------------------------------------

template <typename S>
struct Slot {
  typename bboxpred::PVLSTM<S>::Workspace ws;
  bboxpred::Prediction<S> out;
};

/// A workspace made by PVLSTM.make_workspace: one thread at a time may predict with it.
struct Workspace {
  // The model it was made by, kept alive by it: a freed model's address cannot be
  // reused by another while a workspace of it remains.
  std::shared_ptr<const void> owner;
  std::unique_ptr<Slot<float>> f;
  std::unique_ptr<Slot<double>> d;
  std::mutex busy;
  py::ssize_t capacity = 0;
  int threads = 1;
};
class Model {
 public:
  static Model load(const py::object& path, std::optional<std::string> task, std::optional<py::ssize_t> horizon,
                    std::optional<std::string> decoder, bool bf16, int threads, const py::object& dtype,
                    std::optional<bool> clamp, std::optional<std::string> inputFrame, std::optional<std::string> kernel,
                    bool verifySelfTest, std::optional<double> hardtanhLimit,
                    std::optional<std::pair<double, double>> imageSize, bool int8) {
    const std::string p = pathBytes(path, "PVLSTM.load: path");
    const py::dtype dt = py::dtype::from_args(dtype);
    if (dt.kind() != 'f' || (dt.itemsize() != 4 && dt.itemsize() != 8))
      throw py::type_error("PVLSTM.load: dtype must be float32 or float64, got " + py::str(static_cast<const py::object&>(dt)).cast<std::string>());
    if (threads != 1 && threads != 2) throw Error("PVLSTM.load: threads = " + std::to_string(threads) + ": 1 or 2");
    if ((int8 || bf16) && dt.itemsize() == 8)
      throw Error(std::string("PVLSTM.load: ") + (int8 ? "int8" : "bf16") + "=True needs dtype float32 (" +
                  (int8 ? "int8" : "BF16") + " weights are for float models), got float64");
    bboxpred::LoadOptions o;
    if (task) o.task = bboxpred::parseTask(*task, "task");
    if (horizon) o.horizon = static_cast<Eigen::Index>(*horizon);
    if (decoder) o.decoder = bboxpred::parseDecoder(*decoder, "decoder");
    if (inputFrame) o.inputFrame = bboxpred::parseInputFrame(*inputFrame, "input_frame");
    if (kernel) o.kernel = bboxpred::kernelFromName(*kernel, "kernel");
    o.clamp = clamp;
    o.hardtanhLimit = hardtanhLimit;
    if (imageSize) o.imageSize = bboxpred::ImageSize{imageSize->first, imageSize->second};
    o.weights = bboxpred::weightsFormOf(bf16, int8, "PVLSTM.load: bf16= and int8=");
    o.verifySelfTest = verifySelfTest;
    Model m;
    m.threads_ = threads;
    m.path_ = p;
    py::gil_scoped_release release;
    if (dt.itemsize() == 4) m.f_ = std::make_shared<const bboxpred::PVLSTM<float>>(bboxpred::PVLSTM<float>::load(p, o));
    else m.d_ = std::make_shared<const bboxpred::PVLSTM<double>>(bboxpred::PVLSTM<double>::load(p, o));
    return m;
  }

  const bboxpred::ModelConfig& cfg() const { return f_ ? f_->config() : d_->config(); }

  py::dict config() const {
    const auto& c = cfg();
    py::dict d;
    d["task"] = bboxpred::taskName(c.task);
    d["attribute"] = c.attribute();
    d["crossing"] = c.crossing();
    d["box_dim"] = c.boxDim();
    if (c.crossing()) {
      d["hardtanh_limit"] = c.hardtanhLimit;
      d["image_size"] = py::make_tuple(c.imageSize.width, c.imageSize.height);
    }
    d["hidden_size"] = c.hiddenSize;
    d["observe"] = c.observe;
    d["horizon"] = c.horizon;
    d["decoder"] = bboxpred::decoderName(c.decoder);
    d["clamp"] = c.clamp;
    d["input_frame"] = bboxpred::inputFrameName(c.inputFrame);
    d["fps"] = c.fps > 0 ? py::object(py::float_(c.fps)) : py::none();
    const auto& u = f_ ? f_->uncertainty() : d_->uncertainty();
    d["uncertainty"] = u ? py::object(py::dict(py::arg("distribution") = u->distribution, py::arg("steps") = u->steps()))
                         : py::object(py::none());
    d["position_encoder"] = c.positionEncoder;
    d["bf16_weights"] = c.weights == bboxpred::WeightsForm::Bf16;
    d["int8_weights"] = c.weights == bboxpred::WeightsForm::Int8;
    d["int8_products"] = c.weights == bboxpred::WeightsForm::Int8 && f_->kernel().int8Products;
    d["kernel"] = kernelName();
    d["dtype"] = f_ ? "float32" : "float64";
    d["threads"] = threads_;
    d["path"] = pathText(path_);
    return d;
  }

  std::string kernelName() const { return f_ ? f_->kernel().name : d_->kernel().name; }
  const std::shared_ptr<const bboxpred::PVLSTM<float>>& floatModel() const { return f_; }
  const std::shared_ptr<const bboxpred::PVLSTM<double>>& doubleModel() const { return d_; }

  py::object selfTest() const {
    const auto& st = f_ ? f_->selfTest() : d_->selfTest();
    if (!st) return py::none();
    py::dict d;
    d["observe"] = st->observe;
    d["horizon"] = st->horizon;
    d["count"] = st->count;
    d["observed"] = tracksOut(st->observed, st->observe);
    d["predicted"] = tracksOut(st->predicted, st->horizon);
    d["attributes"] = st->attributes.size() ? py::object(tracksOut(st->attributes, st->horizon)) : py::none();
    d["crossing"] = st->crossing.size() ? py::object(tracksOut(st->crossing, st->horizon)) : py::none();
    d["f32_error"] = st->f32Error;
    d["f32_attr_error"] = st->f32AttrError;
    d["f32_crossing_error"] = st->f32CrossingError;
    return std::move(d);
  }

  py::dict checkSelfTest() const {
    bboxpred::SelfTestResult r;
    {
      py::gil_scoped_release release;
      r = f_ ? f_->checkSelfTest() : d_->checkSelfTest();
    }
    py::dict d;
    d["box_error"] = r.boxError;
    d["attribute_error"] = r.attributeError;
    d["box_tolerance"] = r.boxTolerance;
    d["attribute_tolerance"] = r.attributeTolerance;
    d["passed"] = r.passed();
    return d;
  }

  std::shared_ptr<Workspace> makeWorkspace(py::ssize_t capacity, std::optional<int> threads) const {
    auto w = std::make_shared<Workspace>();
    w->owner = owner();
    w->capacity = capacity;
    w->threads = threads.value_or(threads_);
    if (w->threads != 1 && w->threads != 2) throw Error("make_workspace: threads = " + std::to_string(w->threads) + ": 1 or 2");
    py::gil_scoped_release release;
    if (f_) w->f = std::make_unique<Slot<float>>(Slot<float>{f_->makeWorkspace(capacity, w->threads), {}});
    else w->d = std::make_unique<Slot<double>>(Slot<double>{d_->makeWorkspace(capacity, w->threads), {}});
    return w;
  }

  py::tuple predict(const py::object& obs, std::optional<py::ssize_t> horizon, const py::object& workspace, bool withStd) {
    std::shared_ptr<Workspace> ws;
    if (!workspace.is_none()) {
      if (!py::isinstance<Workspace>(workspace)) throw py::type_error("PVLSTM.predict: workspace must be a bboxpred.Workspace");
      held<Workspace>(workspace);
      ws = workspace.cast<std::shared_ptr<Workspace>>();
    }
    return f_ ? predictAs<float>(*f_, obs, horizon, ws, withStd) : predictAs<double>(*d_, obs, horizon, ws, withStd);
  }

  py::str repr() const {
    const auto& c = cfg();
    const std::string rest = std::string(bboxpred::taskName(c.task)) + ", H " + std::to_string(c.hiddenSize) +
                             ", horizon " + std::to_string(c.horizon) + ", " + (f_ ? "float32" : "float64") +
                             ", kernel " + kernelName();
    return py::str("<bboxpred.PVLSTM {}: {}>").format(pathText(path_), rest);
  }

 private:
  std::shared_ptr<const void> owner() const {
    return f_ ? std::shared_ptr<const void>(f_) : std::shared_ptr<const void>(d_);
  }

  template <typename S>
  static Slot<S>& slotOf(Workspace& w) {
    if constexpr (std::is_same<S, float>::value) return *w.f;
    else return *w.d;
  }

  /// predict()'s checks of the horizon h, the observed length t (of n tracks) and with_std.
  template <typename S>
  static void checkLengths(const bboxpred::PVLSTM<S>& model, py::ssize_t n, py::ssize_t t, py::ssize_t h, bool withStd) {
    bboxpred::detail::checkLimit("PVLSTM.predict: horizon", h, model.limits().maxSteps, "maxSteps");
    if (withStd && !model.uncertainty())
      throw Error("PVLSTM.predict: with_std=True, but the model's file has no 'uncertainty' metadata "
                  "(tools/calibrate_uncertainty.py adds it)");
    if (withStd && h > model.uncertainty()->steps())
      throw Error("PVLSTM.predict: with_std=True for " + std::to_string(h) + " steps, but the file's uncertainty is "
                  "fitted for " + std::to_string(model.uncertainty()->steps()));
    bboxpred::detail::checkLimit("PVLSTM.predict: observed length", t, model.limits().maxSteps, "maxSteps");
    // As the command line: another length than the training's runs, with a warning.
    const auto trained = model.config().observe;
    if (trained && t != trained && n > 0) {
      const std::string w = "PVLSTM.predict: " + std::to_string(t) + " observed boxes, but the model was trained on " +
                            std::to_string(trained) + " (metadata 'observe'): it runs, but its accuracy there is unmeasured";
      if (PyErr_WarnEx(PyExc_UserWarning, w.c_str(), 1) != 0) throw py::error_already_set();
    }
  }

  template <typename S>
  py::tuple predictAs(const bboxpred::PVLSTM<S>& model, const py::object& obs, std::optional<py::ssize_t> horizon,
                      const std::shared_ptr<Workspace>& given, bool withStd) {
    const py::array a = numeric(obs, "obs");
    const py::ssize_t dim = model.config().boxDim();
    checkTracks(a, "obs (" + std::string(bboxpred::taskName(model.config().task)) + ")", dim);
    const py::ssize_t n = a.shape(0), t = a.shape(1);
    const py::ssize_t h = horizon ? *horizon : model.config().horizon;
    checkLengths(model, n, t, h, withStd);
    if (given && given->owner.get() != owner().get())
      throw Error("PVLSTM.predict: the workspace was made by another model");
    if constexpr (std::is_same<S, float>::value) checkObservedFitsFloat(a, "obs");
    const CArray<S> in = contiguous<S>(a, "obs");
    // The second output: the attribute task's 3 probabilities, or the 2D task's 2
    // crossing probabilities, per step.
    const bool attr = model.config().attribute(), cross = model.config().crossing();
    const py::ssize_t classes = attr ? 3 : 2;
    py::array_t<S> boxes = allocate<S>({n, h, dim}, "PVLSTM.predict");
    py::array_t<S> attrs = allocate<S>({attr || cross ? n : 0, h, classes}, "PVLSTM.predict");
    py::array_t<S> sd = allocate<S>({withStd ? n : 0, h, dim}, "PVLSTM.predict");
    // A workspace of the caller's (locked for the call), or one of the pool's.
    std::shared_ptr<Workspace> ws = given;
    std::unique_lock<std::mutex> lock;
    if (ws) {
      lock = std::unique_lock<std::mutex>(ws->busy, std::try_to_lock);
      if (!lock.owns_lock()) throw Error("PVLSTM.predict: the workspace is in use by another thread");
    } else {
      std::lock_guard<std::mutex> g(pool_->mutex);
      if (!pool_->free.empty()) {
        ws = std::move(pool_->free.back());
        pool_->free.pop_back();
      }
    }
    if (!ws) ws = makeWorkspace(64, std::nullopt);
    struct Return {  // the pool's workspace goes back even when predict throws
      Pool& pool;
      std::shared_ptr<Workspace>& w;
      bool pooled;
      ~Return() {
        if (!pooled) return;
        std::lock_guard<std::mutex> g(pool.mutex);
        pool.free.push_back(std::move(w));
      }
    } back{*pool_, ws, !given};
    Slot<S>& slot = slotOf<S>(*ws);
    {
      py::gil_scoped_release release;
      model.predict(mapBatch(in), static_cast<Eigen::Index>(t), static_cast<Eigen::Index>(h), slot.ws, slot.out);
      if (slot.out.boxes.size())
        std::memcpy(boxes.mutable_data(), slot.out.boxes.data(), sizeof(S) * static_cast<std::size_t>(slot.out.boxes.size()));
      const auto& probs = attr ? slot.out.attributes : slot.out.crossing;
      if ((attr || cross) && probs.size())
        std::memcpy(attrs.mutable_data(), probs.data(), sizeof(S) * static_cast<std::size_t>(probs.size()));
      if (withStd && slot.out.std.size())
        std::memcpy(sd.mutable_data(), slot.out.std.data(), sizeof(S) * static_cast<std::size_t>(slot.out.std.size()));
    }
    // Finite inputs near the scalar's range (or hostile weights) can overflow inside the
    // network: an error naming the pedestrian, as the command line's, never inf or NaN.
    const auto& probs = attr ? slot.out.attributes : slot.out.crossing;
    for (py::ssize_t j = 0; j < n; ++j)
      if (!slot.out.boxes.middleCols(j * h, h).allFinite() || ((attr || cross) && !probs.middleCols(j * h, h).allFinite()))
        throw Error("PVLSTM.predict: pedestrian " + std::to_string(j) +
                    ": the prediction overflows (non-finite); the input's values are too large for the model");
    const py::object second = attr || cross ? py::object(attrs) : py::none();
    return withStd ? py::make_tuple(boxes, second, sd) : py::make_tuple(boxes, second);
  }

  std::shared_ptr<const bboxpred::PVLSTM<float>> f_;
  std::shared_ptr<const bboxpred::PVLSTM<double>> d_;
  int threads_ = 1;
  std::string path_;  // its bytes
  struct Pool {  // the workspaces of calls without one, reused
    std::mutex mutex;
    std::vector<std::shared_ptr<Workspace>> free;
  };
  std::shared_ptr<Pool> pool_ = std::make_shared<Pool>();
};

// ---- the tracker ----------------------------------------------------------------------

/// bboxpred.Tracker: a bboxpred::Tracker over a loaded model, with any hashable Python
/// ids mapped to the tracker's integers while their tracks live.
class PyTracker {
 public:
  PyTracker(Live<Model> model, std::optional<double> maxGap, std::optional<double> evictAfter, std::optional<double> fps,
            py::ssize_t capacity, py::ssize_t history) {
    // Refused here by their Python names (the library names its C++ fields).
    const auto positive = [](const std::optional<double>& v, const char* name) {
      if (v && !(std::isfinite(*v) && *v > 0 && std::isfinite(1 / *v)))
        throw Error(std::string("Tracker: ") + name + " = " + bboxpred::detail::shortest(*v) + ": must be finite and > 0");
    };
    positive(maxGap, "max_gap");
    positive(evictAfter, "evict_after");
    positive(fps, "fps");
    if (capacity < 1) throw Error("Tracker: capacity = " + std::to_string(capacity) + ": must be >= 1");
    if (history < 1) throw Error("Tracker: history = " + std::to_string(history) + ": must be >= 1");
    bboxpred::TrackerOptions o;
    o.maxGap = maxGap;
    o.evictAfter = evictAfter;
    o.fps = fps;
    o.capacity = capacity;
    o.history = history;
    if (model->floatModel()) f_ = std::make_unique<bboxpred::Tracker<float>>(model->floatModel(), o);
    else d_ = std::make_unique<bboxpred::Tracker<double>>(model->doubleModel(), o);
  }

  py::tuple update(double t, const py::object& ids, const py::object& boxes, bool withStd) {
    std::unique_lock<std::mutex> lock(busy_, std::try_to_lock);
    if (!lock.owns_lock()) throw Error("Tracker.update: the tracker is in use by another thread");
    if (withStd && !(f_ ? f_->model().uncertainty().has_value() : d_->model().uncertainty().has_value()))
      throw Error("Tracker.update: with_std=True, but the model's file has no 'uncertainty' metadata "
                  "(tools/calibrate_uncertainty.py adds it)");
    py::tuple out = f_ ? updateAs<float>(*f_, t, ids, boxes) : updateAs<double>(*d_, t, ids, boxes);
    if (!withStd) return out;
    return f_ ? withStdOf(*f_, out) : withStdOf(*d_, out);
  }

  py::list evicted() const { return evicted_; }
  double fps() const { return f_ ? f_->fps() : d_->fps(); }
  double maxGap() const { return f_ ? f_->maxGap() : d_->maxGap(); }
  double evictAfter() const { return f_ ? f_->evictAfter() : d_->evictAfter(); }
  py::ssize_t liveTracks() {
    std::unique_lock<std::mutex> lock(busy_, std::try_to_lock);  // an update runs without the GIL
    if (!lock.owns_lock()) throw Error("Tracker.live_tracks: the tracker is in use by another thread");
    return f_ ? f_->liveTracks() : d_->liveTracks();
  }

 private:
  template <typename S>
  py::tuple updateAs(bboxpred::Tracker<S>& tracker, double t, const py::object& ids, const py::object& boxes) {
    if (py::isinstance<py::str>(ids) || py::isinstance<py::bytes>(ids) || !py::isinstance<py::sequence>(ids))
      throw py::type_error("Tracker.update: ids must be a sequence of ids (a list), not " +
                           py::str(py::type::of(ids).attr("__name__")).cast<std::string>());
    const py::list idList(ids);
    const py::ssize_t n = py::ssize_t(idList.size()), dim = tracker.model().config().boxDim();
    const py::array a = numeric(boxes, "boxes");
    if (a.ndim() != 2 || a.shape(0) != n || a.shape(1) != dim)
      throw Error("Tracker.update: boxes has shape " + shapeString(a) + ", expected [" + std::to_string(n) + ", " +
                  std::to_string(dim) + "] (one box per id)");
    // As PVLSTM.predict: checked before numpy's cast to float32 could warn and make it inf.
    if constexpr (std::is_same<S, float>::value)
      checkFitsFloat(a, "Tracker.update: boxes", [&](py::ssize_t i) {
        return "id " + py::repr(idList[std::size_t(i / dim)]).cast<std::string>() + " (box " +
               std::to_string(i / dim) + ", coordinate " + std::to_string(i % dim) + ")";
      });
    const CArray<S> in = contiguous<S>(a, "Tracker.update: boxes");
    std::vector<std::int64_t> numbers(static_cast<std::size_t>(n));
    py::list added;
    try {
      for (py::ssize_t i = 0; i < n; ++i) numbers[std::size_t(i)] = intern(idList[std::size_t(i)], added);
    } catch (py::error_already_set& e) {  // an unhashable id: nothing of this frame stays
      for (const auto& k : added) forget(numbers_[k].cast<std::int64_t>());
      if (e.matches(PyExc_TypeError)) throw py::type_error("Tracker.update: ids: " + std::string(py::str(e.value())));
      throw;
    }
    const bboxpred::TrackerFrame<S>* f = nullptr;
    try {
      py::gil_scoped_release release;
      f = &tracker.update(t, numbers, Eigen::Map<const bboxpred::TrackBatch<S>>(in.data(), dim, n));
    } catch (const bboxpred::TrackError& e) {
      const auto name = e.id() ? names_.find(*e.id()) : names_.end();
      const std::string who = name != names_.end() ? "id " + py::repr(name->second).cast<std::string>() + " at " : "";
      // An overflow kept the frame's observations: its ids stay known, its evictions happen.
      if (e.observed()) settleEvictions(tracker.frame(), numbers);
      else for (const auto& k : added) forget(numbers_[k].cast<std::int64_t>());
      throw Error("Tracker.update: " + who + "timestamp " + bboxpred::detail::shortest(t) + ": " + e.reason());
    }
    settleEvictions(*f, numbers);
    const auto& c = tracker.model().config();
    return output(*f, c.attribute() ? 3 : c.crossing() ? 2 : 0);
  }

  // update()'s tuple with the frame's std [m, H, D] after the probabilities.
  template <typename S>
  py::tuple withStdOf(const bboxpred::Tracker<S>& tracker, const py::tuple& out) {
    const auto& f = tracker.frame();
    const py::ssize_t n = f.size(), h = f.horizon(), dim = f.boxes().rows();
    if (n && f.std().cols() == 0)
      throw Error("Tracker.update: with_std=True, but the model's uncertainty is fitted for fewer steps than the "
                  "horizon " + std::to_string(h));
    py::array_t<S> sd = allocate<S>({n, h, dim}, "Tracker.update");
    if (n) std::memcpy(sd.mutable_data(), f.std().data(), sizeof(S) * std::size_t(n * h * dim));
    return py::make_tuple(out[0], out[1], out[2], sd, out[3]);
  }

  template <typename S>
  void settleEvictions(const bboxpred::TrackerFrame<S>& f, const std::vector<std::int64_t>& numbers) {
    evicted_ = py::list();
    for (const std::int64_t gone : f.evicted()) {
      evicted_.append(names_.at(gone));
      // An id evicted and seen again in this frame restarted under the same number.
      if (std::find(numbers.begin(), numbers.end(), gone) == numbers.end()) forget(gone);
    }
  }

  std::int64_t intern(const py::handle& id, py::list& added) {
    if (numbers_.contains(id)) return numbers_[id].cast<std::int64_t>();
    const std::int64_t k = next_++;
    numbers_[id] = k;
    names_.emplace(k, py::reinterpret_borrow<py::object>(id));
    added.append(id);
    return k;
  }

  void forget(std::int64_t k) {
    const auto it = names_.find(k);
    if (it == names_.end()) return;
    PyDict_DelItem(numbers_.ptr(), it->second.ptr());
    names_.erase(it);
  }

  template <typename S>
  py::tuple output(const bboxpred::TrackerFrame<S>& f, py::ssize_t classes) {
    const py::ssize_t n = f.size(), h = f.horizon(), dim = f.boxes().rows();
    py::list outIds;
    for (py::ssize_t i = 0; i < n; ++i) outIds.append(names_.at(f.id(i)));
    py::array_t<S> boxes = allocate<S>({n, h, dim}, "Tracker.update");
    if (n) std::memcpy(boxes.mutable_data(), f.boxes().data(), sizeof(S) * std::size_t(n * h * dim));
    py::object probs = py::none();
    if (classes) {
      const auto p = classes == 3 ? f.attributes() : f.crossing();
      py::array_t<S> a = allocate<S>({n, h, classes}, "Tracker.update");
      if (n) std::memcpy(a.mutable_data(), p.data(), sizeof(S) * std::size_t(p.size()));
      probs = a;
    }
    py::array_t<double> times({h});
    for (py::ssize_t k = 0; k < h; ++k) times.mutable_at(k) = f.futureTimestamp(k);
    return py::make_tuple(outIds, boxes, probs, times);
  }

  std::unique_ptr<bboxpred::Tracker<float>> f_;
  std::unique_ptr<bboxpred::Tracker<double>> d_;
  std::mutex busy_;
  py::dict numbers_;  // Python id -> the tracker's number
  std::unordered_map<std::int64_t, py::object> names_;
  std::int64_t next_ = 0;
  py::list evicted_;
};

// ---- the bindings ------------------------------------------------------------------

void bindBaselines(py::module_& m) {
  m.def("zero_velocity", &zeroVelocity, py::arg("obs"), py::arg("horizon"), py::arg("clamp") = false,
        "Zero-Vel: every future box [N, horizon, D] is the last observed box of obs [N, T_obs, D], D = 6 (3D) or "
        "4 (2D). clamp: centres clamped as the model does (3D x, y to [-100, 100] m; 2D to the 1920 x 1080 image).");
  m.def("constant_velocity", &constantVelocity, py::arg("obs"), py::arg("horizon"), py::arg("window") = 1,
        py::arg("extrapolate_size") = false, py::arg("clamp") = false,
        "Constant velocity: centres move on with the mean of the last `window` velocities of obs [N, T_obs, D] "
        "(D = 6 or 4, T_obs > window); sizes kept unless extrapolate_size. Returns [N, horizon, D].");
}

void bindModel(py::module_& m) {
  py::class_<Workspace, std::shared_ptr<Workspace>>(m, "Workspace",
                                                    "Scratch memory of one PVLSTM for `capacity` pedestrians at a "
                                                    "time (PVLSTM.make_workspace); one thread at a time.")
      .def_property_readonly("capacity", [](Live<Workspace> w) { return w->capacity; })
      .def_property_readonly("threads", [](Live<Workspace> w) { return w->threads; });

  py::class_<Model>(m, "PVLSTM", "A loaded PV-LSTM (immutable; threads may predict at once).")
      .def_static("load", &Model::load, py::arg("path"), py::arg("task") = py::none(), py::arg("horizon") = py::none(),
                  py::arg("decoder") = py::none(), py::arg("bf16") = false, py::arg("threads") = 1,
                  py::kw_only(), py::arg("dtype") = "float32", py::arg("clamp") = py::none(),
                  py::arg("input_frame") = py::none(), py::arg("kernel") = py::none(),
                  py::arg("verify_self_test") = true, py::arg("hardtanh_limit") = py::none(),
                  py::arg("image_size") = py::none(), py::arg("int8") = false,
                  R"(Loads a bboxpred weights file (safetensors) and checks its self-test.
path: str, bytes or os.PathLike (a name that is not UTF-8 as os.listdir gives it);
task: '3D_bounding_box', '3D_bounding_box-attribute' or '2D_bounding_box-intention' (a
4-wide file is the 2D task); horizon: default T_pred;
decoder: 'last_velocity' or 'feedback'; bf16: BF16 LSTM weights (float32 only);
int8: int8 recurrent LSTM weights and hidden states quantized per step (float32 only,
not with bf16; AVX512-VNNI products where the CPU has them);
threads: 1, or 2 for a helper thread per workspace; dtype: float32 or float64 (the
model's scalar type); clamp, input_frame ('absolute', 'last_observed'), kernel
('automatic', 'baseline', 'avx2', 'avx512', 'avx512bf16'), and for the 2D task
hardtanh_limit (px per frame) and image_size ((width, height), px) override the file.)")
      .def_property_readonly("config", live(&Model::config), "The configuration, as a dict.")
      .def_property_readonly("kernel", live(&Model::kernelName), "The LSTM kernel the model runs.")
      .def_property_readonly("self_test", live(&Model::selfTest),
                             "The file's self-test (observed [n, T_obs, D], predicted [n, T_pred, D], attributes, "
                             "crossing, f32 errors), or None.")
      .def("check_self_test", live(&Model::checkSelfTest), "Runs the self-test: box_error, attribute_error, tolerances, passed.")
      .def("make_workspace", live(&Model::makeWorkspace), py::arg("capacity") = 64, py::arg("threads") = py::none(),
           "A workspace for `capacity` pedestrians at a time (larger batches run in chunks); threads: 1 or 2 "
           "(None: the model's).")
      .def("predict", live(&Model::predict), py::arg("obs"), py::arg("horizon") = py::none(),
           py::arg("workspace") = py::none(), py::kw_only(), py::arg("with_std") = false,
           R"(Future boxes of observed tracks obs [N, T_obs, D] (T_obs >= 2; D = 6, metres, or 4,
pixels, config['box_dim']): returns (boxes [N, T_pred, D], probabilities), in the
model's dtype; probabilities are the attribute task's [N, T_pred, 3], the 2D task's
crossing [N, T_pred, 2] (not crossing, crossing), or None.
horizon: T_pred (None: config['horizon']). Releases the GIL; without a workspace it
takes one of the model's (one per concurrent caller, reused).
with_std: also return std [N, T_pred, D], the standard deviation of each coordinate
from the file's calibrated 'uncertainty' (config['uncertainty']); bboxpred.Error for a
file without it or a horizon beyond its fitted steps.)")
      .def("__repr__", live(&Model::repr));
}

void bindTracker(py::module_& m) {
  py::class_<PyTracker>(m, "Tracker",
                        "Predictions from a tracker's stream: each id's observations resampled to the model's time "
                        "base, every complete track of a frame in one model call (docs/streaming.md). One thread "
                        "at a time; any number of Trackers may share a model.")
      .def(py::init<Live<Model>, std::optional<double>, std::optional<double>, std::optional<double>, py::ssize_t,
                    py::ssize_t>(),
           py::arg("model"), py::arg("max_gap") = py::none(), py::arg("evict_after") = py::none(), py::kw_only(),
           py::arg("fps") = py::none(), py::arg("capacity") = 256, py::arg("history") = 256,
           R"(model: a bboxpred.PVLSTM; max_gap, evict_after: seconds (default 2 / fps and
(observe - 1) / fps + max_gap); fps: the time base, Hz (default: the model's 'fps');
capacity: live tracks at most; history: observations kept per track.)")
      .def("update", live(&PyTracker::update), py::arg("timestamp"), py::arg("ids"), py::arg("boxes"), py::kw_only(),
           py::arg("with_std") = false,
           R"(Adds one frame: ids (a list of hashable ids, e.g. str or int) observed at timestamp
(seconds) with boxes [n, D]. Returns (ids, boxes [m, H, D], probabilities [m, H, C] or
None, future timestamps [H]) for the m ids whose history is complete, in the frame's
order; with_std=True: (ids, boxes, probabilities, std [m, H, D], future timestamps),
std from the file's calibrated 'uncertainty' (PVLSTM.predict's). A refused frame raises bboxpred.Error and changes nothing, except a prediction
that overflows (boxes near float's range): that frame's observations are kept.)")
      .def_property_readonly("evicted", live(&PyTracker::evicted), "The ids evicted by the last update.")
      .def_property_readonly("fps", live(&PyTracker::fps))
      .def_property_readonly("max_gap", live(&PyTracker::maxGap))
      .def_property_readonly("evict_after", live(&PyTracker::evictAfter))
      .def_property_readonly("live_tracks", live(&PyTracker::liveTracks));
}

}  // namespace

void initModel(py::module_& m) {
  bindBaselines(m);
  bindModel(m);
  bindTracker(m);
}
