#pragma once
// Point cloud files: PCD (ascii, binary, binary_compressed), PLY (ascii, binary little/big endian),
// XYZ text (x y z [more columns ignored] per line, '#' comments) and KITTI .bin (float32 x y z
// intensity records). The format is chosen by extension; a trailing ".bz2" (e.g. "scan.dat.bz2") is
// decompressed in memory with libbz2 and the inner extension decides. Every reader throws
// io::FormatError that names the file and the problem; none reads past the data it validated.
//
// Sizes and values follow the input policy (pipeline/io/input_limits.h): counts are checked against
// the bytes present and InputLimits before allocating, coordinates are converted to float32 and then
// must be finite and within max_coordinate_m.
// Non-finite coordinates: PCD marks no-returns with NaN rows, so the PCD reader drops rows whose x, y
// or z is NaN/Inf in the file and counts them in dropped_non_finite (a finite value beyond the
// coordinate limit is corruption, not a no-return). PLY, XYZ and KITTI .bin have no such
// convention, so a non-finite coordinate there is corruption: FormatError naming the row.
// Writers: PCD writes whatever it is given; the other writers refuse non-finite coordinates.
// Details of every format, field and type rule: docs/simulation.md, "Point cloud files".

#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/io/input_limits.h"
#include "pipeline/types.h"

namespace gmmx::io {

enum class CloudFormat { Pcd, Ply, Xyz, KittiBin };

/// By extension (.pcd, .ply, .xyz/.txt/.asc/.dat, .bin), after stripping a ".bz2"; throws FormatError
/// on an unknown one.
CloudFormat format_from_path(const std::string& path);

struct PointCloud {
  Points points;                 ///< 3 x N, file order
  std::vector<float> intensity;  ///< N values if the file has an intensity field, else empty
  /// Rows dropped because a coordinate was NaN or infinite (PCD marks no-returns this way).
  std::size_t dropped_non_finite = 0;
};

/// True if the path ends in ".bz2" (the reader decompresses it; the writer compresses).
bool is_bzip2_path(const std::string& path);

PointCloud read_point_cloud(const std::string& path);

/// Parses file contents already in memory; `name` only labels error messages.
PointCloud parse_point_cloud(const std::string& data, CloudFormat format, const std::string& name);

enum class PcdEncoding { Ascii, Binary, BinaryCompressed };
enum class PlyEncoding { Ascii, BinaryLittleEndian, BinaryBigEndian };

/// "ascii", "binary" or "binary_compressed" (PCD's DATA names); throws std::invalid_argument otherwise.
PcdEncoding parse_pcd_encoding(std::string_view text);
/// PLY's format names: "ascii", "binary_little_endian", "binary_big_endian".
std::string_view to_string(PlyEncoding e);

/// Writes by extension; PCD and PLY take the encoding, XYZ is text and .bin is KITTI float32 x4
/// (intensity 0 where the cloud has none). XYZ stores x y z only. "NAME.EXT.bz2" writes NAME.EXT's
/// format bzip2-compressed. Throws FormatError if the file cannot be written or (non-PCD) a
/// coordinate is not finite, std::invalid_argument if intensity has a size other than 0 or N.
void write_point_cloud(const std::string& path, const PointCloud& cloud,
                       PcdEncoding pcd = PcdEncoding::Binary, PlyEncoding ply = PlyEncoding::BinaryLittleEndian);

/// The file's bytes, bzip2-decompressed if the path ends in ".bz2". Throws FormatError naming the
/// file if it cannot be read or decompressed, or if the file or its decompressed content is larger
/// than input_limits().max_bytes (decompression stops there). Shared with the mesh and pose readers.
std::string read_file_bytes(const std::string& path);

/// Decompresses bzip2 data (one or more concatenated streams) held in memory; `name` labels errors.
/// Throws FormatError for corrupt or truncated data and, once the output passes
/// input_limits().max_bytes, stops and throws.
std::string bzip2_decompress(const std::string& data, const std::string& name);

/// Writes data to path (truncating), checking the result after the close: a full disk or any other
/// failed write is a FormatError naming the file. Used by every writer of gmmx.
void write_file_bytes(const std::string& path, const std::string& data);

}  // namespace gmmx::io
