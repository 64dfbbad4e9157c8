// Config files (pipeline/config): every field of every config struct is listed (checked against the
// struct's own field count), values round-trip, bad files are rejected naming the key, enum names
// agree with the parsers the command line uses, and the CLI's --config / --dump-config / --version.
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "pipeline/config/config_fields.h"
#include "pipeline/config/config_file.h"
#include "pipeline/replay/map_run.h"
#include "runtime/build_info.h"
#include "support/test_support.h"

namespace gmmx::config {
namespace {

// Aggregate field counting: T{AnyField x N} is well formed exactly for N <= the number of fields.
// AnyField converts only to types without greedy converting constructors (scalars, enums,
// aggregates, Eigen vectors, std::vector); std::optional<X> members take it through their own
// constructor from X.
template <class T>
struct IsCountable : std::bool_constant<!std::is_class_v<T> || std::is_aggregate_v<T> ||
                                        detail::IsEigenVector<T>::value || detail::IsVector<T>::value> {};
struct AnyField {
  template <class T>
    requires IsCountable<T>::value
  operator T() const;  // unevaluated contexts only
};
template <class T, std::size_t... I>
constexpr bool brace_constructible(std::index_sequence<I...>) {
  return requires { T{(void(I), AnyField{})...}; };
}
template <class T, std::size_t N = 0>
constexpr std::size_t field_count() {
  if constexpr (N < 64 && brace_constructible<T>(std::make_index_sequence<N + 1>{}))
    return field_count<T, N + 1>();
  else
    return N;
}

template <class T>
void expect_all_fields_listed(const char* name) {
  static_assert(std::is_aggregate_v<T>);
  EXPECT_EQ(to_json(T{}).size(), field_count<T>()) << name << ": a field is missing from pipeline/config/config_fields.h";
}

TEST(Config, EveryFieldOfEveryStructIsListed) {
  EXPECT_EQ(field_count<Box>(), 2u);  // the counter itself, on a struct whose fields are known
  expect_all_fields_listed<SensorModel>("SensorModel");
  expect_all_fields_listed<mapping::EmConfig>("EmConfig");
  expect_all_fields_listed<mapping::MappingConfig>("MappingConfig");
  expect_all_fields_listed<GmmMapConfig>("GmmMapConfig");
  expect_all_fields_listed<LocalGridConfig>("LocalGridConfig");
  expect_all_fields_listed<planner::LibrarySpec>("LibrarySpec");
  expect_all_fields_listed<planner::PrimitiveLibraryConfig>("PrimitiveLibraryConfig");
  expect_all_fields_listed<planner::CsqmiConfig>("CsqmiConfig");
  expect_all_fields_listed<planner::FrontierMemoryConfig>("FrontierMemoryConfig");
  expect_all_fields_listed<planner::PlannerConfig>("PlannerConfig");
  expect_all_fields_listed<onboard::OnboardConfig>("OnboardConfig");
  expect_all_fields_listed<sim::LidarConfig>("LidarConfig");
  expect_all_fields_listed<explore::ExplorerConfig>("ExplorerConfig");
  expect_all_fields_listed<ReconstructionOptions>("ReconstructionOptions");
  expect_all_fields_listed<FitConfig>("FitConfig");
  expect_all_fields_listed<replay::MapRunConfig>("MapRunConfig");
}

TEST(Config, DefaultsAreWrittenWithTheirValues) {
  const nlohmann::json j = to_json(explore::ExplorerConfig{});
  EXPECT_EQ(j.at("duration_s").get<double>(), 300.0);
  EXPECT_EQ(j.at("onboard").at("mode"), "mcg");
  EXPECT_EQ(j.at("onboard").at("mapping").at("windows"), 10);
  EXPECT_EQ(j.at("onboard").at("sensor").at("r_max_m").get<double>(), 5.0);
  EXPECT_EQ(j.at("onboard").at("map").at("keyframe_half_extent_m"), nlohmann::json::array({2.0, 2.0, 1.0}));
  EXPECT_TRUE(j.at("bounds").is_null());
  EXPECT_EQ(j.at("onboard").at("planner").at("primitives").at("libraries").size(),
            planner::PrimitiveLibraryConfig{}.libraries.size());
  EXPECT_EQ(j.at("onboard").at("planner").at("global_frontiers").at("mode"), "always");
}

TEST(Config, ChangedValuesRoundTrip) {
  explore::ExplorerConfig c;
  c.duration_s = 12.5;
  c.seed = 1234567890123ull;
  c.onboard.mode = onboard::MapMode::Og;
  c.onboard.mapping.em.tol = 1e-5;
  c.onboard.grid.size_m = Eigen::Vector3f(10.0f, 8.0f, 4.0f);
  c.onboard.planner.certain_free_log_odds = -1.5f;
  c.onboard.planner.primitives.libraries.resize(2);
  c.onboard.planner.primitives.libraries[1].n_omega = 7;
  c.onboard.map.candidates = SubmapCandidates::KdTree;
  c.bounds = Box{Eigen::Vector3f(-1.0f, -2.0f, -3.0f), Eigen::Vector3f(4.0f, 5.0f, 6.0f)};
  c.after_complete = explore::AfterComplete::Continue;
  c.lidar.range_noise_std_m = 0.01f;
  explore::ExplorerConfig back;
  from_json(nlohmann::json::parse(to_json(c).dump()), back);
  EXPECT_EQ(to_json(back), to_json(c));
  EXPECT_EQ(back.seed, c.seed);
  EXPECT_EQ(back.onboard.mode, onboard::MapMode::Og);
  EXPECT_EQ(back.onboard.planner.primitives.libraries.size(), 2u);
  EXPECT_EQ(back.onboard.planner.primitives.libraries[1].n_omega, 7);
  ASSERT_TRUE(back.bounds.has_value());
  EXPECT_EQ(back.bounds->max, c.bounds->max);
  EXPECT_EQ(back.onboard.planner.certain_free_log_odds, -1.5f);
  EXPECT_EQ(back.lidar.range_noise_std_m, 0.01f);
}

TEST(Config, PartialFilesKeepTheOtherValues) {
  explore::ExplorerConfig c;
  c.vehicle_radius_m = 0.4;
  from_json(nlohmann::json::parse(R"({"onboard": {"planner": {"alpha": 2.5}}, "bounds": null})"), c);
  EXPECT_EQ(c.onboard.planner.alpha, 2.5);
  EXPECT_EQ(c.vehicle_radius_m, 0.4);
  EXPECT_EQ(c.onboard.planner.collision_radius_m, planner::PlannerConfig{}.collision_radius_m);
}

// The message of the invalid_argument from_json throws for `text` (empty if none).
std::string error_of(const std::string& text) {
  explore::ExplorerConfig c;
  const std::string before = to_json(c).dump();
  try {
    from_json(nlohmann::json::parse(text), c);
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(to_json(c).dump(), before) << "a failed read must leave the config unchanged";
    return e.what();
  }
  return {};
}

TEST(Config, BadFilesAreRejectedNamingTheKey) {
  using ::testing::HasSubstr;
  EXPECT_THAT(error_of(R"({"onboard": {"planner": {"alphaa": 1}}})"), HasSubstr("onboard.planner.alphaa: unknown key"));
  EXPECT_THAT(error_of(R"({"duration": 10})"), HasSubstr("duration: unknown key"));
  EXPECT_THAT(error_of(R"({"duration_s": "10"})"), HasSubstr("duration_s: expected a number, got a string"));
  EXPECT_THAT(error_of(R"({"onboard": {"mapping": {"windows": 2.5}}})"),
              HasSubstr("onboard.mapping.windows: expected an integer, got a fractional number"));
  EXPECT_THAT(error_of(R"({"onboard": {"mapping": {"windows": 3000000000}}})"),
              HasSubstr("onboard.mapping.windows: 3000000000 is out of range"));
  EXPECT_THAT(error_of(R"({"seed": -1})"), HasSubstr("seed: expected a non-negative integer"));
  EXPECT_THAT(error_of(R"({"lidar": {"max_range_m": 1e39}})"), HasSubstr("lidar.max_range_m: is out of range for float32"));
  EXPECT_THAT(error_of(R"({"reachable_coverage": 1})"), HasSubstr("reachable_coverage: expected true or false"));
  EXPECT_THAT(error_of(R"({"onboard": {"mode": "octo"}})"),
              HasSubstr("onboard.mode: unknown name \"octo\" (expected one of mcg, og)"));
  EXPECT_THAT(error_of(R"({"onboard": {"grid": {"size_m": [1, 2]}}})"),
              HasSubstr("onboard.grid.size_m: expected an array of 3 numbers"));
  EXPECT_THAT(error_of(R"({"onboard": {"planner": {"primitives": {"libraries": [{}, {"n_vz": "5"}]}}}})"),
              HasSubstr("onboard.planner.primitives.libraries[1].n_vz: expected an integer"));
  EXPECT_THAT(error_of(R"({"bounds": {"min": [0, 0, 0], "max": [1, 1, "x"]}})"), HasSubstr("bounds.max[2]: expected a number"));
  EXPECT_THAT(error_of(R"({"onboard": 3})"), HasSubstr("onboard: expected an object, got an integer"));
  EXPECT_THAT(error_of(R"([1])"), HasSubstr("config: expected an object, got an array"));
}

// --- ranges (pipeline/field_check.h, the validate() functions) ---

// The message of the invalid_argument load_file throws for a file holding `text` (empty if none).
template <class T>
std::string file_error_of(const std::string& text, const std::string& file) {
  std::ofstream(file) << text;
  T c;
  const std::string before = to_json(c).dump();
  try {
    load_file(file, c);
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(to_json(c).dump(), before) << "a rejected file must leave the config unchanged";
    return e.what();
  }
  return {};
}

// Out-of-range values in a file: each error names the file, the key by its dotted path, the allowed
// range and the value.
TEST(ConfigRanges, OutOfRangeValuesAreRejectedNamingTheKeyAndTheRange) {
  const std::string file = test::temp_dir("config_ranges") + "/explore.json";
  const std::pair<const char*, const char*> cases[] = {
      {R"({"onboard": {"grid": {"resolution_m": -0.2}}})", "onboard.grid.resolution_m: must be finite and > 0, got -0.2"},
      {R"({"onboard": {"grid": {"size_m": [20, 0, 12]}}})", "onboard.grid.size_m[1]: must be finite and > 0, got 0"},
      {R"({"onboard": {"grid": {"size_m": [2000, 2000, 2000]}}})", "onboard.grid.size_m: holds 1e+12 cells"},
      {R"({"onboard": {"mapping": {"components": 0}}})", "onboard.mapping.components: must be >= 1, got 0"},
      {R"({"onboard": {"mapping": {"windows": -3}}})", "onboard.mapping.windows: must be >= 1, got -3"},
      {R"({"onboard": {"mapping": {"min_range_m": 6}}})", "onboard.mapping.min_range_m: must be in [0, r_max_m = 5), got 6"},
      {R"({"onboard": {"mapping": {"em": {"max_iter": 0}}}})", "onboard.mapping.em.max_iter: must be >= 1, got 0"},
      {R"({"onboard": {"mapping": {"em": {"tol": -0.001}}}})", "onboard.mapping.em.tol: must be finite and >= 0, got -0.001"},
      {R"({"onboard": {"mapping": {"em": {"reg_covar": -1e-6}}}})", "onboard.mapping.em.reg_covar: must be finite and >= 0"},
      {R"({"onboard": {"mapping": {"em": {"kmeans_iter": -1}}}})", "onboard.mapping.em.kmeans_iter: must be >= 0, got -1"},
      {R"({"onboard": {"mapping": {"em": {"max_points_per_component": 18446744073709551615}}}})",
       "onboard.mapping.em.max_points_per_component: must be <= 4294967296, got 18446744073709551615"},
      {R"({"onboard": {"sensor": {"r_max_m": 0}}})", "onboard.sensor.r_max_m: must be finite and > 0, got 0"},
      {R"({"onboard": {"sensor": {"r_max_m": -5}}})", "onboard.sensor.r_max_m: must be finite and > 0, got -5"},
      {R"({"onboard": {"sensor": {"p_occupied": 1}}})", "onboard.sensor.p_occupied: must be in (0, 1), got 1"},
      {R"({"onboard": {"sensor": {"p_occupied": 0}}})", "onboard.sensor.p_occupied: must be in (0, 1), got 0"},
      {R"({"onboard": {"sensor": {"p_hit": 1.2}}})", "onboard.sensor.p_hit: must be in (0.5, 1), got 1.2"},
      {R"({"onboard": {"sensor": {"p_miss": 0.5}}})", "onboard.sensor.p_miss: must be in (0, 0.5), got 0.5"},
      {R"({"onboard": {"sensor": {"p_clamp_min": 0.45}}})", "onboard.sensor.p_clamp_min: must be in (0, p_miss = 0.4], got 0.45"},
      {R"({"onboard": {"sensor": {"p_clamp_max": 0.6}}})", "onboard.sensor.p_clamp_max: must be in [p_hit = 0.7, 1), got 0.6"},
      {R"({"onboard": {"map": {"keyframe_half_extent_m": [2, -1, 1]}}})",
       "onboard.map.keyframe_half_extent_m[1]: must be finite and >= 0, got -1"},
      {R"({"onboard": {"map": {"box_margin_m": -0.1}}})", "onboard.map.box_margin_m: must be finite and >= 0, got -0.1"},
      {R"({"onboard": {"map": {"query_radius_factor": -2}}})", "onboard.map.query_radius_factor: must be finite and >= 0"},
      {R"({"onboard": {"resample_ratio": 0}})", "onboard.resample_ratio: must be finite and > 0, got 0"},
      {R"({"onboard": {"complete_after_rounds": 0}})", "onboard.complete_after_rounds: must be >= 1, got 0"},
      {R"({"onboard": {"planner": {"alpha": -1}}})", "onboard.planner.alpha: must be finite and >= 0, got -1"},
      {R"({"onboard": {"planner": {"collision_half_height_m": 0.6}}})",
       "onboard.planner.collision_half_height_m: must be in (0, collision_radius_m = 0.5], got 0.6"},
      {R"({"onboard": {"planner": {"path_step_cells": 1.5}}})", "onboard.planner.path_step_cells: must be in (0, 1], got 1.5"},
      {R"({"onboard": {"planner": {"beam_azimuths": 0}}})", "onboard.planner.beam_azimuths: must be >= 1, got 0"},
      {R"({"onboard": {"planner": {"beam_half_fov_rad": 2}}})",
       "onboard.planner.beam_half_fov_rad: must be in [0, pi/2 = 1.5708), got 2"},
      {R"({"onboard": {"planner": {"certain_free_log_odds": 4}}})",
       "onboard.planner.certain_free_log_odds: must be < certain_occupied_log_odds = 3.45, got 4"},
      {R"({"onboard": {"planner": {"travel_margin_m": 1001}}})", "onboard.planner.travel_margin_m: must be in [0, 1000], got 1001"},
      {R"({"onboard": {"planner": {"csqmi": {"noise_sigma_m": 0}}}})", "onboard.planner.csqmi.noise_sigma_m: must be finite and > 0"},
      {R"({"onboard": {"planner": {"csqmi": {"band_cells": 64}}}})", "onboard.planner.csqmi.band_cells: must be <= 63, got 64"},
      {R"({"onboard": {"planner": {"primitives": {"tau_s": 0}}}})", "onboard.planner.primitives.tau_s: must be finite and > 0, got 0"},
      {R"({"onboard": {"planner": {"primitives": {"omega_max_radps": -0.5}}}})",
       "onboard.planner.primitives.omega_max_radps: must be finite and >= 0, got -0.5"},
      {R"({"onboard": {"planner": {"primitives": {"replan_period_s": 3}}}})",
       "onboard.planner.primitives.replan_period_s: must be shorter than every primitive"},
      {R"({"onboard": {"planner": {"primitives": {"libraries": []}}}})",
       "onboard.planner.primitives.libraries: must hold at least one library"},
      {R"({"onboard": {"planner": {"primitives": {"libraries": [{}, {"n_omega": 0}]}}}})",
       "onboard.planner.primitives.libraries[1].n_omega: must be >= 1, got 0"},
      {R"({"onboard": {"planner": {"primitives": {"libraries": [{"x_direction": 2}]}}}})",
       "onboard.planner.primitives.libraries[0].x_direction: must be in [-1, 1], got 2"},
      {R"({"onboard": {"planner": {"global_frontiers": {"resolution_m": -0.4}}}})",
       "onboard.planner.global_frontiers.resolution_m: must be finite and > 0, got -0.4"},
      {R"({"onboard": {"planner": {"global_frontiers": {"give_up_rounds": 0}}}})",
       "onboard.planner.global_frontiers.give_up_rounds: must be in [1, 60000], got 0"},
      {R"({"onboard": {"planner": {"global_frontiers": {"wall_cost_factor": 0.5}}}})",
       "onboard.planner.global_frontiers.wall_cost_factor: must be finite and >= 1, got 0.5"},
      {R"({"onboard": {"planner": {"global_frontiers": {"memory_limit_bytes": 0}}}})",
       "onboard.planner.global_frontiers.memory_limit_bytes: must be >= 1, got 0"},
      {R"({"duration_s": -1})", "duration_s: must be finite and > 0, got -1"},
      {R"({"metrics_period_s": 0})", "metrics_period_s: must be finite and > 0, got 0"},
      {R"({"vehicle_radius_m": -0.25})", "vehicle_radius_m: must be finite and >= 0, got -0.25"},
      {R"({"stop_after_stuck_rounds": -1})", "stop_after_stuck_rounds: must be >= 0, got -1"},
      {R"({"start_index": -2})", "start_index: must be >= -1, got -2"},
      {R"({"bounds": {"min": [0, 0, 0], "max": [1, 1, 0]}})", "bounds: must be non-empty: max[2] = 0 must exceed min[2] = 0"},
      {R"({"lidar": {"beams": 0}})", "lidar.beams: must be in [1, 4096], got 0"},
      {R"({"lidar": {"rate_hz": -10}})", "lidar.rate_hz: must be finite and > 0, got -10"},
      {R"({"lidar": {"min_range_m": 200}})", "lidar.min_range_m: must be in [0, max_range_m = 100), got 200"},
      {R"({"lidar": {"elevation_min_deg": -95}})", "lidar.elevation_min_deg: must be in [-90, 90], got -95"},
      {R"({"lidar": {"range_noise_std_m": -0.03}})", "lidar.range_noise_std_m: must be in [0, max_range_m = 100]"},
      {R"({"link_version": 3})", "link_version: must be 1 or 2, got 3"},
      {R"({"link_coding": {"free": {"weight_bits": 30}}})", "link_coding.free.weight_bits: must be in [4, 24], got 30"},
      {R"({"link_coding": {"occupied": {"mean_step_m": 0}}})", "link_coding.occupied.mean_step_m: must be in [1e-06, 10], got 0"},
      {R"({"link_novelty": {"max_hellinger": 1.5}})", "link_novelty.max_hellinger: must be in [0, 1], got 1.5"},
      {R"({"link_rate_bps": -1})", "link_rate_bps: must be finite and >= 0, got -1"},
  };
  for (const auto& [text, expected] : cases)
    EXPECT_THAT(file_error_of<explore::ExplorerConfig>(text, file), ::testing::HasSubstr(file + ": " + expected)) << text;
  // The same checks for fit and map files, under their own paths.
  EXPECT_THAT(file_error_of<FitConfig>(R"({"mapping": {"components": 0}})", file),
              ::testing::HasSubstr(file + ": mapping.components: must be >= 1, got 0"));
  EXPECT_THAT(file_error_of<FitConfig>(R"({"sensor": {"r_max_m": 0.0005}})", file),
              ::testing::HasSubstr(file + ": mapping.min_range_m: must be in [0, r_max_m = 0.0005), got 0.001"));
  EXPECT_THAT(file_error_of<replay::MapRunConfig>(R"({"onboard": {"grid": {"resolution_m": 0}}})", file),
              ::testing::HasSubstr(file + ": onboard.grid.resolution_m: must be finite and > 0, got 0"));
  EXPECT_THAT(file_error_of<replay::MapRunConfig>(R"({"onboard": {"mode": "og"}})", file),
              ::testing::HasSubstr(file + ": onboard.mode: must be mcg"));
  // Values at the ends of their ranges are accepted.
  EXPECT_EQ(file_error_of<explore::ExplorerConfig>(
                R"({"onboard": {"sensor": {"p_clamp_min": 0.4, "p_clamp_max": 0.7}, "mapping": {"em": {"tol": 0, "kmeans_iter": 0}},
                    "planner": {"path_step_cells": 1, "alpha": 0, "csqmi": {"band_cells": 63}}},
                    "start_index": -1, "stop_after_stuck_rounds": 0, "link_novelty": {"max_hellinger": 1}})",
                file),
            "");
}

