#pragma once
// Point cloud files: PCD (ascii, binary, binary_compressed), PLY (ascii, binary little/big endian),
// XYZ text (x y z [more columns ignored] per line, '#' comments) and KITTI .bin (float32 x y z
// intensity records). The format is chosen by extension. Every reader throws io::FormatError that
// names the file and the problem; none reads past the data it validated.

#include <stdexcept>
#include <string>
#include <vector>

#include "pipeline/types.h"

namespace gmmx::io {

class FormatError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class CloudFormat { Pcd, Ply, Xyz, KittiBin };

/// By extension (.pcd, .ply, .xyz/.txt/.asc, .bin); throws FormatError on an unknown one.
CloudFormat format_from_path(const std::string& path);

struct PointCloud {
  Points points;                 ///< 3 x N, file order
  std::vector<float> intensity;  ///< N values if the file has an intensity field, else empty
  /// Rows dropped because a coordinate was NaN or infinite (PCD marks no-returns this way).
  std::size_t dropped_non_finite = 0;
};

PointCloud read_point_cloud(const std::string& path);

enum class PcdEncoding { Ascii, Binary, BinaryCompressed };
enum class PlyEncoding { Ascii, BinaryLittleEndian };

/// Writes by extension; PCD and PLY take the encoding, XYZ is text and .bin is KITTI float32 x4.
void write_point_cloud(const std::string& path, const PointCloud& cloud,
                       PcdEncoding pcd = PcdEncoding::Binary, PlyEncoding ply = PlyEncoding::BinaryLittleEndian);

}  // namespace gmmx::io
