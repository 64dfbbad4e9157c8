#pragma once
// The field lists of gmmx's config structs for pipeline/config/config_json.h: one
// ConfigFields<T> per struct, every field once, under its C++ name. A field added to one of these
// structs must be added here too (tests/test_config.cpp checks each list's key count against the
// struct).

#include <array>
#include <string>
#include <utility>

#include "pipeline/config/config_json.h"
#include "pipeline/explore/explorer.h"
#include "pipeline/field_check.h"
#include "pipeline/map/reconstruction.h"
#include "pipeline/replay/map_run.h"

namespace gmmx::config {

namespace detail {
/// EnumNames from a table of (value, name) pairs.
template <class E, std::size_t N>
struct NamedEnum {
  using Table = std::array<std::pair<E, const char*>, N>;
  static E parse(const Table& table, const std::string& text) {
    std::string names;
    for (const auto& [e, name] : table) {
      if (text == name) return e;
      names += (names.empty() ? "" : ", ") + std::string(name);
    }
    throw std::invalid_argument("unknown name \"" + text + "\" (expected one of " + names + ")");
  }
  static std::string name(const Table& table, E value) {
    for (const auto& [e, name] : table)
      if (e == value) return name;
    throw std::invalid_argument("enum value without a name");
  }
};
}  // namespace detail

#define GMMX_CONFIG_ENUM(E, N, ...)                                                                        \
  template <>                                                                                              \
  struct EnumNames<E> {                                                                                    \
    static constexpr std::array<std::pair<E, const char*>, N> kTable{{__VA_ARGS__}};                      \
    static E parse(const std::string& text) { return detail::NamedEnum<E, N>::parse(kTable, text); }       \
    static std::string name(E value) { return detail::NamedEnum<E, N>::name(kTable, value); }              \
  }

GMMX_CONFIG_ENUM(onboard::MapMode, 2, {onboard::MapMode::Mcg, "mcg"}, {onboard::MapMode::Og, "og"});
GMMX_CONFIG_ENUM(onboard::NonKeyframeInsert, 3, {onboard::NonKeyframeInsert::Raw, "raw"},
                 {onboard::NonKeyframeInsert::Fit, "fit"}, {onboard::NonKeyframeInsert::Skip, "skip"});
GMMX_CONFIG_ENUM(planner::FrontierMetric, 2, {planner::FrontierMetric::Euclidean, "euclidean"},
                 {planner::FrontierMetric::Geodesic, "geodesic"});
GMMX_CONFIG_ENUM(planner::GlobalFrontierMode, 3, {planner::GlobalFrontierMode::Off, "off"},
                 {planner::GlobalFrontierMode::Fallback, "fallback"}, {planner::GlobalFrontierMode::Always, "always"});
GMMX_CONFIG_ENUM(planner::PlannerObjective, 2, {planner::PlannerObjective::Csqmi, "csqmi"},
                 {planner::PlannerObjective::NearestFrontier, "nearest-frontier"});
GMMX_CONFIG_ENUM(SubmapCandidates, 2, {SubmapCandidates::KdTree, "kd_tree"},
                 {SubmapCandidates::KeyframeOrigins, "keyframe_origins"});
GMMX_CONFIG_ENUM(explore::AfterComplete, 3, {explore::AfterComplete::Stop, "stop"},
                 {explore::AfterComplete::Return, "return"}, {explore::AfterComplete::Continue, "continue"});
GMMX_CONFIG_ENUM(ReconstructionCertainty, 2, {ReconstructionCertainty::Observation, "observation"},
                 {ReconstructionCertainty::Clamped, "clamped"});
GMMX_CONFIG_ENUM(sim::TraceMode, 2, {sim::TraceMode::Single, "single"}, {sim::TraceMode::Packet16, "packet16"});
#undef GMMX_CONFIG_ENUM

#define GMMX_CONFIG_FIELDS(T, ...)       \
  template <>                            \
  struct ConfigFields<T> {               \
    template <class V>                   \
    static void visit(V& v, T& c) {      \
      __VA_ARGS__                        \
    }                                    \
  }

GMMX_CONFIG_FIELDS(SensorModel, v("r_max_m", c.r_max_m); v("p_hit", c.p_hit); v("p_miss", c.p_miss);
                   v("p_clamp_min", c.p_clamp_min); v("p_clamp_max", c.p_clamp_max); v("p_occupied", c.p_occupied););
GMMX_CONFIG_FIELDS(mapping::EmConfig, v("max_iter", c.max_iter); v("tol", c.tol); v("reg_covar", c.reg_covar);
                   v("seed", c.seed); v("kmeans_iter", c.kmeans_iter); v("max_points_per_component", c.max_points_per_component););
GMMX_CONFIG_FIELDS(mapping::MappingConfig, v("windows", c.windows); v("components", c.components);
                   v("min_range_m", c.min_range_m); v("em", c.em););
GMMX_CONFIG_FIELDS(GmmMapConfig, v("keyframe_half_extent_m", c.keyframe_half_extent_m);
                   v("query_radius_factor", c.query_radius_factor); v("box_margin_m", c.box_margin_m);
                   v("candidates", c.candidates););
GMMX_CONFIG_FIELDS(LocalGridConfig, v("size_m", c.size_m); v("resolution_m", c.resolution_m);
                   v("lattice_anchor_m", c.lattice_anchor_m););
GMMX_CONFIG_FIELDS(planner::LibrarySpec, v("id", c.id); v("duration_factor", c.duration_factor);
                   v("x_direction", c.x_direction); v("n_omega", c.n_omega); v("n_vz", c.n_vz););
GMMX_CONFIG_FIELDS(planner::PrimitiveLibraryConfig, v("tau_s", c.tau_s); v("v_max_mps", c.v_max_mps);
                   v("v_x_mps", c.v_x_mps); v("v_z_max_mps", c.v_z_max_mps); v("omega_max_radps", c.omega_max_radps);
                   v("replan_period_s", c.replan_period_s); v("stop_duration_s", c.stop_duration_s);
                   v("libraries", c.libraries););
GMMX_CONFIG_FIELDS(planner::CsqmiConfig, v("step_m", c.step_m); v("noise_sigma_m", c.noise_sigma_m);
                   v("band_cells", c.band_cells););
GMMX_CONFIG_FIELDS(planner::FrontierMemoryConfig, v("mode", c.mode); v("resolution_m", c.resolution_m);
                   v("give_up_radius_m", c.give_up_radius_m); v("give_up_rounds", c.give_up_rounds);
                   v("stall_rounds", c.stall_rounds); v("stall_progress_m", c.stall_progress_m);
                   v("view_give_up_rounds", c.view_give_up_rounds); v("view_range_m", c.view_range_m);
                   v("view_half_fov_rad", c.view_half_fov_rad);
                   v("wall_cost_factor", c.wall_cost_factor); v("margin_m", c.margin_m); v("margin_z_m", c.margin_z_m);
                   v("horizontal_only", c.horizontal_only); v("frontiers_in_margin", c.frontiers_in_margin);
                   v("memory_limit_bytes", c.memory_limit_bytes););
GMMX_CONFIG_FIELDS(planner::PlannerConfig, v("objective", c.objective); v("primitives", c.primitives); v("collision_radius_m", c.collision_radius_m);
                   v("collision_half_height_m", c.collision_half_height_m); v("frontier_metric", c.frontier_metric);
                   v("alpha", c.alpha); v("csqmi", c.csqmi); v("certain_free_log_odds", c.certain_free_log_odds);
                   v("certain_occupied_log_odds", c.certain_occupied_log_odds); v("beam_elevations", c.beam_elevations);
                   v("beam_azimuths", c.beam_azimuths); v("beam_half_fov_rad", c.beam_half_fov_rad);
                   v("path_step_cells", c.path_step_cells); v("keep_inside_bounds", c.keep_inside_bounds);
                   v("travel_margin_m", c.travel_margin_m); v("travel_margin_z_m", c.travel_margin_z_m);
                   v("global_frontiers", c.global_frontiers););
GMMX_CONFIG_FIELDS(onboard::OnboardConfig, v("mode", c.mode); v("seed", c.seed); v("sensor", c.sensor);
                   v("mapping", c.mapping); v("map", c.map); v("grid", c.grid); v("planner", c.planner);
                   v("non_keyframes", c.non_keyframes); v("reconstruction", c.reconstruction);
                   v("free_rays_stop", c.free_rays_stop); v("resample_ratio", c.resample_ratio); v("bounds", c.bounds);
                   v("complete_after_rounds", c.complete_after_rounds););
GMMX_CONFIG_FIELDS(sim::LidarConfig, v("beams", c.beams); v("elevation_min_deg", c.elevation_min_deg);
                   v("elevation_max_deg", c.elevation_max_deg); v("azimuth_samples", c.azimuth_samples);
                   v("rate_hz", c.rate_hz); v("max_range_m", c.max_range_m); v("min_range_m", c.min_range_m);
                   v("range_noise_std_m", c.range_noise_std_m); v("seed", c.seed); v("trace_mode", c.trace_mode););
GMMX_CONFIG_FIELDS(link::Quantisation, v("mean_step_m", c.mean_step_m); v("log_sd_step", c.log_sd_step);
                   v("ratio_step", c.ratio_step); v("weight_bits", c.weight_bits); v("ratio_floor_m", c.ratio_floor_m););
GMMX_CONFIG_FIELDS(link::KeyframeCoding, v("occupied", c.occupied); v("free", c.free););
GMMX_CONFIG_FIELDS(link::NoveltyConfig, v("max_hellinger", c.max_hellinger); v("overlap_radius_m", c.overlap_radius_m););
GMMX_CONFIG_FIELDS(explore::ExplorerConfig, v("onboard", c.onboard); v("duration_s", c.duration_s); v("seed", c.seed);
                   v("lidar", c.lidar); v("bounds", c.bounds); v("metrics_period_s", c.metrics_period_s);
                   v("vehicle_radius_m", c.vehicle_radius_m); v("start_free_radius_m", c.start_free_radius_m);
                   v("stop_after_stuck_rounds", c.stop_after_stuck_rounds); v("after_complete", c.after_complete);
                   v("home_radius_m", c.home_radius_m); v("reachable_coverage", c.reachable_coverage);
                   v("start_index", c.start_index); v("link_version", c.link_version); v("link_coding", c.link_coding);
                   v("link_novelty", c.link_novelty); v("link_rate_bps", c.link_rate_bps); v("link_quality", c.link_quality););
GMMX_CONFIG_FIELDS(replay::MapRunConfig, v("onboard", c.onboard); v("realtime", c.realtime); v("max_frames", c.max_frames););
GMMX_CONFIG_FIELDS(ReconstructionOptions, v("seed", c.seed); v("sample_ratio", c.sample_ratio);
                   v("max_range_m", c.max_range_m); v("max_samples", c.max_samples); v("certainty", c.certainty);
                   v("free_rays_stop", c.free_rays_stop););
#undef GMMX_CONFIG_FIELDS

/// The settings of `gmmx fit`: the sensor model (its r_max splits the scan) and the mapping stage.
struct FitConfig {
  SensorModel sensor;
  mapping::MappingConfig mapping;

  /// Throws std::invalid_argument "path.field: must be RANGE, got VALUE" (pipeline/field_check.h).
  void validate(const std::string& path = "FitConfig") const {
    const FieldCheck f(path);
    sensor.validate(f.key("sensor"));
    mapping::validate_with_r_max(mapping, sensor.r_max_m, f.key("mapping"));
  }
};
template <>
struct ConfigFields<FitConfig> {
  template <class V>
  static void visit(V& v, FitConfig& c) {
    v("sensor", c.sensor);
    v("mapping", c.mapping);
  }
};

}  // namespace gmmx::config
