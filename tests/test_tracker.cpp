// The streaming Tracker: its rule (docs/streaming.md) against predict() on the windows
// the rule defines, gaps, eviction, bounds and refused frames.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/tracker.hpp>

#include <doctest/doctest.h>

#include <map>
#include <random>
#include <thread>

using namespace bboxpred;

namespace {

std::shared_ptr<const PVLSTM<float>> randomModel(Task task, Eigen::Index horizon = 5, unsigned seed = 3) {
  ModelConfig c;
  c.task = task;
  c.hiddenSize = 24;
  c.horizon = horizon;
  c.observe = 4;
  c.fps = 2.5;
  return std::make_shared<const PVLSTM<float>>(PVLSTM<float>::random(c, seed));
}

// One observation of a stream.
struct Obs {
  double t;
  std::int64_t id;
  Eigen::VectorXf box;
};

// Random tracks sampled at `period` s with relative jitter `jitter`, each observation
// dropped with probability `drop`; sorted by time, one frame per distinct timestamp.
std::vector<Obs> stream(int tracks, int frames, Eigen::Index dim, double period, double jitter, double drop, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Obs> all;
  for (int k = 0; k < tracks; ++k) {
    const int start = int(rng() % unsigned(frames / 2)), length = 3 + int(rng() % unsigned(frames / 2));
    Eigen::VectorXf box = Eigen::VectorXf::Random(dim) * 5, vel = Eigen::VectorXf::Random(dim) * 0.3f;
    if (dim == 4) box.head<2>() = box.head<2>().cwiseAbs() * 100, box.tail<2>() = box.tail<2>().cwiseAbs() * 20 + Eigen::Vector2f(10, 10);
    for (int f = start; f < std::min(frames, start + length); ++f) {
      box += vel + Eigen::VectorXf::Random(dim) * 0.05f;
      if (std::uniform_real_distribution<double>(0, 1)(rng) < drop) continue;
      all.push_back({f * period + (f ? jitter * period * u(rng) : 0.0), 100 + k, box});
    }
  }
  std::stable_sort(all.begin(), all.end(), [](const Obs& a, const Obs& b) { return a.t < b.t; });
  return all;
}

// Calls fn(t, ids, boxes) for each frame of `all`.
template <typename F>
void frames(const std::vector<Obs>& all, Eigen::Index dim, F&& fn) {
  for (std::size_t i = 0; i < all.size();) {
    std::size_t e = i;
    while (e < all.size() && all[e].t == all[i].t) ++e;
    std::vector<std::int64_t> ids;
    TrackBatch<float> boxes(dim, Eigen::Index(e - i));
    for (std::size_t j = i; j < e; ++j) {
      ids.push_back(all[j].id);
      boxes.col(Eigen::Index(j - i)) = all[j].box;
    }
    fn(all[i].t, ids, boxes);
    i = e;
  }
}

// The rule, written plainly in double: each id's observations since its last cut, and
// the history at t if they reach back far enough.
struct Reference {
  double delta, maxGap, tol;
  Eigen::Index T;
  std::map<std::int64_t, std::vector<std::pair<double, Eigen::VectorXd>>> tracks;

  bool add(std::int64_t id, double t, const Eigen::VectorXd& box, Eigen::MatrixXd& out) {
    auto& obs = tracks[id];
    if (!obs.empty() && t - obs.back().first > maxGap + tol) obs.clear();
    obs.emplace_back(t, box);
    out.resize(box.size(), T);
    for (Eigen::Index k = T - 1; k >= 0; --k) {
      const double g = t - double(k) * delta;
      if (g < obs.front().first - tol) return false;
      std::size_t j = 0;
      while (j + 1 < obs.size() && obs[j + 1].first <= g + tol) ++j;
      if (g - obs[j].first <= tol) {
        out.col(T - 1 - k) = obs[j].second;
      } else {
        const double w = (g - obs[j].first) / (obs[j + 1].first - obs[j].first);
        out.col(T - 1 - k) = obs[j].second + w * (obs[j + 1].second - obs[j].second);
      }
    }
    return true;
  }
};

// The tracker's output on `all` beside predict() on the reference's windows of each
// frame, as one batch; returns the largest box difference and counts the predictions.
double compareWithPredict(const std::shared_ptr<const PVLSTM<float>>& model, const std::vector<Obs>& all,
                          const TrackerOptions& options, long& predictions, bool bitwise) {
  Tracker<float> tracker(model, options);
  const Eigen::Index D = model->config().boxDim(), T = tracker.observe(), H = tracker.horizon();
  Reference ref{1 / tracker.fps(), tracker.maxGap(), 1e-4 / tracker.fps(), T, {}};
  double worst = 0;
  frames(all, D, [&](double t, const std::vector<std::int64_t>& ids, const TrackBatch<float>& boxes) {
    const auto& f = tracker.update(t, ids, boxes);
    std::vector<std::int64_t> expected;
    TrackBatch<float> batch(D, 0);
    Eigen::MatrixXd window;
    for (std::size_t i = 0; i < ids.size(); ++i)
      if (ref.add(ids[i], t, boxes.col(Eigen::Index(i)).cast<double>(), window)) {
        expected.push_back(ids[i]);
        batch.conservativeResize(D, batch.cols() + T);
        batch.rightCols(T) = window.cast<float>();
      }
    REQUIRE(f.size() == Eigen::Index(expected.size()));
    for (std::size_t i = 0; i < expected.size(); ++i) REQUIRE(f.id(Eigen::Index(i)) == expected[i]);
    if (expected.empty()) return;
    predictions += f.size();
    const auto p = model->predict(batch, T, H);
    if (bitwise) {
      REQUIRE((f.boxes().array() == p.boxes.array()).all());
      REQUIRE((f.attributes().array() == p.attributes.array()).all());
      REQUIRE((f.crossing().array() == p.crossing.array()).all());
    }
    worst = std::max(worst, double((f.boxes() - p.boxes).cwiseAbs().maxCoeff()));
    CHECK(f.futureTimestamp(0) == doctest::Approx(t + 1 / tracker.fps()));
    CHECK(f.futureTimestamp(H - 1) == doctest::Approx(t + double(H) / tracker.fps()));
  });
  return worst;
}

}  // namespace

