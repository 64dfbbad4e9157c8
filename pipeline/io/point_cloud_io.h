#pragma once
// Point cloud files: PCD (ascii, binary, binary_compressed), PLY (ascii, binary little/big endian),
// XYZ text (x y z [more columns ignored] per line, '#' comments) and KITTI .bin (float32 x y z
// intensity records). The format is chosen by extension; a trailing ".bz2" (e.g. "scan.dat.bz2") is
// decompressed in memory with libbz2 and the inner extension decides. Every reader throws
// io::FormatError that names the file and the problem; none reads past the data it validated.
//
// Non-finite coordinates (policy): PCD marks no-returns with NaN rows, so the PCD reader drops rows
// with a NaN/Inf x, y or z and counts them in dropped_non_finite. PLY, XYZ and KITTI .bin have no
// such convention, so a non-finite coordinate there is corruption: FormatError naming the row.
// Writers: PCD writes whatever it is given; the other writers refuse non-finite coordinates.
// Details of every format, field and type rule: docs/simulation.md, "Point cloud files".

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

/// Writes by extension; PCD and PLY take the encoding, XYZ is text and .bin is KITTI float32 x4
/// (intensity 0 where the cloud has none). XYZ stores x y z only. "NAME.EXT.bz2" writes NAME.EXT's
/// format bzip2-compressed. Throws FormatError if the file cannot be written or (non-PCD) a
/// coordinate is not finite, std::invalid_argument if intensity has a size other than 0 or N.
void write_point_cloud(const std::string& path, const PointCloud& cloud,
                       PcdEncoding pcd = PcdEncoding::Binary, PlyEncoding ply = PlyEncoding::BinaryLittleEndian);

/// The file's bytes, bzip2-decompressed if the path ends in ".bz2". Throws FormatError naming the
/// file if it cannot be read or decompressed. Shared with the mesh and pose readers.
std::string read_file_bytes(const std::string& path);

/// LZF (liblzf's format, as used by PCD binary_compressed). decompress throws FormatError (with
/// `name` in the message) on any out-of-bounds back reference, truncated run or size mismatch.
std::string lzf_compress(const std::string& in);
std::string lzf_decompress(const char* in, std::size_t in_size, std::size_t out_size, const std::string& name);

}  // namespace gmmx::io
