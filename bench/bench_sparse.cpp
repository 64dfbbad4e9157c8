// Sparse grids that span the world (docs/grid.md, "Block grid"): gmmx's block hash
// (pipeline/map/block_grid.h) against OpenVDB (Debian libopenvdb-dev, when found at build time) on
// identical inputs, and the users of the block hash: the evaluation's EntropyGrid per scan on small
// and mine-sized bounds (beside the dense full-bounds mark pass it replaces), and the reachable-volume
// flood fill (beside the dense MeshVoxels fill).
//
// Workload of the store comparison: a tunnel-like walk of 250 scan origins 0.8 m apart; each scan is
// 16 x 1800 = 28 800 rays of up to 5 m at 0.2 m (VLP-16-like, Sec. VI), traced once with the gmmx
// kernel into the marked cells (free / occupied) a scan updates. 200 scans are inserted first
// (setup, not timed); a timed iteration applies the next scan's marked cells (log-odds update with
// clamps, unknown = NaN / inactive), cycling over the last 50 scans. Lookups: 1 M random keys in the
// walk's box (about half of them known).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>

#ifdef GMMX_HAVE_OPENVDB
#include <openvdb/openvdb.h>
#endif

#include "bench/vlp16.h"
#include "pipeline/map/block_grid.h"
#include "pipeline/map/entropy_grid.h"
#include "pipeline/map/og_map.h"
#include "pipeline/sim/ground_truth.h"
#include "pipeline/sim/reachable.h"
#include "pipeline/sim/world.h"
#include "runtime/raytrace.h"
#include "runtime/runtime.h"

