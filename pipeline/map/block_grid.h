#pragma once
// Sparse grids on the world lattice, in the style of nvblox's block layers and Bonxai: the space is
// cut into cubic blocks of kEdge^3 cells, keyed by integer block coordinates; a block is allocated
// the first time one of its cells is written, so memory follows what was observed, never the box
// around the world. A cell's key is its lattice key floor(p / resolution) (OctoMap's and
// LocalGrid's lattice); its block is key >> log2(kEdge) (floor division) and its place in the block
// (key & (kEdge - 1)) in x-fastest order.
//
// - BlockMap<Block>: block coordinates -> Block, an open-addressing hash table (linear probing,
//   power-of-two capacity, load <= 1/2) over blocks kept in allocation order, with memory
//   accounting and a memory cap: an allocation that would take the store beyond it throws
//   std::length_error ("map larger than the memory limit of N MiB ...") instead of growing without
//   bound. There is no cell-count limit.
// - BlockGrid<T, kEdgeLog2>: one T per cell; cells of unallocated blocks read as the fill value.
// - CellSet: one bit per cell in 8^3 blocks (512 bits, 64 bytes), for masks and regions.
//
// Iteration visits blocks in allocation order, so it is deterministic for a given sequence of
// writes. Not thread-safe for concurrent writers; concurrent readers are fine.

#include <algorithm>
#include <array>
#include <bit>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace gmmx {

/// Memory cap of a sparse grid unless its owner sets another (bytes): 4 GiB.
inline constexpr std::size_t kDefaultMapMemoryLimitBytes = std::size_t{4} << 30;

/// Lattice key of the cell containing world point p at resolution_m: floor(p / resolution_m) per
/// axis, in double. Throws std::invalid_argument for a non-finite point or a key beyond +-1e9.
Eigen::Vector3i lattice_key(const Eigen::Vector3f& p_W, float resolution_m);
/// Centre of the cell with lattice key k.
Eigen::Vector3f lattice_center(const Eigen::Vector3i& key, float resolution_m);

namespace detail {
/// Throws the std::length_error of a store that would exceed its memory cap.
[[noreturn]] void throw_memory_limit(std::size_t limit_bytes, std::size_t needed_bytes, std::size_t blocks,
                                     std::size_t block_bytes);
inline std::uint64_t hash_block_key(const Eigen::Vector3i& k) {
  // Teschner et al.'s primes, then a Fibonacci multiply so the high bits (the ones kept) mix well.
  const auto ux = static_cast<std::uint64_t>(static_cast<std::uint32_t>(k.x()));
  const auto uy = static_cast<std::uint64_t>(static_cast<std::uint32_t>(k.y()));
  const auto uz = static_cast<std::uint64_t>(static_cast<std::uint32_t>(k.z()));
  return ((ux * 73856093u) ^ (uy * 19349663u) ^ (uz * 83492791u) ^ (uz << 42) ^ (uy << 21)) * 0x9E3779B97F4A7C15ull;
}
}  // namespace detail

template <class Block>
class BlockMap {
 public:
  using Key = Eigen::Vector3i;

  explicit BlockMap(std::size_t memory_limit_bytes = kDefaultMapMemoryLimitBytes, Block fill = Block{})
      : fill_(std::move(fill)), limit_(memory_limit_bytes) {}
  BlockMap(const BlockMap& o) : fill_(o.fill_), limit_(o.limit_), keys_(o.keys_), slots_(o.slots_), shift_(o.shift_) {
    blocks_.reserve(o.blocks_.size());
    for (const auto& b : o.blocks_) blocks_.push_back(std::make_unique<Block>(*b));
  }
  BlockMap& operator=(const BlockMap& o) {
    if (this != &o) *this = BlockMap(o);
    return *this;
  }
  BlockMap(BlockMap&&) noexcept = default;
  BlockMap& operator=(BlockMap&&) noexcept = default;

