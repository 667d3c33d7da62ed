// bboxpred fuzzing — the bytes as a safetensors file (bboxpred::SafetensorsFile).
//
// The library's contract: whatever the file holds, only bboxpred::Error escapes.
// So Error is the one exception caught here; any other exception, and any crash,
// leak or undefined behaviour the sanitizers see, is a finding.

#include <bboxpred/safetensors.hpp>

#include "fuzz_common.hpp"

#include <cstdint>
#include <cstdlib>
#include <string>

namespace {

template <typename Scalar>
void readAll(const bboxpred::SafetensorsFile& f, const std::string& name,
             const bboxpred::SafetensorsFile::Entry& e) {
  if (e.shape.size() == 1) {
    try {
      const auto m = f.matrix<Scalar>(name, e.shape[0]);
      if (m.rows() != e.shape[0] || m.cols() != 1) std::abort();
    } catch (const bboxpred::Error& x) {
      bboxpred_fuzz::note("matrix", x);
    }
  } else if (e.shape.size() == 2) {
    try {
      const auto m = f.matrix<Scalar>(name, e.shape[0], e.shape[1]);
      if (m.rows() != e.shape[0] || m.cols() != e.shape[1]) std::abort();
    } catch (const bboxpred::Error& x) {
      bboxpred_fuzz::note("matrix", x);
    }
    try {  // the no-copy path of the model loader
      f.withMatrix<Scalar>(name, e.shape[0], e.shape[1], [&](const auto& m) {
        if (m.rows() != e.shape[0] || m.cols() != e.shape[1] || !m.allFinite()) std::abort();
        return 0;
      });
    } catch (const bboxpred::Error& x) {
      bboxpred_fuzz::note("withMatrix", x);
    }
  }
  try {  // a wrong shape must be refused, not read
    f.matrix<Scalar>(name, 3, 5);
  } catch (const bboxpred::Error&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string& path = bboxpred_fuzz::ScratchFile::instance().write(data, size);
  try {
    const bboxpred::SafetensorsFile f(path);
    for (const auto& [name, e] : f.entries()) {
      if (!f.contains(name) || e.begin > e.end) std::abort();
      readAll<float>(f, name, e);
      readAll<double>(f, name, e);
    }
    std::size_t chars = 0;
    for (const auto& [k, v] : f.metadata()) chars += f.meta(k).size() + v.size();
    (void)chars;
    try {
      f.entry("no such tensor");
      std::abort();  // must throw
    } catch (const bboxpred::Error&) {
    }
  } catch (const bboxpred::Error& x) {
    bboxpred_fuzz::note("SafetensorsFile", x);
  }
#if __has_include(<bboxpred/limits.hpp>)
  // A small header limit refuses (Error) or reads the same file.
  try {
    bboxpred::Limits small;
    small.maxHeaderBytes = 128;
    const bboxpred::SafetensorsFile f(path, small);
    try {
      const bboxpred::SafetensorsFile g(path);
      if (f.entries().size() != g.entries().size() || f.metadata() != g.metadata()) std::abort();
    } catch (const bboxpred::Error&) {
      std::abort();  // accepted under the small limit, refused under the default one
    }
  } catch (const bboxpred::Error& x) {
    bboxpred_fuzz::note("SafetensorsFile(maxHeaderBytes 128)", x);
  }
#endif
  return 0;
}
