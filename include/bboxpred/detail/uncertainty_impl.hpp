// bboxpred — internals: the JSON of the "uncertainty" metadata, compiled once into
// bboxpred::compiled in compiled mode (detail/mode.hpp), else included by
// uncertainty.hpp.
#pragma once

#include <bboxpred/detail/safetensors_impl.hpp>
#include <bboxpred/uncertainty.hpp>

#include <nlohmann/json.hpp>

#include <cmath>
#include <string>

namespace bboxpred::detail {

BBOXPRED_INLINE Uncertainty parseUncertainty(const std::string& text, const std::string& path, Eigen::Index boxDim,
                                             const Limits& limits) {
  const std::string where = path + ": metadata 'uncertainty'";
  const nlohmann::json j = parseJson(text.data(), text.data() + text.size(), where);
  if (!j.is_object()) throw Error(where + ": not a JSON object");
  const auto text_ = [&](const char* key) -> std::string {
    if (!j.contains(key) || !j[key].is_string()) throw Error(where + ": no '" + key + "' string");
    return j[key].get<std::string>();
  };
  if (!j.contains("version") || j["version"] != 1)
    throw Error(where + ": 'version' is not 1 (this bboxpred reads version 1)");
  if (text_("model") != "affine_speed") throw Error(where + ": model '" + text_("model") + "' unknown (affine_speed)");
  Uncertainty u;
  u.distribution = text_("distribution");
  const auto matrix = [&](const char* key, bool positive) {
    if (!j.contains(key) || !j[key].is_array() || j[key].empty())
      throw Error(where + ": '" + key + "' is not [H][" + std::to_string(boxDim) + "]");
    const auto& rows = j[key];
    const Eigen::Index h = Eigen::Index(rows.size());
    checkLimit(where + ": '" + key + "' steps", h, limits.maxSteps, "maxSteps");
    Eigen::MatrixXd m(boxDim, h);
    for (Eigen::Index s = 0; s < h; ++s) {
      const auto& r = rows[std::size_t(s)];
      if (!r.is_array() || Eigen::Index(r.size()) != boxDim)
        throw Error(where + ": '" + key + "' step " + std::to_string(s) + " is not " + std::to_string(boxDim) + " numbers");
      for (Eigen::Index d = 0; d < boxDim; ++d) {
        const auto& v = r[std::size_t(d)];
        const double x = v.is_number() ? v.get<double>() : std::nan("");
        if (!std::isfinite(x) || x < 0 || (positive && x == 0) || x > 1e12)
          throw Error(where + ": '" + key + "' step " + std::to_string(s) + " coordinate " + std::to_string(d) + " = " +
                      v.dump() + (positive ? " is not a finite number > 0" : " is not a finite number >= 0") +
                      " (at most 1e12)");
        m(d, s) = x;
      }
    }
    return m;
  };
  u.a = matrix("a", true);
  u.b = matrix("b", false);
  if (u.a.cols() != u.b.cols())
    throw Error(where + ": 'a' has " + std::to_string(u.a.cols()) + " steps and 'b' " + std::to_string(u.b.cols()));
  return u;
}

}  // namespace bboxpred::detail
