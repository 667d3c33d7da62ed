// The report of bboxpred evaluate (evaluation_report.hpp): its JSON and its table.
#include "evaluation_report.hpp"

#include <algorithm>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

namespace bboxpred::cli {
namespace {

// A cell at least as wide as its column keeps one space from its neighbour (a huge
// ADE printed in full ran into the FDE).
std::string pad(const std::string& s, std::size_t w, bool left = false) {
  if (s.size() >= w) return left ? s + ' ' : ' ' + s;
  return left ? s + std::string(w - s.size(), ' ') : std::string(w - s.size(), ' ') + s;
}

// The 2D task's crossing figures of `m` into j.
void crossingJson(nlohmann::json& j, const Metrics& m) {
  using nlohmann::json;
  j["state_accuracy"] = m.stateAccuracy;
  j["state_recall"] = m.stateRecall;
  j["state_precision"] = m.statePrecision;
  j["intention_accuracy"] = m.intentionAccuracy;
  j["crossing_count"] = m.crossingCount;
  if (m.intentionScores) {
    const BinaryMetrics& b = *m.intentionScores;
    const auto optional = [](const std::optional<double>& v) { return v ? json(*v) : json(nullptr); };
    j["intention_auc"] = optional(b.auc);
    j["intention_average_precision"] = optional(b.averagePrecision);
    j["intention_f1"] = b.f1;
    j["intention_precision"] = b.precision;
    j["intention_recall"] = b.recall;
    j["intention_balanced_accuracy"] = b.balancedAccuracy;
  }
  const auto conf = [](const Metrics::CrossingConfusion& c) {
    return json::array({{c(0, 0), c(0, 1)}, {c(1, 0), c(1, 1)}});
  };
  j["crossing_confusion"] = {{"classes", {"not_crossing", "crossing"}},
                             {"rows", "target"},
                             {"states", conf(m.stateConfusion)},
                             {"intention", conf(m.intentionConfusion)}};
}

// The single-mode figures of `m` (but per step) into j.
void metricsJson(nlohmann::json& j, const EvaluationSet& s, const Metrics& m) {
  using nlohmann::json;
  j["ade"] = m.ade;
  j["fde"] = m.fde;
  j["aiou"] = m.aiou;
  j["fiou"] = m.fiou;
  j["box_dim"] = m.boxDim;
  j["size_error"] = std::vector<double>(m.sizeError.data(), m.sizeError.data() + m.sizeAxes());
  j["degenerate"] = m.degenerate;
  j["degenerate_predicted"] = m.degeneratePredicted;
  j["degenerate_truth"] = m.degenerateTruth;
  if (m.hasAttributes()) {
    j["accuracy"] = m.finalAccuracy;
    j["accuracy_all_steps"] = m.accuracy;
    j["attribute_target"] = s.targetColumn;
    json conf = json::array();
    for (int r = 0; r < 3; ++r)
      conf.push_back({m.finalConfusion(r, 0), m.finalConfusion(r, 1), m.finalConfusion(r, 2)});
    json classes = json::array();
    for (int c = 0; c < 3; ++c)
      classes.push_back(attributeName(static_cast<Attribute>(c)));
    j["confusion"] = {{"classes", classes},
                      {"rows", "target"},
                      {"final_step", conf}};
  }
  if (m.hasCrossing()) crossingJson(j, m);
}

// --per-step's figures of the single-mode metrics `m`, and of `u` and `mm` when given.
nlohmann::json perStepJson(const Metrics& m, const UncertaintyMetrics* u, const MultimodalMetrics* mm) {
  using nlohmann::json;
  json ps;
  std::vector<double> d(m.perStepDisplacement.data(), m.perStepDisplacement.data() + m.horizon);
  std::vector<double> q(m.perStepIou.data(), m.perStepIou.data() + m.horizon);
  ps["displacement"] = d;
  ps["iou"] = q;
  json se = json::array();
  for (Eigen::Index t = 0; t < m.horizon; ++t) {
    json e = json::array();
    for (int a = 0; a < m.sizeAxes(); ++a) e.push_back(m.perStepSizeError(a, t));
    se.push_back(e);
  }
  ps["size_error"] = se;
  if (m.hasAttributes())
    ps["accuracy"] = std::vector<double>(m.perStepAccuracy.data(),
                                         m.perStepAccuracy.data() + m.horizon);
  if (m.hasCrossing())
    ps["state_accuracy"] = std::vector<double>(m.perStepStateAccuracy.data(),
                                               m.perStepStateAccuracy.data() + m.horizon);
  if (u) {
    ps["within_1sigma"] = std::vector<double>(u->perStepWithin1.data(), u->perStepWithin1.data() + u->horizon);
    ps["within_2sigma"] = std::vector<double>(u->perStepWithin2.data(), u->perStepWithin2.data() + u->horizon);
    ps["mean_std"] = std::vector<double>(u->perStepMeanStd.data(), u->perStepMeanStd.data() + u->horizon);
  }
  if (mm) {
    ps["min_ade"] = std::vector<double>(mm->perStepMinAde.data(), mm->perStepMinAde.data() + m.horizon);
    ps["min_fde"] = std::vector<double>(mm->perStepMinFde.data(), mm->perStepMinFde.data() + m.horizon);
  }
  return ps;
}

}  // namespace

void multimodalJson(nlohmann::json& j, const EvaluateArgs& a, const MultimodalMetrics& mm) {
  j["min_ade"] = mm.minAde;
  j["min_fde"] = mm.minFde;
  j["ade_of_min_fde"] = mm.adeOfMinFde;
  j["miss_rate"] = mm.missRate;
  j["miss_rate_fde"] = mm.missRateFde;
  if (mm.brierMinFde) j["brier_min_fde"] = *mm.brierMinFde;
  j["modes"] = mm.modes;
  j["k"] = a.modes.k.value_or(mm.modes);
  j["miss_threshold"] = a.modes.missThreshold;
  j["multimodal_count"] = mm.count;
}

void uncertaintyJson(nlohmann::json& j, const Evaluation& e, const UncertaintyMetrics& u) {
  auto& o = j["uncertainty"];
  o["within_1sigma"] = u.within1;
  o["within_2sigma"] = u.within2;
  o["mean_std"] = u.meanStd;
  o["gaussian_nll"] = u.gaussianNll;
  o["laplace_nll"] = u.laplaceNll;
  o["count"] = u.count;
  if (!e.distribution.empty()) o["distribution"] = e.distribution;
}

void printUncertainty(std::ostream& out, const Evaluation& e, const UncertaintyMetrics& u) {
  const bool is2D = e.set.dim == 4;
  out << "uncertainty" << (e.distribution.empty() ? "" : " (" + shown(e.distribution) + ")") << ": within 1 std "
      << fixed(100 * u.within1, 1) << " %, within 2 std " << fixed(100 * u.within2, 1) << " %, mean std "
      << fixed(u.meanStd, is2D ? 2 : 4) << (is2D ? " px" : " m") << ", Gaussian NLL " << fixed(u.gaussianNll, 4)
      << ", Laplace NLL " << fixed(u.laplaceNll, 4) << "\n";
}

nlohmann::json toJson(const EvaluateArgs& a, const Evaluation& e, const EvaluationResult& r) {
  using nlohmann::json;
  const EvaluationSet& s = e.set;
  const Metrics* mp = r.metrics ? &*r.metrics : nullptr;
  const MultimodalMetrics* mm = r.multimodal ? &*r.multimodal : nullptr;
  json j;
  j["model"] = e.name;
  if (!e.form.empty()) j["weights_form"] = e.form;
  j["input"] = a.input;
  j["count"] = mp ? mp->count : mm->count;
  j["horizon"] = s.horizon;
  j["observe"] = s.observe;
  j["aggregation"] = a.batchMean ? "batch-mean" : "pooled";
  if (a.batchMean) {
    j["batch_size"] = a.batchMean;
    j["dropped"] = mp ? mp->dropped : std::int64_t(s.n) - mm->count;
  }
  if (mm) multimodalJson(j, a, *mm);
  if (!mp) {
    j["box_dim"] = s.dim;
    if (a.perStep)
      j["per_step"] = {{"min_ade", std::vector<double>(mm->perStepMinAde.data(), mm->perStepMinAde.data() + s.horizon)},
                       {"min_fde", std::vector<double>(mm->perStepMinFde.data(), mm->perStepMinFde.data() + s.horizon)}};
    return j;
  }
  metricsJson(j, s, *mp);
  if (r.uncertainty) uncertaintyJson(j, e, *r.uncertainty);
  if (a.perStep) j["per_step"] = perStepJson(*mp, r.uncertainty ? &*r.uncertainty : nullptr, mm);
  return j;
}

void printMultimodal(std::ostream& out, const EvaluateArgs& a, const EvaluationSet& s, const MultimodalMetrics& mm) {
  const bool is2D = s.dim == 4;
  const int digits = is2D ? 2 : 4;
  std::string threshold;
  appendPythonFloat(threshold, a.modes.missThreshold);
  const Eigen::Index k = a.modes.k.value_or(mm.modes);
  out << "multimodal: " << mm.modes << (mm.modes == 1 ? " mode" : " modes") << ", " << k << " scored"
      << (a.modes.k ? " (the most probable)" : "") << ", miss threshold " << threshold << (is2D ? " px" : " m")
      << ": minADE " << fixed(mm.minAde, digits) << ", minFDE " << fixed(mm.minFde, digits) << ", ADE of min-FDE "
      << fixed(mm.adeOfMinFde, digits) << ", miss rate " << fixed(100 * mm.missRate, 1) << " %, FDE miss rate "
      << fixed(100 * mm.missRateFde, 1) << " %";
  if (mm.brierMinFde) out << ", brier-minFDE " << fixed(*mm.brierMinFde, digits);
  out << "\n";
}

namespace {

// The single-mode rows of the table and their notes.
void printMetrics(std::ostream& out, const Evaluation& e, const Metrics& m) {
  const EvaluationSet& s = e.set;
  const std::string name = shown(e.name);
  const bool is2D = s.dim == 4;
  // 2D distances in pixels: two decimals; 3D in metres: four.
  const int digits = is2D ? 2 : 4;
  const bool acc = m.hasAttributes(), cross = m.hasCrossing();
  const std::size_t w = std::max<std::size_t>(20, name.size() + 2);
  const std::size_t cw = is2D ? 10 : 9;
  out << pad("model", w, true) << pad(is2D ? "ADE px" : "ADE", cw) << pad(is2D ? "FDE px" : "FDE", cw)
      << pad("AIOU", 9) << pad("FIOU", 9);
  if (acc) out << pad("action", 10);
  if (cross) out << pad("state", 9) << pad("recall", 9) << pad("precis.", 9) << pad("intent.", 9);
  out << "\n" << pad(name, w, true) << pad(fixed(m.ade, digits), cw) << pad(fixed(m.fde, digits), cw)
      << pad(fixed(m.aiou, 4), 9) << pad(fixed(m.fiou, 4), 9);
  if (acc) out << pad(fixed(100 * m.finalAccuracy, 1) + " %", 10);
  if (cross)
    for (double v : {m.stateAccuracy, m.stateRecall, m.statePrecision, m.intentionAccuracy})
      out << pad(fixed(100 * v, 1) + " %", 9);
  out << "\n";
  if (is2D)
    out << "size error |w| |h|: " << fixed(m.sizeError(0), 2) << " " << fixed(m.sizeError(1), 2) << " px\n";
  else
    out << "size error |w| |h| |d|: " << fixed(m.sizeError(0), 4) << " " << fixed(m.sizeError(1), 4) << " "
        << fixed(m.sizeError(2), 4) << " m\n";
  if (!e.form.empty()) out << "model: " << e.form << "\n";
  if (cross)
    out << "crossing: per-step state accuracy, recall and precision (crossing = positive; 100 % when undefined), "
           "and intention accuracy (the last step's state against 'label')\n";
  if (cross && m.intentionScores) {
    const BinaryMetrics& b = *m.intentionScores;
    const auto opt = [](const std::optional<double>& v) { return v ? fixed(*v, 4) : std::string("undefined"); };
    out << "intention from the last step's P(crossing): AUC " << opt(b.auc) << ", AP " << opt(b.averagePrecision)
        << ", F1 " << fixed(b.f1, 4) << ", balanced accuracy " << fixed(b.balancedAccuracy, 4) << "\n";
  }
  else if (e.crossing)
    out << "crossing: no 'crossing_true' and 'label' columns in the input, no crossing figures\n";
  if (acc)
    out << "action: accuracy at the last step against '" << s.targetColumn << "', "
        << fixed(100 * m.accuracy, 1) << " % over all steps\n";
  else if (e.attrs)
    out << "action: no '" << s.targetColumn << "' column in the input, no accuracy\n";
  if (m.degenerate > 0)
    out << "degenerate: " << m.degenerate << " (track, step) pairs with a size <= 0 ("
        << m.degeneratePredicted << " predicted, " << m.degenerateTruth
        << " ground-truth boxes), IoU counted as 0\n";
}

// --per-step's table: a row per future step.
void printPerStep(std::ostream& out, const EvaluationSet& s, const Metrics* mp, const MultimodalMetrics* mm) {
  const bool is2D = s.dim == 4;
  const int digits = is2D ? 2 : 4;
  const bool acc = mp && mp->hasAttributes(), cross = mp && mp->hasCrossing();
  out << "\n" << pad("step", 6);
  if (mp) {
    out << pad("displacement", 14) << pad("IoU", 9) << pad("|w|", 9) << pad("|h|", 9);
    if (!is2D) out << pad("|d|", 9);
    if (acc) out << pad("action", 10);
    if (cross) out << pad("state", 10);
  }
  if (mm) out << pad("minADE", 10) << pad("minFDE", 10);
  out << "\n";
  for (Eigen::Index t = 0; t < s.horizon; ++t) {
    out << pad(std::to_string(t), 6);
    if (mp) {
      const Metrics& m = *mp;
      out << pad(fixed(m.perStepDisplacement(t), digits), 14) << pad(fixed(m.perStepIou(t), 4), 9);
      for (int ax = 0; ax < m.sizeAxes(); ++ax) out << pad(fixed(m.perStepSizeError(ax, t), digits), 9);
      if (acc) out << pad(fixed(100 * m.perStepAccuracy(t), 1) + " %", 10);
      if (cross) out << pad(fixed(100 * m.perStepStateAccuracy(t), 1) + " %", 10);
    }
    if (mm) out << pad(fixed(mm->perStepMinAde(t), digits), 10) << pad(fixed(mm->perStepMinFde(t), digits), 10);
    out << "\n";
  }
  if (mm)
    out << "(minADE, minFDE: the displacement at each step of the min-ADE and of the min-FDE mode)\n";
}

}  // namespace

void printTable(std::ostream& out, const EvaluateArgs& a, const Evaluation& e, const EvaluationResult& r) {
  const EvaluationSet& s = e.set;
  const Metrics* mp = r.metrics ? &*r.metrics : nullptr;
  const MultimodalMetrics* mm = r.multimodal ? &*r.multimodal : nullptr;
  const std::int64_t count = mp ? mp->count : mm->count;
  // Names as the terminal gets them, as on standard error (shown()).
  out << shown(a.input) << ": " << s.n << " tracks, observe " << s.observe << ", horizon " << s.horizon << "; ";
  if (!a.batchMean)
    out << "pooled mean over " << count << " tracks\n";
  else
    out << "mean of " << count / a.batchMean << " batch means of " << a.batchMean << " tracks ("
        << (mp ? mp->dropped : std::int64_t(s.n) - count) << " tracks of the last partial batch dropped)\n";
  if (mp) printMetrics(out, e, *mp);
  else out << shown(e.name) << ": K-mode predictions alone (predicted_modes), no single-mode figures\n";
  if (mm) printMultimodal(out, a, s, *mm);
  if (r.uncertainty) printUncertainty(out, e, *r.uncertainty);
  if (a.perStep) printPerStep(out, s, mp, mm);
}

}  // namespace bboxpred::cli
