// Point cloud readers and writers: PCD v0.7 (ascii, binary, binary_compressed/LZF), PLY (ascii,
// binary little/big endian), XYZ text, KITTI .bin, each optionally bzip2-compressed (".bz2").
// Every reader validates the header against the data before it reads a value.
#include "pipeline/io/point_cloud_io.h"

#include "pipeline/io/text_fields.h"

#include <bzlib.h>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string_view>

#include "pipeline/io/ply_format.h"

namespace gmmx::io {
namespace {

[[noreturn]] void fail(const std::string& file, const std::string& what) { throw FormatError(file + ": " + what); }

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string strip_bz2(const std::string& path) {
  return is_bzip2_path(path) ? path.substr(0, path.size() - 4) : path;
}

bool parse_size(std::string_view s, std::size_t* v) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *v);
  return r.ec == std::errc() && r.ptr == s.data() + s.size() && !s.empty();
}

void append_float(std::string* out, float v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);  // shortest representation that round-trips
  out->append(buf, r.ptr);
}

template <class T>
void append_binary(std::string* out, T v, bool swap) {
  unsigned char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (swap) std::reverse(b, b + sizeof(T));
  out->append(reinterpret_cast<const char*>(b), sizeof(T));
}

void check_cloud(const PointCloud& cloud) {
  if (!cloud.intensity.empty() && cloud.intensity.size() != static_cast<std::size_t>(cloud.points.cols()))
    throw std::invalid_argument("write_point_cloud: intensity has " + std::to_string(cloud.intensity.size()) +
                                " values for " + std::to_string(cloud.points.cols()) + " points");
}

void require_finite(const PointCloud& cloud, const std::string& path) {
  for (Eigen::Index i = 0; i < cloud.points.cols(); ++i)
    if (!cloud.points.col(i).allFinite())
      fail(path, "point " + std::to_string(i) +
                     " has a non-finite coordinate; only PCD stores those (as no-return rows)");
}

constexpr std::size_t kUnbounded = std::numeric_limits<std::size_t>::max();
/// A 3-byte LZF back reference copies at most 264 bytes: no LZF data expands more than 88 times.
constexpr std::size_t kLzfMaxExpansion = 88;

[[noreturn]] void fail_coordinate(const std::string& file, const char* what, std::size_t row) {
  fail(file, std::string(what) + " " + std::to_string(row) + " has a coordinate beyond +-" +
                 short_number(input_limits().max_coordinate_m) + " m (the input limit max_coordinate_m)");
}

/// An intensity as stored (float32): a finite value beyond the float range is corruption.
float to_intensity(double v, const std::string& file, std::size_t row) {
  if (std::isfinite(v) && std::abs(v) > static_cast<double>(std::numeric_limits<float>::max()))
    fail(file, "point " + std::to_string(row) + " has an intensity beyond the float32 range");
  return static_cast<float>(v);
}

// ------------------------------------------------------------------------------------------------
// PCD
// ------------------------------------------------------------------------------------------------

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

// ------------------------------------------------------------------------------------------------
// PLY
// ------------------------------------------------------------------------------------------------

