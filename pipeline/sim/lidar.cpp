#include "pipeline/sim/lidar.h"

#include "pipeline/field_check.h"
#include "pipeline/io/input_limits.h"
#include "pipeline/random.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

namespace gmmx::sim {

void LidarConfig::validate(const std::string& path) const {
  const FieldCheck f(path);
  f.integer("beams", beams, 1, 4096);
  f.integer("azimuth_samples", azimuth_samples, 1, 1 << 20);
  // A scan holds at most input_limits().max_points points (the readers' limit), and rays() is an int.
  const auto rays = static_cast<std::uint64_t>(beams) * static_cast<std::uint64_t>(azimuth_samples);
  if (rays > io::input_limits().max_points)
    f.fail("azimuth_samples", std::to_string(beams) + " beams x " + std::to_string(azimuth_samples) +
                                  " azimuth samples = " + std::to_string(rays) +
                                  " rays a scan, more than the input limit max_points = " +
                                  std::to_string(io::input_limits().max_points));
  f.in("elevation_min_deg", elevation_min_deg, -90.0, 90.0);
  f.in("elevation_max_deg", elevation_max_deg, {"elevation_min_deg", elevation_min_deg}, 90.0);
  if (beams > 1 && elevation_max_deg == elevation_min_deg)
    f.fail("elevation_max_deg", "must exceed elevation_min_deg with several beams (a non-zero vertical field of view)");
  f.positive("rate_hz", rate_hz);
  f.positive("max_range_m", max_range_m);
  f.in("min_range_m", min_range_m, 0.0, {"max_range_m", max_range_m}, "[)");
  // Noise beyond the range itself is meaningless and lets ranges overflow to infinity.
  f.in("range_noise_std_m", range_noise_std_m, 0.0, {"max_range_m", max_range_m});
  // seed: every value is valid.
}

Lidar::Lidar(const LidarConfig& config) : config_(config) {
  config_.validate();
  const int nb = config_.beams, na = config_.azimuth_samples;
  dirs_S_.resize(3, static_cast<Eigen::Index>(nb) * na);
  for (int a = 0; a < na; ++a) {
    const double az = 2.0 * M_PI * a / na;
    for (int b = 0; b < nb; ++b) {
      const double el_deg = nb == 1 ? 0.5 * (config_.elevation_min_deg + config_.elevation_max_deg)
                                    : config_.elevation_min_deg +
                                          (config_.elevation_max_deg - config_.elevation_min_deg) * b / (nb - 1);
      const double el = el_deg * M_PI / 180.0;
      dirs_S_.col(static_cast<Eigen::Index>(a) * nb + b) =
          Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)).cast<float>();
    }
  }
  constexpr int kTile = 16;
  trace_order_.reserve(dirs_S_.cols());
  for (int a0 = 0; a0 < na; a0 += kTile)
    for (int b = 0; b < nb; ++b)
      for (int a = a0; a < std::min(na, a0 + kTile); ++a) trace_order_.push_back(static_cast<std::uint32_t>(a * nb + b));
}

namespace {
/// Two independent N(0, 1) draws for ray pair `pair` of frame `sequence`: Philox4x32-10 keyed by the
/// seed, counter (pair, sequence, "LIDR"), Box-Muller (u1 in (0, 1], u2 in [0, 1)).
std::array<float, 2> normal_pair(std::uint64_t seed, std::uint64_t sequence, std::uint32_t pair) {
  const auto r = random::philox(pair, static_cast<std::uint32_t>(sequence), static_cast<std::uint32_t>(sequence >> 32),
                                0x4c494452u /* "LIDR" */, seed);
  return random::box_muller(static_cast<float>(random::uniform32_nonzero(r[0])), static_cast<float>(random::uniform32(r[1])));
}
}  // namespace

float Lidar::noise(std::uint64_t sequence, std::uint32_t ray) const {
  if (config_.range_noise_std_m == 0.0f) return 0.0f;
  return normal_pair(config_.seed, sequence, ray / 2)[ray & 1u] * config_.range_noise_std_m;
}

void Lidar::true_ranges(const RayCaster& caster, const Pose& T_W_S, float* out, const rt::ThreadBudget* budget) const {
  const Eigen::Matrix3f R_WS = T_W_S.linear().cast<float>();
  const Eigen::Vector3f origin_W = T_W_S.translation().cast<float>();
  const Eigen::Matrix3Xf dirs_W = R_WS * dirs_S_;
  caster.intersect(origin_W, dirs_W, 0.0f, config_.max_range_m, out, budget, config_.trace_mode, trace_order_.data());
}

Frame Lidar::scan(const RayCaster& caster, const Pose& T_W_S, double t_s, std::uint64_t sequence,
                  const rt::ThreadBudget* budget) const {
  if (!T_W_S.matrix().allFinite()) throw std::invalid_argument("Lidar::scan: pose is not finite");
  const std::size_t n = static_cast<std::size_t>(dirs_S_.cols());
  std::vector<float> r(n);
  true_ranges(caster, T_W_S, r.data(), budget);
  // Blind zone (true range < min_range_m: marked -1, discarded) and range noise, in parallel (each
  // ray's draw depends only on (seed, sequence, ray)).
  constexpr float kDiscard = -1.0f;
  auto add_noise = [&](std::size_t b, std::size_t e) {
    // Rays 2j and 2j + 1 share one Philox draw (the two Box-Muller outputs), as noise() does.
    std::uint32_t cached = ~0u;
    std::array<float, 2> z{};
    const float sigma = config_.range_noise_std_m;
    for (std::size_t i = b; i < e; ++i) {
      if (r[i] == RayCaster::kNoHit) continue;
      if (r[i] < config_.min_range_m) {
        r[i] = kDiscard;
        continue;
      }
      if (sigma == 0.0f) continue;
      const auto pair = static_cast<std::uint32_t>(i / 2);
      if (pair != cached) {
        z = normal_pair(config_.seed, sequence, pair);
        cached = pair;
      }
      r[i] = std::max(0.0f, r[i] + sigma * z[i & 1u]);
    }
  };
  {
    if (budget && budget->threads() > 1) {
      budget->run([&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 2048),
                          [&](const tbb::blocked_range<std::size_t>& br) { add_noise(br.begin(), br.end()); });
      });
    } else {
      add_noise(0, n);
    }
  }
  std::size_t hits = 0, misses = 0;
  for (float v : r) {
    if (v == RayCaster::kNoHit) ++misses;
    else if (v != kDiscard) ++hits;
  }
  Frame f;
  f.t = t_s;
  f.T_W_S = T_W_S;
  f.sequence = sequence;
  f.points.resize(3, static_cast<Eigen::Index>(hits));
  f.no_return_dirs.resize(3, static_cast<Eigen::Index>(misses));
  Eigen::Index h = 0, m = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const auto col = static_cast<Eigen::Index>(i);
    if (r[i] == RayCaster::kNoHit) {
      f.no_return_dirs.col(m++) = dirs_S_.col(col);
    } else if (r[i] != kDiscard) {
      f.points.col(h++) = dirs_S_.col(col) * r[i];
    }
  }
  return f;
}

}  // namespace gmmx::sim
