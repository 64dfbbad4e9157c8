#pragma once
// Writing a dense log-odds grid as an OctoMap file, so users open gmmx reconstructions in octovis:
// every known cell becomes a leaf at the grid's resolution holding its log-odds (grid cells coincide
// with OctoMap keys when the grid's lattice anchor is 0, the LocalGrid default; otherwise a cell goes
// to the key containing its centre). Unknown cells stay absent, as in OctoMap.

#include <string>

#include "pipeline/map/grid_view.h"
#include "pipeline/sensor_model.h"

namespace gmmx {

/// By extension: ".ot" writes the full OcTree (octomap::OcTree::write, log-odds kept), ".bt" the
/// compact binary (octomap::OcTree::writeBinary: maximum-likelihood free/occupied only). Returns the
/// number of leaves written. Throws std::invalid_argument for another extension and
/// std::runtime_error if the file cannot be written.
/// The sensor model's probabilities are written into the tree (OctoMap readers use them for later
/// updates and for isNodeOccupied).
std::size_t write_octomap(const std::string& path, const GridView& grid, const SensorModel& model);

}  // namespace gmmx
