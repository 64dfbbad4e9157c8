#include "fallback/raytrace.h"

#include "fallback/gmm_sample.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <tbb/blocked_range.h>
#include <tbb/combinable.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

// Bitwise parity with the device (kernels/raytrace.cl turns contraction off and asks for correctly
// rounded division and sqrt): no fused multiply-adds in the shared ray math.
#pragma GCC optimize("fp-contract=off")

// Per-thread mask: a plain OR (the check avoids dirtying lines that already carry the bits).
#define GMMX_RT_MARK(mask, word, bits)          \
  do {                                          \
    const gmmx_u32 gmmx_rt_bits_ = (bits);      \
    gmmx_u32& gmmx_rt_w_ = (mask)[(word)];      \
    gmmx_rt_w_ |= gmmx_rt_bits_;                \
  } while (0)
#include "kernels/raytrace.h"

namespace gmmx::fallback::GMMX_FALLBACK_ISA {  // one variant per ISA level (fallback/dispatch.h)

namespace {

constexpr std::size_t kRayGrain = 512;  // rays per task: a few microseconds of work, amortises scheduling

/// Stopping walks (raytrace_mark_samples_stopping): barrier and target are masks in the marks'
/// layout; a cell is a barrier where its occupied bit is set and a target where either bit is
/// (target nullptr: every cell).
struct RayStop {
  const std::uint32_t* barrier = nullptr;
  const std::uint32_t* target = nullptr;
};

// Ray-parallel form of gmmx_rt_trace_box: kLanes rays at a time, one per vector lane, with the very
// same float operations in the same order (so the same cells; test_raytrace checks bitwise parity
// with the device and the brute-force reference). Each DDA step is a branch-free select over the
// lanes; a lane whose ray has no steps left (or missed the box) keeps its cell and marks nothing.
// The per-ray branches of the scalar walk (which axis steps next) are what made it slow: they are
// unpredictable, about one mispredict every other cell.
// 16 lanes fill one AVX-512 register; without AVX-512 a lane group is one AVX2 register (a 16-lane
// group there is split by the compiler into pairs of ymm operations, with spills).
#ifdef __AVX512F__
constexpr int kLanes = 16;
#else
constexpr int kLanes = 8;
#endif
constexpr int kPairLanes = 2 * kLanes;  // two lane groups walked together (trace_pair)
typedef float VF __attribute__((vector_size(4 * kLanes)));
typedef std::int32_t VI __attribute__((vector_size(4 * kLanes)));
typedef std::uint32_t VU __attribute__((vector_size(4 * kLanes)));

inline VF vsplat(float x) { return VF{} + x; }
inline VI isplat(std::int32_t x) { return VI{} + x; }
inline VF vsel(VI m, VF a, VF b) { return m ? a : b; }
inline VI isel(VI m, VI a, VI b) { return m ? a : b; }
inline VI iclamp(VI v, std::int32_t lo, std::int32_t hi) { return isel(v < lo, isplat(lo), isel(v > hi, isplat(hi), v)); }

/// gmmx_rt_floor_to_int per lane: clamping to +-1e9 (integers, exact in float) before the floor is
/// the same as after it; trunc then -1 where that rounded up.
inline VI vfloor_to_int(VF v) {
  VF c = vsel(v < -1.0e9f, vsplat(-1.0e9f), vsel(v > 1.0e9f, vsplat(1.0e9f), v));
  c = vsel(c == c, c, vsplat(0.0f));  // NaN only on lanes that missed the box (never used)
  const VI i = __builtin_convertvector(c, VI);
  return i + (c < __builtin_convertvector(i, VF));
}

/// gmmx_rt_clip_axis per lane; ok is cleared where the segment misses the slab.
inline void vclip_axis(VF s, VF d, float lo, float hi, VF& t0, VF& t1, VI& ok) {
  const VI zero = d == 0.0f;
  const VF inv = 1.0f / d;
  VF a = (lo - s) * inv;
  VF b = (hi - s) * inv;
  const VI sw = a > b;
  const VF a2 = vsel(sw, b, a), b2 = vsel(sw, a, b);
  const VF t0n = vsel(a2 > t0, a2, t0), t1n = vsel(b2 < t1, b2, t1);
  t0 = vsel(zero, t0, t0n);
  t1 = vsel(zero, t1, t1n);
  ok &= isel(zero, (s >= lo) & (s < hi), t0 <= t1);
}

/// gmmx_rt_axis_setup per lane.
inline void vaxis_setup(VF s, VF d, VI c, VF& t_next, VF& t_delta) {
  const VI pos = d > 0.0f, neg = d < 0.0f;
  const VF cf = __builtin_convertvector(c, VF);
  const VF dp = 1.0f / d, dn = -1.0f / d;
  t_delta = vsel(pos, dp, vsel(neg, dn, vsplat(GMMX_RT_T_NEVER)));
  t_next = vsel(pos, ((cf + 1.0f) - s) * t_delta, vsel(neg, (s - cf) * t_delta, vsplat(GMMX_RT_T_NEVER)));
  t_delta = vsel(t_delta < GMMX_RT_T_NEVER, t_delta, vsplat(GMMX_RT_T_NEVER));
  t_next = vsel(t_next < GMMX_RT_T_NEVER, t_next, vsplat(GMMX_RT_T_NEVER));
}

/// Rays of one lane group in cell units (gmmx_rt_prepare's output), structure of arrays.
struct LaneRays {
  VF sx, sy, sz, ex, ey, ez;
  VI end_occupied;  ///< 1 / 0
  VI valid;         ///< -1 for a lane holding a ray, 0 for padding
};

/// One lane group's DDA walk through one box: gmmx_rt_trace_box's state per lane.
struct Walk {
  VF tnx, tny, tnz, tdx, tdy, tdz;
  VI rx, ry, rz, stepx, stepy, stepz, lin;
  VI steps;      ///< -1 for lanes that miss the box (or hold no ray)
  VI last_bits;  ///< mark of the last cell
  int max_steps = -1;
};

/// gmmx_rt_trace_box's clipping and set-up for every lane; false when no lane meets the box.
bool start_walk(const LaneRays& r, const rt::CellBox& box, int nx, int ny, Walk& w) {
  const int lox = box.lo.x(), loy = box.lo.y(), loz = box.lo.z();
  const int hix = box.hi.x(), hiy = box.hi.y(), hiz = box.hi.z();
  const VF dx = r.ex - r.sx, dy = r.ey - r.sy, dz = r.ez - r.sz;
  VF t0 = vsplat(0.0f), t1 = vsplat(1.0f);
  VI ok = r.valid;
  vclip_axis(r.sx, dx, static_cast<float>(lox), static_cast<float>(hix), t0, t1, ok);
  vclip_axis(r.sy, dy, static_cast<float>(loy), static_cast<float>(hiy), t0, t1, ok);
  vclip_axis(r.sz, dz, static_cast<float>(loz), static_cast<float>(hiz), t0, t1, ok);
  bool any = false;
  for (int l = 0; l < kLanes; ++l) any |= ok[l] != 0;
  w.max_steps = -1;
  if (!any) return false;

  const VI enter_at_s = t0 <= 0.0f;
  const VI cx = iclamp(vfloor_to_int(vsel(enter_at_s, r.sx, r.sx + t0 * dx)), lox, hix - 1);
  const VI cy = iclamp(vfloor_to_int(vsel(enter_at_s, r.sy, r.sy + t0 * dy)), loy, hiy - 1);
  const VI cz = iclamp(vfloor_to_int(vsel(enter_at_s, r.sz, r.sz + t0 * dz)), loz, hiz - 1);
  const VI fex = vfloor_to_int(r.ex), fey = vfloor_to_int(r.ey), fez = vfloor_to_int(r.ez);
  const VI end_inside = (fex >= lox) & (fex < hix) & (fey >= loy) & (fey < hiy) & (fez >= loz) & (fez < hiz);
  VI ux = isel(end_inside, fex, iclamp(vfloor_to_int(r.sx + t1 * dx), lox, hix - 1));
  VI uy = isel(end_inside, fey, iclamp(vfloor_to_int(r.sy + t1 * dy), loy, hiy - 1));
  VI uz = isel(end_inside, fez, iclamp(vfloor_to_int(r.sz + t1 * dz), loz, hiz - 1));
  ux = isel(((dx >= 0.0f) & (ux < cx)) | ((dx <= 0.0f) & (ux > cx)), cx, ux);
  uy = isel(((dy >= 0.0f) & (uy < cy)) | ((dy <= 0.0f) & (uy > cy)), cy, uy);
  uz = isel(((dz >= 0.0f) & (uz < cz)) | ((dz <= 0.0f) & (uz > cz)), cz, uz);

  vaxis_setup(r.sx, dx, cx, w.tnx, w.tdx);
  vaxis_setup(r.sy, dy, cy, w.tny, w.tdy);
  vaxis_setup(r.sz, dz, cz, w.tnz, w.tdz);
  w.rx = isel(ux > cx, ux - cx, cx - ux);
  w.ry = isel(uy > cy, uy - cy, cy - uy);
  w.rz = isel(uz > cz, uz - cz, cz - uz);
  w.stepx = isel(ux > cx, isplat(1), isplat(-1));
  w.stepy = isel(uy > cy, isplat(nx), isplat(-nx));
  w.stepz = isel(uz > cz, isplat(nx * ny), isplat(-nx * ny));
  // Lanes that missed: no steps, no marks, a valid cell index.
  w.steps = isel(ok, w.rx + w.ry + w.rz, isplat(-1));
  w.last_bits = isel(end_inside & (r.end_occupied != 0), isplat(GMMX_RT_MARK_OCCUPIED), isplat(GMMX_RT_MARK_FREE));
  w.tnx = vsel(w.rx == 0, vsplat(GMMX_RT_T_DONE), w.tnx);
  w.tny = vsel(w.ry == 0, vsplat(GMMX_RT_T_DONE), w.tny);
  w.tnz = vsel(w.rz == 0, vsplat(GMMX_RT_T_DONE), w.tnz);
  w.lin = isel(ok, cx + nx * (cy + ny * cz), isplat(0));
  for (int l = 0; l < kLanes; ++l) w.max_steps = std::max(w.max_steps, static_cast<int>(w.steps[l]));
  return true;
}

/// Step k of the walk: stores the lanes' current cells at path[k * kLanes], then moves the lanes
/// that have steps left (a lane with none keeps its cell).
inline void store_cells(const Walk& w, int k, std::uint32_t* path) {
  const VI kv = isplat(k);
  const VU bits = (VU)isel(kv < w.steps, isplat(GMMX_RT_MARK_FREE), isel(kv == w.steps, w.last_bits, isplat(0)));
  const VU word = (VU)w.lin >> 4;
  const VU shifted = bits << (((VU)w.lin & 15u) << 1);
  std::memcpy(path + static_cast<std::size_t>(2 * k) * kLanes, &word, sizeof(VU));
  std::memcpy(path + static_cast<std::size_t>(2 * k + 1) * kLanes, &shifted, sizeof(VU));
}

inline void step_walk(Walk& w, int k, std::uint32_t* path) {
  store_cells(w, k, path);
  const VI active = isplat(k) < w.steps;
  const VI mx = active & (w.tnx <= w.tny) & (w.tnx <= w.tnz);
  const VI my = active & ~mx & (w.tny <= w.tnz);
  const VI mz = active & ~mx & ~my;
  w.lin += (mx & w.stepx) | (my & w.stepy) | (mz & w.stepz);
  w.rx += mx;  // masks are -1 where true
  w.ry += my;
  w.rz += mz;
  w.tnx = vsel(mx, vsel(w.rx > 0, w.tnx + w.tdx, vsplat(GMMX_RT_T_DONE)), w.tnx);
  w.tny = vsel(my, vsel(w.ry > 0, w.tny + w.tdy, vsplat(GMMX_RT_T_DONE)), w.tny);
  w.tnz = vsel(mz, vsel(w.rz > 0, w.tnz + w.tdz, vsplat(GMMX_RT_T_DONE)), w.tnz);
}

/// Walks up to this many steps OR every stored (word, bits) pair, zero bits of finished lanes
/// included, without a branch; longer ones loop per lane over the lane's own cells, where the
/// per-lane loop exits (a mispredict each) cost less than the idle lanes' pairs.
constexpr int kBranchFreeMarkSteps = 24;

/// ORs a finished walk's marks into the mask.
void mark_walk(const Walk& w, const std::uint32_t* path, std::uint32_t* mask) {
  if (w.max_steps <= kBranchFreeMarkSteps) {
    for (int k = 0; k <= w.max_steps; ++k) {
      const std::uint32_t* word = path + static_cast<std::size_t>(2 * k) * kLanes;
      const std::uint32_t* bits = word + kLanes;
      for (int l = 0; l < kLanes; ++l) mask[word[l]] |= bits[l];
    }
    return;
  }
  for (int l = 0; l < kLanes; ++l) {
    const int n = w.steps[l];
    for (int k = 0; k <= n; ++k) {
      const std::uint32_t* word = path + static_cast<std::size_t>(2 * k) * kLanes;
      mask[word[l]] |= word[kLanes + l];
    }
  }
}

/// mark_walk for rays that stop (RayStop): each lane's free marks in order up to the first barrier
/// cell that the ray would mark free; an occupied sample's end cell is marked occupied all the same.
/// Only cells of the target boxes are marked.
void mark_walk_stopping(const Walk& w, const std::uint32_t* path, std::uint32_t* mask, const RayStop& stop) {
  const auto mark = [&](std::uint32_t wi, std::uint32_t bits) {
    if (stop.target == nullptr || (stop.target[wi] & bits) != 0u) mask[wi] |= bits;
  };
  for (int l = 0; l < kLanes; ++l) {
    const int n = w.steps[l];
    for (int k = 0; k <= n; ++k) {
      const std::uint32_t* word = path + static_cast<std::size_t>(2 * k) * kLanes;
      const std::uint32_t wi = word[l], bits = word[kLanes + l];
      if (stop.barrier[wi] & ((bits & 0x55555555u) << 1)) {  // a free bit shifted onto the occupied bit
        const std::uint32_t* last = path + static_cast<std::size_t>(2 * n) * kLanes;
        if (last[kLanes + l] & 0xAAAAAAAAu) mark(last[l], last[kLanes + l]);
        break;
      }
      mark(wi, bits);
    }
  }
}

/// Two lane groups against one box, their walks interleaved: each step's select chain is a few
/// cycles of latency, and two independent chains fill them. path: 2 * max_path(boxes) * kLanes.
void trace_pair(const LaneRays& a, const LaneRays& b, const rt::CellBox& box, int nx, int ny, std::uint32_t* path,
                std::size_t path_cells, std::uint32_t* mask, const RayStop* stop) {
  Walk wa, wb;
  const bool ha = start_walk(a, box, nx, ny, wa), hb = start_walk(b, box, nx, ny, wb);
  std::uint32_t* pa = path;
  std::uint32_t* pb = path + path_cells;
  const int both = std::min(wa.max_steps, wb.max_steps);
  int k = 0;
  for (; k < both; ++k) {
    step_walk(wa, k, pa);
    step_walk(wb, k, pb);
  }
  for (int ka = k; ka < wa.max_steps; ++ka) step_walk(wa, ka, pa);
  for (int kb = k; kb < wb.max_steps; ++kb) step_walk(wb, kb, pb);
  if (ha) {
    store_cells(wa, wa.max_steps, pa);
    stop ? mark_walk_stopping(wa, pa, mask, *stop) : mark_walk(wa, pa, mask);
  }
  if (hb) {
    store_cells(wb, wb.max_steps, pb);
    stop ? mark_walk_stopping(wb, pb, mask, *stop) : mark_walk(wb, pb, mask);
  }
}

/// Cells one lane's walk can visit in a box: the bound on steps + 1 that sizes trace_lanes' path.
std::size_t max_path(std::span<const rt::CellBox> boxes) {
  std::size_t m = 0;
  for (const rt::CellBox& b : boxes) {
    const Eigen::Vector3i d = b.hi - b.lo;
    m = std::max(m, static_cast<std::size_t>(d.x() + d.y() + d.z()));
  }
  return m;
}

/// Lane-group tracing of rays given one at a time: each ray is prepared (gmmx_rt_prepare, scalar)
/// into two lane groups, which are traced against every box once full (or on flush). The groups are
/// not compacted to the rays that meet a box: the walks of rays that miss cost less than the copy.
class LaneTracer {
 public:
  LaneTracer(const rt::GridSpec& grid, std::span<const rt::CellBox> boxes, float max_range_m, std::uint32_t* mask,
             const RayStop* stop = nullptr)
      : boxes_(boxes), mask_(mask), stop_(stop), max_range_(max_range_m), inv_res_(1.0f / grid.resolution_m),
        gx_(grid.origin_m.x()), gy_(grid.origin_m.y()), gz_(grid.origin_m.z()), nx_(grid.dims.x()), ny_(grid.dims.y()),
        path_cells_(2 * (max_path(boxes) + 1) * kLanes), path_(2 * path_cells_) {}