// The message of the std::invalid_argument f throws (empty if none).
template <class F>
std::string invalid_argument_of(F&& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return {};
}

// Calls f(path, leaf) for every number of a config (every arithmetic field but bools, Eigen vector
// components, vector elements, the value of a set optional), by the field lists of config_fields.h.
template <class T, class F>
void for_each_number(T& value, const std::string& path, F& f);

template <class F>
struct NumberVisitor {
  const std::string& path;
  F& f;
  template <class T>
  void operator()(const char* key, T& value) {
    for_each_number(value, detail::join(path, key), f);
  }
};

template <class T, class F>
void for_each_number(T& value, const std::string& path, F& f) {
  if constexpr (std::is_same_v<T, bool> || std::is_enum_v<T> || std::is_same_v<T, std::string>) {
  } else if constexpr (std::is_arithmetic_v<T>) {
    f(path, value);
  } else if constexpr (detail::IsEigenVector<T>::value) {
    for (Eigen::Index i = 0; i < value.size(); ++i) f(path + "[" + std::to_string(i) + "]", value[i]);
  } else if constexpr (detail::IsOptional<T>::value) {
    if (value) for_each_number(*value, path, f);
  } else if constexpr (detail::IsVector<T>::value) {
    for (std::size_t i = 0; i < value.size(); ++i) for_each_number(value[i], path + "[" + std::to_string(i) + "]", f);
  } else {
    NumberVisitor<F> v{path, f};
    ConfigFields<T>::visit(v, value);
  }
}

