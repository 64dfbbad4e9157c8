// gmmx reconstruct: occupancy (or a resampled point cloud) from a saved GMM map (Section IV-B,
// Fig. 8c). The map is a .gmmx file (link format v1 keyframes, what `gmmx fit --out x.gmmx` and
// the explorer write) or a keyframe JSON (`gmmx fit --out x.json`).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/gmm_map.h"
#include "pipeline/map/gmm_sampling.h"
#include "pipeline/map/link.h"
#include "pipeline/map/octomap_export.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/mapping/gmm_json.h"
#include "tools/gmmx/cli.h"

namespace gmmx::cli {
namespace {

std::vector<Keyframe> load_keyframes(const std::string& path) {
  const std::string ext = std::filesystem::path(path).extension().string();
  if (ext == ".json") return {mapping::read_keyframe_json(path)};
  if (ext == ".gmmx") return link::load_map(path);
  throw std::invalid_argument("MAP: unknown extension \"" + ext + "\" (use .gmmx or .json)");
}

struct ReconstructOptions {
  std::string map;
  std::string box;
  float resolution_m = 0.2f;
  std::string out;
  std::size_t samples = 0;
  std::uint64_t seed = 0;
  double sample_ratio = 1.0;
  std::size_t max_samples = ReconstructionOptions{}.max_samples;
};

const Command kReconstruct{
    "reconstruct", "occupancy (OctoMap .ot/.bt, .ply of occupied voxels) or a resampled .ply from a saved GMM map",
    [](CLI::App& sub, const Globals& globals) -> std::function<int()> {
      auto o = std::make_shared<ReconstructOptions>();
      sub.add_option("map", o->map, "GMM map: .gmmx (link format v1 keyframes) or keyframe .json")->required();
      sub.add_option("--box", o->box, "region xmin,ymin,zmin,xmax,ymax,zmax in m (required unless --samples)");
      sub.add_option("--resolution", o->resolution_m, "voxel edge in m (default 0.2, the paper's grid)")
          ->check(positive_number());
      sub.add_option("--out", o->out, "output: FILE.ot (OcTree, log-odds kept), FILE.bt (binary OcTree), FILE.ply")->required();
      sub.add_option("--samples", o->samples,
                     "write N points resampled from the occupied GMMs (of the keyframes relevant to --box, if given) "
                     "as a .ply point cloud instead of occupancy")
          ->check(CLI::Range(std::size_t{1}, std::size_t{0xffffffffu}));
      sub.add_option("--seed", o->seed, "Philox seed of the resampling (default 0)");
      sub.add_option("--sample-ratio", o->sample_ratio,
                     "occupancy: samples per fitted point, per keyframe (default 1: as many as the scan had)")
          ->check(positive_number());
      sub.add_option("--max-samples", o->max_samples,
                     "occupancy: most samples drawn in all (default 2^26); above it every mixture is thinned by the "
                     "same factor")
          ->check(CLI::Range(std::size_t{1}, std::size_t{0xffffffffu}));
      return [o, &globals]() -> int {
        const auto t0 = std::chrono::steady_clock::now();
        const std::string ext = std::filesystem::path(o->out).extension().string();
        if (o->samples > 0 && ext != ".ply") throw std::invalid_argument("--samples writes a point cloud: --out must be .ply");
        if (o->samples == 0 && ext != ".ot" && ext != ".bt" && ext != ".ply")
          throw std::invalid_argument("--out: unknown extension \"" + ext + "\" (use .ot, .bt or .ply)");
        if (o->samples == 0 && o->box.empty()) throw std::invalid_argument("--box is required for occupancy output");
        rt::Runtime runtime(globals.runtime_options());
        std::vector<Keyframe> keyframes = load_keyframes(o->map);
        if (keyframes.empty()) throw std::invalid_argument(o->map + ": the map holds no keyframes");
        GmmMap map;
        for (auto& k : keyframes) map.add(std::move(k));
        if (const auto dir = std::filesystem::path(o->out).parent_path(); !dir.empty()) std::filesystem::create_directories(dir);

        if (o->samples > 0) {
          std::vector<SampleSource> sources;
          Submap sm;
          if (!o->box.empty()) {
            const Box boxes[] = {parse_box(o->box)};
            sm = map.submap(runtime, boxes);
            for (const auto& k : sm.keyframes)
              if (!k.occupied.empty()) sources.push_back({&k.occupied, keyframe_stream(k.id, false)});
          } else {
            for (const auto& k : map.keyframes())
              if (!k.occupied.empty()) sources.push_back({&k.occupied, keyframe_stream(k.id, false)});
          }
          if (sources.empty()) throw std::invalid_argument("no occupied components to sample (in --box)");
          const SampleSet set = sample_gmms(runtime, sources, o->samples, o->seed);
          io::PointCloud cloud;
          cloud.points = set.points;
          io::write_point_cloud(o->out, cloud);
          if (!globals.quiet)
            std::printf("wrote %s: %zu points resampled from %zu occupied GMMs (%zu keyframes in map)\n", o->out.c_str(),
                        std::size_t(cloud.points.cols()), sources.size(), map.size());
        } else {
          const Box box = parse_box(o->box);
          LocalGridConfig gc;
          gc.resolution_m = o->resolution_m;
          // Cells counted in double first: covering() computes integer cell keys.
          double cells = 1.0;
          for (int a = 0; a < 3; ++a) cells *= std::ceil(static_cast<double>(box.size()[a]) / static_cast<double>(o->resolution_m)) + 1.0;
          if (cells > static_cast<double>(std::numeric_limits<std::int32_t>::max()))
            throw std::invalid_argument("--box at --resolution " + io::short_number(o->resolution_m) + " m needs about " +
                                        io::short_number(cells) + " cells, more than 2^31 - 1");
          const SensorModel sensor;  // the model gmmx maps are made with (docs/map.md)
          LocalGrid grid = LocalGrid::covering(box, gc, sensor);
          ReconstructionOptions ro;
          ro.seed = o->seed;
          ro.sample_ratio = o->sample_ratio;
          ro.max_samples = o->max_samples;
          const ReconstructionStats st = reconstruct_region(runtime, map, grid, ro);
          const GridView v = grid.view();
          std::size_t occ = 0, fre = 0;
          io::PointCloud cloud;
          std::vector<Eigen::Vector3f> centres;
          for (int z = 0; z < v.spec.dims.z(); ++z)
            for (int y = 0; y < v.spec.dims.y(); ++y)
              for (int x = 0; x < v.spec.dims.x(); ++x) {
                const auto c = v.classify(v.spec.linear(x, y, z));
                if (c == CellClass::Occupied) {
                  ++occ;
                  if (ext == ".ply") centres.push_back(v.spec.center_of(x, y, z));
                } else if (c == CellClass::Free) {
                  ++fre;
                }
              }
          if (ext == ".ply") {
            cloud.points.resize(3, static_cast<Eigen::Index>(centres.size()));
            for (std::size_t i = 0; i < centres.size(); ++i) cloud.points.col(static_cast<Eigen::Index>(i)) = centres[i];
            io::write_point_cloud(o->out, cloud);
          } else {
            write_octomap(o->out, v, sensor);
          }
          if (!globals.quiet) {
            const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            std::printf("map: %zu keyframes, %zu components; used %zu keyframes, %zu components, %zu + %zu samples\n",
                        map.size(), map.component_count(), st.keyframes, st.components, st.samples_occupied, st.samples_free);
            if (st.thinning < 1.0)
              std::printf("samples thinned by %.3g to stay within --max-samples %zu\n", st.thinning, o->max_samples);
            std::printf("grid: %d x %d x %d at %.3f m: %zu occupied, %zu free, %zu unknown cells\n", v.spec.dims.x(),
                        v.spec.dims.y(), v.spec.dims.z(), static_cast<double>(v.spec.resolution_m), occ, fre,
                        v.spec.cell_count() - occ - fre);
            std::printf("wrote %s (%.1f ms, backend %s)\n", o->out.c_str(), 1e3 * s, runtime.describe().c_str());
          }
        }
        print_profile(globals, runtime);
        return 0;
      };
    }};

}  // namespace
}  // namespace gmmx::cli
