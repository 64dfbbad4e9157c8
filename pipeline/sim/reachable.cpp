#include "pipeline/sim/reachable.h"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <system_error>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include "pipeline/sim/ground_truth.h"
#include "runtime/runtime.h"

namespace gmmx::sim {

namespace {

using Key = Eigen::Vector3i;
using Bits = CellSet::Block;

/// The bounds' lattice box [lo, hi) of keys (snapped outwards, as EntropyGrid).
struct KeyBox {
  Key lo, hi;
  bool contains(const Key& k) const { return (k.array() >= lo.array()).all() && (k.array() < hi.array()).all(); }
};

KeyBox key_box(const Box& bounds, float res) {
  if (!(res > 0.0f) || !std::isfinite(res)) throw std::invalid_argument("reachable: resolution_m must be finite and > 0");
  if (!bounds.min.allFinite() || !bounds.max.allFinite() || bounds.empty()) {
    throw std::invalid_argument("reachable: bounds must be finite and non-empty");
  }
  KeyBox b;
  b.lo = lattice_key(bounds.min, res);
  for (int a = 0; a < 3; ++a) {
    const double hi = std::ceil(static_cast<double>(bounds.max[a]) / static_cast<double>(res));
    if (!(std::abs(hi) < 1.0e9)) throw std::invalid_argument("reachable: bounds too far from the origin for the lattice");
    b.hi[a] = std::max(static_cast<int>(hi), b.lo[a] + 1);
  }
  return b;
}

// Slice layout of a CellSet block: bit x + 8 y of word z.
constexpr std::uint64_t kColumn0 = 0x0101010101010101ull;  // x == 0
constexpr std::uint64_t kColumn7 = 0x8080808080808080ull;  // x == 7
constexpr std::uint64_t kRow0 = 0xFFull;                   // y == 0

/// Cells of block b inside the key box, as bits.
Bits inside_mask(const Key& b, const KeyBox& box) {
  Bits m;
  auto range_bits = [&](int a) {  // bits j (0..7) of the local coordinates inside the box on axis a
    std::uint32_t bits = 0;
    for (int j = 0; j < 8; ++j) {
      const int k = b[a] * 8 + j;
      if (k >= box.lo[a] && k < box.hi[a]) bits |= 1u << j;
    }
    return bits;
  };
  const std::uint32_t xb = range_bits(0), yb = range_bits(1), zb = range_bits(2);
  std::uint64_t slice = 0;
  for (int y = 0; y < 8; ++y)
    if ((yb >> y) & 1u) slice |= static_cast<std::uint64_t>(xb) << (8 * y);
  for (int z = 0; z < 8; ++z) m.words[static_cast<std::size_t>(z)] = ((zb >> z) & 1u) ? slice : 0;
  return m;
}

/// Grows r inside free to its 6-connected closure within the block.
void close_in_block(Bits& r, const Bits& space) {
  for (;;) {
    bool changed = false;
    Bits n;
    for (std::size_t z = 0; z < 8; ++z) {
      const std::uint64_t w = r.words[z];
      std::uint64_t g = w | ((w << 1) & ~kColumn0) | ((w >> 1) & ~kColumn7) | (w << 8) | (w >> 8);
      if (z > 0) g |= r.words[z - 1];
      if (z < 7) g |= r.words[z + 1];
      n.words[z] = g & space.words[z];
      changed = changed || n.words[z] != w;
    }
    r = n;
    if (!changed) return;
  }
}

/// Pending seeds of a block waiting in the flood fill's queue.
struct Pending {
  Bits seeds;
  bool queued = false;
};

std::uint64_t fnv1a(const void* data, std::size_t n, std::uint64_t h = 1469598103934665603ull) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

void warn(const std::string& message) { std::fprintf(stderr, "gmmx: warning: %s\n", message.c_str()); }

// Cache file layout (native byte order, as the machine that wrote it): magic, then the key (mesh
// hash, start, bounds, resolution), the cell and block counts, per block its key (3 int32) and 8
// slices (8 uint64), and an FNV-1a 64 checksum of everything before it.
constexpr char kMagic[8] = {'G', 'M', 'X', 'R', 'C', 'H', '0', '1'};

struct CacheKey {
  std::uint64_t mesh_hash;
  float start[3];
  float bounds[6];
  float resolution;
};

CacheKey cache_key(std::uint64_t mesh_hash, const ReachableQuery& q) {
  CacheKey k{};
  k.mesh_hash = mesh_hash;
  for (int a = 0; a < 3; ++a) {
    k.start[a] = q.start_m[a];
    k.bounds[a] = q.bounds.min[a];
    k.bounds[3 + a] = q.bounds.max[a];
  }
  k.resolution = q.resolution_m;
  return k;
}

std::string key_bytes(const CacheKey& k) {
  std::string s(reinterpret_cast<const char*>(&k.mesh_hash), sizeof k.mesh_hash);
  s.append(reinterpret_cast<const char*>(k.start), sizeof k.start);
  s.append(reinterpret_cast<const char*>(k.bounds), sizeof k.bounds);
  s.append(reinterpret_cast<const char*>(&k.resolution), sizeof k.resolution);
  return s;
}

}  // namespace

CellSet blocked_cells(rt::Runtime& runtime, const TriangleMesh& mesh, const Box& bounds, float resolution_m) {
  const KeyBox box = key_box(bounds, resolution_m);
  mesh.validate("reachable mesh");
  const double res = static_cast<double>(resolution_m);
  // As MeshVoxels: cells are tested enlarged by 1e-4 of the resolution, so a surface exactly on a
  // cell face blocks the cells on both sides and rounding cannot open a gap in it; the candidates
  // are the cells the triangle's bounding box, grown by the same margin, meets.
  const float half = 0.5f * resolution_m * (1.0f + 1e-4f);
  const double margin = static_cast<double>(half) - 0.5 * res;
  tbb::enumerable_thread_specific<CellSet> local;
  const std::size_t triangles = mesh.num_triangles();
  runtime.threads().run([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, triangles, 256), [&](const tbb::blocked_range<std::size_t>& r) {
      CellSet& out = local.local();
      for (std::size_t t = r.begin(); t < r.end(); ++t) {
        const auto ti = static_cast<Eigen::Index>(t);
        const Eigen::Vector3f a = mesh.vertices.col(mesh.triangles(0, ti));
        const Eigen::Vector3f b = mesh.vertices.col(mesh.triangles(1, ti));
        const Eigen::Vector3f c = mesh.vertices.col(mesh.triangles(2, ti));
        const Eigen::Vector3f lo = a.cwiseMin(b).cwiseMin(c), hi = a.cwiseMax(b).cwiseMax(c);
        Key k0, k1;
        bool outside = false;
        for (int ax = 0; ax < 3; ++ax) {
          const double l = std::floor((static_cast<double>(lo[ax]) - margin) / res);
          const double h = std::floor((static_cast<double>(hi[ax]) + margin) / res);
          k0[ax] = static_cast<int>(std::max(l, static_cast<double>(box.lo[ax])));
          k1[ax] = static_cast<int>(std::min(h, static_cast<double>(box.hi[ax] - 1)));
          outside = outside || k0[ax] > k1[ax];
        }
        if (outside) continue;
        const Eigen::Vector3f h3 = Eigen::Vector3f::Constant(half);
        for (int z = k0.z(); z <= k1.z(); ++z)
          for (int y = k0.y(); y <= k1.y(); ++y)
            for (int x = k0.x(); x <= k1.x(); ++x) {
              const Key k(x, y, z);
              if (out.contains(k)) continue;
              if (triangle_box_overlap(lattice_center(k, resolution_m), h3, a, b, c)) out.insert(k);
            }
      }
    });
  });
  CellSet blocked;
  for (const CellSet& s : local) s.for_each_block([&](const Key& b, const Bits& bits) { blocked.insert_block(b, bits); });
  return blocked;
}