// Fields for which every value of their type is valid (seeds, labels, counters whose 0 means "all"),
// and the fields the harness overwrites before the run (explore and map set onboard.seed and
// onboard.bounds themselves).
bool unconstrained(const std::string& path) {
  const auto ends_with = [&](const std::string& s) {
    return path.size() >= s.size() && path.compare(path.size() - s.size(), s.size(), s) == 0;
  };
  return path == "seed" || ends_with(".seed") || ends_with("].id") || path == "max_frames" ||
         path.starts_with("onboard.bounds");
}

// Every number of a config is checked: NaN in any floating-point field and, in an integer field,
// the type's lowest or highest value (one of them outside every range) make validate("") throw an
// error that starts with the field's dotted path; the fields that accept every value do accept both
// extremes.
template <class T>
void expect_every_number_checked(T config, const char* name) {
  std::vector<std::string> paths;
  auto collect = [&](const std::string& path, auto&) { paths.push_back(path); };
  for_each_number(config, "", collect);
  ASSERT_GT(paths.size(), 3u) << name;
  std::size_t checked = 0;
  for (const std::string& target : paths) {
    // The rejected value(s) of this field, put into copies of the valid default.
    std::vector<std::string> errors;
    int variants = 0;
    for (int extreme = 0; extreme < 2; ++extreme) {
      T c = config;
      bool integer = false;
      auto poison = [&](const std::string& path, auto& leaf) {
        using L = std::remove_reference_t<decltype(leaf)>;
        if (path != target) return;
        integer = std::is_integral_v<L>;
        if constexpr (std::is_floating_point_v<L>)
          leaf = std::numeric_limits<L>::quiet_NaN();
        else
          leaf = extreme == 0 ? std::numeric_limits<L>::lowest() : std::numeric_limits<L>::max();
      };
      for_each_number(c, "", poison);
      if (!integer && extreme == 1) break;  // NaN once is enough
      ++variants;
      if (std::string e = invalid_argument_of([&] { c.validate(""); }); !e.empty()) errors.push_back(std::move(e));
    }
    if (unconstrained(target)) {
      EXPECT_TRUE(errors.empty()) << name << ": " << target << " accepts every value, but: " << errors.front();
      continue;
    }
    ASSERT_FALSE(errors.empty()) << name << ": " << target << " is not checked (" << variants << " bad values accepted)";
    for (const std::string& e : errors) EXPECT_TRUE(e.starts_with(target + ": ")) << name << ": " << target << ": " << e;
    ++checked;
  }
  EXPECT_GT(checked, paths.size() / 2) << name;
}

