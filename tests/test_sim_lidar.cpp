// The simulated LiDAR: beam geometry and scan order, hits against analytic geometry in the sensor
// frame, the range noise model (sample mean, standard deviation and 1-sigma mass), determinism
// across threads, no-returns and the blind zone.
#include <cmath>

#include <gtest/gtest.h>

#include "pipeline/sim/lidar.h"
#include "pipeline/sim/world.h"
#include "support/test_meshes.h"

namespace gmmx::sim {
namespace {

constexpr double kGeomTol = 1e-4;  // float32 ranges of < 15 m (see test_sim_raycast.cpp)

Pose pose(double x, double y, double z, double yaw_deg, double pitch_deg = 0.0) {
  Pose T = Pose::Identity();
  T.translation() << x, y, z;
  T.linear() = (Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(pitch_deg * M_PI / 180, Eigen::Vector3d::UnitY()))
                   .toRotationMatrix();
  return T;
}

TEST(Lidar, Vlp16GeometryAndScanOrder) {
  const Lidar l;
  ASSERT_EQ(l.directions().cols(), 16 * 1800);
  EXPECT_EQ(l.config().rays(), 28800);
  for (int a = 0; a < 1800; a += 7)
    for (int b = 0; b < 16; ++b) {
      const Eigen::Vector3d d = l.directions().col(a * 16 + b).cast<double>();
      ASSERT_NEAR(d.norm(), 1.0, 1e-6);
      ASSERT_NEAR(std::asin(d.z()) * 180 / M_PI, -15.0 + 2.0 * b, 1e-4);
      double az = std::atan2(d.y(), d.x()) * 180 / M_PI;
      if (az < -1e-6) az += 360.0;
      ASSERT_NEAR(az, 0.2 * a, 1e-3);
    }
  std::vector<std::uint32_t> order = l.trace_order();
  std::sort(order.begin(), order.end());
  for (std::size_t i = 0; i < order.size(); ++i) ASSERT_EQ(order[i], i);
}

TEST(Lidar, HitsInTheSensorFrameLieOnTheRoomWalls) {
  LidarConfig cfg;
  cfg.range_noise_std_m = 0.0f;
  const Lidar l(cfg);
  const Eigen::Vector3f lo(0, 0, 0), hi(12, 8, 3);
  const RayCaster rc(box_mesh(lo, hi));
  const Pose T = pose(3.0, 2.5, 1.2, 37.0, 4.0);
  const Frame f = l.scan(rc, T, 1.5, 7);
  EXPECT_EQ(f.t, 1.5);
  EXPECT_EQ(f.sequence, 7u);
  ASSERT_EQ(f.points.cols(), 28800);  // closed room: every ray returns
  EXPECT_EQ(f.no_return_dirs.cols(), 0);
  for (Eigen::Index i = 0; i < f.points.cols(); ++i) {
    // Scan order: point i is along direction i (all returned).
    const Eigen::Vector3f p = f.points.col(i);
    ASSERT_NEAR(double(p.normalized().dot(l.directions().col(i))), 1.0, 1e-6);
    const Eigen::Vector3d w = T * p.cast<double>();
    double on_wall = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 3; ++k)
      on_wall = std::min({on_wall, std::abs(w[k] - double(lo[k])), std::abs(w[k] - double(hi[k]))});
    ASSERT_LT(on_wall, kGeomTol) << w.transpose();
  }
}

TEST(Lidar, RangeNoiseMatchesTheGaussianModel) {
  LidarConfig cfg;
  cfg.range_noise_std_m = 0.05f;
  cfg.seed = 11;
  const Lidar l(cfg);
  const RayCaster rc(box_mesh(Eigen::Vector3f::Zero(), Eigen::Vector3f(12, 8, 3)));
  const Pose T = pose(6.0, 4.0, 1.5, 10.0);
  std::vector<float> truth(28800);
  l.true_ranges(rc, T, truth.data(), nullptr);
  double sum = 0, sum2 = 0;
  std::size_t n = 0, within = 0;
  for (std::uint64_t seq = 0; seq < 5; ++seq) {
    const Frame f = l.scan(rc, T, 0.0, seq);
    ASSERT_EQ(f.points.cols(), 28800);
    for (Eigen::Index i = 0; i < f.points.cols(); ++i) {
      const double e = double(f.points.col(i).norm()) - double(truth[static_cast<std::size_t>(i)]);
      // The frame's noise is the documented per-ray draw (float rounding of r + e: ~1e-6 m).
      if (i % 97 == 0) {
        ASSERT_NEAR(e, double(l.noise(seq, static_cast<std::uint32_t>(i))), 5e-6) << i;
      }
      sum += e;
      sum2 += e * e;
      within += std::abs(e) <= 0.05;
      ++n;
    }
  }
  const double mean = sum / double(n), sd = std::sqrt(sum2 / double(n) - mean * mean);
  // N = 144000: the sample mean's standard error is 0.05 / sqrt(N) = 1.3e-4 m (5 sigma: 6.6e-4);
  // the sample sd's is 0.05 / sqrt(2N) = 9.3e-5 m (5 sigma: 4.7e-4); the 1-sigma mass 0.6827 has
  // binomial standard error 1.2e-3 (5 sigma: 6e-3).
  EXPECT_NEAR(mean, 0.0, 6.6e-4);
  EXPECT_NEAR(sd, 0.05, 4.7e-4);
  EXPECT_NEAR(double(within) / double(n), 0.6827, 6e-3);
}

TEST(Lidar, DeterministicAcrossThreadsAndKeyedByFrameAndSeed) {
  const World w = load_world("box-room");
  const RayCaster rc(w.mesh);
  const Lidar l;
  const rt::ThreadBudget two(2);
  const Pose T = w.starts[0].pose();
  const Frame a = l.scan(rc, T, 0.0, 3, nullptr);
  const Frame b = l.scan(rc, T, 0.0, 3, &two);
  ASSERT_EQ(a.points.cols(), b.points.cols());
  EXPECT_TRUE(a.points == b.points);
  const Frame c = l.scan(rc, T, 0.0, 4, &two);
  EXPECT_FALSE(a.points == c.points);
  LidarConfig other;
  other.seed = 2;
  EXPECT_FALSE(Lidar(other).scan(rc, T, 0.0, 3).points == a.points);
  LidarConfig single;
  single.trace_mode = TraceMode::Single;
  const Frame s = Lidar(single).scan(rc, T, 0.0, 3, &two);
  ASSERT_EQ(s.points.cols(), a.points.cols());
  float worst = 0.0f;  // a plain loop: Eigen's AVX-512 max reduction trips GCC 12's -Wmaybe-uninitialized
  for (Eigen::Index i = 0; i < s.points.cols(); ++i) worst = std::max(worst, (s.points.col(i) - a.points.col(i)).norm());
  EXPECT_LT(worst, 1e-5f);
}

TEST(Lidar, NoReturnsAreReportedAsDirections) {
  const RayCaster rc(test::ground_plane());
  LidarConfig cfg;
  const Pose T = pose(0, 0, 1.0, 0.0);
  // Beams at +1..+15 deg miss; -1 deg meets the ground at 1 / sin(1 deg) = 57.3 m < 100 m.
  const Frame f = Lidar(cfg).scan(rc, T, 0.0, 0);
  EXPECT_EQ(f.no_return_dirs.cols(), 8 * 1800);
  EXPECT_EQ(f.points.cols(), 8 * 1800);
  for (Eigen::Index i = 0; i < f.no_return_dirs.cols(); ++i) {
    ASSERT_GT(f.no_return_dirs(2, i), 0.0f);
    ASSERT_NEAR(double(f.no_return_dirs.col(i).norm()), 1.0, 1e-6);
  }
  // With a 30 m physical range the -1 deg ring (57 m) is a no-return too; -3 deg (19 m) is not.
  cfg.max_range_m = 30.0f;
  const Frame g = Lidar(cfg).scan(rc, T, 0.0, 0);
  EXPECT_EQ(g.no_return_dirs.cols(), 9 * 1800);
  EXPECT_EQ(g.points.cols(), 7 * 1800);
}

TEST(Lidar, BlindZoneDiscardsCloseHits) {
  LidarConfig cfg;
  cfg.range_noise_std_m = 0.0f;
  cfg.min_range_m = 0.5f;
  const RayCaster rc(box_mesh(Eigen::Vector3f::Zero(), Eigen::Vector3f(12, 8, 3)));
  const Frame f = Lidar(cfg).scan(rc, pose(0.3, 4.0, 1.5, 0.0), 0.0, 0);  // 0.3 m from the x = 0 wall
  EXPECT_LT(f.points.cols(), 28800);
  EXPECT_EQ(f.no_return_dirs.cols(), 0);
  for (Eigen::Index i = 0; i < f.points.cols(); ++i) ASSERT_GE(f.points.col(i).norm(), 0.5f - 1e-6f);
}

TEST(Lidar, RejectsBadConfigAndPose) {
  LidarConfig c;
  c.beams = 0;
  EXPECT_THROW(Lidar{c}, std::invalid_argument);
  c = LidarConfig{};
  c.elevation_min_deg = 20.0;
  EXPECT_THROW(Lidar{c}, std::invalid_argument);
  c = LidarConfig{};
  c.max_range_m = std::numeric_limits<float>::infinity();
  EXPECT_THROW(Lidar{c}, std::invalid_argument);
  c = LidarConfig{};
  c.range_noise_std_m = -1.0f;
  EXPECT_THROW(Lidar{c}, std::invalid_argument);
  const RayCaster rc(box_mesh(Eigen::Vector3f::Zero(), Eigen::Vector3f::Ones()));
  Pose T = Pose::Identity();
  T.translation().x() = std::nan("");
  EXPECT_THROW(Lidar().scan(rc, T, 0.0, 0), std::invalid_argument);
}

}  // namespace
}  // namespace gmmx::sim
