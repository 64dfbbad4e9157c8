// Batched ray-tracing kernel: the brute-force double reference on random segments and the special
// cases (along axes, in face planes, through voxel corners, starting outside the grid, zero length),
// the batch semantics (at most one update per voxel, occupied wins, free samples clear their end,
// max range, clamping), bitwise parity across backends and thread counts, OctoMap as an outside
// oracle, and input validation.
#include <algorithm>
#include <array>
#include <cmath>
#include <span>
#include <vector>

#include <gtest/gtest.h>
#include <octomap/octomap.h>

#include "pipeline/gmm.h"
#include "pipeline/map/local_grid.h"
#include "reference/raytrace_reference.h"
#include "runtime/gmm_sample.h"
#include "runtime/raytrace.h"
#include "runtime/runtime.h"
#include "support/philox_words.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

/// Cells the segment passes within this distance (cell units) of are float decisions: the kernel
/// works in float32 cell coordinates (rounding ~1e-5 cells over a 100-cell grid), and OpenCL's
/// division may be off by 2.5 ulp.
constexpr double kGrazeEpsCells = 1e-3;

/// Counter-based uniforms (Random123 Philox), so every run and platform draws the same rays.
struct Philox : test::PhiloxWords {
  explicit Philox(std::uint32_t seed) : PhiloxWords(seed, 0x9E3779B9u) {}
};

struct Rays {
  std::vector<float> origins, ends;
  std::vector<std::uint8_t> occ;
  std::vector<std::uint32_t> groups;
  rt::RayBatch batch() const {
    rt::RayBatch b;
    b.origins_m = origins;
    b.endpoints_m = ends;
    b.occupied = occ;
    b.group_begin = groups;
    return b;
  }
  void add(const Eigen::Vector3f& e, bool o) {
    for (int a = 0; a < 3; ++a) ends.push_back(e[a]);
    occ.push_back(o ? 1 : 0);
  }
  void add_origin(const Eigen::Vector3f& o) {
    for (int a = 0; a < 3; ++a) origins.push_back(o[a]);
  }
};

rt::GridSpec test_grid() {
  rt::GridSpec g;
  g.origin_m = Eigen::Vector3f(-2.1f, -1.7f, -0.9f);  // deliberately off the 0.2 m lattice
  g.dims = Eigen::Vector3i(24, 20, 14);
  g.resolution_m = 0.2f;
  return g;
}

/// Rays of one kind from one origin; kinds cover the special cases.
Rays make_rays(Philox& rng, const rt::GridSpec& g, int kind, int count) {
  Rays r;
  const Eigen::Vector3f lo = g.origin_m - Eigen::Vector3f::Constant(1.0f);
  const Eigen::Vector3f hi = g.origin_m + g.resolution_m * g.dims.cast<float>() + Eigen::Vector3f::Constant(1.0f);
  auto uniform_point = [&] {
    return Eigen::Vector3f(rng.uniform(lo.x(), hi.x()), rng.uniform(lo.y(), hi.y()), rng.uniform(lo.z(), hi.z()));
  };
  auto lattice_point = [&] {  // a voxel corner of the grid
    const Eigen::Vector3i k(rng.below(g.dims.x() + 1), rng.below(g.dims.y() + 1), rng.below(g.dims.z() + 1));
    return Eigen::Vector3f(g.origin_m + g.resolution_m * k.cast<float>());
  };
  Eigen::Vector3f o = (kind == 2 || kind == 4) ? lattice_point() : uniform_point();
  r.add_origin(o);
  for (int i = 0; i < count; ++i) {
    Eigen::Vector3f e;
    switch (kind) {
      case 0:  // generic, from anywhere in and around the grid (many start outside)
        e = uniform_point();
        break;
      case 1: {  // along an axis
        e = o;
        const int a = rng.below(3);
        e[a] = rng.uniform(lo[a], hi[a]);
        break;
      }
      case 2:  // corner to corner: diagonals through voxel corners and along edges
        e = lattice_point();
        break;
      case 3:  // zero length
        e = o;
        break;
      case 4: {  // in a face plane: corner origin, end moved along one or two axes only
        e = o;
        const int a = rng.below(3);
        e[a] = rng.uniform(lo[a], hi[a]);
        break;
      }
      default: {  // short rays of up to 1 cell, close to voxel faces
        e = o + Eigen::Vector3f(rng.uniform(-0.2f, 0.2f), rng.uniform(-0.2f, 0.2f), rng.uniform(-0.2f, 0.2f));
        break;
      }
    }
    r.add(e, rng.uniform(0.0f, 1.0f) < 0.5f);
  }
  return r;
}

class Raytrace : public ::testing::TestWithParam<test::BackendCase> {};

