#pragma once
// Tokenising the text formats (PCD and PLY headers, XYZ, OBJ, pose files, scan lists).

#include <cstddef>
#include <string_view>
#include <vector>

namespace gmmx::io {

/// Splits text into lines (without the '\n'; a last line without one counts), numbering them from
/// 1 and keeping the byte offset after the line last read.
class LineReader {
 public:
  explicit LineReader(std::string_view data) : data_(data) {}
  bool next(std::string_view* line) {
    if (pos_ >= data_.size()) return false;
    const std::size_t nl = data_.find('\n', pos_);
    const std::size_t end = nl == std::string_view::npos ? data_.size() : nl;
    *line = data_.substr(pos_, end - pos_);
    pos_ = nl == std::string_view::npos ? data_.size() : nl + 1;
    ++line_no_;
    return true;
  }
  std::size_t pos() const { return pos_; }
  std::size_t line_no() const { return line_no_; }

 private:
  std::string_view data_;
  std::size_t pos_ = 0;
  std::size_t line_no_ = 0;
};

/// The line up to its first '#' (the comments of XYZ, OBJ, pose files and scan lists).
inline std::string_view strip_comment(std::string_view line) { return line.substr(0, line.find('#')); }

/// The fields of one text line, split at spaces, tabs and carriage returns (and commas if `commas`);
/// empty fields are skipped.
std::vector<std::string_view> split_fields(std::string_view line, bool commas = false);

/// Parses the whole of s as a double (std::from_chars, so locale-independent; a leading '+' is
/// allowed). False for an empty string, trailing characters or a value out of range. NaN and inf
/// parse: callers decide whether they are valid.
bool parse_double(std::string_view s, double* v);

}  // namespace gmmx::io