Reachable compute_reachable(rt::Runtime& runtime, const TriangleMesh& mesh, const ReachableQuery& query,
                            std::size_t memory_limit_bytes) {
  const KeyBox box = key_box(query.bounds, query.resolution_m);
  if (!query.start_m.allFinite()) throw std::invalid_argument("reachable: the start is not finite");
  const Key start = lattice_key(query.start_m, query.resolution_m);
  if (!box.contains(start)) throw std::invalid_argument("reachable: the start lies outside the bounds");
  CellSet blocked = blocked_cells(runtime, mesh, query.bounds, query.resolution_m);
  blocked.set_memory_limit_bytes(memory_limit_bytes);
  if (blocked.contains(start)) throw std::invalid_argument("reachable: the start lies in a cell a triangle overlaps");

  Reachable out;
  out.cells.set_memory_limit_bytes(memory_limit_bytes);
  BlockMap<Pending> pending(memory_limit_bytes);
  std::deque<Key> queue;
  const Key block_lo(box.lo.x() >> 3, box.lo.y() >> 3, box.lo.z() >> 3);
  const Key block_hi((box.hi.x() - 1) >> 3, (box.hi.y() - 1) >> 3, (box.hi.z() - 1) >> 3);  // inclusive
  auto free_bits = [&](const Key& b) {
    Bits f = inside_mask(b, box);
    if (const Bits* bl = blocked.find_block(b)) {
      for (std::size_t z = 0; z < 8; ++z) f.words[z] &= ~bl->words[z];
    }
    return f;
  };
  auto send = [&](const Key& b, const Bits& seeds) {
    bool any = false;
    for (const std::uint64_t w : seeds.words) any = any || w != 0;
    if (!any || (b.array() < block_lo.array()).any() || (b.array() > block_hi.array()).any()) return;
    Pending& p = pending.get_or_create(b);
    for (std::size_t z = 0; z < 8; ++z) p.seeds.words[z] |= seeds.words[z];
    if (!p.queued) {
      p.queued = true;
      queue.push_back(b);
    }
  };
  {
    Bits s;
    s.words[static_cast<std::size_t>(start.z() & 7)] = std::uint64_t{1} << CellSet::bit_of(start);
    send(CellSet::block_of(start), s);
  }
  while (!queue.empty()) {
    const Key b = queue.front();
    queue.pop_front();
    Pending& p = pending.get_or_create(b);  // present: b was queued by send()
    const Bits seeds = p.seeds;
    p.seeds = Bits{};
    p.queued = false;
    const Bits space = free_bits(b);
    const Bits* have = out.cells.find_block(b);
    const Bits old = have ? *have : Bits{};
    Bits r;
    bool grew = false;
    for (std::size_t z = 0; z < 8; ++z) {
      r.words[z] = old.words[z] | (seeds.words[z] & space.words[z]);
      grew = grew || r.words[z] != old.words[z];
    }
    if (!grew) continue;
    close_in_block(r, space);
    Bits added;
    for (std::size_t z = 0; z < 8; ++z) added.words[z] = r.words[z] & ~old.words[z];
    out.cells.insert_block(b, added);
    // The new cells on each face seed the neighbour's opposite face.
    Bits nx, px, ny, py, nz, pz;
    for (std::size_t z = 0; z < 8; ++z) {
      const std::uint64_t w = added.words[z];
      nx.words[z] = (w & kColumn0) << 7;
      px.words[z] = (w & kColumn7) >> 7;
      ny.words[z] = (w & kRow0) << 56;
      py.words[z] = w >> 56;
    }
    nz.words[7] = added.words[0];
    pz.words[0] = added.words[7];
    send(b - Key::UnitX(), nx);
    send(b + Key::UnitX(), px);
    send(b - Key::UnitY(), ny);
    send(b + Key::UnitY(), py);
    send(b - Key::UnitZ(), nz);
    send(b + Key::UnitZ(), pz);
  }
  out.cell_count = out.cells.count();
  const double r = static_cast<double>(query.resolution_m);
  out.volume_m3 = static_cast<double>(out.cell_count) * r * r * r;
  return out;
}

