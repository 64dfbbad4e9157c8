// The CPU fallback's ISA variants (fallback/dispatch.h, cmake/GmmxIsa.cmake): each compiled level
// this CPU runs is compiled for its instruction set and computes what the baseline level computes,
// bit for bit where the kernel's arithmetic is fixed (ray-box: no contraction-sensitive sums), within
// rounding where fused multiply-adds may differ (sampling, k-means moments). The kernels' reference
// tests run under every level too (ctest isa_<level>.*).
#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "fallback/dispatch.h"

namespace gmmx::fallback {
namespace {

std::vector<IsaLevel> runnable_levels() {
  std::vector<IsaLevel> out;
  for (const IsaLevel& l : compiled_isas())
    if (l.supported) out.push_back(l);
  return out;
}

bool baseline_compiled() {
  for (const IsaLevel& l : compiled_isas())
    if (l.name == "baseline") return true;
  return false;
}

TEST(FallbackIsa, EachLevelIsCompiledForItsInstructionSet) {
  const std::vector<IsaLevel> levels = compiled_isas();
  ASSERT_FALSE(levels.empty());
  for (const IsaLevel& l : levels) {
    if (!l.supported) continue;
    // simd_isa() reports the compiler's target macros inside the variant.
    if (l.name == "baseline") {
      EXPECT_EQ(l.simd, "sse4.2");
    } else if (l.name == "avx2") {
      EXPECT_EQ(l.simd, "avx2+fma");
    } else if (l.name == "avx512") {
      EXPECT_EQ(l.simd, "avx512f");
    }
    EXPECT_EQ(l.float_lanes, l.simd == "avx512f" ? 16 : l.simd == "sse4.2" ? 4 : 8) << l.name;
  }
  const IsaLevel active = active_isa();
  EXPECT_TRUE(active.supported);
  EXPECT_EQ(simd_isa(), active.simd);  // the public entry points run the active level
}

TEST(FallbackIsa, UnknownOrMissingLevelsAreClearErrors) {
  EXPECT_THROW(
      {
        try {
          isa_kernels("sse9");
        } catch (const std::invalid_argument& e) {
          EXPECT_THAT(e.what(), ::testing::HasSubstr("\"sse9\")"));
          EXPECT_THAT(e.what(), ::testing::HasSubstr("not an ISA level"));
          throw;
        }
      },
      std::invalid_argument);
  for (const IsaLevel& l : compiled_isas()) {
    if (!l.supported) {
      EXPECT_THROW(isa_kernels(l.name), std::invalid_argument) << l.name;
    }
  }
}

TEST(FallbackIsa, RayBoxMasksBitIdenticalToBaseline) {
  if (!baseline_compiled()) GTEST_SKIP() << "GMMX_FALLBACK_ISAS has no baseline level";
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-3.0f, 3.0f);
  std::vector<float> origins, ends, boxes;
  for (int g = 0; g < 4; ++g)
    for (int a = 0; a < 3; ++a) origins.push_back(u(rng));
  std::vector<std::uint32_t> groups{0};
  for (int g = 0; g < 4; ++g) {
    for (int i = 0; i < 5000; ++i)
      for (int a = 0; a < 3; ++a) ends.push_back(u(rng));
    groups.push_back(static_cast<std::uint32_t>(ends.size() / 3));
  }
  for (int b = 0; b < 20; ++b) {
    const float x = u(rng), y = u(rng), z = u(rng);
    boxes.insert(boxes.end(), {x, y, z, x + 0.5f + 0.1f * float(b % 5), y + 0.7f, z + 0.3f});
  }
  const rt::RayBoxBatch batch{origins, ends, groups, boxes};
  std::vector<std::uint32_t> origin_of(batch.segment_count());
  for (std::size_t g = 0; g + 1 < groups.size(); ++g)
    for (std::uint32_t i = groups[g]; i < groups[g + 1]; ++i) origin_of[i] = static_cast<std::uint32_t>(g);

