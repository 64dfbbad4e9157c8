// PCD v0.7 point clouds (ascii, binary, binary_compressed with LZF): see pipeline/io/pcd_format.h.
#include "pipeline/io/pcd_format.h"

#include <bit>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string_view>

#include "pipeline/io/cloud_codec.h"
#include "pipeline/io/lzf.h"
#include "pipeline/io/text_fields.h"

namespace gmmx::io {
namespace {

using namespace detail;  // the codecs' shared helpers (pipeline/io/cloud_codec.h)

bool parse_size(std::string_view s, std::size_t* v) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size() && !s.empty();
}

/// A 3-byte LZF back reference copies at most 264 bytes: no LZF data expands more than 88 times.
constexpr std::size_t kLzfMaxExpansion = 88;

struct PcdField {
  std::string name;
  std::size_t size = 4;
  char type = 'F';
  std::size_t count = 1;
  std::size_t offset = 0;  ///< bytes from the start of a point record (binary)
  std::size_t column = 0;  ///< first token of the field on an ascii line
};

double pcd_value(const char* p, char type, std::size_t size) {
  switch (type) {
    case 'F':
      if (size == 4) {
        float v;
        std::memcpy(&v, p, 4);
        return static_cast<double>(v);
      } else {
        double v;
        std::memcpy(&v, p, 8);
        return v;
      }
    case 'I':
      switch (size) {
        case 1: { std::int8_t v; std::memcpy(&v, p, 1); return v; }
        case 2: { std::int16_t v; std::memcpy(&v, p, 2); return v; }
        case 4: { std::int32_t v; std::memcpy(&v, p, 4); return v; }
        default: { std::int64_t v; std::memcpy(&v, p, 8); return static_cast<double>(v); }
      }
    default:
      switch (size) {
        case 1: { std::uint8_t v; std::memcpy(&v, p, 1); return v; }
        case 2: { std::uint16_t v; std::memcpy(&v, p, 2); return v; }
        case 4: { std::uint32_t v; std::memcpy(&v, p, 4); return v; }
        default: { std::uint64_t v; std::memcpy(&v, p, 8); return static_cast<double>(v); }
      }
  }
}

}  // namespace

