#pragma once
// A min-priority queue for non-negative double keys that is fast when the keys popped never
// decrease, as in Dijkstra's algorithm and A* with a consistent heuristic: a radix heap (Ahuja,
// Mehlhorn, Orlin and Tarjan, J. ACM 1990) over the keys' IEEE-754 bit patterns, which order
// non-negative doubles as unsigned integers. Items pop in ascending (key, tie) order, exactly as a
// binary heap ordered by that pair would pop them, so a search using it visits cells in the same
// order. A key below the last one popped is allowed (it goes to the front bucket, a binary heap).
//
// Bucket 0 holds the items whose key is at most the last popped key `last_`; bucket b >= 1 those
// whose key bits first differ from last_'s at bit b - 1 (counted from the least significant).
// Popping refills bucket 0 from the lowest non-empty bucket, redistributing it below itself, so
// each item moves down at most 64 times.

#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>
#include <cstring>
#include <functional>
#include <stdexcept>
#include <vector>

namespace gmmx::planner {

template <class T>
class MonotoneQueue {
 public:
  struct Item {
    double key;
    std::uint64_t tie;  ///< orders items of equal key (ascending)
    T value;
  };

  bool empty() const { return size_ == 0; }
  std::size_t size() const { return size_; }

  void clear() {
    for (auto& b : buckets_) b.clear();
    front_.clear();
    last_ = 0;
    size_ = 0;
  }

  /// Throws std::invalid_argument for a negative or NaN key.
  void push(double key, std::uint64_t tie, const T& value) {
    if (!(key >= 0.0)) throw std::invalid_argument("MonotoneQueue::push: keys must be non-negative");
    const std::uint64_t bits = bits_of(key + 0.0);  // -0.0 as +0.0
    place(Item{key, tie, value}, bits);
    ++size_;
  }

  /// The item of smallest (key, tie); the queue must not be empty.
  Item pop() {
    if (front_.empty()) refill();
    std::pop_heap(front_.begin(), front_.end(), Greater{});
    const Item top = front_.back();
    front_.pop_back();
    --size_;
    return top;
  }

 private:
  struct Greater {
    bool operator()(const Item& a, const Item& b) const { return a.key > b.key || (a.key == b.key && a.tie > b.tie); }
  };
  static std::uint64_t bits_of(double k) {
    std::uint64_t b;
    std::memcpy(&b, &k, sizeof b);
    return b;
  }
  void place(const Item& it, std::uint64_t bits) {
    if (bits <= last_) {
      front_.push_back(it);
      std::push_heap(front_.begin(), front_.end(), Greater{});
    } else {
      buckets_[static_cast<std::size_t>(64 - std::countl_zero(bits ^ last_))].push_back(it);
    }
  }
  void refill() {
    std::size_t b = 1;
    while (buckets_[b].empty()) ++b;  // size_ > 0 and the front is empty: some bucket holds items
    std::vector<Item>& src = buckets_[b];
    std::uint64_t low = bits_of(src.front().key);
    for (const Item& it : src) low = std::min(low, bits_of(it.key));
    last_ = low;
    moving_.swap(src);
    for (const Item& it : moving_) place(it, bits_of(it.key));
    moving_.clear();
  }

  std::array<std::vector<Item>, 65> buckets_;
  std::vector<Item> front_;   ///< bucket 0, a binary heap by (key, tie)
  std::vector<Item> moving_;  ///< refill()'s scratch
  std::uint64_t last_ = 0;
  std::size_t size_ = 0;
};

}  // namespace gmmx::planner
