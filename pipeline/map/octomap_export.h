#pragma once
// Writing a dense log-odds grid as an OctoMap file, so users open gmmx reconstructions in octovis:
// every known cell becomes a leaf at the grid's resolution holding its log-odds (grid cells coincide
// with OctoMap keys when the grid's lattice anchor is 0, the LocalGrid default; otherwise a cell goes
// to the key containing its centre). Unknown cells stay absent, as in OctoMap.

#include <string>

#include "pipeline/map/grid_view.h"
#include "pipeline/map/local_grid.h"

namespace gmmx {

/// Sensor-model parameters written into the tree (used by OctoMap readers for later updates and for
/// isNodeOccupied).
struct OctomapExportModel {
  double p_hit = 0.7;
  double p_miss = 0.4;
  double p_clamp_min = 0.1192;
  double p_clamp_max = 0.971;
  double p_occupied = 0.5;
  static OctomapExportModel from(const LocalGridConfig& c) { return {c.p_hit, c.p_miss, c.p_clamp_min, c.p_clamp_max, c.p_occupied}; }
};

/// By extension: ".ot" writes the full OcTree (octomap::OcTree::write, log-odds kept), ".bt" the
/// compact binary (octomap::OcTree::writeBinary: maximum-likelihood free/occupied only). Returns the
/// number of leaves written. Throws std::invalid_argument for another extension and
/// std::runtime_error if the file cannot be written.
std::size_t write_octomap(const std::string& path, const GridView& grid, const OctomapExportModel& model = {});

}  // namespace gmmx
