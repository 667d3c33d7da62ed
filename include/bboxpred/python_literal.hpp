// bboxpred — the Python literals of the public repository's CSV cells: lists of boxes
// as pandas writes them, "[[x, y, z, w, h, d], ...]", parsed and written back with the
// digits of Python's repr().
#pragma once

#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>

#include <Eigen/Core>

#include <charconv>
#include <cmath>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

namespace detail {
/// The number at s[i...] (after spaces), advancing i; `fail` (which throws) otherwise,
/// naming `noun` `index` (the box or entry it belongs to).
template <typename Scalar, typename Fail>
Scalar parsePythonNumber(std::string_view s, std::size_t& i, const char* noun, std::size_t index, Fail&& fail) {
  while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\n' || s[i] == '\r')) ++i;
  double v = 0;
  const char* b = s.data() + i;
  const auto [p, ec] = std::from_chars(b, s.data() + s.size(), v);
  if (ec == std::errc::result_out_of_range) fail(std::string("number out of range of double in ") + noun + " " + std::to_string(index));
  if (ec != std::errc()) fail("expected a number");
  if (!std::isfinite(v)) fail(std::string("non-finite value in ") + noun + " " + std::to_string(index));
  // Checked after narrowing: 1e300 is a finite double but an infinite float.
  if (!std::isfinite(static_cast<Scalar>(v)))
    fail("value out of range of " + std::string(sizeof(Scalar) < sizeof(double) ? "float" : "the scalar type") +
         " in " + noun + " " + std::to_string(index));
  i += static_cast<std::size_t>(p - b);
  return static_cast<Scalar>(v);
}

/// The lexer of a list cell: a position in `s`; every refusal an Error "where: what at
/// character N of the cell" (N 1-based, the position when it failed).
struct PythonLexer {
  std::string_view s;
  const std::string& where;
  std::size_t i = 0;

  [[noreturn]] void fail(const std::string& what) const {
    throw Error(where + ": " + what + " at character " + std::to_string(i + 1) + " of the cell");
  }
  void skipSpace() {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\n' || s[i] == '\r')) ++i;
  }
  /// After spaces, whether `c` comes next (not consumed).
  bool at(char c) {
    skipSpace();
    return i < s.size() && s[i] == c;
  }
  /// After spaces, consumes `c` if it comes next.
  bool accept(char c) {
    if (!at(c)) return false;
    ++i;
    return true;
  }
  /// After spaces, consumes `c`, or fails "expected 'c'".
  void expect(char c) {
    if (!accept(c)) fail(std::string("expected '") + c + "'");
  }
  /// The number that comes next (parsePythonNumber), of `noun` `index`.
  template <typename Scalar>
  Scalar number(const char* noun, std::size_t index) {
    return parsePythonNumber<Scalar>(s, i, noun, index, [this](const std::string& what) { fail(what); });
  }
  /// Fails unless only spaces are left.
  void end() {
    skipSpace();
    if (i != s.size()) fail("unexpected text after the list");
  }
};
}  // namespace detail

/// Parses a Python list literal of `dim`-number lists, "[[a, b, ...], [...]]", into a
/// dim x T matrix (one column per inner list). Non-finite numbers are rejected.
/// `where` prefixes every message; the inner lists are named `noun` ("box 3", or
/// "step 3" for per-step probabilities), numbered from 0 like time steps.
template <typename Scalar>
Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic> parseNestedList(std::string_view s, int dim,
                                                                      const std::string& where,
                                                                      const char* noun = "box") {
  std::vector<Scalar> values;
  detail::PythonLexer lex{s, where};
  lex.expect('[');
  std::size_t count = 0;
  if (!lex.accept(']')) {
    do {
      lex.expect('[');
      for (int k = 0; k < dim; ++k) {
        if (k) lex.expect(',');
        values.push_back(lex.number<Scalar>(noun, count));
      }
      if (lex.at(',')) {
        // A further number means the inner list is longer than `dim`.
        std::size_t j = lex.i + 1;
        while (j < s.size() && s[j] == ' ') ++j;
        if (j < s.size() && s[j] != '[')
          lex.fail(std::string(noun) + " " + std::to_string(count) + " has more than " + std::to_string(dim) +
                   " values");
      }
      lex.expect(']');
      ++count;
    } while (lex.accept(','));
    lex.expect(']');
  }
  lex.end();
  Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic> m(dim, static_cast<Eigen::Index>(count));
  std::copy(values.begin(), values.end(), m.data());
  return m;
}

/// The count of numbers in the first inner list of a nested list cell, "[[a, b, c, d],
/// ...]" -> 4, without validating the rest (parseNestedList does); 0 when the cell does
/// not begin with two brackets or its first list does not close.
inline int nestedListWidth(std::string_view s) {
  std::size_t i = 0;
  const auto skipSpace = [&] {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\n' || s[i] == '\r')) ++i;
  };
  for (int bracket = 0; bracket < 2; ++bracket) {
    skipSpace();
    if (i >= s.size() || s[i] != '[') return 0;
    ++i;
  }
  int n = 1;
  for (; i < s.size() && s[i] != ']'; ++i) {
    if (s[i] == '[') return 0;
    if (s[i] == ',') ++n;
  }
  return i < s.size() ? n : 0;
}