TEST_P(Raytrace, MatchesBruteForceReference) {
  rt::Runtime runtime(GetParam().options);
  const rt::GridSpec g = test_grid();
  Philox rng(7);
  std::size_t cells_checked = 0, ambiguous = 0, marked = 0;
  const std::array<rt::CellBox, 3> three = {rt::CellBox{{0, 0, 0}, {8, 20, 14}}, rt::CellBox{{8, 0, 0}, {24, 7, 14}},
                                            rt::CellBox{{8, 7, 0}, {30, 25, 5}}};  // last one sticks out of the grid
  for (int round = 0; round < 72; ++round) {
    const int kind = round % 6;
    const Rays rays = make_rays(rng, g, kind, 30);
    const bool with_boxes = (round / 6) % 2 == 1;
    const float max_range = (round / 12) % 2 == 1 ? 1.5f : -1.0f;
    rt::RaytraceOptions opt;
    if (with_boxes) opt.boxes = three;
    opt.max_range_m = max_range;
    std::vector<std::uint32_t> marks;
    rt::raytrace_mark(runtime, rays.batch(), g, opt, marks);
    const auto ref = reference::raytrace_marks(rays.batch(), g, opt.boxes, max_range, kGrazeEpsCells);
    for (std::size_t i = 0; i < g.cell_count(); ++i) {
      const std::uint8_t m = rt::mark_of(marks, i);
      ++cells_checked;
      marked += m != 0;
      ambiguous += ref.lower[i] != ref.upper[i];
      if ((m & ref.lower[i]) != ref.lower[i]) {
        for (std::size_t k = 0; k < rays.occ.size(); ++k) {
          Rays one;
          one.origins = rays.origins;
          one.add({rays.ends[3 * k], rays.ends[3 * k + 1], rays.ends[3 * k + 2]}, rays.occ[k] != 0);
          const auto r1 = reference::raytrace_marks(one.batch(), g, opt.boxes, max_range, kGrazeEpsCells);
          if (r1.lower[i]) {
            const Eigen::Vector3f s = (Eigen::Vector3f(rays.origins[0], rays.origins[1], rays.origins[2]) - g.origin_m) / g.resolution_m;
            const Eigen::Vector3f e = (Eigen::Vector3f(rays.ends[3 * k], rays.ends[3 * k + 1], rays.ends[3 * k + 2]) - g.origin_m) / g.resolution_m;
            std::printf("ray %zu s=(%.7f %.7f %.7f) e=(%.7f %.7f %.7f) occ %d cell (%zu %zu %zu)\n", k, double(s.x()), double(s.y()), double(s.z()), double(e.x()), double(e.y()), double(e.z()),
                        rays.occ[k], i % 24, (i / 24) % 20, i / 480);
          }
        }
      }
      ASSERT_EQ(m & ref.lower[i], ref.lower[i]) << "kind " << kind << " round " << round << " cell " << i
                                                << ": a mark the segment requires is missing";
      ASSERT_EQ(m & ~ref.upper[i], 0) << "kind " << kind << " round " << round << " cell " << i
                                      << ": marked a cell the segment does not touch";
    }
  }
  EXPECT_GT(marked, 5000u);  // the comparison is not vacuous
  RecordProperty("ambiguous_cells", static_cast<int>(ambiguous));
  std::printf("checked %zu cells, %zu marked, %zu grazed (float decisions)\n", cells_checked, marked, ambiguous);
}

TEST_P(Raytrace, SmallBoxesMatchBruteForceReference) {
  // Small boxes, far from the grid's edges (like a recenter's novel slabs), with and without max range.
  rt::Runtime runtime(GetParam().options);
  const rt::GridSpec g = test_grid();
  Philox rng(17);
  const std::array<rt::CellBox, 2> small = {rt::CellBox{{2, 3, 4}, {6, 9, 7}}, rt::CellBox{{10, 0, 0}, {12, 20, 14}}};
  std::size_t marked = 0;
  for (int round = 0; round < 36; ++round) {
    const int kind = round % 6;
    const Rays rays = make_rays(rng, g, kind, 40);
    rt::RaytraceOptions opt;
    opt.boxes = small;
    opt.max_range_m = round % 2 == 1 ? 1.5f : -1.0f;
    std::vector<std::uint32_t> marks;
    rt::raytrace_mark(runtime, rays.batch(), g, opt, marks);
    const auto ref = reference::raytrace_marks(rays.batch(), g, opt.boxes, opt.max_range_m, kGrazeEpsCells);
    for (std::size_t i = 0; i < g.cell_count(); ++i) {
      const std::uint8_t m = rt::mark_of(marks, i);
      marked += m != 0;
      ASSERT_EQ(m & ref.lower[i], ref.lower[i]) << "kind " << kind << " round " << round << " cell " << i;
      ASSERT_EQ(m & ~ref.upper[i], 0) << "kind " << kind << " round " << round << " cell " << i;
    }
  }
  EXPECT_GT(marked, 500u);  // not vacuous (816 marks over the 36 rounds)
}

TEST_P(Raytrace, GenericRaysMatchReferenceExactly) {
  // Random rays in general position never graze a voxel within kGrazeEpsCells except by chance, so
  // lower == upper almost everywhere and the kernel must reproduce the exact voxel set.
  rt::Runtime runtime(GetParam().options);
  const rt::GridSpec g = test_grid();
  Philox rng(11);
  std::size_t exact = 0, total = 0;
  for (int round = 0; round < 20; ++round) {
    const Rays rays = make_rays(rng, g, 0, 8);
    std::vector<std::uint32_t> marks;
    rt::raytrace_mark(runtime, rays.batch(), g, {}, marks);
    const auto ref = reference::raytrace_marks(rays.batch(), g, {}, -1.0, kGrazeEpsCells);
    for (std::size_t i = 0; i < g.cell_count(); ++i) {
      if (ref.lower[i] != ref.upper[i]) continue;
      ++total;
      exact += rt::mark_of(marks, i) == ref.lower[i];
    }
  }
  EXPECT_EQ(exact, total);
}

