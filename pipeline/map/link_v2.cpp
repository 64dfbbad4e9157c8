// Link format v2 keyframe messages (layout in link.h and docs/map.md): quantisation, canonical
// order and the range-coded component stream.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <numeric>
#include <optional>
#include <stdexcept>
#include <string>
#include <tuple>

#include "pipeline/field_check.h"
#include "pipeline/io/input_limits.h"
#include "pipeline/map/link.h"
#include "pipeline/map/link_detail.h"
#include "pipeline/map/link_v2.h"
#include "pipeline/map/range_coder.h"

namespace gmmx::link {

using namespace detail;

void Quantisation::validate(const std::string& path) const {
  const FieldCheck f(path);
  f.in("mean_step_m", mean_step_m, kMinMeanStepM, kMaxMeanStepM);
  f.in("log_sd_step", log_sd_step, kMinShapeStep, kMaxShapeStep);
  f.in("ratio_step", ratio_step, kMinShapeStep, kMaxShapeStep);
  f.in("ratio_floor_m", ratio_floor_m, 0.0, kMaxRatioFloorM);
  f.integer("weight_bits", weight_bits, kMinWeightBits, kMaxWeightBits);
}

void KeyframeCoding::validate(const std::string& path) const {
  const FieldCheck f(path);
  occupied.validate(f.key("occupied"));
  free.validate(f.key("free"));
}

namespace v2 {

namespace {

/// x rounded to float32 and widened again. Through a volatile: GCC 12.2's SLP vectoriser drops the
/// round trip (double)(float) of two adjacent struct fields at -O2 (checked with Debian's 12.2.0).
double f32_rounded(double x) {
  volatile float f = static_cast<float>(x);
  return static_cast<double>(f);
}

}  // namespace

Steps Steps::of(const Quantisation& q) {
  // The encoder quantises with the f32 values the header carries, so the decoder's steps are the same.
  return {f32_rounded(q.mean_step_m), f32_rounded(q.log_sd_step), f32_rounded(q.ratio_step), q.weight_bits,
          f32_rounded(q.ratio_floor_m)};
}

bool cholesky(const GaussianComponent& c, std::array<double, 6>& L) {
  const double a = c.cov[0], b = c.cov[1], d = c.cov[2], e = c.cov[3], f = c.cov[4], g = c.cov[5];
  if (!(a > 0.0)) return false;
  const double l00 = std::sqrt(a);
  const double l10 = b / l00, l20 = d / l00;
  const double s11 = e - l10 * l10;
  if (!(s11 > 0.0)) return false;
  const double l11 = std::sqrt(s11);
  const double l21 = (f - l20 * l10) / l11;
  const double s22 = g - l20 * l20 - l21 * l21;
  if (!(s22 > 0.0)) return false;
  L = {l00, l10, l11, l20, l21, std::sqrt(s22)};  // row-major lower triangle: 00, 10, 11, 20, 21, 22
  return std::isfinite(L[0]) && std::isfinite(L[1]) && std::isfinite(L[2]) && std::isfinite(L[3]) && std::isfinite(L[4]) &&
         std::isfinite(L[5]);
}

namespace {

std::uint64_t spread_bits(std::uint64_t v) {  // 21 bits -> every third bit of 63
  v &= 0x1FFFFFu;
  v = (v | (v << 32)) & 0x1F00000000FFFFull;
  v = (v | (v << 16)) & 0x1F0000FF0000FFull;
  v = (v | (v << 8)) & 0x100F00F00F00F00Full;
  v = (v | (v << 4)) & 0x10C30C30C30C30C3ull;
  v = (v | (v << 2)) & 0x1249249249249249ull;
  return v;
}

}  // namespace

bool scaled_fields(const GaussianComponent& c, const Eigen::Vector3d& origin, const Steps& s, std::array<double, 9>& x) {
  for (int a = 0; a < 3; ++a) x[static_cast<std::size_t>(a)] = (static_cast<double>(c.mean[a]) - origin[a]) / s.mean_m;
  std::array<double, 6> L{};
  if (!cholesky(c, L)) return false;
  x[3] = std::log(L[0]) / s.log_sd;
  x[4] = std::log(L[2]) / s.log_sd;
  x[5] = std::log(L[5]) / s.log_sd;
  const double d11 = std::max(L[2], s.ratio_floor_m), d22 = std::max(L[5], s.ratio_floor_m);
  x[6] = L[1] / d11 / s.ratio;  // C10 / C'11
  x[7] = L[3] / d22 / s.ratio;  // C20 / C'22
  x[8] = L[4] / d22 / s.ratio;  // C21 / C'22
  for (double v : x)
    if (!(std::abs(v) < kMaxCodeMagnitude)) return false;
  return true;
}

bool quantise(const GaussianComponent& c, const Eigen::Vector3d& origin, const Steps& s, ComponentCodes& out) {
  std::array<double, 9> x{};
  if (!scaled_fields(c, origin, s, x)) return false;
  for (std::size_t i = 0; i < 3; ++i) {
    out.mean[i] = std::llround(x[i]);
    out.log_sd[i] = std::llround(x[3 + i]);
    out.ratio[i] = std::llround(x[6 + i]);
  }
  return true;
}

GaussianComponent dequantise(const ComponentCodes& k, const Eigen::Vector3d& origin, const Steps& s) {
  GaussianComponent c{};
  for (int a = 0; a < 3; ++a)
    c.mean[a] = static_cast<float>(origin[a] + static_cast<double>(k.mean[static_cast<std::size_t>(a)]) * s.mean_m);
  const double c00 = std::exp(static_cast<double>(k.log_sd[0]) * s.log_sd);
  const double c11 = std::exp(static_cast<double>(k.log_sd[1]) * s.log_sd);
  const double c22 = std::exp(static_cast<double>(k.log_sd[2]) * s.log_sd);
  const double d11 = std::max(c11, s.ratio_floor_m), d22 = std::max(c22, s.ratio_floor_m);
  const double c10 = static_cast<double>(k.ratio[0]) * s.ratio * d11;
  const double c20 = static_cast<double>(k.ratio[1]) * s.ratio * d22;
  const double c21 = static_cast<double>(k.ratio[2]) * s.ratio * d22;
  // Sigma = C C^T with C = [[c00, 0, 0], [c10, c11, 0], [c20, c21, c22]].
  c.cov[0] = static_cast<float>(c00 * c00);
  c.cov[1] = static_cast<float>(c10 * c00);
  c.cov[2] = static_cast<float>(c20 * c00);
  c.cov[3] = static_cast<float>(c10 * c10 + c11 * c11);
  c.cov[4] = static_cast<float>(c20 * c10 + c21 * c11);
  c.cov[5] = static_cast<float>(c20 * c20 + c21 * c21 + c22 * c22);
  c.weight = static_cast<float>(static_cast<double>(k.weight_units) / static_cast<double>(std::uint64_t{1} << s.weight_bits));
  return c;
}

std::uint64_t morton(const ComponentCodes& k) {
  std::uint64_t m = 0;
  for (int a = 0; a < 3; ++a) {
    const std::int64_t biased = std::clamp<std::int64_t>(k.mean[static_cast<std::size_t>(a)] + (1 << 20), 0, (1 << 21) - 1);
    m |= spread_bits(static_cast<std::uint64_t>(biased)) << a;
  }
  return m;
}

bool canonical_less(const ComponentCodes& a, const ComponentCodes& b) {
  const auto key = [](const ComponentCodes& k) { return std::tie(k.morton, k.mean, k.log_sd, k.ratio); };
  return key(a) < key(b);
}

}  // namespace v2

namespace {

using v2::ComponentCodes;
using v2::Steps;

/// Fields of the component stream, each with its own adaptive model.
struct GmmModels {
  std::array<rc::IntModel, 3> mean;    ///< delta to the previous component's mean code, per axis
  std::array<rc::IntModel, 3> log_sd;  ///< delta to the previous component's ln C_ii code
  std::array<rc::IntModel, 3> ratio;   ///< C_ij / C_ii codes
  rc::IntModel weight;                 ///< weight units (the last one is implied)
};

/// Most rounds of the fixpoint search of quantise_for_link.
constexpr int kMaxFixpointRounds = 16;

/// The codes of a component such that decoding them and quantising again gives the same codes and
/// the decoded covariance is SPD in float32 (what the decoder checks). Starts from the nearest codes;
/// a decoded covariance that is not SPD in float32 (condition numbers near 1e7) gets its last
/// conditional standard deviation raised by one step. This file is compiled without floating-point
/// contraction (CMakeLists.txt), so the decoder computes bit for bit what this search saw and
/// re-encoding a decoded message reproduces its codes. Without a fixpoint (condition numbers above
/// about 1e5) the last codes that decode to a valid component are taken. Throws
/// LinkError(InvalidContent) if there are none.
ComponentCodes quantise_for_link(const GaussianComponent& c, const Eigen::Vector3d& origin, const Steps& s,
                                 const std::string& what) {
  ComponentCodes k;
  if (!v2::quantise(c, origin, s, k))
    fail(LinkError::Code::InvalidContent, what + ": a field is outside the range v2 codes (2^38 steps)");
  std::optional<ComponentCodes> valid;
  for (int round = 0; round < kMaxFixpointRounds; ++round) {
    const GaussianComponent d = v2::dequantise(k, origin, s);
    for (float m : d.mean)
      if (!io::is_coordinate(m)) fail(LinkError::Code::InvalidContent, what + ": mean is beyond the coordinate limit");
    ComponentCodes again;
    if (!component_problem(d).empty() || !v2::quantise(d, origin, s, again)) {
      ++k.log_sd[2];
      continue;
    }
    valid = k;
    if (again.mean == k.mean && again.log_sd == k.log_sd && again.ratio == k.ratio) return k;
    // A code that the float32 covariance cannot hold (a thin, tilted component) can flip between two
    // neighbours: raising the thin standard deviation by a step improves the conditioning.
    if (round > 0) ++again.log_sd[2];
    k = again;
  }
  // Condition numbers above about 1e5: float32 cannot hold the covariance to a step; the codes
  // decode to a valid component, a re-encoding may move one of them by a step.
  if (valid) return *valid;
  fail(LinkError::Code::InvalidContent, what + ": no quantised covariance that is SPD in float32");
}

/// Largest deviation of R^T R from I (Frobenius) of a decoded v2 rotation: float32 rounding of an
/// orthonormal matrix leaves about 1e-7.
constexpr double kRotationTolerance = 1e-5;

/// v2 pose: f64 translation, then the rotation matrix as 9 f32, row-major (60 bytes). A matrix and not
/// a quaternion: a decoded matrix re-encodes to the same bytes, a quaternion -> matrix -> quaternion
/// round trip does not in general.
void write_pose_v2(Writer& w, const Pose& T) {
  const Eigen::Matrix3d R = T.linear();
  const Eigen::Vector3d t = T.translation();
  if (!R.allFinite() || !t.allFinite()) fail(LinkError::Code::InvalidContent, "keyframe pose is not finite");
  check_translation(t, "keyframe pose");
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > 1e-6 || R.determinant() <= 0.0)
    fail(LinkError::Code::InvalidContent, "keyframe pose is not a rigid transform");
  for (int a = 0; a < 3; ++a) w.f64(t[a]);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) w.f32(static_cast<float>(R(r, c)));
}

