// bboxpred — the public repository's preprocessed CSV files (pandas `to_csv`):
// streaming with positions for error messages. Their list cells: python_literal.hpp.
#pragma once

#include <bboxpred/detail/warnings.hpp>
#include <bboxpred/error.hpp>
#include <bboxpred/limits.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <charconv>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

BBOXPRED_WARNINGS_PUSH

namespace bboxpred {

namespace detail {

/// Characters of a CSV text, from memory or from a file descriptor read in blocks.
class CsvSource {
 public:
  explicit CsvSource(std::string_view text) : p_(text.data()), end_(text.data() + text.size()) {}
  CsvSource(int fd, std::string path) : fd_(fd), path_(std::move(path)), buf_(std::size_t(1) << 16) {}
  ~CsvSource() {
    if (fd_ >= 0) ::close(fd_);
  }
  CsvSource(const CsvSource&) = delete;
  CsvSource& operator=(const CsvSource&) = delete;

  int get() { return p_ != end_ || refill() ? static_cast<unsigned char>(*p_++) : -1; }
  int peek() { return p_ != end_ || refill() ? static_cast<unsigned char>(*p_) : -1; }

 private:
  bool refill() {
    if (fd_ < 0) return false;
    for (;;) {
      const ssize_t n = ::read(fd_, buf_.data(), buf_.size());
      if (n > 0) {
        p_ = buf_.data();
        end_ = p_ + n;
        return true;
      }
      if (n == 0) return false;
      if (errno != EINTR) throw Error(path_ + ": read error: " + std::strerror(errno));
    }
  }

  const char* p_ = nullptr;
  const char* end_ = nullptr;
  int fd_ = -1;
  std::string path_;
  std::vector<char> buf_;
};

/// RFC 4180 records: quoted fields may span lines, CRLF or LF line ends, blank lines
/// skipped. Each field keeps the 1-based line it starts on.
class CsvRecordParser {
 public:
  CsvRecordParser(std::string path, std::size_t maxRecordBytes, std::size_t maxFields)
      : path_(std::move(path)), maxRecordBytes_(maxRecordBytes), maxFields_(maxFields) {}

  /// Fields beyond this many are counted (dropped()), not kept: a record of millions of
  /// empty fields costs no memory before it is refused.
  void setMaxFields(std::size_t n) { maxFields_ = n; }
  /// The fields of the last record beyond the maximum.
  std::size_t dropped() const { return dropped_; }

  /// The next non-blank record, or false at the end of the text.
  bool next(CsvSource& in, std::vector<std::string>& fields, std::vector<std::size_t>& lines) {
    fields.clear();
    lines.clear();
    dropped_ = 0;
    for (;;) {
      if (in.peek() < 0) return false;
      if (record(in, fields, lines)) return true;
    }
  }

 private:
  // One line's record; false for a blank line.
  bool record(CsvSource& in, std::vector<std::string>& fields, std::vector<std::size_t>& lines) {
    std::string field;
    std::size_t fieldLine = line_, bytes = 0;
    bool quoted = false, wasQuoted = false, any = false;
    const auto endField = [&] {
      if (fields.size() < maxFields_) {
        fields.push_back(std::move(field));
        lines.push_back(fieldLine);
      } else {
        ++dropped_;
      }
      field.clear();
      wasQuoted = false;
      fieldLine = line_;
    };
    for (;;) {
      const int c = in.get();
      if (c >= 0 && ++bytes > maxRecordBytes_)
        throw Error(path_ + ":" + std::to_string(lines.empty() ? fieldLine : lines[0]) +
                    ": record longer than " + std::to_string(maxRecordBytes_) + " bytes (Limits::maxRecordBytes)");
      if (quoted) {
        if (c < 0) throw Error(path_ + ":" + std::to_string(fieldLine) + ": unterminated quoted field");
        if (c == '"') {
          if (in.peek() == '"') {
            field += '"';
            in.get();
          } else {
            quoted = false;
          }
        } else {
          if (c == '\n') ++line_;
          field += static_cast<char>(c);
        }
        continue;
      }
      switch (c) {
        case '"':
          if (!field.empty() || wasQuoted)
            throw Error(path_ + ":" + std::to_string(line_) + ": stray quote inside an unquoted field");
          quoted = wasQuoted = any = true;
          break;
        case ',':
          any = true;
          endField();
          break;
        case '\r':
          if (in.peek() == '\n') break;
          [[fallthrough]];
        case '\n':
        case -1:
          if (c != -1) ++line_;
          if (!any && field.empty() && fields.empty()) return false;  // blank line
          endField();
          return true;
        default:
          if (wasQuoted) throw Error(path_ + ":" + std::to_string(line_) + ": text after a closing quote");
          field += static_cast<char>(c);
          any = true;
      }
    }
  }

