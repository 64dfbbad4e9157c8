// Windowed EM fitting: k-means++ initialisation and the EM loop over the runtime's em_step kernel.
#include "pipeline/mapping/em_fit.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Random123/philox.h>
#include <tbb/parallel_for.h>
#include <tbb/task_group.h>

#include "runtime/em_step.h"

namespace gmmx::mapping {
namespace {

/// scikit-learn adds 10 machine epsilons to every component's responsibility sum (nk), so a
/// component that lost all its points keeps a finite mean and a positive weight.
constexpr double kNkEpsilon = 10.0 * std::numeric_limits<double>::epsilon();

/// Uniform double in [0, 1) from Philox4x32-10: key = seed, counter = (stream, draw).
double philox_uniform(std::uint64_t seed, std::uint64_t stream, std::uint64_t draw) {
  r123::Philox4x32 gen;
  const r123::Philox4x32::ctr_type ctr = {{static_cast<std::uint32_t>(stream), static_cast<std::uint32_t>(stream >> 32),
                                           static_cast<std::uint32_t>(draw), static_cast<std::uint32_t>(draw >> 32)}};
  const r123::Philox4x32::key_type key = {{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32)}};
  const auto out = gen(ctr, key);
  const std::uint64_t bits = (static_cast<std::uint64_t>(out[0]) << 21) ^ (static_cast<std::uint64_t>(out[1]) >> 11);
  return static_cast<double>(bits & ((std::uint64_t{1} << 53) - 1)) * 0x1.0p-53;
}

/// (double)(float)x. The float goes through a volatile: GCC 12.2's SLP vectoriser folds
/// float_extend(float_truncate(x)) of a 2-lane vector back to x at -O2/-O3 (checked on Debian 12's
/// g++ 12.2.0, with and without -march=native), which silently left window centres unrounded and
/// broke the float/double consistency the M-step relies on.
double round_to_float(double x) {
  volatile float f = static_cast<float>(x);
  return static_cast<double>(f);
}

std::size_t uniform_index(double u, std::size_t n) {
  return std::min(n - 1, static_cast<std::size_t>(u * static_cast<double>(n)));
}

}  // namespace

int components_for(std::size_t n, int components) {
  if (components < 1) throw std::invalid_argument("components per window must be >= 1");
  return static_cast<int>(std::min<std::size_t>(n, static_cast<std::size_t>(components)));
}

