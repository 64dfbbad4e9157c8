#pragma once
// Global frontier memory: gmmx's answer to the single-step planner's blind spot (docs/planner.md).
// The paper's frontier reward V = d(xi_0) - d(xi_tau) (Section V-B, Fig. 5c) uses the local grid's
// frontiers only. In 1500 s SubT runs that made both methods plateau: the local grid always holds
// frontiers the vehicle cannot clear (floor and ceiling out of the LiDAR's view, pockets behind
// walls), the Euclidean V pulls toward them through walls, and once everything inside the
// 20 x 20 x 12 m window is mapped the vehicle roams explored space. The memory keeps a coarse
// picture of the whole exploration region, folded in from the onboard local grid each planning
// round (so in MCG mode it holds nothing the GMM map did not give the robot; it is never
// transmitted), and gives the planner the geodesic distance through known space to the nearest
// frontier anywhere in the region.
//
// Coarse cells (default 0.4 m, 2 x 2 x 2 local cells at 0.2 m) are Unknown until a local cell inside
// them is observed; then Free if none of the observed local cells in them is occupied, Mixed if some
// are but at least as many are free, else Occupied; each fold overwrites the cells the local grid has
// observations for. A frontier is a Free coarse cell with an Unknown 6-neighbour (in x or y by
// default: see horizontal_only), both inside the bounds (a wall's surface cells are Mixed or
// Occupied, so the unseen rock behind them never makes one). Paths run through Free and Mixed cells:
// one stray occupied cell, which a GMM map's resampling leaves in open space now and then, does not
// cut a passage. Frontiers the vehicle has stayed within give_up_radius_m of for give_up_rounds
// planning rounds without clearing them are given up for good, and local frontier cells inside
// given-up coarse cells are dropped too, so that neither field can hold the vehicle at a spot it
// cannot improve.
//
// Storage is sparse: the region (bounds plus margin) is a lattice of coarse cells, and only blocks
// of 8 x 8 x 8 of them that a fold observed are allocated (a BlockMap, pipeline/map/block_grid.h),
// so unknown space costs nothing and the bounds may span kilometres. A fold touches the blocks the
// local grid covers; the frontier flags and wall flags are recomputed only around the cells whose
// state changed; the frontier set is a list kept in step with the flags; Dijkstra runs over the
// blocks and breaks ties in the order of the cells' linear indices in the region, so results do not
// depend on the storage.

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "pipeline/map/block_grid.h"
#include "pipeline/map/grid_view.h"
#include "pipeline/planner/monotone_queue.h"
#include "pipeline/types.h"

namespace gmmx::planner {

/// Where the planner's frontier distance d(x) comes from.
enum class GlobalFrontierMode {
  Off,       ///< the paper's planner: local-grid frontiers only
  Fallback,  ///< local-grid frontiers when the grid has one; else the memory's global frontiers
  Always,    ///< the memory's geodesic field always (it holds the local frontiers too, coarsely)
};
GlobalFrontierMode parse_global_frontier_mode(const std::string& text);  ///< off|fallback|always; throws std::invalid_argument

struct FrontierMemoryConfig {
  GlobalFrontierMode mode = GlobalFrontierMode::Always;
  double resolution_m = 0.4;      ///< coarse cell edge
  double give_up_radius_m = 3.0;  ///< a frontier this close to the vehicle ...
  int give_up_rounds = 5;         ///< ... for this many planning rounds (1 s each by default) is given up
  /// Stall rule: when the distance to the nearest frontier has not fallen by stall_progress_m for
  /// stall_rounds rounds (the frontier is unreachable for the vehicle though the coarse cells connect:
  /// a gap narrower than its safety volume), the frontier cells within give_up_radius_m of the one it
  /// was heading for are given up.
  int stall_rounds = 20;
  double stall_progress_m = 0.5;
  /// Observability rule: a frontier that the vehicle has had in view geometry in this many planning
  /// rounds without it being cleared is given up (0: off). In view: the frontier cell's centre within
  /// view_range_m of the vehicle, within +-view_half_fov_rad of its horizontal plane (less half a cell
  /// of its height), and no Occupied coarse cell on the segment between them. A frontier that a
  /// LiDAR of that range and field of view looked at again and again without seeing past is one it
  /// cannot clear from where the vehicle flies.
  int view_give_up_rounds = 0;
  double view_range_m = 5.0;                       ///< the planner sets it to the sensor model's r_max
  double view_half_fov_rad = 0.2617993877991494;  ///< the planner sets it to its beam_half_fov_rad
  /// Dijkstra edge cost factor into a Mixed cell or a cell with an Occupied or Mixed 26-neighbour:
  /// paths keep to the middle of passages, where the safety check lets the vehicle fly, without
  /// closing narrow ones.
  double wall_cost_factor = 3.0;
  /// The memory covers the bounds grown by this much on every side: frontiers lie inside the bounds,
  /// but the vehicle may fly outside them and must still find its way back. The planner raises it to
  /// its PlannerConfig::travel_margin_m.
  double margin_m = 2.0;
  double margin_z_m = 0.0;  ///< the same vertically (PlannerConfig::travel_margin_z_m)
  /// Frontiers need an Unknown neighbour in x or y. A LiDAR of +-15 deg and 5 m range never sees
  /// floor or ceiling more than 1.3 m below or above it, so cells with unknown space only above or
  /// below them are everywhere along a cave and cannot be cleared by flying toward them; the local
  /// CSQMI reward already pays for the altitude changes that see them. Frontiers toward unknown space
  /// sideways are where passages continue.
  bool horizontal_only = true;
  /// Frontiers may also lie in the margin around the bounds (for a planner with a travel margin,
  /// when parts of the bounds connect only through passages outside them).
  bool frontiers_in_margin = false;
  /// Cap on the memory's blocks (bytes): update() throws std::length_error beyond it.
  std::size_t memory_limit_bytes = kDefaultMapMemoryLimitBytes;

