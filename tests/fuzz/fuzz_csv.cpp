// bboxpred fuzzing — the bytes as CSV text (bboxpred::parseCsv), then every cell as
// a list literal of boxes (parseNestedList, 6-, 4- and 3-wide), as the 2D task's flat
// list (parseFlatList, crossing_true) and number cell (parseNumberCell, label), and
// through nestedListWidth (the CLI's 2D / 3D probe). When csv.hpp has the
// streaming CsvReader (with bboxpred/limits.hpp), the text is also read record by
// record from memory and from a file, and with a small Limits::maxRecordBytes.
//
// Beyond "only bboxpred::Error escapes", these are checked (abort on a mismatch):
//  - every reader gives the same table (or the same failure: all throw Error);
//  - a list parsed as float or double holds finite values only (the documented
//    "non-finite numbers are rejected");
//  - a parsed table written back with appendCsvField parses to the same table;
//  - a parsed double list written back with appendNestedList parses to the same values;
//  - a flat list or number cell holds finite values only, and written back with
//    appendPythonFloat parses to the same values;
//  - nestedListWidth is the width of a cell parseNestedList reads with boxes (it never
//    names another width), and 0 for a cell that does not start with "[[".

#include <bboxpred/csv.hpp>
#include <bboxpred/python_literal.hpp>

#include "fuzz_common.hpp"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#if __has_include(<bboxpred/limits.hpp>)
#define BBOXPRED_FUZZ_CSV_READER 1
#else
#define BBOXPRED_FUZZ_CSV_READER 0
#endif