TEST_P(Raytrace, FacePlaneRayTakesTheUpperCell) {
  // A ray exactly in the plane y = k (a cell face) follows the half-open convention: cells with iy = k.
  rt::Runtime runtime(GetParam().options);
  rt::GridSpec g;
  g.origin_m = Eigen::Vector3f::Zero();
  g.dims = Eigen::Vector3i(10, 10, 10);
  g.resolution_m = 0.25f;  // exact in binary, so the plane is exact in float
  Rays r;
  r.origins = {0.1f, 1.0f, 0.6f};
  r.add(Eigen::Vector3f(2.4f, 1.0f, 0.6f), true);
  std::vector<std::uint32_t> marks;
  rt::raytrace_mark(runtime, r.batch(), g, {}, marks);
  for (int x = 0; x < 10; ++x) {
    const std::size_t lin = static_cast<std::size_t>(x + 10 * (4 + 10 * 2));
    EXPECT_EQ(rt::mark_of(marks, lin), x == 9 ? rt::kMarkOccupied : rt::kMarkFree) << "x " << x;
  }
  std::size_t total = 0;
  for (std::size_t i = 0; i < g.cell_count(); ++i) total += rt::mark_of(marks, i) != 0;
  EXPECT_EQ(total, 10u);
}

TEST_P(Raytrace, BatchSemantics) {
  rt::Runtime runtime(GetParam().options);
  LocalGridConfig cfg;
  cfg.size_m = Eigen::Vector3f(4.0f, 4.0f, 4.0f);
  LocalGrid grid(cfg, SensorModel{}, Eigen::Vector3d(0.1, 0.1, 0.1));  // cells [-2, 2) per axis at 0.2 m
  const rt::LogOddsParams p = grid.log_odds_params();
  auto cell = [&](float x, float y, float z) { return grid.spec().linear(grid.spec().cell_of({x, y, z}).x(),
                                                                        grid.spec().cell_of({x, y, z}).y(),
                                                                        grid.spec().cell_of({x, y, z}).z()); };
  Rays r;
  r.origins = {0.05f, 0.05f, 0.05f};
  for (int i = 0; i < 10; ++i) r.add({1.05f, 0.05f, 0.05f}, true);  // ten hits in one voxel
  r.add({1.85f, 0.05f, 0.05f}, false);                              // free sample through that voxel
  r.add({0.05f, 1.05f, 0.05f}, false);                              // free sample: its end is cleared
  r.add({0.05f, 0.05f, 1.85f}, true);                               // beyond max range: no hit
  for (int batch = 1; batch <= 12; ++batch) {
    const rt::RaytraceStats st = grid.insert(runtime, r.batch(), {}, 1.2f);
    const auto v = grid.view();
    const float expect_hit = std::min(p.clamp_max, static_cast<float>(batch) * p.hit);
    const float expect_miss = std::max(p.clamp_min, static_cast<float>(batch) * p.miss);
    EXPECT_FLOAT_EQ(v.log_odds[cell(1.05f, 0.05f, 0.05f)], expect_hit) << "batch " << batch;  // once per batch, occupied wins
    EXPECT_FLOAT_EQ(v.log_odds[cell(0.65f, 0.05f, 0.05f)], expect_miss);
    EXPECT_FLOAT_EQ(v.log_odds[cell(0.05f, 1.05f, 0.05f)], expect_miss);   // free end cleared
    EXPECT_FLOAT_EQ(v.log_odds[cell(0.05f, 0.05f, 1.15f)], expect_miss);   // cut at 1.2 m: free to there
    EXPECT_FALSE(v.known(cell(0.05f, 0.05f, 1.45f)));                      // nothing beyond max range
    EXPECT_FALSE(v.known(cell(1.85f, 0.05f, 0.05f)));                      // free ray cut at 1.2 m too
    EXPECT_EQ(st.cells_occupied, 1u);
    EXPECT_EQ(st.rays, r.occ.size());
  }
  EXPECT_EQ(grid.view().classify(cell(1.05f, 0.05f, 0.05f)), CellClass::Occupied);
  EXPECT_EQ(grid.view().classify(cell(0.45f, 0.05f, 0.05f)), CellClass::Free);
}

