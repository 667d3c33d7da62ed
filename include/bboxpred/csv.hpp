// bboxpred — the public repository's preprocessed CSV files (pandas `to_csv`):
// reading with positions for error messages, list-literal cells, atomic writing.
#pragma once

#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>

#include <Eigen/Core>

#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

/// A CSV file read whole: RFC 4180 quoting, quoted cells may span lines (numpy arrays
/// printed by pandas do), CRLF or LF line ends. Every field keeps the 1-based line it
/// starts on so that errors can point at it.
struct CsvTable {
  std::string path;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::vector<std::vector<std::size_t>> lines;  ///< start line of each field of each row

  /// Index of the column named `name`, or -1.
  std::ptrdiff_t column(std::string_view name) const {
    for (std::size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return static_cast<std::ptrdiff_t>(i);
    return -1;
  }
  /// Index of the column named `name`; throws naming the file when it is absent.
  std::size_t requireColumn(std::string_view name) const {
    const std::ptrdiff_t c = column(name);
    if (c < 0) throw Error(path + ": no column '" + std::string(name) + "' in the header");
    return static_cast<std::size_t>(c);
  }
  /// "path:line: row R, column 'name'" for data row `row` (0-based) and column `col`.
  std::string where(std::size_t row, std::size_t col) const {
    return path + ":" + std::to_string(lines[row][col]) + ": row " + std::to_string(row + 1) +
           ", column '" + header[col] + "'";
  }
};

/// Parses CSV text; `path` is only used in messages.
inline CsvTable parseCsv(std::string_view text, std::string path) {
  CsvTable t;
  t.path = std::move(path);
  std::vector<std::string> fields;
  std::vector<std::size_t> fieldLines;
  std::string field;
  std::size_t line = 1, fieldLine = 1, i = 0;
  bool quoted = false, wasQuoted = false, any = false;
  const auto endField = [&] {
    fields.push_back(std::move(field));
    fieldLines.push_back(fieldLine);
    field.clear();
    wasQuoted = false;
    fieldLine = line;
  };
  const auto endRecord = [&] {
    endField();
    if (fields.size() == 1 && fields[0].empty() && !any) {  // blank line
      fields.clear();
      fieldLines.clear();
      return;
    }
    if (t.header.empty()) {
      t.header = std::move(fields);
    } else {
      if (fields.size() != t.header.size())
        throw Error(t.path + ":" + std::to_string(fieldLines[0]) + ": row " +
                    std::to_string(t.rows.size() + 1) + " has " + std::to_string(fields.size()) +
                    " fields, the header has " + std::to_string(t.header.size()));
      t.rows.push_back(std::move(fields));
      t.lines.push_back(std::move(fieldLines));
    }
    fields.clear();
    fieldLines.clear();
    any = false;
  };
  while (i < text.size()) {
    const char ch = text[i++];
    if (quoted) {
      if (ch == '"') {
        if (i < text.size() && text[i] == '"') {
          field += '"';
          ++i;
        } else {
          quoted = false;
        }
      } else {
        if (ch == '\n') ++line;
        field += ch;
      }
      continue;
    }
    switch (ch) {
      case '"':
        if (!field.empty() || wasQuoted)
          throw Error(t.path + ":" + std::to_string(line) + ": stray quote inside an unquoted field");
        quoted = wasQuoted = any = true;
        break;
      case ',':
        any = true;
        endField();
        break;
      case '\r':
        if (i < text.size() && text[i] == '\n') break;
        [[fallthrough]];
      case '\n':
        ++line;
        endRecord();
        fieldLine = line;
        break;
      default:
        if (wasQuoted)
          throw Error(t.path + ":" + std::to_string(line) + ": text after a closing quote");
        field += ch;
        any = true;
    }
  }
  if (quoted) throw Error(t.path + ":" + std::to_string(fieldLine) + ": unterminated quoted field");
  if (any || !field.empty()) endRecord();
  if (t.header.empty()) throw Error(t.path + ": empty file, no header");
  return t;
}

/// Reads and parses a CSV file.
inline CsvTable readCsv(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw Error(path + ": read error");
  return parseCsv(ss.str(), path);
}

/// Parses a Python list literal of `dim`-number lists, "[[a, b, ...], [...]]", into a
/// dim x T matrix (one column per inner list). Non-finite numbers are rejected.
/// `where` prefixes every message.
template <typename Scalar>
Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic> parseNestedList(std::string_view s, int dim,
                                                                      const std::string& where) {
  std::vector<Scalar> values;
  std::size_t i = 0;
  const auto fail = [&](const std::string& what) -> void {
    throw Error(where + ": " + what + " at character " + std::to_string(i + 1) + " of the cell");
  };
  const auto skipSpace = [&] {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\n' || s[i] == '\r')) ++i;
  };
  const auto expect = [&](char c) {
    skipSpace();
    if (i >= s.size() || s[i] != c) fail(std::string("expected '") + c + "'");
    ++i;
  };
  expect('[');
  skipSpace();
  std::size_t count = 0;
  if (i < s.size() && s[i] == ']') {
    ++i;
  } else {
    for (;;) {
      expect('[');
      for (int k = 0; k < dim; ++k) {
        if (k) expect(',');
        skipSpace();
        double v = 0;
        const char* b = s.data() + i;
        const auto [p, ec] = std::from_chars(b, s.data() + s.size(), v);
        if (ec != std::errc()) fail("expected a number");
        if (!std::isfinite(v)) fail("non-finite value in box " + std::to_string(count + 1));
        values.push_back(static_cast<Scalar>(v));
        i += static_cast<std::size_t>(p - b);
      }
      skipSpace();
      if (i < s.size() && s[i] == ',') {
        // A further number means the inner list is longer than `dim`.
        std::size_t j = i + 1;
        while (j < s.size() && s[j] == ' ') ++j;
        if (j < s.size() && s[j] != '[')
          fail("box " + std::to_string(count + 1) + " has more than " + std::to_string(dim) +
               " values");
      }
      expect(']');
      ++count;
      skipSpace();
      if (i < s.size() && s[i] == ',') {
        ++i;
        continue;
      }
      expect(']');
      break;
    }
  }
  skipSpace();
  if (i != s.size()) fail("unexpected text after the list");
  Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic> m(dim, static_cast<Eigen::Index>(count));
  std::copy(values.begin(), values.end(), m.data());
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

/// Appends `field` as one CSV field, quoted when it holds a comma, quote or line end.
inline void appendCsvField(std::string& out, std::string_view field) {
  if (field.find_first_of(",\"\r\n") == std::string_view::npos) {
    out += field;
    return;
  }
  out += '"';
  for (char c : field) {
    if (c == '"') out += '"';
    out += c;
  }
  out += '"';
}

/// Writes `content` to `path` through a temporary file in the same directory and a
/// rename, so that readers never see a half-written file.
inline void writeFileAtomic(const std::string& path, std::string_view content) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(path + ": cannot open '" + tmp + "' for writing");
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    out.flush();
    if (!out) {
      out.close();
      std::remove(tmp.c_str());
      throw Error(path + ": write error");
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw Error(path + ": cannot rename '" + tmp + "' into place");
  }
}

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
