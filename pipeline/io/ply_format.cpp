#include "pipeline/io/ply_format.h"

#include "pipeline/io/text_fields.h"

#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <sstream>

namespace gmmx::io::ply {
namespace {

[[noreturn]] void fail(const std::string& file, const std::string& what) {
  throw FormatError(file + ": " + what);
}

bool parse_size(std::string_view s, std::size_t* out) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

template <class T>
T load(const char* p, bool swap) {
  T v;
  if constexpr (sizeof(T) == 1) {
    std::memcpy(&v, p, 1);
  } else {
    unsigned char b[sizeof(T)];
    std::memcpy(b, p, sizeof(T));
    if (swap)
      for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
    std::memcpy(&v, b, sizeof(T));
  }
  return v;
}

double load_binary(Type t, const char* p, bool swap) {
  switch (t) {
    case Type::Int8: return load<std::int8_t>(p, swap);
    case Type::UInt8: return load<std::uint8_t>(p, swap);
    case Type::Int16: return load<std::int16_t>(p, swap);
    case Type::UInt16: return load<std::uint16_t>(p, swap);
    case Type::Int32: return load<std::int32_t>(p, swap);
    case Type::UInt32: return load<std::uint32_t>(p, swap);
    case Type::Float32: return static_cast<double>(load<float>(p, swap));
    case Type::Float64: return load<double>(p, swap);
  }
  return 0.0;
}

bool is_integer(Type t) { return t != Type::Float32 && t != Type::Float64; }

/// The range of an integer type, for ascii values (which carry no width of their own).
void integer_range(Type t, double* lo, double* hi) {
  switch (t) {
    case Type::Int8: *lo = -128.0, *hi = 127.0; return;
    case Type::UInt8: *lo = 0.0, *hi = 255.0; return;
    case Type::Int16: *lo = -32768.0, *hi = 32767.0; return;
    case Type::UInt16: *lo = 0.0, *hi = 65535.0; return;
    case Type::Int32: *lo = -2147483648.0, *hi = 2147483647.0; return;
    default: *lo = 0.0, *hi = 4294967295.0; return;
  }
}

const char* type_name(Type t) {
  switch (t) {
    case Type::Int8: return "char";
    case Type::UInt8: return "uchar";
    case Type::Int16: return "short";
    case Type::UInt16: return "ushort";
    case Type::Int32: return "int";
    case Type::UInt32: return "uint";
    case Type::Float32: return "float";
    case Type::Float64: return "double";
  }
  return "?";
}

/// Fewest bytes a row of e can take: every binary scalar and list count at its size (lists may be
/// empty), or 2 characters per ascii value (a digit and a separator).
std::size_t min_row_bytes(const Element& e, Format f) {
  std::size_t n = 0;
  for (const auto& p : e.properties) n += f == Format::Ascii ? 2 : type_size(p.is_list ? p.count_type : p.type);
  return n;
}

/// Cursor over the body: ascii tokens (with line numbers) or binary bytes.
class Cursor {
 public:
  Cursor(std::string_view body, Format format, const std::string& file, std::size_t first_line)
      : body_(body), format_(format), file_(file), line_(first_line) {
    swap_ = (format == Format::BinaryBigEndian) != (std::endian::native == std::endian::big);
  }

  double next(Type t, const Element& e, std::size_t row) {
    if (format_ == Format::Ascii) {
      const std::string_view tok = token(e, row);
      double v = 0.0;
      const char* b = tok.data();
      const char* end = tok.data() + tok.size();
      if (b != end && *b == '+') ++b;
      const auto r = std::from_chars(b, end, v);
      if (r.ec != std::errc() || r.ptr != end)
        fail(file_, "line " + std::to_string(line_) + ": '" + printable(tok) + "' is not a number (element " +
                        e.name + " row " + std::to_string(row) + ")");
      double lo = 0.0, hi = 0.0;
      if (is_integer(t)) integer_range(t, &lo, &hi);
      if (is_integer(t) && (!std::isfinite(v) || v != std::floor(v) || v < lo || v > hi))
        fail(file_, "line " + std::to_string(line_) + ": '" + printable(tok) + "' is not a " + type_name(t) +
                        " (element " + e.name + " row " + std::to_string(row) + ")");
      return v;
    }
    const std::size_t n = type_size(t);
    if (body_.size() - pos_ < n)
      fail(file_, "truncated binary data in element " + e.name + " row " + std::to_string(row) + " of " +
                      std::to_string(e.count));
    const double v = load_binary(t, body_.data() + pos_, swap_);
    pos_ += n;
    return v;
  }