TEST_P(Raytrace, GroupsAndPerRayOriginsAgree) {
  // The same rays given as groups, as one origin per ray, and ray by ray give the same grid.
  rt::Runtime runtime(GetParam().options);
  const rt::GridSpec g = test_grid();
  Philox rng(3);
  Rays grouped;
  grouped.groups.push_back(0);
  Rays per_ray;
  for (int k = 0; k < 4; ++k) {
    const Rays part = make_rays(rng, g, 0, 50);
    grouped.origins.insert(grouped.origins.end(), part.origins.begin(), part.origins.end());
    grouped.ends.insert(grouped.ends.end(), part.ends.begin(), part.ends.end());
    grouped.occ.insert(grouped.occ.end(), part.occ.begin(), part.occ.end());
    grouped.groups.push_back(static_cast<std::uint32_t>(grouped.occ.size()));
    for (std::size_t i = 0; i < part.occ.size(); ++i) {
      per_ray.origins.insert(per_ray.origins.end(), part.origins.begin(), part.origins.end());
      per_ray.add({part.ends[3 * i], part.ends[3 * i + 1], part.ends[3 * i + 2]}, part.occ[i] != 0);
    }
  }
  std::vector<std::uint32_t> a, b;
  rt::raytrace_mark(runtime, grouped.batch(), g, {}, a);
  rt::raytrace_mark(runtime, per_ray.batch(), g, {}, b);
  EXPECT_EQ(a, b);
  std::vector<std::uint32_t> ored(a.size(), 0u);
  for (std::size_t i = 0; i < per_ray.occ.size(); ++i) {
    Rays one;
    one.origins.assign(per_ray.origins.begin() + 3 * static_cast<std::ptrdiff_t>(i), per_ray.origins.begin() + 3 * static_cast<std::ptrdiff_t>(i) + 3);
    one.add({per_ray.ends[3 * i], per_ray.ends[3 * i + 1], per_ray.ends[3 * i + 2]}, per_ray.occ[i] != 0);
    std::vector<std::uint32_t> m;
    rt::raytrace_mark(runtime, one.batch(), g, {}, m);
    for (std::size_t w = 0; w < m.size(); ++w) ored[w] |= m[w];
    if (i > 40) break;  // a prefix is enough: the OR of single-ray marks is what batching must equal
  }
  Rays prefix;
  prefix.origins.assign(per_ray.origins.begin(), per_ray.origins.begin() + 3 * 42);
  prefix.ends.assign(per_ray.ends.begin(), per_ray.ends.begin() + 3 * 42);
  prefix.occ.assign(per_ray.occ.begin(), per_ray.occ.begin() + 42);
  std::vector<std::uint32_t> c;
  rt::raytrace_mark(runtime, prefix.batch(), g, {}, c);
  EXPECT_EQ(c, ored);
}

/// A large random batch (a 20 x 20 x 12 m grid at 0.2 m, 5 m rays) on a given runtime.
void big_batch(rt::Runtime& runtime, std::vector<float>& lo, std::vector<std::uint8_t>& ob) {
  LocalGrid grid;
  Philox rng(99);
  Rays r;
  r.groups.push_back(0);
  for (int s = 0; s < 5; ++s) {
    const Eigen::Vector3f o(rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-1, 1));
    r.add_origin(o);
    for (int i = 0; i < 6000; ++i) {
      Eigen::Vector3f d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.4f, 0.4f));
      d = d.normalized() * rng.uniform(0.0f, 6.0f);
      r.add(o + d, rng.uniform(0, 1) < 0.7f);
    }
    r.groups.push_back(static_cast<std::uint32_t>(r.occ.size()));
  }
  for (int rep = 0; rep < 3; ++rep) grid.insert(runtime, r.batch(), {}, 5.0f);
  lo.assign(grid.log_odds().begin(), grid.log_odds().end());
  ob.assign(grid.observed().begin(), grid.observed().end());
}

TEST_P(Raytrace, BitwiseEqualAcrossBackendsAndThreadCounts) {
  rt::Runtime cpu1(test::cpu_options(1));
  std::vector<float> lo_ref, lo;
  std::vector<std::uint8_t> ob_ref, ob;
  big_batch(cpu1, lo_ref, ob_ref);
  rt::Runtime runtime(GetParam().options);
  big_batch(runtime, lo, ob);
  EXPECT_EQ(ob, ob_ref);
  EXPECT_EQ(lo, lo_ref);
  std::size_t known = 0;
  for (auto v : ob) known += v;
  EXPECT_GT(known, 50000u);
}

/// GMM components around a few sensor origins, as rt::SampleRays wants them: one call of
/// add(mean, variance, samples, origin, occupied) per component.
struct SampleScene {
  std::vector<float> factors, origin_xyz;
  std::vector<std::uint64_t> keys;
  std::vector<std::uint32_t> offsets{0}, origin_of;
  std::vector<std::uint8_t> occupied_of;
  explicit SampleScene(std::span<const Eigen::Vector3f> origins) {
    for (const auto& o : origins) origin_xyz.insert(origin_xyz.end(), {o.x(), o.y(), o.z()});
  }
  void add(const Eigen::Vector3f& mean, float variance, std::uint32_t samples, std::uint32_t origin, bool occupied) {
    GaussianComponent c{};
    c.set_mean(mean);
    c.set_cov(Eigen::Matrix3f::Identity() * variance);
    rt::append_sample_factors(c.mean, c.cov, factors);
    const auto m = static_cast<std::uint32_t>(origin_of.size());
    keys.push_back((std::uint64_t{m} << 32) | m);
    offsets.push_back(offsets.back() + samples);
    origin_of.push_back(origin);
    occupied_of.push_back(occupied ? 1 : 0);
  }
  rt::SampleBatch batch(std::uint64_t seed) const { return rt::SampleBatch{factors, keys, offsets, seed}; }
};

