// bboxpred — a fixed-capacity map from 64-bit track ids to slot numbers: open
// addressing with linear probing and backward-shift deletion, sized once, so that
// find, insert and erase never allocate (the Tracker's steady state).
#pragma once

#include <cstdint>
#include <vector>

namespace bboxpred::detail {

class IdTable {
 public:
  IdTable() = default;
  /// Room for `capacity` ids at a load factor of at most 1/2.
  explicit IdTable(std::size_t capacity) {
    std::size_t size = 4;
    while (size < 2 * capacity) size *= 2;
    keys_.assign(size, 0);
    slots_.assign(size, -1);
  }

  /// The slot of `id`, or -1.
  int find(std::int64_t id) const {
    for (std::size_t i = home(id);; i = next(i)) {
      if (slots_[i] < 0) return -1;
      if (keys_[i] == id) return slots_[i];
    }
  }

  /// Adds `id` (absent) with `slot`; the caller keeps the count within the capacity.
  void insert(std::int64_t id, int slot) {
    std::size_t i = home(id);
    while (slots_[i] >= 0) i = next(i);
    keys_[i] = id;
    slots_[i] = slot;
  }

  /// Removes `id` if present, shifting back the entries that probed past it.
  void erase(std::int64_t id) {
    std::size_t i = home(id);
    while (slots_[i] >= 0 && keys_[i] != id) i = next(i);
    if (slots_[i] < 0) return;
    for (std::size_t j = next(i);; j = next(j)) {
      if (slots_[j] < 0) break;
      const std::size_t h = home(keys_[j]);
      // Entry j may fill the hole at i unless its home lies cyclically in (i, j].
      const bool stays = i <= j ? (i < h && h <= j) : (i < h || h <= j);
      if (stays) continue;
      keys_[i] = keys_[j];
      slots_[i] = slots_[j];
      i = j;
    }
    slots_[i] = -1;
  }

 private:
  std::size_t home(std::int64_t id) const {  // splitmix64's finaliser: sequential ids spread out
    auto z = static_cast<std::uint64_t>(id) + 0x9e3779b97f4a7c15ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return static_cast<std::size_t>(z ^ (z >> 31)) & (keys_.size() - 1);
  }
  std::size_t next(std::size_t i) const { return (i + 1) & (keys_.size() - 1); }

  std::vector<std::int64_t> keys_;
  std::vector<int> slots_;
};

}  // namespace bboxpred::detail