Pose read_pose_v2(Reader& r) {
  Eigen::Vector3d t;
  for (int a = 0; a < 3; ++a) t[a] = r.f64();
  Eigen::Matrix3d R;
  for (int i = 0; i < 3; ++i)
    for (int c = 0; c < 3; ++c) R(i, c) = static_cast<double>(r.f32());
  if (!t.allFinite() || !R.allFinite()) fail(LinkError::Code::InvalidContent, "pose is not finite");
  check_translation(t, "pose");
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > kRotationTolerance || R.determinant() <= 0.0)
    fail(LinkError::Code::InvalidContent, "pose rotation is not orthonormal");
  Pose T = Pose::Identity();
  T.linear() = R;
  T.translation() = t;
  return T;
}

void put_u8(Writer& w, std::uint8_t v) {
  // Writer has no u8: a u16 would waste a byte, so write through the byte vector.
  w.bytes().push_back(v);
}

void put_varint(Writer& w, std::uint64_t v) {
  while (v >= 0x80) {
    put_u8(w, static_cast<std::uint8_t>(v | 0x80));
    v >>= 7;
  }
  put_u8(w, static_cast<std::uint8_t>(v));
}

std::uint64_t get_varint(std::span<const std::uint8_t> body, std::size_t& pos, const char* what) {
  std::uint64_t v = 0;
  for (int shift = 0; shift < 64; shift += 7) {
    if (pos >= body.size()) fail(LinkError::Code::Truncated, std::string(what) + " runs past the message");
    const std::uint8_t b = body[pos++];
    v |= static_cast<std::uint64_t>(b & 0x7F) << shift;
    if ((b & 0x80) == 0) {
      if (b == 0 && shift > 0) fail(LinkError::Code::InvalidContent, std::string(what) + " is not a minimal varint");
      return v;
    }
  }
  fail(LinkError::Code::InvalidContent, std::string(what) + " varint is longer than 64 bits");
}

