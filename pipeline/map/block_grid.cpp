#include "pipeline/map/block_grid.h"

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

namespace gmmx {

Eigen::Vector3i lattice_key(const Eigen::Vector3f& p_W, float resolution_m) {
  Eigen::Vector3i k;
  for (int a = 0; a < 3; ++a) {
    const double v = std::floor(static_cast<double>(p_W[a]) / static_cast<double>(resolution_m));
    if (!(std::abs(v) < 1.0e9)) throw std::invalid_argument("lattice_key: point not finite or too far from the origin for the lattice");
    k[a] = static_cast<int>(v);
  }
  return k;
}

Eigen::Vector3f lattice_center(const Eigen::Vector3i& key, float resolution_m) {
  return ((key.cast<double>().array() + 0.5) * static_cast<double>(resolution_m)).matrix().cast<float>();
}

namespace detail {
void throw_memory_limit(std::size_t limit_bytes, std::size_t needed_bytes, std::size_t blocks, std::size_t block_bytes) {
  char mib[32];
  std::snprintf(mib, sizeof mib, "%.4g", static_cast<double>(limit_bytes) / (1024.0 * 1024.0));
  throw std::length_error("sparse grid: map larger than the memory limit of " + std::string(mib) + " MiB (" +
                          std::to_string(blocks) + " blocks of " + std::to_string(block_bytes) + " bytes held, " +
                          std::to_string(needed_bytes) +
                          " bytes needed with one more); raise the memory limit, or shrink the bounds or coarsen the resolution");
}
}  // namespace detail

std::size_t CellSet::insert_block(const Key& block, const Block& bits) {
  Block& b = map_.get_or_create(block);
  std::size_t added = 0;
  for (std::size_t z = 0; z < kEdge; ++z) {
    added += static_cast<std::size_t>(std::popcount(bits.words[z] & ~b.words[z]));
    b.words[z] |= bits.words[z];
  }
  count_ += added;
  return added;
}

bool CellSet::operator==(const CellSet& o) const {
  if (count_ != o.count_) return false;
  // Equal counts and every cell of this set in the other: the same sets.
  for (std::size_t i = 0; i < map_.size(); ++i) {
    const Block& a = map_.block(i);
    const Block* b = o.map_.find(map_.key(i));
    for (std::size_t z = 0; z < kEdge; ++z) {
      if (a.words[z] & ~(b ? b->words[z] : 0u)) return false;
    }
  }
  return true;
}

}  // namespace gmmx
