// Link formats on the same keyframes, one table (docs/link.md): bytes per
// component and encode/decode time per keyframe of
//   v1                 10 float32 a component
//   v1+zstd            each v1 message alone through zstd -19 (self-contained, as a message must be)
//   v1+zstd-dict       the same with a dictionary trained on the other half of the map's messages
//   v2-codes+zstd-dict v2's quantised codes as fixed-width integers through zstd -19 with a trained
//                      dictionary: the alternative to v2's range coder for the entropy stage
//   v2                 quantised, range-coded (the format)
//   v2+novelty         v2 after the novelty filter (max Hellinger 0.1), per original component
// The keyframes: GMMX_LINK_MAP=FILE.gmmx (e.g. an exploration's map.gmmx), else synthetic-room fits
// from 16 poses. Dictionaries are trained on the even keyframes and measured on the odd ones.
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include <benchmark/benchmark.h>

#include "pipeline/map/link.h"
#include "pipeline/map/link_novelty.h"
#include "pipeline/map/link_v2.h"
#include "pipeline/mapping/fit_scan.h"
#include "pipeline/mapping/synthetic_scan.h"
#include "runtime/runtime.h"

#if defined(GMMX_HAVE_ZSTD)
#include <zdict.h>
#include <zstd.h>
#endif

