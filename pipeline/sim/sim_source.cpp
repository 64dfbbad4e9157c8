#include "pipeline/sim/sim_source.h"

#include <cmath>
#include <stdexcept>

namespace gmmx::sim {

SimSource::SimSource(const World& world, std::shared_ptr<const Trajectory> trajectory, SimSourceConfig config,
                     const rt::ThreadBudget* budget)
    : world_name_(world.name),
      config_(config),
      caster_(world.mesh),
      lidar_(config.lidar),
      trajectory_(trajectory),
      vehicle_(caster_, std::move(trajectory), config.vehicle),
      budget_(budget) {
  if (!(config_.duration_s >= 0.0)) throw std::invalid_argument("SimSourceConfig: duration_s must be >= 0");
}

std::optional<std::size_t> SimSource::size() const {
  const double span = std::min(config_.duration_s, trajectory_->end_time() - trajectory_->start_time());
  if (!std::isfinite(span)) return std::nullopt;
  return static_cast<std::size_t>(std::floor(span * config_.lidar.rate_hz + 1e-9)) + 1;
}

std::optional<Frame> SimSource::next() {
  const double t0 = trajectory_->start_time();
  const double t = t0 + static_cast<double>(k_) / config_.lidar.rate_hz;
  if (t > t0 + config_.duration_s + 1e-9 || t > trajectory_->end_time() + 1e-9) return std::nullopt;
  vehicle_.advance_to(t);
  Frame f = lidar_.scan(caster_, vehicle_.sensor_pose(), t, k_, budget_);
  ++k_;
  return f;
}

std::string SimSource::describe() const {
  return "simulated " + std::to_string(config_.lidar.beams) + "-beam LiDAR at " +
         std::to_string(config_.lidar.rate_hz) + " Hz in world '" + world_name_ + "'";
}

}  // namespace gmmx::sim