bool make_spd(Eigen::Matrix3d& c, double floor) {
  c = 0.5 * (c + c.transpose()).eval();
  Eigen::LLT<Eigen::Matrix3d> llt(c);
  if (llt.info() == Eigen::Success && c.diagonal().minCoeff() >= floor) {
    // Cholesky succeeded; also require the smallest eigenvalue >= floor only when it is cheap to
    // see it is not: a successful LLT with a positive diagonal is SPD, which is what callers need.
    return false;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(c);
  Eigen::Vector3d ev = es.eigenvalues();
  if (!ev.allFinite()) {
    c = Eigen::Matrix3d::Identity() * floor;
    return true;
  }
  ev = ev.cwiseMax(floor);
  c = es.eigenvectors() * ev.asDiagonal() * es.eigenvectors().transpose();
  c = 0.5 * (c + c.transpose()).eval();
  return true;
}

WindowGmm initialise_kmeanspp(const Points& points, int components, const EmConfig& config, std::uint64_t stream) {
  const std::size_t n = static_cast<std::size_t>(points.cols());
  if (n == 0) throw std::invalid_argument("initialise_kmeanspp: no points");
  if (components < 1 || static_cast<std::size_t>(components) > n)
    throw std::invalid_argument("initialise_kmeanspp: " + std::to_string(components) + " components for " +
                                std::to_string(n) + " points");
  const std::size_t K = static_cast<std::size_t>(components);
  // SoA float copies: the distance loops below auto-vectorise over points (the caller passes
  // window-local coordinates, so float keeps the precision of the data).
  std::vector<float> px(n), py(n), pz(n);
  for (std::size_t i = 0; i < n; ++i) {
    px[i] = points(0, static_cast<Eigen::Index>(i));
    py[i] = points(1, static_cast<Eigen::Index>(i));
    pz[i] = points(2, static_cast<Eigen::Index>(i));
  }
  std::uint64_t draw = 0;

  // k-means++ seeding: first centre uniform, then each next with probability proportional to D^2.
  std::vector<Eigen::Vector3f> centres;
  centres.reserve(K);
  auto add_centre = [&](std::size_t i) { centres.emplace_back(px[i], py[i], pz[i]); };
  add_centre(uniform_index(philox_uniform(config.seed, stream, draw++), n));
  std::vector<float> d2(n, std::numeric_limits<float>::max());
  auto update_d2 = [&] {
    const float cx = centres.back().x(), cy = centres.back().y(), cz = centres.back().z();
    float* d = d2.data();
    for (std::size_t i = 0; i < n; ++i) {
      const float dx = px[i] - cx, dy = py[i] - cy, dz = pz[i] - cz;
      d[i] = std::min(d[i], dx * dx + dy * dy + dz * dz);
    }
  };
  update_d2();
  // D^2 sampling on sums in double over blocks of kSeedBlock consecutive points (each block summed
  // in 8 lanes, then the lanes in a fixed tree; independent blocks pipeline, where one running sum
  // over all points would be one chain of dependent additions). The pick is in the first block
  // whose running block sum exceeds u * total: the running sum inside it (from the blocks before)
  // rises above u * total at a point with D^2 > 0. If rounding leaves it short of the target, the
  // block's last point with D^2 > 0 is taken. The result depends on nothing but the points and the
  // draws.
  constexpr std::size_t kLanes = 8;
  constexpr std::size_t kSeedBlock = 8 * kLanes;
  const std::size_t blocks = (n + kSeedBlock - 1) / kSeedBlock;
  d2.resize(blocks * kSeedBlock, 0.0f);  // zero padding: adds nothing to the last block
  std::vector<double> block_prefix(blocks);
  while (centres.size() < K) {
    double total = 0.0;
    for (std::size_t b = 0; b < blocks; ++b) {
      const float* d = d2.data() + b * kSeedBlock;
      double lane[kLanes] = {};
      for (std::size_t r = 0; r < kSeedBlock; r += kLanes)
        for (std::size_t l = 0; l < kLanes; ++l) lane[l] += static_cast<double>(d[r + l]);
      total += ((lane[0] + lane[1]) + (lane[2] + lane[3])) + ((lane[4] + lane[5]) + (lane[6] + lane[7]));
      block_prefix[b] = total;
    }
    const double u = philox_uniform(config.seed, stream, draw++);
    std::size_t pick = n - 1;
    if (!(total > 0.0)) {
      pick = uniform_index(u, n);  // all remaining points coincide with a centre
    } else {
      const double target = u * total;
      auto it = std::upper_bound(block_prefix.begin(), block_prefix.end(), target);
      // u * total rounded up to total: the last block that adds mass.
      if (it == block_prefix.end()) it = std::lower_bound(block_prefix.begin(), block_prefix.end(), total);
      const auto b = static_cast<std::size_t>(it - block_prefix.begin());
      const std::size_t end = std::min(n, (b + 1) * kSeedBlock);
      double running = b > 0 ? block_prefix[b - 1] : 0.0;
      std::size_t last_positive = n;
      for (std::size_t i = b * kSeedBlock; i < end; ++i) {
        if (!(d2[i] > 0.0f)) continue;
        last_positive = i;
        running += static_cast<double>(d2[i]);
        if (running > target) break;
      }
      if (last_positive < n) pick = last_positive;
    }
    add_centre(pick);
    update_d2();
  }

  // Lloyd iterations on the hard assignment (ties go to the lower index: deterministic).
  std::vector<std::uint32_t> label(n, 0), prev(n, 0);
  std::vector<float> best(n);
  auto assign = [&] {
    std::fill(best.begin(), best.end(), std::numeric_limits<float>::max());
    float* b = best.data();
    std::uint32_t* l = label.data();
    for (std::size_t k = 0; k < K; ++k) {
      const float cx = centres[k].x(), cy = centres[k].y(), cz = centres[k].z();
      const auto kk = static_cast<std::uint32_t>(k);
      for (std::size_t i = 0; i < n; ++i) {
        const float dx = px[i] - cx, dy = py[i] - cy, dz = pz[i] - cz;
        const float d = dx * dx + dy * dy + dz * dz;
        const bool closer = d < b[i];
        b[i] = closer ? d : b[i];
        l[i] = closer ? kk : l[i];
      }
    }
    return label != prev;
  };
  // The points of each cluster in point order (a stable counting sort by label): the per-cluster
  // sums below then run in registers, in the same order as a single pass over the points would
  // add them. The points are cut into four consecutive quarters, counted and scattered in
  // lockstep, each with its own counters (consecutive points often share a label, and one set of
  // counters would chain every increment through the store of the one before); quarter q's
  // members of a cluster go after those of quarters < q, so each cluster stays in point order.
  std::vector<std::uint32_t> member(n);
  std::vector<std::size_t> first(K + 1);
  std::vector<std::size_t> cursor(4 * K);
  auto group = [&] {
    const std::size_t L = n / 4;  // quarter q: points [q L, (q + 1) L), the last also [4 L, n)
    std::size_t* h[4];
    for (std::size_t q = 0; q < 4; ++q) h[q] = cursor.data() + q * K;
    std::fill(cursor.begin(), cursor.end(), 0);
    for (std::size_t j = 0; j < L; ++j)
      for (std::size_t q = 0; q < 4; ++q) ++h[q][label[q * L + j]];
    for (std::size_t i = 4 * L; i < n; ++i) ++h[3][label[i]];
    // Counts -> each quarter's first slot per cluster.
    first[0] = 0;
    for (std::size_t k = 0; k < K; ++k) {
      std::size_t next = first[k];
      for (std::size_t q = 0; q < 4; ++q) {
        const std::size_t c = h[q][k];
        h[q][k] = next;
        next += c;
      }
      first[k + 1] = next;
    }
    std::uint32_t* m = member.data();
    for (std::size_t j = 0; j < L; ++j)
      for (std::size_t q = 0; q < 4; ++q) {
        const std::size_t i = q * L + j;
        m[h[q][label[i]]++] = static_cast<std::uint32_t>(i);
      }
    for (std::size_t i = 4 * L; i < n; ++i) m[h[3][label[i]]++] = static_cast<std::uint32_t>(i);
  };
  // sums[k] = the sum of cluster k's points, added in point order (exactly one pass per cluster).
  // Four clusters of similar size run in lockstep, so twelve independent chains of additions
  // overlap instead of three; each cluster's own additions and their order are unchanged.
  std::vector<Eigen::Vector3d> sums(K);
  std::vector<std::uint32_t> by_size(K);
  auto cluster_sums = [&] {
    for (std::size_t k = 0; k < K; ++k) by_size[k] = static_cast<std::uint32_t>(k);
    std::sort(by_size.begin(), by_size.end(), [&](std::uint32_t a, std::uint32_t b) {
      const std::size_t ca = first[a + 1] - first[a], cb = first[b + 1] - first[b];
      return ca != cb ? ca < cb : a < b;
    });
    auto tail = [&](std::size_t k, std::size_t from, double sx, double sy, double sz) {
      for (std::size_t j = first[k] + from; j < first[k + 1]; ++j) {
        const std::uint32_t i = member[j];
        sx += static_cast<double>(px[i]);
        sy += static_cast<double>(py[i]);
        sz += static_cast<double>(pz[i]);
      }
      sums[k] = Eigen::Vector3d(sx, sy, sz);
    };
    std::size_t q = 0;
    for (; q + 4 <= K; q += 4) {
      const std::uint32_t* m[4];
      for (std::size_t c = 0; c < 4; ++c) m[c] = member.data() + first[by_size[q + c]];
      const std::size_t common = first[by_size[q] + 1] - first[by_size[q]];  // the smallest of the four
      double acc[4][3] = {};
      for (std::size_t j = 0; j < common; ++j)
        for (std::size_t c = 0; c < 4; ++c) {
          const std::uint32_t i = m[c][j];
          acc[c][0] += static_cast<double>(px[i]);
          acc[c][1] += static_cast<double>(py[i]);
          acc[c][2] += static_cast<double>(pz[i]);
        }
      for (std::size_t c = 0; c < 4; ++c) tail(by_size[q + c], common, acc[c][0], acc[c][1], acc[c][2]);
    }
    for (; q < K; ++q) tail(by_size[q], 0, 0.0, 0.0, 0.0);
  };
  // Lloyd: the clusters' sums and counts are computed once from the first assignment; after that
  // only the points whose label changed move their coordinates from one cluster's double sum to
  // the other's, so no iteration groups the points again (the centres are floats: the rounding of
  // these updates does not reach them in practice; the final parameters below are summed afresh).
  std::vector<std::size_t> count(K);
  assign();
  prev = label;
  if (config.kmeans_iter > 0) {
    group();
    cluster_sums();
    for (std::size_t k = 0; k < K; ++k) count[k] = first[k + 1] - first[k];
  }
  for (int it = 0; it < config.kmeans_iter; ++it) {
    for (std::size_t k = 0; k < K; ++k)
      if (count[k] > 0) centres[k] = (sums[k] / static_cast<double>(count[k])).cast<float>();
    if (!assign()) break;
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint32_t from = prev[i], to = label[i];
      if (from == to) continue;
      const Eigen::Vector3d p(static_cast<double>(px[i]), static_cast<double>(py[i]), static_cast<double>(pz[i]));
      sums[from] -= p;
      sums[to] += p;
      --count[from];
      ++count[to];
      prev[i] = to;
    }
  }

  // Parameters from the hard responsibilities, as scikit-learn's _estimate_gaussian_parameters.
  const double floor = std::max(config.reg_covar, 1e-12);
  group();
  cluster_sums();
  WindowGmm g;
  g.weights.assign(K, 0.0);
  g.means.assign(K, Eigen::Vector3d::Zero());
  g.covariances.assign(K, Eigen::Matrix3d::Zero());
  std::vector<double> nk(K, kNkEpsilon);
  for (std::size_t k = 0; k < K; ++k) {
    for (std::size_t j = first[k]; j < first[k + 1]; ++j) nk[k] += 1.0;
    g.means[k] = nk[k] >= 1.0 ? (sums[k] / nk[k]).eval() : centres[k].cast<double>();
    const Eigen::Vector3d& mu = g.means[k];
    double cxx = 0.0, cxy = 0.0, cxz = 0.0, cyy = 0.0, cyz = 0.0, czz = 0.0;
    for (std::size_t j = first[k]; j < first[k + 1]; ++j) {
      const std::uint32_t i = member[j];
      const double dx = static_cast<double>(px[i]) - mu.x();
      const double dy = static_cast<double>(py[i]) - mu.y();
      const double dz = static_cast<double>(pz[i]) - mu.z();
      cxx += dx * dx;
      cxy += dx * dy;
      cxz += dx * dz;
      cyy += dy * dy;
      cyz += dy * dz;
      czz += dz * dz;
    }
    g.covariances[k] << cxx, cxy, cxz, cxy, cyy, cyz, cxz, cyz, czz;
  }
  // The window's covariance, for clusters left empty (only computed when one is).
  Eigen::Matrix3d window_cov = Eigen::Matrix3d::Zero();
  if (std::any_of(nk.begin(), nk.end(), [](double v) { return v < 1.0; })) {
    Eigen::Vector3d window_mean = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < n; ++i) window_mean += Eigen::Vector3d(px[i], py[i], pz[i]);
    window_mean /= static_cast<double>(n);
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d d = Eigen::Vector3d(px[i], py[i], pz[i]) - window_mean;
      window_cov += d * d.transpose();
    }
    window_cov /= static_cast<double>(n);
    window_cov.diagonal().array() += config.reg_covar;
    make_spd(window_cov, floor);
  }
  double nk_sum = 0.0;
  for (double v : nk) nk_sum += v;
  for (std::size_t k = 0; k < K; ++k) {
    if (nk[k] >= 1.0) {
      g.covariances[k] /= nk[k];
      g.covariances[k].diagonal().array() += config.reg_covar;
    } else {
      g.covariances[k] = window_cov;
    }
    make_spd(g.covariances[k], floor);
    g.weights[k] = nk[k] / nk_sum;
  }
  return g;
}

