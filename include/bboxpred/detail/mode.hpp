// bboxpred — internals: header-only (the default) or compiled mode.
#pragma once

// BBOXPRED_COMPILED (defined for its users by the bboxpred::compiled CMake target): the
// JSON parsing of safetensors headers and self-tests and the kernel choice
// (kernelInfo(), whose answer depends on -march) are compiled once into that library,
// <nlohmann/json.hpp> is not included, and PVLSTM and MetricsAccumulator for float and
// double (run-time sizes) are instantiated there, declared `extern template` here.
// Every other use of the templates still instantiates in place. The target also
// defines EIGEN_MAX_ALIGN_BYTES=64, so that the library and its users agree on how
// Eigen aligns (and frees) heap memory whatever their -march. A program uses one mode:
// every translation unit that includes bboxpred links the same target.
#ifdef BBOXPRED_COMPILED
#define BBOXPRED_INLINE
#else
#define BBOXPRED_INLINE inline
#endif
