// A downstream program built against an installed gmmx (find_package(gmmx) or pkg-config gmmx):
// fits a scan, checks that the fit equals the installed `gmmx fit`'s keyframe component for
// component, reconstructs the scan's surroundings from the GMMs and checks that the returns land
// in occupied cells and the sensor's own cell is free.
// Usage: consumer SCAN|--synthetic CLI_KEYFRAME.json
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include <gmmx/pipeline/io/point_cloud_io.h>
#include <gmmx/pipeline/map/gmm_map.h>
#include <gmmx/pipeline/map/reconstruction.h>
#include <gmmx/pipeline/mapping/fit_scan.h>
#include <gmmx/pipeline/mapping/gmm_json.h>
#include <gmmx/pipeline/mapping/synthetic_scan.h>
#include <gmmx/pipeline/version.h>
#include <gmmx/runtime/runtime.h>

namespace {

// Returns the number of components; throws when the mixtures differ in any float.
std::size_t check_equal(const gmmx::Gmm& a, const gmmx::Gmm& b, const char* what) {
  if (a.size() != b.size() || a.support != b.support)
    throw std::runtime_error(std::string(what) + ": component count or support differs from gmmx fit");
  for (std::size_t m = 0; m < a.size(); ++m)
    if (std::memcmp(&a.components[m], &b.components[m], sizeof(gmmx::GaussianComponent)) != 0)
      throw std::runtime_error(std::string(what) + ": component " + std::to_string(m) + " differs from gmmx fit");
  return a.size();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: consumer SCAN|--synthetic CLI_KEYFRAME.json\n");
    return 2;
  }
  try {
    gmmx::rt::Runtime runtime(gmmx::rt::options_from_environment());
    gmmx::Frame frame;
    if (std::string(argv[1]) == "--synthetic")
      frame = gmmx::mapping::synthetic_scan();
    else
      frame.points = gmmx::io::read_point_cloud(argv[1]).points;
    const gmmx::SensorModel sensor;
    const auto fit = gmmx::mapping::fit_scan(runtime, frame, sensor, gmmx::mapping::MappingConfig{});
    const gmmx::Keyframe kf = fit.keyframe(frame, 0);
    const gmmx::Keyframe cli = gmmx::mapping::read_keyframe_json(argv[2]);
    const std::size_t components = check_equal(kf.occupied, cli.occupied, "occupied") + check_equal(kf.free, cli.free, "free");

    gmmx::GmmMap map;
    map.add(kf);
    gmmx::Box box;
    box.min = Eigen::Vector3f(-5.0f, -5.0f, -2.0f);
    box.max = Eigen::Vector3f(5.0f, 5.0f, 2.0f);
    gmmx::LocalGrid grid = gmmx::LocalGrid::covering(box, {}, sensor);
    gmmx::reconstruct_region(runtime, map, grid);
    const gmmx::GridView view = grid.view();
    std::size_t returns = 0, occupied = 0;
    for (Eigen::Index i = 0; i < frame.points.cols(); ++i) {
      const Eigen::Vector3f p = frame.points.col(i);
      const Eigen::Vector3i c = view.spec.cell_of(p);
      if (p.norm() >= sensor.r_max_m || !view.spec.in_bounds(c.x(), c.y(), c.z())) continue;
      ++returns;
      occupied += view.classify(view.spec.linear(c.x(), c.y(), c.z())) == gmmx::CellClass::Occupied;
    }
    const Eigen::Vector3i o = view.spec.cell_of(Eigen::Vector3f::Zero());
    const bool origin_free = view.classify(view.spec.linear(o.x(), o.y(), o.z())) == gmmx::CellClass::Free;
    const double share = returns ? static_cast<double>(occupied) / static_cast<double>(returns) : 0.0;
    std::printf("consumer (gmmx %s): %zu components equal to gmmx fit; %zu of %zu returns within r_max in occupied cells "
                "(%.1f %%); sensor cell %s\n",
                std::string(gmmx::version()).c_str(), components, occupied, returns, 100.0 * share,
                origin_free ? "free" : "NOT free");
    // The GMMs smooth surfaces over about a cell, so most (not all) returns fall in occupied cells.
    return returns > 0 && share > 0.5 && origin_free ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "consumer: %s\n", e.what());
    return 1;
  }
}
