// GMM map benchmarks: the submap query (KD-tree + ray-box kernel) in a 1000-keyframe map against a
// brute-force ray-box scan of every component; recenter + novel-box reconstruction after a 1 m move
// in a 200-keyframe map; GMM sampling per backend against std::normal_distribution; the link
// encoder/decoder against a plain memcpy of the same bytes. Setup is outside the timed loops.
#include <cstring>
#include <random>

#include <Eigen/Cholesky>

#include <benchmark/benchmark.h>

#include "pipeline/map/gmm_map.h"
#include "pipeline/map/gmm_sampling.h"
#include "pipeline/map/link.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/map/reconstruction.h"
#include "runtime/ray_box.h"
#include "runtime/runtime.h"

namespace {

using namespace gmmx;

/// Keyframes along a random walk (2.5 m steps, beyond the 2 m keyframe box) in a 60 m x 60 m area,
/// each with 100 occupied components within r_max and 100 free ones at 0.5-1 r_max, the supports of
/// a VLP-16 scan (about 20k occupied, 9k free points).
GmmMap make_map(int keyframes, std::uint32_t seed, SubmapCandidates method = SubmapCandidates::KdTree) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  GmmMapConfig cfg;
  cfg.candidates = method;
  GmmMap map(cfg);
  Eigen::Vector3f p = Eigen::Vector3f::Zero();
  for (int k = 0; k < keyframes; ++k) {
    Eigen::Vector3f step(u(rng), u(rng), 0.0f);
    p += 2.5f * step.normalized();
    p = p.cwiseMax(Eigen::Vector3f(-30, -30, 0)).cwiseMin(Eigen::Vector3f(30, 30, 0));
    Keyframe kf;
    kf.id = std::uint64_t(k);
    kf.T_W_S.translation() = p.cast<double>();
    for (int f = 0; f < 2; ++f) {
      Gmm& g = f ? kf.free : kf.occupied;
      g.support = f ? 9000 : 20000;
      for (int m = 0; m < 100; ++m) {
        Eigen::Vector3f d(u(rng), u(rng), 0.4f * u(rng));
        d.normalize();
        const float r = 5.0f * (f ? 0.5f + 0.5f * std::abs(u(rng)) : 0.3f + 0.7f * std::abs(u(rng)));
        GaussianComponent c{};
        Eigen::Matrix3f cov = Eigen::Matrix3f::Identity() * 0.02f;
        if (f) cov += 0.5f * d * d.transpose();  // free components elongate along the beams
        c.set_cov(cov);
        c.set_mean(p + r * d);
        c.weight = 0.01f;
        g.components.push_back(c);
      }
    }
    map.add(std::move(kf));
  }
  return map;
}

/// The novel slab of a 20 x 20 x 12 m grid moved 1 m along +x, centred on the map.
std::vector<Box> novel_slab() {
  Box b;
  b.min = {10.0f, -10.0f, -6.0f};
  b.max = {11.0f, 10.0f, 6.0f};
  return {b};
}

