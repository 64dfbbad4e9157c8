// Config files (pipeline/config): every field of every config struct is listed (checked against the
// struct's own field count), values round-trip, bad files are rejected naming the key, enum names
// agree with the parsers the command line uses, and the CLI's --config / --dump-config / --version.
#include <fstream>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "pipeline/config/config_fields.h"
#include "pipeline/config/config_file.h"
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