  std::vector<std::uint32_t> expected(batch.segment_count());
  isa_kernels("baseline").ray_box(batch, origin_of, expected);
  std::size_t hits = 0;
  for (std::uint32_t m : expected) hits += m != 0;
  ASSERT_GT(hits, 1000u);  // the comparison covers many hits and misses
  for (const IsaLevel& l : runnable_levels()) {
    std::vector<std::uint32_t> masks(batch.segment_count(), 0xdeadbeefu);
    isa_kernels(l.name).ray_box(batch, origin_of, masks);
    EXPECT_EQ(masks, expected) << l.name;
  }
}

TEST(FallbackIsa, SamplesMatchBaselineWithinRounding) {
  if (!baseline_compiled()) GTEST_SKIP() << "GMMX_FALLBACK_ISAS has no baseline level";
  // Three components: unit, anisotropic and far from the origin (factors: mu, Cholesky factor L).
  const std::vector<float> factors{0, 0, 0, 1, 0, 1, 0, 0, 1,
                                   1, -2, 3, 0.5f, 0.1f, 2, -0.3f, 0.2f, 0.05f,
                                   100, 200, -50, 0.2f, 0.01f, 0.2f, 0.02f, 0.03f, 0.2f};
  const std::vector<std::uint64_t> keys{1, 2, 3};
  const std::vector<std::uint32_t> offsets{0, 1000, 3000, 3333};
  const rt::SampleBatch batch{factors, keys, offsets, 42};
  std::vector<float> expected(3 * batch.sample_count());
  isa_kernels("baseline").gmm_sample(batch, expected);
  for (const IsaLevel& l : runnable_levels()) {
    std::vector<float> out(expected.size(), -1.0f);
    isa_kernels(l.name).gmm_sample(batch, out);
    float worst = 0;
    for (std::size_t i = 0; i < out.size(); ++i)
      worst = std::max(worst, std::abs(out[i] - expected[i]) / std::max(1.0f, std::abs(expected[i])));
    // Fused multiply-adds change the last bits of the transform and of the polynomial log/sin.
    EXPECT_LT(worst, 1e-5f) << l.name;
  }
}

TEST(FallbackIsa, KmeansMatchesBaselineWithinRounding) {
  if (!baseline_compiled()) GTEST_SKIP() << "GMMX_FALLBACK_ISAS has no baseline level";
  // Five well-separated blobs, so no point lies near a tie between centres and every level finds the
  // same partition; the sums then differ only by fused multiply-adds.
  std::mt19937 rng(11);
  std::normal_distribution<float> noise(0.0f, 0.3f);
  std::vector<float> xyz;
  for (int i = 0; i < 4000; ++i) {
    const float k = static_cast<float>(i % 5);
    xyz.insert(xyz.end(), {10.0f * k + noise(rng), -4.0f * k + noise(rng), 2.0f * (k - 2.0f) * (k - 2.0f) + noise(rng)});
  }
  const std::vector<double> uniforms{0.13, 0.71, 0.42, 0.95, 0.27};
  const std::size_t n = xyz.size() / 3;
  const rt::KMeansMoments expected = isa_kernels("baseline").kmeans(xyz.data(), n, 5, uniforms, 20, 1e-15);
  ASSERT_EQ(expected.nk.size(), 5u);
  for (double nk : expected.nk) EXPECT_NEAR(nk, 800.0, 1e-9);  // one blob a cluster
  for (const IsaLevel& l : runnable_levels()) {
    const rt::KMeansMoments m = isa_kernels(l.name).kmeans(xyz.data(), n, 5, uniforms, 20, 1e-15);
    ASSERT_EQ(m.nk.size(), expected.nk.size()) << l.name;
    EXPECT_EQ(m.any_empty, expected.any_empty) << l.name;
    for (std::size_t k = 0; k < m.nk.size(); ++k) {
      EXPECT_EQ(m.nk[k], expected.nk[k]) << l.name << " cluster " << k;
      EXPECT_LT((m.means[k] - expected.means[k]).norm(), 1e-5 * (1.0 + expected.means[k].norm())) << l.name;
      EXPECT_LT((m.scatter[k] - expected.scatter[k]).norm(), 1e-4 * (1.0 + expected.scatter[k].norm())) << l.name;
    }
  }
}

}  // namespace
}  // namespace gmmx::fallback