  /// The block at block coordinates b, or nullptr if it was never allocated.
  const Block* find(const Key& b) const {
    const std::size_t i = lookup(b);
    return i == kNone ? nullptr : blocks_[i].get();
  }
  Block* find(const Key& b) {
    const std::size_t i = lookup(b);
    return i == kNone ? nullptr : blocks_[i].get();
  }
  /// The block at b, allocated (a copy of the fill block) if absent. Throws std::length_error when
  /// the allocation would exceed the memory limit; the store is unchanged then.
  Block& get_or_create(const Key& b) {
    if (!slots_.empty()) {
      std::size_t s = slot_of(b);
      while (slots_[s].index != kEmpty) {
        if (slots_[s].x == b.x() && slots_[s].y == b.y() && slots_[s].z == b.z()) return *blocks_[slots_[s].index];
        s = (s + 1) & (slots_.size() - 1);
      }
    }
    const std::size_t n = blocks_.size() + 1;
    const std::size_t capacity = table_capacity_for(n);
    const std::size_t needed = bytes_for(n, capacity);
    if (needed > limit_) detail::throw_memory_limit(limit_, needed, blocks_.size(), sizeof(Block));
    if (capacity != slots_.size()) rehash(capacity);
    blocks_.push_back(std::make_unique<Block>(fill_));
    keys_.push_back(b);
    std::size_t s = slot_of(b);
    while (slots_[s].index != kEmpty) s = (s + 1) & (slots_.size() - 1);
    slots_[s] = Slot{b.x(), b.y(), b.z(), static_cast<std::uint32_t>(n - 1)};
    return *blocks_.back();
  }

  /// Blocks allocated, and block i / its coordinates in allocation order (i < size()).
  std::size_t size() const { return blocks_.size(); }
  const Key& key(std::size_t i) const { return keys_[i]; }
  const Block& block(std::size_t i) const { return *blocks_[i]; }
  Block& block(std::size_t i) { return *blocks_[i]; }
  const Block& fill() const { return fill_; }

  /// Bytes held: the blocks, their coordinates and the hash table.
  std::size_t memory_bytes() const { return bytes_for(blocks_.size(), slots_.size()); }
  std::size_t memory_limit_bytes() const { return limit_; }
  /// A limit below the bytes already held applies to the next allocation.
  void set_memory_limit_bytes(std::size_t bytes) { limit_ = bytes; }
  /// Frees every block (the limit stays).
  void clear() {
    blocks_.clear();
    keys_.clear();
    slots_.clear();
    blocks_.shrink_to_fit();
    keys_.shrink_to_fit();
    shift_ = 64;
  }

 private:
  struct Slot {
    std::int32_t x = 0, y = 0, z = 0;
    std::uint32_t index = kEmpty;
  };
  static constexpr std::uint32_t kEmpty = 0xFFFFFFFFu;
  static constexpr std::size_t kNone = ~std::size_t{0};
  static constexpr std::size_t kMinCapacity = 64;

  static std::size_t table_capacity_for(std::size_t blocks) {
    return std::max(kMinCapacity, std::bit_ceil(2 * blocks));
  }
  static std::size_t bytes_for(std::size_t blocks, std::size_t capacity) {
    return blocks * (sizeof(Block) + sizeof(Key) + sizeof(std::unique_ptr<Block>)) + capacity * sizeof(Slot);
  }
  std::size_t slot_of(const Key& b) const { return static_cast<std::size_t>(detail::hash_block_key(b) >> shift_); }
  std::size_t lookup(const Key& b) const {
    if (slots_.empty()) return kNone;
    std::size_t s = slot_of(b);
    while (slots_[s].index != kEmpty) {
      if (slots_[s].x == b.x() && slots_[s].y == b.y() && slots_[s].z == b.z()) return slots_[s].index;
      s = (s + 1) & (slots_.size() - 1);
    }
    return kNone;
  }
  void rehash(std::size_t capacity) {
    slots_.assign(capacity, Slot{});
    shift_ = 64 - std::countr_zero(capacity);
    for (std::size_t i = 0; i < keys_.size(); ++i) {
      std::size_t s = slot_of(keys_[i]);
      while (slots_[s].index != kEmpty) s = (s + 1) & (capacity - 1);
      slots_[s] = Slot{keys_[i].x(), keys_[i].y(), keys_[i].z(), static_cast<std::uint32_t>(i)};
    }
  }

