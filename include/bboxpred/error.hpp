// bboxpred — the one exception type of the library.
#pragma once

#include <stdexcept>
#include <string>

namespace bboxpred {

/// Thrown for every bad input the library detects: malformed files, wrong tensors,
/// non-finite values, too-short tracks. The message names the file, row, tensor or
/// field concerned.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace bboxpred
