// Base-station map quality and the rate-distortion sweep (link_quality.h).
#include "pipeline/explore/link_quality.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

#include "pipeline/io/input_limits.h"
#include "pipeline/map/local_grid.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/map/roc.h"
#include "pipeline/sim/reachable.h"
#include "runtime/runtime.h"

namespace gmmx::explore {

OccupancyTruth occupancy_truth(rt::Runtime& runtime, const sim::TriangleMesh& mesh, const Box& bounds, const Eigen::Vector3f& start_m,
                               float resolution_m, std::shared_ptr<const CellSet> free) {
  OccupancyTruth t;
  t.bounds = bounds;
  t.resolution_m = resolution_m;
  t.occupied = sim::blocked_cells(runtime, mesh, bounds, resolution_m);
  if (!free) {
    sim::ReachableQuery q;
    q.start_m = start_m;
    q.bounds = bounds;
    q.resolution_m = resolution_m;
    free = std::make_shared<const CellSet>(sim::reachable_cached(runtime, mesh, q).cells);
  }
  t.free = std::move(free);
  return t;
}

nlohmann::json to_json(const MapQuality& q) {
  return {{"auc", q.auc},
          {"occupied_cells", q.occupied_cells},
          {"free_cells", q.free_cells},
          {"known_cells", q.known_cells},
          {"entropy_reduction_nats", q.entropy_reduction_nats},
          {"components", q.components}};
}

std::vector<MapQuality> map_quality(rt::Runtime& runtime, const OccupancyTruth& truth, std::span<const GmmMap* const> maps,
                                    std::uint64_t seed) {
  if (maps.empty()) throw std::invalid_argument("map_quality: no map given");
  LocalGridConfig gc;
  gc.resolution_m = truth.resolution_m;
  const SensorModel sensor;  // the model gmmx maps are made with
  ReconstructionOptions ro;
  ro.seed = seed;
  std::vector<MapQuality> out;
  // The observed region's cells and their labels, from the reference's reconstruction.
  std::vector<std::size_t> cells;
  std::vector<std::uint8_t> labels;
  for (std::size_t m = 0; m < maps.size(); ++m) {
    LocalGrid grid = LocalGrid::covering(truth.bounds, gc, sensor);
    (void)reconstruct_region(runtime, *maps[m], grid, ro);
    const GridView v = grid.view();
    const std::size_t n = v.spec.cell_count();
    MapQuality q;
    q.components = maps[m]->component_count();
    // N ln 2 - H: an unknown cell contributes ln 2 to both, so only the known cells are summed.
    double known_entropy = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      if (!v.known(i)) continue;
      ++q.known_cells;
      const double p = static_cast<double>(v.probability(i));
      if (p > 0.0 && p < 1.0) known_entropy -= p * std::log(p) + (1.0 - p) * std::log(1.0 - p);
    }
    q.entropy_reduction_nats = static_cast<double>(q.known_cells) * std::log(2.0) - known_entropy;
    if (m == 0) {
      for (std::size_t i = 0; i < n; ++i) {
        if (!v.known(i)) continue;
        const Eigen::Vector3i key = grid.origin_key() + v.spec.cell_coords(i);
        if (truth.occupied.contains(key)) {
          cells.push_back(i);
          labels.push_back(1);
        } else if (truth.free && truth.free->contains(key)) {
          cells.push_back(i);
          labels.push_back(0);
        }
      }
    }
    std::vector<float> scores(cells.size());
    for (std::size_t j = 0; j < cells.size(); ++j) scores[j] = v.probability(cells[j]);
    for (auto l : labels) (l ? q.occupied_cells : q.free_cells)++;
    if (q.occupied_cells == 0 || q.free_cells == 0)
      throw std::invalid_argument("map_quality: the reference map's reconstruction observes " + std::to_string(q.occupied_cells) +
                                  " occupied and " + std::to_string(q.free_cells) + " free ground-truth cells (both needed)");
    q.auc = roc_auc(scores, labels);
    out.push_back(q);
  }
  return out;
}

