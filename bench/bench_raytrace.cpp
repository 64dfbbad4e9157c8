// Batched ray tracing into the 0.2 m local grid (20 x 20 x 12 m), 5 m range: rays per second per
// backend, and OctoMap's insertPointCloud on the identical rays in the same run (the baseline).
//
// Input: VLP-16-like scans (16 beams over +-15 deg, 1800 azimuth samples = 28800 rays per scan,
// Sec. VI) from 8 sensor origins inside a synthetic room; returns within 5 m are hits, beams beyond
// are cut at 5 m (free), exactly as insertPointCloud(cloud, origin, maxrange = 5).
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <octomap/octomap.h>

#include "bench/vlp16.h"
#include "pipeline/map/local_grid.h"
#include "runtime/raytrace.h"
#include "runtime/runtime.h"

namespace {

constexpr float kRangeM = 5.0f;
constexpr int kBeams = 16, kAzimuths = 1800, kScans = 8;

struct Scan {
  Eigen::Vector3f origin;
  std::vector<float> ends;  // 3 per ray
  std::vector<std::uint8_t> occ;
};

const std::vector<Scan>& scans() {
  static const std::vector<Scan> s = [] {
    std::vector<Scan> out;
    for (int k = 0; k < kScans; ++k) {
      Scan sc;
      sc.origin = Eigen::Vector3f(0.37f * static_cast<float>(k % 3) - 0.3f, 0.29f * static_cast<float>(k % 4) - 0.4f, 0.11f * static_cast<float>(k % 2));
      for (int b = 0; b < kBeams; ++b) {
        for (int a = 0; a < kAzimuths; ++a) {
          const Eigen::Vector3f d = gmmx::bench::vlp16_direction(b, a, kAzimuths);
          // Room with walls at x = +-4.3, y = +-6.1, floor -1.6, ceiling 2.2: hits and beyond-range beams.
          float t = 1e9f;
          const float w[3][2] = {{-4.3f, 4.3f}, {-6.1f, 6.1f}, {-1.6f, 2.2f}};
          for (int i = 0; i < 3; ++i) {
            if (d[i] > 1e-6f) t = std::min(t, (w[i][1] - sc.origin[i]) / d[i]);
            if (d[i] < -1e-6f) t = std::min(t, (w[i][0] - sc.origin[i]) / d[i]);
          }
          const Eigen::Vector3f p = sc.origin + t * d;
          sc.ends.insert(sc.ends.end(), {p.x(), p.y(), p.z()});
          sc.occ.push_back(1);  // the kernel cuts rays longer than max range into free samples
        }
      }
      out.push_back(std::move(sc));
    }
    return out;
  }();
  return s;
}

void BM_Raytrace(benchmark::State& state, gmmx::rt::RuntimeOptions options) {
  options.quiet = true;
  gmmx::rt::Runtime runtime(options);
  gmmx::LocalGrid grid;  // 20 x 20 x 12 m at 0.2 m, centred at 0
  const auto& ss = scans();
  std::size_t rays = 0, k = 0;
  for (auto _ : state) {
    const Scan& sc = ss[k++ % ss.size()];
    gmmx::rt::RayBatch b;
    b.origins_m = std::span<const float>(sc.origin.data(), 3);
    b.endpoints_m = sc.ends;
    b.occupied = sc.occ;
    grid.insert(runtime, b, {}, kRangeM);
    rays += sc.occ.size();
  }
  state.counters["rays/s"] = benchmark::Counter(static_cast<double>(rays), benchmark::Counter::kIsRate);
  state.SetLabel(runtime.describe());
}

void BM_OctomapInsertPointCloud(benchmark::State& state) {
  octomap::OcTree tree(0.2);
  const auto& ss = scans();
  std::vector<octomap::Pointcloud> clouds(ss.size());
  for (std::size_t i = 0; i < ss.size(); ++i) {
    for (std::size_t j = 0; j < ss[i].occ.size(); ++j) clouds[i].push_back(ss[i].ends[3 * j], ss[i].ends[3 * j + 1], ss[i].ends[3 * j + 2]);
  }
  std::size_t rays = 0, k = 0;
  for (auto _ : state) {
    const std::size_t i = k++ % ss.size();
    tree.insertPointCloud(clouds[i], octomap::point3d(ss[i].origin.x(), ss[i].origin.y(), ss[i].origin.z()),
                          static_cast<double>(kRangeM), false, false);
    rays += ss[i].occ.size();
  }
  state.counters["rays/s"] = benchmark::Counter(static_cast<double>(rays), benchmark::Counter::kIsRate);
}

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  gmmx::rt::RuntimeOptions cpu = gmmx::rt::options_from_environment();
  cpu.backend = gmmx::rt::BackendChoice::Cpu;
  benchmark::RegisterBenchmark("Raytrace/cpu", BM_Raytrace, cpu)->Unit(benchmark::kMillisecond)->UseRealTime();
  for (const auto& d : gmmx::rt::list_opencl_devices()) {
    gmmx::rt::RuntimeOptions o = cpu;
    o.backend = gmmx::rt::BackendChoice::OpenCL;
    o.device = d.index;
    benchmark::RegisterBenchmark(("Raytrace/opencl" + std::to_string(d.index)).c_str(), BM_Raytrace, o)
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime();
  }
  benchmark::RegisterBenchmark("OctomapInsertPointCloud", BM_OctomapInsertPointCloud)->Unit(benchmark::kMillisecond)->UseRealTime();
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