TEST_P(Raytrace, SampleRaysEqualSampledBatch) {
  // raytrace_insert_samples (CPU: drawn and traced in one pass) gives bitwise the grid of
  // gmm_sample into a buffer + raytrace_insert on the same backend (the CPU reference on 1 thread),
  // with and without boxes and a maximum range. (Sampling parity across backends: test_gmm_sample.)
  Philox rng(21);
  const Eigen::Vector3f origins[3] = {{0.1f, -0.2f, 0.05f}, {1.3f, 0.4f, -0.1f}, {-0.7f, 0.9f, 0.2f}};
  SampleScene scene(origins);
  for (std::uint32_t m = 0; m < 40; ++m) {
    const Eigen::Vector3f d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.3f, 0.3f));
    const Eigen::Vector3f mean = origins[m % 3] + rng.uniform(0.5f, 4.0f) * d.normalized();
    // Uneven counts across lane groups.
    scene.add(mean, rng.uniform(0.005f, 0.05f), 50 + 37 * (m % 5), m % 3, m % 4 != 0);
  }
  const rt::SampleBatch sb = scene.batch(5);
  const auto& [factors, origin_xyz, keys, offsets, origin_of, occupied_of] = scene;
  const std::array<rt::CellBox, 2> two = {rt::CellBox{{0, 0, 0}, {9, 20, 14}}, rt::CellBox{{9, 4, 3}, {24, 12, 9}}};
  rt::Runtime cpu1(test::cpu_options(1));
  rt::Runtime runtime(GetParam().options);
  const rt::GridSpec g = test_grid();
  const rt::LogOddsParams params;
  for (int variant = 0; variant < 3; ++variant) {
    rt::RaytraceOptions opt;
    if (variant >= 1) opt.boxes = two;
    if (variant == 2) opt.max_range_m = 2.0f;
    // Reference: the samples drawn into a buffer, traced as a grouped batch.
    rt::Runtime& ref = GetParam().options.backend == rt::BackendChoice::Cpu ? cpu1 : runtime;
    std::vector<float> ends(3 * sb.sample_count());
    rt::gmm_sample(ref, sb, ends);
    std::vector<float> per_component(3 * origin_of.size());
    std::vector<std::uint8_t> occ(sb.sample_count());
    for (std::size_t m = 0; m < origin_of.size(); ++m) {
      for (int a = 0; a < 3; ++a) per_component[3 * m + a] = origin_xyz[3 * origin_of[m] + a];
      for (std::uint32_t i = offsets[m]; i < offsets[m + 1]; ++i) occ[i] = occupied_of[m];
    }
    rt::RayBatch batch;
    batch.origins_m = per_component;
    batch.endpoints_m = ends;
    batch.occupied = occ;
    batch.group_begin = offsets;
    std::vector<float> lo_ref(g.cell_count(), 0.0f), lo(g.cell_count(), 0.0f);
    std::vector<std::uint8_t> ob_ref(g.cell_count(), 0), ob(g.cell_count(), 0);
    const auto st_ref = rt::raytrace_insert(ref, batch, g, {lo_ref.data(), ob_ref.data()}, params, opt);
    const rt::SampleRays rays{sb, origin_xyz, origin_of, occupied_of};
    const auto st = rt::raytrace_insert_samples(runtime, rays, g, {lo.data(), ob.data()}, params, opt);
    EXPECT_EQ(ob, ob_ref) << "variant " << variant;
    EXPECT_EQ(lo, lo_ref) << "variant " << variant;
    EXPECT_EQ(st.rays, st_ref.rays);
    EXPECT_EQ(st.cells_free, st_ref.cells_free);
    EXPECT_EQ(st.cells_occupied, st_ref.cells_occupied);
    EXPECT_GT(st.cells_free, 100u);
    EXPECT_GT(st.cells_occupied, 20u);
  }
  // Malformed per-component spans and origin indices are refused.
  std::vector<float> lo(g.cell_count()), dummy_origin{0, 0, 0};
  std::vector<std::uint8_t> ob(g.cell_count());
  std::vector<std::uint32_t> bad_origin = origin_of;
  bad_origin[3] = 3;
  EXPECT_THROW(rt::raytrace_insert_samples(runtime, rt::SampleRays{sb, origin_xyz, bad_origin, occupied_of}, g,
                                           {lo.data(), ob.data()}, params),
               std::invalid_argument);
  const std::vector<std::uint8_t> short_occ(occupied_of.begin(), occupied_of.end() - 1);
  EXPECT_THROW(rt::raytrace_insert_samples(runtime, rt::SampleRays{sb, origin_xyz, origin_of, short_occ}, g,
                                           {lo.data(), ob.data()}, params),
               std::invalid_argument);
}

/// Cells a ray visits through the whole grid, in order along it: the plain kernel's cells of that one
/// ray (raytrace_mark), sorted by where the segment enters each cell (in double).
std::vector<std::uint32_t> cells_along(rt::Runtime& runtime, const rt::GridSpec& g, const Eigen::Vector3f& o,
                                       const Eigen::Vector3f& e) {
  Rays one;
  one.add_origin(o);
  one.add(e, false);
  std::vector<std::uint32_t> marks;
  rt::raytrace_mark(runtime, one.batch(), g, {}, marks);
  std::vector<std::pair<double, std::uint32_t>> cells;
  const Eigen::Vector3d od = o.cast<double>(), d = (e - o).cast<double>();
  for (std::uint32_t i = 0; i < g.cell_count(); ++i) {
    if (((marks[i >> 4] >> (2 * (i & 15))) & 3u) == 0u) continue;
    const Eigen::Vector3i c(static_cast<int>(i % g.dims.x()), static_cast<int>((i / g.dims.x()) % g.dims.y()),
                            static_cast<int>(i / (g.dims.x() * g.dims.y())));
    const Eigen::Vector3d lo = g.origin_m.cast<double>() + double(g.resolution_m) * c.cast<double>();
    double t0 = 0.0;
    for (int a = 0; a < 3; ++a) {
      if (d[a] == 0.0) continue;
      const double ta = (lo[a] - od[a]) / d[a], tb = (lo[a] + double(g.resolution_m) - od[a]) / d[a];
      t0 = std::max(t0, std::min(ta, tb));
    }
    cells.emplace_back(t0, i);
  }
  std::sort(cells.begin(), cells.end());
  std::vector<std::uint32_t> out;
  for (const auto& [t, i] : cells) out.push_back(i);
  return out;
}

