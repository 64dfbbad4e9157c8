#include "pipeline/sim/mesh.h"

#include "pipeline/io/text_fields.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "pipeline/io/ply_format.h"

namespace gmmx::sim {
namespace {

using io::FormatError;

[[noreturn]] void fail(const std::string& file, const std::string& what) { throw FormatError(file + ": " + what); }

bool parse_long(std::string_view s, long long* v) {
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (b != e && *b == '+') ++b;
  const auto r = std::from_chars(b, e, *v);
  return b != e && r.ec == std::errc() && r.ptr == e;
}

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

[[noreturn]] void fail_coordinate(const std::string& file, const std::string& what) {
  fail(file, what + " has a coordinate beyond +-" + io::short_number(io::input_limits().max_coordinate_m) +
                 " m (the input limit max_coordinate_m)");
}

/// Growable builder used by both readers; vertices and triangles are counted against max_points as
/// they come (a fan of long faces makes more triangles than the file has lines).
struct Builder {
  explicit Builder(const std::string& name) : name_(name) {}
  std::vector<float> v;
  std::vector<std::uint32_t> t;
  void vertex(const float c[3]) {
    if (v.size() / 3 == io::input_limits().max_points) over("vertices");
    v.insert(v.end(), c, c + 3);
  }
  void triangle(std::uint32_t a, std::uint32_t b, std::uint32_t c) {
    if (t.size() / 3 == io::input_limits().max_points) over("triangles");
    t.insert(t.end(), {a, b, c});
  }
  [[noreturn]] void over(const char* what) const {
    fail(name_, std::string("more ") + what + " than the input limit max_points = " +
                    std::to_string(io::input_limits().max_points));
  }
  const std::string& name_;
  TriangleMesh finish() {
    TriangleMesh m;
    m.vertices = Eigen::Map<const Eigen::Matrix3Xf>(v.data(), 3, static_cast<Eigen::Index>(v.size() / 3));
    m.triangles = Eigen::Map<const Eigen::Matrix<std::uint32_t, 3, Eigen::Dynamic>>(
        t.data(), 3, static_cast<Eigen::Index>(t.size() / 3));
    return m;
  }
};

bool is_ignored_obj_keyword(std::string_view k) {
  static constexpr const char* kIgnored[] = {"vt", "vn", "vp", "o", "g", "s", "usemtl", "mtllib", "l", "p",
                                             "mg", "lod", "shadow_obj", "trace_obj", "bevel", "c_interp",
                                             "d_interp", "usemap", "maplib"};
  for (const char* k2 : kIgnored)
    if (k == k2) return true;
  return false;
}

}  // namespace

Box TriangleMesh::bounds() const {
  Box b;
  if (vertices.cols() == 0) return b;
  b.min = vertices.col(0);
  b.max = vertices.col(0);
  for (Eigen::Index i = 1; i < vertices.cols(); ++i) {
    b.min = b.min.cwiseMin(vertices.col(i));
    b.max = b.max.cwiseMax(vertices.col(i));
  }
  return b;
}

double TriangleMesh::area() const {
  double a = 0.0;
  for (Eigen::Index t = 0; t < triangles.cols(); ++t) {
    const Eigen::Vector3d p0 = vertices.col(triangles(0, t)).cast<double>();
    const Eigen::Vector3d p1 = vertices.col(triangles(1, t)).cast<double>();
    const Eigen::Vector3d p2 = vertices.col(triangles(2, t)).cast<double>();
    a += 0.5 * (p1 - p0).cross(p2 - p0).norm();
  }
  return a;
}

std::uint64_t TriangleMesh::hash() const {
  std::uint64_t h = 1469598103934665603ull;
  auto mix = [&h](const void* data, std::size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n; ++i) {
      h ^= p[i];
      h *= 1099511628211ull;
    }
  };
  const std::uint64_t nv = num_vertices(), nt = num_triangles();
  mix(&nv, sizeof(nv));
  mix(&nt, sizeof(nt));
  mix(vertices.data(), sizeof(float) * 3 * nv);
  mix(triangles.data(), sizeof(std::uint32_t) * 3 * nt);
  return h;
}