namespace gmmx {
namespace {

/// zstd level of the general-purpose baselines: the strongest regular level.
constexpr int kZstdLevel = 19;
/// Trained dictionary size: larger than one message, small enough to ship in a decoder.
constexpr std::size_t kDictBytes = 16 * 1024;
/// Novelty filter threshold of the v2+novelty case.
constexpr double kNoveltyHellinger = 0.1;

const std::vector<Keyframe>& keyframes() {
  static const std::vector<Keyframe> ks = [] {
    if (const char* path = std::getenv("GMMX_LINK_MAP"); path && *path) {
      auto k = link::load_map(path);
      std::fprintf(stderr, "bench_link: %zu keyframes from %s\n", k.size(), path);
      return k;
    }
    rt::Runtime runtime(rt::RuntimeOptions{rt::BackendChoice::Cpu, -1, 0, false, true});
    std::vector<Keyframe> out;
    for (int i = 0; i < 16; ++i) {
      mapping::SyntheticScanConfig sc;
      sc.seed = static_cast<std::uint64_t>(i + 1);
      Frame f = mapping::synthetic_scan(sc);
      f.T_W_S.translation() = Eigen::Vector3d(0.5 * i, 0.0, 0.0);  // the room seen from 16 places
      out.push_back(mapping::fit_scan(runtime, f, SensorModel{}, mapping::MappingConfig{}).keyframe(f, static_cast<std::uint64_t>(i)));
    }
    std::fprintf(stderr, "bench_link: 16 synthetic-room keyframes (set GMMX_LINK_MAP for a real map)\n");
    return out;
  }();
  return ks;
}

std::size_t components(const Keyframe& k) { return k.occupied.size() + k.free.size(); }

/// Runs `encode` over every odd keyframe per iteration; reports bytes per component and per keyframe.
template <class Encode>
void run_encode(benchmark::State& state, Encode encode) {
  const auto& ks = keyframes();
  std::size_t bytes = 0, comps = 0, n = 0;
  for (auto _ : state) {
    bytes = comps = n = 0;
    for (std::size_t i = 1; i < ks.size(); i += 2) {
      bytes += encode(i);
      comps += components(ks[i]);
      ++n;
    }
  }
  state.counters["B/component"] = static_cast<double>(bytes) / static_cast<double>(comps);
  state.counters["B/keyframe"] = static_cast<double>(bytes) / static_cast<double>(n);
  state.counters["us/keyframe"] = benchmark::Counter(static_cast<double>(n) * 1e-6, benchmark::Counter::kIsIterationInvariantRate |
                                                                                          benchmark::Counter::kInvert);
}

template <class Decode>
void run_decode(benchmark::State& state, const std::vector<std::vector<std::uint8_t>>& messages, Decode decode) {
  for (auto _ : state)
    for (const auto& m : messages) benchmark::DoNotOptimize(decode(m));
  state.counters["us/keyframe"] = benchmark::Counter(static_cast<double>(messages.size()) * 1e-6,
                                                     benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

std::vector<std::vector<std::uint8_t>> odd_messages(std::vector<std::uint8_t> (*encode)(const Keyframe&)) {
  std::vector<std::vector<std::uint8_t>> out;
  const auto& ks = keyframes();
  for (std::size_t i = 1; i < ks.size(); i += 2) out.push_back(encode(ks[i]));
  return out;
}

std::vector<std::uint8_t> v1(const Keyframe& k) { return link::encode_keyframe(k); }
std::vector<std::uint8_t> v2(const Keyframe& k) { return link::encode_keyframe_v2(k); }

void BM_V1_Encode(benchmark::State& state) {
  run_encode(state, [](std::size_t i) { return link::encode_keyframe(keyframes()[i]).size(); });
}
void BM_V1_Decode(benchmark::State& state) {
  run_decode(state, odd_messages(v1), [](const auto& m) { return link::decode_keyframe(m).occupied.size(); });
}
void BM_V2_Encode(benchmark::State& state) {
  run_encode(state, [](std::size_t i) { return link::encode_keyframe_v2(keyframes()[i]).size(); });
}
void BM_V2_Decode(benchmark::State& state) {
  run_decode(state, odd_messages(v2), [](const auto& m) { return link::decode_keyframe(m).occupied.size(); });
}

/// The map's keyframes through the novelty filter in order.
struct NoveltyRun {
  std::vector<Keyframe> sent;
  double dropped = 0.0;  ///< share of the components
};
const NoveltyRun& novelty_run() {
  static const NoveltyRun r = [] {
    NoveltyRun out;
    link::NoveltyFilter filter({kNoveltyHellinger, 10.0});
    for (const auto& k : keyframes()) out.sent.push_back(filter.filter(k));
    out.dropped = static_cast<double>(filter.dropped()) / static_cast<double>(filter.dropped() + filter.kept());
    return out;
  }();
  return r;
}
void BM_V2Novelty_Encode(benchmark::State& state) {
  // Per iteration the filter and the encoder over every keyframe in order, as the link runs them;
  // bytes of the odd keyframes per original component, time per keyframe.
  const auto& ks = keyframes();
  std::size_t bytes = 0, comps = 0;
  for (auto _ : state) {
    bytes = comps = 0;
    link::NoveltyFilter filter({kNoveltyHellinger, 10.0});
    for (std::size_t i = 0; i < ks.size(); ++i) {
      const std::size_t n = link::encode_keyframe_v2(filter.filter(ks[i])).size();
      if (i % 2 == 1) bytes += n, comps += components(ks[i]);
    }
  }
  state.counters["B/component"] = static_cast<double>(bytes) / static_cast<double>(comps);
  state.counters["B/keyframe"] = static_cast<double>(bytes) / static_cast<double>(ks.size() / 2);
  state.counters["us/keyframe"] = benchmark::Counter(static_cast<double>(ks.size()) * 1e-6, benchmark::Counter::kIsIterationInvariantRate |
                                                                                                 benchmark::Counter::kInvert);
  state.counters["dropped"] = novelty_run().dropped;
}
void BM_V2Novelty_Decode(benchmark::State& state) {
  std::vector<std::vector<std::uint8_t>> messages;
  for (std::size_t i = 1; i < novelty_run().sent.size(); i += 2) messages.push_back(link::encode_keyframe_v2(novelty_run().sent[i]));
  run_decode(state, messages, [](const auto& m) { return link::decode_keyframe(m).occupied.size(); });
}

#if defined(GMMX_HAVE_ZSTD)

/// v2's codes of a keyframe as fixed-width little-endian integers (i16 shape codes and mean deltas,
/// u16 weight units), in v2's canonical order: the input of the zstd alternative to the range coder.
std::vector<std::uint8_t> v2_codes(const Keyframe& original) {
  const auto message = link::encode_keyframe_v2(original);
  const Keyframe k = link::decode_keyframe(message);  // canonical order, quantised
  std::vector<std::uint8_t> out(message.begin(), message.begin() + 12 + 8 + 8 + 60);  // header, id, t, pose as in v2
  auto put16 = [&](std::int64_t v) {
    const auto u = static_cast<std::uint16_t>(v);
    out.push_back(static_cast<std::uint8_t>(u));
    out.push_back(static_cast<std::uint8_t>(u >> 8));
  };
  const link::KeyframeCoding coding;
  for (const Gmm* g : {&k.occupied, &k.free}) {
    const link::v2::Steps steps = link::v2::Steps::of(g == &k.occupied ? coding.occupied : coding.free);
    put16(static_cast<std::int64_t>(g->size()));
    std::array<std::int64_t, 3> previous{0, 0, 0};
    for (const auto& c : g->components) {
      link::v2::ComponentCodes codes;
      link::v2::quantise(c, k.T_W_S.translation(), steps, codes);
      for (std::size_t a = 0; a < 3; ++a) put16(codes.mean[a] - std::exchange(previous[a], codes.mean[a]));
      for (auto v : codes.log_sd) put16(v);
      for (auto v : codes.ratio) put16(v);
      put16(std::llround(std::ldexp(static_cast<double>(c.weight), steps.weight_bits)));
    }
  }
  return out;
}

struct Dict {
  ZSTD_CDict* c = nullptr;
  ZSTD_DDict* d = nullptr;
};

/// A dictionary trained on the even keyframes' messages.
Dict train(std::vector<std::uint8_t> (*encode)(const Keyframe&)) {
  std::vector<std::uint8_t> samples;
  std::vector<std::size_t> sizes;
  const auto& ks = keyframes();
  for (std::size_t i = 0; i < ks.size(); i += 2) {
    const auto m = encode(ks[i]);
    samples.insert(samples.end(), m.begin(), m.end());
    sizes.push_back(m.size());
  }
  std::vector<std::uint8_t> dict(kDictBytes);
  const std::size_t n = ZDICT_trainFromBuffer(dict.data(), dict.size(), samples.data(), sizes.data(), static_cast<unsigned>(sizes.size()));
  if (ZDICT_isError(n)) {
    std::fprintf(stderr, "bench_link: dictionary training failed: %s\n", ZDICT_getErrorName(n));
    std::abort();
  }
  return {ZSTD_createCDict(dict.data(), n, kZstdLevel), ZSTD_createDDict(dict.data(), n)};
}

std::vector<std::uint8_t> zstd(const std::vector<std::uint8_t>& in, const ZSTD_CDict* dict) {
  static ZSTD_CCtx* cctx = ZSTD_createCCtx();
  std::vector<std::uint8_t> out(ZSTD_compressBound(in.size()));
  const std::size_t n = dict ? ZSTD_compress_usingCDict(cctx, out.data(), out.size(), in.data(), in.size(), dict)
                             : ZSTD_compressCCtx(cctx, out.data(), out.size(), in.data(), in.size(), kZstdLevel);
  out.resize(n);
  return out;
}

std::size_t unzstd(const std::vector<std::uint8_t>& in, const ZSTD_DDict* dict, std::vector<std::uint8_t>& out) {
  static ZSTD_DCtx* dctx = ZSTD_createDCtx();
  return dict ? ZSTD_decompress_usingDDict(dctx, out.data(), out.size(), in.data(), in.size(), dict)
              : ZSTD_decompressDCtx(dctx, out.data(), out.size(), in.data(), in.size());
}

void BM_V1Zstd_Encode(benchmark::State& state) {
  run_encode(state, [](std::size_t i) { return zstd(link::encode_keyframe(keyframes()[i]), nullptr).size(); });
}
void BM_V1Zstd_Decode(benchmark::State& state) {
  std::vector<std::vector<std::uint8_t>> z;
  for (const auto& m : odd_messages(v1)) z.push_back(zstd(m, nullptr));
  std::vector<std::uint8_t> buf(1 << 20);
  run_decode(state, z, [&](const auto& m) { return link::decode_keyframe(std::span(buf.data(), unzstd(m, nullptr, buf))).occupied.size(); });
}
void BM_V1ZstdDict_Encode(benchmark::State& state) {
  static const Dict d = train(v1);
  run_encode(state, [](std::size_t i) { return zstd(link::encode_keyframe(keyframes()[i]), d.c).size(); });
}
void BM_V1ZstdDict_Decode(benchmark::State& state) {
  static const Dict d = train(v1);
  std::vector<std::vector<std::uint8_t>> z;
  for (const auto& m : odd_messages(v1)) z.push_back(zstd(m, d.c));
  std::vector<std::uint8_t> buf(1 << 20);
  run_decode(state, z, [&](const auto& m) { return link::decode_keyframe(std::span(buf.data(), unzstd(m, d.d, buf))).occupied.size(); });
}
void BM_V2CodesZstdDict_Encode(benchmark::State& state) {
  static const Dict d = train(v2_codes);
  run_encode(state, [](std::size_t i) { return zstd(v2_codes(keyframes()[i]), d.c).size() + 4; });  // + CRC32C
}

#endif

BENCHMARK(BM_V1_Encode)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_V1_Decode)->Unit(benchmark::kMicrosecond);
#if defined(GMMX_HAVE_ZSTD)
BENCHMARK(BM_V1Zstd_Encode)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_V1Zstd_Decode)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_V1ZstdDict_Encode)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_V1ZstdDict_Decode)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_V2CodesZstdDict_Encode)->Unit(benchmark::kMicrosecond);
#endif
BENCHMARK(BM_V2_Encode)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_V2_Decode)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_V2Novelty_Encode)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_V2Novelty_Decode)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace gmmx

BENCHMARK_MAIN();
