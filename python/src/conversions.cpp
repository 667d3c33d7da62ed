// bboxpred._core's conversions (conversions.hpp), and bboxpred.Error: the library's
// bboxpred::Error as a Python exception with the library's message.
#include "conversions.hpp"

#include <cstring>
#include <exception>
#include <utility>

namespace bboxpred::python {

std::string shapeString(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

py::array numeric(const py::object& obj, const std::string& what) {
  static const py::handle masked = py::object(py::module_::import("numpy").attr("ma").attr("MaskedArray")).release();
  if (py::isinstance(obj, masked))
    throw py::type_error(what + ": a masked array; fill or drop the masked entries first (numpy.ma.filled, "
                                "numpy.ma.compress_rows)");
  py::array a = py::array::ensure(obj);
  if (!a) throw py::type_error(what + ": not convertible to a numeric NumPy array");
  const char kind = a.dtype().kind();
  const std::string dtype = py::str(static_cast<py::object>(a.dtype())).cast<std::string>();
  if (kind != 'f' && kind != 'i' && kind != 'u')
    throw py::type_error(what + ": dtype " + dtype + " is not a real number type (float32, float64 or an integer type)");
  if (kind == 'f' && a.dtype().itemsize() > 8)
    throw py::type_error(what + ": dtype " + dtype + " is wider than float64; convert it explicitly (.astype(numpy.float64))");
  return a;
}

bool isFloat32(const py::array& a) { return a.dtype().kind() == 'f' && a.dtype().itemsize() == 4; }

void checkTracks(const py::array& a, const std::string& what, py::ssize_t dim) {
  const std::string want = dim ? std::to_string(dim) : "6 or 4";
  if (a.ndim() != 3 || (dim ? a.shape(2) != dim : a.shape(2) != 6 && a.shape(2) != 4))
    throw Error(what + ": expected an array [N, T, " + want + "], got shape " + shapeString(a));
}

py::array_t<double> tracksOut(const Batch<double>& m, py::ssize_t perTrack) {
  const py::ssize_t rows = m.rows(), n = perTrack ? m.cols() / perTrack : 0;
  py::array_t<double> out({n, perTrack, rows});
  std::memcpy(out.mutable_data(), m.data(), sizeof(double) * static_cast<std::size_t>(m.size()));
  return out;
}

std::uint64_t maxCopyBytes() { return Limits().maxWorkspaceBytes; }

void checkCopy(const py::array& a, std::size_t itemsize, const std::string& target, const std::string& what) {
  const auto values = static_cast<std::uint64_t>(a.size());  // numpy keeps it within intp
  if (values <= maxCopyBytes() / itemsize) return;
  const bool view = !(a.flags() & py::array::c_style);
  throw Error(what + ": an array of shape " + shapeString(a) + " would be copied into " + target + " of " +
              std::to_string(values) + " values of " + std::to_string(itemsize) + " bytes, over the limit of " +
              std::to_string(maxCopyBytes() >> 20) + " MiB on a converted copy" +
              (view ? " (a broadcast or strided view is copied in full)" : "") +
              "; pass it already as " + target + " (numpy.ascontiguousarray), which is not copied, or in smaller "
              "batches");
}

std::string pathBytes(const py::object& path, const std::string& what) {
  std::string s = py::module_::import("os").attr("fsencode")(path).cast<std::string>();
  if (s.find('\0') != std::string::npos) throw Error(what + ": a path with an embedded NUL byte");
  return s;
}

py::str pathText(const std::string& bytes) { return py::module_::import("os").attr("fsdecode")(py::bytes(bytes)); }

}  // namespace bboxpred::python

namespace {

PyObject* errorType = nullptr;  // bboxpred.Error, owned by the module

/// A library message in this module's names: the C++ functions the binding calls become
/// the Python functions that call them, and the C++ Limits fields (which Python cannot
/// set) are not named.
std::string pythonMessage(std::string m) {
  static const std::pair<const char*, const char*> names[] = {
      {"PVLSTM::predict", "PVLSTM.predict"},
      {"PVLSTM::makeWorkspace", "PVLSTM.make_workspace"},
      {"MetricsAccumulator::add", "MetricsAccumulator.add"},
      {"MetricsAccumulator::merge", "MetricsAccumulator.merge"},
      {"MetricsAccumulator::finalize", "MetricsAccumulator.result"},
      {"ConstantVelocity::predict", "constant_velocity"},
      {"ZeroVelocity::predict", "zero_velocity"},
      {"ConstantVelocity:", "constant_velocity:"},
  };
  for (const auto& [cpp, python] : names)
    for (std::size_t at = m.find(cpp); at != std::string::npos; at = m.find(cpp, at + std::strlen(python)))
      m.replace(at, std::strlen(cpp), python);
  for (std::size_t at = m.find(" (Limits::"); at != std::string::npos; at = m.find(" (Limits::", at)) {
    const std::size_t end = m.find(')', at);
    m.erase(at, end == std::string::npos ? std::string::npos : end + 1 - at);
  }
  return m;
}

}  // namespace

/// bboxpred.Error, registered first: every other part's calls may raise it.
void initConversions(py::module_& m) {
  auto& error = py::register_exception<bboxpred::Error>(m, "Error", PyExc_ValueError);
  // Tried before register_exception's own translator: the same exception, with the C++
  // names in the library's messages replaced by this module's.
  errorType = error.ptr();
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const bboxpred::Error& e) {
      // A message may echo a path's bytes that are not UTF-8: shown escaped, where
      // PyErr_SetString would lose the message to a UnicodeDecodeError.
      const std::string m = pythonMessage(e.what());
      const py::object text = py::reinterpret_steal<py::object>(
          PyUnicode_DecodeUTF8(m.data(), static_cast<py::ssize_t>(m.size()), "backslashreplace"));
      if (text) PyErr_SetObject(errorType, text.ptr());
    }
  });
  error.attr("__module__") = "bboxpred";
  error.attr("__doc__") =
      "Every failure the library detects (bboxpred::Error), with its message: wrong shapes, non-finite values "
      "(naming the track and step), files, limits, memory refused. A ValueError.";
}