namespace {

[[noreturn]] void fail(const char* what) {
  std::fprintf(stderr, "fuzz_csv: %s\n", what);
  std::abort();
}

template <typename Scalar>
void cell(const std::string& text, int dim, const std::string& where, bool roundTrip) {
  try {
    const auto m = bboxpred::parseNestedList<Scalar>(text, dim, where);
    if (m.rows() != dim) fail("parseNestedList: wrong row count");
    if (!m.allFinite()) {
      std::fprintf(stderr, "parseNestedList<%s>(dim %d) accepted a non-finite result from: %s\n",
                   sizeof(Scalar) == 4 ? "float" : "double", dim, text.c_str());
      std::abort();
    }
    if (!roundTrip) return;
    std::string again;
    bboxpred::appendNestedList(again, m);
    const auto m2 = bboxpred::parseNestedList<Scalar>(again, dim, where);
    if (m2.rows() != m.rows() || m2.cols() != m.cols() || m2 != m) {
      std::fprintf(stderr, "appendNestedList round trip differs:\n  in:  %s\n  out: %s\n", text.c_str(),
                   again.c_str());
      std::abort();
    }
  } catch (const bboxpred::Error& e) {
    bboxpred_fuzz::note("parseNestedList", e);
  }
}

// Round trips in double only, as for the nested lists: a float's shortest digits read
// through double may round twice.
template <typename Scalar>
void flatCell(const std::string& text, const std::string& where, bool roundTrip) {
  try {
    const auto m = bboxpred::parseFlatList<Scalar>(text, where);
    if (m.rows() != 1 || !m.allFinite()) fail("parseFlatList: a non-finite value or a wrong shape");
    if (roundTrip) {
      std::string again = "[";
      for (Eigen::Index k = 0; k < m.cols(); ++k) {
        if (k) again += ", ";
        bboxpred::appendPythonFloat(again, m(0, k));
      }
      again += "]";
      const auto m2 = bboxpred::parseFlatList<Scalar>(again, where);
      if (m2.cols() != m.cols() || m2 != m) {
        std::fprintf(stderr, "parseFlatList round trip differs:\n  in:  %s\n  out: %s\n", text.c_str(), again.c_str());
        std::abort();
      }
    }
  } catch (const bboxpred::Error& e) {
    bboxpred_fuzz::note("parseFlatList", e);
  }
  try {
    const Scalar v = bboxpred::parseNumberCell<Scalar>(text, where);
    if (!std::isfinite(v)) fail("parseNumberCell: a non-finite value");
    if (!roundTrip) return;
    std::string again;
    bboxpred::appendPythonFloat(again, v);
    const Scalar w = bboxpred::parseNumberCell<Scalar>(again, where);
    if (!(w == v)) {
      std::fprintf(stderr, "parseNumberCell round trip differs:\n  in:  %s\n  out: %s\n", text.c_str(), again.c_str());
      std::abort();
    }
  } catch (const bboxpred::Error& e) {
    bboxpred_fuzz::note("parseNumberCell", e);
  }
}

void widthProbe(const std::string& text, const std::string& where) {
  const int w = bboxpred::nestedListWidth(text);
  if (w < 0) fail("nestedListWidth: negative");
  for (const int dim : {3, 4, 6}) {
    try {
      const auto m = bboxpred::parseNestedList<double>(text, dim, where);
      if (m.cols() > 0 && w != dim) {
        std::fprintf(stderr, "nestedListWidth %d, but parseNestedList reads boxes of %d from: %s\n", w, dim, text.c_str());
        std::abort();
      }
      if (m.cols() == 0 && w != 0 && w != 1) fail("nestedListWidth: a width for an empty list");
    } catch (const bboxpred::Error&) {
    }
  }
}

// appendCsvField leaves an empty field unquoted, so a one-column row holding an empty
// field writes as a blank line, which the reader skips: such tables are not compared.
bool writable(const bboxpred::CsvTable& t) {
  // A header that still starts with a byte-order mark (the reader strips one) would lose
  // it when read back.
  if (!t.header.empty() && t.header[0].rfind("\xEF\xBB\xBF", 0) == 0) return false;
  if (t.header.size() != 1) return true;
  if (t.header[0].empty()) return false;
  for (const auto& r : t.rows)
    if (r[0].empty()) return false;
  return true;
}

void csvRoundTrip(const bboxpred::CsvTable& t) {
  if (!writable(t)) return;
  std::string out;
  const auto record = [&](const std::vector<std::string>& fields) {
    for (std::size_t i = 0; i < fields.size(); ++i) {
      if (i) out += ',';
      bboxpred::appendCsvField(out, fields[i]);
    }
    out += '\n';
  };
  record(t.header);
  for (const auto& r : t.rows) record(r);
  bboxpred::CsvTable u;
  try {
    u = bboxpred::parseCsv(out, "roundtrip.csv");
  } catch (const bboxpred::Error& e) {
    std::fprintf(stderr, "appendCsvField output does not parse: %s\n", e.what());
    std::abort();
  }
  if (u.header != t.header || u.rows != t.rows) fail("appendCsvField round trip differs");
}

#if BBOXPRED_FUZZ_CSV_READER
// The table a CsvReader gives, or nullopt when it throws Error.
std::optional<bboxpred::CsvTable> stream(bboxpred::CsvReader&& in) {
  bboxpred::CsvTable t;
  t.header = in.header();
  bboxpred::CsvRecord r;
  while (in.next(r)) {
    if (r.row != t.rows.size() || r.fields.size() != t.header.size() || r.lines.size() != r.fields.size())
      fail("CsvReader: inconsistent record");
    for (std::size_t c = 0; c < r.fields.size(); ++c) (void)in.where(r, c);
    t.rows.push_back(r.fields);
    t.lines.push_back(r.lines);
  }
  if (in.rows() != t.rows.size()) fail("CsvReader: rows() differs from the records read");
  // A column named twice is refused by the lookup, not by the reading: both lookups agree.
  const auto lookup = [](auto&& find) {
    try {
      return find();
    } catch (const bboxpred::Error&) {
      return std::ptrdiff_t(-2);
    }
  };
  if (lookup([&] { return in.column("bounding_box"); }) != lookup([&] { return t.column("bounding_box"); }))
    fail("CsvReader: column() differs from CsvTable's");
  return t;
}

template <typename Make>
std::optional<bboxpred::CsvTable> streamOrError(Make&& make) {
  try {
    return stream(make());
  } catch (const bboxpred::Error& e) {
    bboxpred_fuzz::note("CsvReader", e);
    return std::nullopt;
  }
}

void sameTable(const std::optional<bboxpred::CsvTable>& a, const std::optional<bboxpred::CsvTable>& b,
               const char* what) {
  if (a.has_value() != b.has_value()) {
    std::fprintf(stderr, "fuzz_csv: %s: one reader throws, the other does not (%d vs %d)\n", what,
                 int(a.has_value()), int(b.has_value()));
    std::abort();
  }
  if (a && (a->header != b->header || a->rows != b->rows || a->lines != b->lines)) {
    std::fprintf(stderr, "fuzz_csv: %s: the readers give different tables\n", what);
    std::abort();
  }
}
#endif

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  std::optional<bboxpred::CsvTable> table;
  try {
    table = bboxpred::parseCsv(text, "fuzz.csv");
  } catch (const bboxpred::Error& e) {
    bboxpred_fuzz::note("parseCsv", e);
  }

#if BBOXPRED_FUZZ_CSV_READER
  {
    const std::string& path = bboxpred_fuzz::ScratchFile::instance().write(data, size);
    const auto fromText = streamOrError([&] { return bboxpred::CsvReader(text, "fuzz.csv"); });
    const auto fromFile = streamOrError([&] { return bboxpred::CsvReader(path); });
    sameTable(table, fromText, "parseCsv vs CsvReader(text)");
    sameTable(table, fromFile, "parseCsv vs CsvReader(path)");
    // A small record limit: the same table, or an Error when a record is longer.
    bboxpred::Limits small;
    small.maxRecordBytes = 40;
    const auto limited = streamOrError([&] { return bboxpred::CsvReader(text, "fuzz.csv", small); });
    if (limited && !table) fail("a record limit made a failing text readable");
    if (limited) sameTable(table, limited, "parseCsv vs CsvReader(text, maxRecordBytes 40)");
  }
#endif

  if (!table) return 0;
  const bboxpred::CsvTable& t = *table;
  if (t.header.empty() || t.rows.size() != t.lines.size()) fail("parseCsv: inconsistent table");
  for (std::size_t r = 0; r < t.rows.size(); ++r) {
    if (t.rows[r].size() != t.header.size() || t.lines[r].size() != t.header.size())
      fail("parseCsv: a row's field count differs from the header's");
    for (std::size_t c = 0; c < t.rows[r].size(); ++c) {
      const std::string where = t.where(r, c);
      const std::string& s = t.rows[r][c];
      cell<float>(s, 6, where, false);
      cell<double>(s, 4, where, true);
      cell<double>(s, 3, where, true);
      cell<double>(s, 6, where, true);
      cell<float>(s, 4, where, false);
      flatCell<double>(s, where, true);
      flatCell<float>(s, where, false);
      widthProbe(s, where);
    }
  }
  for (const std::string& h : t.header) cell<double>(h, 6, "header", true);
  for (const char* name : {"bounding_box", "future_bounding_box"}) {
    try {  // absent, or named twice: an Error
      (void)t.requireColumn(name);
      (void)t.column(name);
    } catch (const bboxpred::Error& e) {
      bboxpred_fuzz::note("requireColumn", e);
    }
  }
  csvRoundTrip(t);
  return 0;
}