  void add(const float* o, const float* p, bool occupied) {
    float s[3], e[3];
    int end_occ = 0;
    gmmx_rt_prepare(o[0], o[1], o[2], p[0], p[1], p[2], occupied ? 1 : 0, max_range_, gx_, gy_, gz_, inv_res_, s, e,
                    &end_occ);
    for (int a = 0; a < 3; ++a) {
      soa_[a][used_] = s[a];
      soa_[3 + a][used_] = e[a];
    }
    occ_[used_] = end_occ;
    if (++used_ == kPairLanes) flush();
  }

  /// add() for count end points p (3 floats each) from one origin, of one kind: gmmx_rt_prepare's
  /// arithmetic without its per-ray range test when there is no maximum range (the reconstruction's
  /// case), in a loop the compiler vectorises.
  void add_from_origin(const float* o, const float* p, std::uint32_t count, bool occupied) {
    if (max_range_ > 0.0f) {
      for (std::uint32_t j = 0; j < count; ++j) add(o, p + 3 * std::size_t{j}, occupied);
      return;
    }
    const float ox = o[0], oy = o[1], oz = o[2], gx = gx_, gy = gy_, gz = gz_, inv = inv_res_;
    const float sx = (ox - gx) * inv, sy = (oy - gy) * inv, sz = (oz - gz) * inv;
    const std::int32_t occ = occupied ? 1 : 0;
    for (std::uint32_t j = 0; j < count;) {
      const int take = std::min(kPairLanes - used_, static_cast<int>(count - j));
      const float* q = p + 3 * std::size_t{j};
      float* __restrict ex = soa_[3] + used_;
      float* __restrict ey = soa_[4] + used_;
      float* __restrict ez = soa_[5] + used_;
      for (int k = 0; k < take; ++k) {
        const float dx = q[3 * k] - ox, dy = q[3 * k + 1] - oy, dz = q[3 * k + 2] - oz;
        ex[k] = (ox + dx - gx) * inv;
        ey[k] = (oy + dy - gy) * inv;
        ez[k] = (oz + dz - gz) * inv;
      }
      std::fill_n(soa_[0] + used_, take, sx);
      std::fill_n(soa_[1] + used_, take, sy);
      std::fill_n(soa_[2] + used_, take, sz);
      std::fill_n(occ_ + used_, take, occ);
      used_ += take;
      j += static_cast<std::uint32_t>(take);
      if (used_ == kPairLanes) flush();
    }
  }

