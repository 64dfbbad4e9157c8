// gmmx receive: the base station. Reads a stream of link messages (v1 and v2; a file, stdin, or a
// FIFO that a running `gmmx explore --link-out` writes), rebuilds the GMM map as messages arrive,
// and writes the occupancy reconstruction (.bt), a resampled cloud, the received messages and a
// summary, at the end and (with --write-every) while the stream goes on. A corrupt message is
// skipped with a warning naming its offset; the next one is found by its magic (link_stream.h).
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <fcntl.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "pipeline/io/input_limits.h"
#include "pipeline/io/point_cloud_io.h"
#include "pipeline/map/gmm_sampling.h"
#include "pipeline/map/link_stream.h"
#include "pipeline/map/octomap_export.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/map/roc.h"
#include "tools/gmmx/cli.h"

namespace gmmx::cli {
namespace {

struct ReceiveOptions {
  std::string input = "-";
  std::string out = "out/receive";
  std::string box;
  float resolution_m = 0.2f;
  std::size_t cloud_points = 1000000;
  std::size_t write_every = 0;
  std::uint64_t seed = 0;
  std::string compare;
};

/// Bounding box of every component mean and keyframe origin, grown by `margin_m`.
Box map_bounds(const GmmMap& map, float margin_m) {
  Box b;
  b.min = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  b.max = Eigen::Vector3f::Constant(std::numeric_limits<float>::lowest());
  auto grow = [&](const Eigen::Vector3f& p) {
    b.min = b.min.cwiseMin(p);
    b.max = b.max.cwiseMax(p);
  };
  for (const auto& k : map.keyframes()) {
    grow(k.T_W_S.translation().cast<float>());
    for (const Gmm* g : {&k.occupied, &k.free})
      for (const auto& c : g->components) grow(c.mean_vec());
  }
  b.min.array() -= margin_m;
  b.max.array() += margin_m;
  return b;
}

nlohmann::json summary_json(const link::StreamReader& reader, const link::BaseStation& station) {
  nlohmann::json j;
  j["bytes_read"] = reader.bytes_fed();
  j["keyframes"] = station.map().size();
  j["components"] = station.map().component_count();
  j["duplicate_keyframes"] = station.duplicate_keyframes();
  j["newest_keyframe_t_s"] = station.newest_keyframe_t();
  nlohmann::json kinds = nlohmann::json::array();
  std::uint64_t bytes = 0;
  for (const auto& [key, c] : station.counts()) {
    kinds.push_back({{"kind", std::string(link::to_string(key.first))},
                     {"version", key.second},
                     {"messages", c.messages},
                     {"bytes", c.bytes},
                     {"occupied_components", c.occupied_components},
                     {"free_components", c.free_components}});
    bytes += c.bytes;
  }
  j["messages"] = kinds;
  j["bytes_received"] = bytes;
  nlohmann::json errors = nlohmann::json::array();
  for (const auto& e : reader.errors())
    errors.push_back({{"offset", e.offset}, {"skipped_bytes", e.skipped}, {"code", std::string(link::to_string(e.code))}, {"what", e.what}});
  j["errors"] = errors;
  return j;
}

/// Writes DIR/map.bt, DIR/map_cloud.ply, DIR/received.gmmx and DIR/summary.json.
void write_outputs(const ReceiveOptions& o, rt::Runtime& runtime, const link::StreamReader& reader,
                   const link::BaseStation& station, const std::vector<std::uint8_t>& received, bool quiet) {
  namespace fs = std::filesystem;
  fs::create_directories(o.out);
  nlohmann::json j = summary_json(reader, station);
  {
    const std::string path = (fs::path(o.out) / "received.gmmx").string();
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    f.write(reinterpret_cast<const char*>(received.data()), static_cast<std::streamsize>(received.size()));
    f.close();
    if (!f) throw std::runtime_error("cannot write " + path);
  }
  const GmmMap& map = station.map();
  if (!map.empty()) {
    const Box box = o.box.empty() ? map_bounds(map, 1.0f) : parse_box(o.box);
    double cells = 1.0;
    for (int a = 0; a < 3; ++a) cells *= std::ceil(static_cast<double>(box.size()[a]) / static_cast<double>(o.resolution_m)) + 1.0;
    if (cells > static_cast<double>(std::numeric_limits<std::int32_t>::max()))
      throw std::invalid_argument("the box at --resolution " + io::short_number(o.resolution_m) + " m needs about " +
                                  io::short_number(cells) + " cells, more than 2^31 - 1 (give a smaller --box)");
    LocalGridConfig gc;
    gc.resolution_m = o.resolution_m;
    const SensorModel sensor;  // the model gmmx maps are made with
    LocalGrid grid = LocalGrid::covering(box, gc, sensor);
    ReconstructionOptions ro;
    ro.seed = o.seed;
    const ReconstructionStats st = reconstruct_region(runtime, map, grid, ro);
    const std::size_t leaves = write_octomap((fs::path(o.out) / "map.bt").string(), grid.view(), sensor);
    j["reconstruction"] = {{"box", {box.min.x(), box.min.y(), box.min.z(), box.max.x(), box.max.y(), box.max.z()}},
                           {"resolution_m", o.resolution_m},
                           {"samples", st.samples_occupied + st.samples_free},
                           {"octomap_leaves", leaves}};
    if (!o.compare.empty()) {
      // The other map (e.g. the onboard map.gmmx) reconstructed on the same grid is the reference:
      // the AUC of the received map's occupancy on the cells known there.
      GmmMap reference_map;
      for (auto& k : link::load_map(o.compare)) reference_map.add(std::move(k));
      LocalGrid reference = LocalGrid::covering(box, gc, sensor);
      (void)reconstruct_region(runtime, reference_map, reference, ro);
      const OccupancyAuc auc = occupancy_auc(reference.view(), grid.view());
      j["compare"] = {{"map", o.compare},
                      {"keyframes", reference_map.size()},
                      {"components", reference_map.component_count()},
                      {"auc", auc.auc},
                      {"occupied_cells", auc.positives},
                      {"free_cells", auc.negatives}};
      if (!quiet)
        std::printf("receive: occupancy AUC against %s's reconstruction: %.4f (%zu occupied, %zu free cells)\n", o.compare.c_str(),
                    auc.auc, auc.positives, auc.negatives);
    }
    write_map_cloud(runtime, map.keyframes(), o.cloud_points, o.seed, (fs::path(o.out) / "map_cloud.ply").string());
  }
  const std::string path = (fs::path(o.out) / "summary.json").string();
  std::ofstream f(path);
  f << j.dump(2) << '\n';
  f.close();
  if (!f) throw std::runtime_error("cannot write " + path);
  if (!quiet)
    std::printf("receive: %zu keyframes, %zu components, %llu bytes received, %zu errors; wrote %s\n", map.size(),
                map.component_count(), static_cast<unsigned long long>(j["bytes_received"].get<std::uint64_t>()),
                reader.errors().size(), o.out.c_str());
}

const Command kReceive{
    "receive", "base station: rebuild the map from a stream of link messages (file, stdin or FIFO) and write .bt, cloud, summary",
    [](CLI::App& sub, const Globals& globals) -> std::function<int()> {
      auto o = std::make_shared<ReceiveOptions>();
      sub.add_option("input", o->input, "the stream: a file, a FIFO (read until its writer closes it) or - for stdin")
          ->capture_default_str();
      sub.add_option("--out", o->out, "output directory: map.bt, map_cloud.ply, received.gmmx, summary.json")
          ->capture_default_str();
      sub.add_option("--box", o->box, "reconstruction region xmin,ymin,zmin,xmax,ymax,zmax in m (default: the received "
                                      "means and origins, grown by 1 m)");
      sub.add_option("--resolution", o->resolution_m, "voxel edge of map.bt in m")->check(positive_number())->capture_default_str();
      sub.add_option("--cloud-points", o->cloud_points, "points of map_cloud.ply resampled from the occupied GMMs (0: none)")
          ->capture_default_str();
      sub.add_option("--write-every", o->write_every, "also write the outputs after every N-th new keyframe (0: at the end only)")
          ->capture_default_str();
      sub.add_option("--seed", o->seed, "Philox seed of the resampling")->capture_default_str();
      sub.add_option("--compare", o->compare,
                     "a .gmmx map (e.g. the explorer's onboard map.gmmx): summary.json gets the occupancy AUC of the "
                     "received map against its reconstruction on the same grid");
      return [o, &globals]() -> int {
        rt::Runtime runtime(globals.runtime_options());
        const bool from_stdin = o->input == "-";
        const int fd = from_stdin ? STDIN_FILENO : ::open(o->input.c_str(), O_RDONLY);
        if (fd < 0) throw std::runtime_error("cannot open " + o->input + ": " + std::strerror(errno));
        link::StreamReader reader;
        link::BaseStation station;
        std::vector<std::uint8_t> received;
        std::size_t reported_errors = 0, keyframes_at_write = 0;
        std::vector<std::uint8_t> chunk(std::size_t{1} << 16);
        auto drain = [&] {
          while (auto r = reader.next()) {
            station.receive(*r);
            received.insert(received.end(), r->bytes.begin(), r->bytes.end());
          }
          for (; reported_errors < reader.errors().size(); ++reported_errors) {
            const auto& e = reader.errors()[reported_errors];
            std::fprintf(stderr, "gmmx receive: warning: skipped %llu bytes at offset %llu: %s\n",
                         static_cast<unsigned long long>(e.skipped), static_cast<unsigned long long>(e.offset), e.what.c_str());
          }
          if (o->write_every > 0 && station.map().size() >= keyframes_at_write + o->write_every) {
            keyframes_at_write = station.map().size();
            write_outputs(*o, runtime, reader, station, received, true);
          }
        };
        for (;;) {
          const ssize_t n = ::read(fd, chunk.data(), chunk.size());
          if (n < 0) {
            if (errno == EINTR) continue;
            const std::string why = std::strerror(errno);
            if (!from_stdin) ::close(fd);
            throw std::runtime_error("reading " + o->input + " failed: " + why);
          }
          if (n == 0) break;
          if (reader.bytes_fed() + static_cast<std::uint64_t>(n) > io::input_limits().max_bytes)
            throw std::runtime_error(o->input + ": more than the input limit of " + io::short_number(static_cast<double>(io::input_limits().max_bytes)) + " bytes");
          reader.feed({chunk.data(), static_cast<std::size_t>(n)});
          drain();
        }
        if (!from_stdin) ::close(fd);
        reader.finish();
        drain();
        write_outputs(*o, runtime, reader, station, received, globals.quiet);
        print_profile(globals, runtime);
        return 0;
      };
    }};

}  // namespace
}  // namespace gmmx::cli