TEST(ConfigRanges, EveryNumberOfEveryConfigIsChecked) {
  explore::ExplorerConfig explore;
  explore.bounds = Box{Eigen::Vector3f(-10.0f, -10.0f, -2.0f), Eigen::Vector3f(10.0f, 10.0f, 4.0f)};
  explore.onboard.planner.primitives.libraries.resize(2);  // a vector's elements are visited
  explore.validate("");  // the starting point is valid
  expect_every_number_checked(explore, "ExplorerConfig");
  expect_every_number_checked(FitConfig{}, "FitConfig");
  expect_every_number_checked(replay::MapRunConfig{}, "MapRunConfig");
  expect_every_number_checked(ReconstructionOptions{}, "ReconstructionOptions");
}

// A struct validated on its own names its type; inside a config, its place.
TEST(ConfigRanges, ErrorsNameTheStructOrThePath) {
  SensorModel s;
  s.p_hit = 0.2;
  EXPECT_THAT(invalid_argument_of([&] { s.validate(); }),
              ::testing::StartsWith("SensorModel.p_hit: must be in (0.5, 1), got 0.2"));
  explore::ExplorerConfig c;
  c.onboard.planner.global_frontiers.stall_rounds = 0;
  EXPECT_THAT(invalid_argument_of([&] { c.validate(); }),
              ::testing::StartsWith("ExplorerConfig.onboard.planner.global_frontiers.stall_rounds: must be >= 1, got 0"));
}