  /// Traces the rays added since the last flush.
  void flush() {
    if (used_ == 0) return;
    LaneRays r[2];
    for (int g = 0; g < 2; ++g) {
      alignas(64) std::int32_t valid[kLanes];
      for (int l = 0; l < kLanes; ++l) valid[l] = g * kLanes + l < used_ ? -1 : 0;
      const int base = g * kLanes;
      std::memcpy(&r[g].sx, soa_[0] + base, sizeof(VF));
      std::memcpy(&r[g].sy, soa_[1] + base, sizeof(VF));
      std::memcpy(&r[g].sz, soa_[2] + base, sizeof(VF));
      std::memcpy(&r[g].ex, soa_[3] + base, sizeof(VF));
      std::memcpy(&r[g].ey, soa_[4] + base, sizeof(VF));
      std::memcpy(&r[g].ez, soa_[5] + base, sizeof(VF));
      std::memcpy(&r[g].end_occupied, occ_ + base, sizeof(VI));
      std::memcpy(&r[g].valid, valid, sizeof(VI));
    }
    for (const rt::CellBox& b : boxes_) trace_pair(r[0], r[1], b, nx_, ny_, path_.data(), path_cells_, mask_, stop_);
    used_ = 0;
  }

 private:
  std::span<const rt::CellBox> boxes_;
  std::uint32_t* mask_;
  const RayStop* stop_;
  float max_range_, inv_res_, gx_, gy_, gz_;
  int nx_, ny_;
  std::size_t path_cells_;
  std::vector<std::uint32_t> path_;
  alignas(64) float soa_[6][kPairLanes] = {};  // stale values past used_ lie in lanes marked invalid
  alignas(64) std::int32_t occ_[kPairLanes] = {};
  int used_ = 0;
};

/// Runs trace(begin, end, mask) over [0, n) in parallel into per-thread masks, OR-reduced into
/// marks (commutative and associative, so the result is independent of the split).
template <class Trace>
void mark_parallel(std::size_t n, std::size_t grain, std::size_t words, std::vector<std::uint32_t>& marks, Trace&& trace) {
  if (n <= grain) {
    trace(std::size_t{0}, n, marks.data());
    return;
  }
  tbb::enumerable_thread_specific<std::vector<std::uint32_t>> local([words] { return std::vector<std::uint32_t>(words, 0u); });
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, grain),
                    [&](const tbb::blocked_range<std::size_t>& r) { trace(r.begin(), r.end(), local.local().data()); });
  std::vector<const std::uint32_t*> parts;
  for (const auto& v : local) parts.push_back(v.data());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, words, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
    std::uint32_t* out = marks.data();
    for (const std::uint32_t* p : parts) {
#pragma omp simd
      for (std::size_t w = r.begin(); w < r.end(); ++w) out[w] |= p[w];
    }
  });
}

}  // namespace

