#pragma once
// A simulated Source: the vehicle follows its trajectory through a world and the LiDAR scans at
// its rate; frame k is taken at t = start + k / rate_hz from the vehicle's exact (ground-truth)
// sensor pose, until the trajectory ends or `duration_s` has passed.

#include <memory>
#include <optional>

#include "pipeline/sim/lidar.h"
#include "pipeline/sim/ray_caster.h"
#include "pipeline/sim/source.h"
#include "pipeline/sim/vehicle.h"
#include "pipeline/sim/world.h"
#include "runtime/thread_budget.h"

namespace gmmx::sim {

struct SimSourceConfig {
  LidarConfig lidar;          ///< VLP-16-like, 10 Hz
  VehicleConfig vehicle;
  double duration_s = 1500.0; ///< the paper's trial length (Sec. VI-A); the trajectory's end stops it earlier
};

class SimSource final : public Source {
 public:
  /// Builds the world's BVH. `budget` (may be null) is used for the ray casting and must outlive this.
  SimSource(const World& world, std::shared_ptr<const Trajectory> trajectory, SimSourceConfig config = {},
            const rt::ThreadBudget* budget = nullptr);
  std::optional<Frame> next() override;
  std::optional<std::size_t> size() const override;
  std::string describe() const override;

  const Vehicle& vehicle() const { return vehicle_; }
  const RayCaster& caster() const { return caster_; }
  const Lidar& lidar() const { return lidar_; }

 private:
  std::string world_name_;
  SimSourceConfig config_;
  RayCaster caster_;
  Lidar lidar_;
  std::shared_ptr<const Trajectory> trajectory_;
  Vehicle vehicle_;
  const rt::ThreadBudget* budget_;
  std::uint64_t k_ = 0;
};

}  // namespace gmmx::sim
