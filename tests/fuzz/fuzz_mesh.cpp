// Mesh readers (pipeline/sim/mesh.h): OBJ or PLY by GMMX_FUZZ_MESH (parse_obj, parse_ply_mesh).
// A mesh that parses has every triangle index below its vertex count.
#include "pipeline/sim/mesh.h"
#include "tests/fuzz/fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace gmmx;
  try {
    const sim::TriangleMesh m = sim::GMMX_FUZZ_MESH(fuzz::bytes(data, size), "fuzz");
    for (Eigen::Index t = 0; t < m.triangles.cols(); ++t)
      for (int k = 0; k < 3; ++k)
        fuzz::require(m.triangles(k, t) < static_cast<std::uint32_t>(m.vertices.cols()), "indices refer to vertices");
  } catch (const io::FormatError&) {
  }
  return 0;
}
