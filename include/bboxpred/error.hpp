// bboxpred — the one exception type of the library.
#pragma once

#include <exception>
#include <new>
#include <stdexcept>
#include <string>
#include <system_error>

namespace bboxpred {

/// Thrown for every failure the library detects or meets: malformed files, wrong
/// tensors, non-finite values, too-short tracks, limits exceeded, memory or threads
/// the system refuses. The message names the file, row, tensor, field or option
/// concerned. No other exception leaves the library (docs/errors.md).
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

namespace detail {

/// Runs f(); any exception but Error (allocation, thread creation, a dependency's
/// own type) leaves as an Error prefixed by `where`, so a caller needs one handler.
/// `where` is a std::string or a literal; a literal costs no allocation on the hot path.
template <typename Where, typename F>
decltype(auto) asError(const Where& where, F&& f) {
  try {
    return f();
  } catch (const Error&) {
    throw;
  } catch (const std::bad_alloc&) {
    throw Error(std::string(where) + ": out of memory");
  } catch (const std::length_error&) {
    throw Error(std::string(where) + ": out of memory (size too large)");
  } catch (const std::system_error& e) {
    throw Error(std::string(where) + ": system error: " + e.what());
  } catch (const std::exception& e) {
    throw Error(std::string(where) + ": " + e.what());
  }
}

}  // namespace detail
}  // namespace bboxpred
