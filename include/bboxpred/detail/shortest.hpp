// bboxpred — internals: a double as the shortest decimal that reads back as it (the
// timestamps in the stream messages).
#pragma once

#include <charconv>
#include <string>

namespace bboxpred::detail {

inline std::string shortest(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

}  // namespace bboxpred::detail
