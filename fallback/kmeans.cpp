// CPU k-means of one window (fallback/kmeans.h): k-means++ seeding, Lloyd and the moments of the
// hard assignment.
#include "fallback/kmeans.h"

#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

namespace gmmx::fallback::GMMX_FALLBACK_ISA {  // one variant per ISA level (fallback/dispatch.h)
namespace {

std::size_t uniform_index(double u, std::size_t n) {
  return std::min(n - 1, static_cast<std::size_t>(u * static_cast<double>(n)));
}

/// k-means++ seeding, Lloyd iterations and the hard-assignment moments of one window, in named steps
/// over SoA float copies of the points (the distance loops auto-vectorise over points; the caller
/// passes window-local coordinates, so float keeps the precision of the data).
class KMeans {
 public:
  KMeans(const float* xyz, std::size_t n, std::size_t components)
      : n_(n), K_(components), px_(n_), py_(n_), pz_(n_), label_(n_, 0),
        prev_(n_, 0), best_(n_), member_(n_), first_(K_ + 1), cursor_(4 * K_), sums_(K_), by_size_(K_) {
    for (std::size_t i = 0; i < n_; ++i) {
      px_[i] = xyz[3 * i];
      py_[i] = xyz[3 * i + 1];
      pz_[i] = xyz[3 * i + 2];
    }
  }

  /// k-means++ seeding: the first centre uniform, then each next with probability proportional to
  /// D^2; uniforms[j] decides centre j.
  void seed(std::span<const double> uniforms) {
    std::size_t draw = 0;
    centres_.reserve(K_);
    add_centre(uniform_index(uniforms[draw++], n_));
    d2_.assign(n_, std::numeric_limits<float>::max());
    update_d2();
    // D^2 sampling on sums in double over blocks of kSeedBlock consecutive points (each block
    // summed in 8 lanes, then the lanes in a fixed tree, so independent blocks pipeline).
    const std::size_t blocks = (n_ + kSeedBlock - 1) / kSeedBlock;
    d2_.resize(blocks * kSeedBlock, 0.0f);  // zero padding: adds nothing to the last block
    std::vector<double> block_prefix(blocks);
    while (centres_.size() < K_) {
      const double total = block_sums(block_prefix);
      add_centre(pick_d2(block_prefix, total, uniforms[draw++]));
      update_d2();
    }
  }

  /// Up to `iterations` Lloyd iterations on the hard assignment (ties go to the lower index). The
  /// clusters' sums and counts are computed once from the first assignment; after that only the
  /// points whose label changed move their coordinates from one cluster's double sum to the
  /// other's (the centres are floats: the rounding of these updates does not reach them in
  /// practice; moments() sums afresh).
  void lloyd(int iterations) {
    std::vector<std::size_t> count(K_);
    assign();
    prev_ = label_;
    if (iterations > 0) {
      group();
      cluster_sums();
      for (std::size_t k = 0; k < K_; ++k) count[k] = first_[k + 1] - first_[k];
    }
    for (int it = 0; it < iterations; ++it) {
      for (std::size_t k = 0; k < K_; ++k)
        if (count[k] > 0) centres_[k] = (sums_[k] / static_cast<double>(count[k])).cast<float>();
      if (!assign()) break;
      for (std::size_t i = 0; i < n_; ++i) {
        const std::uint32_t from = prev_[i], to = label_[i];
        if (from == to) continue;
        const Eigen::Vector3d p(static_cast<double>(px_[i]), static_cast<double>(py_[i]), static_cast<double>(pz_[i]));
        sums_[from] -= p;
        sums_[to] += p;
        --count[from];
        ++count[to];
        prev_[i] = to;
      }
    }
  }

  /// The hard assignment's moments (scikit-learn's _estimate_gaussian_parameters before the
  /// division by nk): nk = nk_epsilon + the cluster's count, its mean (an empty cluster keeps its
  /// centre), the scatter about the mean and, when a cluster is empty, the window's covariance.
  rt::KMeansMoments moments(double nk_epsilon) {
    group();
    cluster_sums();
    rt::KMeansMoments m;
    m.nk.assign(K_, nk_epsilon);
    m.means.assign(K_, Eigen::Vector3d::Zero());
    m.scatter.assign(K_, Eigen::Matrix3d::Zero());
    for (std::size_t k = 0; k < K_; ++k) {
      for (std::size_t j = first_[k]; j < first_[k + 1]; ++j) m.nk[k] += 1.0;
      m.means[k] = m.nk[k] >= 1.0 ? (sums_[k] / m.nk[k]).eval() : centres_[k].cast<double>();
      const Eigen::Vector3d& mu = m.means[k];
      double cxx = 0.0, cxy = 0.0, cxz = 0.0, cyy = 0.0, cyz = 0.0, czz = 0.0;
      for (std::size_t j = first_[k]; j < first_[k + 1]; ++j) {
        const std::uint32_t i = member_[j];
        const double dx = static_cast<double>(px_[i]) - mu.x();
        const double dy = static_cast<double>(py_[i]) - mu.y();
        const double dz = static_cast<double>(pz_[i]) - mu.z();
        cxx += dx * dx;
        cxy += dx * dy;
        cxz += dx * dz;
        cyy += dy * dy;
        cyz += dy * dz;
        czz += dz * dz;
      }
      m.scatter[k] << cxx, cxy, cxz, cxy, cyy, cyz, cxz, cyz, czz;
    }
    m.any_empty = std::any_of(m.nk.begin(), m.nk.end(), [](double v) { return v < 1.0; });
    if (m.any_empty) m.window_covariance = window_covariance();
    return m;
  }

