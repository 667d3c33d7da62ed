// bboxpred::compiled: the library of compiled mode (detail/mode.hpp). Its users define
// BBOXPRED_COMPILED (the CMake target does it for them), so that their translation
// units declare these instantiations extern and parse no JSON code; here they are
// compiled once.
#include <bboxpred/baselines.hpp>
#include <bboxpred/lstm.hpp>
#include <bboxpred/metrics.hpp>
#include <bboxpred/pvlstm.hpp>
#include <bboxpred/safetensors.hpp>
#include <bboxpred/weights.hpp>

#include <bboxpred/detail/kernel_choice.hpp>
#include <bboxpred/detail/safetensors_impl.hpp>
#include <bboxpred/detail/uncertainty_impl.hpp>
#include <bboxpred/detail/weights_impl.hpp>

namespace bboxpred {

template class PVLSTM<float>;
template class PVLSTM<double>;
template class MetricsAccumulator<float>;
template class MetricsAccumulator<double>;
template Metrics evaluate(const Prediction<float>&, const TrackBatch<float>&, Eigen::Index,
                          const TrackBatch<float>&, MetricsOptions);
template Metrics evaluate(const Prediction<double>&, const TrackBatch<double>&, Eigen::Index,
                          const TrackBatch<double>&, MetricsOptions);
template Metrics evaluate(const Prediction<float>&, const TrackBatch<float>&, Eigen::Index,
                          const TrackBatch<float>&, const TrackBatch<float>&, MetricsOptions);
template Metrics evaluate(const Prediction<double>&, const TrackBatch<double>&, Eigen::Index,
                          const TrackBatch<double>&, const TrackBatch<double>&, MetricsOptions);

}  // namespace bboxpred