// The file's enum names are the command line's: each name parses to the same value both ways.
TEST(Config, EnumNamesAgreeWithTheParsers) {
  for (const auto& [e, name] : EnumNames<onboard::MapMode>::kTable) EXPECT_EQ(onboard::parse_mode(name), e);
  for (const auto& [e, name] : EnumNames<onboard::NonKeyframeInsert>::kTable)
    EXPECT_EQ(onboard::parse_non_keyframes(name), e);
  for (const auto& [e, name] : EnumNames<planner::FrontierMetric>::kTable) EXPECT_EQ(planner::parse_frontier_metric(name), e);
  for (const auto& [e, name] : EnumNames<planner::GlobalFrontierMode>::kTable)
    EXPECT_EQ(planner::parse_global_frontier_mode(name), e);
  for (const auto& [e, name] : EnumNames<explore::AfterComplete>::kTable) EXPECT_EQ(explore::parse_after_complete(name), e);
  for (const auto& [e, name] : EnumNames<ReconstructionCertainty>::kTable) EXPECT_EQ(parse_reconstruction_certainty(name), e);
}

TEST(Config, FileErrorsNameTheFile) {
  const std::string dir = test::temp_dir("config");
  const std::string bad_syntax = dir + "/syntax.json", bad_key = dir + "/key.json";
  std::ofstream(bad_syntax) << "{\"windows\": ";
  std::ofstream(bad_key) << R"({"mapping": {"window": 3}})";
  FitConfig c;
  try {
    load_file(bad_syntax, c);
    ADD_FAILURE() << "no error for a truncated file";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr(bad_syntax + ": JSON syntax error"));
  }
  try {
    load_file(bad_key, c);
    ADD_FAILURE() << "no error for an unknown key";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr(bad_key + ": mapping.window: unknown key"));
  }
}