PointCloud read_ply(const std::string& data, const std::string& file) {
  const ply::Header h = ply::parse_header(data, file);
  const int ve = h.find("vertex");
  if (ve < 0) fail(file, "no 'vertex' element");
  const ply::Element& v = h.elements[static_cast<std::size_t>(ve)];
  const int px = v.find("x"), py = v.find("y"), pz = v.find("z"), pi = v.find("intensity");
  if (px < 0 || py < 0 || pz < 0) fail(file, "the vertex element needs x, y and z properties");
  for (int p : {px, py, pz, pi})
    if (p >= 0 && v.properties[static_cast<std::size_t>(p)].is_list)
      fail(file, "vertex property '" + v.properties[static_cast<std::size_t>(p)].name + "' is a list, expected a scalar");
  check_count(v.count, kUnbounded, 0, input_limits().max_points, "max_points", file, "vertices");
  PointCloud cloud;
  cloud.points.resize(3, static_cast<Eigen::Index>(v.count));
  if (pi >= 0) cloud.intensity.resize(v.count);
  ply::read_body(
      data, h, file, [ve](std::size_t e) { return e == static_cast<std::size_t>(ve); },
      [&](std::size_t, std::size_t row, const std::vector<double>& s, const std::vector<std::vector<double>>&) {
        const double x = s[static_cast<std::size_t>(px)], y = s[static_cast<std::size_t>(py)],
                     z = s[static_cast<std::size_t>(pz)];
        if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z))
          fail(file, "vertex " + std::to_string(row) + " has a non-finite coordinate (PLY has no no-return rows)");
        float c[3];
        if (!to_coordinate(x, &c[0]) || !to_coordinate(y, &c[1]) || !to_coordinate(z, &c[2]))
          fail_coordinate(file, "vertex", row);
        cloud.points.col(static_cast<Eigen::Index>(row)) << c[0], c[1], c[2];
        if (pi >= 0) cloud.intensity[row] = to_intensity(s[static_cast<std::size_t>(pi)], file, row);
      });
  return cloud;
}

std::string write_ply(const PointCloud& cloud, PlyEncoding enc) {
  const std::size_t n = static_cast<std::size_t>(cloud.points.cols());
  const bool wi = !cloud.intensity.empty();
  std::string out = "ply\nformat ";
  out += to_string(enc);
  out += " 1.0\ncomment written by gmmx\nelement vertex " + std::to_string(n) +
         "\nproperty float x\nproperty float y\nproperty float z\n";
  if (wi) out += "property float intensity\n";
  out += "end_header\n";
  const bool swap = (enc == PlyEncoding::BinaryBigEndian) != (std::endian::native == std::endian::big);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t f = 0; f < (wi ? 4u : 3u); ++f) {
      const float v = f < 3 ? cloud.points(static_cast<Eigen::Index>(f), static_cast<Eigen::Index>(i)) : cloud.intensity[i];
      if (enc == PlyEncoding::Ascii) {
        if (f) out += ' ';
        append_float(&out, v);
      } else {
        append_binary(&out, v, swap);
      }
    }
    if (enc == PlyEncoding::Ascii) out += '\n';
  }
  return out;
}

// ------------------------------------------------------------------------------------------------
// XYZ text and KITTI .bin
// ------------------------------------------------------------------------------------------------

PointCloud read_xyz(const std::string& data, const std::string& file) {
  LineReader lines(data);
  std::string_view line;
  std::vector<float> xyz;
  while (lines.next(&line)) {
    const auto tok = split_fields(strip_comment(line), /*commas=*/true);
    if (tok.empty()) continue;
    if (tok.size() < 3)
      fail(file, "line " + std::to_string(lines.line_no()) + ": expected at least 3 numbers (x y z), found " +
                     std::to_string(tok.size()));
    if (xyz.size() / 3 == input_limits().max_points)
      fail(file, "more points than the input limit max_points = " + std::to_string(input_limits().max_points));
    double v[3];
    for (int c = 0; c < 3; ++c) {
      if (!parse_double(tok[static_cast<std::size_t>(c)], &v[c]))
        fail(file, "line " + std::to_string(lines.line_no()) + ": '" + printable(tok[static_cast<std::size_t>(c)]) +
                       "' is not a number");
      if (!std::isfinite(v[c]))
        fail(file, "line " + std::to_string(lines.line_no()) + ": non-finite coordinate (XYZ has no no-return rows)");
      float f = 0.0f;
      if (!to_coordinate(v[c], &f)) fail_coordinate(file, "line", lines.line_no());
      xyz.push_back(f);
    }
  }
  PointCloud cloud;
  cloud.points = Eigen::Map<const Points>(xyz.data(), 3, static_cast<Eigen::Index>(xyz.size() / 3));
  return cloud;
}

std::string write_xyz(const PointCloud& cloud) {
  std::string out;
  for (Eigen::Index i = 0; i < cloud.points.cols(); ++i) {
    for (int f = 0; f < 3; ++f) {
      if (f) out += ' ';
      append_float(&out, cloud.points(f, i));
    }
    out += '\n';
  }
  return out;
}