TEST_P(Raytrace, StoppingSampleRaysMatchAWalkAlongEachRay) {
  // free_stops_at_occupied: each ray, walked from its origin, marks cells free up to the first cell
  // that the grid holds occupied or that an occupied sample of the batch ends in; an occupied
  // sample's end cell is marked occupied all the same; only cells of the boxes are marked.
  // Reference: every ray's cells in order (cells_along), the barrier and boxes applied by hand.
  Philox rng(33);
  const Eigen::Vector3f origins[2] = {{0.1f, -0.2f, 0.05f}, {1.3f, 0.4f, -0.1f}};
  SampleScene scene(origins);
  for (std::uint32_t m = 0; m < 24; ++m) {
    const Eigen::Vector3f d(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.3f, 0.3f));
    // Occupied components near the origins (surfaces), free ones farther out, behind them.
    const bool occ = m % 3 != 0;
    const Eigen::Vector3f mean = origins[m % 2] + (occ ? rng.uniform(0.6f, 1.6f) : rng.uniform(1.8f, 3.0f)) * d.normalized();
    scene.add(mean, rng.uniform(0.01f, 0.2f), 40 + 13 * (m % 4), m % 2, occ);
  }
  const rt::SampleBatch sb = scene.batch(9);
  const auto& [factors, origin_xyz, keys, offsets, origin_of, occupied_of] = scene;
  rt::Runtime cpu1(test::cpu_options(1));
  rt::Runtime runtime(GetParam().options);
  const rt::GridSpec g = test_grid();
  const rt::LogOddsParams params;
  std::vector<float> ends(3 * sb.sample_count());
  rt::gmm_sample(cpu1, sb, ends);
  const std::array<rt::CellBox, 2> two = {rt::CellBox{{0, 0, 0}, {9, 20, 14}}, rt::CellBox{{14, 4, 3}, {24, 12, 9}}};
  for (int variant = 0; variant < 3; ++variant) {
    rt::RaytraceOptions opt;
    opt.free_stops_at_occupied = true;
    if (variant >= 1) opt.boxes = two;
    // The grid before: a slab of occupied cells (variant 2) that stops rays it lies across.
    std::vector<float> lo(g.cell_count(), 0.0f);
    std::vector<std::uint8_t> ob(g.cell_count(), 0);
    if (variant == 2)
      for (int z = 0; z < g.dims.z(); ++z)
        for (int y = 0; y < g.dims.y(); ++y) {
          const std::size_t i = static_cast<std::size_t>(15 + g.dims.x() * (y + g.dims.y() * z));
          lo[i] = 1.0f;
          ob[i] = 1;
        }
    std::vector<float> lo_ref = lo;
    std::vector<std::uint8_t> ob_ref = ob;
    // Reference marks.
    auto in_boxes = [&](std::uint32_t i) {
      if (opt.boxes.empty()) return true;
      const Eigen::Vector3i c(static_cast<int>(i % g.dims.x()), static_cast<int>((i / g.dims.x()) % g.dims.y()),
                              static_cast<int>(i / (g.dims.x() * g.dims.y())));
      for (const auto& b : opt.boxes)
        if ((c.array() >= b.lo.array()).all() && (c.array() < b.hi.array()).all()) return true;
      return false;
    };
    std::vector<std::uint8_t> barrier(g.cell_count(), 0), marks(g.cell_count(), 0);
    for (std::size_t i = 0; i < g.cell_count(); ++i) barrier[i] = ob[i] != 0 && lo[i] > 0.0f;
    auto end_cell = [&](const Eigen::Vector3f& o, const Eigen::Vector3f& p) -> long {
      // As the kernel computes it: (o + (p - o) - origin) / res, floored.
      const Eigen::Vector3f d = p - o;
      const float inv = 1.0f / g.resolution_m;
      const Eigen::Vector3i k(static_cast<int>(std::floor((o.x() + d.x() - g.origin_m.x()) * inv)),
                              static_cast<int>(std::floor((o.y() + d.y() - g.origin_m.y()) * inv)),
                              static_cast<int>(std::floor((o.z() + d.z() - g.origin_m.z()) * inv)));
      if ((k.array() < 0).any() || (k.array() >= g.dims.array()).any()) return -1;
      return k.x() + g.dims.x() * (k.y() + g.dims.y() * k.z());
    };
    for (std::size_t m = 0; m < origin_of.size(); ++m) {
      if (!occupied_of[m]) continue;
      const Eigen::Vector3f o = origins[origin_of[m]];
      for (std::uint32_t j = offsets[m]; j < offsets[m + 1]; ++j) {
        const long c = end_cell(o, Eigen::Vector3f(ends[3 * j], ends[3 * j + 1], ends[3 * j + 2]));
        if (c >= 0) barrier[static_cast<std::size_t>(c)] = 1;
      }
    }
    std::size_t stopped = 0;
    for (std::size_t m = 0; m < origin_of.size(); ++m) {
      const Eigen::Vector3f o = origins[origin_of[m]];
      for (std::uint32_t j = offsets[m]; j < offsets[m + 1]; ++j) {
        const Eigen::Vector3f p(ends[3 * j], ends[3 * j + 1], ends[3 * j + 2]);
        const long ec = occupied_of[m] ? end_cell(o, p) : -1;
        const std::vector<std::uint32_t> cells = cells_along(cpu1, g, o, p);
        for (std::uint32_t c : cells) {
          const bool occupied_end = static_cast<long>(c) == ec;
          if (!occupied_end && barrier[c]) {
            ++stopped;
            if (ec >= 0 && in_boxes(static_cast<std::uint32_t>(ec))) marks[static_cast<std::size_t>(ec)] |= 2;
            break;
          }
          if (in_boxes(c)) marks[c] |= occupied_end ? 2 : 1;
        }
      }
    }
    reference::apply_marks(marks, lo_ref, ob_ref, params);
    const rt::SampleRays rays{sb, origin_xyz, origin_of, occupied_of};
    rt::raytrace_insert_samples(runtime, rays, g, {lo.data(), ob.data()}, params, opt);
    EXPECT_GT(stopped, 200u) << "variant " << variant << ": the scene must stop rays";
    EXPECT_EQ(ob, ob_ref) << "variant " << variant;
    EXPECT_EQ(lo, lo_ref) << "variant " << variant;
  }
  // Without surfaces (only free components, an empty grid) the stopping walk marks what the plain one does.
  std::vector<std::uint8_t> all_free(occupied_of.size(), 0);
  const rt::SampleRays rays{sb, origin_xyz, origin_of, all_free};
  for (int variant = 0; variant < 2; ++variant) {
    rt::RaytraceOptions plain, stop;
    if (variant == 1) plain.boxes = stop.boxes = two;
    stop.free_stops_at_occupied = true;
    std::vector<float> la(g.cell_count(), 0.0f), lb(g.cell_count(), 0.0f);
    std::vector<std::uint8_t> oa(g.cell_count(), 0), obb(g.cell_count(), 0);
    rt::raytrace_insert_samples(runtime, rays, g, {la.data(), oa.data()}, params, plain);
    rt::raytrace_insert_samples(runtime, rays, g, {lb.data(), obb.data()}, params, stop);
    EXPECT_EQ(oa, obb) << "variant " << variant;
    EXPECT_EQ(la, lb) << "variant " << variant;
  }
}

