// Ray-box kernel: parity with the double-precision Liang-Barsky reference on every backend, on random
// segments and the special cases (axis-parallel, starting inside, zero length, along faces, through
// edges and corners), plus input validation.
#include <random>

#include <gtest/gtest.h>

#include "reference/ray_box_reference.h"
#include "runtime/ray_box.h"
#include "runtime/runtime.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

/// A mismatch with the reference is accepted only for a segment that grazes the box: shrinking and
/// growing the box by this much (m) changes the reference's answer (float rounding of the slab
/// parameters; OpenCL's division may be 2.5 ulp).
constexpr double kGrazeMarginM = 1e-4;

struct Case {
  std::vector<float> origins, ends, boxes;
  std::vector<std::uint32_t> groups;
};

Case make_case(std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-4.0f, 4.0f);
  std::uniform_int_distribution<int> grid(-4, 4);
  Case c;
  // Boxes with corners on a 0.5 m lattice, so lattice-aligned segments run exactly along faces/edges.
  for (int k = 0; k < 5; ++k) {
    float lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      const int x = grid(rng), y = grid(rng);
      lo[a] = 0.5f * float(std::min(x, y));
      hi[a] = 0.5f * float(std::max(x, y) + 1);
    }
    c.boxes.insert(c.boxes.end(), {lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]});
  }
  c.groups.push_back(0);
  for (int g = 0; g < 6; ++g) {
    const float o[3] = {u(rng), u(rng), u(rng)};
    float og[3];
    const bool lattice_origin = g % 2 == 0;
    for (int a = 0; a < 3; ++a) og[a] = lattice_origin ? 0.5f * float(grid(rng)) : o[a];
    c.origins.insert(c.origins.end(), og, og + 3);
    for (int i = 0; i < 2000; ++i) {
      float e[3];
      const int kind = i % 5;
      for (int a = 0; a < 3; ++a) e[a] = u(rng);
      if (kind == 1) {  // axis-parallel: two components of the direction exactly zero
        const int keep = int(rng() % 3);
        for (int a = 0; a < 3; ++a)
          if (a != keep) e[a] = og[a];
      } else if (kind == 2) {  // lattice end point: through edges and corners of the boxes
        for (int a = 0; a < 3; ++a) e[a] = 0.5f * float(grid(rng));
      } else if (kind == 3 && i % 10 == 3) {  // zero length
        for (int a = 0; a < 3; ++a) e[a] = og[a];
      }
      c.ends.insert(c.ends.end(), e, e + 3);
    }
    c.groups.push_back(static_cast<std::uint32_t>(c.ends.size() / 3));
  }
  return c;
}

class RayBox : public ::testing::TestWithParam<test::BackendCase> {};

TEST_P(RayBox, MatchesReference) {
  rt::Runtime runtime(GetParam().options);
  for (std::uint32_t seed : {1u, 2u, 3u}) {
    const Case c = make_case(seed);
    const rt::RayBoxBatch batch{c.origins, c.ends, c.groups, c.boxes};
    std::vector<std::uint32_t> masks(batch.segment_count(), 0xdeadbeefu);
    rt::ray_box(runtime, batch, masks);
    std::size_t hits = 0, grazes = 0;
    for (std::size_t g = 0; g + 1 < c.groups.size(); ++g) {
      const Eigen::Vector3d o(c.origins[3 * g], c.origins[3 * g + 1], c.origins[3 * g + 2]);
      for (std::uint32_t i = c.groups[g]; i < c.groups[g + 1]; ++i) {
        const Eigen::Vector3d e(c.ends[3 * i], c.ends[3 * i + 1], c.ends[3 * i + 2]);
        for (std::size_t k = 0; k < batch.box_count(); ++k) {
          const Eigen::Vector3d lo(c.boxes[6 * k], c.boxes[6 * k + 1], c.boxes[6 * k + 2]);
          const Eigen::Vector3d hi(c.boxes[6 * k + 3], c.boxes[6 * k + 4], c.boxes[6 * k + 5]);
          const bool want = reference::segment_meets_box(o, e, lo, hi);
          const bool got = (masks[i] >> k) & 1u;
          hits += want;
          if (got != want) {
            const Eigen::Vector3d m = Eigen::Vector3d::Constant(kGrazeMarginM);
            const bool graze = reference::segment_meets_box(o, e, lo - m, hi + m) != reference::segment_meets_box(o, e, lo + m, hi - m);
            EXPECT_TRUE(graze) << "segment " << i << " box " << k << " got " << got << " want " << want;
            ++grazes;
          }
        }
        EXPECT_EQ(masks[i] >> batch.box_count(), 0u) << "bits beyond the box count";
      }
    }
    EXPECT_GT(hits, 1000u);  // the case exercises hits, not only misses
    // Only lattice-aligned cases (faces, edges, corners touched exactly) can graze: a small fraction.
    EXPECT_LT(grazes, batch.segment_count() * batch.box_count() / 1000);
  }
}