PointCloud read_kitti(const std::string& data, const std::string& file) {
  if (data.size() % 16 != 0)
    fail(file, "size " + std::to_string(data.size()) +
                   " bytes is not a multiple of 16 (float32 x y z intensity records): truncated?");
  const std::size_t n = data.size() / 16;
  check_count(n, kUnbounded, 0, input_limits().max_points, "max_points", file, "points");
  PointCloud cloud;
  cloud.points.resize(3, static_cast<Eigen::Index>(n));
  cloud.intensity.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    float r[4];
    std::memcpy(r, data.data() + 16 * i, 16);
    if (!std::isfinite(r[0]) || !std::isfinite(r[1]) || !std::isfinite(r[2]))
      fail(file, "record " + std::to_string(i) + " has a non-finite coordinate (KITTI .bin has no no-return rows)");
    for (int a = 0; a < 3; ++a)
      if (!is_coordinate(static_cast<double>(r[a]))) fail_coordinate(file, "record", i);
    cloud.points.col(static_cast<Eigen::Index>(i)) << r[0], r[1], r[2];
    cloud.intensity[i] = r[3];
  }
  return cloud;
}

std::string write_kitti(const PointCloud& cloud) {
  std::string out;
  out.reserve(static_cast<std::size_t>(cloud.points.cols()) * 16);
  for (Eigen::Index i = 0; i < cloud.points.cols(); ++i) {
    const float r[4] = {cloud.points(0, i), cloud.points(1, i), cloud.points(2, i),
                        cloud.intensity.empty() ? 0.0f : cloud.intensity[static_cast<std::size_t>(i)]};
    out.append(reinterpret_cast<const char*>(r), 16);
  }
  return out;
}

std::string bz2_decompress_impl(const std::string& in, const std::string& file) {
  std::string out;
  std::size_t consumed = 0;
  // A .bz2 file may hold several concatenated streams (like `bzip2 -dc`, decode them all).
  while (consumed < in.size()) {
    bz_stream s{};
    if (BZ2_bzDecompressInit(&s, 0, 0) != BZ_OK) fail(file, "cannot initialise bzip2 decompression");
    s.next_in = const_cast<char*>(in.data() + consumed);
    s.avail_in = static_cast<unsigned>(std::min<std::size_t>(in.size() - consumed, std::numeric_limits<unsigned>::max()));
    int rc = BZ_OK;
    char buf[1 << 16];
    while (rc == BZ_OK) {
      s.next_out = buf;
      s.avail_out = sizeof(buf);
      rc = BZ2_bzDecompress(&s);
      out.append(buf, sizeof(buf) - s.avail_out);
      if (out.size() > input_limits().max_bytes) {
        BZ2_bzDecompressEnd(&s);
        fail(file, "decompresses to more than the input limit max_bytes = " + std::to_string(input_limits().max_bytes) +
                       " bytes");
      }
      if (rc == BZ_OK && s.avail_in == 0 && s.avail_out != 0) {
        BZ2_bzDecompressEnd(&s);
        fail(file, "bzip2 data truncated");
      }
    }
    const std::size_t used = static_cast<std::size_t>(s.next_in - (in.data() + consumed));
    BZ2_bzDecompressEnd(&s);
    if (rc != BZ_STREAM_END) fail(file, "corrupt bzip2 data (libbz2 error " + std::to_string(rc) + ")");
    consumed += used;
  }
  if (in.empty()) fail(file, "empty .bz2 file");
  return out;
}

std::string bz2_compress(const std::string& in, const std::string& file) {
  unsigned int dest = static_cast<unsigned int>(in.size() + in.size() / 100 + 600);
  std::string out(dest, '\0');
  const int rc = BZ2_bzBuffToBuffCompress(out.data(), &dest, const_cast<char*>(in.data()),
                                          static_cast<unsigned int>(in.size()), 9, 0, 0);
  if (rc != BZ_OK) fail(file, "bzip2 compression failed (libbz2 error " + std::to_string(rc) + ")");
  out.resize(dest);
  return out;
}

}  // namespace