void raytrace_mark(const rt::RayBatch& batch, std::span<const std::uint32_t> group_begin, const rt::GridSpec& grid,
                   std::span<const rt::CellBox> boxes, float max_range_m, std::vector<std::uint32_t>& marks) {
  const std::size_t words = rt::mark_word_count(grid);
  const std::size_t n = batch.ray_count();
  marks.assign(words, 0u);
  if (n == 0 || boxes.empty()) return;
  const float* origins = batch.origins_m.data();
  const float* ends = batch.endpoints_m.data();
  const std::uint8_t* occ = batch.occupied.data();
  mark_parallel(n, kRayGrain, words, marks, [&](std::size_t begin, std::size_t end, std::uint32_t* mask) {
    LaneTracer tracer(grid, boxes, max_range_m, mask);
    // Group of the first ray, then advance monotonically.
    std::size_t g = 0;
    if (!group_begin.empty()) {
      g = static_cast<std::size_t>(std::upper_bound(group_begin.begin(), group_begin.end(), begin) - group_begin.begin()) - 1;
    }
    for (std::size_t i = begin; i < end; ++i) {
      std::size_t o = i;
      if (!group_begin.empty()) {
        while (group_begin[g + 1] <= i) ++g;
        o = g;
      }
      tracer.add(origins + 3 * o, ends + 3 * i, occ[i] != 0);
    }
    tracer.flush();
  });
}

