#pragma once
// Replaying recorded scans: a Source over point cloud files (PCD, PLY, XYZ, KITTI .bin, optionally
// .bz2; pipeline/io/point_cloud_io.h) with one sensor pose per scan from a pose file.
//
// Scans: a directory (every file with a point cloud extension, sorted by name, so KITTI's
// 000000.bin, 000001.bin, ... come in order) or a list file (one path per line, relative paths
// taken from the list file's directory; blank lines and '#' comments skipped).
// Poses, matched to scans by order (the counts must agree):
//  - KITTI odometry: 12 numbers per line, the row-major 3x4 matrix [R | t] of T_W_S. KITTI pose
//    files carry no times: frame k gets t = k / rate_hz, or the k-th line of `times_path`
//    (KITTI's times.txt) if given.
//  - TUM RGB-D: "t tx ty tz qx qy qz qw" per line ('#' comments), T_W_S with unit quaternion
//    (normalised if within 1e-3 of unit length, else an error); times must not decrease.
// Format auto-detection: the first data line's field count (12: KITTI, 8: TUM).
// Every malformed line is an io::FormatError naming the file, the line number and the problem.
// Files record no no-return directions, so Frame::no_return_dirs is empty.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/sim/source.h"

namespace gmmx::sim {

enum class PoseFormat { Auto, Kitti, Tum };
/// "auto", "kitti" or "tum"; throws std::invalid_argument otherwise.
PoseFormat parse_pose_format(std::string_view text);

struct StampedPose {
  double t_s = 0.0;
  Pose T_W_S = Pose::Identity();
};

struct PoseFileOptions {
  PoseFormat format = PoseFormat::Auto;
  double rate_hz = 10.0;     ///< KITTI: frame times k / rate_hz (the HDL-64 of KITTI spins at 10 Hz)
  std::string times_path;    ///< KITTI: optional times.txt, one time per line
  double rotation_tolerance = 1e-3;  ///< KITTI: max |R^T R - I| entry; TUM: max | |q| - 1 |
};

std::vector<StampedPose> read_poses(const std::string& path, const PoseFileOptions& options = {});
/// Parses contents already in memory (`name` labels errors).
std::vector<StampedPose> parse_poses(const std::string& data, const std::string& name,
                                     const PoseFileOptions& options = {});
/// Writes KITTI (12 numbers) or TUM (8 numbers) lines, full double precision.
void write_poses(const std::string& path, const std::vector<StampedPose>& poses, PoseFormat format);

/// The scan files of a directory or list file, in order. Throws io::FormatError if none.
std::vector<std::string> list_scans(const std::string& dir_or_list);

class FileSource final : public Source {
 public:
  /// Throws io::FormatError if the scan and pose counts differ or a file is malformed.
  FileSource(const std::string& scans, const std::string& poses, const PoseFileOptions& options = {});
  std::optional<Frame> next() override;
  std::optional<std::size_t> size() const override { return files_.size(); }
  std::string describe() const override;
  const std::vector<std::string>& files() const { return files_; }
  const std::vector<StampedPose>& poses() const { return poses_; }
  /// Rows dropped as non-finite (PCD no-returns) over the frames read so far.
  std::size_t dropped_non_finite() const { return dropped_; }

 private:
  std::string scans_, pose_path_;
  std::vector<std::string> files_;
  std::vector<StampedPose> poses_;
  std::size_t k_ = 0;
  std::size_t dropped_ = 0;
};

}  // namespace gmmx::sim
