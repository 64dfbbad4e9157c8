#pragma once
// Small analytic meshes shared by the simulator's tests.
#include "pipeline/sim/mesh.h"

namespace gmmx::test {

/// The plane z = 0 as a 2 km square of two triangles, centred on the origin.
inline sim::TriangleMesh ground_plane() {
  sim::TriangleMesh m;
  m.vertices.resize(3, 4);
  m.vertices << -1000, 1000, 1000, -1000, -1000, -1000, 1000, 1000, 0, 0, 0, 0;
  m.triangles.resize(3, 2);
  m.triangles << 0, 0, 1, 2, 2, 3;
  return m;
}

}  // namespace gmmx::test