  /// Throws std::invalid_argument naming the offending field.
  void validate(const std::string& path = "FrontierMemoryConfig") const;
};

class FrontierMemory {
 public:
  enum : std::uint8_t { kUnknown = 0, kFree = 1, kOccupied = 2, kMixed = 3 };

  explicit FrontierMemory(FrontierMemoryConfig config = {});

  const FrontierMemoryConfig& config() const { return config_; }
  /// Sets the region to `bounds` plus margin_m, all Unknown (no block allocated). Throws
  /// std::invalid_argument on empty or non-finite bounds, or a region of more than 2^20 cells along
  /// an axis. update() calls it when the bounds change.
  void reset(const Box& bounds);
  bool initialised() const { return initialised_; }

  /// Folds the local grid in (see the file comment) and updates the frontier set and wall flags
  /// around the cells whose state changed. Throws std::length_error when the blocks would exceed
  /// memory_limit_bytes.
  void update(const GridView& local, const Box& bounds);
  /// Give-up accounting for one planning round with the vehicle at `position` (the radius rule, then
  /// the observability rule).
  void note_position(const Eigen::Vector3f& position);
  /// Whether coarse cell c is in view geometry from `position` (the observability rule's test).
  bool in_view(const Eigen::Vector3f& position, const Eigen::Vector3i& c) const;
  /// Stall accounting for one planning round whose start was `distance_m` from the nearest frontier
  /// (the first query of the last distance_at call; +inf: none reachable).
  void note_progress(double distance_m);

  /// Geodesic distance (m) from each query point to the nearest live frontier through Free and Mixed
  /// coarse cells (26-connected, wall_cost_factor near walls); +inf where none is reachable or the
  /// point lies outside the region. A point in another cell takes the best passable 26-neighbour.
  /// Not thread-safe (it reuses scratch storage): one caller at a time, as the planner's rounds are.
  std::vector<float> distance_at(const std::vector<Eigen::Vector3f>& queries) const;
  /// The same distance to the coarse cell of `goal` instead of the frontiers (+inf everywhere when
  /// the goal lies outside the region): the field that flies the vehicle home.
  std::vector<float> distance_to(const Eigen::Vector3f& goal, const std::vector<Eigen::Vector3f>& queries) const;

  /// Coarse coordinates of the live frontier nearest to the first query of the last distance_at
  /// call (the source its distance came from); nullopt when none was reachable or the last call
  /// was distance_to.
  std::optional<Eigen::Vector3i> nearest_frontier() const;

  /// Clears local frontier cells whose coarse cell was given up (mask over local.spec's cells).
  void drop_given_up(const GridSpec& local, std::vector<std::uint8_t>& mask) const;

  /// The region's lattice: origin (the min corner of bounds minus margin), resolution and cells per
  /// axis. Only observed blocks of it are stored.
  const GridSpec& spec() const { return spec_; }
  /// State of coarse cell c of spec() (kUnknown outside the region or where nothing was observed).
  std::uint8_t state_at(const Eigen::Vector3i& c) const;
  bool given_up_at(const Eigen::Vector3i& c) const;
  std::size_t frontier_count() const { return frontiers_.size(); }
  std::size_t given_up_count() const { return given_up_count_; }
  /// spec().linear() indices of the live frontiers, ascending (a sorted copy of the set).
  std::vector<std::size_t> frontiers() const;
  /// Blocks of kBlockEdge^3 coarse cells allocated, and the bytes they and the hash table hold.
  std::size_t block_count() const { return blocks_.size(); }
  std::size_t memory_bytes() const { return blocks_.memory_bytes(); }