// --- the command line ---

nlohmann::json cli_json(const std::string& args, int expected_status = 0) {
  std::string out;
  const int status = test::run_command(std::string(GMMX_CLI) + " " + args + " 2>&1", &out);
  EXPECT_EQ(status, expected_status) << args << "\n" << out;
  return status == 0 ? nlohmann::json::parse(out) : nlohmann::json(out);
}

TEST(ConfigCli, FitDumpsItsDefaults) {
  EXPECT_EQ(cli_json("fit --synthetic --dump-config -"), to_json(FitConfig{}));
}

TEST(ConfigCli, ConfigDumpPrintsTheDefaults) {
  EXPECT_EQ(cli_json("config --dump fit"), to_json(FitConfig{}));
  EXPECT_EQ(cli_json("config --dump explore"), to_json(explore::ExplorerConfig{}));
  EXPECT_EQ(cli_json("config --dump map"), to_json(replay::MapRunConfig{}));
}

TEST(ConfigCli, MapReadsItsConfigFileUnderTheFlags) {
  const std::string dir = test::temp_dir("config_map");
  const std::string file = dir + "/map.json";
  std::ofstream(file) << R"({"onboard": {"mapping": {"windows": 4}, "sensor": {"r_max_m": 20}, "seed": 9}, "max_frames": 7})";
  const nlohmann::json j = cli_json("map --config " + file + " --windows 6 --seed 3 --dump-config -");
  EXPECT_EQ(j.at("onboard").at("mapping").at("windows"), 6);  // flag over file
  EXPECT_EQ(j.at("onboard").at("seed"), 3);
  EXPECT_EQ(j.at("onboard").at("sensor").at("r_max_m").get<double>(), 20.0);  // file
  EXPECT_EQ(j.at("max_frames"), 7);
  EXPECT_EQ(j.at("onboard").at("mapping").at("components"), 10);  // default
  // Without --config, the flags alone over the defaults.
  const nlohmann::json d = cli_json("map --components 4 --dump-config -");
  replay::MapRunConfig expected;
  expected.onboard.mapping.components = 4;
  EXPECT_EQ(d, to_json(expected));
}