PointCloud read_pcd(const std::string& data, const std::string& file) {
  static_assert(std::endian::native == std::endian::little, "PCD binary data is little-endian; this reader assumes a little-endian host");
  LineReader lines(data);
  std::vector<PcdField> fields;
  std::vector<std::size_t> sizes, counts;
  std::vector<char> types;
  bool have_fields = false, have_size = false, have_type = false, have_count = false, have_width = false;
  bool have_height = false, have_points = false;
  std::size_t width = 0, height = 1, points = 0;
  std::string encoding;
  std::string_view line;
  while (lines.next(&line)) {
    const std::string where = "header line " + std::to_string(lines.line_no()) + ": ";
    const auto tok = split_fields(line);
    if (tok.empty() || tok[0][0] == '#') continue;
    const std::string key = printable(tok[0]);
    auto sizes_of = [&](std::vector<std::size_t>* out) {
      out->clear();
      for (std::size_t i = 1; i < tok.size(); ++i) {
        std::size_t v = 0;
        if (!parse_size(tok[i], &v)) fail(file, where + key + ": '" + printable(tok[i]) + "' is not a count");
        out->push_back(v);
      }
    };
    if (key == "VERSION") {
      // 0.7 is the current version; .5 and .6 files share the layout this reader needs.
      if (tok.size() != 2) fail(file, where + "expected 'VERSION <v>'");
    } else if (key == "FIELDS" || key == "COLUMNS") {
      if (tok.size() < 2) fail(file, where + "FIELDS lists no fields");
      fields.clear();
      for (std::size_t i = 1; i < tok.size(); ++i) {
        PcdField f;
        f.name = printable(tok[i]);
        if (f.name != "_")
          for (const auto& g : fields)
            if (g.name == f.name) fail(file, where + "field '" + f.name + "' listed twice");
        fields.push_back(f);
      }
      have_fields = true;
    } else if (key == "SIZE") {
      sizes_of(&sizes);
      have_size = true;
    } else if (key == "TYPE") {
      types.clear();
      for (std::size_t i = 1; i < tok.size(); ++i) {
        if (tok[i].size() != 1 || (tok[i][0] != 'F' && tok[i][0] != 'I' && tok[i][0] != 'U'))
          fail(file, where + "unknown field type '" + printable(tok[i]) + "' (expected F, I or U)");
        types.push_back(tok[i][0]);
      }
      have_type = true;
    } else if (key == "COUNT") {
      sizes_of(&counts);
      have_count = true;
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      std::size_t v = 0;
      if (tok.size() != 2 || !parse_size(tok[1], &v)) fail(file, where + "expected '" + key + " <count>'");
      if (key == "WIDTH") width = v, have_width = true;
      else if (key == "HEIGHT") height = v, have_height = true;
      else points = v, have_points = true;
    } else if (key == "VIEWPOINT") {
      if (tok.size() != 8) fail(file, where + "VIEWPOINT needs 7 numbers (tx ty tz qw qx qy qz)");
      for (std::size_t i = 1; i < 8; ++i) {
        double v;
        if (!parse_double(tok[i], &v)) fail(file, where + "VIEWPOINT value '" + printable(tok[i]) + "' is not a number");
      }
    } else if (key == "DATA") {
      if (tok.size() != 2) fail(file, where + "expected 'DATA ascii|binary|binary_compressed'");
      encoding = printable(tok[1]);
      if (encoding != "ascii" && encoding != "binary" && encoding != "binary_compressed")
        fail(file, where + "unknown DATA encoding '" + encoding + "'");
      break;
    } else {
      fail(file, where + "unknown header keyword '" + key + "'");
    }
  }
  if (encoding.empty()) fail(file, "header has no DATA line (not a PCD file, or truncated)");
  if (!have_fields) fail(file, "header has no FIELDS line");
  if (!have_size) fail(file, "header has no SIZE line");
  if (!have_type) fail(file, "header has no TYPE line");
  if (!have_width) fail(file, "header has no WIDTH line");
  if (!have_count) counts.assign(fields.size(), 1);
  if (sizes.size() != fields.size() || types.size() != fields.size() || counts.size() != fields.size())
    fail(file, "header lists " + std::to_string(fields.size()) + " FIELDS but " + std::to_string(sizes.size()) +
                   " SIZE, " + std::to_string(types.size()) + " TYPE and " + std::to_string(counts.size()) +
                   " COUNT entries");
  (void)have_height;
  if (height == 0 && width != 0) fail(file, "HEIGHT is 0");
  if (width != 0 && height > std::numeric_limits<std::size_t>::max() / width) fail(file, "WIDTH*HEIGHT overflows");
  if (!have_points) points = width * height;
  if (points != width * height)
    fail(file, "header declares POINTS " + std::to_string(points) + " but WIDTH*HEIGHT = " + std::to_string(width) +
                   "*" + std::to_string(height) + " = " + std::to_string(width * height));
  check_count(points, kUnbounded, 0, input_limits().max_points, "max_points", file, "points");

  std::size_t point_size = 0, columns = 0;
  int ix = -1, iy = -1, iz = -1, ii = -1;
  for (std::size_t f = 0; f < fields.size(); ++f) {
    auto& fd = fields[f];
    fd.size = sizes[f];
    fd.type = types[f];
    fd.count = counts[f];
    const bool ok = (fd.type == 'F') ? (fd.size == 4 || fd.size == 8)
                                     : (fd.size == 1 || fd.size == 2 || fd.size == 4 || fd.size == 8);
    if (!ok)
      fail(file, "field '" + fd.name + "' has TYPE " + std::string(1, fd.type) + " with SIZE " +
                     std::to_string(fd.size) + " (F takes 4 or 8, I/U take 1, 2, 4 or 8)");
    if (fd.count == 0) fail(file, "field '" + fd.name + "' has COUNT 0");
    if (fd.count > (1u << 20)) fail(file, "field '" + fd.name + "' has an implausible COUNT " + std::to_string(fd.count));
    fd.offset = point_size;
    fd.column = columns;
    point_size += fd.size * fd.count;
    columns += fd.count;
    if (fd.name == "x") ix = static_cast<int>(f);
    if (fd.name == "y") iy = static_cast<int>(f);
    if (fd.name == "z") iz = static_cast<int>(f);
    if (fd.name == "intensity") ii = static_cast<int>(f);
  }
  if (ix < 0 || iy < 0 || iz < 0) fail(file, "FIELDS must include x, y and z");
  for (int f : {ix, iy, iz})
    if (fields[static_cast<std::size_t>(f)].count != 1)
      fail(file, "field '" + fields[static_cast<std::size_t>(f)].name + "' has COUNT " +
                     std::to_string(fields[static_cast<std::size_t>(f)].count) + "; coordinates need COUNT 1");

  PointCloud cloud;
  const bool with_intensity = ii >= 0;
  // Each row's x y z [intensity], as double, before the non-finite filter.
  std::vector<float> xyz;
  std::vector<float> inten;
  std::size_t row_index = 0;
  auto keep = [&](double x, double y, double z, double in) {
    const std::size_t row = row_index++;
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) {
      ++cloud.dropped_non_finite;  // PCD's no-return rows
      return;
    }
    float c[3];
    if (!to_coordinate(x, &c[0]) || !to_coordinate(y, &c[1]) || !to_coordinate(z, &c[2])) fail_coordinate(file, "point", row);
    xyz.insert(xyz.end(), c, c + 3);
    if (with_intensity) inten.push_back(to_intensity(in, file, row));
  };
  const std::size_t body = lines.pos();
  const std::size_t remaining = data.size() - body;
  if (encoding == "ascii") {
    // A value takes at least 2 bytes (a digit and a separator, or the last line's end).
    if (points > 0) {
      check_count(columns, remaining + 1, 2, kUnbounded, nullptr, file, "values a point");
      check_count(points, (remaining + 1) / (2 * columns), 1, kUnbounded, nullptr, file, "points of " +
                  std::to_string(columns) + " values");
    }
    xyz.reserve(points * 3);
    std::size_t row = 0;
    std::vector<double> vals(points > 0 ? columns : 0);  // columns was checked against the data only if points > 0
    while (lines.next(&line)) {
      const auto tok = split_fields(line);
      if (tok.empty()) continue;
      if (row == points)
        fail(file, "line " + std::to_string(lines.line_no()) + ": data has more rows than the declared POINTS " +
                       std::to_string(points));
      if (tok.size() != columns)
        fail(file, "line " + std::to_string(lines.line_no()) + ": " + std::to_string(tok.size()) +
                       " values, the header declares " + std::to_string(columns) + " per point");
      for (std::size_t c = 0; c < columns; ++c)
        if (!parse_double(tok[c], &vals[c]))
          fail(file, "line " + std::to_string(lines.line_no()) + ": '" + printable(tok[c]) + "' is not a number");
      keep(vals[fields[static_cast<std::size_t>(ix)].column], vals[fields[static_cast<std::size_t>(iy)].column],
           vals[fields[static_cast<std::size_t>(iz)].column],
           with_intensity ? vals[fields[static_cast<std::size_t>(ii)].column] : 0.0);
      ++row;
    }
    if (row != points)
      fail(file, "data shorter than declared: " + std::to_string(row) + " rows, the header declares POINTS " +
                     std::to_string(points));
  } else {
    std::string decompressed;
    const char* base = nullptr;
    bool soa = false;  // binary_compressed stores each field's values contiguously
    if (point_size != 0 && points > std::numeric_limits<std::size_t>::max() / point_size) fail(file, "data size overflows");
    const std::size_t need = points * point_size;
    if (encoding == "binary") {
      const std::size_t have = data.size() - body;
      if (have < need)
        fail(file, "data shorter than declared: " + std::to_string(have) + " bytes after the header, " +
                       std::to_string(points) + " points of " + std::to_string(point_size) + " bytes need " +
                       std::to_string(need));
      if (have > need)
        fail(file, std::to_string(have - need) + " bytes after the declared " + std::to_string(points) +
                       " points (wrong WIDTH/HEIGHT/POINTS?)");
      base = data.data() + body;
    } else {
      if (data.size() - body < 8) fail(file, "binary_compressed data truncated: no size header");
      std::uint32_t csize = 0, usize = 0;
      std::memcpy(&csize, data.data() + body, 4);
      std::memcpy(&usize, data.data() + body + 4, 4);
      const std::size_t have = data.size() - body - 8;
      if (csize > have)
        fail(file, "binary_compressed data truncated: " + std::to_string(have) + " bytes, the size header declares " +
                       std::to_string(csize));
      if (usize != need)
        fail(file, "binary_compressed uncompressed size " + std::to_string(usize) + " does not match " +
                       std::to_string(points) + " points of " + std::to_string(point_size) + " bytes (" +
                       std::to_string(need) + ")");
      if (usize / kLzfMaxExpansion > csize)
        fail(file, "binary_compressed: " + std::to_string(usize) + " uncompressed bytes cannot come from " +
                       std::to_string(csize) + " compressed bytes (LZF expands at most " +
                       std::to_string(kLzfMaxExpansion) + " times)");
      check_count(need, kUnbounded, 0, input_limits().max_bytes, "max_bytes", file, "uncompressed bytes");
      decompressed = lzf_decompress(data.data() + body + 8, csize, need, file);
      base = decompressed.data();
      soa = true;
    }
    xyz.reserve(points * 3);
    const auto& fx = fields[static_cast<std::size_t>(ix)];
    const auto& fy = fields[static_cast<std::size_t>(iy)];
    const auto& fz = fields[static_cast<std::size_t>(iz)];
    auto at = [&](const PcdField& f, std::size_t i) {
      return soa ? base + points * f.offset + i * f.size * f.count : base + i * point_size + f.offset;
    };
    for (std::size_t i = 0; i < points; ++i) {
      const double in = with_intensity ? pcd_value(at(fields[static_cast<std::size_t>(ii)], i),
                                                   fields[static_cast<std::size_t>(ii)].type,
                                                   fields[static_cast<std::size_t>(ii)].size)
                                       : 0.0;
      keep(pcd_value(at(fx, i), fx.type, fx.size), pcd_value(at(fy, i), fy.type, fy.size),
           pcd_value(at(fz, i), fz.type, fz.size), in);
    }
  }
  cloud.points = Eigen::Map<const Points>(xyz.data(), 3, static_cast<Eigen::Index>(xyz.size() / 3));
  cloud.intensity = std::move(inten);
  return cloud;
}