struct PreparedGmm {
  const Gmm* gmm = nullptr;
  Steps steps;
  std::vector<ComponentCodes> codes;  ///< canonical order
};

PreparedGmm prepare(const Gmm& gmm, const Quantisation& q, const Eigen::Vector3d& origin, const char* which) {
  if (auto p = gmm_problem(gmm); !p.empty()) fail(LinkError::Code::InvalidContent, std::string(which) + " GMM: " + p);
  PreparedGmm out;
  out.gmm = &gmm;
  out.steps = Steps::of(q);
  const std::size_t m = gmm.components.size();
  std::vector<ComponentCodes> codes(m);
  std::vector<double> weight(m);
  out.codes.reserve(m);
  for (std::size_t i = 0; i < m; ++i) {
    const auto& c = gmm.components[i];
    const std::string what = std::string(which) + " component " + std::to_string(i);
    if (auto p = component_problem(c); !p.empty()) fail(LinkError::Code::InvalidContent, what + ": " + p);
    codes[i] = quantise_for_link(c, origin, out.steps, what);
    codes[i].morton = v2::morton(codes[i]);
    weight[i] = static_cast<double>(c.weight);
  }
  // Canonical order: Morton code of the quantised mean, then the other codes. Components whose codes
  // are all equal decode to the same Gaussian: they become one, with the sum of their weights.
  std::vector<std::size_t> order(m);
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return v2::canonical_less(codes[a], codes[b]); });
  std::vector<double> merged_weight;
  for (std::size_t i : order) {
    if (!out.codes.empty() && !v2::canonical_less(out.codes.back(), codes[i])) {
      merged_weight.back() += weight[i];
      continue;
    }
    out.codes.push_back(codes[i]);
    merged_weight.push_back(weight[i]);
  }
  // Weights by cumulative rounding: units_i = round(2^bits W_i) - round(2^bits W_(i-1)) for the
  // normalised cumulative weights W_i. Non-negative, summing to 2^bits exactly, each within one unit
  // of its quota; decoded weights u / 2^bits round to themselves, so re-encoding keeps them.
  double sum = 0.0;
  for (double w : merged_weight) sum += w;
  if (!out.codes.empty() && !(sum > 0.0))  // gmm_problem checked that the weights sum to 1
    throw std::logic_error("link v2: weights of a checked mixture sum to " + std::to_string(sum));
  const double scale = std::ldexp(1.0, out.steps.weight_bits);
  double cumulative = 0.0;
  std::int64_t previous = 0;
  for (std::size_t i = 0; i < out.codes.size(); ++i) {
    cumulative += merged_weight[i];
    const auto upto = i + 1 == out.codes.size() ? static_cast<std::int64_t>(scale)
                                                : static_cast<std::int64_t>(std::llround(scale * cumulative / sum));
    out.codes[i].weight_units = upto - previous;
    previous = upto;
  }
  return out;
}