void TriangleMesh::validate(const std::string& name) const {
  for (Eigen::Index i = 0; i < vertices.cols(); ++i)
    if (!vertices.col(i).allFinite()) fail(name, "vertex " + std::to_string(i) + " is not finite");
  const auto nv = static_cast<std::uint32_t>(vertices.cols());
  for (Eigen::Index t = 0; t < triangles.cols(); ++t)
    for (int k = 0; k < 3; ++k)
      if (triangles(k, t) >= nv)
        fail(name, "triangle " + std::to_string(t) + " uses vertex " + std::to_string(triangles(k, t)) + " of " +
                       std::to_string(nv));
}

std::size_t TriangleMesh::non_manifold_edges() const {
  std::unordered_map<std::uint64_t, int> uses;
  uses.reserve(num_triangles() * 3);
  for (Eigen::Index t = 0; t < triangles.cols(); ++t)
    for (int k = 0; k < 3; ++k) {
      std::uint64_t a = triangles(k, t), b = triangles((k + 1) % 3, t);
      if (a > b) std::swap(a, b);
      ++uses[(a << 32) | b];
    }
  std::size_t bad = 0;
  for (const auto& [edge, n] : uses)
    if (n != 2) ++bad;
  return bad;
}

void TriangleMesh::append(const TriangleMesh& other) {
  const auto offset = static_cast<std::uint32_t>(vertices.cols());
  Eigen::Matrix3Xf v(3, vertices.cols() + other.vertices.cols());
  v << vertices, other.vertices;
  vertices = std::move(v);
  Eigen::Matrix<std::uint32_t, 3, Eigen::Dynamic> t(3, triangles.cols() + other.triangles.cols());
  t.leftCols(triangles.cols()) = triangles;
  t.rightCols(other.triangles.cols()) = other.triangles.array() + offset;
  triangles = std::move(t);
}

TriangleMesh box_mesh(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) {
  TriangleMesh m;
  m.vertices.resize(3, 8);
  for (int c = 0; c < 8; ++c)
    m.vertices.col(c) << ((c & 1) ? hi.x() : lo.x()), ((c & 2) ? hi.y() : lo.y()), ((c & 4) ? hi.z() : lo.z());
  // Corner c = x | y << 1 | z << 2; two triangles per face, counter-clockwise seen from outside.
  static constexpr std::uint32_t kTris[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6},   // z-, z+
                                                 {0, 1, 4}, {1, 5, 4}, {2, 6, 3}, {3, 6, 7},   // y-, y+
                                                 {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};  // x-, x+
  m.triangles.resize(3, 12);
  for (int t = 0; t < 12; ++t) m.triangles.col(t) << kTris[t][0], kTris[t][1], kTris[t][2];
  return m;
}

