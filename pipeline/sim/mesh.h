#pragma once
// Triangle meshes for simulation worlds: an indexed float32 triangle list, read from Wavefront OBJ
// or PLY and written back to either. Metres, world frame, Z up.
//
// OBJ: `v x y z [w]` vertices and `f` faces whose corners are `i`, `i/t`, `i//n` or `i/t/n`
// (1-based; negative indices count back from the last vertex so far). Polygons with more than three
// corners are fan-triangulated (exact for the convex polygons exporters write). Texture
// coordinates, normals, groups, objects, materials, smoothing groups, lines and points are parsed
// and ignored; any other keyword, a face with fewer than three corners, an index of 0 or beyond
// the vertices defined so far, or a non-numeric/non-finite coordinate is a FormatError naming the
// file and line. PLY: element `vertex` with x, y, z (any numeric type) and element `face` with a
// list property `vertex_indices` (or `vertex_index`), polygons fan-triangulated.

#include <cstdint>
#include <string>

#include <Eigen/Core>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/types.h"

namespace gmmx::sim {

struct TriangleMesh {
  Eigen::Matrix3Xf vertices;                              ///< 3 x V, metres
  Eigen::Matrix<std::uint32_t, 3, Eigen::Dynamic> triangles;  ///< 3 x T vertex indices

  std::size_t num_vertices() const { return static_cast<std::size_t>(vertices.cols()); }
  std::size_t num_triangles() const { return static_cast<std::size_t>(triangles.cols()); }
  /// Axis-aligned bounds of the vertices (an empty Box for an empty mesh).
  Box bounds() const;
  /// Total triangle area, m^2.
  double area() const;
  /// FNV-1a 64 over the vertex and index bytes: equal meshes give equal hashes.
  std::uint64_t hash() const;
  /// Throws io::FormatError naming `name` if an index is out of range or a vertex not finite.
  void validate(const std::string& name) const;
  /// Number of undirected edges used by other than exactly two triangles (0 for a closed,
  /// watertight 2-manifold surface: rays cast from inside cannot escape).
  std::size_t non_manifold_edges() const;
  /// Appends `other`'s triangles (indices offset).
  void append(const TriangleMesh& other);
};

/// The closed surface of the box [min, max]: 8 vertices, 12 triangles, faces wound outward.
TriangleMesh box_mesh(const Eigen::Vector3f& min, const Eigen::Vector3f& max);

TriangleMesh parse_obj(const std::string& data, const std::string& name);
TriangleMesh parse_ply_mesh(const std::string& data, const std::string& name);
/// By extension: .obj or .ply (optionally .bz2). Throws io::FormatError.
TriangleMesh read_mesh(const std::string& path);

void write_obj(const std::string& path, const TriangleMesh& mesh);
void write_ply_mesh(const std::string& path, const TriangleMesh& mesh,
                    io::PlyEncoding encoding = io::PlyEncoding::BinaryLittleEndian);
/// By extension (.obj or .ply).
void write_mesh(const std::string& path, const TriangleMesh& mesh);

}  // namespace gmmx::sim