namespace {

/// Pass 1: each task draws its components' samples in chunks that stay in L1 and traces them at once
/// (stop: the rays' barrier and target, boxes then the whole grid).
void mark_samples(const rt::SampleRays& rays, const rt::GridSpec& grid, std::span<const rt::CellBox> boxes,
                  float max_range_m, const RayStop* stop, std::vector<std::uint32_t>& marks) {
  const std::size_t words = rt::mark_word_count(grid);
  const std::size_t components = rays.samples.component_count();
  marks.assign(words, 0u);
  if (rays.samples.sample_count() == 0 || boxes.empty()) return;
  constexpr std::uint32_t kChunk = 256;
  const std::size_t grain = std::max<std::size_t>(1, components * kRayGrain / std::max<std::size_t>(1, rays.samples.sample_count()));
  mark_parallel(components, grain, words, marks, [&](std::size_t begin, std::size_t end, std::uint32_t* mask) {
    LaneTracer tracer(grid, boxes, max_range_m, mask, stop);
    float points[3 * kChunk];
    for (std::size_t m = begin; m < end; ++m) {
      const float* o = rays.origins_m.data() + 3 * std::size_t{rays.origin_of[m]};
      const bool occupied = rays.occupied_of[m] != 0;
      const std::uint32_t count = rays.samples.offsets[m + 1] - rays.samples.offsets[m];
      for (std::uint32_t j0 = 0; j0 < count; j0 += kChunk) {
        const std::uint32_t j1 = std::min(count, j0 + kChunk);
        sample_component_range(rays.samples, m, j0, j1, points);
        tracer.add_from_origin(o, points, j1 - j0, occupied);
      }
    }
    tracer.flush();
  });
}

/// Occupied bits of the cells (anywhere in the grid) where occupied samples end, ORed into barrier:
/// the end points as gmmx_rt_prepare computes them, so exactly the cells the trace marks occupied.
void mark_occupied_ends(const rt::SampleRays& rays, const rt::GridSpec& grid, float max_range_m,
                        std::vector<std::uint32_t>& barrier) {
  const std::size_t words = rt::mark_word_count(grid);
  const std::size_t components = rays.samples.component_count();
  std::vector<std::uint32_t> ends(words, 0u);
  constexpr std::uint32_t kChunk = 256;
  const std::size_t grain = std::max<std::size_t>(1, components * kRayGrain / std::max<std::size_t>(1, rays.samples.sample_count()));
  const float inv = 1.0f / grid.resolution_m;
  const float gx = grid.origin_m.x(), gy = grid.origin_m.y(), gz = grid.origin_m.z();
  const int nx = grid.dims.x(), ny = grid.dims.y(), nz = grid.dims.z();
  mark_parallel(components, grain, words, ends, [&](std::size_t begin, std::size_t end, std::uint32_t* mask) {
    float points[3 * kChunk];
    for (std::size_t m = begin; m < end; ++m) {
      if (rays.occupied_of[m] == 0) continue;
      const float* o = rays.origins_m.data() + 3 * std::size_t{rays.origin_of[m]};
      const std::uint32_t count = rays.samples.offsets[m + 1] - rays.samples.offsets[m];
      for (std::uint32_t j0 = 0; j0 < count; j0 += kChunk) {
        const std::uint32_t j1 = std::min(count, j0 + kChunk);
        sample_component_range(rays.samples, m, j0, j1, points);
        for (std::uint32_t j = 0; j < j1 - j0; ++j) {
          float sv[3], ev[3];
          int occ = 0;
          gmmx_rt_prepare(o[0], o[1], o[2], points[3 * j], points[3 * j + 1], points[3 * j + 2], 1, max_range_m, gx, gy,
                          gz, inv, sv, ev, &occ);
          const int cx = gmmx_rt_floor_to_int(ev[0]), cy = gmmx_rt_floor_to_int(ev[1]), cz = gmmx_rt_floor_to_int(ev[2]);
          if (!occ || cx < 0 || cy < 0 || cz < 0 || cx >= nx || cy >= ny || cz >= nz) continue;
          const std::uint32_t lin = static_cast<std::uint32_t>(cx + nx * (cy + ny * cz));
          mask[lin >> 4] |= GMMX_RT_MARK_OCCUPIED << (2u * (lin & 15u));
        }
      }
    }
  });
  for (std::size_t w = 0; w < words; ++w) barrier[w] |= ends[w];
}

}  // namespace