TEST_P(RayBox, SpecialCasesExactly) {
  rt::Runtime runtime(GetParam().options);
  const std::vector<float> box{0, 0, 0, 1, 1, 1};
  const std::vector<float> o{0.5f, 0.5f, 0.5f, 2, 0.5f, 0.5f, 2, 2, 2, 1, 0.5f, 0.5f};
  const std::vector<float> e{
      0.6f, 0.5f, 0.5f,  // inside -> inside: hit
      3, 0.5f, 0.5f,     // outside, pointing away along x: miss
      2, 2, 3,           // outside, along z only, x and y outside: miss
      1, 0.5f, 0.5f,     // zero length on the face x = 1: hit
  };
  const std::vector<std::uint32_t> groups{0, 1, 2, 3, 4};
  std::vector<std::uint32_t> masks(4);
  rt::ray_box(runtime, {o, e, groups, box}, masks);
  EXPECT_EQ(masks, (std::vector<std::uint32_t>{1, 0, 0, 1}));
  // Along an edge (y = 1, z = 1) and through a corner only.
  const std::vector<float> o2{-1, 1, 1, -1, -1, -1, 2, 2, 0.5f};
  const std::vector<float> e2{2, 1, 1, 0, 0, 0, 2, 2, 0.5f};
  std::vector<std::uint32_t> m2(3);
  rt::ray_box(runtime, {o2, e2, {}, box}, m2);
  EXPECT_EQ(m2, (std::vector<std::uint32_t>{1, 1, 0}));
}

TEST_P(RayBox, RejectsBadInput) {
  rt::Runtime runtime(GetParam().options);
  std::vector<float> box{0, 0, 0, 1, 1, 1};
  const std::vector<float> o{0, 0, 0}, e{1, 1, 1, 2, 2, 2};
  std::vector<std::uint32_t> masks(2);
  std::vector<float> bad_box{1, 0, 0, 0, 1, 1};
  EXPECT_THROW(rt::ray_box(runtime, {o, e, {}, bad_box}, masks), std::invalid_argument);
  std::vector<std::uint32_t> short_masks(1);
  EXPECT_THROW(rt::ray_box(runtime, {o, e, {}, box}, short_masks), std::invalid_argument);
  std::vector<float> nan_e{1, 1, std::nanf(""), 2, 2, 2};
  EXPECT_THROW(rt::ray_box(runtime, {o, nan_e, {}, box}, masks), std::invalid_argument);
  std::vector<float> many(6 * 33, 0.0f);
  EXPECT_THROW(rt::ray_box(runtime, {o, e, {}, many}, masks), std::invalid_argument);
  const std::vector<std::uint32_t> bad_groups{0, 3};
  EXPECT_THROW(rt::ray_box(runtime, {o, e, bad_groups, box}, masks), std::invalid_argument);
}

INSTANTIATE_TEST_SUITE_P(Backends, RayBox, ::testing::ValuesIn(test::backend_cases()), test::backend_case_name);

}  // namespace
}  // namespace gmmx
