#include "pipeline/sim/procedural_mine.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <tuple>

#include "pipeline/random.h"
#include "pipeline/sim/ray_caster.h"

namespace gmmx::sim {
namespace {

// ----------------------------------------------------------------------------------------------
// Random numbers: draw n of stream s is Philox(seed; s, n, "MINE").

struct Rng : random::UniformStream {
  Rng(std::uint64_t seed, std::uint32_t stream) : UniformStream(seed, stream, 0x4d494e45u /* "MINE" */) {}
};

// ----------------------------------------------------------------------------------------------
// The cell lattice: one bit per cell (1 = free), rows of x bits stored per (y, z) and allocated on
// first use, so rock-only rows (most of the volume between levels) cost nothing.

using Word = std::uint64_t;

class CellGrid {
 public:
  explicit CellGrid(const Eigen::Vector3i& dims)
      : nx_(dims.x()), ny_(dims.y()), nz_(dims.z()), words_((nx_ + 63) / 64),
        rows_(static_cast<std::size_t>(ny_) * static_cast<std::size_t>(nz_)) {}
  int nx() const { return nx_; }
  int ny() const { return ny_; }
  int nz() const { return nz_; }
  int words() const { return words_; }
  /// The row's words, or nullptr if (j, k) is outside the lattice or all rock.
  const Word* row(int j, int k) const {
    if (j < 0 || j >= ny_ || k < 0 || k >= nz_) return nullptr;
    const auto& r = rows_[index(j, k)];
    return r.empty() ? nullptr : r.data();
  }
  Word* row_mut(int j, int k) {
    auto& r = rows_[index(j, k)];
    if (r.empty()) r.assign(static_cast<std::size_t>(words_), 0);
    return r.data();
  }
  /// Copies the row into out (zeros for an absent row); returns whether it exists.
  bool load(int j, int k, Word* out) const {
    const Word* r = row(j, k);
    if (!r) std::fill(out, out + words_, Word{0});
    else std::copy(r, r + words_, out);
    return r != nullptr;
  }
  void fill(const CellBox& b) {
    for (int k = b.min.z(); k < b.max.z(); ++k)
      for (int j = b.min.y(); j < b.max.y(); ++j) set_range(row_mut(j, k), b.min.x(), b.max.x());
  }
  std::size_t count() const {
    std::size_t n = 0;
    for (const auto& r : rows_)
      for (Word w : r) n += static_cast<std::size_t>(std::popcount(w));
    return n;
  }

  static void set_range(Word* w, int i0, int i1) {
    for (int i = i0; i < i1;) {
      const int b = i & 63, n = std::min(64 - b, i1 - i);
      w[i >> 6] |= (n == 64 ? ~Word{0} : ((Word{1} << n) - 1)) << b;
      i += n;
    }
  }