/// Parses a flat Python list of numbers, "[a, b, c]", into a 1 x T matrix (the 2D
/// task's per-step crossing_true / crossing_obs cells). Non-finite numbers are rejected.
template <typename Scalar>
Eigen::Matrix<Scalar, 1, Eigen::Dynamic> parseFlatList(std::string_view s, const std::string& where) {
  std::vector<Scalar> values;
  detail::PythonLexer lex{s, where};
  lex.expect('[');
  if (!lex.accept(']')) {
    do {
      values.push_back(lex.number<Scalar>("entry", values.size()));
    } while (lex.accept(','));
    if (!lex.accept(']')) lex.fail("expected ',' or ']'");
  }
  lex.end();
  Eigen::Matrix<Scalar, 1, Eigen::Dynamic> m(static_cast<Eigen::Index>(values.size()));
  std::copy(values.begin(), values.end(), m.data());
  return m;
}

/// Parses a cell holding one number ("1.0", the 2D task's per-sample `label`).
template <typename Scalar>
Scalar parseNumberCell(std::string_view s, const std::string& where) {
  std::size_t i = 0;
  const auto fail = [&](const std::string& what) -> void { throw Error(where + ": " + what); };
  const Scalar v = detail::parsePythonNumber<Scalar>(s, i, "entry", 0, fail);
  while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\n' || s[i] == '\r')) ++i;
  if (i != s.size()) fail("unexpected text after the number");
  return v;
}

/// What a list cell must hold, for parseListCell: lists of `dim` numbers, exactly
/// `steps` of them when steps >= 0, and between `minSteps` and `maxSteps`. `why` ends
/// the message of a wrong count ("(the input's horizon)").
struct ListShape {
  int dim = 6;
  Eigen::Index steps = -1;
  Eigen::Index minSteps = 0;
  Eigen::Index maxSteps = Eigen::NumTraits<Eigen::Index>::highest();
  std::string why;
  const char* noun = "box";  ///< what an inner list is, in messages
};

/// parseNestedList with its count of entries checked against `shape`: the one reader
/// of the box, label and attribute cells of the CSVs.
template <typename Scalar>
Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic> parseListCell(std::string_view cell, const ListShape& shape,
                                                                    const std::string& where) {
  auto m = parseNestedList<Scalar>(cell, shape.dim, where, shape.noun);
  const std::string n = std::to_string(m.cols()) + (m.cols() == 1 ? " entry" : " entries");
  const std::string why = shape.why.empty() ? "" : " " + shape.why;
  if (shape.steps >= 0 && m.cols() != shape.steps)
    throw Error(where + ": " + n + ", expected " + std::to_string(shape.steps) + why);
  if (m.cols() < shape.minSteps)
    throw Error(where + ": " + n + ", fewer than " + std::to_string(shape.minSteps) + why);
  if (m.cols() > shape.maxSteps)
    throw Error(where + ": " + n + " exceed the limit of " + std::to_string(shape.maxSteps) + " (Limits::maxSteps)");
  return m;
}

/// Appends `v` as Python's repr() writes a float: shortest round-trip digits, fixed
/// notation with at least one decimal for 1e-4 <= |v| < 1e16, else d.ddde+XX.
template <typename Scalar>
void appendPythonFloat(std::string& out, Scalar v) {
  if (std::isnan(v)) {
    out += "nan";
    return;
  }
  if (std::isinf(v)) {
    out += v < 0 ? "-inf" : "inf";
    return;
  }
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::scientific);
  std::string_view sci(buf, static_cast<std::size_t>(r.ptr - buf));
  const std::size_t e = sci.find('e');
  int exp = 0;
  std::from_chars(sci.data() + e + 1 + (sci[e + 1] == '+'), sci.data() + sci.size(), exp);
  std::string_view mant = sci.substr(0, e);
  const bool neg = !mant.empty() && mant[0] == '-';
  if (neg) mant.remove_prefix(1);
  std::string digits;
  for (char c : mant)
    if (c != '.') digits += c;
  if (neg) out += '-';
  if (exp < -4 || exp >= 16) {
    out += digits[0];
    if (digits.size() > 1) {
      out += '.';
      out.append(digits, 1, std::string::npos);
    }
    out += 'e';
    out += exp < 0 ? '-' : '+';
    const int a = exp < 0 ? -exp : exp;
    if (a < 10) out += '0';
    out += std::to_string(a);
    return;
  }
  if (exp < 0) {
    out += "0.";
    out.append(static_cast<std::size_t>(-exp - 1), '0');
    out += digits;
    return;
  }
  const std::size_t intDigits = static_cast<std::size_t>(exp) + 1;
  if (digits.size() <= intDigits) {
    out += digits;
    out.append(intDigits - digits.size(), '0');
    out += ".0";
  } else {
    out.append(digits, 0, intDigits);
    out += '.';
    out.append(digits, intDigits, std::string::npos);
  }
}

/// Appends the columns of `m` as a Python list literal "[[a, b], [c, d]]".
template <typename Derived>
void appendNestedList(std::string& out, const Eigen::MatrixBase<Derived>& m) {
  out += '[';
  for (Eigen::Index c = 0; c < m.cols(); ++c) {
    if (c) out += ", ";
    out += '[';
    for (Eigen::Index r = 0; r < m.rows(); ++r) {
      if (r) out += ", ";
      appendPythonFloat(out, m(r, c));
    }
    out += ']';
  }
  out += ']';
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
