// The block-hash sparse grid and cell set (pipeline/map/block_grid.h) against std::map / std::set
// references: random writes and reads across blocks and negative keys, iteration, block and memory
// accounting, the memory cap, and the lattice key. SparseLogOddsGrid (which stores its cells in a
// BlockGrid) is checked in test_grid_maps.
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include "pipeline/map/block_grid.h"
#include "support/philox_words.h"

namespace gmmx {
namespace {

using Key = Eigen::Vector3i;
using Tuple = std::tuple<int, int, int>;
Tuple tup(const Key& k) { return {k.x(), k.y(), k.z()}; }

/// Philox-driven integers in [lo, hi].
test::PhiloxWords ints(std::uint32_t seed) { return test::PhiloxWords(seed, 0x243F6A88u); }
Key random_key(test::PhiloxWords& rng, int lo, int hi) { return Key(rng.integer(lo, hi), rng.integer(lo, hi), rng.integer(lo, hi)); }

/// floor(k / 2^e) by integer arithmetic, the reference for block_of.
int floor_div_pow2(int k, int e) {
  const int d = 1 << e;
  return k >= 0 ? k / d : -((-k + d - 1) / d);
}

template <int L>
void check_against_map(std::uint32_t seed) {
  using G = BlockGrid<int, L>;
  G g(-7);
  std::map<Tuple, int> ref;
  std::set<Tuple> blocks;
  auto rng = ints(seed);
  for (int i = 0; i < 20000; ++i) {
    const Key k = random_key(rng, -70, 70);
    const int v = rng.integer(0, 1000000);
    g.at(k) = v;
    ref[tup(k)] = v;
    blocks.insert({floor_div_pow2(k.x(), L), floor_div_pow2(k.y(), L), floor_div_pow2(k.z(), L)});
  }
  EXPECT_EQ(g.block_count(), blocks.size());
  for (int i = 0; i < 20000; ++i) {
    const Key k = random_key(rng, -80, 80);
    const auto it = ref.find(tup(k));
    const Tuple b{floor_div_pow2(k.x(), L), floor_div_pow2(k.y(), L), floor_div_pow2(k.z(), L)};
    EXPECT_EQ(tup(G::block_of(k)), b);
    const int expected = it == ref.end() ? -7 : it->second;  // unwritten cells read as the fill value
    ASSERT_EQ(g.get(k), expected) << k.transpose();
    EXPECT_EQ(g.find(k) != nullptr, blocks.count(b) == 1);
  }
  // Iteration visits every block once, each cell at its key.
  std::map<Tuple, int> seen;
  std::size_t visited = 0;
  g.for_each_block([&](const Key& b, const typename G::Block& blk) {
    ++visited;
    for (int i = 0; i < G::kBlockCells; ++i) {
      const Key k = G::cell_key(b, i);
      EXPECT_EQ(G::block_of(k), b);
      EXPECT_EQ(G::index_in_block(k), i);
      if (blk.cells[static_cast<std::size_t>(i)] != -7) seen[tup(k)] = blk.cells[static_cast<std::size_t>(i)];
    }
  });
  EXPECT_EQ(visited, blocks.size());
  std::map<Tuple, int> written;
  for (const auto& [k, v] : ref) written[k] = v;
  EXPECT_EQ(seen, written);
}

TEST(BlockGrid, MatchesAMapAcrossBlocksAndNegativeKeys) {
  check_against_map<3>(1);
  check_against_map<4>(2);
  check_against_map<1>(3);
}

TEST(BlockGrid, IterationIsInAllocationOrderAndCopiesAreDeep) {
  BlockGrid<float, 3> g(0.0f);
  const std::vector<Key> order = {Key(100, 0, 0), Key(-9, -9, -9), Key(0, 0, 0), Key(7, 7, 8)};
  for (std::size_t i = 0; i < order.size(); ++i) g.at(order[i]) = static_cast<float>(i + 1);
  std::vector<Key> blocks;
  g.for_each_block([&](const Key& b, const auto&) { blocks.push_back(b); });
  ASSERT_EQ(blocks.size(), order.size());
  using G = BlockGrid<float, 3>;
  for (std::size_t i = 0; i < order.size(); ++i) EXPECT_EQ(blocks[i], G::block_of(order[i]));
  BlockGrid<float, 3> copy = g;
  copy.at(order[0]) = 42.0f;
  EXPECT_EQ(g.get(order[0]), 1.0f);
  EXPECT_EQ(copy.get(order[0]), 42.0f);
  EXPECT_EQ(copy.get(order[3]), 4.0f);
  g.clear();
  EXPECT_EQ(g.block_count(), 0u);
  EXPECT_EQ(g.get(order[1]), 0.0f);
}

TEST(BlockGrid, ManyBlocksStayFindableThroughRehashes) {
  BlockGrid<std::uint8_t, 1> g(0);
  std::vector<Key> keys;
  for (int x = -60; x < 60; ++x)
    for (int y = -30; y < 30; ++y)
      for (int z = 0; z < 8; ++z) keys.emplace_back(2 * x, 2 * y, 2 * z);  // one cell per 2^3 block
  for (const Key& k : keys) g.at(k) = 1;
  EXPECT_EQ(g.block_count(), keys.size());
  for (const Key& k : keys) {
    ASSERT_EQ(g.get(k), 1);
    ASSERT_EQ(g.get(k + Key::UnitX()), 0);
  }
  EXPECT_EQ(g.get(Key(1000, 1000, 1000)), 0);
}

TEST(BlockGrid, MemoryIsAccountedAndTheCapFailsClearly) {
  using G = BlockGrid<float, 3>;
  G g(0.0f, 64 * 1024);
  EXPECT_EQ(g.memory_bytes(), 0u);
  g.at(Key(0, 0, 0)) = 1.0f;
  const std::size_t one = g.memory_bytes();
  EXPECT_GE(one, sizeof(G::Block));
  g.at(Key(1, 2, 3)) = 2.0f;  // same block: nothing new
  EXPECT_EQ(g.memory_bytes(), one);
  // Blocks of 2 KiB under a 64 KiB cap: some fit, then the next allocation throws.
  std::size_t allocated = 1;
  std::string message;
  try {
    for (int i = 1; i < 1000; ++i) {
      g.at(Key(8 * i, 0, 0)) = static_cast<float>(i);
      ++allocated;
    }
  } catch (const std::length_error& e) {
    message = e.what();
  }
  EXPECT_NE(message.find("map larger than the memory limit of 0.0625 MiB"), std::string::npos) << message;
  EXPECT_GT(allocated, 10u);
  EXPECT_LT(allocated, 32u);
  EXPECT_EQ(g.block_count(), allocated);  // the failed allocation left the store as it was
  EXPECT_LE(g.memory_bytes(), g.memory_limit_bytes());
  EXPECT_EQ(g.get(Key(0, 0, 0)), 1.0f);
  EXPECT_EQ(g.get(Key(8, 0, 0)), 1.0f);
  // Writes into allocated blocks still work; a raised limit allows more.
  g.at(Key(1, 1, 1)) = 5.0f;
  g.set_memory_limit_bytes(std::size_t{16} << 20);
  g.at(Key(8 * 2000, 0, 0)) = 3.0f;
  EXPECT_EQ(g.block_count(), allocated + 1);
  G big(0.0f, std::size_t{3} << 20);
  try {
    for (int i = 0;; ++i) big.at(Key(8 * i, 0, 0)) = 1.0f;
  } catch (const std::length_error& e) {
    EXPECT_NE(std::string(e.what()).find("memory limit of 3 MiB"), std::string::npos) << e.what();
  }
}

TEST(CellSet, MatchesASetAndMergesBlocks) {
  CellSet s;
  std::set<Tuple> ref;
  auto rng = ints(9);
  for (int i = 0; i < 30000; ++i) {
    const Key k = random_key(rng, -40, 40);
    EXPECT_EQ(s.insert(k), ref.insert(tup(k)).second);
  }
  EXPECT_EQ(s.count(), ref.size());
  for (int i = 0; i < 30000; ++i) {
    const Key k = random_key(rng, -45, 45);
    ASSERT_EQ(s.contains(k), ref.count(tup(k)) == 1) << k.transpose();
  }
  std::set<Tuple> listed;
  s.for_each([&](const Key& k) { EXPECT_TRUE(listed.insert(tup(k)).second); });
  EXPECT_EQ(listed, ref);
  // Bit layout: (x, y, z) of a block is bit x + 8 y of word z.
  CellSet one;
  one.insert(Key(-1, 10, 3));
  const CellSet::Block* b = one.find_block(Key(-1, 1, 0));
  ASSERT_NE(b, nullptr);
  EXPECT_EQ(b->words[3], std::uint64_t{1} << (7 + 8 * 2));
  // insert_block ORs and counts only new cells; equality ignores allocation order.
  CellSet a, c;
  for (const auto& [x, y, z] : ref) a.insert(Key(x, y, z));
  std::vector<Tuple> reversed(ref.rbegin(), ref.rend());
  for (const auto& [x, y, z] : reversed) c.insert(Key(x, y, z));
  EXPECT_TRUE(a == c);
  CellSet merged;
  std::size_t added = 0;
  a.for_each_block([&](const Key& k, const CellSet::Block& bits) { added += merged.insert_block(k, bits); });
  a.for_each_block([&](const Key& k, const CellSet::Block& bits) { added += merged.insert_block(k, bits); });
  EXPECT_EQ(added, ref.size());
  EXPECT_TRUE(merged == a);
  c.insert(Key(100, 100, 100));
  EXPECT_FALSE(a == c);
  EXPECT_FALSE(c == a);
  CellSet capped(4096);
  EXPECT_THROW(
      {
        for (int i = 0;; ++i) capped.insert(Key(8 * i, 0, 0));
      },
      std::length_error);
}

TEST(LatticeKey, FloorsOnTheWorldLatticeAndRefusesBadPoints) {
  EXPECT_EQ(lattice_key(Eigen::Vector3f(0.0f, 0.19f, -0.01f), 0.2f), Key(0, 0, -1));
  EXPECT_EQ(lattice_key(Eigen::Vector3f(-0.2f, 0.41f, 5.1f), 0.2f), Key(-1, 2, 25));
  for (const Key& k : {Key(0, 0, 0), Key(-17, 33, -1), Key(4000, -2500, 199)}) {
    EXPECT_EQ(lattice_key(lattice_center(k, 0.2f), 0.2f), k);
  }
  EXPECT_THROW(lattice_key(Eigen::Vector3f(std::numeric_limits<float>::quiet_NaN(), 0, 0), 0.2f), std::invalid_argument);
  EXPECT_THROW(lattice_key(Eigen::Vector3f(1e30f, 0, 0), 0.2f), std::invalid_argument);
}

}  // namespace
}  // namespace gmmx
