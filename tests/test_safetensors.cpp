#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/pvlstm.hpp>
#include <bboxpred/safetensors.hpp>

#include "crafted.hpp"

#include <doctest/doctest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <vector>

using namespace bboxpred;
using nlohmann::json;

using namespace crafted;

TEST_CASE("the fixture loads as written") {
  CHECK(loadError(RawFile::read(kFixture).bytes()) == "no error");
}

TEST_CASE("structural errors name the file and the problem") {
  const std::string good = readBytes(kFixture);
  CHECK(loadError(good.substr(0, 5)).find("too short") != std::string::npos);
  std::string longHeader = good;
  const std::uint64_t huge = good.size();
  std::memcpy(longHeader.data(), &huge, 8);
  CHECK(loadError(longHeader).find("runs past the end") != std::string::npos);
  // Text given as weights (a CSV): its first 8 bytes read as an absurd header length.
  const std::string csv = ",bounding_box,future_bounding_box\n0,\"[[0.0, 1.0, 10.0, 0.6, 1.7, 0.7]]\"\n";
  CHECK(loadError(csv).find("bytes: not a safetensors file") != std::string::npos);
  std::string badJson = good;
  badJson[8] = 'x';
  CHECK(loadError(badJson).find("bad JSON") != std::string::npos);
  const std::string truncated = good.substr(0, good.size() - 100);
  CHECK(loadError(truncated).find("out of range") != std::string::npos);
}

TEST_CASE("tensor errors name the tensor") {
  {
    RawFile f = RawFile::read(kFixture);
    f.erase("fc_speed.weight");
    CHECK(loadError(f.bytes()).find("missing tensor 'fc_speed.weight'") != std::string::npos);
  }
  {
    RawFile f = RawFile::read(kFixture);
    f.header["fc_speed.bias"]["shape"] = {3, 2};
    CHECK(loadError(f.bytes()).find("'fc_speed.bias' has shape [3, 2], expected [6]") != std::string::npos);
  }
  {
    RawFile f = RawFile::read(kFixture);
    f.header["fc_speed.bias"]["dtype"] = "I32";
    CHECK(loadError(f.bytes()).find("'fc_speed.bias': unsupported dtype I32") != std::string::npos);
  }
  {
    RawFile f = RawFile::read(kFixture);
    f.header["fc_speed.bias"]["dtype"] = "F64";
    CHECK(loadError(f.bytes()).find("'fc_speed.bias': 24 bytes for shape [6] of F64") != std::string::npos);
  }
  {
    RawFile f = RawFile::read(kFixture);
    auto& off = f.header["fc_speed.bias"]["data_offsets"];
    off[0] = off[0].get<std::size_t>() - 4;
    off[1] = off[1].get<std::size_t>() - 4;
    CHECK(loadError(f.bytes()).find("overlaps") != std::string::npos);
  }
  {
    RawFile f = RawFile::read(kFixture);
    f.f32("speed_decoder.weight_hh")[17] = std::numeric_limits<float>::infinity();
    CHECK(loadError(f.bytes()).find("'speed_decoder.weight_hh' holds a non-finite value at flat index 17") !=
          std::string::npos);
  }
  {  // the mapped path's check, at both ends of a recurrent weight and with a negative NaN
    RawFile f = RawFile::read(kFixture);
    const auto& shape = f.header["speed_encoder.weight_hh_l0"]["shape"];
    const std::size_t last = shape[0].get<std::size_t>() * shape[1].get<std::size_t>() - 1;
    float* w = f.f32("speed_encoder.weight_hh_l0");
    w[last] = -std::numeric_limits<float>::infinity();
    CHECK(loadError(f.bytes()).find("'speed_encoder.weight_hh_l0' holds a non-finite value at flat index " +
                                    std::to_string(last)) != std::string::npos);
    w[last] = 0.5f;
    w[0] = -std::numeric_limits<float>::quiet_NaN();
    CHECK(loadError(f.bytes()).find("'speed_encoder.weight_hh_l0' holds a non-finite value at flat index 0") !=
          std::string::npos);
  }
}

