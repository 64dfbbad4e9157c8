// Reconstruction of occupancy from the GMM map: novel boxes after a recenter touch only novel cells
// and agree with a full reconstruction at the new pose; MCG insertion samples N points and is
// deterministic; and the round trip real scan -> fit -> link encode/decode -> reconstruct scores a
// ROC AUC against the grid ray traced from the raw scan (Fig. 6) above a floor.
#include <cstdio>
#include <random>

#include <gtest/gtest.h>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/gmm_map.h"
#include "pipeline/map/link.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/map/roc.h"
#include "pipeline/mapping/fit_scan.h"
#include "pipeline/mapping/synthetic_scan.h"
#include "pipeline/planner/planner.h"
#include "pipeline/sim/lidar.h"
#include "pipeline/sim/ray_caster.h"
#include "pipeline/sim/reachable.h"
#include "pipeline/sim/world.h"
#include "runtime/csqmi.h"
#include "runtime/runtime.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

/// The AUC floors of the round trip. Measured: see the test's printout and docs/map.md; the floors
/// sit well below those values so only a real regression (lost components, wrong frames, samples
/// traced to the wrong origin) fails: a shuffled or empty reconstruction scores about 0.5.
constexpr double kRoundTripAucFloorHdl32 = 0.90;  // measured 0.959
constexpr double kRoundTripAucFloorFr079 = 0.90;  // measured 0.974
/// Fraction of novel cells whose class may differ between novel-box and full reconstruction: the
/// submap of a thin novel slab drops components whose segment to the mean misses the slab (grown by
/// box_margin_m) though some of their samples' rays cross it.
constexpr double kNovelVsFullMaxDisagreement = 0.02;

rt::Runtime cpu_runtime() { return rt::Runtime(rt::RuntimeOptions{rt::BackendChoice::Cpu, -1, 0, false, true}); }

/// Keyframes fitted on synthetic room scans taken at a few positions (the scan is in the sensor
/// frame; translating T_W_S moves the room with the sensor, which is fine for a map test).
GmmMap synthetic_map(rt::Runtime& runtime, int count) {
  GmmMap map;
  mapping::MappingConfig cfg;
  for (int i = 0; i < count; ++i) {
    mapping::SyntheticScanConfig sc;
    sc.seed = std::uint64_t(i + 1);
    Frame f = mapping::synthetic_scan(sc);
    f.T_W_S.translation() = Eigen::Vector3d(3.0 * i, 0.5 * i, 0.0);
    f.t = i;
    const auto fit = mapping::fit_scan(runtime, f, SensorModel{}, cfg);
    map.add(fit.keyframe(f, std::uint64_t(i)));
  }
  return map;
}

TEST(Reconstruction, NovelBoxesTouchOnlyNovelCellsAndMatchAFullReconstruction) {
  auto runtime = cpu_runtime();
  const GmmMap map = synthetic_map(runtime, 3);
  LocalGridConfig gc;
  gc.size_m = {12.0f, 12.0f, 6.0f};
  LocalGrid moving(gc, SensorModel{}, Eigen::Vector3d(1.0, 0.0, 0.0));
  const auto s0 = reconstruct_region(runtime, map, moving);
  EXPECT_GT(s0.cells_occupied, 100u);
  const Eigen::Vector3i shift_cells(5, -3, 1);
  const Eigen::Vector3d p1 = Eigen::Vector3d(1.0, 0.0, 0.0) + 0.2 * shift_cells.cast<double>();
  const auto novel = moving.recenter(p1);
  ASSERT_FALSE(novel.empty());
  // Cells outside the novel boxes after the recenter: the copied overlap, untouched by reconstruction.
  std::vector<std::uint8_t> is_novel(moving.spec().cell_count(), 0);
  for (const auto& b : novel)
    for (int z = b.cells.lo.z(); z < b.cells.hi.z(); ++z)
      for (int y = b.cells.lo.y(); y < b.cells.hi.y(); ++y)
        for (int x = b.cells.lo.x(); x < b.cells.hi.x(); ++x) is_novel[moving.spec().linear(x, y, z)] = 1;
  const std::vector<float> copied(moving.log_odds().begin(), moving.log_odds().end());
  const std::vector<std::uint8_t> copied_obs(moving.observed().begin(), moving.observed().end());
  const auto s1 = reconstruct_novel_boxes(runtime, map, moving, novel);
  EXPECT_GT(s1.samples_occupied + s1.samples_free, 0u);
  std::size_t novel_cells = 0;
  for (std::size_t i = 0; i < is_novel.size(); ++i) {
    if (is_novel[i]) {
      ++novel_cells;
      continue;
    }
    ASSERT_EQ(moving.observed()[i], copied_obs[i]) << "cell " << i << " outside the novel boxes changed";
    if (copied_obs[i]) {
      ASSERT_EQ(moving.log_odds()[i], copied[i]);
    }
  }
  // A fresh grid at the new position, reconstructed whole, agrees on the novel cells.
  LocalGrid fresh(gc, SensorModel{}, p1);
  ASSERT_EQ(fresh.origin_key(), moving.origin_key());
  reconstruct_region(runtime, map, fresh);
  const GridView a = moving.view(), b = fresh.view();
  std::size_t differ = 0, known = 0;
  for (std::size_t i = 0; i < is_novel.size(); ++i) {
    if (!is_novel[i]) continue;
    known += b.known(i);
    differ += a.classify(i) != b.classify(i);
  }
  std::printf("novel cells %zu, known in full reconstruction %zu, class differs %zu\n", novel_cells, known, differ);
  EXPECT_GT(known, novel_cells / 10);
  EXPECT_LE(double(differ), kNovelVsFullMaxDisagreement * double(novel_cells));
}