  Block fill_;
  std::size_t limit_;
  std::vector<std::unique_ptr<Block>> blocks_;
  std::vector<Key> keys_;
  std::vector<Slot> slots_;
  int shift_ = 64;
};

/// One T per lattice cell, in blocks of (2^kEdgeLog2)^3 cells allocated on first write.
template <class T, int kEdgeLog2 = 3>
class BlockGrid {
 public:
  static_assert(kEdgeLog2 >= 1 && kEdgeLog2 <= 6, "block edge 2..64 cells");
  using Key = Eigen::Vector3i;
  static constexpr int kEdge = 1 << kEdgeLog2;
  static constexpr int kBlockCells = kEdge * kEdge * kEdge;
  struct Block {
    std::array<T, kBlockCells> cells;
  };

  /// Cells of unallocated blocks read as `fill`; a new block starts with every cell at `fill`.
  explicit BlockGrid(T fill = T{}, std::size_t memory_limit_bytes = kDefaultMapMemoryLimitBytes)
      : map_(memory_limit_bytes, filled_block(fill)), fill_(fill) {}

  /// Block coordinates of a cell key (floor division by kEdge).
  static Key block_of(const Key& cell) { return Key(cell.x() >> kEdgeLog2, cell.y() >> kEdgeLog2, cell.z() >> kEdgeLog2); }
  /// Index of a cell inside its block: x + kEdge * (y + kEdge * z) of the local coordinates.
  static int index_in_block(const Key& cell) {
    constexpr int m = kEdge - 1;
    return (cell.x() & m) + kEdge * ((cell.y() & m) + kEdge * (cell.z() & m));
  }
  /// The key of cell i of block b.
  static Key cell_key(const Key& block, int i) {
    return Key((block.x() << kEdgeLog2) + (i & (kEdge - 1)), (block.y() << kEdgeLog2) + ((i >> kEdgeLog2) & (kEdge - 1)),
               (block.z() << kEdgeLog2) + (i >> (2 * kEdgeLog2)));
  }

  /// The cell's value (the fill value where its block is unallocated).
  const T& get(const Key& cell) const {
    const Block* b = map_.find(block_of(cell));
    return b ? b->cells[static_cast<std::size_t>(index_in_block(cell))] : fill_;
  }
  /// Pointer to the cell if its block is allocated, else nullptr.
  const T* find(const Key& cell) const {
    const Block* b = map_.find(block_of(cell));
    return b ? &b->cells[static_cast<std::size_t>(index_in_block(cell))] : nullptr;
  }
  /// The cell, allocating its block if needed (std::length_error beyond the memory limit).
  T& at(const Key& cell) { return map_.get_or_create(block_of(cell)).cells[static_cast<std::size_t>(index_in_block(cell))]; }

  const Block* find_block(const Key& block) const { return map_.find(block); }
  Block* find_block(const Key& block) { return map_.find(block); }
  Block& block(const Key& block) { return map_.get_or_create(block); }

  /// f(block_key, const Block&) for every allocated block, in allocation order.
  template <class F>
  void for_each_block(F&& f) const {
    for (std::size_t i = 0; i < map_.size(); ++i) f(map_.key(i), map_.block(i));
  }
  template <class F>
  void for_each_block(F&& f) {
    for (std::size_t i = 0; i < map_.size(); ++i) f(map_.key(i), map_.block(i));
  }

  const T& fill() const { return fill_; }
  std::size_t block_count() const { return map_.size(); }
  std::size_t memory_bytes() const { return map_.memory_bytes(); }
  std::size_t memory_limit_bytes() const { return map_.memory_limit_bytes(); }
  void set_memory_limit_bytes(std::size_t bytes) { map_.set_memory_limit_bytes(bytes); }
  void clear() { map_.clear(); }