  /// Remaining non-whitespace content (ascii) or bytes (binary) after the body was read.
  void expect_end() {
    if (format_ == Format::Ascii) {
      while (pos_ < body_.size()) {
        const char c = body_[pos_];
        if (c != ' ' && c != '\t' && c != '\r' && c != '\n')
          fail(file_, "line " + std::to_string(line_) + ": data after the last declared element");
        if (c == '\n') ++line_;
        ++pos_;
      }
    } else if (pos_ != body_.size()) {
      fail(file_, std::to_string(body_.size() - pos_) + " bytes of data after the last declared element");
    }
  }

 private:
  std::string_view token(const Element& e, std::size_t row) {
    while (pos_ < body_.size()) {
      const char c = body_[pos_];
      if (c == '\n') {
        ++line_;
      } else if (c != ' ' && c != '\t' && c != '\r') {
        break;
      }
      ++pos_;
    }
    if (pos_ >= body_.size())
      fail(file_, "data ends early: element " + e.name + " declares " + std::to_string(e.count) +
                      " rows, row " + std::to_string(row) + " is incomplete or missing");
    const std::size_t start = pos_;
    while (pos_ < body_.size() && body_[pos_] != ' ' && body_[pos_] != '\t' && body_[pos_] != '\r' &&
           body_[pos_] != '\n')
      ++pos_;
    return body_.substr(start, pos_ - start);
  }