TriangleMesh parse_obj(const std::string& data, const std::string& name) {
  Builder b(name);
  std::vector<std::uint32_t> corners;
  io::LineReader lines(data);
  std::string_view line;
  while (lines.next(&line)) {
    const auto tok = io::split_fields(io::strip_comment(line));
    if (tok.empty()) continue;
    const std::string where = "line " + std::to_string(lines.line_no()) + ": ";
    if (tok[0] == "v") {
      if (tok.size() < 4 || tok.size() > 7)  // x y z [w] or x y z r g b (vertex colours)
        fail(name, where + "a vertex needs 3 coordinates ('v x y z')");
      float xyz[3];
      for (int k = 1; k <= 3; ++k) {
        double c = 0.0;
        if (!io::parse_double(tok[static_cast<std::size_t>(k)], &c))
          fail(name, where + "'" + io::printable(tok[static_cast<std::size_t>(k)]) + "' is not a number");
        if (!std::isfinite(c)) fail(name, where + "non-finite vertex coordinate");
        if (!io::to_coordinate(c, &xyz[k - 1])) fail_coordinate(name, where + "vertex");
      }
      b.vertex(xyz);
    } else if (tok[0] == "f") {
      if (tok.size() < 4) fail(name, where + "a face needs at least 3 corners, found " + std::to_string(tok.size() - 1));
      corners.clear();
      const long long nv = static_cast<long long>(b.v.size() / 3);
      for (std::size_t k = 1; k < tok.size(); ++k) {
        // i, i/t, i//n, i/t/n: the vertex index is before the first slash.
        const std::string_view c = tok[k].substr(0, tok[k].find('/'));
        long long idx = 0;
        if (!parse_long(c, &idx)) fail(name, where + "bad face corner '" + io::printable(tok[k]) + "'");
        // The texture and normal parts are ignored but must be integers (or empty) if present.
        std::string_view rest = c.size() < tok[k].size() ? tok[k].substr(c.size() + 1) : std::string_view();
        for (int part = 0; part < 2 && !rest.empty(); ++part) {
          const std::size_t slash = rest.find('/');
          const std::string_view item = rest.substr(0, slash);
          long long ignored = 0;
          if (!item.empty() && !parse_long(item, &ignored))
            fail(name, where + "bad face corner '" + io::printable(tok[k]) + "'");
          if (slash == std::string_view::npos) break;
          rest = rest.substr(slash + 1);
          if (part == 1 || rest.find('/') != std::string_view::npos)
            fail(name, where + "bad face corner '" + io::printable(tok[k]) + "' (more than v/vt/vn)");
        }
        if (idx == 0) fail(name, where + "face index 0 (OBJ indices start at 1)");
        const long long resolved = idx > 0 ? idx - 1 : nv + idx;  // negative: relative to the end
        if (resolved < 0 || resolved >= nv)
          fail(name, where + "face index " + std::to_string(idx) + " refers to a vertex not defined (" +
                         std::to_string(nv) + " so far)");
        corners.push_back(static_cast<std::uint32_t>(resolved));
      }
      for (std::size_t k = 1; k + 1 < corners.size(); ++k) b.triangle(corners[0], corners[k], corners[k + 1]);  // fan
    } else if (!is_ignored_obj_keyword(tok[0])) {
      fail(name, where + "unknown OBJ keyword '" + io::printable(tok[0]) + "'");
    }
  }
  return b.finish();
}

TriangleMesh parse_ply_mesh(const std::string& data, const std::string& name) {
  const io::ply::Header h = io::ply::parse_header(data, name);
  const int ve = h.find("vertex");
  if (ve < 0) fail(name, "no 'vertex' element");
  const auto& vel = h.elements[static_cast<std::size_t>(ve)];
  const int px = vel.find("x"), py = vel.find("y"), pz = vel.find("z");
  if (px < 0 || py < 0 || pz < 0) fail(name, "the vertex element needs x, y and z properties");
  for (int p : {px, py, pz})
    if (vel.properties[static_cast<std::size_t>(p)].is_list) fail(name, "vertex coordinates must be scalars");
  const int fe = h.find("face");
  int pf = -1;
  if (fe >= 0) {
    const auto& fel = h.elements[static_cast<std::size_t>(fe)];
    pf = fel.find("vertex_indices");
    if (pf < 0) pf = fel.find("vertex_index");
    if (pf < 0 || !fel.properties[static_cast<std::size_t>(pf)].is_list)
      fail(name, "the face element needs a list property vertex_indices");
  }
  io::check_count(vel.count, std::numeric_limits<std::size_t>::max(), 0, io::input_limits().max_points, "max_points", name,
                  "vertices");
  Builder b(name);
  b.v.reserve(vel.count * 3);
  const std::size_t nv = vel.count;
  io::ply::read_body(
      data, h, name,
      [&](std::size_t e) { return static_cast<int>(e) == ve || static_cast<int>(e) == fe; },
      [&](std::size_t e, std::size_t row, const std::vector<double>& s, const std::vector<std::vector<double>>& lists) {
        if (static_cast<int>(e) == ve) {
          float xyz[3];
          for (int a = 0; a < 3; ++a) {
            const double c = s[static_cast<std::size_t>(a == 0 ? px : a == 1 ? py : pz)];
            if (!std::isfinite(c)) fail(name, "vertex " + std::to_string(row) + " has a non-finite coordinate");
            if (!io::to_coordinate(c, &xyz[a])) fail_coordinate(name, "vertex " + std::to_string(row));
          }
          b.vertex(xyz);
          return;
        }
        const auto& idx = lists[static_cast<std::size_t>(pf)];
        if (idx.size() < 3) fail(name, "face " + std::to_string(row) + " has fewer than 3 vertices");
        for (double i : idx)
          if (i < 0 || i >= static_cast<double>(nv) || i != std::floor(i))
            fail(name, "face " + std::to_string(row) + " uses vertex index " + std::to_string(i) + " of " +
                           std::to_string(nv));
        for (std::size_t k = 1; k + 1 < idx.size(); ++k)
          b.triangle(static_cast<std::uint32_t>(idx[0]), static_cast<std::uint32_t>(idx[k]),
                     static_cast<std::uint32_t>(idx[k + 1]));
      });
  return b.finish();
}

