// bboxpred — every public header: the box type, velocities, the LSTM cell, the PV-LSTM
// model and its weights reader, the metrics and baselines, the CSV reader and safe
// output files. Include the single headers instead to compile less.
#pragma once

#include <bboxpred/atomic_file.hpp>
#include <bboxpred/baselines.hpp>
#include <bboxpred/binary_metrics.hpp>
#include <bboxpred/box.hpp>
#include <bboxpred/csv.hpp>
#include <bboxpred/detections_csv.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/iou.hpp>
#include <bboxpred/kernel.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/lstm.hpp>
#include <bboxpred/metrics.hpp>
#include <bboxpred/metrics_state.hpp>
#include <bboxpred/model_config.hpp>
#include <bboxpred/multimodal_metrics.hpp>
#include <bboxpred/oriented_iou.hpp>
#include <bboxpred/prediction.hpp>
#include <bboxpred/pvlstm.hpp>
#include <bboxpred/python_literal.hpp>
#include <bboxpred/safetensors.hpp>
#include <bboxpred/tracker.hpp>
#include <bboxpred/tracks_csv.hpp>
#include <bboxpred/uncertainty.hpp>
#include <bboxpred/uncertainty_metrics.hpp>
#include <bboxpred/velocity.hpp>
#include <bboxpred/weights.hpp>