  std::string_view body_;
  Format format_;
  const std::string& file_;
  std::size_t line_;
  std::size_t pos_ = 0;
  bool swap_ = false;
};

}  // namespace

bool parse_type(std::string_view n, Type* out) {
  struct Name {
    const char* name;
    Type type;
  };
  static constexpr Name kNames[] = {
      {"char", Type::Int8},      {"int8", Type::Int8},       {"uchar", Type::UInt8},    {"uint8", Type::UInt8},
      {"short", Type::Int16},    {"int16", Type::Int16},     {"ushort", Type::UInt16},  {"uint16", Type::UInt16},
      {"int", Type::Int32},      {"int32", Type::Int32},     {"uint", Type::UInt32},    {"uint32", Type::UInt32},
      {"float", Type::Float32},  {"float32", Type::Float32}, {"double", Type::Float64}, {"float64", Type::Float64},
  };
  for (const auto& k : kNames)
    if (n == k.name) {
      *out = k.type;
      return true;
    }
  return false;
}

std::size_t type_size(Type t) {
  switch (t) {
    case Type::Int8:
    case Type::UInt8: return 1;
    case Type::Int16:
    case Type::UInt16: return 2;
    case Type::Int32:
    case Type::UInt32:
    case Type::Float32: return 4;
    case Type::Float64: return 8;
  }
  return 0;
}

int Element::find(std::string_view n) const {
  for (std::size_t i = 0; i < properties.size(); ++i)
    if (properties[i].name == n) return static_cast<int>(i);
  return -1;
}

int Header::find(std::string_view n) const {
  for (std::size_t i = 0; i < elements.size(); ++i)
    if (elements[i].name == n) return static_cast<int>(i);
  return -1;
}

Header parse_header(std::string_view data, const std::string& file) {
  Header h;
  LineReader lines(data);
  bool have_format = false;
  bool ended = false;
  std::string_view line;
  if (!lines.next(&line) || split_fields(line).size() != 1 || split_fields(line)[0] != "ply")
    fail(file, "not a PLY file (the first line must be 'ply')");
  while (lines.next(&line)) {
    const auto tok = split_fields(line);
    const std::string where = "header line " + std::to_string(lines.line_no()) + ": ";
    if (tok.empty()) continue;
    if (tok[0] == "comment" || tok[0] == "obj_info") continue;
    if (tok[0] == "end_header") {
      ended = true;
      break;
    }
    if (tok[0] == "format") {
      if (tok.size() != 3) fail(file, where + "expected 'format <ascii|binary_little_endian|binary_big_endian> 1.0'");
      if (tok[1] == "ascii") h.format = Format::Ascii;
      else if (tok[1] == "binary_little_endian") h.format = Format::BinaryLittleEndian;
      else if (tok[1] == "binary_big_endian") h.format = Format::BinaryBigEndian;
      else fail(file, where + "unknown format '" + printable(tok[1]) + "'");
      if (tok[2] != "1.0") fail(file, where + "unsupported PLY version '" + printable(tok[2]) + "'");
      have_format = true;
    } else if (tok[0] == "element") {
      Element e;
      if (tok.size() != 3 || !parse_size(tok[2], &e.count))
        fail(file, where + "expected 'element <name> <count>'");
      e.name = printable(tok[1]);
      if (h.find(e.name) >= 0) fail(file, where + "element '" + e.name + "' declared twice");
      h.elements.push_back(std::move(e));
    } else if (tok[0] == "property") {
      if (h.elements.empty()) fail(file, where + "property before any element");
      Property p;
      if (tok.size() >= 2 && tok[1] == "list") {
        if (tok.size() != 5) fail(file, where + "expected 'property list <count type> <item type> <name>'");
        p.is_list = true;
        if (!parse_type(tok[2], &p.count_type)) fail(file, where + "unknown type '" + printable(tok[2]) + "'");
        if (!is_integer(p.count_type)) fail(file, where + "list count type must be an integer type");
        if (!parse_type(tok[3], &p.type)) fail(file, where + "unknown type '" + printable(tok[3]) + "'");
        p.name = printable(tok[4]);
      } else {
        if (tok.size() != 3) fail(file, where + "expected 'property <type> <name>'");
        if (!parse_type(tok[1], &p.type)) fail(file, where + "unknown type '" + printable(tok[1]) + "'");
        p.name = printable(tok[2]);
      }
      Element& e = h.elements.back();
      if (e.find(p.name) >= 0) fail(file, where + "property '" + p.name + "' declared twice in element " + e.name);
      e.properties.push_back(std::move(p));
    } else {
      fail(file, where + "unknown header keyword '" + printable(tok[0]) + "'");
    }
  }
  if (!ended) fail(file, "header has no end_header line (file truncated?)");
  if (!have_format) fail(file, "header has no format line");
  // Declared rows against the body's size (the last ascii value may end without a separator).
  std::size_t body = data.size() - lines.pos() + (h.format == Format::Ascii ? 1 : 0);
  for (const auto& e : h.elements) {
    if (e.count > 0 && e.properties.empty()) fail(file, "element " + e.name + " has rows but no properties");
    const std::size_t row_bytes = min_row_bytes(e, h.format);
    check_count(e.count, body, row_bytes, 0, nullptr, file, "rows of element " + e.name);
    body -= e.count * row_bytes;
  }
  h.body_offset = lines.pos();
  return h;
}

void read_body(std::string_view data, const Header& header, const std::string& file,
               const std::function<bool(std::size_t)>& wanted, const RowFn& fn) {
  // The line number of the first body line, for ascii error messages.
  std::size_t first_line = 1;
  for (std::size_t i = 0; i < header.body_offset && i < data.size(); ++i)
    if (data[i] == '\n') ++first_line;
  std::size_t last_wanted = 0;
  bool any = false;
  for (std::size_t e = 0; e < header.elements.size(); ++e)
    if (wanted(e)) {
      last_wanted = e;
      any = true;
    }
  if (!any) return;
  Cursor cur(data.substr(std::min(header.body_offset, data.size())), header.format, file, first_line);
  std::vector<double> scalars;
  std::vector<std::vector<double>> lists;
  for (std::size_t ei = 0; ei <= last_wanted; ++ei) {
    const Element& e = header.elements[ei];
    const bool want = wanted(ei);
    scalars.assign(e.properties.size(), 0.0);
    lists.assign(e.properties.size(), {});
    for (std::size_t row = 0; row < e.count; ++row) {
      for (std::size_t pi = 0; pi < e.properties.size(); ++pi) {
        const Property& p = e.properties[pi];
        if (!p.is_list) {
          scalars[pi] = cur.next(p.type, e, row);
          continue;
        }
        // An integer in the count type's range (ascii values are range-checked by the cursor).
        const double n = cur.next(p.count_type, e, row);
        if (n < 0) fail(file, "negative list length in element " + e.name + " row " + std::to_string(row));
        // Each item takes at least one byte (binary) or two characters (ascii), so a length larger
        // than the file is corrupt; checking here avoids a huge allocation before the read fails.
        if (n > static_cast<double>(data.size()))
          fail(file, "list length " + std::to_string(static_cast<std::uint64_t>(n)) + " in element " + e.name +
                         " row " + std::to_string(row) + " exceeds the file size");
        auto& items = lists[pi];
        items.resize(static_cast<std::size_t>(n));
        for (auto& v : items) v = cur.next(p.type, e, row);
      }
      if (want) fn(ei, row, scalars, lists);
    }
  }
  if (last_wanted + 1 == header.elements.size()) cur.expect_end();
}

}  // namespace gmmx::io::ply
