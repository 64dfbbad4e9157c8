#include "pipeline/onboard/onboard.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

#include "pipeline/field_check.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/mapping/fit_scan.h"
#include "runtime/timer.h"

namespace gmmx::onboard {

MapMode parse_mode(const std::string& text) {
  if (text == "mcg" || text == "MCG") return MapMode::Mcg;
  if (text == "og" || text == "OG") return MapMode::Og;
  throw std::invalid_argument("unknown mapping mode '" + text + "' (expected mcg or og)");
}

std::string to_string(MapMode m) { return m == MapMode::Mcg ? "mcg" : "og"; }

NonKeyframeInsert parse_non_keyframes(const std::string& text) {
  if (text == "raw") return NonKeyframeInsert::Raw;
  if (text == "fit") return NonKeyframeInsert::Fit;
  if (text == "skip") return NonKeyframeInsert::Skip;
  throw std::invalid_argument("unknown non-keyframe insertion '" + text + "' (expected raw, fit or skip)");
}

std::string to_string(NonKeyframeInsert n) {
  switch (n) {
    case NonKeyframeInsert::Raw: return "raw";
    case NonKeyframeInsert::Fit: return "fit";
    case NonKeyframeInsert::Skip: return "skip";
  }
  return "raw";
}

void OnboardConfig::validate(const std::string& path) const {
  const FieldCheck f(path);
  // seed: every value is valid.
  sensor.validate(f.key("sensor"));
  mapping::validate_with_r_max(mapping, sensor.r_max_m, f.key("mapping"));
  map.validate(f.key("map"));
  grid.validate(f.key("grid"));
  planner.validate(f.key("planner"));
  f.positive("resample_ratio", resample_ratio);
  f.box("bounds", bounds);
  f.integer("complete_after_rounds", complete_after_rounds, 1);
}

namespace {

const OnboardConfig& validated(const OnboardConfig& c) {
  c.validate();
  return c;
}

/// OG mode's recenter: the novel boxes are filled from the global sparse map (what the robot keeps
/// onboard in the baseline), cell by cell on the shared world lattice.
void fill_from_sparse(LocalGrid& local, const SparseLogOddsGrid& global, const std::vector<NovelBox>& novel) {
  const GridSpec& spec = local.spec();
  auto log_odds = local.log_odds();
  auto observed = local.observed();
  for (const auto& nb : novel) {
    for (int z = nb.cells.lo.z(); z < nb.cells.hi.z(); ++z)
      for (int y = nb.cells.lo.y(); y < nb.cells.hi.y(); ++y)
        for (int x = nb.cells.lo.x(); x < nb.cells.hi.x(); ++x) {
          const Eigen::Vector3i key = local.origin_key() + Eigen::Vector3i(x, y, z);
          if (const auto l = global.log_odds(key)) {
            const std::size_t i = spec.linear(x, y, z);
            log_odds[i] = *l;
            observed[i] = 1;
          }
        }
  }
}

mapping::MappingConfig seeded(mapping::MappingConfig m, std::uint64_t seed) {
  m.em.seed = seed;
  return m;
}

}  // namespace

ReconstructionOptions reconstruction_options(const OnboardConfig& c) {
  ReconstructionOptions o;
  o.seed = c.seed;
  o.sample_ratio = c.resample_ratio;
  o.certainty = c.reconstruction;
  o.free_rays_stop = c.free_rays_stop;
  return o;
}

Onboard::Onboard(rt::Runtime& runtime, OnboardConfig config, const Eigen::Vector3d& home)
    : runtime_(runtime),
      cfg_(validated(config)),
      home_(home),
      local_(cfg_.grid, cfg_.sensor, (home.allFinite() ? home : throw std::invalid_argument("Onboard: home is not finite"))),
      map_(cfg_.map, cfg_.sensor),
      og_(OgMapConfig{cfg_.grid.resolution_m}, cfg_.sensor),
      planner_(runtime, cfg_.planner, cfg_.sensor) {
  cfg_.mapping = seeded(cfg_.mapping, cfg_.seed);
}

Onboard::~Onboard() = default;

void Onboard::declare_free(const Eigen::Vector3d& p, double radius_m) {
  if (!p.allFinite() || !(std::isfinite(radius_m) && radius_m >= 0.0))
    throw std::invalid_argument("Onboard::declare_free: centre and radius must be finite, radius >= 0");
  const GridSpec& spec = local_.spec();
  const Eigen::Vector3f c = p.cast<float>();
  const auto r = static_cast<float>(radius_m);
  const Eigen::Vector3i lo = spec.cell_of(c - Eigen::Vector3f::Constant(r)).cwiseMax(0);
  const Eigen::Vector3i hi = spec.cell_of(c + Eigen::Vector3f::Constant(r)).cwiseMin(spec.dims - Eigen::Vector3i::Ones());
  auto log_odds = local_.log_odds();
  auto observed = local_.observed();
  for (int z = lo.z(); z <= hi.z(); ++z)
    for (int y = lo.y(); y <= hi.y(); ++y)
      for (int x = lo.x(); x <= hi.x(); ++x) {
        if ((spec.center_of(x, y, z) - c).norm() > r) continue;
        const std::size_t i = spec.linear(x, y, z);
        log_odds[i] = local_.log_odds_params().miss;
        observed[i] = 1;
      }
}

PreparedScan Onboard::prepare(const Frame& frame) const {
  rt::ScopedTimer timer(&runtime_.profiler(), "map.split");
  PreparedScan s;
  s.t = frame.t;
  s.T_W_S = frame.T_W_S;
  s.sequence = frame.sequence;
  // Sec. IV-A, Fig. 3: one split; the rays follow its decisions. The split's blocks run inside the
  // thread budget.
  s.split = runtime_.threads().run([&] { return mapping::split_scan(frame, cfg_.sensor, cfg_.mapping); });
  s.rays.append(frame, cfg_.sensor.r_max(), s.split.classes);
  return s;
}

InsertReport Onboard::insert(const PreparedScan& scan) {
  InsertReport report;
  report.rays = scan.rays.ray_count();
  report.dropped = scan.rays.dropped;
  const std::uint64_t before = next_keyframe_id_;
  raw_traced_ = false;
  if (cfg_.mode == MapMode::Mcg)
    map_mcg(scan);
  else
    map_og(scan);
  report.keyframe = next_keyframe_id_ != before;
  report.keyframe_id = before;
  return report;
}

void Onboard::map_mcg(const PreparedScan& scan) {
  rt::Profiler* prof = &runtime_.profiler();
  const ReconstructionOptions ro = reconstruction_options(cfg_);
  std::vector<NovelBox> novel;
  {
    rt::ScopedTimer timer(prof, "map.recenter");
    novel = local_.recenter(scan.T_W_S);
  }
  if (!novel.empty() && !map_.empty()) {
    rt::ScopedTimer timer(prof, "map.reconstruct");
    reconstruct_novel_boxes(runtime_, map_, local_, novel, ro);  // Sec. IV-B, Fig. 4
  }
  const bool keyframe = map_.is_new_keyframe(scan.T_W_S);
  if (keyframe || cfg_.non_keyframes == NonKeyframeInsert::Fit) {
    mapping::FitResult fit;
    {
      rt::ScopedTimer timer(prof, "map.fit");
      fit = mapping::fit_split(runtime_, scan.split, scan.T_W_S, cfg_.mapping);
    }
    Frame header;
    header.t = scan.t;
    header.T_W_S = scan.T_W_S;
    header.sequence = scan.sequence;
    Keyframe kf = fit.keyframe(header, next_keyframe_id_);
    {
      rt::ScopedTimer timer(prof, "map.insert");
      insert_keyframe(runtime_, kf, local_, ro);
    }
    if (keyframe) {
      rt::ScopedTimer timer(prof, "link.encode");
      outbox_.push_back({link::MessageKind::Keyframe, scan.t, kf.id, encode_keyframe(kf)});
      map_.add(std::move(kf));
      ++next_keyframe_id_;
    }
  } else if (cfg_.non_keyframes == NonKeyframeInsert::Raw) {
    rt::ScopedTimer timer(prof, "map.insert");
    local_.insert(runtime_, scan.rays.batch());
    raw_traced_ = true;
  }
}

void Onboard::map_og(const PreparedScan& scan) {
  rt::Profiler* prof = &runtime_.profiler();
  {
    rt::ScopedTimer timer(prof, "map.recenter");
    const auto novel = local_.recenter(scan.T_W_S);
    fill_from_sparse(local_, og_.global(), novel);
  }
  Changeset changes;
  {
    rt::ScopedTimer timer(prof, "map.insert");
    changes = og_.insert_rays(runtime_, scan.rays.batch(), &local_);
    raw_traced_ = true;  // insert_rays ends with the whole batch into the local grid
  }
  rt::ScopedTimer timer(prof, "link.encode");
  OgChangeset message;
  message.sequence = scan.sequence;
  message.t = scan.t;
  message.resolution_m = og_.config().resolution_m;
  message.voxels.reserve(changes.size());
  for (const auto& c : changes) message.voxels.push_back({c.center.x(), c.center.y(), c.center.z(), c.log_odds});
  outbox_.push_back({link::MessageKind::OgChangeset, scan.t, scan.sequence, encode_changeset(message)});
}

planner::PlanResult Onboard::plan(const planner::State& state) { return plan(local_.view(), state); }

planner::PlanResult Onboard::plan(const GridView& grid, const planner::State& state) {
  planner::PlanResult r = planner_.plan(grid, cfg_.bounds, state);
  last_coordination_ = {};
  if (!peers_.empty())
    last_coordination_ = coordinate(r, state, peers_, coordination_, cfg_.planner.primitives.stop_duration_s);
  // Completion: the memory reaches no live frontier from the vehicle (NaN: not asked this round,
  // e.g. the local grid still had frontiers in Fallback mode).
  const double d = r.memory_frontier_distance_m;
  if (!returning_ && !std::isnan(d)) {
    rounds_without_frontier_ = std::isinf(d) ? rounds_without_frontier_ + 1 : 0;
    if (rounds_without_frontier_ >= cfg_.complete_after_rounds) complete_ = true;
  }
  return r;
}

void Onboard::return_home(bool on) {
  planner_.set_goal(on ? std::optional<Eigen::Vector3f>(home_.cast<float>()) : std::nullopt);
  returning_ = on;
}

std::optional<ScanTraversal> Onboard::last_raw_traversal() const {
  if (!raw_traced_) return std::nullopt;
  return local_.last_traversal();
}

bool Onboard::merge_keyframe(Keyframe keyframe) {
  if (cfg_.mode != MapMode::Mcg) throw std::invalid_argument("Onboard::merge_keyframe: peers' keyframes need MCG mode");
  if (keyframe.id < next_keyframe_id_)
    throw std::invalid_argument("Onboard::merge_keyframe: id " + std::to_string(keyframe.id) + " is one of the robot's own");
  if (!merged_ids_.insert(keyframe.id).second) return false;
  rt::ScopedTimer timer(&runtime_.profiler(), "map.merge");
  // Its samples lie within r_max of its origin (free ones at r_max): insert it where they can reach
  // the grid.
  const GridSpec& spec = local_.spec();
  const Eigen::Vector3f lo = spec.origin_m;
  const Eigen::Vector3f hi = spec.origin_m + spec.resolution_m * spec.dims.cast<float>();
  const Eigen::Vector3f origin = keyframe.T_W_S.translation().cast<float>();
  const Eigen::Vector3f gap = (lo - origin).cwiseMax(origin - hi).cwiseMax(0.0f);
  if (gap.norm() <= cfg_.sensor.r_max() + spec.resolution_m) {
    insert_keyframe(runtime_, keyframe, local_, reconstruction_options(cfg_));
    raw_traced_ = false;  // the grid's last traversal is now this keyframe's, not the frame's
  }
  map_.add(std::move(keyframe));
  // The frontier memory learns the peer's view wherever it lies, so the planner does not send the
  // robot to frontiers a peer has cleared: the keyframe's reach, reconstructed from the whole map
  // (as the local grid would be there) on a grid of its own, folded in as the local grid is.
  if (cfg_.planner.global_frontiers.mode != planner::GlobalFrontierMode::Off) {
    const Eigen::Vector3f reach = Eigen::Vector3f::Constant(cfg_.sensor.r_max() + spec.resolution_m);
    LocalGrid seen = LocalGrid::covering(Box{origin - reach, origin + reach}, cfg_.grid, cfg_.sensor);
    reconstruct_region(runtime_, map_, seen, reconstruction_options(cfg_));
    planner_.fold_into_memory(seen.view(), cfg_.bounds);
  }
  return true;
}

void Onboard::set_peers(std::vector<PeerState> peers, const CoordinationConfig& config) {
  config.validate();
  peers_ = std::move(peers);
  coordination_ = config;
}

std::vector<OutboxMessage> Onboard::take_outbox() { return std::exchange(outbox_, {}); }

}  // namespace gmmx::onboard