 private:
  static Block filled_block(const T& fill) {
    Block b;
    b.cells.fill(fill);
    return b;
  }
  BlockMap<Block> map_;
  T fill_;
};

/// A set of lattice cells, one bit per cell in 8^3 blocks. Bit (x, y, z) of a block (local
/// coordinates) is bit x + 8 y of word z, so a block is eight 8 x 8 slices (the flood fill in
/// pipeline/sim/reachable.cpp shifts whole slices).
class CellSet {
 public:
  using Key = Eigen::Vector3i;
  static constexpr int kEdgeLog2 = 3;
  static constexpr int kEdge = 8;
  struct Block {
    std::array<std::uint64_t, kEdge> words{};  ///< one 8 x 8 slice per local z
  };

  explicit CellSet(std::size_t memory_limit_bytes = kDefaultMapMemoryLimitBytes) : map_(memory_limit_bytes) {}

  static Key block_of(const Key& cell) { return Key(cell.x() >> kEdgeLog2, cell.y() >> kEdgeLog2, cell.z() >> kEdgeLog2); }
  static int bit_of(const Key& cell) { return (cell.x() & 7) + 8 * (cell.y() & 7); }

  bool contains(const Key& cell) const {
    const Block* b = map_.find(block_of(cell));
    return b && ((b->words[static_cast<std::size_t>(cell.z() & 7)] >> bit_of(cell)) & 1u);
  }
  /// Adds a cell; true if it was not in the set.
  bool insert(const Key& cell) {
    std::uint64_t& w = map_.get_or_create(block_of(cell)).words[static_cast<std::size_t>(cell.z() & 7)];
    const std::uint64_t bit = std::uint64_t{1} << bit_of(cell);
    if (w & bit) return false;
    w |= bit;
    ++count_;
    return true;
  }
  /// ORs a whole block's bits in; returns the number of cells that were new.
  std::size_t insert_block(const Key& block, const Block& bits);

  /// Cells in the set.
  std::size_t count() const { return count_; }
  bool empty() const { return count_ == 0; }
  /// The block at block coordinates b (nullptr if none of its cells was ever inserted).
  const Block* find_block(const Key& block) const { return map_.find(block); }
  /// f(block_key, const Block&) for every allocated block, in allocation order (a block may be
  /// all zeros only if inserted so by insert_block).
  template <class F>
  void for_each_block(F&& f) const {
    for (std::size_t i = 0; i < map_.size(); ++i) f(map_.key(i), map_.block(i));
  }
  /// f(cell_key) for every cell, block by block in allocation order, z-slice then bit order inside.
  template <class F>
  void for_each(F&& f) const {
    for (std::size_t i = 0; i < map_.size(); ++i) {
      const Key& b = map_.key(i);
      const Block& blk = map_.block(i);
      for (int z = 0; z < kEdge; ++z) {
        for (std::uint64_t w = blk.words[static_cast<std::size_t>(z)]; w; w &= w - 1) {
          const int bit = std::countr_zero(w);
          f(Key((b.x() << kEdgeLog2) + (bit & 7), (b.y() << kEdgeLog2) + (bit >> 3), (b.z() << kEdgeLog2) + z));
        }
      }
    }
  }
  /// Same cells (whatever the allocation order).
  bool operator==(const CellSet& o) const;

  std::size_t block_count() const { return map_.size(); }
  std::size_t memory_bytes() const { return map_.memory_bytes(); }
  std::size_t memory_limit_bytes() const { return map_.memory_limit_bytes(); }
  void set_memory_limit_bytes(std::size_t bytes) { map_.set_memory_limit_bytes(bytes); }
  void clear() {
    map_.clear();
    count_ = 0;
  }

 private:
  BlockMap<Block> map_;
  std::size_t count_ = 0;
};

}  // namespace gmmx
