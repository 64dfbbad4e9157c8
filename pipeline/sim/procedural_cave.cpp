#include "pipeline/sim/procedural_cave.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <unordered_map>

#include "pipeline/random.h"
#include "pipeline/sim/ray_caster.h"

namespace gmmx::sim {
namespace {

/// The cave's uniform numbers: draw n of stream s is Philox(seed; s, n, "CAVE").
struct Stream : random::UniformStream {
  Stream(std::uint64_t seed, std::uint32_t stream) : UniformStream(seed, stream, 0x43415645u /* "CAVE" */) {}
};

/// Smooth 3-D value noise in [-1, 1]: Philox values at lattice points, smoothstep trilinear.
class ValueNoise {
 public:
  ValueNoise(std::uint64_t seed, std::uint32_t octave, float wavelength_m)
      : seed_(seed), octave_(octave), inv_(1.0f / wavelength_m) {}
  float operator()(const Eigen::Vector3f& p) const {
    const Eigen::Vector3f q = p * inv_;
    const Eigen::Vector3f f = q.array().floor();
    const Eigen::Vector3f t = q - f;
    const Eigen::Vector3f s = t.array() * t.array() * (3.0f - 2.0f * t.array());
    const int x0 = static_cast<int>(f.x()), y0 = static_cast<int>(f.y()), z0 = static_cast<int>(f.z());
    float acc = 0.0f;
    for (int c = 0; c < 8; ++c) {
      const int dx = c & 1, dy = (c >> 1) & 1, dz = (c >> 2) & 1;
      const float w = (dx ? s.x() : 1.0f - s.x()) * (dy ? s.y() : 1.0f - s.y()) * (dz ? s.z() : 1.0f - s.z());
      acc += w * lattice(x0 + dx, y0 + dy, z0 + dz);
    }
    return acc;
  }