namespace {

/// em_constants' Cholesky factor L of cov (Sigma = L L^T); a covariance that fails it is first
/// clamped by make_spd(floor) in place.
Eigen::Matrix3d cholesky_factor(Eigen::Matrix3d& cov, double floor) {
  Eigen::LLT<Eigen::Matrix3d> llt(cov);
  if (llt.info() != Eigen::Success) {
    make_spd(cov, floor);
    llt.compute(cov);
  }
  return llt.matrixL();
}

/// The Cholesky factor L (lower, a = L L^T) of a symmetric 3x3 matrix in closed form, from its lower
/// triangle (the M-step factorises every component every iteration; Eigen's LLT of a fixed 3x3 is a
/// loop over dynamic-size blocks). False where a pivot is not positive (or NaN): not SPD.
bool cholesky3(const Eigen::Matrix3d& a, Eigen::Matrix3d& L) {
  const double d0 = a(0, 0);
  if (!(d0 > 0.0)) return false;
  const double l00 = std::sqrt(d0);
  const double l10 = a(1, 0) / l00, l20 = a(2, 0) / l00;
  const double d1 = a(1, 1) - l10 * l10;
  if (!(d1 > 0.0)) return false;
  const double l11 = std::sqrt(d1);
  const double l21 = (a(2, 1) - l20 * l10) / l11;
  const double d2 = a(2, 2) - (l20 * l20 + l21 * l21);
  if (!(d2 > 0.0)) return false;
  L << l00, 0.0, 0.0, l10, l11, 0.0, l20, l21, std::sqrt(d2);
  return true;
}

/// make_spd(c, floor) and then cholesky_factor(c, floor): the same c and L, with one factorisation
/// where make_spd's check succeeds (the M-step's usual case) instead of two.
Eigen::Matrix3d spd_cholesky_factor(Eigen::Matrix3d& c, double floor) {
  c = 0.5 * (c + c.transpose()).eval();
  Eigen::Matrix3d L;
  if (cholesky3(c, L) && c.diagonal().minCoeff() >= floor) return L;
  make_spd(c, floor);  // its symmetrisation is exact on a symmetric c: the same clamp as before
  return cholesky_factor(c, floor);
}

/// The GMMX_EM_CONST_STRIDE kernel constants of one component from its Cholesky factor L.
void constants_from_factor(const Eigen::Matrix3d& L, const Eigen::Vector3d& mean, double weight, float* c) {
  const double log_2pi_15 = 1.5 * std::log(2.0 * std::numbers::pi);
  // A = L^-1 (lower triangular, closed form); U = A^T.
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  A(0, 0) = 1.0 / L(0, 0);
  A(1, 1) = 1.0 / L(1, 1);
  A(2, 2) = 1.0 / L(2, 2);
  A(1, 0) = -L(1, 0) * A(0, 0) / L(1, 1);
  A(2, 1) = -L(2, 1) * A(1, 1) / L(2, 2);
  A(2, 0) = -(L(2, 0) * A(0, 0) + L(2, 1) * A(1, 0)) / L(2, 2);
  const double log_det_u = -(std::log(L(0, 0)) + std::log(L(1, 1)) + std::log(L(2, 2)));
  const Eigen::Vector3f mf = mean.cast<float>();
  c[0] = mf.x();
  c[1] = mf.y();
  c[2] = mf.z();
  c[3] = static_cast<float>(A(0, 0));
  c[4] = static_cast<float>(A(1, 0));
  c[5] = static_cast<float>(A(2, 0));
  c[6] = static_cast<float>(A(1, 1));
  c[7] = static_cast<float>(A(2, 1));
  c[8] = static_cast<float>(A(2, 2));
  c[9] = static_cast<float>(std::log(weight) + log_det_u - log_2pi_15);
}

}  // namespace