TEST(Reconstruction, ClampedCertaintyKeepsTheClassesAtTheClampsAndLeavesNoInformationInMappedSpace) {
  auto runtime = cpu_runtime();
  const GmmMap map = synthetic_map(runtime, 3);
  LocalGridConfig gc;
  gc.size_m = {12.0f, 12.0f, 6.0f};
  const Eigen::Vector3d centre(3.0, 0.5, 0.0);
  LocalGrid once(gc, SensorModel{}, centre), clamped(gc, SensorModel{}, centre);
  ReconstructionOptions ro;
  reconstruct_region(runtime, map, once, ro);
  ro.certainty = ReconstructionCertainty::Clamped;
  reconstruct_region(runtime, map, clamped, ro);
  const rt::LogOddsParams p = once.log_odds_params();
  const GridView a = once.view(), b = clamped.view();
  std::size_t free = 0, occupied = 0;
  for (std::size_t i = 0; i < once.spec().cell_count(); ++i) {
    ASSERT_EQ(a.known(i), b.known(i)) << "cell " << i;
    if (!a.known(i)) continue;
    // One update per cell: the sensor model's increment, or its clamp.
    const bool hit = once.log_odds()[i] > 0.0f;
    ASSERT_EQ(once.log_odds()[i], hit ? p.hit : p.miss) << "cell " << i;
    ASSERT_EQ(clamped.log_odds()[i], hit ? p.clamp_max : p.clamp_min) << "cell " << i;
    ASSERT_EQ(a.classify(i), b.classify(i)) << "cell " << i;
    (hit ? occupied : free) += 1;
  }
  EXPECT_GT(free, 1000u);
  EXPECT_GT(occupied, 100u);

  // CSQMI with the planner's beams and certainty clamps at the scan positions, inside mapped space:
  // one-observation cells read as nearly unknown, clamped ones as certain.
  const planner::PlannerConfig pc;
  const std::vector<float> beams =
      rt::lidar_beam_subset(pc.beam_elevations, pc.beam_azimuths, static_cast<float>(pc.beam_half_fov_rad));
  const rt::CsqmiParams params = pc.csqmi_params(SensorModel{});
  LocalGrid unknown(gc, SensorModel{}, centre);
  auto info = [&](const LocalGrid& g) {
    const std::size_t cells = g.spec().cell_count();
    const rt::CsqmiGrid cg{g.spec(), {g.log_odds().data(), cells}, {g.observed().data(), cells}};
    const std::vector<float> endpoints{0.0f, 0.0f, 0.0f, 0.0f, 3.0f, 0.5f, 0.0f, 0.0f};
    std::vector<double> out(2);
    rt::csqmi(runtime, cg, params, endpoints, beams, out);
    return out[0] + out[1];
  };
  const double i_unknown = info(unknown), i_once = info(once), i_clamped = info(clamped);
  std::printf("CSQMI at two scan positions: unknown grid %.1f nats, one-observation %.1f, clamped %.1f\n", i_unknown,
              i_once, i_clamped);
  EXPECT_GT(i_once, 0.3 * i_unknown);
  EXPECT_LT(i_clamped, 0.05 * i_unknown);
}

