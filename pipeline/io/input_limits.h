#pragma once
// The input policy: what every reader and decoder of gmmx accepts from a file or a message (point
// clouds, meshes, pose files, keyframe JSON and .gmmx maps, link messages, bzip2). docs/input.md
// describes it with the rule each reader applies. In short:
//   - sizes: a count read from the input is checked against what the remaining bytes could hold
//     (each item takes at least a known number of bytes) and against a configurable maximum below,
//     before anything is allocated for it;
//   - values: a number is converted to the type it is stored in (float32 for coordinates) first and
//     then checked (finite, |coordinate| <= max_coordinate_m), so a finite double that overflows a
//     float is refused like an infinity;
//   - counts that describe each other (header sizes, declared lengths, supports) must agree.
// A violation is a FormatError (files) or LinkError (messages) naming the file and the field.

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>

namespace gmmx::io {

/// A malformed or oversized input file; the message names the file and the problem.
class FormatError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The configurable maxima of the policy. The defaults leave room far above real data (a 128-beam
/// LiDAR gives 262k points a scan) and keep any one input below about 1 GB of memory.
struct InputLimits {
  /// Points of one scan, vertices or triangles of one mesh, rays of one simulated scan, and the
  /// support N of one GMM (a keyframe's mixture is fitted on one scan's points).
  std::size_t max_points = std::size_t{1} << 24;
  /// Bytes of one file held in memory, after bzip2 decompression (a KITTI scan of max_points is
  /// 256 MiB).
  std::size_t max_bytes = std::size_t{256} << 20;
  /// Components of one GMM (half a keyframe; the paper's W x M = 100).
  std::size_t max_components = std::size_t{1} << 16;
  /// Largest |coordinate| in m of a point, vertex, pose or box: 1e7 m holds UTM northings and keeps
  /// float32 ray tracing (Embree, the grids) in range.
  double max_coordinate_m = 1.0e7;

  /// Throws std::invalid_argument unless every maximum is positive (and the coordinate finite).
  void validate() const;
};

/// The process-wide limits every reader uses (the defaults until set_input_limits is called).
const InputLimits& input_limits();
/// Replaces the process-wide limits (validated). Call before reading, not while readers run.
void set_input_limits(const InputLimits& limits);

/// True if v, converted to float32, is finite and within max_coordinate_m; *out gets the float.
bool to_coordinate(double v, float* out);
/// The same rule for a coordinate kept in double (poses, boxes).
bool is_coordinate(double v);

/// Throws FormatError("<file>: <count> <what>: more than ...") if count exceeds what `available`
/// bytes could hold at `min_bytes_each` bytes an item (0: no such check), or exceeds `maximum`, the
/// InputLimits field called `limit_name` (nullptr: no such check).
void check_count(std::size_t count, std::size_t available, std::size_t min_bytes_each, std::size_t maximum,
                 const char* limit_name, const std::string& file, const std::string& what);

/// Empty if a mixture of `components` components fitted on `support` points is within the policy,
/// else the reason: more components than max_components, a support above max_points, or
/// components without support. Shared by the JSON and link readers and writers.
std::string gmm_counts_problem(std::uint64_t support, std::size_t components);

/// v in 6 significant digits ("1e+07", "0.25"), for messages that quote limits and ranges.
std::string short_number(double v);

/// A token from the input made safe to quote in an error message: bytes outside printable ASCII are
/// written as \xHH and anything past 40 bytes is cut (with "..."), so no raw binary reaches a terminal.
std::string printable(std::string_view token);

}  // namespace gmmx::io
