// bboxpred._core's conversions, shared by its parts (model.cpp, metrics.cpp): NumPy
// arrays checked and mapped into the library's D x (N * T) column-major batches (a
// C-ordered [N, T, D] array is that matrix, so contiguous input of the computing dtype
// is not copied), Eigen results back into NumPy arrays, paths as bytes, and the checked
// self of a bound method. conversions.cpp defines the functions declared here.
#pragma once

#include <bboxpred/detail/metric_sums.hpp>  // detail::numberText
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>
#include <bboxpred/prediction.hpp>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <typeinfo>
#include <utility>
#include <vector>

namespace py = pybind11;

namespace bboxpred::python {

/// A bound object as a method's self or argument, checked by its caster below:
/// X.__new__(X) makes an instance whose C++ object was never constructed, and pybind11
/// would hand a method its uninitialised memory (a crash, or garbage values).
template <typename T>
struct Live {
  T* p = nullptr;
  T* operator->() const { return p; }
  T& operator*() const { return *p; }
};

/// The C++ object of h, an instance of T: TypeError when it was never constructed.
template <typename T>
T& held(py::handle h) {
  const auto vh = reinterpret_cast<py::detail::instance*>(h.ptr())->get_value_and_holder(py::detail::get_type_info(typeid(T)));
  if (!vh.holder_constructed()) {
    const std::string name = py::str(py::type::handle_of(h).attr("__qualname__"));
    throw py::type_error(name + ": this object was never initialised (made by " + name +
                         ".__new__ without its constructor)");
  }
  return *vh.value_ptr<T>();
}

/// A method of T, bound with a checked self.
template <typename T, typename R, typename... A>
auto live(R (T::*f)(A...)) {
  return [f](Live<T> self, A... a) -> R { return (self.p->*f)(std::forward<A>(a)...); };
}
template <typename T, typename R, typename... A>
auto live(R (T::*f)(A...) const) {
  return [f](Live<T> self, A... a) -> R { return (self.p->*f)(std::forward<A>(a)...); };
}

}  // namespace bboxpred::python

namespace pybind11::detail {
template <typename T>
struct type_caster<bboxpred::python::Live<T>> {
  PYBIND11_TYPE_CASTER(bboxpred::python::Live<T>, const_name<T>());
  bool load(handle src, bool) {
    if (!isinstance<T>(src)) return false;  // another type: pybind11's own TypeError
    value.p = &bboxpred::python::held<T>(src);
    return true;
  }
};
}  // namespace pybind11::detail