PcdEncoding parse_pcd_encoding(std::string_view text) {
  if (text == "ascii") return PcdEncoding::Ascii;
  if (text == "binary") return PcdEncoding::Binary;
  if (text == "binary_compressed") return PcdEncoding::BinaryCompressed;
  throw std::invalid_argument("PCD encoding must be ascii, binary or binary_compressed, got '" + printable(text) + "'");
}

std::string_view to_string(PlyEncoding e) {
  switch (e) {
    case PlyEncoding::Ascii: return "ascii";
    case PlyEncoding::BinaryLittleEndian: return "binary_little_endian";
    case PlyEncoding::BinaryBigEndian: return "binary_big_endian";
  }
  return "binary_little_endian";
}

bool is_bzip2_path(const std::string& path) { return ends_with(lower(path), ".bz2"); }

std::string bzip2_decompress(const std::string& data, const std::string& name) { return bz2_decompress_impl(data, name); }

CloudFormat format_from_path(const std::string& path) {
  const std::string p = lower(strip_bz2(path));
  if (ends_with(p, ".pcd")) return CloudFormat::Pcd;
  if (ends_with(p, ".ply")) return CloudFormat::Ply;
  if (ends_with(p, ".xyz") || ends_with(p, ".txt") || ends_with(p, ".asc") || ends_with(p, ".dat"))
    return CloudFormat::Xyz;
  if (ends_with(p, ".bin")) return CloudFormat::KittiBin;
  fail(path, "unknown point cloud extension (expected .pcd, .ply, .xyz/.txt/.asc/.dat or .bin, optionally .bz2)");
}

std::string read_file_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) fail(path, "cannot open file");
  std::error_code ec;
  if (const auto size = std::filesystem::file_size(path, ec); !ec)
    check_count(static_cast<std::size_t>(size), kUnbounded, 0, input_limits().max_bytes, "max_bytes", path, "bytes");
  std::ostringstream ss;
  ss << f.rdbuf();
  if (f.bad()) fail(path, "read error");
  std::string data = std::move(ss).str();
  return is_bzip2_path(path) ? bzip2_decompress(data, path) : data;
}

PointCloud parse_point_cloud(const std::string& data, CloudFormat format, const std::string& name) {
  switch (format) {
    case CloudFormat::Pcd: return read_pcd(data, name);
    case CloudFormat::Ply: return read_ply(data, name);
    case CloudFormat::Xyz: return read_xyz(data, name);
    case CloudFormat::KittiBin: return read_kitti(data, name);
  }
  fail(name, "unknown format");
}

PointCloud read_point_cloud(const std::string& path) {
  const CloudFormat format = format_from_path(path);
  return parse_point_cloud(read_file_bytes(path), format, path);
}

void write_point_cloud(const std::string& path, const PointCloud& cloud, PcdEncoding pcd, PlyEncoding ply) {
  check_cloud(cloud);
  const CloudFormat format = format_from_path(path);
  if (format != CloudFormat::Pcd) require_finite(cloud, path);
  std::string data;
  switch (format) {
    case CloudFormat::Pcd: data = write_pcd(cloud, pcd); break;
    case CloudFormat::Ply: data = write_ply(cloud, ply); break;
    case CloudFormat::Xyz: data = write_xyz(cloud); break;
    case CloudFormat::KittiBin: data = write_kitti(cloud); break;
  }
  if (is_bzip2_path(path)) data = bz2_compress(data, path);
  write_file_bytes(path, data);
}

void write_file_bytes(const std::string& path, const std::string& data) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) fail(path, "cannot open for writing");
  f.write(data.data(), static_cast<std::streamsize>(data.size()));
  f.close();  // the buffered bytes reach the file here: a full disk shows up on close
  if (!f) fail(path, "write failed (disk full?)");
}

// ------------------------------------------------------------------------------------------------
// LZF (format of liblzf 3.x, which PCL's binary_compressed uses)
//   control byte c < 32:  literal run of c + 1 bytes follows
//   otherwise:            back reference; len = c >> 5 (7 means "add the next byte"), offset high bits
//                         c & 31, then the offset low byte; copies len + 2 bytes from
//                         out - offset - 1 (which may overlap the bytes being written).
// ------------------------------------------------------------------------------------------------