 private:
  std::size_t index(int j, int k) const {
    return static_cast<std::size_t>(k) * static_cast<std::size_t>(ny_) + static_cast<std::size_t>(j);
  }
  int nx_, ny_, nz_, words_;
  std::vector<std::vector<Word>> rows_;
};

/// dst bit i = src bit i + 1 (cell i's +x neighbour).
void next_bits(const Word* src, Word* dst, int n) {
  for (int w = 0; w < n; ++w) dst[w] = (src[w] >> 1) | (w + 1 < n ? src[w + 1] << 63 : Word{0});
}
/// dst bit i = src bit i - 1 (cell i's -x neighbour).
void prev_bits(const Word* src, Word* dst, int n) {
  for (int w = 0; w < n; ++w) dst[w] = (src[w] << 1) | (w > 0 ? src[w - 1] >> 63 : Word{0});
}

/// ORs mask into row (j, k); returns the number of cells that became free.
std::size_t add_cells(CellGrid* g, int j, int k, const Word* mask) {
  std::size_t added = 0;
  Word* r = nullptr;
  for (int w = 0; w < g->words(); ++w) {
    if (!mask[w]) continue;
    if (!r) r = g->row_mut(j, k);
    added += static_cast<std::size_t>(std::popcount(mask[w] & ~r[w]));
    r[w] |= mask[w];
  }
  return added;
}

/// One pass over every 2 x 2 window of cells around a lattice edge and every 2 x 2 x 2 window
/// around a lattice vertex: where free cells (or rock cells) touch only along the edge or at the
/// vertex, fills rock cells so that they share a face. A cell union without such contacts has a
/// 2-manifold boundary. Returns the number of cells filled.
std::size_t join_contacts_once(CellGrid* g) {
  const int n = g->words();
  std::vector<Word> buf(static_cast<std::size_t>(n) * 16, 0);
  Word* R[4] = {buf.data(), buf.data() + n, buf.data() + 2 * n, buf.data() + 3 * n};  // (j,k) (j+1,k) (j,k+1) (j+1,k+1)
  Word* S[4] = {buf.data() + 4 * n, buf.data() + 5 * n, buf.data() + 6 * n, buf.data() + 7 * n};  // the same, shifted to i + 1
  Word* m0 = buf.data() + 8 * n;
  Word* m1 = buf.data() + 9 * n;
  Word* m2 = buf.data() + 10 * n;
  const Word* cell[8];  // the 2 x 2 x 2 window's cell code dx | dy << 1 | dz << 2 -> its words
  for (int code = 0; code < 8; ++code) cell[code] = (code & 1) ? S[code >> 1] : R[code >> 1];
  std::size_t added = 0;
  const int dj[4] = {0, 1, 0, 1}, dk[4] = {0, 0, 1, 1};
  // Two free cells diagonal in a 2 x 2 window, the other two rock: fill one of the rock cells.
  // (a, d diagonal; b, c the others.)
  auto edge_fix = [&](const Word* a, const Word* b, const Word* c, const Word* d, Word* fill_b, Word* fill_a) {
    bool any = false;
    for (int w = 0; w < n; ++w) {
      fill_b[w] = a[w] & d[w] & ~b[w] & ~c[w];
      fill_a[w] = b[w] & c[w] & ~a[w] & ~d[w];
      any = any || fill_b[w] || fill_a[w];
    }
    return any;
  };
  // Windows reaching past the last row see rock there (row() is nullptr), so they find nothing to
  // fill beyond the lattice; the y and z edges of the last rows are checked all the same.
  for (int k = 0; k < g->nz(); ++k)
    for (int j = 0; j < g->ny(); ++j) {
      int present = 0;
      for (int q = 0; q < 4; ++q) present += g->row(j + dj[q], k + dk[q]) != nullptr;
      if (present == 0) continue;
      for (int q = 0; q < 4; ++q) {
        g->load(j + dj[q], k + dk[q], R[q]);
        next_bits(R[q], S[q], n);
      }
      // Edges along x: cells (j,k), (j+1,k), (j,k+1), (j+1,k+1) at the same i.
      if (present >= 2 && edge_fix(R[0], R[1], R[2], R[3], m0, m1)) {
        added += add_cells(g, j + 1, k, m0);  // fill (j+1, k)
        added += add_cells(g, j, k, m1);      // fill (j, k)
        for (int q = 0; q < 4; ++q) g->load(j + dj[q], k + dk[q], R[q]), next_bits(R[q], S[q], n);
      }
      // Edges along y (rows (j,k), (j,k+1)) and along z (rows (j,k), (j+1,k)), cells i and i + 1.
      for (int other : {2, 1}) {
        if (edge_fix(R[0], S[0], R[other], S[other], m0, m1)) {
          prev_bits(m0, m2, n);  // m0 marks i where cell i + 1 of row (j, k) is to be filled
          added += add_cells(g, j, k, m2);
          added += add_cells(g, j, k, m1);
          for (int q = 0; q < 4; ++q) g->load(j + dj[q], k + dk[q], R[q]), next_bits(R[q], S[q], n);
        }
      }
      // Vertices: the 8 cells (dx, dy, dz) = dx ? S : R [dy + 2 dz]. Antipodal pairs alone (free or rock).
      if (present < 2) continue;
      for (int p = 0; p < 4; ++p) {
        const int pc = p == 0 ? 0 : (1 << (p - 1));  // cell code dx | dy << 1 | dz << 2 of 000, 001, 010, 100
        const int qc = 7 - pc;
        bool any = false;
        for (int w = 0; w < n; ++w) {
          Word others_or = 0, others_and = ~Word{0};
          for (int c = 0; c < 8; ++c)
            if (c != pc && c != qc) others_or |= cell[c][w], others_and &= cell[c][w];
          m0[w] = cell[pc][w] & cell[qc][w] & ~others_or;     // free pair alone
          m1[w] = ~cell[pc][w] & ~cell[qc][w] & others_and;   // rock pair alone
          any = any || m0[w] || m1[w];
        }
        if (!any) continue;
        // Free pair: fill the path pc -> pc ^ dx -> pc ^ dx ^ dy -> qc (two cells); rock pair: fill pc.
        auto fill_code = [&](int code, const Word* mask) {
          if (code & 1) {
            prev_bits(mask, m2, n);
            added += add_cells(g, j + ((code >> 1) & 1), k + (code >> 2), m2);
          } else {
            added += add_cells(g, j + ((code >> 1) & 1), k + (code >> 2), mask);
          }
        };
        std::vector<Word> free_pair(m0, m0 + n), rock_pair(m1, m1 + n);
        fill_code(pc ^ 1, free_pair.data());
        fill_code(pc ^ 3, free_pair.data());
        fill_code(pc, rock_pair.data());
        for (int q = 0; q < 4; ++q) g->load(j + dj[q], k + dk[q], R[q]), next_bits(R[q], S[q], n);
      }
    }
  return added;
}

std::size_t join_contacts(CellGrid* g) {
  std::size_t total = 0;
  for (std::size_t added = join_contacts_once(g); added > 0; added = join_contacts_once(g)) total += added;
  return total;
}

// ----------------------------------------------------------------------------------------------
// Boundary faces, merged into rectangles.

/// Face axis a (0 x, 1 y, 2 z) has in-plane axes u, v: x -> (y, z), y -> (x, z), z -> (x, y).
/// (u, v) in that order wind counter-clockwise seen from +x, -y and +z respectively.
constexpr int kNaturalSign[3] = {+1, -1, +1};

struct Run {
  int face;    ///< 2 * axis + (normal positive)
  int plane;   ///< lattice plane index along the axis
  int v, u0, u1;
  bool operator<(const Run& o) const { return std::tie(face, plane, v, u0) < std::tie(o.face, o.plane, o.v, o.u0); }
};

struct Rect {
  int face, plane, u0, u1, v0, v1;
};

/// Calls f(u0, u1) for every maximal run of set bits [u0, u1) of the n-word mask.
template <class F>
void for_each_run(const Word* mask, int n, F&& f) {
  int start = -1;
  for (int w = 0; w < n; ++w) {
    const Word m = mask[w];
    if (start < 0 && m == 0) continue;
    int pos = 0;
    while (pos < 64) {
      if (start < 0) {
        const Word rest = m >> pos;
        if (rest == 0) break;
        pos += std::countr_zero(rest);
        start = w * 64 + pos;
      }
      pos += std::countr_one(m >> pos);  // the bits above 63 - pos shift in as zeros
      if (pos == 64) break;               // the run may go on in the next word
      f(start, w * 64 + pos);
      start = -1;
    }
  }
  if (start >= 0) f(start, n * 64);
}

std::vector<Run> face_runs(const CellGrid& g) {
  const int n = g.words();
  std::vector<Run> runs;
  std::vector<Word> zero(static_cast<std::size_t>(n), 0), mask(static_cast<std::size_t>(n)),
      shifted(static_cast<std::size_t>(n));
  auto row = [&](int j, int k) {
    const Word* r = g.row(j, k);
    return r ? r : zero.data();
  };
  // z faces in plane k between rows (j, k - 1) and (j, k); y faces in plane j between (j - 1, k)
  // and (j, k). Normal towards the free cell.
  for (int k = 0; k <= g.nz(); ++k)
    for (int j = 0; j <= g.ny(); ++j) {
      const Word* cur = row(j, k);
      for (int axis : {2, 1}) {
        const Word* below = axis == 2 ? row(j, k - 1) : row(j - 1, k);
        if (cur == zero.data() && below == zero.data()) continue;
        const int plane = axis == 2 ? k : j, v = axis == 2 ? j : k;
        for (int w = 0; w < n; ++w) mask[static_cast<std::size_t>(w)] = cur[w] & ~below[w];
        for_each_run(mask.data(), n, [&](int u0, int u1) { runs.push_back({2 * axis + 1, plane, v, u0, u1}); });
        for (int w = 0; w < n; ++w) mask[static_cast<std::size_t>(w)] = below[w] & ~cur[w];
        for_each_run(mask.data(), n, [&](int u0, int u1) { runs.push_back({2 * axis, plane, v, u0, u1}); });
      }
    }
  // x faces: cell i free and i - 1 rock (plane i, normal +x) or i + 1 rock (plane i + 1, normal -x).
  std::vector<Run> x_faces;
  for (int k = 0; k < g.nz(); ++k)
    for (int j = 0; j < g.ny(); ++j) {
      const Word* r = g.row(j, k);
      if (!r) continue;
      prev_bits(r, shifted.data(), n);
      for (int w = 0; w < n; ++w) mask[static_cast<std::size_t>(w)] = r[w] & ~shifted[static_cast<std::size_t>(w)];
      for_each_run(mask.data(), n, [&](int i0, int i1) {
        for (int i = i0; i < i1; ++i) x_faces.push_back({1, i, k, j, j + 1});
      });
      next_bits(r, shifted.data(), n);
      for (int w = 0; w < n; ++w) mask[static_cast<std::size_t>(w)] = r[w] & ~shifted[static_cast<std::size_t>(w)];
      for_each_run(mask.data(), n, [&](int i0, int i1) {
        for (int i = i0; i < i1; ++i) x_faces.push_back({0, i + 1, k, j, j + 1});
      });
    }
  std::sort(x_faces.begin(), x_faces.end());
  for (const Run& f : x_faces) {  // unit faces -> runs along u = y
    if (!runs.empty()) {
      Run& last = runs.back();
      if (last.face == f.face && last.plane == f.plane && last.v == f.v && last.u1 == f.u0) {
        last.u1 = f.u1;
        continue;
      }
    }
    runs.push_back(f);
  }
  std::sort(runs.begin(), runs.end());
  return runs;
}

/// Merges runs of consecutive rows v with the same [u0, u1) into rectangles.
std::vector<Rect> merge_runs(const std::vector<Run>& runs) {
  std::vector<Rect> rects;
  std::vector<std::size_t> open, next;  // rectangles ending at the previous row, by u0
  std::size_t i = 0;
  while (i < runs.size()) {
    const int face = runs[i].face, plane = runs[i].plane;
    open.clear();
    while (i < runs.size() && runs[i].face == face && runs[i].plane == plane) {
      const int v = runs[i].v;
      next.clear();
      std::size_t o = 0;
      for (; i < runs.size() && runs[i].face == face && runs[i].plane == plane && runs[i].v == v; ++i) {
        const Run& r = runs[i];
        while (o < open.size() && rects[open[o]].u0 < r.u0) ++o;
        if (o < open.size() && rects[open[o]].u0 == r.u0 && rects[open[o]].u1 == r.u1 && rects[open[o]].v1 == v) {
          rects[open[o]].v1 = v + 1;
          next.push_back(open[o]);
        } else {
          rects.push_back({face, plane, r.u0, r.u1, v, v + 1});
          next.push_back(rects.size() - 1);
        }
      }
      std::swap(open, next);
    }
  }
  return rects;
}

Eigen::Vector3i corner(int axis, int plane, int u, int v) {
  switch (axis) {
    case 0: return {plane, u, v};
    case 1: return {u, plane, v};
    default: return {u, v, plane};
  }
}

constexpr int kBits = 21;
std::uint64_t pack(std::uint64_t a, std::uint64_t b, std::uint64_t c) { return (a << (2 * kBits)) | (b << kBits) | c; }
std::uint64_t pack_point(const Eigen::Vector3i& p) {
  return pack(static_cast<std::uint64_t>(p.z()), static_cast<std::uint64_t>(p.y()), static_cast<std::uint64_t>(p.x()));
}
/// Key of p on the lattice line along `axis` through it: the other two coordinates, then p[axis].
std::uint64_t pack_line(int axis, const Eigen::Vector3i& p) {
  const int o1 = axis == 0 ? 1 : 0, o2 = axis == 2 ? 1 : 2;
  return pack(static_cast<std::uint64_t>(p[o1]), static_cast<std::uint64_t>(p[o2]), static_cast<std::uint64_t>(p[axis]));
}

/// Splits every rectangle at the mesh vertices on its sides and triangulates it.
TriangleMesh triangulate(const std::vector<Rect>& rects, float cell_m, const Eigen::Vector3f& origin) {
  std::vector<std::uint64_t> verts;
  verts.reserve(rects.size() * 4);
  auto corners = [](const Rect& r) {
    const int axis = r.face / 2;
    return std::array<Eigen::Vector3i, 4>{corner(axis, r.plane, r.u0, r.v0), corner(axis, r.plane, r.u1, r.v0),
                                          corner(axis, r.plane, r.u1, r.v1), corner(axis, r.plane, r.u0, r.v1)};
  };
  for (const Rect& r : rects)
    for (const auto& c : corners(r)) verts.push_back(pack_point(c));
  std::sort(verts.begin(), verts.end());
  verts.erase(std::unique(verts.begin(), verts.end()), verts.end());
  std::array<std::vector<std::uint64_t>, 3> lines;
  constexpr std::uint64_t kMask = (std::uint64_t{1} << kBits) - 1;
  for (int a = 0; a < 3; ++a) {
    lines[static_cast<std::size_t>(a)].reserve(verts.size());
    for (std::uint64_t key : verts) {
      const Eigen::Vector3i p(static_cast<int>(key & kMask), static_cast<int>((key >> kBits) & kMask),
                              static_cast<int>(key >> (2 * kBits)));
      lines[static_cast<std::size_t>(a)].push_back(pack_line(a, p));
    }
    std::sort(lines[static_cast<std::size_t>(a)].begin(), lines[static_cast<std::size_t>(a)].end());
  }
  auto id_of = [&](const Eigen::Vector3i& p) {
    return static_cast<std::uint32_t>(std::lower_bound(verts.begin(), verts.end(), pack_point(p)) - verts.begin());
  };
  std::vector<float> centres;  // fan centres, appended after the lattice vertices
  std::vector<std::uint32_t> tris;
  tris.reserve(rects.size() * 8);
  std::vector<std::uint32_t> poly;
  for (const Rect& r : rects) {
    const auto c = corners(r);
    poly.clear();
    for (int e = 0; e < 4; ++e) {
      const Eigen::Vector3i& p = c[static_cast<std::size_t>(e)];
      const Eigen::Vector3i& q = c[static_cast<std::size_t>((e + 1) % 4)];
      poly.push_back(id_of(p));
      int axis = 0;
      while (p[axis] == q[axis]) ++axis;
      const auto& line = lines[static_cast<std::size_t>(axis)];
      const int lo = std::min(p[axis], q[axis]), hi = std::max(p[axis], q[axis]);
      Eigen::Vector3i s = p;
      s[axis] = lo + 1;
      const auto first = std::lower_bound(line.begin(), line.end(), pack_line(axis, s));
      s[axis] = hi;
      const auto last = std::lower_bound(first, line.end(), pack_line(axis, s));
      const std::size_t before = poly.size();
      for (auto it = first; it != last; ++it) {
        s[axis] = static_cast<int>(*it & kMask);
        poly.push_back(id_of(s));
      }
      if (q[axis] < p[axis]) std::reverse(poly.begin() + static_cast<std::ptrdiff_t>(before), poly.end());
    }
    const int axis = r.face / 2, sign = (r.face & 1) ? 1 : -1;
    if (sign != kNaturalSign[axis]) std::reverse(poly.begin(), poly.end());
    if (poly.size() == 4) {
      tris.insert(tris.end(), {poly[0], poly[1], poly[2], poly[0], poly[2], poly[3]});
      continue;
    }
    const auto centre = static_cast<std::uint32_t>(verts.size() + centres.size() / 3);
    Eigen::Vector3f m = 0.5f * (c[0] + c[2]).cast<float>();
    centres.insert(centres.end(), {m.x(), m.y(), m.z()});
    for (std::size_t k = 0; k < poly.size(); ++k) tris.insert(tris.end(), {centre, poly[k], poly[(k + 1) % poly.size()]});
  }
  TriangleMesh mesh;
  mesh.vertices.resize(3, static_cast<Eigen::Index>(verts.size() + centres.size() / 3));
  for (std::size_t i = 0; i < verts.size(); ++i) {
    const std::uint64_t key = verts[i];
    const Eigen::Vector3f p(static_cast<float>(key & kMask), static_cast<float>((key >> kBits) & kMask),
                            static_cast<float>(key >> (2 * kBits)));
    mesh.vertices.col(static_cast<Eigen::Index>(i)) = origin + cell_m * p;
  }
  for (std::size_t i = 0; i < centres.size() / 3; ++i)
    mesh.vertices.col(static_cast<Eigen::Index>(verts.size() + i)) =
        origin + cell_m * Eigen::Vector3f(centres[3 * i], centres[3 * i + 1], centres[3 * i + 2]);
  mesh.triangles = Eigen::Map<const Eigen::Matrix<std::uint32_t, 3, Eigen::Dynamic>>(
      tris.data(), 3, static_cast<Eigen::Index>(tris.size() / 3));
  return mesh;
}

// ----------------------------------------------------------------------------------------------
// The tunnel network, in lattice cells.

struct Plan {
  int a = 0, b = 0;
  MineLayout::Kind kind = MineLayout::Kind::Drift;
  std::vector<Eigen::Vector2i> xy;  ///< dogleg corners, node a to node b (cell-corner coordinates)
  int width = 0, height = 0;        ///< nominal, cells
  float za = 0, zb = 0;             ///< floor at a and b, cells
  float s0 = 0, s1 = 0;             ///< the floor rises from za to zb between these arc lengths (cells)
  float floor_at(float s) const {
    if (s <= s0 || s1 <= s0) return za;
    if (s >= s1) return zb;
    return za + (zb - za) * (s - s0) / (s1 - s0);
  }
  float length() const {
    float l = 0;
    for (std::size_t i = 1; i < xy.size(); ++i) l += static_cast<float>((xy[i] - xy[i - 1]).cwiseAbs().sum());
    return l;
  }
};

/// A dogleg from a to b: along the axis between them to halfway, across, and on.
std::vector<Eigen::Vector2i> dogleg(const Eigen::Vector2i& a, const Eigen::Vector2i& b, int axis) {
  std::vector<Eigen::Vector2i> pts{a};
  const int other = 1 - axis;
  if (a[other] != b[other]) {
    const int mid = (a[axis] + b[axis]) / 2;
    Eigen::Vector2i p = a, q = b;
    p[axis] = mid;
    q[axis] = mid;
    pts.push_back(p);
    pts.push_back(q);
  }
  pts.push_back(b);
  return pts;
}

struct Segment {
  float s_end;  ///< arc length (cells) where this segment ends
  int lo, hi, up;  ///< wall steps (cells, + widens) on the low and high lateral side; ceiling step
};

/// Roughness: one-cell steps of the walls and ceiling, segment by segment, kept within the ranges.
std::vector<Segment> roughness(Rng& rng, float length, int width, int height, const Eigen::Vector2i& width_range,
                               const Eigen::Vector2i& height_range, float seg_min, float seg_max) {
  std::vector<Segment> segs;
  float s = 0;
  do {
    s += static_cast<float>(rng.uniform(seg_min, seg_max));
    Segment g{s, rng.integer(-1, 1), rng.integer(-1, 1), rng.integer(-1, 1)};
    if (width + g.lo + g.hi > width_range.y()) g.lo = std::min(g.lo, 0), g.hi = std::min(g.hi, 0);
    if (width + g.lo + g.hi < width_range.x()) g.lo = std::max(g.lo, 0), g.hi = std::max(g.hi, 0);
    if (height + g.up > height_range.y() || height + g.up < height_range.x()) g.up = 0;
    segs.push_back(g);
  } while (s < length);
  return segs;
}

/// Boxes of one tunnel: per leg, cell slices along the leg, consecutive equal slices merged.
void tunnel_boxes(const Plan& t, const std::vector<Segment>& segs, std::vector<CellBox>* out) {
  float s_leg = 0;
  const int ext = (t.width + 1) / 2 + 1;  // legs reach past their ends: corners and junctions are covered
  for (std::size_t l = 1; l < t.xy.size(); ++l) {
    const Eigen::Vector2i p = t.xy[l - 1], q = t.xy[l];
    const int axis = p.x() != q.x() ? 0 : 1, lat = 1 - axis;
    const int dir = q[axis] > p[axis] ? 1 : -1;
    const int lo = std::min(p[axis], q[axis]) - ext, hi = std::max(p[axis], q[axis]) + ext;
    CellBox cur;
    bool open = false;
    for (int c = lo; c < hi; ++c) {
      const float s = s_leg + static_cast<float>(dir) * (static_cast<float>(c) + 0.5f - static_cast<float>(p[axis]));
      const float sc = std::clamp(s, 0.0f, t.length() - 1e-3f);
      const auto seg = std::lower_bound(segs.begin(), segs.end(), sc, [](const Segment& g, float v) { return g.s_end <= v; });
      const Segment& g = seg == segs.end() ? segs.back() : *seg;
      const int half_lo = t.width / 2, half_hi = t.width - half_lo;
      CellBox b;
      b.min[axis] = c;
      b.max[axis] = c + 1;
      b.min[lat] = p[lat] - half_lo - g.lo;
      b.max[lat] = p[lat] + half_hi + g.hi;
      b.min.z() = static_cast<int>(std::lround(t.floor_at(s)));
      b.max.z() = b.min.z() + t.height + g.up;
      if (open && b.min[lat] == cur.min[lat] && b.max[lat] == cur.max[lat] && b.min.z() == cur.min.z() &&
          b.max.z() == cur.max.z()) {
        cur.max[axis] = c + 1;
        continue;
      }
      if (open) out->push_back(cur);
      cur = b;
      open = true;
    }
    if (open) out->push_back(cur);
    s_leg += static_cast<float>(std::abs(q[axis] - p[axis]));
  }
}

/// Breadth-first reachability of a lattice graph with `excluded` edges removed.
bool lattice_connected(int gx, int gy, const std::vector<std::pair<int, int>>& excluded) {
  const int n = gx * gy;
  auto blocked = [&](int a, int b) {
    for (const auto& [p, q] : excluded)
      if ((p == a && q == b) || (p == b && q == a)) return true;
    return false;
  };
  std::vector<char> seen(static_cast<std::size_t>(n), 0);
  std::vector<int> stack{0};
  seen[0] = 1;
  int count = 1;
  while (!stack.empty()) {
    const int v = stack.back();
    stack.pop_back();
    const int x = v % gx, y = v / gx;
    const int nb[4][2] = {{x + 1, y}, {x - 1, y}, {x, y + 1}, {x, y - 1}};
    for (const auto& c : nb) {
      if (c[0] < 0 || c[0] >= gx || c[1] < 0 || c[1] >= gy) continue;
      const int w = c[1] * gx + c[0];
      if (seen[static_cast<std::size_t>(w)] || blocked(v, w)) continue;
      seen[static_cast<std::size_t>(w)] = 1;
      ++count;
      stack.push_back(w);
    }
  }
  return count == n;
}

std::string compass(const Eigen::Vector2f& f) {
  if (std::abs(f.x() - 0.5f) < 0.1f && std::abs(f.y() - 0.5f) < 0.1f) return "center";
  return std::string(f.y() < 0.5f ? "south" : "north") + (f.x() < 0.5f ? "-west" : "-east");
}

}  // namespace

// ----------------------------------------------------------------------------------------------

int MineLayout::degree(int n) const {
  int d = 0;
  for (const auto& t : tunnels) d += (t.a == n) + (t.b == n);
  return d;
}

void MineConfig::validate() const {
  auto need = [](bool ok, const char* what) {
    if (!ok) throw std::invalid_argument(std::string("MineConfig: ") + what);
  };
  need(cell_m >= 0.1f && cell_m <= 2.0f, "cell_m must be in [0.1, 2] m");
  need(std::isfinite(extent_m.x()) && std::isfinite(extent_m.y()) && extent_m.minCoeff() >= node_spacing_m,
       "extent_m must be finite and at least node_spacing_m in x and y");
  need(extent_m.maxCoeff() <= 20000.0f, "extent_m must be at most 20 km");
  need(levels >= 1 && levels <= 16, "levels must be in 1..16");
  need(node_spacing_m >= 20.0f, "node_spacing_m must be >= 20 m");
  need(node_jitter >= 0.0f && node_spacing_m * (0.5f - 3.0f * node_jitter) >= 2.0f * max_width_m + junction_room_extra_m,
       "node_jitter must be >= 0 and leave node_spacing_m (1/2 - 3 node_jitter) >= 2 max_width_m + junction_room_extra_m "
       "(the gap between tunnels of neighbouring nodes)");
  need(min_width_m >= 4.0f * cell_m && max_width_m >= min_width_m, "need min_width_m >= 4 cell_m and max_width_m >= min_width_m");
  need(main_width_m >= min_width_m && main_width_m <= max_width_m, "main_width_m must be in [min_width_m, max_width_m]");
  need(max_width_m + junction_room_extra_m <= 0.25f * node_spacing_m, "max_width_m + junction_room_extra_m must be <= node_spacing_m / 4");
  need(min_height_m >= 4.0f * cell_m && max_height_m >= min_height_m, "need min_height_m >= 4 cell_m and max_height_m >= min_height_m");
  need(level_spacing_m >= max_height_m + 2.0f * cell_m + 1.0f, "level_spacing_m must exceed max_height_m by 1 m + 2 cells (rock between levels)");
  need(min_segment_m >= cell_m && max_segment_m >= min_segment_m, "need min_segment_m >= cell_m and max_segment_m >= min_segment_m");
  need(extra_loops_per_level >= 0 && stubs_per_level >= 0 && ramps_per_gap >= 0, "counts must be >= 0");
  need(levels == 1 || ramps_per_gap >= 1, "ramps_per_gap must be >= 1 when there are several levels");
  need(min_stub_m >= max_width_m && max_stub_m >= min_stub_m &&
           max_stub_m <= 0.45f * node_spacing_m * (1.0f - 2.0f * node_jitter),
       "need max_width_m <= min_stub_m <= max_stub_m <= 0.45 node_spacing_m (1 - 2 node_jitter)");
  need(max_ramp_grade > 0.0f && max_ramp_grade <= 1.0f, "max_ramp_grade must be in (0, 1]");
  need(ramp_flat_m >= 0.0f, "ramp_flat_m must be >= 0");
  need(junction_room_extra_m >= 0.0f && rock_margin_m >= cell_m && floor_margin_m >= cell_m,
       "junction_room_extra_m must be >= 0, rock_margin_m and floor_margin_m >= cell_m");
  need(num_starts >= 1 && min_start_clearance_m >= 0.0f && min_start_separation_m >= 0.0f,
       "num_starts must be >= 1, start clearance and separation >= 0");
}

CellUnionMesh mesh_cell_union(const std::vector<CellBox>& boxes, const Eigen::Vector3i& dims, float cell_m,
                              const Eigen::Vector3f& origin) {
  if ((dims.array() < 1).any() || (dims.array() >= (1 << kBits) - 1).any())
    throw std::invalid_argument("mesh_cell_union: dims must be in [1, 2^21 - 2] per axis");
  if (!(cell_m > 0.0f) || !std::isfinite(cell_m) || !origin.allFinite())
    throw std::invalid_argument("mesh_cell_union: cell_m must be > 0 and finite, origin finite");
  for (const CellBox& b : boxes)
    if ((b.min.array() < 0).any() || (b.max.array() > dims.array()).any() || (b.max.array() <= b.min.array()).any())
      throw std::invalid_argument("mesh_cell_union: every box must be non-empty and inside the lattice");
  CellGrid g(dims);
  for (const CellBox& b : boxes) g.fill(b);
  CellUnionMesh out;
  out.joined_cells = join_contacts(&g);
  out.free_cells = g.count();
  out.mesh = triangulate(merge_runs(face_runs(g)), cell_m, origin);
  return out;
}

ProceduralMine generate_mine(const MineConfig& cfg) {
  cfg.validate();
  using Kind = MineLayout::Kind;
  const float c = cfg.cell_m;
  auto cells = [c](float m) { return static_cast<int>(std::lround(m / c)); };
  Rng rng(cfg.seed, 1);

  // Lattice geometry, in cells. Node coordinates are cell corners (lattice planes).
  const int margin = static_cast<int>(std::ceil((cfg.rock_margin_m + 0.5f * (cfg.max_width_m + cfg.junction_room_extra_m)) / c)) + 2;
  const Eigen::Vector2i extent(cells(cfg.extent_m.x()), cells(cfg.extent_m.y()));
  const int gx = std::max(2, static_cast<int>(std::lround(cfg.extent_m.x() / cfg.node_spacing_m)) + 1);
  const int gy = std::max(2, static_cast<int>(std::lround(cfg.extent_m.y() / cfg.node_spacing_m)) + 1);
  const Eigen::Vector2f pitch(float(extent.x()) / float(gx - 1), float(extent.y()) / float(gy - 1));
  const int level_step = cells(cfg.level_spacing_m);
  const int z_first = static_cast<int>(std::ceil(cfg.floor_margin_m / c));
  const Eigen::Vector2i width_range(cells(cfg.min_width_m), std::max(cells(cfg.min_width_m), cells(cfg.max_width_m)));
  const Eigen::Vector2i height_range(cells(cfg.min_height_m), std::max(cells(cfg.min_height_m), cells(cfg.max_height_m)));
  const int main_width_min = std::clamp(cells(cfg.main_width_m), width_range.x(), width_range.y());
  const int room_extra = static_cast<int>(std::ceil(cfg.junction_room_extra_m / c));
  const Eigen::Vector3i dims(extent.x() + 2 * margin, extent.y() + 2 * margin,
                             z_first + (cfg.levels - 1) * level_step + height_range.y() + 1 +
                                 static_cast<int>(std::ceil(cfg.floor_margin_m / c)));
  const int per_level = gx * gy;

  std::vector<Eigen::Vector2i> lattice(static_cast<std::size_t>(per_level));
  for (int y = 0; y < gy; ++y)
    for (int x = 0; x < gx; ++x) {
      const bool inner_x = x > 0 && x < gx - 1, inner_y = y > 0 && y < gy - 1;
      const double jx = rng.uniform(-1.0, 1.0) * double(cfg.node_jitter * pitch.x());
      const double jy = rng.uniform(-1.0, 1.0) * double(cfg.node_jitter * pitch.y());
      // Border nodes move only along their border, so the network spans the extent exactly.
      lattice[static_cast<std::size_t>(y * gx + x)] =
          Eigen::Vector2i(margin + static_cast<int>(std::lround(double(float(x) * pitch.x()) + (inner_x ? jx : 0.0))),
                          margin + static_cast<int>(std::lround(double(float(y) * pitch.y()) + (inner_y ? jy : 0.0))));
    }
  auto node_id = [per_level](int level, int lattice_index) { return level * per_level + lattice_index; };
  auto floor_z = [&](int level) { return z_first + level * level_step; };

  // Lattice edges (a < b), direction codes at a and b: 0 +x, 1 -x, 2 +y, 3 -y.
  struct LatticeEdge {
    int a, b, axis;
  };
  std::vector<LatticeEdge> lattice_edges;
  for (int y = 0; y < gy; ++y)
    for (int x = 0; x < gx; ++x) {
      if (x + 1 < gx) lattice_edges.push_back({y * gx + x, y * gx + x + 1, 0});
      if (y + 1 < gy) lattice_edges.push_back({y * gx + x, (y + 1) * gx + x, 1});
    }
  std::vector<Plan> plans;
  std::vector<std::array<char, 4>> used(static_cast<std::size_t>(per_level * cfg.levels), {0, 0, 0, 0});
  auto mark = [&](int level, const LatticeEdge& e) {
    used[static_cast<std::size_t>(node_id(level, e.a))][static_cast<std::size_t>(2 * e.axis)] = 1;
    used[static_cast<std::size_t>(node_id(level, e.b))][static_cast<std::size_t>(2 * e.axis + 1)] = 1;
  };
  auto random_width = [&](int lo) { return rng.integer(lo, width_range.y()); };
  auto random_height = [&] { return rng.integer(height_range.x(), height_range.y()); };

  // 2. Ramps between adjacent levels, on lattice edges no level uses.
  std::vector<std::pair<int, int>> ramp_edges;
  std::vector<char> ramp_node(static_cast<std::size_t>(per_level), 0);
  const float flat = std::max(float(cells(cfg.ramp_flat_m)), 0.0f);
  for (int gap = 0; gap + 1 < cfg.levels; ++gap)
    for (int r = 0; r < cfg.ramps_per_gap; ++r) {
      bool placed = false;
      for (int attempt = 0; attempt < 4000 && !placed; ++attempt) {
        const auto& e = lattice_edges[static_cast<std::size_t>(rng.integer(0, static_cast<int>(lattice_edges.size()) - 1))];
        const bool flip = rng.uniform() < 0.5;
        if (ramp_node[static_cast<std::size_t>(e.a)] || ramp_node[static_cast<std::size_t>(e.b)]) continue;
        Plan p;
        p.kind = Kind::Ramp;
        const int lo = flip ? e.b : e.a, hi = flip ? e.a : e.b;
        p.a = node_id(gap, lo);
        p.b = node_id(gap + 1, hi);
        p.xy = dogleg(lattice[static_cast<std::size_t>(lo)], lattice[static_cast<std::size_t>(hi)], e.axis);
        p.za = float(floor_z(gap));
        p.zb = float(floor_z(gap + 1));
        const float len = p.length();
        p.s0 = flat + float(width_range.y() + room_extra);
        p.s1 = len - p.s0;
        if (p.s1 - p.s0 < float(level_step) / cfg.max_ramp_grade) continue;
        auto excluded = ramp_edges;
        excluded.emplace_back(e.a, e.b);
        if (!lattice_connected(gx, gy, excluded)) continue;
        p.width = random_width(width_range.x());
        p.height = random_height();
        ramp_edges.emplace_back(e.a, e.b);
        ramp_node[static_cast<std::size_t>(e.a)] = ramp_node[static_cast<std::size_t>(e.b)] = 1;
        for (int level = 0; level < cfg.levels; ++level) mark(level, e);
        plans.push_back(p);
        placed = true;
      }
      if (!placed)
        throw std::runtime_error("generate_mine: no lattice edge for ramp " + std::to_string(r) + " between levels " +
                                 std::to_string(gap) + " and " + std::to_string(gap + 1) + " (long enough for grade " +
                                 std::to_string(cfg.max_ramp_grade) +
                                 ", between nodes no other ramp uses, leaving the lattice connected); raise "
                                 "node_spacing_m or max_ramp_grade, or lower ramps_per_gap");
    }
  auto is_ramp_edge = [&](const LatticeEdge& e) {
    for (const auto& [a, b] : ramp_edges)
      if (a == e.a && b == e.b) return true;
    return false;
  };

  // 3. Drifts per level: the main drift row, a random spanning tree, loops; then stubs.
  std::vector<Eigen::Vector3i> stub_tips;  // (x, y, level)
  for (int level = 0; level < cfg.levels; ++level) {
    const int main_row = rng.integer(1, std::max(1, gy - 2));
    struct Cand {
      LatticeEdge e;
      double w;
    };
    std::vector<Cand> cands;
    for (const auto& e : lattice_edges) {
      if (is_ramp_edge(e)) continue;
      const bool main = e.axis == 0 && e.a / gx == main_row;
      cands.push_back({e, main ? -1.0 : rng.uniform()});
    }
    std::stable_sort(cands.begin(), cands.end(), [](const Cand& p, const Cand& q) { return p.w < q.w; });
    std::vector<int> parent(static_cast<std::size_t>(per_level));
    std::iota(parent.begin(), parent.end(), 0);
    auto root = [&parent](int v) {
      while (parent[static_cast<std::size_t>(v)] != v)
        v = parent[static_cast<std::size_t>(v)] = parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(v)])];
      return v;
    };
    std::vector<Cand> unused;
    auto add_drift = [&](const Cand& cand) {
      Plan p;
      p.kind = cand.w < 0 ? Kind::MainDrift : Kind::Drift;
      p.a = node_id(level, cand.e.a);
      p.b = node_id(level, cand.e.b);
      p.xy = dogleg(lattice[static_cast<std::size_t>(cand.e.a)], lattice[static_cast<std::size_t>(cand.e.b)], cand.e.axis);
      p.za = p.zb = float(floor_z(level));
      p.width = random_width(cand.w < 0 ? main_width_min : width_range.x());
      p.height = random_height();
      mark(level, cand.e);
      plans.push_back(p);
    };
    for (const auto& cand : cands) {
      const int ra = root(cand.e.a), rb = root(cand.e.b);
      if (ra != rb) {
        parent[static_cast<std::size_t>(ra)] = rb;
        add_drift(cand);
      } else {
        unused.push_back(cand);
      }
    }
    for (int l = 0; l < cfg.extra_loops_per_level && !unused.empty(); ++l) {
      const auto pick = static_cast<std::size_t>(rng.integer(0, static_cast<int>(unused.size()) - 1));
      add_drift(unused[pick]);
      unused.erase(unused.begin() + static_cast<std::ptrdiff_t>(pick));
    }
    // Stubs: along an unused lattice direction that has a neighbour (never out of the network).
    int placed = 0;
    for (int attempt = 0; attempt < 50 * cfg.stubs_per_level && placed < cfg.stubs_per_level; ++attempt) {
      const int n = rng.integer(0, per_level - 1), dir = rng.integer(0, 3);
      const double len_m = rng.uniform(cfg.min_stub_m, cfg.max_stub_m);
      const int x = n % gx, y = n / gx;
      const int nx = x + (dir == 0) - (dir == 1), ny = y + (dir == 2) - (dir == 3);
      if (nx < 0 || nx >= gx || ny < 0 || ny >= gy) continue;
      auto& u = used[static_cast<std::size_t>(node_id(level, n))];
      if (u[static_cast<std::size_t>(dir)]) continue;
      u[static_cast<std::size_t>(dir)] = 1;
      const Eigen::Vector2i from = lattice[static_cast<std::size_t>(n)];
      Eigen::Vector2i tip = from;
      tip[dir / 2] += (dir % 2 == 0 ? 1 : -1) * cells(static_cast<float>(len_m));
      Plan p;
      p.kind = Kind::Stub;
      p.a = node_id(level, n);
      p.b = cfg.levels * per_level + static_cast<int>(stub_tips.size());
      p.xy = {from, tip};
      p.za = p.zb = float(floor_z(level));
      p.width = random_width(width_range.x());
      p.height = random_height();
      stub_tips.emplace_back(tip.x(), tip.y(), level);
      plans.push_back(p);
      ++placed;
    }
  }

  // The layout: nodes, tunnels (floor centrelines in metres), degrees, junctions, dead ends.
  ProceduralMine out;
  MineLayout& L = out.layout;
  for (int level = 0; level < cfg.levels; ++level)
    for (int i = 0; i < per_level; ++i) {
      const Eigen::Vector2i& p = lattice[static_cast<std::size_t>(i)];
      L.nodes.emplace_back(c * float(p.x()), c * float(p.y()), c * float(floor_z(level)));
      L.node_level.push_back(level);
    }
  for (const auto& t : stub_tips) {
    L.nodes.emplace_back(c * float(t.x()), c * float(t.y()), c * float(floor_z(t.z())));
    L.node_level.push_back(t.z());
  }
  std::vector<int> degree(L.nodes.size(), 0), max_width(L.nodes.size(), 0), max_height(L.nodes.size(), 0);
  for (const Plan& p : plans) {
    MineLayout::Tunnel t;
    t.a = p.a;
    t.b = p.b;
    t.kind = p.kind;
    t.width_m = c * float(p.width);
    t.height_m = c * float(p.height);
    float s = 0;
    auto point = [&](const Eigen::Vector2f& xy, float sc) { return Eigen::Vector3f(c * xy.x(), c * xy.y(), c * p.floor_at(sc)); };
    t.path.push_back(point(p.xy[0].cast<float>(), 0));
    for (std::size_t i = 1; i < p.xy.size(); ++i) {
      const Eigen::Vector2f a = p.xy[i - 1].cast<float>(), b = p.xy[i].cast<float>();
      const float len = (b - a).cwiseAbs().sum();
      for (float br : {p.s0, p.s1})  // slope breakpoints inside this leg
        if (p.s1 > p.s0 && br > s && br < s + len) t.path.push_back(point(a + (b - a) * ((br - s) / len), br));
      s += len;
      t.path.push_back(point(b, s));
    }
    L.tunnels.push_back(std::move(t));
    for (int n : {p.a, p.b}) {
      ++degree[static_cast<std::size_t>(n)];
      max_width[static_cast<std::size_t>(n)] = std::max(max_width[static_cast<std::size_t>(n)], p.width);
      max_height[static_cast<std::size_t>(n)] = std::max(max_height[static_cast<std::size_t>(n)], p.height);
    }
  }
  L.room_half_size_m.assign(L.nodes.size(), 0.0f);

  // 4. Boxes: tunnels (with roughness), junction rooms; then the mesh.
  std::vector<CellBox> boxes;
  Rng rough(cfg.seed, 2);
  const float seg_min = cfg.min_segment_m / c, seg_max = cfg.max_segment_m / c;
  for (const Plan& p : plans)
    tunnel_boxes(p, roughness(rough, p.length(), p.width, p.height, width_range, height_range, seg_min, seg_max), &boxes);
  for (std::size_t n = 0; n < L.nodes.size(); ++n) {
    if (degree[n] >= 3) L.junctions.push_back(static_cast<int>(n));
    if (degree[n] == 1) L.dead_ends.push_back(static_cast<int>(n));
    if (degree[n] < 3) continue;
    const int half = (max_width[n] + room_extra + 1) / 2;
    const Eigen::Vector3i centre(cells(L.nodes[n].x()), cells(L.nodes[n].y()), cells(L.nodes[n].z()));
    boxes.push_back({Eigen::Vector3i(centre.x() - half, centre.y() - half, centre.z()),
                     Eigen::Vector3i(centre.x() + half, centre.y() + half, centre.z() + max_height[n])});
    L.room_half_size_m[n] = c * float(half);
  }
  CellUnionMesh cm = mesh_cell_union(boxes, dims, c, Eigen::Vector3f::Zero());
  out.mesh = std::move(cm.mesh);
  out.free_cells = cm.free_cells;
  out.joined_cells = cm.joined_cells;
  out.bounds.min = Eigen::Vector3f::Zero();
  out.bounds.max = c * dims.cast<float>();

  // 5. Start poses: junction rooms nearest each target, at mid height.
  const RayCaster caster(out.mesh);
  const std::array<Eigen::Vector2f, 5> targets = {Eigen::Vector2f(0.5f, 0.5f), Eigen::Vector2f(0.5f, 0.5f),
                                                  Eigen::Vector2f(0.25f, 0.25f), Eigen::Vector2f(0.75f, 0.75f),
                                                  Eigen::Vector2f(0.25f, 0.75f)};
  for (int s = 0; s < cfg.num_starts; ++s) {
    const Eigen::Vector2f f = targets[static_cast<std::size_t>(s) % targets.size()];
    const int level = s % cfg.levels;
    const Eigen::Vector2f goal = c * (Eigen::Vector2f(float(margin), float(margin)) + f.cwiseProduct(extent.cast<float>()));
    std::vector<std::pair<float, int>> order;
    for (int n : L.junctions)
      if (L.node_level[static_cast<std::size_t>(n)] == level)
        order.emplace_back((L.nodes[static_cast<std::size_t>(n)].head<2>() - goal).norm(), n);
    std::sort(order.begin(), order.end());
    bool found = false;
    for (const auto& [dist, n] : order) {
      Eigen::Vector3f p = L.nodes[static_cast<std::size_t>(n)];
      p.z() += 0.5f * c * float(max_height[static_cast<std::size_t>(n)]);
      bool far = true;
      for (const auto& q : L.start_positions) far = far && (q - p).norm() >= cfg.min_start_separation_m;
      if (!far) continue;
      const float clearance = caster.closest_distance(p, 10.0f);
      if (clearance < cfg.min_start_clearance_m) continue;
      // Face along the first tunnel at this node.
      Eigen::Vector3f along = Eigen::Vector3f::UnitX();
      for (const auto& t : L.tunnels) {
        if (t.a == n) along = t.path[1] - t.path[0];
        else if (t.b == n) along = t.path[t.path.size() - 2] - t.path.back();
        else continue;
        break;
      }
      L.start_positions.push_back(p);
      L.start_yaw_rad.push_back(std::atan2(static_cast<double>(along.y()), static_cast<double>(along.x())));
      L.start_clearance_m.push_back(clearance == RayCaster::kNoHit ? 10.0f : clearance);
      std::string name = "level" + std::to_string(level) + "-" + compass(f);
      if (s >= static_cast<int>(targets.size())) name += "-" + std::to_string(s);
      L.start_names.push_back(name);
      found = true;
      break;
    }
    if (!found)
      throw std::runtime_error("generate_mine: seed " + std::to_string(cfg.seed) + " has no junction on level " +
                               std::to_string(level) + " with " + std::to_string(cfg.min_start_clearance_m) +
                               " m clearance for start " + std::to_string(s));
  }
  return out;
}

}  // namespace gmmx::sim
