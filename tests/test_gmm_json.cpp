// Keyframe JSON I/O (pipeline/mapping/gmm_json.h) and the `gmmx fit` command end to end.
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "pipeline/map/link.h"
#include "pipeline/mapping/fit_scan.h"
#include "pipeline/mapping/gmm_json.h"
#include "pipeline/mapping/gmm_ops.h"
#include "pipeline/mapping/synthetic_scan.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

using nlohmann::json;

Keyframe fitted_keyframe() {
  rt::RuntimeOptions o;
  o.backend = rt::BackendChoice::Cpu;
  rt::Runtime runtime(o);
  Frame frame = mapping::synthetic_scan();
  frame.t = 12.5;
  frame.T_W_S = Eigen::Translation3d(1.0, 2.0, 3.0) * Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized());
  mapping::MappingConfig cfg;
  cfg.windows = 3;
  cfg.components = 4;
  return mapping::fit_scan(runtime, frame, SensorModel{}, cfg).keyframe(frame, 42);
}

void expect_same(const Gmm& a, const Gmm& b) {
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.support, b.support);
  for (std::size_t m = 0; m < a.size(); ++m) {
    for (int i = 0; i < 6; ++i) EXPECT_EQ(a.components[m].cov[i], b.components[m].cov[i]);
    for (int i = 0; i < 3; ++i) EXPECT_EQ(a.components[m].mean[i], b.components[m].mean[i]);
    EXPECT_EQ(a.components[m].weight, b.components[m].weight);
  }
}

TEST(GmmJson, RoundTripIsBitExact) {
  const Keyframe k = fitted_keyframe();
  const std::string path = test::temp_dir("gmm_json") + "/k.json";
  mapping::write_keyframe_json(path, k, json{{"note", "test"}});
  const Keyframe r = mapping::read_keyframe_json(path);
  EXPECT_EQ(r.id, 42u);
  EXPECT_EQ(r.t, 12.5);
  EXPECT_LT((r.T_W_S.translation() - k.T_W_S.translation()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((r.T_W_S.linear() - k.T_W_S.linear()).cwiseAbs().maxCoeff(), 1e-12);
  expect_same(r.occupied, k.occupied);
  expect_same(r.free, k.free);
}

TEST(GmmJson, RejectsMalformedContentWithTheField) {
  const json good = mapping::keyframe_to_json(fitted_keyframe());
  auto expect_error = [&](json j, const std::string& fragment) {
    try {
      mapping::keyframe_from_json(j);
      ADD_FAILURE() << "accepted; expected an error mentioning " << fragment;
    } catch (const mapping::GmmJsonError& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  };
  json j = good;
  j["format"] = "other";
  expect_error(j, "format");
  j = good;
  j["version"] = 2;
  expect_error(j, "version");
  j = good;
  j.erase("free");
  expect_error(j, "\"free\"");
  j = good;
  j["occupied"]["components"][1]["cov"] = {1, 0, 0, 1, 0};
  expect_error(j, "occupied.components[1].cov");
  j = good;
  j["occupied"]["components"][0]["cov"] = {1, 2, 0, 1, 0, 1};  // indefinite
  expect_error(j, "positive definite");
  j = good;
  j["free"]["components"][0]["weight"] = 1.5;
  expect_error(j, "weight");
  j = good;
  j["free"]["components"][0]["mean"][2] = nullptr;  // NaN is written as null
  expect_error(j, "mean[2]");
  j = good;
  j["occupied"]["components"][0]["weight"] = 0.0;  // weights no longer sum to 1
  expect_error(j, "sum");
  j = good;
  j["T_W_S"]["quaternion_wxyz"] = {1, 1, 0, 0};
  expect_error(j, "unit quaternion");
  j = good;
  j["occupied"]["support"] = -3;
  expect_error(j, "support");
  const std::string path = test::temp_dir("gmm_json_bad") + "/bad.json";
  std::ofstream(path) << "{\"format\": \"gmmx-keyframe\", ";
  EXPECT_THROW(mapping::read_keyframe_json(path), mapping::GmmJsonError);
  EXPECT_THROW(mapping::read_keyframe_json(path + ".missing"), std::runtime_error);
}

TEST(GmmxFit, SyntheticScanWritesJsonAndLinkFormat) {
  const std::string dir = test::temp_dir("gmmx_fit");
  std::string out;
  ASSERT_EQ(test::run_command(std::string(GMMX_CLI) + " --backend cpu fit --synthetic --pose 1,2,3,1,0,0,0 --out " + dir +
                                  "/s.json 2>&1",
                              &out),
            0)
      << out;
  EXPECT_NE(out.find("occupied G: 100 components in 10 windows"), std::string::npos) << out;
  EXPECT_NE(out.find("time:"), std::string::npos) << out;
  const Keyframe kj = mapping::read_keyframe_json(dir + "/s.json");
  EXPECT_EQ(kj.occupied.size(), 100u);
  EXPECT_EQ(kj.free.size(), 100u);
  EXPECT_TRUE(kj.T_W_S.translation().isApprox(Eigen::Vector3d(1, 2, 3)));
  ASSERT_EQ(test::run_command(std::string(GMMX_CLI) + " -q --backend cpu fit --synthetic --pose 1,2,3,1,0,0,0 --out " +
                                  dir + "/s.gmmx 2>&1",
                              &out),
            0)
      << out;
  const auto map = link::load_map(dir + "/s.gmmx");
  ASSERT_EQ(map.size(), 1u);
  expect_same(map[0].occupied, kj.occupied);  // same seed, same backend: the same fit
  expect_same(map[0].free, kj.free);
}

TEST(GmmxFit, ReadsAPointCloudFileAndRejectsBadArguments) {
  const std::string dir = test::temp_dir("gmmx_fit_file");
  {
    std::ofstream f(dir + "/scan.xyz");
    const Frame fr = mapping::synthetic_scan();
    for (Eigen::Index i = 0; i < fr.points.cols(); i += 3)
      f << fr.points(0, i) << " " << fr.points(1, i) << " " << fr.points(2, i) << "\n";
  }
  std::string out;
  EXPECT_EQ(test::run_command(std::string(GMMX_CLI) + " --backend cpu fit " + dir + "/scan.xyz --windows 4 --components 6 --out " +
                                  dir + "/f.json 2>&1",
                              &out),
            0)
      << out;
  EXPECT_EQ(mapping::read_keyframe_json(dir + "/f.json").occupied.size(), 24u);
  EXPECT_NE(test::run_command(std::string(GMMX_CLI) + " fit --synthetic --out " + dir + "/x.txt 2>&1", &out), 0);
  EXPECT_NE(out.find("unknown extension"), std::string::npos) << out;
  EXPECT_NE(test::run_command(std::string(GMMX_CLI) + " fit --synthetic --pose 1,2,3 2>&1", &out), 0);
  EXPECT_NE(out.find("7 numbers"), std::string::npos) << out;
  EXPECT_NE(test::run_command(std::string(GMMX_CLI) + " fit 2>&1", &out), 0);
  EXPECT_NE(test::run_command(std::string(GMMX_CLI) + " fit " + dir + "/missing.pcd 2>&1", &out), 0);
}

}  // namespace
}  // namespace gmmx