TEST_CASE("input at the model's rate gives predict's boxes bit for bit, 3D and 2D") {
  for (const Task task : {Task::Box3D, Task::Box3DAttribute, Task::Box2DIntention}) {
    CAPTURE(taskName(task));
    const auto model = randomModel(task);
    const auto all = stream(40, 30, model->config().boxDim(), 0.4, 0, 0, 1);
    long predictions = 0;
    compareWithPredict(model, all, {}, predictions, true);
    CHECK(predictions > 200);
  }
}

TEST_CASE("jitter, drops and a faster sensor agree with the rule's reference") {
  const auto model = randomModel(Task::Box3DAttribute);
  for (const double period : {0.4, 0.13, 0.05}) {
    CAPTURE(period);
    const auto all = stream(30, int(12 / period), 6, period, 0.2, 0.15, 2);
    long predictions = 0;
    TrackerOptions o;
    o.history = 128;
    const double worst = compareWithPredict(model, all, o, predictions, false);
    CHECK(predictions > 50);
    CHECK(worst < 1e-4);
  }
}

TEST_CASE("one missed sample is bridged, a longer gap restarts the track") {
  const auto model = randomModel(Task::Box3D);
  Tracker<float> tracker(model);
  CHECK(tracker.maxGap() == doctest::Approx(0.8));
  CHECK(tracker.evictAfter() == doctest::Approx(3 * 0.4 + 0.8));
  const auto at = [](int f) { return TrackBatch<float>::Constant(6, 1, float(f)); };
  const auto seen = [&](double t, int f) { return tracker.update(t, {7}, at(f)).size(); };
  for (int f = 0; f < 3; ++f) CHECK(seen(0.4 * f, f) == 0);
  CHECK(seen(1.2, 3) == 1);
  CHECK(seen(2.0, 5) == 1);  // 1.6 missed: bridged by interpolation
  CHECK(seen(3.2, 8) == 0);  // 1.2 s after 2.0: cut, the track restarts at 3.2
  CHECK(seen(3.6, 9) == 0);
  CHECK(seen(4.0, 10) == 0);
  CHECK(seen(4.4, 11) == 1);
}

TEST_CASE("a track unseen for evictAfter is evicted and its slot reused") {
  const auto model = randomModel(Task::Box3D);
  TrackerOptions o;
  o.capacity = 2;
  Tracker<float> tracker(model, o);
  const TrackBatch<float> two = TrackBatch<float>::Ones(6, 2);
  tracker.update(0, {1, 2}, two);
  CHECK(tracker.liveTracks() == 2);
  CHECK(tracker.update(2.0, {1}, two.leftCols(1)).evicted().empty());
  const auto& f = tracker.update(2.4 + 1e-3, {3}, two.leftCols(1));  // 2 unseen for 2.401 s > 2.0
  REQUIRE(f.evicted().size() == 1);
  CHECK(f.evicted()[0] == 2);
  CHECK(tracker.liveTracks() == 2);
}