std::string write_pcd(const PointCloud& cloud, PcdEncoding enc) {
  const std::size_t n = static_cast<std::size_t>(cloud.points.cols());
  const bool wi = !cloud.intensity.empty();
  std::string out = "# .PCD v0.7 - Point Cloud Data file format (written by gmmx)\nVERSION 0.7\n";
  out += wi ? "FIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
            : "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n";
  out += "WIDTH " + std::to_string(n) + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " + std::to_string(n) + "\n";
  const std::size_t nf = wi ? 4 : 3;
  auto value = [&](std::size_t i, std::size_t f) { return f < 3 ? cloud.points(static_cast<Eigen::Index>(f), static_cast<Eigen::Index>(i)) : cloud.intensity[i]; };
  if (enc == PcdEncoding::Ascii) {
    out += "DATA ascii\n";
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t f = 0; f < nf; ++f) {
        if (f) out += ' ';
        const float v = value(i, f);
        if (std::isnan(v)) out += "nan";
        else if (std::isinf(v)) out += v > 0 ? "inf" : "-inf";
        else append_float(&out, v);
      }
      out += '\n';
    }
  } else if (enc == PcdEncoding::Binary) {
    out += "DATA binary\n";
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t f = 0; f < nf; ++f) append_binary(&out, value(i, f), false);
  } else {
    out += "DATA binary_compressed\n";
    std::string soa;
    soa.reserve(n * nf * 4);
    for (std::size_t f = 0; f < nf; ++f)
      for (std::size_t i = 0; i < n; ++i) append_binary(&soa, value(i, f), false);
    const std::string c = lzf_compress(soa);
    if (soa.size() > std::numeric_limits<std::uint32_t>::max())
      throw std::invalid_argument("write_point_cloud: cloud too large for PCD binary_compressed (32-bit sizes)");
    append_binary(&out, static_cast<std::uint32_t>(c.size()), false);
    append_binary(&out, static_cast<std::uint32_t>(soa.size()), false);
    out += c;
  }
  return out;
}

}  // namespace gmmx::io
