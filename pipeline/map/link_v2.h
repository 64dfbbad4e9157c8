#pragma once
// Link format v2's quantisation (link.h has the message layout and the public entry points): the
// integer codes of one component, their range limits, and the functions the encoder, the decoder
// and the tests share.

#include <array>
#include <cstdint>
#include <span>

#include <Eigen/Core>

#include "pipeline/gmm.h"
#include "pipeline/map/link.h"
#include "pipeline/map/link_detail.h"

namespace gmmx::link {

inline constexpr double kMinMeanStepM = 1e-6, kMaxMeanStepM = 10.0;
inline constexpr double kMinShapeStep = 1e-4, kMaxShapeStep = 1.0;
inline constexpr double kMaxRatioFloorM = 10.0;
inline constexpr int kMinWeightBits = 4, kMaxWeightBits = 24;
/// Bytes of a v2 keyframe message besides the component stream, at most (varints at their longest
/// are 10 + 3 bytes a mixture; typically 134 in all).
inline constexpr std::size_t kV2FixedBytes = kHeaderBytes + 8 + 8 + 60 + 2 * (17 + 10 + 3) + kCrcBytes;

namespace v2 {

/// Every code is below this in magnitude (the range coder's 2^39 limit with margin).
inline constexpr double kMaxCodeMagnitude = 1099511627776.0 / 4.0;  // 2^38
/// Largest |ln C_ii| decoded: standard deviations in [1e-9, 1e9] m.
inline constexpr double kMaxLogSd = 20.8;
/// Largest |C_ij / C'_ii| decoded (keeps every covariance entry finite in float32).
inline constexpr double kMaxRatio = 1e6;

/// The steps in use (the header's f32 values, widened).
struct Steps {
  double mean_m = 0.02;
  double log_sd = 0.05;
  double ratio = 0.05;
  int weight_bits = 12;
  double ratio_floor_m = 0.0;
  static Steps of(const Quantisation& q);
};

/// The integer fields of one component.
struct ComponentCodes {
  std::array<std::int64_t, 3> mean{};    ///< (mean - origin) / mean_m, rounded
  std::array<std::int64_t, 3> log_sd{};  ///< ln C_00, ln C_11, ln C_22 over log_sd, rounded
  std::array<std::int64_t, 3> ratio{};   ///< C_10 / C'_11, C_20 / C'_22, C_21 / C'_22 over ratio, rounded (C'_ii = max(C_ii, floor))
  std::int64_t weight_units = 0;         ///< weight * 2^weight_bits (cumulative rounding)
  std::uint64_t morton = 0;              ///< of the mean codes (21 bits an axis, biased by 2^20, clamped)
};

/// Lower Cholesky factor of the component's covariance in double (00, 10, 11, 20, 21, 22); false
/// unless it is positive definite.
bool cholesky(const GaussianComponent& c, std::array<double, 6>& L);
/// The fields in units of their steps, before rounding: mean x, y, z, ln C_00, ln C_11, ln C_22,
/// C_10 / C'_11, C_20 / C'_22, C_21 / C'_22 (C'_ii = max(C_ii, ratio_floor_m)). False for a covariance that is not SPD or a field beyond
/// kMaxCodeMagnitude steps.
bool scaled_fields(const GaussianComponent& c, const Eigen::Vector3d& origin, const Steps& steps, std::array<double, 9>& x);
/// Nearest codes of mean and covariance (not the weight): scaled_fields rounded.
bool quantise(const GaussianComponent& c, const Eigen::Vector3d& origin, const Steps& steps, ComponentCodes& out);
/// The component the codes stand for (Sigma = C C^T in double, then float32).
GaussianComponent dequantise(const ComponentCodes& codes, const Eigen::Vector3d& origin, const Steps& steps);
std::uint64_t morton(const ComponentCodes& codes);
/// The canonical order: Morton code, then mean and shape codes (not the weight: components with
/// equal codes are merged, so the order is strict).
bool canonical_less(const ComponentCodes& a, const ComponentCodes& b);

}  // namespace v2

namespace detail {
/// The payload of a v2 keyframe message after its 12-byte header; `body` is the message without
/// its CRC. Fills `coding` when given.
Keyframe decode_keyframe_v2_body(Reader& r, std::span<const std::uint8_t> body, KeyframeCoding* coding);
}  // namespace detail

}  // namespace gmmx::link