void raytrace_mark_samples(const rt::SampleRays& rays, const rt::GridSpec& grid, std::span<const rt::CellBox> boxes,
                           float max_range_m, std::vector<std::uint32_t>& marks) {
  mark_samples(rays, grid, boxes, max_range_m, nullptr, marks);
}

void raytrace_mark_samples_stopping(const rt::SampleRays& rays, const rt::GridSpec& grid, float max_range_m,
                                    std::vector<std::uint32_t> barrier, std::span<const std::uint32_t> target,
                                    std::vector<std::uint32_t>& marks) {
  const std::size_t words = rt::mark_word_count(grid);
  if (rays.samples.sample_count() == 0) {
    marks.assign(words, 0u);
    return;
  }
  barrier.resize(words, 0u);
  mark_occupied_ends(rays, grid, max_range_m, barrier);
  const rt::CellBox all{Eigen::Vector3i::Zero(), grid.dims};
  const RayStop stop{barrier.data(), target.empty() ? nullptr : target.data()};
  mark_samples(rays, grid, std::span<const rt::CellBox>(&all, 1), max_range_m, &stop, marks);
}

rt::RaytraceStats raytrace_apply(std::span<const std::uint32_t> marks, const rt::GridSpec& grid, rt::RayGridArrays arrays,
                                 const rt::LogOddsParams& params) {
  const std::size_t cells = grid.cell_count();
  const std::size_t words = std::min(marks.size(), rt::mark_word_count(grid));
  struct Counts {
    std::size_t free = 0, occ = 0;
  };
  const Counts total = tbb::parallel_reduce(
      tbb::blocked_range<std::size_t>(0, words, 2048), Counts{},
      [&](const tbb::blocked_range<std::size_t>& r, Counts c) {
        for (std::size_t w = r.begin(); w < r.end(); ++w) {
          const std::uint32_t word = marks[w];
          if (word == 0u) continue;
          const std::size_t base = 16 * w;
          const std::size_t lim = std::min<std::size_t>(16, cells - base);
          for (std::size_t j = 0; j < lim; ++j) {
            const gmmx_u32 res = gmmx_rt_apply_cell((word >> (2 * j)) & 3u, arrays.log_odds + base + j,
                                                    arrays.observed + base + j, params.hit, params.miss,
                                                    params.clamp_min, params.clamp_max);
            c.free += res == GMMX_RT_MARK_FREE;
            c.occ += res == GMMX_RT_MARK_OCCUPIED;
          }
        }
        return c;
      },
      [](Counts a, const Counts& b) {
        a.free += b.free;
        a.occ += b.occ;
        return a;
      });
  rt::RaytraceStats st;
  st.cells_free = total.free;
  st.cells_occupied = total.occ;
  return st;
}

}  // namespace gmmx::fallback::GMMX_FALLBACK_ISA