void write_coding(Writer& w, const PreparedGmm& p) {
  w.f32(static_cast<float>(p.steps.mean_m));
  w.f32(static_cast<float>(p.steps.log_sd));
  w.f32(static_cast<float>(p.steps.ratio));
  w.f32(static_cast<float>(p.steps.ratio_floor_m));
  put_u8(w, static_cast<std::uint8_t>(p.steps.weight_bits));
  put_varint(w, p.gmm->support);
  put_varint(w, p.codes.size());
}

void code_components(rc::Encoder& e, const PreparedGmm& p) {
  GmmModels models;
  std::array<std::int64_t, 3> previous{0, 0, 0}, previous_sd{0, 0, 0};
  for (std::size_t i = 0; i < p.codes.size(); ++i) {
    const auto& k = p.codes[i];
    for (std::size_t a = 0; a < 3; ++a) {
      rc::put_int(e, models.mean[a], k.mean[a] - previous[a], true);
      previous[a] = k.mean[a];
    }
    for (std::size_t a = 0; a < 3; ++a) {
      rc::put_int(e, models.log_sd[a], k.log_sd[a] - previous_sd[a], true);
      previous_sd[a] = k.log_sd[a];
    }
    for (std::size_t a = 0; a < 3; ++a) rc::put_int(e, models.ratio[a], k.ratio[a], true);
    if (i + 1 < p.codes.size()) rc::put_int(e, models.weight, k.weight_units, false);
  }
}

