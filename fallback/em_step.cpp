// CPU body of the windowed EM kernel: see fallback/em_step.h and kernels/em_step.h.
#include "fallback/em_step.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "kernels/em_step.h"
#include "kernels/gmm_sample.h"

namespace gmmx::fallback::GMMX_FALLBACK_ISA {  // one variant per ISA level (fallback/dispatch.h)
namespace {

/// Points per SIMD block: the float partial sums span at most this many points before they are
/// added to the chunk's double accumulators (each of the 16 lanes sums 16 of them, so float keeps
/// ~7 digits; larger blocks amortise the horizontal reductions of the 10 sums per component).
constexpr std::uint32_t kBlock = 256;

/// Every block is processed in whole vectors of kLanes points (16 floats: one AVX-512 register,
/// two AVX2 ones): a window's last, partial block is padded with points at the window centre whose
/// responsibilities are set to 0, so it runs in the same vector code as the full blocks instead of
/// the compiler's narrower and scalar remainder loops.
constexpr std::uint32_t kLanes = 16;
static_assert(kBlock % kLanes == 0);

/// Mixtures up to this size keep a block's log-probabilities on the stack (16 x 256 floats, 16 KiB).
constexpr std::uint32_t kStackComponents = 16;

/// exp(x) for x <= 0 (the max-shifted log-probabilities), written so the compiler vectorises it
/// (libm's expf does not vectorise without -ffast-math). Cephes expf: Cody-Waite reduction by ln 2,
/// degree-6 polynomial; within 2 ulp on [-87.3, 0], and 2^-126-ish (not 0) below -87.3, which the
/// normalisation by the sum of at least 1 turns into a responsibility below 1e-37.
inline float exp_nonpositive(float x) {
  // max(x, -87.3f) as an unsigned min of the bit patterns (for x <= 0 a larger pattern is a more
  // negative float): the float compare with a constant made GCC split the loop into two paths
  // (no vectorisation under -ftrapping-math); the result is the same for every x this function
  // is given (non-positive floats, +0 and NaN-free).
  x = std::bit_cast<float>(std::min(std::bit_cast<std::uint32_t>(x), std::bit_cast<std::uint32_t>(-87.3f)));
  // n = round(x / ln 2) by the 1.5 * 2^23 trick (std::floor does not vectorise under
  // -ftrapping-math); |x / ln 2| <= 126, so the rounding is exact.
  const float fx = (x * 1.44269504088896341f + 12582912.0f) - 12582912.0f;
  float r = x - fx * 0.693359375f;
  r = r + fx * 2.12194440e-4f;
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  const float y = p * r * r + r + 1.0f;
  const int n = static_cast<int>(fx);
  return y * std::bit_cast<float>((n + 127) << 23);
}

/// log(x) for finite x >= 1 (the sum of max-shifted exponentials), vectorisable: Cephes logf, the
/// sampling kernel's (kernels/gmm_sample.h; within 2 ulp for positive normal floats).
inline float log_ge1(float x) { return gmmx_sample_log(x); }

struct Chunk {
  std::uint32_t window;
  std::uint32_t start;   ///< first point, relative to the window
  std::uint32_t count;
  std::size_t slot;      ///< offset of its partials (component_count * STAT_STRIDE + 1 doubles)
};

/// E-step and statistics of one chunk of one window: Eq. (1) per point with a max-shifted
/// log-sum-exp, then the sums of Eqs. (2)-(4) about each component's current mean.
void process_chunk(const EmStepArgs& a, const rt::EmWindow& w, std::uint32_t start, std::uint32_t count,
                   double* stats, double* log_likelihood) {
  const std::uint32_t M = w.component_count;
  const float* c = a.constants + static_cast<std::size_t>(w.component_offset) * GMMX_EM_CONST_STRIDE;
  // Uninitialised: every entry read is written first in the same block. On the stack for the
  // paper's window size (no allocation per chunk), on the heap for larger mixtures.
  alignas(64) float lp_small[kStackComponents * kBlock];
  std::unique_ptr<float[]> lp_heap;
  if (M > kStackComponents) lp_heap.reset(new float[static_cast<std::size_t>(M) * kBlock]);
  float* lp = lp_heap ? lp_heap.get() : lp_small;
  alignas(64) float lx[kBlock];
  alignas(64) float ly[kBlock];
  alignas(64) float lz[kBlock];
  alignas(64) float mx[kBlock];
  alignas(64) float sum[kBlock];
  alignas(64) float inv[kBlock];
  const float cx = w.centre[0], cy = w.centre[1], cz = w.centre[2];
  double ll = 0.0;

  for (std::uint32_t b = 0; b < count; b += kBlock) {
    const std::uint32_t nb = std::min(kBlock, count - b);
    const std::uint32_t nv = (nb + kLanes - 1) / kLanes * kLanes;  // <= kBlock
    if (nv % kLanes != 0) __builtin_unreachable();                  // no remainder loops below
    const std::size_t base = static_cast<std::size_t>(w.point_offset) + start + b;
    const float* px = a.x + base;
    const float* py = a.y + base;
    const float* pz = a.z + base;
#pragma omp simd aligned(lx, ly, lz : 64)
    for (std::uint32_t p = 0; p < nb; ++p) {
      lx[p] = px[p] - cx;
      ly[p] = py[p] - cy;
      lz[p] = pz[p] - cz;
    }
    for (std::uint32_t p = nb; p < nv; ++p) lx[p] = ly[p] = lz[p] = 0.0f;  // padding: the centre
    // Eq. (1) numerators in log form, and their maximum over components (the shift).
#pragma omp simd aligned(mx, sum : 64)
    for (std::uint32_t p = 0; p < nv; ++p) {
      mx[p] = GMMX_EM_LOG_PROB_FLOOR;
      sum[p] = 0.0f;
    }
    for (std::uint32_t m = 0; m < M; ++m) {
      const float* k = c + static_cast<std::size_t>(m) * GMMX_EM_CONST_STRIDE;
      const float k0 = k[0], k1 = k[1], k2 = k[2], k3 = k[3], k4 = k[4], k5 = k[5], k6 = k[6], k7 = k[7],
                  k8 = k[8], k9 = k[9];
      float* row = lp + static_cast<std::size_t>(m) * kBlock;
#pragma omp simd aligned(lx, ly, lz, mx : 64)
      for (std::uint32_t p = 0; p < nv; ++p) {
        const float v = gmmx_em_log_prob(k0, k1, k2, k3, k4, k5, k6, k7, k8, k9, lx[p], ly[p], lz[p]);
        row[p] = v;
        mx[p] = std::max(mx[p], v);
      }
    }
    for (std::uint32_t m = 0; m < M; ++m) {
      float* row = lp + static_cast<std::size_t>(m) * kBlock;
#pragma omp simd aligned(mx, sum : 64)
      for (std::uint32_t p = 0; p < nv; ++p) {
        const float e = exp_nonpositive(row[p] - mx[p]);
        row[p] = e;
        sum[p] += e;
      }
    }
    // log p(x) = max + log sum exp(lp - max); 1 / sum normalises Eq. (1). Padding points get
    // 1 / sum = 0 (no responsibility, so nothing in the statistics) and no log-likelihood.
#pragma omp simd aligned(mx, sum, inv : 64)
    for (std::uint32_t p = 0; p < nv; ++p) {
      inv[p] = 1.0f / sum[p];
      mx[p] += log_ge1(sum[p]);
    }
    for (std::uint32_t p = nb; p < nv; ++p) inv[p] = mx[p] = 0.0f;
    float ll_block = 0.0f;
#pragma omp simd aligned(mx : 64) reduction(+ : ll_block)
    for (std::uint32_t p = 0; p < nv; ++p) ll_block += mx[p];
    ll += static_cast<double>(ll_block);
    // Sufficient statistics of Eqs. (2)-(4) about the current mean.
    for (std::uint32_t m = 0; m < M; ++m) {
      const float* row = lp + static_cast<std::size_t>(m) * kBlock;
      const float* k = c + static_cast<std::size_t>(m) * GMMX_EM_CONST_STRIDE;
      const float ux = k[0], uy = k[1], uz = k[2];
      float s0 = 0.0f, s1 = 0.0f, s2 = 0.0f, s3 = 0.0f, s4 = 0.0f, s5 = 0.0f, s6 = 0.0f, s7 = 0.0f, s8 = 0.0f,
            s9 = 0.0f;
#pragma omp simd aligned(lx, ly, lz, inv : 64) reduction(+ : s0, s1, s2, s3, s4, s5, s6, s7, s8, s9)
      for (std::uint32_t p = 0; p < nv; ++p) {
        const float r = row[p] * inv[p];
        const float dx = lx[p] - ux;
        const float dy = ly[p] - uy;
        const float dz = lz[p] - uz;
        const float rx = r * dx;
        const float ry = r * dy;
        const float rz = r * dz;
        s0 += r;
        s1 += rx;
        s2 += ry;
        s3 += rz;
        s4 += rx * dx;
        s5 += rx * dy;
        s6 += rx * dz;
        s7 += ry * dy;
        s8 += ry * dz;
        s9 += rz * dz;
      }
      double* s = stats + static_cast<std::size_t>(m) * GMMX_EM_STAT_STRIDE;
      s[0] += static_cast<double>(s0);
      s[1] += static_cast<double>(s1);
      s[2] += static_cast<double>(s2);
      s[3] += static_cast<double>(s3);
      s[4] += static_cast<double>(s4);
      s[5] += static_cast<double>(s5);
      s[6] += static_cast<double>(s6);
      s[7] += static_cast<double>(s7);
      s[8] += static_cast<double>(s8);
      s[9] += static_cast<double>(s9);
    }
  }
  *log_likelihood = ll;
}

}  // namespace

std::size_t em_window_scratch_size(const rt::EmWindow& w) {
  const std::size_t chunks = (std::size_t{w.point_count} + kEmChunkPoints - 1) / kEmChunkPoints;
  return chunks * (static_cast<std::size_t>(w.component_count) * GMMX_EM_STAT_STRIDE + 1);
}

void em_step_window(const EmStepArgs& a, std::uint32_t window, std::span<double> scratch, bool parallel_chunks) {
  const rt::EmWindow& w = a.windows[window];
  const std::uint32_t chunks = (w.point_count + kEmChunkPoints - 1) / kEmChunkPoints;
  const std::size_t width = static_cast<std::size_t>(w.component_count) * GMMX_EM_STAT_STRIDE + 1;
  if (scratch.size() < chunks * width) throw std::invalid_argument("em_step_window: scratch too small");
  auto run_chunk = [&](std::uint32_t c) {
    const std::uint32_t start = c * kEmChunkPoints;
    double* slot = scratch.data() + c * width;
    std::fill_n(slot, width, 0.0);  // by the thread that fills it, while it is in its cache
    process_chunk(a, w, start, std::min(kEmChunkPoints, w.point_count - start), slot + 1, slot);
  };
  if (chunks > 1 && parallel_chunks) {
    tbb::parallel_for(
        tbb::blocked_range<std::uint32_t>(0, chunks, 1),
        [&](const tbb::blocked_range<std::uint32_t>& range) {
          for (std::uint32_t c = range.begin(); c != range.end(); ++c) run_chunk(c);
        },
        tbb::simple_partitioner());
  } else {
    for (std::uint32_t c = 0; c < chunks; ++c) run_chunk(c);
  }
  // The reduction of em_step, for this window alone: chunks in order.
  const std::size_t n = width - 1;
  double* dst = a.component_stats + static_cast<std::size_t>(w.component_offset) * GMMX_EM_STAT_STRIDE;
  std::fill_n(dst, n, 0.0);
  double ll = 0.0;
  for (std::uint32_t c = 0; c < chunks; ++c) {
    const double* slot = scratch.data() + c * width;
    ll += slot[0];
    for (std::size_t k = 0; k < n; ++k) dst[k] += slot[1 + k];
  }
  a.window_log_likelihood[window] = ll;
}

void em_step(const EmStepArgs& a) {
  // Fixed partition: every active window is cut into chunks of kEmChunkPoints points.
  std::vector<Chunk> chunks;
  std::size_t slots = 0;
  for (std::size_t i = 0; i < a.active_count; ++i) {
    const std::uint32_t wi = a.active[i];
    const rt::EmWindow& w = a.windows[wi];
    const std::size_t width = static_cast<std::size_t>(w.component_count) * GMMX_EM_STAT_STRIDE + 1;
    for (std::uint32_t s = 0; s < w.point_count; s += kEmChunkPoints) {
      chunks.push_back({wi, s, std::min(kEmChunkPoints, w.point_count - s), slots});
      slots += width;
    }
  }
  std::vector<double> partials(slots, 0.0);
  tbb::parallel_for(
      tbb::blocked_range<std::size_t>(0, chunks.size(), 1),
      [&](const tbb::blocked_range<std::size_t>& range) {
        for (std::size_t i = range.begin(); i != range.end(); ++i) {
          const Chunk& ch = chunks[i];
          const rt::EmWindow& w = a.windows[ch.window];
          double* slot = partials.data() + ch.slot;
          process_chunk(a, w, ch.start, ch.count, slot + 1, slot);
        }
      },
      tbb::simple_partitioner());
  // Reduce in chunk order (the same whatever thread ran which chunk).
  for (std::size_t i = 0; i < a.active_count; ++i) {
    const rt::EmWindow& w = a.windows[a.active[i]];
    std::fill_n(a.component_stats + static_cast<std::size_t>(w.component_offset) * GMMX_EM_STAT_STRIDE,
                static_cast<std::size_t>(w.component_count) * GMMX_EM_STAT_STRIDE, 0.0);
    a.window_log_likelihood[a.active[i]] = 0.0;
  }
  for (const Chunk& ch : chunks) {
    const rt::EmWindow& w = a.windows[ch.window];
    const double* slot = partials.data() + ch.slot;
    a.window_log_likelihood[ch.window] += slot[0];
    double* dst = a.component_stats + static_cast<std::size_t>(w.component_offset) * GMMX_EM_STAT_STRIDE;
    const std::size_t n = static_cast<std::size_t>(w.component_count) * GMMX_EM_STAT_STRIDE;
    for (std::size_t k = 0; k < n; ++k) dst[k] += slot[1 + k];
  }
}

}  // namespace gmmx::fallback::GMMX_FALLBACK_ISA