TEST_P(Raytrace, RejectsBadInput) {
  rt::Runtime runtime(GetParam().options);
  const rt::GridSpec g = test_grid();
  std::vector<std::uint32_t> marks;
  Rays r;
  r.origins = {0, 0, 0};
  r.add({1, 1, 1}, true);
  r.ends[1] = std::nanf("");
  EXPECT_THROW(rt::raytrace_mark(runtime, r.batch(), g, {}, marks), std::invalid_argument);
  r.ends[1] = INFINITY;
  EXPECT_THROW(rt::raytrace_mark(runtime, r.batch(), g, {}, marks), std::invalid_argument);
  r.ends[1] = 1;
  r.occ.push_back(1);  // flag count mismatch
  EXPECT_THROW(rt::raytrace_mark(runtime, r.batch(), g, {}, marks), std::invalid_argument);
  r.occ.pop_back();
  r.groups = {0, 2};  // past the ray count
  EXPECT_THROW(rt::raytrace_mark(runtime, r.batch(), g, {}, marks), std::invalid_argument);
  r.groups.clear();
  std::vector<rt::CellBox> many(rt::kMaxRaytraceBoxes + 1, g.whole());
  rt::RaytraceOptions opt;
  opt.boxes = many;
  EXPECT_THROW(rt::raytrace_mark(runtime, r.batch(), g, opt, marks), std::invalid_argument);
  rt::GridSpec bad = g;
  bad.resolution_m = 0.0f;
  EXPECT_THROW(rt::raytrace_mark(runtime, r.batch(), bad, {}, marks), std::invalid_argument);
  bad = g;
  bad.dims.z() = 0;
  EXPECT_THROW(rt::raytrace_mark(runtime, r.batch(), bad, {}, marks), std::invalid_argument);
  r.origins.clear();
  EXPECT_THROW(rt::raytrace_mark(runtime, r.batch(), g, {}, marks), std::invalid_argument);
  // Empty batch: valid, nothing marked.
  Rays empty;
  rt::raytrace_mark(runtime, empty.batch(), g, {}, marks);
  EXPECT_EQ(marks.size(), rt::mark_word_count(g));
  for (auto w : marks) EXPECT_EQ(w, 0u);
  EXPECT_THROW(rt::LogOddsParams::from_probabilities(0.4, 0.7, 0.12, 0.97), std::invalid_argument);
}

