// tools/scripts/report.py on a campaign of made-up trials: the coverage table's rows per start and
// over all starts and seeds (mean and sample standard deviation computed here), methods named by
// map mode and planner, trials that did not reach a level; gmmx evaluate running the
// nearest-frontier planner as a method of its own, and --resume keeping finished trials.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "support/test_support.h"

namespace gmmx {
namespace {

bool have_matplotlib() { return test::run_command("/usr/bin/python3 -c 'import matplotlib' 2>/dev/null") == 0; }

std::string read(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

/// "m +- s" as report.py prints it (%.0f each) for the sample mean and standard deviation.
std::string mean_std(const std::vector<double>& v) {
  double m = 0.0;
  for (double x : v) m += x;
  m /= static_cast<double>(v.size());
  double ss = 0.0;
  for (double x : v) ss += (x - m) * (x - m);
  const double sd = v.size() > 1 ? std::sqrt(ss / static_cast<double>(v.size() - 1)) : 0.0;
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.0f +- %.0f", m, sd);
  return buf;
}

/// The table row of report.md that starts with `prefix`, or "".
std::string row(const std::string& report, const std::string& prefix) {
  std::stringstream s(report);
  for (std::string line; std::getline(s, line);)
    if (line.rfind(prefix, 0) == 0) return line;
  return "";
}

TEST(EvaluateReport, CoverageTableHasEveryStartAndTheMeanOverAllStartsAndSeeds) {
  if (!have_matplotlib()) GTEST_SKIP() << "/usr/bin/python3 with matplotlib is absent (tools/setup installs it)";
  namespace fs = std::filesystem;
  const std::string dir = test::temp_dir("report");
  // Two methods (mcg with CSQMI, og with the nearest-frontier planner) x 2 starts x 3 seeds; times
  // to each level made up from the indices. One og trial never reaches 99%.
  const char* levels[] = {"50", "80", "90", "95", "99"};
  std::map<std::string, std::vector<std::vector<double>>> all;  // method -> level -> times
  std::map<std::string, std::vector<std::vector<double>>> start1;
  for (const std::string method : {"mcg", "og-nf"})
    for (int k = 0; k < 2; ++k)
      for (int i = 0; i < 3; ++i) {
        const std::string name = method + "-s" + std::to_string(k) + "-t" + std::to_string(i);
        fs::create_directories(fs::path(dir) / "trials" / name);
        nlohmann::json ttc;
        for (int l = 0; l < 5; ++l) {
          double t = 40.0 + 30.0 * l + 17.0 * k + 11.0 * i * i + (method == "mcg" ? 0.0 : 25.0);
          if (method == "og-nf" && k == 1 && i == 2 && l == 4) t = -1.0;
          ttc[levels[l]] = t;
          all[method].resize(5);
          start1[method].resize(5);
          if (t >= 0) all[method][static_cast<std::size_t>(l)].push_back(t);
          if (t >= 0 && k == 1) start1[method][static_cast<std::size_t>(l)].push_back(t);
        }
        nlohmann::json s{{"mode", method == "mcg" ? "mcg" : "og"},
                         {"planner", method == "mcg" ? "csqmi" : "nearest-frontier"},
                         {"start", k}, {"seed", i + 1}, {"duration_s", 300.0}, {"bytes_sent", 1000 * (i + 1)},
                         {"entropy_start_nats", 100.0}, {"entropy_end_nats", 50.0}, {"collisions", 0},
                         {"min_clearance_m", 0.6}, {"reachable_m3", 500.0}, {"time_to_coverage_s", ttc},
                         {"complete_t_s", 250.0}};
        std::ofstream(fs::path(dir) / "trials" / name / "summary.json") << s.dump();
        std::ofstream m(fs::path(dir) / "trials" / name / "metrics.csv");
        m << "t,entropy_nats,explored_m3,bytes_sent,coverage\n0,100,0,0,0\n" << 100 + 10 * i << ",50,400,1000,0.99\n";
      }
  std::string out;
  ASSERT_EQ(test::run_command("/usr/bin/python3 " + test::source_dir() + "/tools/scripts/report.py " + dir + " 2>&1", &out), 0)
      << out;
  const std::string report = read(dir + "/report.md");
  for (const std::string method : {"mcg", "og-nf"}) {
    std::string upper = method;
    for (char& c : upper) c = static_cast<char>(std::toupper(c));
    const std::string a = row(report, "| all | " + upper + " | 6 |");
    ASSERT_FALSE(a.empty()) << report;
    const std::string s1 = row(report, "| 1 | " + upper + " | 3 |");
    ASSERT_FALSE(s1.empty()) << report;
    for (int l = 0; l < 4; ++l) {
      EXPECT_NE(a.find("| " + mean_std(all[method][static_cast<std::size_t>(l)]) + " |"), std::string::npos)
          << method << " " << levels[l] << ": " << a;
      EXPECT_NE(s1.find("| " + mean_std(start1[method][static_cast<std::size_t>(l)]) + " |"), std::string::npos) << s1;
    }
    if (method == "mcg") {
      EXPECT_NE(a.find("| " + mean_std(all[method][4]) + " |"), std::string::npos) << a;
    } else {  // 5 of 6 reached 99%: their mean, marked
      EXPECT_NE(a.find("| " + mean_std(all[method][4]) + " n/r (5/6) |"), std::string::npos) << a;
      EXPECT_NE(s1.find("| " + mean_std(start1[method][4]) + " n/r (2/3) |"), std::string::npos) << s1;
    }
  }
  EXPECT_TRUE(fs::exists(dir + "/plots/coverage.png"));
}

TEST(EvaluateReport, EvaluateRunsTheNearestFrontierPlannerAsAMethod) {
  if (!have_matplotlib()) GTEST_SKIP() << "/usr/bin/python3 with matplotlib is absent (tools/setup installs it)";
  const std::string dir = test::temp_dir("evaluate-nf");
  std::string out;
  const int rc = test::run_command(std::string(GMMX_CLI) + " --threads 2 evaluate --world box-room --trials 1 --starts 1 "
                                   "--duration 3 --modes mcg --planners csqmi,nearest-frontier --skip-auc --out " + dir + " 2>&1",
                                   &out);
  ASSERT_EQ(rc, 0) << out;
  const auto nf = nlohmann::json::parse(read(dir + "/trials/mcg-nf-s0-t0/summary.json"));
  EXPECT_EQ(nf.at("planner"), "nearest-frontier");
  EXPECT_EQ(nf.at("mode"), "mcg");
  EXPECT_EQ(nlohmann::json::parse(read(dir + "/trials/mcg-s0-t0/summary.json")).at("planner"), "csqmi");
  const std::string report = read(dir + "/report.md");
  EXPECT_FALSE(row(report, "| MCG-NF | 1 |").empty()) << report;
  EXPECT_FALSE(row(report, "| MCG | 1 |").empty()) << report;
  // A method named in --modes: og with CSQMI and mcg with the nearest-frontier planner only.
  const std::string dir2 = test::temp_dir("evaluate-methods");
  ASSERT_EQ(test::run_command(std::string(GMMX_CLI) + " --threads 2 evaluate --world box-room --trials 1 --starts 1 "
                              "--duration 2 --modes og,mcg-nf --skip-auc --out " + dir2 + " 2>&1", &out), 0) << out;
  std::vector<std::string> trials;
  for (const auto& e : std::filesystem::directory_iterator(dir2 + "/trials"))
    if (e.is_directory()) trials.push_back(e.path().filename().string());
  std::sort(trials.begin(), trials.end());
  EXPECT_EQ(trials, (std::vector<std::string>{"mcg-nf-s0-t0", "og-s0-t0"}));
  EXPECT_NE(test::run_command(std::string(GMMX_CLI) + " evaluate --planners astar --out " + dir + "/bad 2>&1", &out), 0);
  EXPECT_NE(out.find("unknown planner 'astar'"), std::string::npos) << out;
  EXPECT_NE(test::run_command(std::string(GMMX_CLI) + " evaluate --modes mcg-xx --out " + dir + "/bad 2>&1", &out), 0);
  EXPECT_NE(out.find("unknown method 'mcg-xx'"), std::string::npos) << out;
}

TEST(EvaluateReport, ResumeKeepsFinishedTrialsOfTheSameSettingsAndRunsTheRest) {
  if (!have_matplotlib()) GTEST_SKIP() << "/usr/bin/python3 with matplotlib is absent (tools/setup installs it)";
  const std::string dir = test::temp_dir("evaluate-resume");
  const std::string base = std::string(GMMX_CLI) + " --threads 2 evaluate --world box-room --starts 1 "
                           "--modes mcg --skip-auc --skip-rd --out " + dir;
  std::string out;
  ASSERT_EQ(test::run_command(base + " --trials 1 --duration 2 2>&1", &out), 0) << out;
  const std::string first = read(dir + "/trials/mcg-s0-t0/summary.json");
  // A trial cut short leaves no summary.json: it is run again, the finished one is kept.
  std::filesystem::create_directories(dir + "/trials/mcg-s0-t1");
  out.clear();  // run_command appends
  ASSERT_EQ(test::run_command(base + " --trials 2 --duration 2 --resume 2>&1", &out), 0) << out;
  EXPECT_NE(out.find("1 trials of 2 s on box-room"), std::string::npos) << out;
  EXPECT_NE(out.find("(1 finished trials kept)"), std::string::npos) << out;
  EXPECT_EQ(read(dir + "/trials/mcg-s0-t0/summary.json"), first);
  const auto second = nlohmann::json::parse(read(dir + "/trials/mcg-s0-t1/summary.json"));
  EXPECT_EQ(second.at("seed"), 2);
  // Another duration is another campaign: both trials run again.
  out.clear();
  ASSERT_EQ(test::run_command(base + " --trials 2 --duration 3 --resume 2>&1", &out), 0) << out;
  EXPECT_NE(out.find("2 trials of 3 s on box-room"), std::string::npos) << out;
  EXPECT_EQ(out.find("kept"), std::string::npos) << out;
  EXPECT_EQ(nlohmann::json::parse(read(dir + "/trials/mcg-s0-t0/summary.json")).at("duration_s"), 3.0);
}

}  // namespace
}  // namespace gmmx