void em_constants(WindowGmm& g, double floor, float* out) {
  for (std::size_t k = 0; k < g.size(); ++k)
    constants_from_factor(cholesky_factor(g.covariances[k], floor), g.means[k], g.weights[k],
                          out + k * GMMX_EM_CONST_STRIDE);
}

std::vector<WindowFit> fit_windows(rt::Runtime& runtime, const WindowedPoints& windows, int components,
                                   const EmConfig& config, const std::vector<WindowGmm>* init, bool fixed_iterations) {
  if (config.max_iter < 1) throw std::invalid_argument("EM max_iter must be >= 1");
  if (!(config.tol >= 0.0)) throw std::invalid_argument("EM tol must be >= 0");
  if (!(config.reg_covar >= 0.0) || !std::isfinite(config.reg_covar))
    throw std::invalid_argument("EM reg_covar must be finite and >= 0");
  const std::size_t W = windows.windows();
  if (windows.offsets.empty() || windows.offsets.front() != 0 ||
      windows.offsets.back() != static_cast<std::size_t>(windows.points.cols()))
    throw std::invalid_argument("fit_windows: window offsets must start at 0 and end at the point count");
  for (std::size_t w = 0; w < W; ++w)
    if (windows.offsets[w + 1] < windows.offsets[w]) throw std::invalid_argument("fit_windows: offsets decrease");
  if (init && init->size() != W) throw std::invalid_argument("fit_windows: init must hold one GMM per window");

  // The batch: SoA points, one window per input window, centres = float mean of its points.
  rt::EmBatch batch;
  const std::size_t N = static_cast<std::size_t>(windows.points.cols());
  batch.x.resize(N);
  batch.y.resize(N);
  batch.z.resize(N);
  std::vector<Eigen::Vector3d> centre(W, Eigen::Vector3d::Zero());
  std::uint32_t comp_offset = 0;
  batch.windows.resize(W);
  for (std::size_t w = 0; w < W; ++w) {
    const std::size_t a = windows.offsets[w], n = windows.offsets[w + 1] - a;
    auto& bw = batch.windows[w];
    bw.point_offset = static_cast<std::uint32_t>(a);
    bw.point_count = static_cast<std::uint32_t>(n);
    const int K = init ? static_cast<int>((*init)[w].size()) : components_for(n, components);
    if (n > 0 && K < 1) throw std::invalid_argument("fit_windows: init of window " + std::to_string(w) + " is empty");
    bw.component_count = n > 0 ? static_cast<std::uint32_t>(K) : 0;
    bw.component_offset = comp_offset;
    comp_offset += bw.component_count;
  }
  // Per window, in parallel (the windows cover all points): the finiteness check, the SoA copy
  // and the centre, each fixed by the window's points alone (so the same for any thread count).
  std::vector<std::uint8_t> finite(W, 1);
  auto load = [&](std::size_t w) {
    auto& bw = batch.windows[w];
    const float* p = windows.points.data() + 3 * std::size_t{bw.point_offset};
    // The SoA copy with a finiteness flag (no early exit: branch-free), then each coordinate's sum
    // in four interleaved double accumulators (independent chains of additions), (a0 + a1) +
    // (a2 + a3): fixed by the window's points alone.
    float* bx = batch.x.data() + bw.point_offset;
    float* by = batch.y.data() + bw.point_offset;
    float* bz = batch.z.data() + bw.point_offset;
    bool ok = true;
    for (std::uint32_t i = 0; i < bw.point_count; ++i) {
      const float x = p[3 * i], y = p[3 * i + 1], z = p[3 * i + 2];
      ok &= std::isfinite(x) & std::isfinite(y) & std::isfinite(z);
      bx[i] = x;
      by[i] = y;
      bz[i] = z;
    }
    finite[w] = ok;
    double ax[4] = {}, ay[4] = {}, az[4] = {};
    std::uint32_t i = 0;
    for (; i + 4 <= bw.point_count; i += 4)
      for (std::uint32_t j = 0; j < 4; ++j) {
        ax[j] += static_cast<double>(bx[i + j]);
        ay[j] += static_cast<double>(by[i + j]);
        az[j] += static_cast<double>(bz[i + j]);
      }
    for (std::uint32_t j = 0; i < bw.point_count; ++i, ++j) {
      ax[j] += static_cast<double>(bx[i]);
      ay[j] += static_cast<double>(by[i]);
      az[j] += static_cast<double>(bz[i]);
    }
    const double sx = (ax[0] + ax[1]) + (ax[2] + ax[3]);
    const double sy = (ay[0] + ay[1]) + (ay[2] + ay[3]);
    const double sz = (az[0] + az[1]) + (az[2] + az[3]);
    if (bw.point_count == 0 || !ok) return;
    const auto n = static_cast<double>(bw.point_count);
    // The exact float centre the kernel subtracts, also in double (see round_to_float).
    centre[w] = Eigen::Vector3d(round_to_float(sx / n), round_to_float(sy / n), round_to_float(sz / n));
    bw.centre[0] = static_cast<float>(centre[w].x());
    bw.centre[1] = static_cast<float>(centre[w].y());
    bw.centre[2] = static_cast<float>(centre[w].z());
  };
  runtime.threads().run([&] { tbb::parallel_for(std::size_t{0}, W, load); });
  if (std::find(finite.begin(), finite.end(), 0) != finite.end())
    throw std::invalid_argument("fit_windows: non-finite point coordinates");

  // Initial parameters, window-local (relative to the centre); fits[w].initial in the points' frame.
  std::vector<WindowGmm> params(W);
  std::vector<WindowFit> fits(W);
  auto initialise = [&](std::size_t w) {
    const auto& bw = batch.windows[w];
    if (bw.point_count == 0) return;
    if (init) {
      params[w] = (*init)[w];
      for (auto& m : params[w].means) m -= centre[w];
    } else {
      Points local(3, bw.point_count);
      for (std::uint32_t i = 0; i < bw.point_count; ++i)
        local.col(i) = (windows.points.col(bw.point_offset + i).cast<double>() - centre[w]).cast<float>();
      params[w] = initialise_kmeanspp(local, static_cast<int>(bw.component_count), config, w);
    }
    fits[w].initial = params[w];
    for (auto& m : fits[w].initial.means) m += centre[w];
  };
  const bool cpu_tasks = runtime.backend() == rt::BackendKind::Cpu;
  if (!cpu_tasks) {
    rt::ScopedTimer timer(&runtime.profiler(), "fit.init");
    runtime.threads().run([&] { tbb::parallel_for(std::size_t{0}, W, initialise); });
  }

  std::vector<std::uint32_t> active;
  std::vector<double> prev_ll(W, -std::numeric_limits<double>::infinity());
  for (std::size_t w = 0; w < W; ++w) {
    fits[w].points = batch.windows[w].point_count;
    if (batch.windows[w].point_count > 0) active.push_back(static_cast<std::uint32_t>(w));
  }

  std::vector<float> constants(std::size_t{comp_offset} * GMMX_EM_CONST_STRIDE, 0.0f);
  // The float means the kernel used: the M-step updates about them (kernels/em_step.h).
  std::vector<Eigen::Vector3d> mean_f(comp_offset);
  const double floor = std::max(config.reg_covar, 1e-12);
  // Cholesky factors of the covariances the M-step made (it factorises them anyway to check them).
  std::vector<Eigen::Matrix3d> factor(comp_offset);
  std::vector<std::uint8_t> factored(W, 0);
  // Per-component constants of window w on the host, in double (Cholesky of Sigma; U = L^-T).
  auto prepare = [&](std::uint32_t w) {
    const auto& bw = batch.windows[w];
    float* c = constants.data() + std::size_t{bw.component_offset} * GMMX_EM_CONST_STRIDE;
    if (factored[w]) {
      const WindowGmm& g = params[w];
      for (std::uint32_t k = 0; k < bw.component_count; ++k)
        constants_from_factor(factor[bw.component_offset + k], g.means[k], g.weights[k], c + k * GMMX_EM_CONST_STRIDE);
    } else {
      em_constants(params[w], floor, c);
    }
    for (std::uint32_t k = 0; k < bw.component_count; ++k) {
      const Eigen::Vector3d& m = params[w].means[k];
      mean_f[bw.component_offset + k] = Eigen::Vector3d(round_to_float(m.x()), round_to_float(m.y()), round_to_float(m.z()));
    }
  };
  // M-step of window w, Eqs. (2)-(4), and the convergence test of scikit-learn after iteration it.
  // Returns whether the window keeps running.
  auto m_step = [&](std::uint32_t w, int it, const rt::EmStatistics& stats) {
    const auto& bw = batch.windows[w];
    WindowGmm& g = params[w];
    const double mean_ll = stats.log_likelihood[w] / static_cast<double>(bw.point_count);
    double nk_sum = 0.0;
    for (std::uint32_t k = 0; k < bw.component_count; ++k) {
      const double* s = stats.component.data() + std::size_t{bw.component_offset + k} * GMMX_EM_STAT_STRIDE;
      const double s0 = std::max(0.0, s[0]);
      const double nk = s0 + kNkEpsilon;
      const Eigen::Vector3d s1(s[1], s[2], s[3]);
      Eigen::Matrix3d s2;
      s2 << s[4], s[5], s[6], s[5], s[7], s[8], s[6], s[8], s[9];
      const Eigen::Vector3d delta = s1 / nk;
      g.means[k] = mean_f[bw.component_offset + k] * (s0 / nk) + delta;                 // Eq. (2)
      Eigen::Matrix3d cov = s2 / nk - (2.0 - s0 / nk) * (delta * delta.transpose());      // Eq. (3)
      cov.diagonal().array() += config.reg_covar;
      factor[bw.component_offset + k] = spd_cholesky_factor(cov, floor);
      g.covariances[k] = cov;
      g.weights[k] = nk;                                                                  // Eq. (4)
      nk_sum += nk;
    }
    for (auto& wk : g.weights) wk /= nk_sum;
    factored[w] = 1;
    fits[w].iterations = it;
    fits[w].mean_log_likelihood = mean_ll;
    const double change = mean_ll - prev_ll[w];
    prev_ll[w] = mean_ll;
    if (!fixed_iterations && std::abs(change) < config.tol) {
      fits[w].converged = true;
      return false;
    }
    return true;
  };

  rt::EmStatistics stats;
  rt::ScopedTimer em_timer(&runtime.profiler(), "fit.em");
  if (cpu_tasks) {
    // CPU: each window's initialisation and whole EM loop is one task (its point chunks a nested
    // parallel_for), so there is no barrier per iteration and a converged window frees its thread
    // at once. The statistics are bit-identical to the batched em_step's (rt::EmCpuWindows).
    const rt::EmCpuWindows cpu(batch);
    cpu.prepare(stats);
    // Largest windows first, taken one at a time from a shared queue by one worker per thread of
    // the budget: every thread starts on a large window and the tail of the schedule is small
    // windows (whose point chunks idle threads share through the nested parallel_for). Which
    // thread runs a window changes nothing in its result.
    std::stable_sort(active.begin(), active.end(), [&](std::uint32_t a, std::uint32_t b) {
      const auto& wa = batch.windows[a];
      const auto& wb = batch.windows[b];
      return std::uint64_t{wa.point_count} * wa.component_count > std::uint64_t{wb.point_count} * wb.component_count;
    });
    std::atomic<std::size_t> next{0};
    // While windows wait in the queue every thread has its own; a window's point chunks run on its
    // thread (no nested parallel_for to set up and join each iteration). Once the queue is empty,
    // idle threads share the remaining windows' chunks. Either way the statistics are the same.
    auto run_window = [&](std::uint32_t w) {
      initialise(w);
      std::vector<double> scratch(cpu.scratch_size(w));
      for (int it = 1; it <= config.max_iter; ++it) {
        prepare(w);
        cpu.step(w, constants, stats, scratch, next.load(std::memory_order_relaxed) >= active.size());
        if (!m_step(w, it, stats)) break;
      }
    };
    auto worker = [&] {
      for (std::size_t i = next.fetch_add(1); i < active.size(); i = next.fetch_add(1)) run_window(active[i]);
    };
    // One "em_step" profile sample per fit here (it includes the k-means++ initialisations and the
    // host M-steps; there is no separate "fit.init" on the CPU), not one per iteration.
    rt::ScopedTimer step_timer(&runtime.profiler(), "em_step");
    runtime.threads().run([&] {
      tbb::task_group workers;
      for (int t = 0; t < runtime.threads().threads(); ++t) workers.run(worker);
      workers.wait();
    });
  } else {
    for (int it = 1; it <= config.max_iter && !active.empty(); ++it) {
      for (const std::uint32_t w : active) prepare(w);
      // E-step and sufficient statistics of all running windows: one launch.
      rt::em_step(runtime, batch, constants, active, stats);
      std::vector<std::uint32_t> still;
      for (const std::uint32_t w : active)
        if (m_step(w, it, stats)) still.push_back(w);
      active.swap(still);
    }
  }
  em_timer.stop();

  for (std::size_t w = 0; w < W; ++w) {
    fits[w].gmm = std::move(params[w]);
    for (auto& m : fits[w].gmm.means) m += centre[w];
  }
  return fits;
}

}  // namespace gmmx::mapping