  std::string path_;
  std::size_t maxRecordBytes_, maxFields_;
  std::size_t line_ = 1, dropped_ = 0;
};

inline std::ptrdiff_t csvColumn(const std::vector<std::string>& header, std::string_view name) {
  for (std::size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return static_cast<std::ptrdiff_t>(i);
  return -1;
}

// The column named `name`, or -1; an Error when the header names it more than once (a
// reader would take the first and silently ignore the others).
inline std::ptrdiff_t csvUniqueColumn(const std::string& path, const std::vector<std::string>& header,
                                      std::string_view name) {
  const std::ptrdiff_t c = csvColumn(header, name);
  if (c >= 0 && std::find(header.begin() + c + 1, header.end(), name) != header.end())
    throw Error(path + ": the header names column '" + std::string(name) + "' more than once");
  return c;
}

inline std::size_t csvRequireColumn(const std::string& path, const std::vector<std::string>& header,
                                    std::string_view name) {
  const std::ptrdiff_t c = csvUniqueColumn(path, header, name);
  if (c < 0) throw Error(path + ": no column '" + std::string(name) + "' in the header");
  return static_cast<std::size_t>(c);
}

inline std::string csvWhere(const std::string& path, std::size_t line, std::size_t row,
                            const std::string& column) {
  return path + ":" + std::to_string(line) + ": row " + std::to_string(row) + ", column '" + column + "'";
}

}  // namespace detail

/// A CSV file read whole (see CsvReader for the format): for small files and tests.
struct CsvTable {
  std::string path;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::vector<std::vector<std::size_t>> lines;  ///< start line of each field of each row

  /// Index of the column named `name`, or -1; throws naming the file and the column
  /// when the header names it more than once.
  std::ptrdiff_t column(std::string_view name) const { return detail::csvUniqueColumn(path, header, name); }
  /// Index of the column named `name`; throws naming the file when it is absent or
  /// named more than once.
  std::size_t requireColumn(std::string_view name) const { return detail::csvRequireColumn(path, header, name); }
  /// "path:line: row R, column 'name'" for data row `row` (0-based) and column `col`.
  std::string where(std::size_t row, std::size_t col) const {
    return detail::csvWhere(path, lines[row][col], row, header[col]);
  }
};

/// One data record of a CsvReader.
struct CsvRecord {
  std::size_t row = 0;                ///< 0-based data row
  std::vector<std::string> fields;    ///< one per header column
  std::vector<std::size_t> lines;     ///< 1-based line each field starts on
};

/// Reads a CSV file one record at a time in memory bounded by the longest record, as
/// the public repository's files are written by pandas `to_csv`: RFC 4180 quoting,
/// quoted cells may span lines (numpy arrays printed by pandas do), CRLF or LF line
/// ends, blank lines skipped. The first record is the header; every data record must
/// have as many fields. Any readable file but a directory is accepted (a pipe too).
class CsvReader {
 public:
  explicit CsvReader(const std::string& path, const Limits& limits = {})
      : path_(path), parser_(path, limits.maxRecordBytes, limits.maxColumns) {
    // O_NONBLOCK: opening a FIFO without a writer must not block (it then reads as
    // empty); reads block as usual once it is cleared.
    if (path.find('\0') != std::string::npos) throw Error("a CSV path with an embedded NUL byte");
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
    if (fd < 0) throw Error(path + ": cannot open for reading: " + std::strerror(errno));
    ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) & ~O_NONBLOCK);
    struct stat st;
    if (::fstat(fd, &st) != 0 || S_ISDIR(st.st_mode)) {
      ::close(fd);
      throw Error(path + ": is a directory, not a CSV file");
    }
    readHeader([&] { return std::make_unique<detail::CsvSource>(fd, path); });
  }
  /// Reads `text`; `path` is only used in messages.
  CsvReader(std::string_view text, std::string path, const Limits& limits = {})
      : path_(std::move(path)), parser_(path_, limits.maxRecordBytes, limits.maxColumns) {
    readHeader([&] { return std::make_unique<detail::CsvSource>(text); });
  }