TriangleMesh read_mesh(const std::string& path) {
  std::string p = lower(path);
  if (ends_with(p, ".bz2")) p = p.substr(0, p.size() - 4);
  if (ends_with(p, ".obj")) return parse_obj(io::read_file_bytes(path), path);
  if (ends_with(p, ".ply")) return parse_ply_mesh(io::read_file_bytes(path), path);
  fail(path, "unknown mesh extension (expected .obj or .ply)");
}

namespace {
void append_float(std::string* out, float v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  out->append(buf, r.ptr);
}
}  // namespace

void write_obj(const std::string& path, const TriangleMesh& mesh) {
  mesh.validate(path);
  std::string out = "# written by gmmx: " + std::to_string(mesh.num_vertices()) + " vertices, " +
                    std::to_string(mesh.num_triangles()) + " triangles\n";
  for (Eigen::Index i = 0; i < mesh.vertices.cols(); ++i) {
    out += "v";
    for (int k = 0; k < 3; ++k) {
      out += ' ';
      append_float(&out, mesh.vertices(k, i));
    }
    out += '\n';
  }
  for (Eigen::Index t = 0; t < mesh.triangles.cols(); ++t)
    out += "f " + std::to_string(mesh.triangles(0, t) + 1) + ' ' + std::to_string(mesh.triangles(1, t) + 1) + ' ' +
           std::to_string(mesh.triangles(2, t) + 1) + '\n';
  io::write_file_bytes(path, out);
}

void write_ply_mesh(const std::string& path, const TriangleMesh& mesh, io::PlyEncoding enc) {
  mesh.validate(path);
  std::string out = "ply\nformat ";
  out += io::to_string(enc);
  out += " 1.0\ncomment written by gmmx\nelement vertex " + std::to_string(mesh.num_vertices()) +
         "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
         std::to_string(mesh.num_triangles()) + "\nproperty list uchar uint vertex_indices\nend_header\n";
  const bool swap = (enc == io::PlyEncoding::BinaryBigEndian) != (std::endian::native == std::endian::big);
  auto bin = [&](auto v) {
    unsigned char b[sizeof(v)];
    std::memcpy(b, &v, sizeof(v));
    if (swap) std::reverse(b, b + sizeof(v));
    out.append(reinterpret_cast<const char*>(b), sizeof(v));
  };
  for (Eigen::Index i = 0; i < mesh.vertices.cols(); ++i) {
    for (int k = 0; k < 3; ++k) {
      if (enc == io::PlyEncoding::Ascii) {
        if (k) out += ' ';
        append_float(&out, mesh.vertices(k, i));
      } else {
        bin(mesh.vertices(k, i));
      }
    }
    if (enc == io::PlyEncoding::Ascii) out += '\n';
  }
  for (Eigen::Index t = 0; t < mesh.triangles.cols(); ++t) {
    if (enc == io::PlyEncoding::Ascii) {
      out += "3 " + std::to_string(mesh.triangles(0, t)) + ' ' + std::to_string(mesh.triangles(1, t)) + ' ' +
             std::to_string(mesh.triangles(2, t)) + '\n';
    } else {
      bin(std::uint8_t{3});
      for (int k = 0; k < 3; ++k) bin(mesh.triangles(k, t));
    }
  }
  io::write_file_bytes(path, out);
}

void write_mesh(const std::string& path, const TriangleMesh& mesh) {
  const std::string p = lower(path);
  if (ends_with(p, ".obj")) return write_obj(path, mesh);
  if (ends_with(p, ".ply")) return write_ply_mesh(path, mesh);
  fail(path, "unknown mesh extension (expected .obj or .ply)");
}

}  // namespace gmmx::sim