std::filesystem::path default_cache_dir() {
  auto env = [](const char* name) -> std::string {
    const char* v = std::getenv(name);
    return v ? std::string(v) : std::string();
  };
  if (const std::string d = env("GMMX_CACHE_DIR"); !d.empty()) return d;
  if (const std::string d = env("XDG_CACHE_HOME"); !d.empty()) return std::filesystem::path(d) / "gmmx";
  if (const std::string d = env("HOME"); !d.empty()) return std::filesystem::path(d) / ".cache" / "gmmx";
  return {};
}

std::filesystem::path reachable_cache_path(const std::filesystem::path& dir, std::uint64_t mesh_hash,
                                           const ReachableQuery& query) {
  const std::string k = key_bytes(cache_key(mesh_hash, query));
  char name[64];
  std::snprintf(name, sizeof name, "reachable-%016llx.bin", static_cast<unsigned long long>(fnv1a(k.data(), k.size())));
  return dir / name;
}

bool save_reachable(const std::filesystem::path& file, std::uint64_t mesh_hash, const ReachableQuery& query,
                    const Reachable& reachable, std::string* error) {
  std::string body(kMagic, sizeof kMagic);
  body += key_bytes(cache_key(mesh_hash, query));
  const std::uint64_t cells = reachable.cells.count(), blocks = reachable.cells.block_count();
  body.append(reinterpret_cast<const char*>(&cells), sizeof cells);
  body.append(reinterpret_cast<const char*>(&blocks), sizeof blocks);
  reachable.cells.for_each_block([&](const Key& b, const Bits& bits) {
    const std::int32_t k[3] = {b.x(), b.y(), b.z()};
    body.append(reinterpret_cast<const char*>(k), sizeof k);
    body.append(reinterpret_cast<const char*>(bits.words.data()), sizeof bits.words);
  });
  const std::uint64_t sum = fnv1a(body.data(), body.size());
  body.append(reinterpret_cast<const char*>(&sum), sizeof sum);

  auto fail = [&](const std::string& why) {
    if (error) *error = "cannot write the reachable-volume cache " + file.string() + ": " + why;
    return false;
  };
  std::error_code ec;
  if (file.has_parent_path()) {
    std::filesystem::create_directories(file.parent_path(), ec);
    if (ec) return fail(ec.message());
  }
  const std::filesystem::path tmp = file.string() + ".tmp" + std::to_string(static_cast<long long>(::getpid()));
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return fail("cannot create " + tmp.string());
    out.write(body.data(), static_cast<std::streamsize>(body.size()));
    out.flush();
    if (!out) {
      out.close();
      std::filesystem::remove(tmp, ec);
      return fail("write failed");
    }
  }
  std::filesystem::rename(tmp, file, ec);
  if (ec) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    return fail(ec.message());
  }
  return true;
}