TEST_CASE_TEMPLATE("allFiniteBits tells finite values from infinities and NaNs", T, float, double) {
  using L = std::numeric_limits<T>;
  std::vector<T> v = {T(0), -T(0), L::max(), L::lowest(), L::min(), L::denorm_min(), -L::denorm_min(), T(1)};
  CHECK(detail::allFiniteBits(v.data(), v.size()));
  CHECK(detail::allFiniteBits(v.data(), 0));
  for (const T bad : {L::infinity(), -L::infinity(), L::quiet_NaN(), -L::quiet_NaN(), L::signaling_NaN()})
    for (const std::size_t at : {std::size_t(0), v.size() / 2, v.size() - 1}) {
      std::vector<T> w = v;
      w[at] = bad;
      CHECK_FALSE(detail::allFiniteBits(w.data(), w.size()));
      CHECK(detail::allFiniteBits(w.data(), at));  // the values before it
    }
}

TEST_CASE("metadata and self-test are enforced") {
  {
    RawFile f = RawFile::read(kFixture);
    f.header["__metadata__"]["hidden_size"] = "128";
    CHECK(loadError(f.bytes()).find("'hidden_size' = 128 but the tensors say 96") != std::string::npos);
  }
  {
    RawFile f = RawFile::read(kFixture);
    f.header["__metadata__"]["task"] = "2D_bounding_box-intention";
    CHECK(loadError(f.bytes()).find("has 4-wide boxes, but the tensors take 6: the file contradicts itself") != std::string::npos);
  }
  {
    RawFile f = RawFile::read(kFixture);
    f.header["__metadata__"].erase("task");
    CHECK(loadError(f.bytes()).find("no 'task'") != std::string::npos);
  }
  {
    RawFile f = RawFile::read(kFixture);
    f.f32("fc_speed.bias")[0] += 1e-3f;  // a small corruption that only the self-test sees
    CHECK(loadError(f.bytes()).find("self-test FAILED") != std::string::npos);
    TempFile t(f.bytes());
    LoadOptions o;
    o.verifySelfTest = false;
    CHECK_NOTHROW(PVLSTM<float>::load(t.path, o));
  }
  {
    RawFile f = RawFile::read(kFixture);
    f.header["__metadata__"]["selftest"] = "{\"observed\": [[[1,2]]]}";
    CHECK(loadError(f.bytes()).find("'selftest'") != std::string::npos);
  }
  // The 2D task's metadata, edited in a 2D fixture: each bad value named by its key.
  const std::string f2 = std::string(BBOXPRED_FIXTURE_DIR) + "/h21_o16p16_2d_feedback.safetensors";
  CHECK(loadError(RawFile::read(f2).bytes()) == "no error");
  const auto edited2D = [&](const char* key, const char* value) {
    RawFile f = RawFile::read(f2);
    f.header["__metadata__"][key] = value;
    return loadError(f.bytes());
  };
  for (const char* v : {"abc", "0", "-3", "inf", "nan", "1e999", "0x10", "5 "})
    CHECK(edited2D("hardtanh_limit", v).find("'hardtanh_limit' = '") != std::string::npos);
  for (const char* v : {"1920", "x1080", "1920x", "0x1080", "1920x-1", "axb", "1920x1080x3"})
    CHECK(edited2D("image_size", v).find("'image_size'") != std::string::npos);
  CHECK(edited2D("task", "3D_bounding_box").find("has 6-wide boxes, but the tensors take 4") != std::string::npos);
  CHECK(edited2D("box_dim", "6").find("'box_dim' = 6 but the tensors say 4") != std::string::npos);
  CHECK(edited2D("input_frame", "last_observed").find("absolute image coordinates") != std::string::npos);
  CHECK(edited2D("hardtanh_limit", "0.001").find("self-test FAILED") != std::string::npos);  // computed at 100
  {
    RawFile f = RawFile::read(kFixture);
    f.header["__metadata__"]["hardtanh_limit"] = "100";
    CHECK(loadError(f.bytes()).find("belongs to the 2D task") != std::string::npos);
  }
}

TEST_CASE("F16 and BF16 conversions are exact for representable values") {
  CHECK(detail::halfToFloat(0x3c00) == 1.0f);
  CHECK(detail::halfToFloat(0xc000) == -2.0f);
  CHECK(detail::halfToFloat(0x0001) == std::ldexp(1.0f, -24));  // smallest subnormal
  CHECK(detail::halfToFloat(0x7bff) == 65504.0f);
  CHECK(std::isinf(detail::halfToFloat(0x7c00)));
  CHECK(detail::bf16ToFloat(0x3f80) == 1.0f);
  CHECK(detail::bf16ToFloat(0xc0a0) == -5.0f);
}
