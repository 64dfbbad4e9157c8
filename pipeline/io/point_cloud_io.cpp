// Point cloud readers and writers: PLY (through pipeline/io/ply_format.h), XYZ text and KITTI .bin
// here, PCD in pipeline/io/pcd_format.cpp; each optionally bzip2-compressed (".bz2").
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

#include "pipeline/io/cloud_codec.h"
#include "pipeline/io/pcd_format.h"
#include "pipeline/io/ply_format.h"

namespace gmmx::io {
namespace {

using namespace detail;  // the codecs' shared helpers (pipeline/io/cloud_codec.h)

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

}  // namespace gmmx::io