std::optional<Reachable> load_reachable(const std::filesystem::path& file, std::uint64_t mesh_hash,
                                        const ReachableQuery& query, std::string* why) {
  auto no = [&](const std::string& reason) -> std::optional<Reachable> {
    if (why) *why = reason;
    return std::nullopt;
  };
  std::ifstream in(file, std::ios::binary);
  if (!in) return no("no cache file " + file.string());
  std::ostringstream ss;
  ss << in.rdbuf();
  const std::string data = ss.str();
  const std::string key = key_bytes(cache_key(mesh_hash, query));
  constexpr std::size_t kBlockBytes = 3 * sizeof(std::int32_t) + sizeof(Bits::words);
  const std::size_t head = sizeof kMagic + key.size() + 2 * sizeof(std::uint64_t);
  if (data.size() < head + sizeof(std::uint64_t) || std::memcmp(data.data(), kMagic, sizeof kMagic) != 0) {
    return no(file.string() + " is not a reachable-volume cache file");
  }
  std::uint64_t sum = 0;
  std::memcpy(&sum, data.data() + data.size() - sizeof sum, sizeof sum);
  if (fnv1a(data.data(), data.size() - sizeof sum) != sum) return no(file.string() + " is corrupt (checksum mismatch)");
  if (data.compare(sizeof kMagic, key.size(), key) != 0) return no(file.string() + " was written for other inputs");
  std::uint64_t cells = 0, blocks = 0;
  std::memcpy(&cells, data.data() + sizeof kMagic + key.size(), sizeof cells);
  std::memcpy(&blocks, data.data() + sizeof kMagic + key.size() + sizeof cells, sizeof blocks);
  if (blocks > (data.size() - head - sizeof sum) / kBlockBytes || head + blocks * kBlockBytes + sizeof sum != data.size()) {
    return no(file.string() + " is truncated or has a wrong block count");
  }
  Reachable r;
  const char* p = data.data() + head;
  for (std::uint64_t i = 0; i < blocks; ++i, p += kBlockBytes) {
    std::int32_t k[3];
    Bits bits;
    std::memcpy(k, p, sizeof k);
    std::memcpy(bits.words.data(), p + sizeof k, sizeof bits.words);
    r.cells.insert_block(Key(k[0], k[1], k[2]), bits);
  }
  if (r.cells.count() != cells) return no(file.string() + " has a wrong cell count");
  r.cell_count = r.cells.count();
  const double res = static_cast<double>(query.resolution_m);
  r.volume_m3 = static_cast<double>(r.cell_count) * res * res * res;
  return r;
}

Reachable reachable_cached(rt::Runtime& runtime, const TriangleMesh& mesh, const ReachableQuery& query,
                           const std::filesystem::path& cache_dir, bool* from_cache) {
  if (from_cache) *from_cache = false;
  if (cache_dir.empty()) return compute_reachable(runtime, mesh, query);
  const std::uint64_t h = mesh.hash();
  const std::filesystem::path file = reachable_cache_path(cache_dir, h, query);
  std::error_code ec;
  if (std::filesystem::exists(file, ec)) {
    std::string why;
    if (auto r = load_reachable(file, h, query, &why)) {
      if (from_cache) *from_cache = true;
      return std::move(*r);
    }
    warn(why + "; ignoring it and recomputing the reachable volume");
  }
  Reachable r = compute_reachable(runtime, mesh, query);
  std::string error;
  if (!save_reachable(file, h, query, r, &error)) warn(error);
  return r;
}

}  // namespace gmmx::sim