std::vector<RateDistortionRow> rate_distortion(rt::Runtime& runtime, const OccupancyTruth& truth, std::span<const Keyframe> keyframes,
                                               std::span<const link::KeyframeCoding> codings, std::uint64_t seed) {
  std::vector<GmmMap> maps(codings.size() + 1);
  std::vector<RateDistortionRow> rows(codings.size() + 1);
  for (const auto& k : keyframes) {
    maps[0].add(k);
    rows[0].bytes += link::encode_keyframe(k).size();
    rows[0].components += k.occupied.size() + k.free.size();
  }
  for (std::size_t c = 0; c < codings.size(); ++c) {
    rows[c + 1].coding = codings[c];
    for (const auto& k : keyframes) {
      const auto bytes = link::encode_keyframe_v2(k, codings[c]);
      rows[c + 1].bytes += bytes.size();
      Keyframe d = link::decode_keyframe(bytes);
      rows[c + 1].components += d.occupied.size() + d.free.size();
      maps[c + 1].add(std::move(d));
    }
  }
  std::vector<const GmmMap*> pointers;
  for (const auto& m : maps) pointers.push_back(&m);
  const std::vector<MapQuality> q = map_quality(runtime, truth, pointers, seed);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    rows[r].quality = q[r];
    rows[r].bits_per_component =
        rows[r].components == 0 ? 0.0 : 8.0 * static_cast<double>(rows[r].bytes) / static_cast<double>(rows[r].components);
  }
  return rows;
}

namespace {

nlohmann::json to_json(const link::Quantisation& q) {
  return {{"mean_step_m", q.mean_step_m},
          {"log_sd_step", q.log_sd_step},
          {"ratio_step", q.ratio_step},
          {"ratio_floor_m", q.ratio_floor_m},
          {"weight_bits", q.weight_bits}};
}

link::Quantisation parse_quantisation(const std::string& text, const std::string& whole) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    double x = 0.0;
    try {
      x = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size()) throw std::invalid_argument("coding '" + whole + "': '" + item + "' is not a number");
    v.push_back(x);
  }
  if (v.size() != 4 && v.size() != 5)
    throw std::invalid_argument("coding '" + whole + "': give mean_step_m,log_sd_step,ratio_step,weight_bits[,ratio_floor_m]");
  if (v[3] != std::floor(v[3]) || std::abs(v[3]) > 64.0)
    throw std::invalid_argument("coding '" + whole + "': weight_bits must be an integer");
  link::Quantisation q{v[0], v[1], v[2], static_cast<int>(v[3]), v.size() == 5 ? v[4] : 0.0};
  q.validate();
  return q;
}

}  // namespace

nlohmann::json to_json(std::span<const RateDistortionRow> rows) {
  nlohmann::json out = nlohmann::json::array();
  for (std::size_t r = 0; r < rows.size(); ++r) {
    nlohmann::json j = {{"format", r == 0 ? "v1" : "v2"},
                        {"bytes", rows[r].bytes},
                        {"components", rows[r].components},
                        {"bits_per_component", rows[r].bits_per_component},
                        {"quality", to_json(rows[r].quality)}};
    if (r > 0) j["coding"] = {{"occupied", to_json(rows[r].coding.occupied)}, {"free", to_json(rows[r].coding.free)}};
    out.push_back(j);
  }
  return out;
}

link::KeyframeCoding parse_coding(const std::string& text) {
  const auto slash = text.find('/');
  if (slash == std::string::npos) {
    const link::Quantisation q = parse_quantisation(text, text);
    return {q, q};
  }
  return {parse_quantisation(text.substr(0, slash), text), parse_quantisation(text.substr(slash + 1), text)};
}

std::string to_string(const link::KeyframeCoding& coding) {
  auto one = [](const link::Quantisation& q) {
    return io::short_number(q.mean_step_m) + "," + io::short_number(q.log_sd_step) + "," + io::short_number(q.ratio_step) + "," +
           std::to_string(q.weight_bits) + "," + io::short_number(q.ratio_floor_m);
  };
  return one(coding.occupied) + "/" + one(coding.free);
}

}  // namespace gmmx::explore