 private:
  static constexpr std::size_t kLanes = 8;
  static constexpr std::size_t kSeedBlock = 8 * kLanes;

  void add_centre(std::size_t i) { centres_.emplace_back(px_[i], py_[i], pz_[i]); }

  /// D^2 of every point to its nearest centre, after a centre was added.
  void update_d2() {
    const float cx = centres_.back().x(), cy = centres_.back().y(), cz = centres_.back().z();
    float* d = d2_.data();
    for (std::size_t i = 0; i < n_; ++i) {
      const float dx = px_[i] - cx, dy = py_[i] - cy, dz = pz_[i] - cz;
      d[i] = std::min(d[i], dx * dx + dy * dy + dz * dz);
    }
  }

  /// Running sums of D^2 at the end of each block; returns the total.
  double block_sums(std::vector<double>& block_prefix) const {
    double total = 0.0;
    for (std::size_t b = 0; b < block_prefix.size(); ++b) {
      const float* d = d2_.data() + b * kSeedBlock;
      double lane[kLanes] = {};
      for (std::size_t r = 0; r < kSeedBlock; r += kLanes)
        for (std::size_t l = 0; l < kLanes; ++l) lane[l] += static_cast<double>(d[r + l]);
      total += ((lane[0] + lane[1]) + (lane[2] + lane[3])) + ((lane[4] + lane[5]) + (lane[6] + lane[7]));
      block_prefix[b] = total;
    }
    return total;
  }

  /// The D^2-weighted pick for the uniform u: in the first block whose running sum exceeds
  /// u * total, the point where the running sum (from the blocks before) rises above it; if
  /// rounding leaves it short, the block's last point with D^2 > 0.
  std::size_t pick_d2(const std::vector<double>& block_prefix, double total, double u) const {
    if (!(total > 0.0)) return uniform_index(u, n_);  // all remaining points coincide with a centre
    const double target = u * total;
    auto it = std::upper_bound(block_prefix.begin(), block_prefix.end(), target);
    // u * total rounded up to total: the last block that adds mass.
    if (it == block_prefix.end()) it = std::lower_bound(block_prefix.begin(), block_prefix.end(), total);
    const auto b = static_cast<std::size_t>(it - block_prefix.begin());
    const std::size_t end = std::min(n_, (b + 1) * kSeedBlock);
    double running = b > 0 ? block_prefix[b - 1] : 0.0;
    std::size_t last_positive = n_;
    for (std::size_t i = b * kSeedBlock; i < end; ++i) {
      if (!(d2_[i] > 0.0f)) continue;
      last_positive = i;
      running += static_cast<double>(d2_[i]);
      if (running > target) break;
    }
    return last_positive < n_ ? last_positive : n_ - 1;
  }

  /// Labels every point with its nearest centre; true if any label changed from prev_.
  bool assign() {
    std::fill(best_.begin(), best_.end(), std::numeric_limits<float>::max());
    float* b = best_.data();
    std::uint32_t* l = label_.data();
    for (std::size_t k = 0; k < K_; ++k) {
      const float cx = centres_[k].x(), cy = centres_[k].y(), cz = centres_[k].z();
      const auto kk = static_cast<std::uint32_t>(k);
      for (std::size_t i = 0; i < n_; ++i) {
        const float dx = px_[i] - cx, dy = py_[i] - cy, dz = pz_[i] - cz;
        const float d = dx * dx + dy * dy + dz * dz;
        const bool closer = d < b[i];
        b[i] = closer ? d : b[i];
        l[i] = closer ? kk : l[i];
      }
    }
    return label_ != prev_;
  }