// One check for every source of a value: a file's out-of-range value fails naming the file and the
// key; a flag without a range of its own fails the same check of the effective config.
TEST(ConfigCli, OutOfRangeValuesFailNamingTheKey) {
  const std::string dir = test::temp_dir("config_range_cli");
  const std::string fit = dir + "/fit.json", map = dir + "/map.json", explore = dir + "/explore.json";
  std::ofstream(fit) << R"({"mapping": {"components": 0}})";
  std::ofstream(map) << R"({"onboard": {"grid": {"resolution_m": -0.2}}})";
  std::ofstream(explore) << R"({"onboard": {"sensor": {"p_occupied": 1.5}}})";
  EXPECT_THAT(cli_json("fit --synthetic --config " + fit + " --out " + dir + "/k.json", 1).get<std::string>(),
              ::testing::HasSubstr(fit + ": mapping.components: must be >= 1, got 0"));
  EXPECT_THAT(cli_json("map --config " + map + " --dump-config -", 1).get<std::string>(),
              ::testing::HasSubstr(map + ": onboard.grid.resolution_m: must be finite and > 0, got -0.2"));
  EXPECT_THAT(cli_json("explore --config " + explore + " --dump-config -", 1).get<std::string>(),
              ::testing::HasSubstr(explore + ": onboard.sensor.p_occupied: must be in (0, 1), got 1.5"));
  EXPECT_THAT(cli_json("map --keyframe-box 2,-1,1 --dump-config -", 1).get<std::string>(),
              ::testing::HasSubstr("onboard.map.keyframe_half_extent_m[1]: must be finite and >= 0, got -1"));
}

