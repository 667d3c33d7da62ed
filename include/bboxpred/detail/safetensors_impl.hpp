// bboxpred — internals: the JSON side of the safetensors reader, compiled once into
// bboxpred::compiled in compiled mode (detail/mode.hpp), else included by
// safetensors.hpp.
#pragma once

#include <bboxpred/safetensors.hpp>

#include <nlohmann/json.hpp>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {
namespace detail {

/// Parses JSON text, refusing nesting deeper than `maxDepth` before it is built (a
/// few megabytes of '[' would otherwise take gigabytes). `where` prefixes messages.
BBOXPRED_INLINE nlohmann::json parseJson(const char* first, const char* last, const std::string& where, int maxDepth = 16) {
  try {
    return nlohmann::json::parse(first, last, [&](int depth, nlohmann::json::parse_event_t, nlohmann::json&) {
      if (depth > maxDepth) throw Error(where + ": JSON nested deeper than " + std::to_string(maxDepth) + " levels");
      return true;
    });
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": bad JSON: " + e.what());
  }
}

}  // namespace detail

BBOXPRED_INLINE void SafetensorsFile::parse(const Limits& limits) {
  std::uint64_t n = 0;
  if (size_ >= 8) std::memcpy(&n, data_, 8);
  checkHeaderLength(n, limits);
  dataStart_ = 8 + static_cast<std::size_t>(n);
  const std::size_t dataSize = size_ - dataStart_;
  const nlohmann::json header = detail::parseJson(data_ + 8, data_ + dataStart_, path_ + ": header");
  if (!header.is_object()) throw Error(path_ + ": the JSON header is not an object");
  for (const auto& [name, value] : header.items()) {
    if (name == "__metadata__") {
      if (!value.is_object()) throw Error(path_ + ": __metadata__ is not an object");
      for (const auto& [k, v] : value.items()) {
        if (!v.is_string()) throw Error(path_ + ": metadata '" + k + "' is not a string");
        metadata_[k] = v.get<std::string>();
      }
      continue;
    }
    const std::string where = path_ + ": tensor '" + name + "'";
    if (!value.is_object() || !value.contains("dtype") || !value.contains("shape") ||
        !value.contains("data_offsets"))
      throw Error(where + ": header entry needs dtype, shape and data_offsets");
    const auto& dt = value["dtype"];
    if (!dt.is_string()) throw Error(where + ": dtype is not a string");
    const std::string d = dt.get<std::string>();
    Entry e;
    if (d == "F32") e.dtype = DType::F32;
    else if (d == "F64") e.dtype = DType::F64;
    else if (d == "F16") e.dtype = DType::F16;
    else if (d == "BF16") e.dtype = DType::BF16;
    else throw Error(where + ": unsupported dtype " + d + " (F32, F64, F16, BF16 are read)");
    const auto& sh = value["shape"];
    if (!sh.is_array()) throw Error(where + ": shape is not an array");
    std::uint64_t count = 1;
    for (const auto& s : sh) {
      if (!s.is_number_integer() || s.get<std::int64_t>() < 0) throw Error(where + ": bad shape entry");
      const auto dim = s.get<std::uint64_t>();
      // Every dimension is bounded, also after a zero one: [0, 2^63] holds no data
      // but would make loops over its columns run for ever.
      if (dim > (std::uint64_t(1) << 48) || (dim && count > (std::uint64_t(1) << 48) / dim))
        throw Error(where + ": shape too large");
      count *= dim;
      e.shape.push_back(s.get<std::int64_t>());
    }
    const auto& off = value["data_offsets"];
    if (!off.is_array() || off.size() != 2 || !off[0].is_number_unsigned() || !off[1].is_number_unsigned())
      throw Error(where + ": data_offsets must be two non-negative integers");
    const auto b = off[0].get<std::uint64_t>(), en = off[1].get<std::uint64_t>();
    if (b > en || en > dataSize)
      throw Error(where + ": data_offsets [" + std::to_string(b) + ", " + std::to_string(en) +
                  "] out of range of the " + std::to_string(dataSize) + "-byte data area");
    if (en - b != count * dtypeSize(e.dtype))
      throw Error(where + ": " + std::to_string(en - b) + " bytes for shape " + shapeString(e.shape) +
                  " of " + d + " (" + std::to_string(count * dtypeSize(e.dtype)) + " expected)");
    e.begin = static_cast<std::size_t>(b);
    e.end = static_cast<std::size_t>(en);
    entries_.emplace(name, std::move(e));
  }
  std::vector<std::pair<std::size_t, const std::string*>> order;
  for (const auto& [name, e] : entries_) order.emplace_back(e.begin, &name);
  std::sort(order.begin(), order.end(), [&](const auto& a, const auto& b) {
    return a.first != b.first ? a.first < b.first : entries_.at(*a.second).end < entries_.at(*b.second).end;
  });
  std::size_t pos = 0;
  for (const auto& [begin, name] : order) {
    const Entry& e = entries_.at(*name);
    if (begin < pos) throw Error(path_ + ": tensor '" + *name + "' overlaps the tensor before it");
    if (begin > pos) throw Error(path_ + ": gap of " + std::to_string(begin - pos) + " bytes before tensor '" + *name + "'");
    pos = e.end;
  }
  if (pos != dataSize)
    throw Error(path_ + ": " + std::to_string(dataSize - pos) + " trailing bytes after the last tensor");
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