namespace {

using gmmx::rt::RayBatch;
using Key = Eigen::Vector3i;

constexpr float kRes = 0.2f, kRangeM = 5.0f;
constexpr int kBeams = 16, kAzimuths = 1800, kHistory = 200, kTimed = 50;
const gmmx::rt::LogOddsParams kParams{};

gmmx::rt::Runtime& runtime() {
  static gmmx::rt::Runtime r = [] {
    gmmx::rt::RuntimeOptions o;
    o.backend = gmmx::rt::BackendChoice::Cpu;
    return gmmx::rt::Runtime(o);
  }();
  return r;
}

struct Scan {
  Eigen::Vector3f origin;
  std::vector<float> ends;  // 3 per ray
  std::vector<std::uint8_t> occ;
  RayBatch batch() const {
    RayBatch b;
    b.origins_m = std::span<const float>(origin.data(), 3);
    b.endpoints_m = ends;
    b.occupied = occ;
    return b;
  }
};

/// A winding tunnel 4 m wide and 3 m high along the walk: rays end on its walls, floor or ceiling,
/// or at 5 m (free) along it.
std::vector<Scan> make_scans() {
  std::vector<Scan> out;
  float heading = 0.0f;
  Eigen::Vector3f p(0.0f, 0.0f, 1.5f);
  for (int k = 0; k < kHistory + kTimed; ++k) {
    heading += 0.15f * std::sin(0.07f * static_cast<float>(k));
    p += 0.8f * Eigen::Vector3f(std::cos(heading), std::sin(heading), 0.0f);
    Scan s;
    s.origin = p + Eigen::Vector3f(0.0f, 0.0f, 0.05f * std::sin(0.3f * static_cast<float>(k)));
    const Eigen::Vector2f axis(std::cos(heading), std::sin(heading)), side(-axis.y(), axis.x());
    for (int b = 0; b < kBeams; ++b) {
      for (int a = 0; a < kAzimuths; ++a) {
        const Eigen::Vector3f d = gmmx::bench::vlp16_direction(b, a, kAzimuths);
        float t = 1e9f;
        const float lateral = d.head<2>().dot(side);
        if (std::abs(lateral) > 1e-6f) t = std::min(t, 2.0f / std::abs(lateral));
        if (d.z() > 1e-6f) t = std::min(t, 1.5f / d.z());
        if (d.z() < -1e-6f) t = std::min(t, -1.5f / d.z());
        const Eigen::Vector3f e = s.origin + std::min(t, 7.0f) * d;
        s.ends.insert(s.ends.end(), {e.x(), e.y(), e.z()});
        s.occ.push_back(t < 7.0f ? 1 : 0);
      }
    }
    out.push_back(std::move(s));
  }
  return out;
}

const std::vector<Scan>& scans() {
  static const std::vector<Scan> s = make_scans();
  return s;
}

struct Marked {
  std::vector<Key> keys;
  std::vector<std::uint8_t> occupied;
};

/// Each scan's marked cells (the kernel's pass 1 into a window around it), in window order.
const std::vector<Marked>& marked() {
  static const std::vector<Marked> m = [] {
    std::vector<Marked> out;
    std::vector<std::uint32_t> marks;
    for (const Scan& s : scans()) {
      const RayBatch b = s.batch();
      const gmmx::rt::GridSpec w = gmmx::ray_window(b, kRes, kRangeM);
      gmmx::rt::RaytraceOptions opt;
      opt.max_range_m = kRangeM;
      gmmx::rt::raytrace_mark(runtime(), b, w, opt, marks);
      const Key k0 = (w.origin_m / kRes).array().round().cast<int>();
      Marked mk;
      for (std::size_t i = 0; i < w.cell_count(); ++i) {
        const std::uint8_t v = gmmx::rt::mark_of(marks, i);
        if (!v) continue;
        const auto nx = static_cast<std::size_t>(w.dims.x()), ny = static_cast<std::size_t>(w.dims.y());
        mk.keys.push_back(k0 + Key(static_cast<int>(i % nx), static_cast<int>((i / nx) % ny), static_cast<int>(i / (nx * ny))));
        mk.occupied.push_back((v & gmmx::rt::kMarkOccupied) ? 1 : 0);
      }
      out.push_back(std::move(mk));
    }
    return out;
  }();
  return m;
}

float updated(bool known, float old, bool occupied) {
  const float v = (known ? old : 0.0f) + (occupied ? kParams.hit : kParams.miss);
  return std::clamp(v, kParams.clamp_min, kParams.clamp_max);
}

std::vector<Key> lookup_keys() {
  Eigen::Vector3i lo = Eigen::Vector3i::Constant(std::numeric_limits<int>::max()), hi = -lo;
  for (const Marked& m : marked())
    for (const Key& k : m.keys) {
      lo = lo.cwiseMin(k);
      hi = hi.cwiseMax(k);
    }
  std::vector<Key> out;
  std::uint64_t x = 0x9E3779B97F4A7C15ull;
  for (int i = 0; i < 1000000; ++i) {
    Key k;
    for (int a = 0; a < 3; ++a) {
      x ^= x << 13;
      x ^= x >> 7;
      x ^= x << 17;
      k[a] = lo[a] + static_cast<int>(x % static_cast<std::uint64_t>(hi[a] - lo[a] + 1));
    }
    // Half of the keys on cells a scan marked, so lookups hit as well as miss.
    if (i % 2 == 0) {
      const Marked& m = marked()[x % kHistory];
      k = m.keys[(x >> 20) % m.keys.size()];
    }
    out.push_back(k);
  }
  return out;
}

const std::vector<Key>& lookups() {
  static const std::vector<Key> k = lookup_keys();
  return k;
}

// ---- gmmx block hash ------------------------------------------------------------------------

template <int L, bool kCacheBlock>
void apply(gmmx::BlockGrid<float, L>& g, const Marked& m) {
  using G = gmmx::BlockGrid<float, L>;
  Key last(std::numeric_limits<int>::min(), 0, 0);
  typename G::Block* blk = nullptr;
  for (std::size_t i = 0; i < m.keys.size(); ++i) {
    const Key& k = m.keys[i];
    float* c;
    if constexpr (kCacheBlock) {
      const Key b = G::block_of(k);
      if (b != last) {
        blk = &g.block(b);
        last = b;
      }
      c = &blk->cells[static_cast<std::size_t>(G::index_in_block(k))];
    } else {
      c = &g.at(k);
    }
    *c = updated(*c == *c, *c, m.occupied[i] != 0);
  }
}

template <int L, bool kCacheBlock>
void BM_BlockHashUpdate(benchmark::State& state) {
  gmmx::BlockGrid<float, L> g(std::numeric_limits<float>::quiet_NaN(), std::size_t{16} << 30);
  for (int k = 0; k < kHistory; ++k) apply<L, kCacheBlock>(g, marked()[static_cast<std::size_t>(k)]);
  std::size_t next = 0, cells = 0;
  for (auto _ : state) {
    const Marked& m = marked()[kHistory + next];
    apply<L, kCacheBlock>(g, m);
    cells += m.keys.size();
    next = (next + 1) % kTimed;
  }
  state.counters["cells/s"] = benchmark::Counter(static_cast<double>(cells), benchmark::Counter::kIsRate);
  state.counters["MiB"] = static_cast<double>(g.memory_bytes()) / (1024.0 * 1024.0);
  state.counters["cells_per_scan"] = static_cast<double>(cells) / static_cast<double>(state.iterations());
}

template <int L>
void BM_BlockHashLookup(benchmark::State& state) {
  gmmx::BlockGrid<float, L> g(std::numeric_limits<float>::quiet_NaN(), std::size_t{16} << 30);
  for (int k = 0; k < kHistory; ++k) apply<L, true>(g, marked()[static_cast<std::size_t>(k)]);
  std::size_t known = 0;
  for (auto _ : state) {
    for (const Key& k : lookups()) {
      const float v = g.get(k);
      known += v == v ? 1 : 0;
    }
  }
  benchmark::DoNotOptimize(known);
  state.counters["lookups/s"] =
      benchmark::Counter(static_cast<double>(lookups().size() * state.iterations()), benchmark::Counter::kIsRate);
  state.counters["known_fraction"] = static_cast<double>(known) / static_cast<double>(lookups().size() * state.iterations());
}

// ---- OpenVDB --------------------------------------------------------------------------------

#ifdef GMMX_HAVE_OPENVDB
void apply_vdb(openvdb::FloatGrid::Accessor& acc, const Marked& m) {
  for (std::size_t i = 0; i < m.keys.size(); ++i) {
    const openvdb::Coord c(m.keys[i].x(), m.keys[i].y(), m.keys[i].z());
    float v = 0.0f;
    const bool known = acc.probeValue(c, v);
    acc.setValue(c, updated(known, v, m.occupied[i] != 0));  // also marks the voxel active (known)
  }
}

openvdb::FloatGrid::Ptr vdb_history() {
  openvdb::initialize();
  openvdb::FloatGrid::Ptr g = openvdb::FloatGrid::create(0.0f);
  openvdb::FloatGrid::Accessor acc = g->getAccessor();
  for (int k = 0; k < kHistory; ++k) apply_vdb(acc, marked()[static_cast<std::size_t>(k)]);
  return g;
}

void BM_OpenVdbUpdate(benchmark::State& state) {
  openvdb::FloatGrid::Ptr g = vdb_history();
  openvdb::FloatGrid::Accessor acc = g->getAccessor();
  std::size_t next = 0, cells = 0;
  for (auto _ : state) {
    const Marked& m = marked()[kHistory + next];
    apply_vdb(acc, m);
    cells += m.keys.size();
    next = (next + 1) % kTimed;
  }
  state.counters["cells/s"] = benchmark::Counter(static_cast<double>(cells), benchmark::Counter::kIsRate);
  state.counters["MiB"] = static_cast<double>(g->memUsage()) / (1024.0 * 1024.0);
  state.counters["cells_per_scan"] = static_cast<double>(cells) / static_cast<double>(state.iterations());
}

void BM_OpenVdbLookup(benchmark::State& state) {
  openvdb::FloatGrid::Ptr g = vdb_history();
  openvdb::FloatGrid::ConstAccessor acc = g->getConstAccessor();
  std::size_t known = 0;
  for (auto _ : state) {
    for (const Key& k : lookups()) {
      float v = 0.0f;
      known += acc.probeValue(openvdb::Coord(k.x(), k.y(), k.z()), v) ? 1 : 0;
    }
  }
  benchmark::DoNotOptimize(known);
  state.counters["lookups/s"] =
      benchmark::Counter(static_cast<double>(lookups().size() * state.iterations()), benchmark::Counter::kIsRate);
  state.counters["known_fraction"] = static_cast<double>(known) / static_cast<double>(lookups().size() * state.iterations());
}
#endif

// ---- EntropyGrid per scan -------------------------------------------------------------------

gmmx::Box walk_box(float margin) {
  gmmx::Box b;
  b.min = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
  b.max = -b.min;
  for (const Scan& s : scans()) {
    b.min = b.min.cwiseMin(s.origin);
    b.max = b.max.cwiseMax(s.origin);
  }
  b.min.array() -= margin;
  b.max.array() += margin;
  return b;
}

/// bounds: 0 = the walk's box grown by 6 m, 1 = 1 km x 1 km x 40 m around it (a mine's).
void BM_EntropyGridScan(benchmark::State& state) {
  gmmx::EntropyGridConfig cfg;
  cfg.bounds = walk_box(6.0f);
  if (state.range(0) == 1) {
    const Eigen::Vector3f c = 0.5f * (cfg.bounds.min + cfg.bounds.max);
    cfg.bounds.min = c - Eigen::Vector3f(500.0f, 500.0f, 20.0f);
    cfg.bounds.max = c + Eigen::Vector3f(500.0f, 500.0f, 20.0f);
  }
  gmmx::EntropyGrid eg(cfg);
  for (int k = 0; k < kHistory; ++k) eg.insert_rays(runtime(), scans()[static_cast<std::size_t>(k)].batch());
  std::size_t next = 0;
  for (auto _ : state) {
    eg.insert_rays(runtime(), scans()[kHistory + next].batch());
    next = (next + 1) % kTimed;
  }
  state.counters["bounds_cells"] = static_cast<double>(eg.cell_count());
  state.counters["MiB"] = static_cast<double>(eg.memory_bytes()) / (1024.0 * 1024.0);
}

/// The dense evaluation grid's per-scan work on the small bounds (the baseline): pass 1 over a mask
/// of the whole bounds, then pass 2 over every mask word, swapping entropy terms of marked cells.
void BM_DenseEntropyScan(benchmark::State& state) {
  const gmmx::Box b = walk_box(6.0f);
  const Key lo = gmmx::lattice_key(b.min, kRes), hi = gmmx::lattice_key(b.max, kRes) + Key::Ones();
  const gmmx::rt::GridSpec grid{kRes * lo.cast<float>(), hi - lo, kRes};
  std::vector<float> lo_odds(grid.cell_count(), 0.0f);
  std::vector<std::uint8_t> obs(grid.cell_count(), 0);
  std::vector<std::uint32_t> marks;
  gmmx::rt::RaytraceOptions opt;
  opt.max_range_m = kRangeM;
  double h = 0.0;
  auto insert = [&](const Scan& s) {
    gmmx::rt::raytrace_mark(runtime(), s.batch(), grid, opt, marks);
    for (std::size_t w = 0; w < marks.size(); ++w) {
      if (!marks[w]) continue;
      for (std::size_t j = 0; j < 16; ++j) {
        const std::uint32_t m = (marks[w] >> (2 * j)) & 3u;
        const std::size_t i = 16 * w + j;
        if (!m || i >= lo_odds.size()) continue;
        const double before = obs[i] ? gmmx::EntropyGrid::cell_entropy_nats(lo_odds[i]) : std::log(2.0);
        lo_odds[i] = updated(obs[i] != 0, lo_odds[i], (m & gmmx::rt::kMarkOccupied) != 0);
        obs[i] = 1;
        h += gmmx::EntropyGrid::cell_entropy_nats(lo_odds[i]) - before;
      }
    }
  };
  for (int k = 0; k < kHistory; ++k) insert(scans()[static_cast<std::size_t>(k)]);
  std::size_t next = 0;
  for (auto _ : state) {
    insert(scans()[kHistory + next]);
    next = (next + 1) % kTimed;
  }
  benchmark::DoNotOptimize(h);
  state.counters["bounds_cells"] = static_cast<double>(grid.cell_count());
  state.counters["MiB"] = static_cast<double>(grid.cell_count() * 5 + marks.size() * 4) / (1024.0 * 1024.0);
}

// ---- reachable volume -----------------------------------------------------------------------

const gmmx::sim::World& cave() {
  static const gmmx::sim::World w = gmmx::sim::load_world("cave");
  return w;
}

void BM_ReachableCave(benchmark::State& state) {
  gmmx::sim::ReachableQuery q;
  q.start_m = cave().starts[0].position_m.cast<float>();
  q.bounds = cave().bounds;
  std::size_t cells = 0, bytes = 0;
  for (auto _ : state) {
    const gmmx::sim::Reachable r = gmmx::sim::compute_reachable(runtime(), cave().mesh, q);
    cells = r.cell_count;
    bytes = r.cells.memory_bytes();
  }
  state.counters["cells"] = static_cast<double>(cells);
  state.counters["MiB"] = static_cast<double>(bytes) / (1024.0 * 1024.0);
}

void BM_MeshVoxelsFillCave(benchmark::State& state) {
  std::size_t cells = 0;
  for (auto _ : state) {
    gmmx::sim::MeshVoxels v(cave().mesh, cave().bounds, 0.2f);
    cells = v.fill_free({cave().starts[0].position_m.cast<float>()});
  }
  state.counters["cells"] = static_cast<double>(cells);
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  benchmark::RegisterBenchmark("BlockHashUpdate/edge8", BM_BlockHashUpdate<3, false>)->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark("BlockHashUpdate/edge16", BM_BlockHashUpdate<4, false>)->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark("BlockHashUpdate/edge8_blockcache", BM_BlockHashUpdate<3, true>)->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark("BlockHashUpdate/edge16_blockcache", BM_BlockHashUpdate<4, true>)->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark("BlockHashLookup/edge8", BM_BlockHashLookup<3>)->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark("BlockHashLookup/edge16", BM_BlockHashLookup<4>)->Unit(benchmark::kMillisecond);
#ifdef GMMX_HAVE_OPENVDB
  benchmark::RegisterBenchmark("OpenVdbUpdate", BM_OpenVdbUpdate)->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark("OpenVdbLookup", BM_OpenVdbLookup)->Unit(benchmark::kMillisecond);
#else
  std::fprintf(stderr, "bench_sparse: built without OpenVDB (libopenvdb-dev not found): OpenVdb* cases skipped\n");
#endif
  benchmark::RegisterBenchmark("EntropyGridScan/small_bounds", BM_EntropyGridScan)->Arg(0)->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark("EntropyGridScan/mine_bounds", BM_EntropyGridScan)->Arg(1)->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark("DenseEntropyScan/small_bounds", BM_DenseEntropyScan)->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark("ReachableCave", BM_ReachableCave)->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark("MeshVoxelsFillCave", BM_MeshVoxelsFillCave)->Unit(benchmark::kMillisecond);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
