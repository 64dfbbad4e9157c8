// Windowed EM fitting (Section IV-A): k-means++ initialisation and the host side of EM (constants,
// M-step, convergence), run to convergence by the runtime's em_fit.
#include "pipeline/mapping/em_fit.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <tbb/parallel_for.h>

#include "pipeline/random.h"
#include "runtime/em_step.h"
#include "runtime/kmeans.h"

namespace gmmx::mapping {
namespace {

/// scikit-learn adds 10 machine epsilons to every component's responsibility sum (nk), so a
/// component that lost all its points keeps a finite mean and a positive weight.
constexpr double kNkEpsilon = 10.0 * std::numeric_limits<double>::epsilon();

/// Uniform double in [0, 1) from Philox4x32-10: key = seed, counter = (stream, draw).
double philox_uniform(std::uint64_t seed, std::uint64_t stream, std::uint64_t draw) {
  const auto r = random::philox(static_cast<std::uint32_t>(stream), static_cast<std::uint32_t>(stream >> 32),
                                static_cast<std::uint32_t>(draw), static_cast<std::uint32_t>(draw >> 32), seed);
  return random::uniform53(r[0], r[1]);
}

/// (double)(float)x, the float through a volatile: GCC's SLP vectoriser may fold
/// float_extend(float_truncate(x)) of a 2-lane vector back to x, which would leave window centres
/// unrounded and break the float/double consistency the M-step relies on.
double round_to_float(double x) {
  volatile float f = static_cast<float>(x);
  return static_cast<double>(f);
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
  // One Philox draw per centre (counter = (stream, draw)), then the runtime's k-means steps.
  std::vector<double> uniforms(static_cast<std::size_t>(components));
  for (std::size_t d = 0; d < uniforms.size(); ++d) uniforms[d] = philox_uniform(config.seed, stream, d);
  const rt::KMeansMoments m =
      rt::kmeans(points.data(), n, uniforms.size(), uniforms, config.kmeans_iter, kNkEpsilon);
  // Weights, means and covariances as scikit-learn's _estimate_gaussian_parameters (reg_covar on
  // the diagonal); an empty cluster gets the window's covariance.
  const double floor = std::max(config.reg_covar, 1e-12);
  Eigen::Matrix3d window_cov = m.window_covariance;
  if (m.any_empty) {
    window_cov.diagonal().array() += config.reg_covar;
    make_spd(window_cov, floor);
  }
  double nk_sum = 0.0;
  for (double v : m.nk) nk_sum += v;
  WindowGmm g;
  g.means = m.means;
  g.covariances.resize(uniforms.size());
  g.weights.resize(uniforms.size());
  for (std::size_t k = 0; k < uniforms.size(); ++k) {
    if (m.nk[k] >= 1.0) {
      g.covariances[k] = m.scatter[k] / m.nk[k];
      g.covariances[k].diagonal().array() += config.reg_covar;
    } else {
      g.covariances[k] = window_cov;
    }
    make_spd(g.covariances[k], floor);
    g.weights[k] = m.nk[k] / nk_sum;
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

namespace {

void validate_fit(const WindowedPoints& windows, const EmConfig& config, const std::vector<WindowGmm>* init) {
  config.validate();
  const std::size_t W = windows.windows();
  if (windows.offsets.empty() || windows.offsets.front() != 0 ||
      windows.offsets.back() != static_cast<std::size_t>(windows.points.cols()))
    throw std::invalid_argument("fit_windows: window offsets must start at 0 and end at the point count");
  for (std::size_t w = 0; w < W; ++w)
    if (windows.offsets[w + 1] < windows.offsets[w]) throw std::invalid_argument("fit_windows: offsets decrease");
  if (init && init->size() != W) throw std::invalid_argument("fit_windows: init must hold one GMM per window");
}

/// The kernel batch of a fit: SoA points, one window per input window with its component range,
/// centred on the float mean of its points; centre[w] is that centre in double. A window holds its
/// EM points (fitted_points: all of them, or an evenly spread subset of a dense window); support[w]
/// is the window's full point count.
struct PackedWindows {
  rt::EmBatch batch;
  std::vector<Eigen::Vector3d> centre;
  std::vector<std::size_t> support;
  std::uint32_t components = 0;  ///< over all windows
};

/// Points EM fits of a window of n points and k components: all, or per_component * k of them
/// (per_component 0: no limit).
std::size_t fitted_points(std::size_t n, std::size_t k, std::size_t per_component) {
  return per_component > 0 ? std::min(n, per_component * std::max<std::size_t>(k, 1)) : n;
}

/// Window layout: point ranges (the fitted points, back to back) and component ranges
/// (min(components, fitted points) or the init's size).
void lay_out(const WindowedPoints& windows, int components, const std::vector<WindowGmm>* init,
             std::size_t max_points_per_component, PackedWindows& p) {
  const std::size_t W = windows.windows();
  p.batch.windows.resize(W);
  p.support.resize(W);
  std::size_t offset = 0;
  for (std::size_t w = 0; w < W; ++w) {
    p.support[w] = windows.offsets[w + 1] - windows.offsets[w];
    const auto k_wanted = static_cast<std::size_t>(init ? (*init)[w].size() : static_cast<std::size_t>(std::max(components, 0)));
    const std::size_t n = fitted_points(p.support[w], k_wanted, max_points_per_component);
    auto& bw = p.batch.windows[w];
    bw.point_offset = static_cast<std::uint32_t>(offset);
    bw.point_count = static_cast<std::uint32_t>(n);
    offset += n;
    const int K = init ? static_cast<int>((*init)[w].size()) : components_for(n, components);
    if (n > 0 && K < 1) throw std::invalid_argument("fit_windows: init of window " + std::to_string(w) + " is empty");
    bw.component_count = n > 0 ? static_cast<std::uint32_t>(K) : 0;
    bw.component_offset = p.components;
    p.components += bw.component_count;
  }
}

/// Window w's SoA copy, finiteness and centre, fixed by the window's points alone (so the same for
/// any thread count). A window of n points fitted on m < n copies its points floor(i n / m),
/// i = 0..m-1: evenly spread over the window's azimuth-ordered points (so over its beams and
/// azimuths). False if a coordinate of a copied point is not finite.
bool load_window(const WindowedPoints& windows, std::size_t w, PackedWindows& p) {
  auto& bw = p.batch.windows[w];
  const float* src = windows.points.data() + 3 * windows.offsets[w];
  const std::size_t support = p.support[w];
  // The SoA copy with a finiteness flag (no early exit: branch-free), then each coordinate's sum in
  // four interleaved double accumulators (independent chains of additions), (a0 + a1) + (a2 + a3).
  float* bx = p.batch.x.data() + bw.point_offset;
  float* by = p.batch.y.data() + bw.point_offset;
  float* bz = p.batch.z.data() + bw.point_offset;
  bool ok = true;
  for (std::uint32_t i = 0; i < bw.point_count; ++i) {
    const std::size_t j =
        bw.point_count == support ? i : static_cast<std::size_t>(std::uint64_t{i} * support / bw.point_count);
    const float x = src[3 * j], y = src[3 * j + 1], z = src[3 * j + 2];
    ok &= std::isfinite(x) & std::isfinite(y) & std::isfinite(z);
    bx[i] = x;
    by[i] = y;
    bz[i] = z;
  }
  if (bw.point_count != support)  // the points left out must be finite too (fit_windows' contract)
    for (std::size_t j = 0; j < 3 * support; ++j) ok &= std::isfinite(src[j]);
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
  if (bw.point_count == 0 || !ok) return ok;
  const auto n = static_cast<double>(bw.point_count);
  // The exact float centre the kernel subtracts, also in double (see round_to_float).
  p.centre[w] = Eigen::Vector3d(round_to_float(sx / n), round_to_float(sy / n), round_to_float(sz / n));
  bw.centre[0] = static_cast<float>(p.centre[w].x());
  bw.centre[1] = static_cast<float>(p.centre[w].y());
  bw.centre[2] = static_cast<float>(p.centre[w].z());
  return true;
}

PackedWindows pack(rt::Runtime& runtime, const WindowedPoints& windows, int components, const EmConfig& config,
                   const std::vector<WindowGmm>* init) {
  PackedWindows p;
  const std::size_t W = windows.windows();
  p.centre.assign(W, Eigen::Vector3d::Zero());
  lay_out(windows, components, init, config.max_points_per_component, p);
  const std::size_t N = W > 0 ? std::size_t{p.batch.windows.back().point_offset} + p.batch.windows.back().point_count : 0;
  p.batch.x.resize(N);
  p.batch.y.resize(N);
  p.batch.z.resize(N);
  std::vector<std::uint8_t> finite(W, 1);
  runtime.threads().run([&] { tbb::parallel_for(std::size_t{0}, W, [&](std::size_t w) { finite[w] = load_window(windows, w, p); }); });
  if (std::find(finite.begin(), finite.end(), 0) != finite.end())
    throw std::invalid_argument("fit_windows: non-finite point coordinates");
  return p;
}

/// The host side of every window's EM (rt::EmWindowSteps): seeding, kernel constants, M-step and
/// the convergence test. Parameters are window-local (relative to the centre).
class WindowEm {
 public:
  WindowEm(const PackedWindows& packed, const EmConfig& config, const std::vector<WindowGmm>* init,
           bool fixed_iterations)
      : packed_(packed), batch_(packed.batch), config_(config), init_(init),
        fixed_iterations_(fixed_iterations), params_(batch_.windows.size()), fits_(batch_.windows.size()),
        prev_ll_(batch_.windows.size(), -std::numeric_limits<double>::infinity()),
        constants_(std::size_t{packed.components} * GMMX_EM_CONST_STRIDE, 0.0f), mean_f_(packed.components),
        floor_(std::max(config.reg_covar, 1e-12)), factor_(packed.components), factored_(batch_.windows.size(), 0) {
    for (std::size_t w = 0; w < fits_.size(); ++w) fits_[w].points = packed.support[w];
  }

  std::span<const float> constants() const { return constants_; }

  /// Initial parameters of window w: the given init or k-means++ on its centred points.
  void initialise(std::uint32_t w) {
    const auto& bw = batch_.windows[w];
    if (bw.point_count == 0) return;
    const Eigen::Vector3d& centre = packed_.centre[w];
    if (init_) {
      params_[w] = (*init_)[w];
      for (auto& m : params_[w].means) m -= centre;
    } else {
      Points local(3, bw.point_count);
      for (std::uint32_t i = 0; i < bw.point_count; ++i)
        local.col(i) = (Eigen::Vector3d(batch_.x[bw.point_offset + i], batch_.y[bw.point_offset + i],
                                        batch_.z[bw.point_offset + i]) -
                        centre)
                           .cast<float>();
      params_[w] = initialise_kmeanspp(local, static_cast<int>(bw.component_count), config_, w);
    }
    fits_[w].initial = params_[w];
    for (auto& m : fits_[w].initial.means) m += centre;
  }

  /// Window w's kernel constants from its parameters, in double (Cholesky of Sigma, U = L^-T),
  /// reusing the factors the M-step made; and the float means the kernel will use.
  void prepare(std::uint32_t w) {
    const auto& bw = batch_.windows[w];
    float* c = constants_.data() + std::size_t{bw.component_offset} * GMMX_EM_CONST_STRIDE;
    if (factored_[w]) {
      const WindowGmm& g = params_[w];
      for (std::uint32_t k = 0; k < bw.component_count; ++k)
        constants_from_factor(factor_[bw.component_offset + k], g.means[k], g.weights[k], c + k * GMMX_EM_CONST_STRIDE);
    } else {
      em_constants(params_[w], floor_, c);
    }
    for (std::uint32_t k = 0; k < bw.component_count; ++k) {
      const Eigen::Vector3d& m = params_[w].means[k];
      mean_f_[bw.component_offset + k] = Eigen::Vector3d(round_to_float(m.x()), round_to_float(m.y()), round_to_float(m.z()));
    }
  }

  /// M-step of window w, Eqs. (2)-(4) about the float means the kernel used, and scikit-learn's
  /// convergence test after iteration it. Returns whether the window keeps running.
  bool m_step(std::uint32_t w, int it, const rt::EmStatistics& stats) {
    const auto& bw = batch_.windows[w];
    WindowGmm& g = params_[w];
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
      g.means[k] = mean_f_[bw.component_offset + k] * (s0 / nk) + delta;                // Eq. (2)
      Eigen::Matrix3d cov = s2 / nk - (2.0 - s0 / nk) * (delta * delta.transpose());     // Eq. (3)
      cov.diagonal().array() += config_.reg_covar;
      factor_[bw.component_offset + k] = spd_cholesky_factor(cov, floor_);
      g.covariances[k] = cov;
      g.weights[k] = nk;                                                                 // Eq. (4)
      nk_sum += nk;
    }
    for (auto& wk : g.weights) wk /= nk_sum;
    factored_[w] = 1;
    fits_[w].iterations = it;
    fits_[w].mean_log_likelihood = mean_ll;
    const double change = mean_ll - prev_ll_[w];
    prev_ll_[w] = mean_ll;
    if (!fixed_iterations_ && std::abs(change) < config_.tol) {
      fits_[w].converged = true;
      return false;
    }
    return true;
  }

  /// Window w's result when the whole loop ran on the device (rt::EmDeviceLoop): its last M-step's
  /// parameters, iterations and convergence, as m_step leaves them.
  void finish(std::uint32_t w, const rt::EmWindowResult& r) {
    WindowGmm& g = params_[w];
    for (std::size_t k = 0; k < g.size(); ++k) {
      const double* p = r.parameters.data() + k * GMMX_EM_PARAM_STRIDE;
      g.weights[k] = p[0];
      g.means[k] = Eigen::Vector3d(p[1], p[2], p[3]);
      g.covariances[k] << p[4], p[5], p[6], p[5], p[7], p[8], p[6], p[8], p[9];
    }
    fits_[w].iterations = r.iterations;
    fits_[w].converged = r.converged;
    fits_[w].mean_log_likelihood = r.mean_log_likelihood;
  }

  /// The fits, parameters back in the points' frame.
  std::vector<WindowFit> take_fits() {
    for (std::size_t w = 0; w < fits_.size(); ++w) {
      fits_[w].gmm = std::move(params_[w]);
      for (auto& m : fits_[w].gmm.means) m += packed_.centre[w];
    }
    return std::move(fits_);
  }

 private:
  const PackedWindows& packed_;
  const rt::EmBatch& batch_;
  const EmConfig& config_;
  const std::vector<WindowGmm>* init_;
  bool fixed_iterations_;
  std::vector<WindowGmm> params_;
  std::vector<WindowFit> fits_;
  std::vector<double> prev_ll_;
  std::vector<float> constants_;
  std::vector<Eigen::Vector3d> mean_f_;  ///< the float means the kernel used (kernels/em_step.h)
  double floor_;
  std::vector<Eigen::Matrix3d> factor_;  ///< Cholesky factors of the covariances the M-step made
  std::vector<std::uint8_t> factored_;
};

}  // namespace

std::vector<WindowFit> fit_windows(rt::Runtime& runtime, const WindowedPoints& windows, int components,
                                   const EmConfig& config, const std::vector<WindowGmm>* init, bool fixed_iterations) {
  validate_fit(windows, config, init);
  const PackedWindows packed = pack(runtime, windows, components, config, init);
  WindowEm em(packed, config, init, fixed_iterations);
  std::vector<std::uint32_t> active;
  for (std::size_t w = 0; w < packed.batch.windows.size(); ++w)
    if (packed.batch.windows[w].point_count > 0) active.push_back(static_cast<std::uint32_t>(w));
  const rt::EmWindowSteps steps{[&](std::uint32_t w) { em.initialise(w); }, [&](std::uint32_t w) { em.prepare(w); },
                                [&](std::uint32_t w, int it, const rt::EmStatistics& s) { return em.m_step(w, it, s); }};
  const rt::EmDeviceLoop device{{config.reg_covar, config.tol, fixed_iterations},
                                [&](std::uint32_t w, const rt::EmWindowResult& r) { em.finish(w, r); }};
  rt::em_fit(runtime, packed.batch, active, config.max_iter, em.constants(), steps, &device);
  return em.take_fits();
}

}  // namespace gmmx::mapping