TEST(Reconstruction, InsertKeyframeSamplesTheSupportAndIsDeterministic) {
  auto runtime = cpu_runtime();
  mapping::MappingConfig cfg;
  const Frame f = mapping::synthetic_scan();
  const Keyframe kf = mapping::fit_scan(runtime, f, SensorModel{}, cfg).keyframe(f, 7);
  LocalGrid g1, g2;
  ReconstructionOptions o;
  o.seed = 3;
  const auto s = insert_keyframe(runtime, kf, g1, o);
  // Every component's share rounds, so the totals are within half a sample per component.
  EXPECT_NEAR(double(s.samples_occupied), double(kf.occupied.support), 0.5 * double(kf.occupied.size()) + 1);
  EXPECT_NEAR(double(s.samples_free), double(kf.free.support), 0.5 * double(kf.free.size()) + 1);
  insert_keyframe(runtime, kf, g2, o);
  EXPECT_TRUE(std::equal(g1.log_odds().begin(), g1.log_odds().end(), g2.log_odds().begin()));
  EXPECT_TRUE(std::equal(g1.observed().begin(), g1.observed().end(), g2.observed().begin()));
  // The room's walls (x = 7 is 7 m away, beyond r_max; y = -3.5 within) are occupied, the space
  // between the sensor and the wall free.
  const GridView v = g1.view();
  const auto cls = [&](float x, float y, float z) {
    const Eigen::Vector3i c = v.spec.cell_of({x, y, z});
    return v.classify(v.spec.linear(c.x(), c.y(), c.z()));
  };
  EXPECT_EQ(cls(0.5f, -1.5f, 0.0f), CellClass::Free);
  int occupied = 0;
  for (float x = -1.0f; x <= 1.0f; x += 0.2f) occupied += cls(x, -3.45f, 0.1f) == CellClass::Occupied;
  EXPECT_GE(occupied, 5);
  o.sample_ratio = -1.0;
  EXPECT_THROW(insert_keyframe(runtime, kf, g1, o), std::invalid_argument);
}

TEST(Reconstruction, FreeRaysStopAtTheSurfacesInsteadOfClearingTheRockBehindThem) {
  // One VLP-16 scan in the procedural cave, fitted and rebuilt around the sensor. Traced to the
  // sensor as the literal Sec. IV-B has it, samples from the components' tails beyond a wall (free
  // components' metres away, occupied ones' centimetres deep) clear the wall's cells and the rock
  // behind them; with free_rays_stop a ray marks free space only up to the first surface.
  auto runtime = cpu_runtime();
  const sim::World world = sim::load_world("cave");
  const sim::StartPose& start = world.starts[0];
  const Frame f = sim::Lidar().scan(sim::RayCaster(world.mesh), start.pose(), 0.0, 1);
  const Keyframe kf = mapping::fit_scan(runtime, f, SensorModel{}, mapping::MappingConfig{}).keyframe(f, 1);
  sim::ReachableQuery q;
  q.start_m = start.position_m.cast<float>();
  q.bounds = world.bounds;
  const sim::Reachable reach = sim::compute_reachable(runtime, world.mesh, q);
  struct Count {
    int rock = 0, unreachable = 0, free = 0, occupied = 0;
  };
  auto count = [&](bool stop) {
    const Eigen::Vector3f c = start.position_m.cast<float>();
    LocalGrid g = LocalGrid::covering(Box{c - Eigen::Vector3f(6, 6, 3), c + Eigen::Vector3f(6, 6, 3)});
    ReconstructionOptions o;
    o.free_rays_stop = stop;
    insert_keyframe(runtime, kf, g, o);
    const GridView v = g.view();
    Count n;
    for (std::size_t i = 0; i < v.spec.cell_count(); ++i) {
      const CellClass cls = v.classify(i);
      n.occupied += cls == CellClass::Occupied;
      if (cls != CellClass::Free) continue;
      ++n.free;
      // Rock: no reachable free lattice cell within one cell of this one.
      const Eigen::Vector3i k = v.spec.cell_coords(i);
      const Eigen::Vector3i key = (v.spec.center_of(k.x(), k.y(), k.z()) / q.resolution_m).array().floor().cast<int>();
      n.unreachable += !reach.cells.contains(key);
      bool near_free = false;
      for (int dz = -1; dz <= 1 && !near_free; ++dz)
        for (int dy = -1; dy <= 1 && !near_free; ++dy)
          for (int dx = -1; dx <= 1 && !near_free; ++dx) near_free = reach.cells.contains(key + Eigen::Vector3i(dx, dy, dz));
      n.rock += !near_free;
    }
    return n;
  };
  const Count literal = count(false), stopped = count(true);
  std::printf("free cells in rock: %d literal, %d stopping; not reachable: %d / %d (of %d / %d free); occupied %d / %d\n",
              literal.rock, stopped.rock, literal.unreachable, stopped.unreachable, literal.free, stopped.free,
              literal.occupied, stopped.occupied);
  ASSERT_GT(literal.rock, 40) << "the scene must show samples clearing the rock";  // measured 58 and 15
  EXPECT_LT(stopped.rock, literal.rock / 3);
  // The free space in the cave is kept, and every occupied cell.
  EXPECT_GT(stopped.free - stopped.rock, 0.9 * (literal.free - literal.rock));
  EXPECT_EQ(stopped.occupied, literal.occupied);
}

