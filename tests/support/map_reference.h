#pragma once
// References for the tests of `gmmx map` and its sources: a simulated drive written as scan files
// and pose files, the onboard module driven directly with frames held in memory (what the command
// must reproduce from files and bags), OctoMap's own insertion of the raw scans (the accuracy
// reference of the .bt reconstruction, Fig. 6), and the keyframe comparisons.

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/keyframe.h"
#include "pipeline/onboard/onboard.h"
#include "pipeline/sim/world.h"
#include "pipeline/types.h"

namespace gmmx::test {

/// The procedural cave (seed 1), loaded once.
const sim::World& cave_world();

/// Every 3rd frame of a 12 s exploration from the cave's first start (about 40 scans over several
/// metres, several keyframes), written once per process as PCD files with KITTI (+ times.txt) and
/// TUM pose files.
struct CaveDrive {
  std::string dir, scans, kitti, times, tum;
  /// As the files give them back: no no-return directions, poses as read from the KITTI file,
  /// sequence = file index.
  std::vector<Frame> frames;
};
const CaveDrive& cave_drive();

/// Runs `gmmx --backend cpu --threads 2 map ARGS` (stderr into the log); returns its exit status.
int gmmx_map(const std::string& args, std::string* log = nullptr);
/// A JSON file (summary.json); a failure names the path.
nlohmann::json read_json(const std::string& path);

/// The keyframes an onboard module (planner off) makes of the frames, in order.
std::vector<Keyframe> onboard_keyframes(const std::vector<Frame>& frames, const onboard::OnboardConfig& config, int threads);

/// Asserts that two keyframe lists encode to the same link messages (ids, times, poses, GMMs);
/// `actual` may have been decoded from a link stream.
void expect_same_keyframes(const std::vector<Keyframe>& expected, const std::vector<Keyframe>& actual);

/// Poses that went through a quaternion (TUM files, ROS messages, tf) come back within rounding;
/// the fit happens in the sensor frame, so the mixtures agree to float rounding of the transform.
/// Asserts same ids, times, component counts and supports, poses within 1e-12 and means within 1e-4 m.
void expect_close_keyframes(const std::vector<Keyframe>& expected, const std::vector<Keyframe>& actual);

struct OctomapComparison {
  double auc = 0.0;             ///< ROC AUC of the .bt's occupancy on the cells OctoMap knows
  std::size_t occupied = 0;     ///< OctoMap cells occupied / free
  std::size_t free = 0;
  std::size_t unknown_in_bt = 0;  ///< of those, cells the .bt does not know (scored 0.5)
  double octomap_insert_s = 0.0;  ///< OctoMap's insertPointCloud of every scan
};

/// Inserts each frame's returns (world frame, from T_W_S's origin, maxrange r_max: longer rays end
/// free at r_max as gmmx's split makes them) into an octomap::OcTree at resolution_m with the sensor
/// model's probabilities, and scores the .bt file's leaves against it: occupied 1, free 0, absent 0.5.
OctomapComparison compare_with_octomap(const std::string& bt_path, const std::vector<Frame>& frames,
                                       const SensorModel& sensor, double resolution_m);

}  // namespace gmmx::test
