// The report of bboxpred evaluate: its JSON and its table, from an Evaluation's
// finalized figures (evaluation.hpp); the same for a distributed evaluation. Defined in
// evaluation_report.cpp.
#pragma once

#include "evaluation.hpp"

#include <nlohmann/json.hpp>

#include <ostream>
#include <string>
#include <vector>

namespace bboxpred::cli {

/// The multimodal keys (the names of Python's bboxpred.multimodal_metrics), into j.
void multimodalJson(nlohmann::json& j, const EvaluateArgs& a, const MultimodalMetrics& mm);

/// The predicted std's figures (UncertaintyMetrics), into j["uncertainty"].
void uncertaintyJson(nlohmann::json& j, const Evaluation& e, const UncertaintyMetrics& u);

/// The uncertainty line of the table.
void printUncertainty(std::ostream& out, const Evaluation& e, const UncertaintyMetrics& u);

/// The report as JSON: the single-mode metrics (predicted_bounding_box, a model, a
/// baseline), absent for K-mode predictions alone; the K-mode ones (predicted_modes);
/// the std's figures; per step with --per-step.
nlohmann::json toJson(const EvaluateArgs& a, const Evaluation& e, const EvaluationResult& r);

/// The multimodal line of the table: K, the scored k, the threshold, then the figures.
void printMultimodal(std::ostream& out, const EvaluateArgs& a, const EvaluationSet& s, const MultimodalMetrics& mm);

/// The report as the table of the command line.
void printTable(std::ostream& out, const EvaluateArgs& a, const Evaluation& e, const EvaluationResult& r);

}  // namespace bboxpred::cli
