// bboxpred._core: the Python binding (pybind11) over the library's headers. No metric,
// IoU, baseline or model code of its own: it checks and converts NumPy arrays, maps
// them into the library's batches, calls the library with the GIL released, and
// converts bboxpred::Error into bboxpred.Error (a ValueError) with the library's
// message. One module in parts, each adding its names with its init function
// (pybind11's "splitting across multiple files"):
//   conversions.cpp  bboxpred.Error; the NumPy / Eigen conversions (conversions.hpp)
//   metrics.cpp      metrics, the accumulators, multimodal and binary metrics, IoUs
//   model.cpp        PVLSTM, Workspace, Tracker, the baselines
//   evaluation.cpp   the distributed evaluation's worker (bboxpred evaluate's engine)
#include <pybind11/pybind11.h>

#ifndef BBOXPRED_VERSION
#define BBOXPRED_VERSION "unknown"
#endif

namespace py = pybind11;

void initConversions(py::module_& m);  // conversions.cpp
void initMetrics(py::module_& m);      // metrics.cpp
void initModel(py::module_& m);        // model.cpp
void initEvaluation(py::module_& m);   // evaluation.cpp

PYBIND11_MODULE(_core, m) {
  m.doc() = "bboxpred: the PV-LSTM pedestrian box predictor and the papers' metrics, 3D and 2D (C++ library binding).";
  m.attr("__version__") = BBOXPRED_VERSION;
  initConversions(m);  // first: bboxpred.Error, which every other part raises
  initMetrics(m);
  initModel(m);
  initEvaluation(m);
}