TEST_CASE("refused frames name the id and timestamp and change nothing") {
  const auto model = randomModel(Task::Box3DAttribute);
  TrackerOptions o;
  o.capacity = 3;
  Tracker<float> a(model, o), b(model, o);
  const auto all = stream(3, 20, 6, 0.4, 0, 0, 4);
  int frame = 0;
  const auto refused = [&](const std::string& fragment, auto&& call) {
    CAPTURE(fragment);
    try {
      call();
      FAIL("not refused");
    } catch (const Error& e) {
      CHECK(std::string(e.what()).find(fragment) != std::string::npos);
    }
  };
  frames(all, 6, [&](double t, const std::vector<std::int64_t>& ids, const TrackBatch<float>& boxes) {
    if (frame++ == 6) {
      TrackBatch<float> bad = boxes;
      bad(2, 0) = NAN;
      const std::string ts = detail::shortest(t);
      refused("id " + std::to_string(ids[0]) + " at timestamp " + ts + ": non-finite box", [&] { a.update(t, ids, bad); });
      refused("timestamp " + detail::shortest(t - 0.5) + ": before the previous frame's, " + ts,
              [&] { a.update(t, ids, boxes), a.update(t - 0.5, ids, boxes); });
      refused("already observed at that timestamp", [&] { a.update(t, ids, boxes); });
      return b.update(t, ids, boxes), void();
    }
    if (frame == 8) {
      std::vector<std::int64_t> twice = ids;
      twice.push_back(ids[0]);
      TrackBatch<float> more(6, boxes.cols() + 1);
      more << boxes, boxes.col(0);
      const std::string ts = detail::shortest(t);
      refused("id " + std::to_string(ids[0]) + " at timestamp " + ts + ": the id is twice", [&] { a.update(t, twice, more); });
      refused("is not finite", [&] { a.update(NAN, ids, boxes); });
      refused("boxes of 4 numbers, the model takes 6", [&] { a.update(t, ids, boxes.topRows(4)); });
      refused("ids but", [&] { a.update(t, ids, boxes.leftCols(boxes.cols() - 1)); });
      std::vector<std::int64_t> fresh = {900};
      if (a.liveTracks() == 3) refused("id 900 at timestamp " + ts + ": a new track beyond the capacity of 3", [&] { a.update(t, fresh, boxes.leftCols(1)); });
    }
    const auto& fa = a.update(t, ids, boxes);
    const auto& fb = b.update(t, ids, boxes);
    REQUIRE(fa.size() == fb.size());
    CHECK((fa.boxes().array() == fb.boxes().array()).all());
  });
}

TEST_CASE("TrackOverflow::DropNew leaves new ids out and counts them") {
  const auto model = randomModel(Task::Box3D);
  TrackerOptions o;
  o.capacity = 2;
  o.overflow = TrackOverflow::DropNew;
  Tracker<float> tracker(model, o);
  tracker.update(0, {1, 2, 3}, TrackBatch<float>::Ones(6, 3));
  CHECK(tracker.liveTracks() == 2);
  CHECK(tracker.dropped() == 1);
}

TEST_CASE("options: the time base is required, and bounds refuse before allocating") {
  ModelConfig c;
  c.hiddenSize = 8;
  c.horizon = 3;
  const auto model = std::make_shared<const PVLSTM<float>>(PVLSTM<float>::random(c));
  const auto refused = [&](const TrackerOptions& o, const std::string& fragment) {
    CAPTURE(fragment);
    CHECK_THROWS_WITH_AS(Tracker<float>(model, o), doctest::Contains(fragment.c_str()), Error);
  };
  TrackerOptions o;
  refused(o, "no 'fps' metadata");
  o.fps = 10;
  refused(o, "no 'observe' metadata");
  o.observe = 4;
  CHECK_NOTHROW(Tracker<float>(model, o));
  o.fps = -1;
  refused(o, "fps = -1");
  o.fps = 10;
  o.maxGap = 0;
  refused(o, "maxGap = 0");
  o.maxGap.reset();
  o.evictAfter = INFINITY;
  refused(o, "evictAfter = inf");
  o.evictAfter.reset();
  o.capacity = Limits().maxTracks + 1;
  refused(o, "Limits::maxTracks");
  o.capacity = 60000;
  o.history = 1000;
  refused(o, "Limits::maxWorkspaceBytes");
  o.capacity = 4;
  o.history = 3;
  refused(o, "cannot hold a history of observe = 4");
  CHECK_THROWS_AS(Tracker<float>(nullptr), Error);
}

TEST_CASE("threads: Trackers on their own threads share one model") {
  const auto model = randomModel(Task::Box3DAttribute, 6);
  const auto all = stream(20, 40, 6, 0.4, 0.1, 0.1, 5);
  const auto run = [&](std::vector<float>& sums) {
    Tracker<float> t(model);
    frames(all, 6, [&](double ts, const std::vector<std::int64_t>& ids, const TrackBatch<float>& boxes) {
      sums.push_back(t.update(ts, ids, boxes).boxes().sum());
    });
  };
  std::vector<float> alone;
  run(alone);
  std::vector<std::vector<float>> got(3);
  std::vector<std::thread> pool;
  for (auto& g : got) pool.emplace_back([&] { run(g); });
  for (auto& p : pool) p.join();
  for (const auto& g : got) CHECK(g == alone);
}

TEST_CASE("a timestamp too large to resolve the step is refused, not taken for a history") {
  const auto model = randomModel(Task::Box3D);
  Tracker<float> tracker(model);
  const TrackBatch<float> box = TrackBatch<float>::Ones(6, 1);
  CHECK_THROWS_WITH_AS(tracker.update(1e17, {1}, box), doctest::Contains("cannot resolve the model's step"), TrackError);
  CHECK(tracker.update(1.7e9, {1}, box).size() == 0);  // Unix seconds resolve 0.4 s
  TrackerOptions o;
  o.fps = 1e-310;
  CHECK_THROWS_WITH_AS(Tracker<float>(model, o), doctest::Contains("too small"), Error);
}