  /// The points of each cluster in point order (a stable counting sort by label), so the
  /// per-cluster sums run in registers in point order. Four consecutive quarters of the points are
  /// counted and scattered in lockstep, each with its own counters (consecutive points often share
  /// a label); quarter q's members of a cluster go after those of quarters < q.
  void group() {
    const std::size_t L = n_ / 4;  // quarter q: points [q L, (q + 1) L), the last also [4 L, n)
    std::size_t* h[4];
    for (std::size_t q = 0; q < 4; ++q) h[q] = cursor_.data() + q * K_;
    std::fill(cursor_.begin(), cursor_.end(), 0);
    for (std::size_t j = 0; j < L; ++j)
      for (std::size_t q = 0; q < 4; ++q) ++h[q][label_[q * L + j]];
    for (std::size_t i = 4 * L; i < n_; ++i) ++h[3][label_[i]];
    // Counts -> each quarter's first slot per cluster.
    first_[0] = 0;
    for (std::size_t k = 0; k < K_; ++k) {
      std::size_t next = first_[k];
      for (std::size_t q = 0; q < 4; ++q) {
        const std::size_t c = h[q][k];
        h[q][k] = next;
        next += c;
      }
      first_[k + 1] = next;
    }
    std::uint32_t* m = member_.data();
    for (std::size_t j = 0; j < L; ++j)
      for (std::size_t q = 0; q < 4; ++q) {
        const std::size_t i = q * L + j;
        m[h[q][label_[i]]++] = static_cast<std::uint32_t>(i);
      }
    for (std::size_t i = 4 * L; i < n_; ++i) m[h[3][label_[i]]++] = static_cast<std::uint32_t>(i);
  }

  /// sums_[k] = the sum of cluster k's points, added in point order (one pass per cluster). Four
  /// clusters of similar size run in lockstep: twelve independent chains of additions overlap.
  void cluster_sums() {
    for (std::size_t k = 0; k < K_; ++k) by_size_[k] = static_cast<std::uint32_t>(k);
    std::sort(by_size_.begin(), by_size_.end(), [&](std::uint32_t a, std::uint32_t b) {
      const std::size_t ca = first_[a + 1] - first_[a], cb = first_[b + 1] - first_[b];
      return ca != cb ? ca < cb : a < b;
    });
    auto tail = [&](std::size_t k, std::size_t from, double sx, double sy, double sz) {
      for (std::size_t j = first_[k] + from; j < first_[k + 1]; ++j) {
        const std::uint32_t i = member_[j];
        sx += static_cast<double>(px_[i]);
        sy += static_cast<double>(py_[i]);
        sz += static_cast<double>(pz_[i]);
      }
      sums_[k] = Eigen::Vector3d(sx, sy, sz);
    };
    std::size_t q = 0;
    for (; q + 4 <= K_; q += 4) {
      const std::uint32_t* m[4];
      for (std::size_t c = 0; c < 4; ++c) m[c] = member_.data() + first_[by_size_[q + c]];
      const std::size_t common = first_[by_size_[q] + 1] - first_[by_size_[q]];  // the smallest of the four
      double acc[4][3] = {};
      for (std::size_t j = 0; j < common; ++j)
        for (std::size_t c = 0; c < 4; ++c) {
          const std::uint32_t i = m[c][j];
          acc[c][0] += static_cast<double>(px_[i]);
          acc[c][1] += static_cast<double>(py_[i]);
          acc[c][2] += static_cast<double>(pz_[i]);
        }
      for (std::size_t c = 0; c < 4; ++c) tail(by_size_[q + c], common, acc[c][0], acc[c][1], acc[c][2]);
    }
    for (; q < K_; ++q) tail(by_size_[q], 0, 0.0, 0.0, 0.0);
  }

  /// The covariance of all the window's points (divided by n).
  Eigen::Matrix3d window_covariance() const {
    Eigen::Vector3d window_mean = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < n_; ++i) window_mean += Eigen::Vector3d(px_[i], py_[i], pz_[i]);
    window_mean /= static_cast<double>(n_);
    Eigen::Matrix3d window_cov = Eigen::Matrix3d::Zero();
    for (std::size_t i = 0; i < n_; ++i) {
      const Eigen::Vector3d d = Eigen::Vector3d(px_[i], py_[i], pz_[i]) - window_mean;
      window_cov += d * d.transpose();
    }
    window_cov /= static_cast<double>(n_);
    return window_cov;
  }

  std::size_t n_, K_;
  std::vector<float> px_, py_, pz_, d2_;
  std::vector<Eigen::Vector3f> centres_;
  std::vector<std::uint32_t> label_, prev_;
  std::vector<float> best_;
  std::vector<std::uint32_t> member_;
  std::vector<std::size_t> first_, cursor_;
  std::vector<Eigen::Vector3d> sums_;
  std::vector<std::uint32_t> by_size_;
};

}  // namespace

rt::KMeansMoments kmeans(const float* xyz, std::size_t n, std::size_t components, std::span<const double> uniforms,
                         int lloyd_iterations, double nk_epsilon) {
  KMeans k(xyz, n, components);
  k.seed(uniforms);
  k.lloyd(lloyd_iterations);
  return k.moments(nk_epsilon);
}

}  // namespace gmmx::fallback::GMMX_FALLBACK_ISA