struct GmmHeader {
  Steps steps;
  std::uint64_t support = 0;
  std::uint64_t count = 0;
};

GmmHeader read_coding(std::span<const std::uint8_t> body, std::size_t& pos, const char* which) {
  Reader fixed(body, pos);
  GmmHeader h;
  const float mean = fixed.f32(), log_sd = fixed.f32(), ratio = fixed.f32(), floor = fixed.f32();
  pos = fixed.pos();
  if (pos >= body.size()) fail(LinkError::Code::Truncated, std::string(which) + " weight bits run past the message");
  const int bits = body[pos++];
  Quantisation q{mean, log_sd, ratio, bits, floor};
  try {
    q.validate();
  } catch (const std::invalid_argument& e) {
    fail(LinkError::Code::InvalidContent, std::string(which) + " GMM: " + e.what());
  }
  h.steps = Steps::of(q);
  h.support = get_varint(body, pos, (std::string(which) + " support").c_str());
  h.count = get_varint(body, pos, (std::string(which) + " component count").c_str());
  if (auto p = io::gmm_counts_problem(h.support, h.count); !p.empty())
    fail(LinkError::Code::InvalidContent, std::string(which) + " GMM: " + p);
  return h;
}

void decode_components(rc::Decoder& d, const GmmHeader& h, const Eigen::Vector3d& origin, Gmm& gmm, const char* which) {
  GmmModels models;
  std::array<std::int64_t, 3> previous{0, 0, 0}, previous_sd{0, 0, 0};
  gmm.support = h.support;
  gmm.components.resize(h.count);
  const std::int64_t total_units = std::int64_t{1} << h.steps.weight_bits;
  std::int64_t units_left = total_units;
  ComponentCodes last{};
  for (std::size_t i = 0; i < h.count; ++i) {
    const std::string what = std::string(which) + " component " + std::to_string(i);
    ComponentCodes k;
    std::int64_t v = 0;
    auto get = [&](rc::IntModel& m, bool is_signed) {
      if (!rc::get_int(d, m, is_signed, v) || d.overrun() > 0)
        fail(LinkError::Code::InvalidContent, what + ": corrupt component stream");
      return v;
    };
    for (std::size_t a = 0; a < 3; ++a) {
      const std::int64_t delta = get(models.mean[a], true);
      if (std::abs(previous[a] + delta) >= v2::kMaxCodeMagnitude)
        fail(LinkError::Code::InvalidContent, what + ": mean code out of range");
      k.mean[a] = previous[a] + delta;
      previous[a] = k.mean[a];
    }
    for (std::size_t a = 0; a < 3; ++a) {
      const std::int64_t delta = get(models.log_sd[a], true);
      if (std::abs(static_cast<double>(previous_sd[a] + delta) * h.steps.log_sd) > v2::kMaxLogSd)
        fail(LinkError::Code::InvalidContent, what + ": standard deviation code out of range");
      k.log_sd[a] = previous_sd[a] + delta;
      previous_sd[a] = k.log_sd[a];
    }
    for (std::size_t a = 0; a < 3; ++a) {
      k.ratio[a] = get(models.ratio[a], true);
      if (std::abs(static_cast<double>(k.ratio[a]) * h.steps.ratio) > v2::kMaxRatio)
        fail(LinkError::Code::InvalidContent, what + ": covariance ratio code out of range");
    }
    k.weight_units = i + 1 < h.count ? get(models.weight, false) : units_left;
    if (k.weight_units > units_left) fail(LinkError::Code::InvalidContent, what + ": weights sum above 1");
    units_left -= k.weight_units;
    k.morton = v2::morton(k);
    if (i > 0 && !v2::canonical_less(last, k))
      fail(LinkError::Code::InvalidContent, what + ": components are not in canonical (Morton) order or repeat");
    last = k;
    auto& c = gmm.components[i];
    c = v2::dequantise(k, origin, h.steps);
    for (float m : c.mean)
      if (!io::is_coordinate(m)) fail(LinkError::Code::InvalidContent, what + ": mean is beyond the coordinate limit");
    if (auto p = component_problem(c); !p.empty()) fail(LinkError::Code::InvalidContent, what + ": " + p);
  }
  if (auto p = gmm_problem(gmm); !p.empty()) fail(LinkError::Code::InvalidContent, std::string(which) + " GMM: " + p);
}

}  // namespace