 private:
  float lattice(int i, int j, int k) const {
    const std::uint64_t key = seed_ ^ 0x9e3779b9u;  // the low word flipped: lattice values apart from Stream's
    const auto r = random::philox(static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(j),
                                  static_cast<std::uint32_t>(k), octave_, key);
    return static_cast<float>(2.0 * random::uniform32(r[0]) - 1.0);
  }
  std::uint64_t seed_;
  std::uint32_t octave_;
  float inv_;
};

/// A tunnel piece: a capsule from a to b whose horizontal radius goes ra -> rb; its vertical extent
/// is the radius squashed to at most the half height.
struct Capsule {
  Eigen::Vector3f a, b;
  float ra, rb;
};

struct Ellipsoid {
  Eigen::Vector3f c, axes;
};

/// The free-space field sampled on grid vertices: value > 0 is free (about the distance inside, m).
struct Field {
  Eigen::Vector3f origin;
  float h;
  int nx, ny, nz;
  std::vector<float> v;
  std::size_t index(int i, int j, int k) const {
    return (static_cast<std::size_t>(k) * static_cast<std::size_t>(ny) + static_cast<std::size_t>(j)) *
               static_cast<std::size_t>(nx) + static_cast<std::size_t>(i);
  }
  /// Grid vertex index range covering [lo, hi], clamped to the grid.
  void range(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, Eigen::Vector3i* i0, Eigen::Vector3i* i1) const {
    const int n[3] = {nx, ny, nz};
    for (int a = 0; a < 3; ++a) {
      (*i0)[a] = std::max(0, static_cast<int>(std::floor((lo[a] - origin[a]) / h)));
      (*i1)[a] = std::min(n[a] - 1, static_cast<int>(std::ceil((hi[a] - origin[a]) / h)));
    }
  }
  Eigen::Vector3f point(int i, int j, int k) const { return origin + h * Eigen::Vector3f(float(i), float(j), float(k)); }
};

void carve_capsule(Field* f, const Capsule& c, float max_half_height) {
  const float r_max = std::max(c.ra, c.rb);
  const Eigen::Vector3f lo = c.a.cwiseMin(c.b).array() - r_max, hi = c.a.cwiseMax(c.b).array() + r_max;
  Eigen::Vector3i i0, i1;
  f->range(lo, hi, &i0, &i1);
  const Eigen::Vector3f d = c.b - c.a;
  const float len2 = std::max(d.squaredNorm(), 1e-12f);
  for (int k = i0.z(); k <= i1.z(); ++k)
    for (int j = i0.y(); j <= i1.y(); ++j)
      for (int i = i0.x(); i <= i1.x(); ++i) {
        const Eigen::Vector3f p = f->point(i, j, k);
        const float t = std::clamp((p - c.a).dot(d) / len2, 0.0f, 1.0f);
        const float r = c.ra + t * (c.rb - c.ra);
        const float hv = std::min(r, max_half_height);
        Eigen::Vector3f q = p - (c.a + t * d);
        q.z() *= r / hv;  // squash: an ellipse r wide and hv high
        float& v = f->v[f->index(i, j, k)];
        v = std::max(v, r - q.norm());
      }
}

void carve_ellipsoid(Field* f, const Ellipsoid& e) {
  const Eigen::Vector3f lo = e.c - e.axes, hi = e.c + e.axes;
  Eigen::Vector3i i0, i1;
  f->range(lo, hi, &i0, &i1);
  const float scale = e.axes.minCoeff();
  for (int k = i0.z(); k <= i1.z(); ++k)
    for (int j = i0.y(); j <= i1.y(); ++j)
      for (int i = i0.x(); i <= i1.x(); ++i) {
        const Eigen::Vector3f q = (f->point(i, j, k) - e.c).cwiseQuotient(e.axes);
        float& v = f->v[f->index(i, j, k)];
        v = std::max(v, scale * (1.0f - q.norm()));
      }
}

/// Marching tetrahedra over the Kuhn split of each grid cube (6 tetrahedra around the 0-7
/// diagonal; the split is the same in every cube, so faces match and the surface is closed).
/// Triangles face the free side (counter-clockwise seen from inside the cave).
TriangleMesh marching_tetrahedra(const Field& f) {
  // Cube corner c = dx | dy << 1 | dz << 2. The 6 tetrahedra: 0, e_a, e_a + e_b, 7 for every axis
  // order (a, b).
  static constexpr int kTets[6][4] = {{0, 1, 3, 7}, {0, 1, 5, 7}, {0, 2, 3, 7},
                                      {0, 2, 6, 7}, {0, 4, 5, 7}, {0, 4, 6, 7}};
  std::vector<float> verts;
  std::vector<std::uint32_t> tris;
  std::unordered_map<std::uint64_t, std::uint32_t> edge_vertex;
  edge_vertex.reserve(1 << 18);
  // The field's sign only: 0 is treated as rock, and values within 1e-4 m of 0 are pushed to rock,
  // so no surface vertex lands exactly on a grid vertex (which would duplicate vertices).
  auto value = [&](std::size_t idx) {
    const float v = f.v[idx];
    return v > 1e-4f ? v : std::min(v, -1e-4f);
  };
  struct Corner {
    std::size_t idx;
    Eigen::Vector3f p;
    float v;
  };
  auto edge = [&](const Corner& a, const Corner& b) -> std::uint32_t {
    const Corner& lo = a.idx < b.idx ? a : b;
    const Corner& hi = a.idx < b.idx ? b : a;
    const std::uint64_t key = (static_cast<std::uint64_t>(lo.idx) << 32) | hi.idx;
    const auto it = edge_vertex.find(key);
    if (it != edge_vertex.end()) return it->second;
    const float t = lo.v / (lo.v - hi.v);
    const Eigen::Vector3f p = lo.p + t * (hi.p - lo.p);
    const auto id = static_cast<std::uint32_t>(verts.size() / 3);
    verts.insert(verts.end(), {p.x(), p.y(), p.z()});
    edge_vertex.emplace(key, id);
    return id;
  };
  auto emit = [&](std::uint32_t a, std::uint32_t b, std::uint32_t c, const Eigen::Vector3f& towards_free) {
    const Eigen::Map<const Eigen::Vector3f> pa(&verts[3 * a]), pb(&verts[3 * b]), pc(&verts[3 * c]);
    const Eigen::Vector3f n = (pb - pa).cross(pc - pa);
    if (n.dot(towards_free) >= 0.0f) tris.insert(tris.end(), {a, b, c});
    else tris.insert(tris.end(), {a, c, b});
  };
  for (int k = 0; k + 1 < f.nz; ++k)
    for (int j = 0; j + 1 < f.ny; ++j)
      for (int i = 0; i + 1 < f.nx; ++i) {
        std::array<Corner, 8> cube;
        int n_free = 0;
        for (int c = 0; c < 8; ++c) {
          const int ii = i + (c & 1), jj = j + ((c >> 1) & 1), kk = k + ((c >> 2) & 1);
          const std::size_t idx = f.index(ii, jj, kk);
          cube[static_cast<std::size_t>(c)] = {idx, f.point(ii, jj, kk), value(idx)};
          n_free += cube[static_cast<std::size_t>(c)].v > 0;
        }
        if (n_free == 0 || n_free == 8) continue;
        for (const auto& tet : kTets) {
          std::array<const Corner*, 4> in{}, out{};
          int ni = 0, no = 0;
          for (int c : tet) {
            const Corner& cc = cube[static_cast<std::size_t>(c)];
            if (cc.v > 0) in[static_cast<std::size_t>(ni++)] = &cc;
            else out[static_cast<std::size_t>(no++)] = &cc;
          }
          if (ni == 0 || ni == 4) continue;
          Eigen::Vector3f free_c = Eigen::Vector3f::Zero(), rock_c = Eigen::Vector3f::Zero();
          for (int q = 0; q < ni; ++q) free_c += in[static_cast<std::size_t>(q)]->p / float(ni);
          for (int q = 0; q < no; ++q) rock_c += out[static_cast<std::size_t>(q)]->p / float(no);
          const Eigen::Vector3f towards_free = free_c - rock_c;
          if (ni == 1 || ni == 3) {
            const Corner* apex = ni == 1 ? in[0] : out[0];
            const auto& others = ni == 1 ? out : in;
            emit(edge(*apex, *others[0]), edge(*apex, *others[1]), edge(*apex, *others[2]), towards_free);
          } else {  // 2 and 2: a quad in0-out0, in0-out1, in1-out1, in1-out0
            const std::uint32_t a = edge(*in[0], *out[0]), b = edge(*in[0], *out[1]);
            const std::uint32_t c = edge(*in[1], *out[1]), d = edge(*in[1], *out[0]);
            emit(a, b, c, towards_free);
            emit(a, c, d, towards_free);
          }
        }
      }
  TriangleMesh m;
  m.vertices = Eigen::Map<const Eigen::Matrix3Xf>(verts.data(), 3, static_cast<Eigen::Index>(verts.size() / 3));
  m.triangles = Eigen::Map<const Eigen::Matrix<std::uint32_t, 3, Eigen::Dynamic>>(
      tris.data(), 3, static_cast<Eigen::Index>(tris.size() / 3));
  return m;
}

}  // namespace

ProceduralCave generate_cave(const CaveConfig& cfg) {
  if (!(cfg.resolution_m > 0.05f) || !(cfg.min_width_m > 4.0f * cfg.resolution_m) ||
      !(cfg.max_width_m >= cfg.min_width_m) || !(cfg.size_m.minCoeff() >= 4.0f) || !(cfg.max_half_height_m > 0.5f) ||
      cfg.extra_loops < 0 || cfg.spurs < 0 || cfg.num_starts < 1 || !(cfg.wall_margin_m >= cfg.resolution_m))
    throw std::invalid_argument(
        "generate_cave: need resolution_m > 0.05, min_width_m > 4 * resolution_m, max_width_m >= min_width_m, "
        "every size_m >= 4 m, max_half_height_m > 0.5, wall_margin_m >= resolution_m and non-negative counts");
  const Eigen::Vector3f size = cfg.size_m;
  const float margin = cfg.wall_margin_m;
  const float r_min = 0.5f * cfg.min_width_m, r_max = 0.5f * cfg.max_width_m;
  Stream layout_rng(cfg.seed, 1);

  // 1. Nodes: a jittered grid, about one per 10 m x 10 m.
  const int gx = std::max(2, static_cast<int>(std::lround(size.x() / 10.0f)));
  const int gy = std::max(2, static_cast<int>(std::lround(size.y() / 10.0f)));
  const float cx = size.x() / float(gx), cy = size.y() / float(gy);
  CaveLayout L;
  std::vector<float> node_r;
  const float z_mid = 0.5f * size.z();
  for (int y = 0; y < gy; ++y)
    for (int x = 0; x < gx; ++x) {
      Eigen::Vector3f p((float(x) + 0.5f) * cx + float(layout_rng.uniform(-0.2, 0.2)) * cx,
                        (float(y) + 0.5f) * cy + float(layout_rng.uniform(-0.2, 0.2)) * cy,
                        z_mid + float(layout_rng.uniform(-0.4, 0.3)));
      L.nodes.push_back(p);
      const float border = std::min({p.x(), size.x() - p.x(), p.y(), size.y() - p.y()}) - margin - 0.5f;
      // Junction rooms at least 3.2 m wide so start poses there have > 1.5 m clearance.
      node_r.push_back(std::clamp(float(layout_rng.uniform(1.6, 3.0)), std::min(1.6f, border), std::max(std::min(border, r_max), 0.5f)));
    }
  auto node_id = [gx](int x, int y) { return y * gx + x; };
  // 2. Random spanning tree (Kruskal over random weights) of the 4-neighbour grid, plus loops.
  struct Cand {
    int a, b;
    double w;
  };
  std::vector<Cand> cands;
  for (int y = 0; y < gy; ++y)
    for (int x = 0; x < gx; ++x) {
      if (x + 1 < gx) cands.push_back({node_id(x, y), node_id(x + 1, y), layout_rng.uniform()});
      if (y + 1 < gy) cands.push_back({node_id(x, y), node_id(x, y + 1), layout_rng.uniform()});
    }
  std::sort(cands.begin(), cands.end(), [](const Cand& p, const Cand& q) { return p.w < q.w; });
  std::vector<int> parent(L.nodes.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto root = [&parent](int v) {
    while (parent[static_cast<std::size_t>(v)] != v) v = parent[static_cast<std::size_t>(v)] = parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(v)])];
    return v;
  };
  std::vector<Cand> unused;
  for (const auto& c : cands) {
    const int ra = root(c.a), rb = root(c.b);
    if (ra != rb) {
      parent[static_cast<std::size_t>(ra)] = rb;
      L.edges.emplace_back(c.a, c.b);
    } else {
      unused.push_back(c);
    }
  }
  for (int e = 0; e < cfg.extra_loops && !unused.empty(); ++e) {
    const std::size_t pick = static_cast<std::size_t>(layout_rng.uniform() * double(unused.size())) % unused.size();
    L.edges.emplace_back(unused[pick].a, unused[pick].b);
    unused.erase(unused.begin() + static_cast<std::ptrdiff_t>(pick));
  }
  std::vector<int> degree(L.nodes.size(), 0);
  for (const auto& [a, b] : L.edges) ++degree[static_cast<std::size_t>(a)], ++degree[static_cast<std::size_t>(b)];

  // The chamber: the node with the most room around it among the interior ones.
  int chamber = 0;
  float best_room = -1.0f;
  for (std::size_t n = 0; n < L.nodes.size(); ++n) {
    const Eigen::Vector3f& p = L.nodes[n];
    const float room = std::min((p.x() - margin) / cfg.chamber_semi_axes_m.x(), (size.x() - margin - p.x()) / cfg.chamber_semi_axes_m.x());
    const float room_y = std::min((p.y() - margin) / cfg.chamber_semi_axes_m.y(), (size.y() - margin - p.y()) / cfg.chamber_semi_axes_m.y());
    const float score = std::min(room, room_y) + 0.3f * float(layout_rng.uniform());
    if (score > best_room) best_room = score, chamber = static_cast<int>(n);
  }
  L.chamber_center = L.nodes[static_cast<std::size_t>(chamber)];
  L.chamber_center.z() = z_mid;

  // 3. Capsule chains along every edge, curved by two jittered control points.
  std::vector<Capsule> capsules;
  auto clamp_inside = [&](Eigen::Vector3f p, float r) {
    for (int a = 0; a < 2; ++a) p[a] = std::clamp(p[a], margin + r, size[a] - margin - r);
    return p;
  };
  auto add_tunnel = [&](const Eigen::Vector3f& a, const Eigen::Vector3f& b, float ra, float rb) {
    const Eigen::Vector3f d = b - a;
    Eigen::Vector3f side(-d.y(), d.x(), 0.0f);
    side = side.norm() > 1e-6f ? Eigen::Vector3f(side.normalized()) : Eigen::Vector3f::UnitX();
    const float r_mid = float(layout_rng.uniform(r_min, r_max));
    std::array<Eigen::Vector3f, 4> pts;
    std::array<float, 4> rs = {ra, 0.5f * (ra + r_mid), 0.5f * (rb + r_mid), rb};
    pts[0] = a;
    pts[3] = b;
    for (int q = 1; q <= 2; ++q) {
      const float t = float(q) / 3.0f;
      Eigen::Vector3f p = a + t * d + side * float(layout_rng.uniform(-1.5, 1.5));
      p.z() += float(layout_rng.uniform(-0.35, 0.35));
      rs[static_cast<std::size_t>(q)] = std::clamp(rs[static_cast<std::size_t>(q)], r_min, r_max);
      pts[static_cast<std::size_t>(q)] = clamp_inside(p, std::min(rs[static_cast<std::size_t>(q)], 2.0f));
    }
    for (int q = 0; q < 3; ++q)
      capsules.push_back({pts[static_cast<std::size_t>(q)], pts[static_cast<std::size_t>(q) + 1],
                          rs[static_cast<std::size_t>(q)], rs[static_cast<std::size_t>(q) + 1]});
  };
  for (const auto& [a, b] : L.edges)
    add_tunnel(L.nodes[static_cast<std::size_t>(a)], L.nodes[static_cast<std::size_t>(b)],
               node_r[static_cast<std::size_t>(a)], node_r[static_cast<std::size_t>(b)]);
  for (std::size_t n = 0; n < L.nodes.size(); ++n)  // a rounded room at every node
    capsules.push_back({L.nodes[n], L.nodes[n], node_r[n], node_r[n]});
  // Spurs: short dead-end branches from random non-chamber nodes, away from the grid centre.
  for (int s = 0; s < cfg.spurs; ++s) {
    int n = static_cast<int>(layout_rng.uniform() * double(L.nodes.size())) % static_cast<int>(L.nodes.size());
    if (n == chamber) n = (n + 1) % static_cast<int>(L.nodes.size());
    const Eigen::Vector3f& p = L.nodes[static_cast<std::size_t>(n)];
    const double ang = layout_rng.uniform(0.0, 2.0 * M_PI);
    const float len = float(layout_rng.uniform(4.0, 7.0));
    const float r_tip = float(layout_rng.uniform(r_min, std::min(r_max, 1.6f)));
    Eigen::Vector3f tip = p + len * Eigen::Vector3f(float(std::cos(ang)), float(std::sin(ang)), 0.0f);
    tip = clamp_inside(tip, r_tip + 0.5f);
    tip.z() = p.z() + float(layout_rng.uniform(-0.3, 0.3));
    add_tunnel(p, tip, node_r[static_cast<std::size_t>(n)], r_tip);
    L.dead_ends.push_back(tip);
  }
  for (std::size_t n = 0; n < L.nodes.size(); ++n) {
    if (degree[n] >= 3) L.junctions.push_back(static_cast<int>(n));
    if (degree[n] == 1 && static_cast<int>(n) != chamber) L.dead_ends.push_back(L.nodes[n]);
  }

  // 4. The field: free where inside any capsule or the chamber, roughened by noise, clipped to the
  // volume less the margin (which keeps the surface closed and inside the bounds).
  Field f;
  f.h = cfg.resolution_m;
  f.origin = Eigen::Vector3f::Constant(-f.h);
  f.nx = static_cast<int>(std::ceil(size.x() / f.h)) + 3;
  f.ny = static_cast<int>(std::ceil(size.y() / f.h)) + 3;
  f.nz = static_cast<int>(std::ceil(size.z() / f.h)) + 3;
  f.v.assign(static_cast<std::size_t>(f.nx) * static_cast<std::size_t>(f.ny) * static_cast<std::size_t>(f.nz), -1e3f);
  for (const auto& c : capsules) carve_capsule(&f, c, cfg.max_half_height_m);
  carve_ellipsoid(&f, {L.chamber_center, cfg.chamber_semi_axes_m});
  const ValueNoise low(cfg.seed, 0, 2.5f), high(cfg.seed, 1, 2.5f / 3.0f);
  for (int k = 0; k < f.nz; ++k)
    for (int j = 0; j < f.ny; ++j)
      for (int i = 0; i < f.nx; ++i) {
        float& v = f.v[f.index(i, j, k)];
        if (v < -2.0f * cfg.noise_amplitude_m) continue;  // deep rock stays rock
        const Eigen::Vector3f p = f.point(i, j, k);
        v += cfg.noise_amplitude_m * (low(p) + high(p) / 3.0f);
        const float clip = std::min({p.x() - margin, size.x() - margin - p.x(), p.y() - margin,
                                     size.y() - margin - p.y(), p.z() - margin, size.z() - margin - p.z()});
        v = std::min(v, clip);
      }

  ProceduralCave out;
  out.mesh = marching_tetrahedra(f);
  out.bounds.min = Eigen::Vector3f::Zero();
  out.bounds.max = size;

  // 5. Start poses: the most open nodes, spread apart, facing along one of their tunnels.
  const RayCaster caster(out.mesh);
  struct Start {
    int node;
    float clearance;
  };
  std::vector<Start> starts;
  for (std::size_t n = 0; n < L.nodes.size(); ++n) {
    const float c = caster.closest_distance(L.nodes[n], 10.0f);
    starts.push_back({static_cast<int>(n), c == RayCaster::kNoHit ? 10.0f : c});
  }
  std::sort(starts.begin(), starts.end(), [](const Start& p, const Start& q) {
    return p.clearance != q.clearance ? p.clearance > q.clearance : p.node < q.node;
  });
  for (const auto& s : starts) {
    if (static_cast<int>(L.start_positions.size()) == cfg.num_starts) break;
    if (s.clearance < cfg.min_start_clearance_m) break;
    const Eigen::Vector3f& p = L.nodes[static_cast<std::size_t>(s.node)];
    bool far = true;
    for (const auto& q : L.start_positions) far = far && (q - p).norm() >= cfg.min_start_separation_m;
    if (!far) continue;
    int other = -1;
    for (const auto& [a, b] : L.edges)
      if (a == s.node || b == s.node) {
        other = a == s.node ? b : a;
        break;
      }
    const Eigen::Vector3f d = other >= 0 ? Eigen::Vector3f(L.nodes[static_cast<std::size_t>(other)] - p) : Eigen::Vector3f::UnitX();
    L.start_positions.push_back(p);
    L.start_yaw_rad.push_back(std::atan2(static_cast<double>(d.y()), static_cast<double>(d.x())));
    L.start_clearance_m.push_back(s.clearance);
  }
  if (static_cast<int>(L.start_positions.size()) < cfg.num_starts)
    throw std::runtime_error("generate_cave: seed " + std::to_string(cfg.seed) + " gives only " +
                             std::to_string(L.start_positions.size()) + " start poses with " +
                             std::to_string(cfg.min_start_clearance_m) + " m clearance; try another seed");
  out.layout = std::move(L);
  return out;
}

}  // namespace gmmx::sim