  const std::string& path() const { return path_; }
  const std::vector<std::string>& header() const { return header_; }
  /// Data rows read so far.
  std::size_t rows() const { return rows_; }

  /// Index of the column named `name`, or -1; throws naming the file and the column
  /// when the header names it more than once.
  std::ptrdiff_t column(std::string_view name) const { return detail::csvUniqueColumn(path_, header_, name); }
  /// Index of the column named `name`; throws naming the file when it is absent or
  /// named more than once.
  std::size_t requireColumn(std::string_view name) const { return detail::csvRequireColumn(path_, header_, name); }

  /// Reads the next data record into `r` (its buffers are reused); false at the end.
  bool next(CsvRecord& r) {
    return detail::asError(path_, [&] {
      if (!parser_.next(*source_, r.fields, r.lines)) return false;
      r.row = rows_++;
      if (r.fields.size() != header_.size() || parser_.dropped())
        throw Error(path_ + ":" + std::to_string(r.lines[0]) + ": row " + std::to_string(r.row) + " has " +
                    std::to_string(r.fields.size() + parser_.dropped()) + " fields, the header has " +
                    std::to_string(header_.size()));
      return true;
    });
  }

  /// "path:line: row R, column 'name'" for field `col` of `r`.
  std::string where(const CsvRecord& r, std::size_t col) const {
    return detail::csvWhere(path_, r.lines[col], r.row, header_[col]);
  }

 private:
  // Makes the source, then reads the header; a UTF-8 byte-order mark (spreadsheet
  // exports) is not part of the first column's name.
  template <typename MakeSource>
  void readHeader(MakeSource&& make) {
    detail::asError(path_, [&] {
      source_ = make();
      std::vector<std::size_t> lines;
      if (!parser_.next(*source_, header_, lines)) throw Error(path_ + ": empty file, no header");
      if (parser_.dropped())
        throw Error(path_ + ":" + std::to_string(lines[0]) + ": a header of " +
                    std::to_string(header_.size() + parser_.dropped()) + " columns exceeds the limit of " +
                    std::to_string(header_.size()) + " (Limits::maxColumns)");
      parser_.setMaxFields(header_.size());
      if (!header_.empty() && header_[0].rfind("\xEF\xBB\xBF", 0) == 0) header_[0].erase(0, 3);
    });
  }

  std::string path_;
  std::vector<std::string> header_;
  detail::CsvRecordParser parser_;
  std::unique_ptr<detail::CsvSource> source_;
  std::size_t rows_ = 0;
};

namespace detail {
inline CsvTable readTable(CsvReader& in) {
  CsvTable t;
  t.path = in.path();
  t.header = in.header();
  CsvRecord r;
  while (in.next(r)) {
    detail::asError(t.path, [&] {
      t.rows.push_back(std::move(r.fields));
      t.lines.push_back(std::move(r.lines));
    });
  }
  return t;
}
}  // namespace detail

/// Parses CSV text whole; `path` is only used in messages.
inline CsvTable parseCsv(std::string_view text, std::string path, const Limits& limits = {}) {
  CsvReader in(text, std::move(path), limits);
  return detail::readTable(in);
}

/// Reads and parses a CSV file whole (CsvReader streams it instead).
inline CsvTable readCsv(const std::string& path, const Limits& limits = {}) {
  CsvReader in(path, limits);
  return detail::readTable(in);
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

}  // namespace bboxpred

BBOXPRED_WARNINGS_POP