TEST(ConfigCli, FlagsOverrideTheFileWhichOverridesTheDefaults) {
  const std::string dir = test::temp_dir("config_cli");
  const std::string file = dir + "/fit.json";
  std::ofstream(file) << R"({"mapping": {"windows": 4, "components": 6, "em": {"tol": 0.01}}, "sensor": {"r_max_m": 7}})";
  const nlohmann::json j = cli_json("fit --synthetic --config " + file + " --components 3 --dump-config -");
  EXPECT_EQ(j.at("mapping").at("windows"), 4);     // file
  EXPECT_EQ(j.at("mapping").at("components"), 3);  // flag over file
  EXPECT_EQ(j.at("mapping").at("em").at("tol").get<double>(), 0.01);
  EXPECT_EQ(j.at("mapping").at("em").at("max_iter"), 100);  // default
  EXPECT_EQ(j.at("sensor").at("r_max_m").get<double>(), 7.0);

  const std::string explore_file = dir + "/explore.json";
  std::ofstream(explore_file) << R"({"duration_s": 42, "onboard": {"mode": "og", "planner": {"alpha": 3}}})";
  const nlohmann::json e = cli_json("explore --config " + explore_file + " --mode mcg --global-frontiers off --dump-config -");
  EXPECT_EQ(e.at("duration_s").get<double>(), 42.0);
  EXPECT_EQ(e.at("onboard").at("mode"), "mcg");
  EXPECT_EQ(e.at("onboard").at("planner").at("alpha").get<double>(), 3.0);
  EXPECT_EQ(e.at("onboard").at("planner").at("global_frontiers").at("mode"), "off");
  EXPECT_EQ(e.at("start_index"), 0);
}

TEST(ConfigCli, ABadFileFailsNamingTheKey) {
  const std::string dir = test::temp_dir("config_bad");
  const std::string file = dir + "/explore.json";
  std::ofstream(file) << R"({"onboard": {"planner": {"collision_radius": 1}}})";
  const nlohmann::json out = cli_json("explore --config " + file + " --dump-config -", 1);
  EXPECT_THAT(out.get<std::string>(), ::testing::HasSubstr("onboard.planner.collision_radius: unknown key"));
}

TEST(ConfigCli, VersionNamesTheBuild) {
  std::string out;
  ASSERT_EQ(test::run_command(std::string(GMMX_CLI) + " --version", &out), 0);
  const rt::BuildInfo& b = rt::build_info();
  EXPECT_THAT(out, ::testing::HasSubstr("gmmx " + std::string(b.version) + " (" + std::string(b.git_describe) + ")"));
  EXPECT_THAT(out, ::testing::HasSubstr("fallback ISA " + b.active_isa + " ("));
  EXPECT_THAT(out, ::testing::HasSubstr(b.active_simd));
  std::istringstream levels(b.compiled_isas);
  for (std::string level; levels >> level;) EXPECT_THAT(out, ::testing::HasSubstr(" " + level + " ("));
  EXPECT_THAT(out, ::testing::HasSubstr(b.opencl ? "opencl: compiled in" : "opencl: not compiled in"));
  EXPECT_NE(b.git_describe, "");
}

// GMMX_ISA picks the fallback's level; a level that is no ISA, or one this build or CPU lacks, is a
// clear error before any command runs.
TEST(ConfigCli, GmmxIsaSelectsTheFallbackLevel) {
  std::string out;
  ASSERT_EQ(test::run_command("GMMX_ISA=baseline " + std::string(GMMX_CLI) + " --version", &out), 0) << out;
  EXPECT_THAT(out, ::testing::HasSubstr("fallback ISA baseline (x86-64-v2, "));
  EXPECT_THAT(out, ::testing::HasSubstr("chosen at run time by GMMX_ISA=baseline"));
  EXPECT_NE(test::run_command("GMMX_ISA=avx3 " + std::string(GMMX_CLI) + " --version 2>&1", &out), 0);
  EXPECT_THAT(out, ::testing::HasSubstr("gmmx: error: GMMX_ISA=avx3: not an ISA level (one of baseline, avx2, avx512, native"));
  EXPECT_NE(test::run_command("GMMX_ISA=avx3 " + std::string(GMMX_CLI) + " fit --synthetic --out - 2>&1", &out), 0);
  EXPECT_THAT(out, ::testing::HasSubstr("GMMX_ISA=avx3: not an ISA level"));
  if (rt::build_info().compiled_isas.find("native") == std::string::npos) {
    EXPECT_NE(test::run_command("GMMX_ISA=native " + std::string(GMMX_CLI) + " --version 2>&1", &out), 0);
    EXPECT_THAT(out, ::testing::HasSubstr("GMMX_ISA=native: not compiled in this build"));
  }
}

}  // namespace
}  // namespace gmmx::config