INSTANTIATE_TEST_SUITE_P(Backends, Raytrace, ::testing::ValuesIn(test::backend_cases()), test::backend_case_name);

/// Cells whose class differs from OctoMap's, apart from those explained by the max-range cut below,
/// may be at most this fraction of the cells either map knows. They come from OctoMap's
/// computeRayKeys walking in double from the origin with its own tie-breaking, so where a ray passes
/// within rounding of a voxel edge or corner it picks the other neighbour, and its length-based stop
/// can end a walk one voxel early or late. Measured here: about 0.3%.
constexpr double kOctomapMismatchFraction = 0.01;
/// Documented difference: a ray cut at max range R is a free sample in gmmx, which clears its whole
/// segment including the voxel of the cut end; OctoMap leaves that voxel out. Such cells (gmmx free,
/// OctoMap unknown) lie within one voxel diagonal of the sphere of radius R around a scan origin.
constexpr double kVoxelDiagonal = 0.2 * 1.7320508;

TEST(RaytraceOracle, AgreesWithOctomapInsertPointCloud) {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  rt::Runtime runtime(o);
  LocalGridConfig cfg;
  cfg.size_m = Eigen::Vector3f(12.0f, 12.0f, 6.0f);
  cfg.resolution_m = 0.2f;
  LocalGrid grid(cfg, SensorModel{}, Eigen::Vector3d(0.0, 0.0, 0.0));  // lattice anchor 0: boundaries coincide with OctoMap's
  octomap::OcTree tree(0.2);
  Philox rng(5);
  const float max_range = 4.5f;
  std::size_t truncated_ends = 0;
  std::vector<Eigen::Vector3f> origins;
  for (int scan = 0; scan < 6; ++scan) {
    const Eigen::Vector3f origin(rng.uniform(-1.5f, 1.5f), rng.uniform(-1.5f, 1.5f), rng.uniform(-0.5f, 0.5f));
    origins.push_back(origin);
    Rays r;
    r.add_origin(origin);
    octomap::Pointcloud cloud;
    // A room: walls at |x| = 5.1, |y| = 4.7, floor z = -2.3, ceiling z = 2.5; beams in a sphere.
    for (int i = 0; i < 4000; ++i) {
      const float az = rng.uniform(0.0f, 6.2831853f), el = rng.uniform(-0.9f, 0.9f);
      const Eigen::Vector3f d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      float t = 1e9f;
      const float walls[3][2] = {{-5.1f, 5.1f}, {-4.7f, 4.7f}, {-2.3f, 2.5f}};
      for (int a = 0; a < 3; ++a) {
        if (d[a] > 1e-6f) t = std::min(t, (walls[a][1] - origin[a]) / d[a]);
        if (d[a] < -1e-6f) t = std::min(t, (walls[a][0] - origin[a]) / d[a]);
      }
      const Eigen::Vector3f p = origin + t * d;
      r.add(p, true);
      cloud.push_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
      truncated_ends += t > max_range;
    }
    grid.insert(runtime, r.batch(), {}, max_range);
    tree.insertPointCloud(cloud, octomap::point3d(origin.x(), origin.y(), origin.z()), max_range, false, false);
  }
  const GridView v = grid.view();
  std::size_t known_either = 0, mismatch = 0, cut_end = 0, cut_end_unexplained = 0;
  for (int z = 0; z < v.spec.dims.z(); ++z) {
    for (int y = 0; y < v.spec.dims.y(); ++y) {
      for (int x = 0; x < v.spec.dims.x(); ++x) {
        const Eigen::Vector3f c = v.spec.center_of(x, y, z);
        const octomap::OcTreeNode* n = tree.search(static_cast<double>(c.x()), static_cast<double>(c.y()), static_cast<double>(c.z()));
        const CellClass theirs = !n ? CellClass::Unknown : (tree.isNodeOccupied(n) ? CellClass::Occupied : CellClass::Free);
        const CellClass ours = v.classify(v.spec.linear(x, y, z));
        if (ours == CellClass::Unknown && theirs == CellClass::Unknown) continue;
        ++known_either;
        if (ours == theirs) continue;
        if (ours == CellClass::Free && theirs == CellClass::Unknown) {
          bool near_sphere = false;
          for (const auto& so : origins) {
            near_sphere |= std::abs(static_cast<double>((c - so).norm()) - static_cast<double>(max_range)) <= kVoxelDiagonal;
          }
          if (near_sphere) {
            ++cut_end;
          } else {
            ++cut_end_unexplained;
            ++mismatch;
          }
          continue;
        }
        ++mismatch;
      }
    }
  }
  const double fraction = static_cast<double>(mismatch) / static_cast<double>(known_either);
  std::printf("OctoMap oracle: %zu known cells, %zu differ by tracing (%.4f%%, %zu of them free-vs-unknown away from the "
              "max-range sphere), %zu cut-end voxels (%zu rays cut at max range)\n",
              known_either, mismatch, 100.0 * fraction, cut_end_unexplained, cut_end, truncated_ends);
  EXPECT_GT(known_either, 20000u);
  EXPECT_GT(cut_end, 0u);  // the max-range difference is exercised
  EXPECT_LT(fraction, kOctomapMismatchFraction);
}

}  // namespace
}  // namespace gmmx