namespace bboxpred::python {

template <typename S>
using Batch = bboxpred::TrackBatch<S>;
template <typename S>
using ConstMap = Eigen::Map<const Batch<S>>;
template <typename S>
using MutMap = Eigen::Map<Batch<S>>;
template <typename S>
using CArray = py::array_t<S, py::array::c_style | py::array::forcecast>;

/// a's shape as Python prints it: "(3, 4)", "(5,)".
std::string shapeString(const py::array& a);

/// obj as a NumPy array of real numbers: float16 / float32 / float64 or integer. TypeError
/// for anything else (bool, complex, object, strings, ragged lists), for long double
/// (converting it to float64 would round, or overflow to inf, silently) and for masked
/// arrays (their masked entries would be read as data).
py::array numeric(const py::object& obj, const std::string& what);

bool isFloat32(const py::array& a);

/// Checks a box array [N, T, D]: D = `dim`, or, when dim is 0, 6 (3D) or 4 (2D).
void checkTracks(const py::array& a, const std::string& what, py::ssize_t dim = 0);

/// The most bytes a conversion copies an argument into: the library's bound on a
/// workspace (Limits::maxWorkspaceBytes, 1 GiB). An array already of the dtype (and
/// layout) needed is not copied, whatever its size; a broadcast or strided view, or one
/// of another dtype, is copied in full, so its copy is bounded before it is made.
std::uint64_t maxCopyBytes();

/// Refuses, naming the argument `what`, a copy of a's values as `itemsize`-byte
/// `target` ("a C-contiguous float64 array") beyond maxCopyBytes().
void checkCopy(const py::array& a, std::size_t itemsize, const std::string& target, const std::string& what);

/// a as an array of S with the layout of `Flags`: itself when it already is one, else
/// a copy, refused beyond maxCopyBytes() before it is made (a MemoryError on the copy
/// becomes bboxpred.Error too).
template <typename S, int Flags>
py::array_t<S, Flags> converted(const py::array& a, const std::string& what) {
  using Target = py::array_t<S, Flags>;
  if (!Target::check_(a)) {
    const std::string dtype = py::str(static_cast<py::object>(py::dtype::of<S>())).cast<std::string>();
    checkCopy(a, sizeof(S), ((Flags & py::array::c_style) ? "a C-contiguous " : "an array of ") + dtype, what);
  }
  try {
    return Target(a);
  } catch (py::error_already_set& e) {
    if (e.matches(PyExc_MemoryError))
      throw Error(what + ": out of memory converting an array of shape " + shapeString(a));
    throw;
  }
}

/// a as a C-contiguous array of S: itself when it already is one, else a bounded copy
/// (converted()).
template <typename S>
CArray<S> contiguous(const py::array& a, const std::string& what) {
  return converted<S, py::array::c_style | py::array::forcecast>(a, what);
}

/// A float32 computation's input given as float64 (or wider): a finite value beyond
/// float32's range would become inf in the conversion (and NumPy's overflow warning),
/// then read as a non-finite box; it is named as what it is, at where(i) for its flat
/// index i, before any cast. Other dtypes cannot overflow float32 and are not read.
template <typename Where>
void checkFitsFloat(const py::array& a, const std::string& what, const Where& where,
                    const char* precision = "the model's precision") {
  if (a.dtype().kind() != 'f' || a.dtype().itemsize() <= 4) return;
  const CArray<double> c = contiguous<double>(a, what);
  const double* d = c.data();
  for (py::ssize_t i = 0; i < c.size(); ++i)
    if (std::isfinite(d[i]) && std::abs(d[i]) > double(std::numeric_limits<float>::max()))
      throw Error(what + ": value " + bboxpred::detail::numberText(d[i]) + " for " + where(i) +
                  " is out of range of float32, " + precision);
}

/// A new C-ordered array of S with `shape`; MemoryError and sizes beyond the address
/// space become bboxpred.Error.
template <typename S>
py::array_t<S> allocate(std::vector<py::ssize_t> shape, const std::string& what) {
  py::ssize_t total = 1;
  for (py::ssize_t d : shape) {
    if (d != 0 && total > PTRDIFF_MAX / static_cast<py::ssize_t>(sizeof(S)) / d)
      throw Error(what + ": the output is too large for this machine's address space");
    total *= d;
  }
  try {
    return py::array_t<S>(shape);
  } catch (py::error_already_set& e) {
    if (e.matches(PyExc_MemoryError)) throw Error(what + ": out of memory for the output");
    throw;
  }
}

/// A C-ordered [N, T, D] array as the library's D x (N * T) batch, not copied.
template <typename S>
ConstMap<S> mapBatch(const CArray<S>& a) {
  const py::ssize_t rows = a.shape(2), cols = a.shape(0) * a.shape(1);
  return ConstMap<S>(a.data(), rows, cols);
}

template <typename S>
py::array_t<double> vectorOut(const Eigen::Matrix<S, Eigen::Dynamic, 1>& v) {
  py::array_t<double> out(v.size());
  for (Eigen::Index i = 0; i < v.size(); ++i) out.mutable_at(i) = static_cast<double>(v(i));
  return out;
}

/// A D x (N * perTrack) batch as an array [N, perTrack, D].
py::array_t<double> tracksOut(const Batch<double>& m, py::ssize_t perTrack);

/// A path's bytes, as the CLI gets them from argv: os.fsencode of a str (whose
/// surrogate escapes name the bytes of a name that is not UTF-8, as os.listdir returns
/// it), bytes, or an os.PathLike of either. A NUL byte, which no path can hold, is a
/// bboxpred.Error naming the argument `what` ("PVLSTM.load: path").
std::string pathBytes(const py::object& path, const std::string& what);

/// A path's bytes back as the str os.fsdecode makes of them (what os.listdir returns).
py::str pathText(const std::string& bytes);

}  // namespace bboxpred::python