std::string lzf_decompress(const char* in, std::size_t in_size, std::size_t out_size, const std::string& name) {
  std::string out(out_size, '\0');
  const auto* ip = reinterpret_cast<const unsigned char*>(in);
  const auto* const in_end = ip + in_size;
  std::size_t op = 0;
  while (ip < in_end) {
    const unsigned ctrl = *ip++;
    if (ctrl < 32) {
      const std::size_t len = ctrl + 1;
      if (static_cast<std::size_t>(in_end - ip) < len) fail(name, "LZF data truncated inside a literal run");
      if (out_size - op < len) fail(name, "LZF data decompresses to more than the declared size");
      std::memcpy(out.data() + op, ip, len);
      ip += len;
      op += len;
    } else {
      std::size_t len = ctrl >> 5;
      std::size_t back = static_cast<std::size_t>(ctrl & 0x1f) << 8;
      if (len == 7) {
        if (ip >= in_end) fail(name, "LZF data truncated inside a back reference");
        len += *ip++;
      }
      if (ip >= in_end) fail(name, "LZF data truncated inside a back reference");
      back += *ip++;
      len += 2;
      if (back + 1 > op) fail(name, "LZF back reference points before the start of the output (corrupt data)");
      if (out_size - op < len) fail(name, "LZF data decompresses to more than the declared size");
      std::size_t ref = op - back - 1;
      for (std::size_t k = 0; k < len; ++k) out[op++] = out[ref++];  // byte by byte: may overlap
    }
  }
  if (op != out_size)
    fail(name, "LZF data decompresses to " + std::to_string(op) + " bytes, the header declares " + std::to_string(out_size));
  return out;
}

std::string lzf_compress(const std::string& in) {
  constexpr std::size_t kMaxOff = 1 << 13;  // 8192: 13 offset bits
  constexpr std::size_t kMaxLen = 264;      // 7 + 255 + 2
  constexpr int kHashBits = 14;
  std::vector<std::int64_t> table(std::size_t{1} << kHashBits, -1);
  const auto* p = reinterpret_cast<const unsigned char*>(in.data());
  const std::size_t n = in.size();
  std::string out;
  out.reserve(n + n / 32 + 16);
  auto flush_literals = [&](std::size_t from, std::size_t to) {
    while (from < to) {
      const std::size_t run = std::min<std::size_t>(32, to - from);
      out += static_cast<char>(run - 1);
      out.append(in, from, run);
      from += run;
    }
  };
  auto hash = [&](std::size_t i) {
    const std::uint32_t v = (std::uint32_t{p[i]} << 16) | (std::uint32_t{p[i + 1]} << 8) | p[i + 2];
    return static_cast<std::size_t>((v * 2654435761u) >> (32 - kHashBits));
  };
  std::size_t lit = 0, i = 0;
  while (i + 2 < n) {
    const std::size_t h = hash(i);
    const std::int64_t cand = table[h];
    table[h] = static_cast<std::int64_t>(i);
    if (cand >= 0 && i - static_cast<std::size_t>(cand) <= kMaxOff &&
        std::memcmp(p + cand, p + i, 3) == 0) {
      const std::size_t c = static_cast<std::size_t>(cand);
      std::size_t len = 3;
      const std::size_t max_len = std::min(kMaxLen, n - i);
      while (len < max_len && p[c + len] == p[i + len]) ++len;
      flush_literals(lit, i);
      const std::size_t off = i - c - 1;
      const std::size_t code = len - 2;
      if (code < 7) {
        out += static_cast<char>((code << 5) | (off >> 8));
      } else {
        out += static_cast<char>((7 << 5) | (off >> 8));
        out += static_cast<char>(code - 7);
      }
      out += static_cast<char>(off & 0xff);
      for (std::size_t k = i + 1; k < i + len && k + 2 < n; ++k) table[hash(k)] = static_cast<std::int64_t>(k);
      i += len;
      lit = i;
    } else {
      ++i;
    }
  }
  flush_literals(lit, n);
  return out;
}

}  // namespace gmmx::io
