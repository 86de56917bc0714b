// Arrays laid out as runs, one run per slot in slot order (a block's exposed voxels, its normals), are
// brought to a new layout in place: the runs of the slots that keep their elements move, a range of
// them between two rewritten slots as one block, and the rewritten slots are left for the caller to
// write. What moves is what shifted, not the whole array: an edit near the end of the slot order moves
// almost nothing.
#pragma once

#include <algorithm>
#include <cstddef>
#include <utility>
#include <vector>

namespace surfront {

// A range of consecutive slots that keep their elements: its old and new first positions and its
// element count (the same in both layouts).
struct KeptRange {
  std::size_t from = 0, to = 0, count = 0;
};

// The ranges of slots below `slots` between the rewritten ones (ascending; those at or past `slots`
// ignored), as [first, last) slot pairs, in slot order, empty ranges left out.
[[nodiscard]] inline std::vector<std::pair<std::size_t, std::size_t>> keptSlotRanges(
    std::size_t slots, const std::vector<std::size_t>& rewritten) {
  std::vector<std::pair<std::size_t, std::size_t>> out;
  std::size_t first = 0;
  for (const std::size_t r : rewritten) {
    if (r >= slots) break;
    if (r > first) out.emplace_back(first, r);
    first = r + 1;
  }
  if (first < slots) out.emplace_back(first, slots);
  return out;
}

// Moves, in each of `arrays`, every range of kept slots (in slot order, disjoint, each contiguous in
// both layouts) from its old to its new first position, as one block, and sizes the arrays to
// new_size; the elements of the rewritten slots' new runs are unspecified. So the cost follows the
// rewritten slots, not the slot count. Ranges moving towards the front go first, in slot order, then
// those moving towards the back, in reverse: a range moving to the front lands past the old place of
// every earlier range moving to the back (and the reverse), so none is overwritten before it moves.
template <class... T>
void moveKeptRanges(const std::vector<KeptRange>& ranges, std::size_t new_size, std::vector<T>&... arrays) {
  ((arrays.size() < new_size ? arrays.resize(new_size) : void()), ...);
  // A range overlaps its old place: copied from its front when it moves to the front, from its back
  // when it moves to the back.
  for (const KeptRange& r : ranges) {
    if (r.to >= r.from || r.count == 0) continue;
    const auto from = static_cast<std::ptrdiff_t>(r.from), n = static_cast<std::ptrdiff_t>(r.count);
    const auto to = static_cast<std::ptrdiff_t>(r.to);
    (std::copy(arrays.begin() + from, arrays.begin() + from + n, arrays.begin() + to), ...);
  }
  for (auto it = ranges.rbegin(); it != ranges.rend(); ++it) {
    const KeptRange& r = *it;
    if (r.to <= r.from || r.count == 0) continue;
    const auto from = static_cast<std::ptrdiff_t>(r.from), n = static_cast<std::ptrdiff_t>(r.count);
    const auto to = static_cast<std::ptrdiff_t>(r.to);
    (std::copy_backward(arrays.begin() + from, arrays.begin() + from + n, arrays.begin() + to + n), ...);
  }
  (arrays.resize(new_size), ...);
}

}  // namespace surfront
