// Point cloud readers (pipeline/io/point_cloud_io.h); the format is chosen at build time by
// GMMX_FUZZ_FORMAT (Pcd, Ply, Xyz, KittiBin), one target each. A cloud that parses must have
// float32 coordinates within the input limit and intensities for all or none of its points.
#include <cmath>

#include "pipeline/io/point_cloud_io.h"
#include "tests/fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace gmmx;
  try {
    const io::PointCloud c = io::parse_point_cloud(fuzz::bytes(data, size), io::CloudFormat::GMMX_FUZZ_FORMAT, "fuzz");
    for (Eigen::Index i = 0; i < c.points.cols(); ++i)
      for (int a = 0; a < 3; ++a) fuzz::require(io::is_coordinate(c.points(a, i)), "coordinates within the limit");
    fuzz::require(c.intensity.empty() || c.intensity.size() == static_cast<std::size_t>(c.points.cols()),
                  "one intensity per point or none");
  } catch (const io::FormatError&) {
  }
  return 0;
}
