// MapRun (pipeline/replay/map_run.h) with scripted sources: real-time replay's latest-frame mailbox
// (frames that arrive together: the first and the newest are mapped, the rest dropped), step mode
// maps every frame as the onboard module does, a source that fails midway or whose time goes back
// stops the run with the reason and keeps the map so far.
#include <stdexcept>

#include <gtest/gtest.h>

#include "pipeline/mapping/synthetic_scan.h"
#include "pipeline/replay/map_run.h"
#include "support/map_reference.h"
#include "support/test_support.h"

namespace gmmx {
namespace {

/// Frames of the synthetic room scan at the given times and x positions; throws at frame `fail_at`.
class ScriptedSource final : public sim::Source {
 public:
  ScriptedSource(std::vector<double> times, std::vector<double> x, std::size_t fail_at = SIZE_MAX)
      : times_(std::move(times)), x_(std::move(x)), fail_at_(fail_at) {}
  std::optional<Frame> next() override {
    if (k_ == times_.size()) return std::nullopt;
    if (k_ == fail_at_) throw std::runtime_error("scripted failure at frame " + std::to_string(k_));
    Frame f = frame(k_);
    ++k_;
    return f;
  }
  Frame frame(std::size_t k) const {
    static const Frame room = mapping::synthetic_scan();
    Frame f = room;
    f.t = times_[k];
    f.T_W_S = Pose::Identity();
    f.T_W_S.translate(Eigen::Vector3d(x_[k], 0.0, 0.0));
    f.sequence = k;
    return f;
  }
  std::optional<std::size_t> size() const override { return times_.size(); }
  std::string describe() const override { return "scripted"; }

 private:
  std::vector<double> times_, x_;
  std::size_t fail_at_;
  std::size_t k_ = 0;
};

TEST(MapRun, StepModeMapsEveryFrameAsTheOnboardModule) {
  ScriptedSource src({0.0, 0.1, 0.2, 0.3, 0.4}, {0.0, 1.0, 2.5, 3.0, 5.0});
  rt::Runtime runtime(test::cpu_options(2));
  replay::MapRun run(runtime, replay::MapRunConfig{});
  const replay::MapRunSummary s = run.run(src);
  EXPECT_TRUE(s.error.empty()) << s.error;
  EXPECT_EQ(s.scans, 5u);
  EXPECT_EQ(s.frames_dropped, 0u);
  std::vector<Frame> frames;
  for (std::size_t k = 0; k < 5; ++k) frames.push_back(src.frame(k));
  const std::vector<Keyframe> expected = test::onboard_keyframes(frames, onboard::OnboardConfig{}, 1);
  test::expect_same_keyframes(expected, run.keyframes());
  EXPECT_EQ(s.keyframes, expected.size());
  EXPECT_EQ(run.ledger().message_count("mcg"), expected.size());
  EXPECT_EQ(run.ledger().message_count("raw"), 5u);
  ASSERT_FALSE(s.stages.empty());
  EXPECT_EQ(s.stages.front().name, "scan");
  EXPECT_EQ(s.stages.front().scans, 5u);
  EXPECT_THROW(run.run(src), std::logic_error);
}

TEST(MapRun, RealTimeMapsTheFirstAndTheNewestOfFramesThatArriveTogether) {
  // Six frames recorded at the same instant: mapping the first takes time, during which the other
  // five arrive; each replaces the waiting one, so only the newest is mapped after the first.
  ScriptedSource src(std::vector<double>(6, 10.0), {0.0, 1.0, 2.0, 3.0, 4.0, 5.0});
  rt::Runtime runtime(test::cpu_options(2));
  replay::MapRunConfig cfg;
  cfg.realtime = true;
  replay::MapRun run(runtime, cfg);
  const replay::MapRunSummary s = run.run(src);
  EXPECT_EQ(s.frames_read, 6u);
  EXPECT_EQ(s.scans, 2u);
  EXPECT_EQ(s.frames_dropped, 4u);
  // Frames 0 and 5 (x = 0 and 5 m: both keyframes, 2 m boxes).
  ASSERT_EQ(run.keyframes().size(), 2u);
  EXPECT_DOUBLE_EQ(run.keyframes()[1].T_W_S.translation().x(), 5.0);
  test::expect_same_keyframes(test::onboard_keyframes({src.frame(0), src.frame(5)}, onboard::OnboardConfig{}, 1),
                              run.keyframes());
}

TEST(MapRun, RealTimeWaitsForFramesRecordedLater) {
  ScriptedSource src({0.0, 0.4, 0.8}, {0.0, 0.5, 1.0});
  rt::Runtime runtime(test::cpu_options(2));
  replay::MapRunConfig cfg;
  cfg.realtime = true;
  replay::MapRun run(runtime, cfg);
  const replay::MapRunSummary s = run.run(src);
  EXPECT_EQ(s.scans + s.frames_dropped, 3u);
  EXPECT_GE(s.wall_s, 0.8);  // the replay follows the recording's clock
}

TEST(MapRun, ASourceErrorOrTimeGoingBackStopsWithTheMapSoFar) {
  rt::Runtime runtime(test::cpu_options(2));
  {
    ScriptedSource src({0.0, 0.1, 0.2, 0.3}, {0.0, 3.0, 6.0, 9.0}, 2);
    replay::MapRun run(runtime, replay::MapRunConfig{});
    const replay::MapRunSummary s = run.run(src);
    EXPECT_EQ(s.error, "scripted failure at frame 2");
    EXPECT_EQ(s.scans, 2u);
    EXPECT_EQ(run.keyframes().size(), 2u);
  }
  {
    ScriptedSource src({0.0, 0.5, 0.2}, {0.0, 3.0, 6.0});
    replay::MapRun run(runtime, replay::MapRunConfig{});
    const replay::MapRunSummary s = run.run(src);
    EXPECT_NE(s.error.find("frame 2 (sequence 2): time 0.2 s goes back from the previous frame's 0.5 s"), std::string::npos)
        << s.error;
    EXPECT_EQ(s.scans, 2u);
    EXPECT_EQ(s.to_json()["error"], s.error);
  }
  replay::MapRunConfig og;
  og.onboard.mode = onboard::MapMode::Og;
  EXPECT_THROW(replay::MapRun(runtime, og), std::invalid_argument);
}

}  // namespace
}  // namespace gmmx