/// Real scan -> fit -> encode -> decode -> reconstruct, AUC against the raw-scan reference grid.
double round_trip_auc(const std::string& path, const Box& box) {
  auto runtime = cpu_runtime();
  const io::PointCloud cloud = io::read_point_cloud(path);
  Frame f;
  f.points = cloud.points;
  mapping::MappingConfig cfg;
  const auto fit = mapping::fit_scan(runtime, f, SensorModel{}, cfg);
  const Keyframe sent = fit.keyframe(f, 1);
  const auto bytes = encode_keyframe(sent);
  const Keyframe received = decode_keyframe(bytes);
  GmmMap map;
  map.add(received);
  ReferenceGridConfig rc;
  rc.box = box;
  rc.resolution_m = 0.2f;
  const Frame frames[] = {f};
  const LocalGrid reference = reference_grid(runtime, frames, rc);
  LocalGridConfig gc;
  gc.resolution_m = rc.resolution_m;
  LocalGrid predicted = LocalGrid::covering(box, gc);
  reconstruct_region(runtime, map, predicted);
  const OccupancyAuc auc = occupancy_auc(reference.view(), predicted.view());
  std::printf("%s: %zu points -> %zu + %zu components, %zu bytes; AUC %.4f (%zu occupied, %zu free reference cells)\n",
              path.c_str(), std::size_t(f.points.cols()), sent.occupied.size(), sent.free.size(), bytes.size(), auc.auc,
              auc.positives, auc.negatives);
  return auc.auc;
}

TEST(Reconstruction, RoundTripAucHdl32) {
  GMMX_SHARED_DATA_OR_SKIP(path, "velodyne-hdl32/251370668.pcd");
  Box box;
  box.min = {-6.0f, -6.0f, -3.0f};
  box.max = {6.0f, 6.0f, 3.0f};
  EXPECT_GE(round_trip_auc(path, box), kRoundTripAucFloorHdl32);
}

TEST(Reconstruction, RoundTripAucFr079) {
  GMMX_SHARED_DATA_OR_SKIP(path, "octomap-fr079/scan.dat.bz2");
  Box box;
  box.min = {-6.0f, -6.0f, -2.0f};
  box.max = {6.0f, 6.0f, 3.0f};
  double auc = 0.0;
  try {
    auc = round_trip_auc(path, box);
  } catch (const io::FormatError& e) {
    GTEST_SKIP() << "point_cloud_io cannot read " << path << ": " << e.what();
  }
  EXPECT_GE(auc, kRoundTripAucFloorFr079);
}

}  // namespace
}  // namespace gmmx
