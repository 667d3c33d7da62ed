// bboxpred — IEEE half and bfloat16 conversions.
#pragma once

#include <cstdint>
#include <cstring>

namespace bboxpred {
namespace detail {

inline float halfToFloat(std::uint16_t h) {
  const std::uint32_t sign = std::uint32_t(h & 0x8000u) << 16;
  std::uint32_t exp = (h >> 10) & 0x1fu, mant = h & 0x3ffu, bits;
  if (exp == 0x1f) {
    bits = sign | 0x7f800000u | (mant << 13);
  } else if (exp == 0) {
    if (mant == 0) {
      bits = sign;
    } else {  // subnormal: normalise
      int e = -1;
      do {
        ++e;
        mant <<= 1;
      } while (!(mant & 0x400u));
      bits = sign | std::uint32_t(127 - 15 - e) << 23 | (mant & 0x3ffu) << 13;
    }
  } else {
    bits = sign | (exp + 127 - 15) << 23 | mant << 13;
  }
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

inline float bf16ToFloat(std::uint16_t b) {
  const std::uint32_t bits = std::uint32_t(b) << 16;
  float f;
  std::memcpy(&f, &bits, 4);
  return f;
}

/// float -> bfloat16, round to nearest even (inputs are finite).
inline std::uint16_t floatToBf16(float f) {
  std::uint32_t b;
  std::memcpy(&b, &f, 4);
  return std::uint16_t((b + 0x7fffu + ((b >> 16) & 1u)) >> 16);
}

/// Two floats rounded to a BF16 pair, `even` in the low half (vdpbf16ps's operand order).
inline std::uint32_t bf16Pair(float even, float odd) {
  return std::uint32_t(floatToBf16(even)) | std::uint32_t(floatToBf16(odd)) << 16;
}
}  // namespace detail
}  // namespace bboxpred