std::vector<std::uint8_t> encode_keyframe_v2(const Keyframe& k, const KeyframeCoding& coding) {
  coding.validate();
  if (!std::isfinite(k.t)) fail(LinkError::Code::InvalidContent, "keyframe time is not finite");
  const Eigen::Vector3d origin = k.T_W_S.translation();
  const PreparedGmm occupied = prepare(k.occupied, coding.occupied, origin, "occupied");
  const PreparedGmm free = prepare(k.free, coding.free, origin, "free");

  Writer w(kV2FixedBytes + 8 * (k.occupied.size() + k.free.size()));
  write_header(w, MessageKind::Keyframe, 0, kVersion2);  // length patched below
  w.u64(k.id);
  w.f64(k.t);
  write_pose_v2(w, k.T_W_S);
  write_coding(w, occupied);
  write_coding(w, free);
  {
    rc::Encoder e(w.bytes());
    code_components(e, occupied);
    code_components(e, free);
    e.flush();
  }
  const std::size_t n = w.bytes().size() + kCrcBytes;
  check_size(n, "keyframe");
  for (int i = 0; i < 4; ++i) w.bytes()[8 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(n >> (8 * i));
  return finish(w, n);
}

namespace detail {

Keyframe decode_keyframe_v2_body(Reader& r, std::span<const std::uint8_t> body, KeyframeCoding* coding) {
  Keyframe k;
  k.id = r.u64();
  k.t = r.f64();
  if (!std::isfinite(k.t)) fail(LinkError::Code::InvalidContent, "keyframe time is not finite");
  k.T_W_S = read_pose_v2(r);
  std::size_t pos = r.pos();
  const GmmHeader ho = read_coding(body, pos, "occupied");
  const GmmHeader hf = read_coding(body, pos, "free");
  if (coding) {
    auto back = [](const Steps& s) { return Quantisation{s.mean_m, s.log_sd, s.ratio, s.weight_bits, s.ratio_floor_m}; };
    *coding = {back(ho.steps), back(hf.steps)};
  }
  const auto stream = body.subspan(pos);
  rc::Decoder d(stream);
  const Eigen::Vector3d origin = k.T_W_S.translation();
  decode_components(d, ho, origin, k.occupied, "occupied");
  decode_components(d, hf, origin, k.free, "free");
  if (d.overrun() > 0 || d.consumed() != stream.size())
    fail(LinkError::Code::LengthMismatch, "component stream holds " + std::to_string(stream.size()) + " bytes, the components used " +
                                              std::to_string(d.consumed() + d.overrun()));
  return k;
}

}  // namespace detail

}  // namespace gmmx::link