  static constexpr int kBlockEdgeLog2 = 3;
  static constexpr int kBlockEdge = 1 << kBlockEdgeLog2;
  static constexpr int kBlockCells = kBlockEdge * kBlockEdge * kBlockEdge;

 private:
  static constexpr std::uint32_t kNone = 0xFFFFFFFFu;
  /// Per-cell flags.
  enum : std::uint8_t { kNearWall = 1, kGivenUp = 2, kFrontier = 4, kTarget = 8, kDirty = 16 };
  /// One block of coarse cells: the persistent state and distance_at's scratch (dist +inf and
  /// kTarget clear between calls), with the indices of its 26 neighbour blocks (kNone: none yet).
  struct Block {
    std::array<std::uint8_t, kBlockCells> state;
    std::array<std::uint8_t, kBlockCells> flags;
    std::array<std::uint16_t, kBlockCells> near_rounds;  ///< rounds a frontier cell spent near the vehicle
    std::array<std::uint16_t, kBlockCells> view_rounds;  ///< rounds a frontier cell was in view geometry
    std::array<std::uint32_t, kBlockCells> frontier_slot;  ///< place in frontiers_, kNone if not a frontier
    std::array<float, kBlockCells> dist;
    std::array<std::uint32_t, kBlockCells> source;  ///< index of the source each reached cell's distance comes from
    std::array<std::uint32_t, 27> neighbour;  ///< block indices at offsets (dx+1) + 3 (dy+1) + 9 (dz+1)
  };
  /// A cell: its block's index (allocation order) and its place in the block.
  struct Ref {
    std::uint32_t block = kNone;
    std::uint32_t cell = 0;
    bool valid() const { return block != kNone; }
  };
  static Block empty_block();
  static int local_index(int x, int y, int z) { return x + kBlockEdge * (y + kBlockEdge * z); }
  Ref find(const Eigen::Vector3i& c) const;
  Ref create(const Eigen::Vector3i& c);
  /// The cell at offset (dx, dy, dz) in [-1, 1] from r (invalid where that block is not allocated).
  Ref step(const Ref& r, int dx, int dy, int dz) const;
  Eigen::Vector3i coords(const Ref& r) const;
  std::uint8_t state(const Ref& r) const { return r.valid() ? blocks_.block(r.block).state[r.cell] : std::uint8_t{kUnknown}; }
  std::uint8_t& flags(const Ref& r) { return blocks_.block(r.block).flags[r.cell]; }
  bool inside(const Eigen::Vector3i& c) const;
  bool is_frontier(const Ref& r) const;
  void set_frontier(const Ref& r, bool on);
  void give_up(const Ref& r);
  void give_up_around(const Eigen::Vector3i& cell);
  std::vector<float> distance_from(const std::vector<Ref>& sources, const std::vector<Eigen::Vector3f>& queries,
                                   const Eigen::Vector3i* unstored_source) const;  ///< a source outside the stored blocks

  FrontierMemoryConfig config_;
  bool initialised_ = false;
  Box bounds_;
  GridSpec spec_;
  mutable BlockMap<Block> blocks_;  ///< mutable for distance_at's scratch inside the blocks
  std::size_t given_up_count_ = 0;
  std::vector<Ref> frontiers_;  ///< the live frontiers, in no particular order
  std::vector<std::uint16_t> free_count_, occupied_count_;  ///< update()'s fold scratch
  std::vector<std::pair<Ref, std::uint8_t>> changed_;        ///< update()'s changed cells and their old states
  std::vector<Ref> dirty_;                                    ///< update()'s cells to recompute

  /// distance_at's queue entries: the distance from the sources and the cell; ordered by d plus the
  /// A* lower bound of the rest, ties by spec().linear() of the cell (the dense grid's order).
  struct Entry {
    float d;
    Ref ref;
  };
  mutable MonotoneQueue<Entry> queue_;  ///< distance_at's priority queue
  mutable std::vector<Ref> touched_;         ///< the cells it set
  mutable bool has_nearest_ = false;         ///< the frontier nearest to the last call's first query ...
  mutable Eigen::Vector3i nearest_ = Eigen::Vector3i::Zero();  ///< ... at these coarse coordinates
  double best_distance_m_ = std::numeric_limits<double>::infinity();
  int stalled_rounds_ = 0;
};

}  // namespace gmmx::planner