void BM_Submap(benchmark::State& state, rt::RuntimeOptions options, SubmapCandidates method) {
  rt::Runtime runtime(options);
  GmmMap map = make_map(1000, 1, method);
  const auto boxes = novel_slab();
  std::size_t selected = 0;
  const std::size_t candidates =
      method == SubmapCandidates::KdTree ? map.radius_candidates(boxes).size() : map.keyframe_candidates(boxes).size();
  for (auto _ : state) {
    const Submap sm = map.submap(runtime, boxes);
    selected = sm.component_count();
    benchmark::DoNotOptimize(selected);
  }
  state.counters["components"] = double(map.component_count());
  state.counters["candidates"] = double(candidates);
  state.counters["selected"] = double(selected);
  state.counters["queries/s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}

/// Baseline: the ray-box test of every component of the map (no KD-tree), on the same backend.
void BM_SubmapBruteForce(benchmark::State& state, rt::RuntimeOptions options) {
  rt::Runtime runtime(options);
  const GmmMap map = make_map(1000, 1);
  std::vector<float> origins, ends;
  std::vector<std::uint32_t> groups{0};
  for (const auto& k : map.keyframes()) {
    const Eigen::Vector3f o = k.T_W_S.translation().cast<float>();
    origins.insert(origins.end(), o.data(), o.data() + 3);
    for (const Gmm* g : {&k.occupied, &k.free})
      for (const auto& c : g->components) ends.insert(ends.end(), c.mean, c.mean + 3);
    groups.push_back(std::uint32_t(ends.size() / 3));
  }
  const auto boxes = novel_slab();
  const float m = map.config().box_margin_m;
  const std::vector<float> box_m{boxes[0].min.x() - m, boxes[0].min.y() - m, boxes[0].min.z() - m,
                                 boxes[0].max.x() + m, boxes[0].max.y() + m, boxes[0].max.z() + m};
  std::vector<std::uint32_t> masks(ends.size() / 3);
  for (auto _ : state) {
    rt::ray_box(runtime, rt::RayBoxBatch{origins, ends, groups, box_m}, masks);
    benchmark::DoNotOptimize(masks.data());
  }
  state.counters["queries/s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}

void BM_RecenterReconstruct(benchmark::State& state, rt::RuntimeOptions options, double sample_ratio) {
  rt::Runtime runtime(options);
  const GmmMap map = make_map(200, 2, SubmapCandidates::KeyframeOrigins);  // the library default
  ReconstructionOptions ro;
  ro.sample_ratio = sample_ratio;
  // Keyframe 100 sits where the walk piles up against the area's +x clamp: the densest part of the
  // map. Every iteration moves the grid 1 m along -x from the same reconstructed state (restored with
  // the timer paused), so each timed recenter fills the slab x in [c - 11, c - 10) m, 55 keyframes
  // around it. (Alternating +1 m and back, as before, timed an empty +x slab every other iteration.)
  const Eigen::Vector3d centre = map.keyframes()[100].T_W_S.translation();
  LocalGrid start(LocalGridConfig{}, SensorModel{}, centre);
  reconstruct_region(runtime, map, start);
  LocalGrid grid = start;
  std::size_t samples = 0, cells = 0, keyframes = 0;
  for (auto _ : state) {
    state.PauseTiming();
    grid = start;
    state.ResumeTiming();
    const auto novel = grid.recenter(centre - Eigen::Vector3d(1.0, 0.0, 0.0));
    const auto st = reconstruct_novel_boxes(runtime, map, grid, novel, ro);
    samples = st.samples_occupied + st.samples_free;
    cells = st.cells_free + st.cells_occupied;
    keyframes = st.keyframes;
  }
  state.counters["keyframes"] = double(keyframes);
  state.counters["samples"] = double(samples);
  state.counters["cell_updates"] = double(cells);
  state.counters["recenters/s"] = benchmark::Counter(double(state.iterations()), benchmark::Counter::kIsRate);
}

Gmm sampling_gmm() {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Gmm g;
  for (int m = 0; m < 200; ++m) {
    GaussianComponent c{};
    const Eigen::Matrix3f a = Eigen::Matrix3f::Random() * 0.2f;
    c.set_cov(a * a.transpose() + 0.01f * Eigen::Matrix3f::Identity());
    c.set_mean({5 * u(rng), 5 * u(rng), u(rng)});
    c.weight = 1.0f / 200.0f;
    g.components.push_back(c);
  }
  return g;
}

constexpr std::size_t kSamples = 1 << 20;

void BM_Sample(benchmark::State& state, rt::RuntimeOptions options) {
  rt::Runtime runtime(options);
  const Gmm g = sampling_gmm();
  std::uint64_t seed = 0;
  for (auto _ : state) {
    const Points p = sample_gmm(runtime, g, kSamples, seed++);
    benchmark::DoNotOptimize(p.data());
  }
  state.counters["samples/s"] = benchmark::Counter(double(state.iterations() * kSamples), benchmark::Counter::kIsRate);
}

/// Baseline: std::mt19937 + std::normal_distribution and x = mu + L z in a plain single-threaded loop.
void BM_SampleStdNormal(benchmark::State& state) {
  const Gmm g = sampling_gmm();
  const auto counts = support_proportional_counts(g, kSamples);
  std::vector<Eigen::Matrix3f> L;
  for (const auto& c : g.components) L.push_back(c.cov_mat().llt().matrixL());
  Points out(3, kSamples);
  std::mt19937 rng(1);
  std::normal_distribution<float> n;
  for (auto _ : state) {
    Eigen::Index col = 0;
    for (std::size_t m = 0; m < g.size(); ++m) {
      const Eigen::Vector3f mu = g.components[m].mean_vec();
      for (std::uint32_t j = 0; j < counts[m]; ++j) out.col(col++) = mu + L[m] * Eigen::Vector3f(n(rng), n(rng), n(rng));
    }
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["samples/s"] = benchmark::Counter(double(state.iterations() * kSamples), benchmark::Counter::kIsRate);
}

Keyframe link_keyframe() {
  const GmmMap m = make_map(1, 4);
  return m.keyframes()[0];
}

void BM_LinkEncode(benchmark::State& state) {
  const Keyframe k = link_keyframe();
  std::size_t bytes = 0;
  for (auto _ : state) {
    const auto b = link::encode_keyframe(k);
    bytes = b.size();
    benchmark::DoNotOptimize(b.data());
  }
  state.SetBytesProcessed(std::int64_t(state.iterations() * bytes));
}

void BM_LinkDecode(benchmark::State& state) {
  const auto b = link::encode_keyframe(link_keyframe());
  for (auto _ : state) {
    const Keyframe k = link::decode_keyframe(b);
    benchmark::DoNotOptimize(k.occupied.components.data());
  }
  state.SetBytesProcessed(std::int64_t(state.iterations() * b.size()));
}

/// Baseline: copying the same bytes (an upper bound for any serialiser).
void BM_LinkMemcpy(benchmark::State& state) {
  const auto b = link::encode_keyframe(link_keyframe());
  std::vector<std::uint8_t> dst(b.size());
  for (auto _ : state) {
    std::memcpy(dst.data(), b.data(), b.size());
    benchmark::DoNotOptimize(dst.data());
    benchmark::ClobberMemory();
  }
  state.SetBytesProcessed(std::int64_t(state.iterations() * b.size()));
}

template <class F, class... Args>
void per_backend(const char* name, F fn, benchmark::TimeUnit unit, Args... args) {
  rt::RuntimeOptions cpu = rt::options_from_environment();
  cpu.backend = rt::BackendChoice::Cpu;
  benchmark::RegisterBenchmark((std::string(name) + "/cpu").c_str(), fn, cpu, args...)->Unit(unit)->UseRealTime();
  for (const auto& d : rt::list_opencl_devices()) {
    rt::RuntimeOptions o = cpu;
    o.backend = rt::BackendChoice::OpenCL;
    o.device = d.index;
    o.strict = true;
    benchmark::RegisterBenchmark((std::string(name) + "/opencl" + std::to_string(d.index)).c_str(), fn, o, args...)->Unit(unit)->UseRealTime();
  }
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  per_backend("Submap1000kf_KdTree", BM_Submap, benchmark::kMicrosecond, SubmapCandidates::KdTree);
  per_backend("Submap1000kf_KeyframeOrigins", BM_Submap, benchmark::kMicrosecond, SubmapCandidates::KeyframeOrigins);
  per_backend("SubmapBruteForce1000kf", BM_SubmapBruteForce, benchmark::kMicrosecond);
  per_backend("RecenterReconstruct200kf_ratio1", BM_RecenterReconstruct, benchmark::kMillisecond, 1.0);
  per_backend("RecenterReconstruct200kf_ratio0.1", BM_RecenterReconstruct, benchmark::kMillisecond, 0.1);
  per_backend("Sample", BM_Sample, benchmark::kMillisecond);
  benchmark::RegisterBenchmark("SampleStdNormal", BM_SampleStdNormal)->Unit(benchmark::kMillisecond)->UseRealTime();
  benchmark::RegisterBenchmark("LinkEncode", BM_LinkEncode)->Unit(benchmark::kMicrosecond);
  benchmark::RegisterBenchmark("LinkDecode", BM_LinkDecode)->Unit(benchmark::kMicrosecond);
  benchmark::RegisterBenchmark("LinkMemcpy", BM_LinkMemcpy)->Unit(benchmark::kMicrosecond);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
