#include <surfront/kernels/contours.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <string>

#include <tbb/blocked_range.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/kernels/internal/neighbor_index.h>
#include <surfront/map/voxel_traversal.h>

namespace surfront {

namespace {

constexpr std::size_t kGrain = 512;
// Elements behind a contour end that give its outward direction: the digital staircase of a
// diagonal rim averages out over three steps.
constexpr int kEndTangentElements = 3;
// A contour may be closed on its own two ends only when it is this many merge distances long, so
// that a short hook whose ends happen to be close stays open.
constexpr double kSelfCloseLengthFactor = 4.0;

// Three-way comparison of contours: their voxel sequences lexicographically, then open before closed.
int compareContours(const Contour& a, const Contour& b) {
  const std::size_t n = std::min(a.voxels.size(), b.voxels.size());
  for (std::size_t i = 0; i < n; ++i) {
    const Index3& u = a.voxels[i];
    const Index3& v = b.voxels[i];
    if (u != v) return lexLess(u, v) ? -1 : 1;
  }
  if (a.voxels.size() != b.voxels.size()) return a.voxels.size() < b.voxels.size() ? -1 : 1;
  return static_cast<int>(a.closed) - static_cast<int>(b.closed);
}

// body(i) for every i in [0, n): in parallel when `threaded` and n is more than one grain.
template <class Body>
void forEachIndex(std::size_t n, bool threaded, const Body& body, std::size_t grain = kGrain) {
  forRanges(n, grain, threaded, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i != end; ++i) body(i);
  });
}

// Chains per task when chains become contours: each costs two allocations and a pass over its voxels.
constexpr std::size_t kChainGrain = 64;

// An item to sort: a key and the item's position.
struct Keyed {
  std::uint64_t key;
  std::uint32_t index;
};

// Sorts items by key, stably (equal keys keep their order): a least-significant-digit radix sort over
// the bits in which the keys differ, 11 bits per pass. The kernels' keys are packed coordinates of
// a few tens of bits (at most 63), so this is two to six linear passes, where a comparison sort of
// the tens of thousands of thinned voxels costs a dozen or more.
void radixSort(std::vector<Keyed>* items) {
  std::vector<Keyed>& a = *items;
  const std::size_t n = a.size();
  if (n < 2) return;
  if (n < 256) {
    std::stable_sort(a.begin(), a.end(), [](const Keyed& x, const Keyed& y) { return x.key < y.key; });
    return;
  }
  std::uint64_t varying = 0;
  for (const Keyed& k : a) varying |= k.key ^ a[0].key;
  if (varying == 0) return;  // all keys equal: already in order
  constexpr int kDigitBits = 11;
  constexpr std::uint64_t kDigitMask = (std::uint64_t{1} << kDigitBits) - 1;
  std::vector<Keyed> other(n);
  std::array<std::uint32_t, kDigitMask + 1> start{};
  for (int shift = 0; shift < 64 && (varying >> shift) != 0; shift += kDigitBits) {
    if (((varying >> shift) & kDigitMask) == 0) continue;  // equal in these bits: already in order
    start.fill(0);
    for (const Keyed& k : a) ++start[(k.key >> shift) & kDigitMask];
    std::uint32_t sum = 0;
    for (std::uint32_t& c : start) {
      const std::uint32_t count = c;
      c = sum;
      sum += count;
    }
    for (const Keyed& k : a) other[start[(k.key >> shift) & kDigitMask]++] = k;
    a.swap(other);
  }
}

// Positions of `voxels` in lexicographic order (stable: equal voxels keep their order). The
// coordinates, offset from their minimum, are packed into one key of just the bits their spans need,
// so the sort is a radix sort of integers; spans too wide for 63 bits fall back to comparisons.
std::vector<std::uint32_t> lexicographicOrder(const std::vector<Index3>& voxels) {
  const std::size_t n = voxels.size();
  std::vector<std::uint32_t> order(n);
  if (n == 0) return order;
  Index3 lo = voxels[0], hi = voxels[0];
  for (const Index3& v : voxels) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  std::array<int, 3> width{};
  for (int a = 0; a < 3; ++a)
    width[a] = std::bit_width(static_cast<std::uint64_t>(static_cast<std::int64_t>(hi[a]) - lo[a]));
  if (width[0] + width[1] + width[2] > 63) {
    std::iota(order.begin(), order.end(), 0u);
    std::stable_sort(order.begin(), order.end(),
                     [&](std::uint32_t a, std::uint32_t b) { return lexLess(voxels[a], voxels[b]); });
    return order;
  }
  std::vector<Keyed> keys(n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto u = [&](int a) {
      return static_cast<std::uint64_t>(static_cast<std::int64_t>(voxels[i][a]) - lo[a]);
    };
    // x most significant; the widths sum to at most 63, so no shift reaches 64.
    keys[i] = {(u(0) << (width[1] + width[2])) | (u(1) << width[2]) | u(2), static_cast<std::uint32_t>(i)};
  }
  radixSort(&keys);
  for (std::size_t i = 0; i < n; ++i) order[i] = keys[i].index;
  return order;
}

// Sorts contours by compareContours, stably. The first voxels decide nearly always (as integers,
// packed like lexicographicOrder's keys when their span allows); only runs with equal first voxels
// compare whole contours.
void sortContours(std::vector<Contour>* contours) {
  std::vector<Contour>& cs = *contours;
  const std::size_t n = cs.size();
  std::vector<Index3> first(n);
  for (std::size_t c = 0; c < n; ++c) first[c] = cs[c].voxels.empty() ? Index3::Zero() : cs[c].voxels.front();
  std::vector<std::uint32_t> by_first = lexicographicOrder(first);
  for (std::size_t k = 0; k < n;) {
    std::size_t e = k + 1;
    while (e < n && first[by_first[e]] == first[by_first[k]]) ++e;
    if (e - k > 1) {
      // Equal contours keep their input order: the sort stays stable.
      std::sort(by_first.begin() + static_cast<std::ptrdiff_t>(k), by_first.begin() + static_cast<std::ptrdiff_t>(e),
                [&](std::uint32_t a, std::uint32_t b) {
                  const int c = compareContours(cs[a], cs[b]);
                  return c != 0 ? c < 0 : a < b;
                });
    }
    k = e;
  }
  std::vector<Contour> sorted(n);
  for (std::size_t k = 0; k < n; ++k) sorted[k] = std::move(cs[by_first[k]]);
  cs.swap(sorted);
}

int squaredNorm(const Index3& d) { return d.squaredNorm(); }

// A contour's length in voxels: its steps, and the closing step of a closed one.
double latticeLength(const Contour& c) {
  double len = 0.0;
  for (std::size_t i = 1; i < c.voxels.size(); ++i)
    len += (c.voxels[i] - c.voxels[i - 1]).cast<double>().norm();
  if (c.closed && c.voxels.size() > 1)
    len += (c.voxels.front() - c.voxels.back()).cast<double>().norm();
  return len;
}

double contourLength(const Contour& c, double resolution_m) { return latticeLength(c) * resolution_m; }

void reverseContour(Contour* c) {
  std::reverse(c->voxels.begin(), c->voxels.end());
  std::reverse(c->normals.begin(), c->normals.end());
}

// Puts a contour in the canonical form the header describes: of the sequences that describe it (an
// open contour read either way; a closed one from any element, either way round), the
// lexicographically smallest. Nearly always the first voxels decide; a voxel a contour passes twice
// (a junction where merged pieces meet) can leave a tie that the rest of the sequence breaks.
void canonicalize(Contour* c) {
  const std::size_t n = c->voxels.size();
  if (n < 2) return;
  const std::vector<Index3>& v = c->voxels;
  // The sequence from element `start` in direction `dir` (+1 or -1, cyclic for a closed contour)
  // against the one from `best_start`, `best_dir`: < 0 when smaller.
  const auto at = [&](std::size_t start, int dir, std::size_t i) -> const Index3& {
    return v[dir > 0 ? (start + i) % n : (start + n - i) % n];
  };
  const auto compare = [&](std::size_t start, int dir, std::size_t best_start, int best_dir) {
    for (std::size_t i = 0; i < n; ++i) {
      const Index3& x = at(start, dir, i);
      const Index3& y = at(best_start, best_dir, i);
      if (lexLess(x, y)) return -1;
      if (lexLess(y, x)) return 1;
    }
    return 0;
  };
  if (!c->closed) {
    if (lexLess(v.back(), v.front()) || (v.back() == v.front() && compare(n - 1, -1, 0, 1) < 0)) {
      reverseContour(c);
    }
    return;
  }
  std::size_t best_start = static_cast<std::size_t>(std::min_element(v.begin(), v.end(), lexLess) - v.begin());
  int best_dir = lexLess(v[(best_start + n - 1) % n], v[(best_start + 1) % n]) ? -1 : 1;
  const bool tie = v[(best_start + n - 1) % n] == v[(best_start + 1) % n] ||
                   std::count(v.begin(), v.end(), v[best_start]) > 1;
  if (tie) {
    for (std::size_t s = 0; s < n; ++s) {
      if (v[s] != v[best_start]) continue;
      for (const int dir : {1, -1})
        if (compare(s, dir, best_start, best_dir) < 0) best_start = s, best_dir = dir;
    }
  }
  std::rotate(c->voxels.begin(), c->voxels.begin() + static_cast<std::ptrdiff_t>(best_start), c->voxels.end());
  std::rotate(c->normals.begin(), c->normals.begin() + static_cast<std::ptrdiff_t>(best_start), c->normals.end());
  if (best_dir < 0) {
    std::reverse(c->voxels.begin() + 1, c->voxels.end());
    std::reverse(c->normals.begin() + 1, c->normals.end());
  }
}

// The reduced voxel graph: per voxel (in lexicographic order), its neighbours in kNeighborOffsets
// order, without the edges a path of two strictly shorter edges replaces. Removing such edges keeps
// connectivity (by induction on edge length, face edges are never removed) and turns the triangles
// that 26-connectivity makes at every staircase step into plain paths.
struct Graph {
  // Row a is adj[row[a], row[a] + degree[a]); it has room for all of a's neighbours in the index
  // (row[a + 1] - row[a]), which a removal can only make fewer. Rows are a few entries each, so the
  // whole graph stays in a core's cache while the chains are walked.
  std::vector<std::uint32_t> row;  // n + 1
  std::vector<std::int32_t> adj;
  std::vector<std::uint8_t> degree;
  std::vector<std::uint8_t> removed;  // empty, or per voxel: taken out of the graph (degree 0, no edges)

  [[nodiscard]] std::size_t at(std::size_t a, int k) const { return static_cast<std::size_t>(adj[row[a] + k]); }
  [[nodiscard]] int slotOf(std::size_t a, std::int32_t b) const {
    for (int k = 0; k < degree[a]; ++k)
      if (adj[row[a] + k] == b) return k;
    return -1;
  }
};

// Per neighbour offset b, the offsets c that replace an edge along b: strictly shorter, with c - b
// strictly shorter too.
struct ReplacementTable {
  std::array<std::uint32_t, 26> mask{};
  ReplacementTable() {
    for (int b = 0; b < 26; ++b) {
      const Index3 ob(kNeighborOffsets[b][0], kNeighborOffsets[b][1], kNeighborOffsets[b][2]);
      for (int c = 0; c < 26; ++c) {
        const Index3 oc(kNeighborOffsets[c][0], kNeighborOffsets[c][1], kNeighborOffsets[c][2]);
        if (c != b && squaredNorm(oc) < squaredNorm(ob) && squaredNorm(oc - ob) < squaredNorm(ob))
          mask[b] |= 1U << c;
      }
    }
  }
};
const ReplacementTable kReplacement;

// Row a of the reduced graph, from a's neighbours in `index` that are not removed. It depends on
// nothing but which of a's 26 neighbours are present.
void fillGraphRow(const NeighborIndex& index, std::size_t a, Graph* g) {
  std::array<std::int32_t, 26> at;
  std::uint32_t present = 0;
  const bool any_removed = !g->removed.empty();
  index.forEachNeighbor(a, [&](int k, std::size_t j) {
    if (any_removed && g->removed[j]) return;
    at[k] = static_cast<std::int32_t>(j);
    present |= 1U << k;
  });
  int degree = 0;
  for (std::uint32_t m = present; m != 0; m &= m - 1) {
    const int k = std::countr_zero(m);
    if ((present & kReplacement.mask[k]) == 0) g->adj[g->row[a] + degree++] = at[k];
  }
  g->degree[a] = static_cast<std::uint8_t>(degree);
}

Graph buildGraph(const NeighborIndex& index, bool threaded) {
  const std::size_t n = index.size();
  Graph g;
  g.row.assign(n + 1, 0);
  forEachIndex(n, threaded, [&](std::size_t a) { g.row[a + 1] = static_cast<std::uint32_t>(std::popcount(index.neighborMask(a))); });
  for (std::size_t a = 0; a < n; ++a) g.row[a + 1] += g.row[a];
  g.adj.resize(g.row[n]);
  g.degree.assign(n, 0);
  forEachIndex(n, threaded, [&](std::size_t a) { fillGraphRow(index, a, &g); });
  return g;
}

// Takes the `drop` voxels out of g, exactly as if the graph were built without them. Only the rows
// of their neighbours change (a row depends only on which neighbours are present): they lose the
// edges to dropped voxels, and may get back an edge that a dropped voxel's two shorter edges had
// replaced.
void removeFromGraph(const NeighborIndex& index, std::vector<std::uint8_t> drop, Graph* g) {
  const std::size_t n = g->degree.size();
  g->removed = std::move(drop);
  std::vector<std::uint8_t> affected(n, 0);
  std::vector<std::uint32_t> rows;
  for (std::size_t d = 0; d < n; ++d) {
    if (!g->removed[d]) continue;
    g->degree[d] = 0;
    index.forEachNeighbor(d, [&](int, std::size_t j) {
      if (g->removed[j] || affected[j]) return;
      affected[j] = 1;
      rows.push_back(static_cast<std::uint32_t>(j));
    });
  }
  for (std::uint32_t a : rows) fillGraphRow(index, a, g);
}

// End e of the contour list: contour e / 2, its front when e is even, its back when odd.
struct End {
  Index3 voxel;
  Index3 outward = Index3::Zero();  // tip minus an element behind it; zero for a single voxel
};

End endOf(const Contour& c, bool back) {
  End e;
  const int n = static_cast<int>(c.voxels.size());
  const int k = std::min(kEndTangentElements, n - 1);
  const Index3& tip = back ? c.voxels[n - 1] : c.voxels[0];
  const Index3& inner = back ? c.voxels[n - 1 - k] : c.voxels[k];
  e.voxel = tip;
  e.outward = tip - inner;
  return e;
}

// The order in which pairs of ends are taken, smaller key first: the squared distance between the
// tips (in voxels), then the straighter continuation, then the names of the two ends (2 c + side in
// the contour order before merging, side 1 the back), smaller name first. Straightness is the cosine
// between one end's outward direction and the reverse of the other's (the same from either end; 0
// when either end is a single voxel), keyed by its signed square num^2 / den held as a float. An
// outward vector spans at most kEndTangentElements 26-steps, so num^2 and den are at most 27^2 and two
// different values of num^2 / den differ by more than 1e-6: the float keeps their order, and equal
// cosines get equal keys whatever the vectors' lengths.
struct PairKey {
  std::int64_t d2 = 0;
  std::uint32_t straightness = 0;  // its float's bits in increasing order, complemented
  std::uint64_t names = 0;
  friend bool operator<(const PairKey& a, const PairKey& b) {
    if (a.d2 != b.d2) return a.d2 < b.d2;
    return a.straightness != b.straightness ? a.straightness < b.straightness : a.names < b.names;
  }
};

PairKey pairKey(const End& e, std::uint32_t name_e, const End& f, std::uint32_t name_f, std::int64_t d2) {
  static_assert(kEndTangentElements <= 3, "the float key of straightness needs num^2, den <= 27^2");
  const std::int64_t le = e.outward.squaredNorm(), lf = f.outward.squaredNorm();
  float square = 0.0f;  // +0 for the cosine 0, never -0
  if (le != 0 && lf != 0) {
    const std::int64_t num = -static_cast<std::int64_t>(e.outward.dot(f.outward));
    if (num != 0) {
      square = static_cast<float>(static_cast<double>(num * num) / static_cast<double>(le * lf));
      if (num < 0) square = -square;
    }
  }
  // Floats to unsigned integers in the same order; complemented, so that straighter comes first.
  const auto bits = std::bit_cast<std::uint32_t>(square);
  const std::uint32_t ordered = (bits & 0x80000000u) != 0 ? ~bits : bits | 0x80000000u;
  PairKey k;
  k.d2 = d2;
  k.straightness = ~ordered;
  k.names = static_cast<std::uint64_t>(std::min(name_e, name_f)) << 32 | std::max(name_e, name_f);
  return k;
}

// The straightness of PairKey as the exact fraction it is rounded from: the signed num^2 over den
// (0 / 1 for the cosine 0), so that a search compares ties without a division.
struct Straightness {
  std::int64_t num2 = 0, den = 1;
  // Straighter: a larger signed square of the cosine, which PairKey puts first.
  [[nodiscard]] bool straighterThan(const Straightness& o) const { return num2 * o.den > o.num2 * den; }
  [[nodiscard]] bool operator==(const Straightness& o) const { return num2 * o.den == o.num2 * den; }
};

Straightness straightness(const End& e, const End& f) {
  const std::int64_t le = e.outward.squaredNorm(), lf = f.outward.squaredNorm();
  if (le == 0 || lf == 0) return {};
  const std::int64_t num = -static_cast<std::int64_t>(e.outward.dot(f.outward));
  return {num < 0 ? -num * num : num * num, le * lf};
}

// EndGrid lists the neighbours of this many cells or more in parallel, in ranges of kCellGrain:
// below, waking the pool costs more than the lists.
constexpr std::size_t kParallelCellsFrom = 1024;
constexpr std::size_t kCellGrain = 512;

// The open ends' tips in cells the size of the reach: the 27 cells around a tip's cell hold every
// end within reach of it. Each occupied cell lists its occupied neighbours (itself included) once,
// nearest first; a search visits them in that order and stops at the first one farther than the
// best end so far.
class EndGrid {
 public:
  static constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();

  EndGrid(const std::vector<End>& ends, const std::vector<std::uint32_t>& open, double reach_vox,
          double reach2, bool threaded)
      : ends_(&ends),
        // A squared distance is an integer: at most reach2 exactly when at most its floor.
        reach2_(reach2 >= 9e18 ? std::numeric_limits<std::int64_t>::max()
                               : static_cast<std::int64_t>(std::floor(reach2))),
        // Voxel indices span less than 2^16 per axis: cells of that side already put every pair of
        // tips in neighbouring cells, however far the reach.
        cell_(static_cast<int>(std::clamp(std::ceil(reach_vox), 1.0, 65536.0))),
        cell_of_end_(ends.size(), kNone) {
    // By cell, and within a cell in the order of `open` (increasing names).
    std::vector<Keyed> by_cell(open.size());
    for (std::size_t k = 0; k < open.size(); ++k)
      by_cell[k] = {packVoxelIndex(cellOf(ends[open[k]].voxel)), open[k]};
    radixSort(&by_cell);
    std::vector<std::uint64_t> keys;  // per cell, in increasing order
    order_.resize(by_cell.size());
    small_cells_ = cell_ <= (1 << 13);
    for (auto& t : tips_) t.resize(by_cell.size());
    for (std::uint32_t k = 0; k < by_cell.size(); ++k) {
      order_[k] = by_cell[k].index;
      for (int a = 0; a < 3; ++a) tips_[a][k] = ends[order_[k]].voxel[a];
      if (k == 0 || by_cell[k].key != by_cell[k - 1].key) {
        keys.push_back(by_cell[k].key);
        cell_lo_.push_back(cellOf(ends[order_[k]].voxel) * cell_);
        cell_begin_.push_back(k);
      }
      cell_of_end_[order_[k]] = static_cast<std::uint32_t>(cell_lo_.size() - 1);
    }
    cell_begin_.push_back(static_cast<std::uint32_t>(by_cell.size()));  // the end

    // Packed keys put x in the lowest bits, so the three cells x - 1, x, x + 1 of a row are
    // consecutive keys, and row (dy, dz) of cell c starts at key(c) + row_offset (which includes the
    // -1 for x - 1); that grows with c, so per row one pointer into `keys` sweeps forward as c does
    // through a range of cells. Cell coordinates lie within the voxel index range (checked by
    // extractContours), far inside the 21 bits per axis, so the sums never borrow or carry between
    // axes. A few hundred instructions per cell: ranges of cells in parallel when there are many.
    const std::size_t n_cells = keys.size();
    near_.resize(n_cells);
    std::array<std::int64_t, 9> row_offset{};
    for (int dz = -1, i = 0; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy, ++i)
        row_offset[i] = (static_cast<std::int64_t>(dz) << 42) + (static_cast<std::int64_t>(dy) << 21) - 1;
    const auto listRange = [&](std::size_t begin, std::size_t end) {
      std::array<std::size_t, 9> at{};
      for (int i = 0; i < 9; ++i) {
        const std::uint64_t first = keys[begin] + static_cast<std::uint64_t>(row_offset[i]);
        at[i] = static_cast<std::size_t>(std::lower_bound(keys.begin(), keys.end(), first) - keys.begin());
      }
      for (std::size_t c = begin; c < end; ++c) {
        std::array<std::uint32_t, 27> found;
        std::array<std::uint8_t, 27> offset;
        int count = 0;
        for (int i = 0; i < 9; ++i) {
          const std::uint64_t first = keys[c] + static_cast<std::uint64_t>(row_offset[i]);
          while (at[i] < n_cells && keys[at[i]] < first) ++at[i];
          const int dy = i % 3 - 1, dz = i / 3 - 1;
          for (std::size_t q = at[i]; q < n_cells && keys[q] <= first + 2; ++q) {
            const int dx = static_cast<int>(keys[q] - first) - 1;
            found[count] = static_cast<std::uint32_t>(q);
            offset[count] = static_cast<std::uint8_t>((dx + 1) + 3 * (dy + 1) + 9 * (dz + 1));
            ++count;
          }
        }
        // Nearest first: by the smallest possible distance, 0 to 3.
        Near& near = near_[c];
        for (std::uint8_t l = 0; l <= 3; ++l)
          for (int k = 0; k < count; ++k)
            if (kCubeLower2[offset[k]] == l) {
              near.cell[near.count] = found[k];
              near.offset[near.count] = offset[k];
              ++near.count;
            }
      }
    };
    if (threaded && n_cells >= kParallelCellsFrom) {
      parallelFor(tbb::blocked_range<std::size_t>(0, n_cells, kCellGrain),
                  [&](const tbb::blocked_range<std::size_t>& r) { listRange(r.begin(), r.end()); });
    } else if (n_cells > 0) {
      listRange(0, n_cells);
    }
  }

  // The ends grouped by cell.
  [[nodiscard]] const std::vector<std::uint32_t>& order() const { return order_; }

  // The first end f by PairKey among those within reach of end e with usable(f), or kNone.
  template <class Usable>
  std::uint32_t best(std::uint32_t e, const Usable& usable, PairKey* key) const {
    const std::vector<End>& ends = *ends_;
    const Index3& p = ends[e].voxel;
    const std::uint32_t home = cell_of_end_[e];
    const Near& near = near_[home];
    // The squared gap from p to the cells beside its own along each axis, by offset -1, 0, +1: p
    // lies in [lo, lo + cell_), so the cell below is p - lo + 1 away and the one above lo + cell_ - p.
    std::array<std::array<std::int64_t, 3>, 3> gap2;
    for (int a = 0; a < 3; ++a) {
      const std::int64_t below = p[a] - cell_lo_[home][a] + 1, above = cell_lo_[home][a] + cell_ - p[a];
      gap2[a] = {below * below, 0, above * above};
    }
    std::int64_t best_d2 = std::numeric_limits<std::int64_t>::max();
    std::uint32_t best = kNone;
    bool keyed = false;  // best_s is best's
    Straightness best_s;
    std::int64_t limit = reach2_;  // min(reach2_, best_d2): a nearer-or-tied candidate is at most this
    for (int i = 0; i < near.count; ++i) {
      const int o = near.offset[i];
      if (kCubeLower2[o] > best_d2) break;
      // The exact smallest squared distance from p to the cell's voxels.
      const std::int64_t l2 = gap2[0][o % 3] + gap2[1][o / 3 % 3] + gap2[2][o / 9];
      if (l2 > limit) continue;
      // The tips lie in cell order beside the names: the scan reads them in sequence, 32 at a time
      // into a mask of those within the limit without a branch per tip, and looks up the name, and
      // asks `usable`, only for those.
      const std::uint32_t begin = cell_begin_[near.cell[i]], end = cell_begin_[near.cell[i] + 1];
      for (std::uint32_t q0 = begin; q0 < end; q0 += 32) {
        const std::uint32_t m = std::min<std::uint32_t>(32, end - q0);
        std::array<std::int64_t, 32> dist2;
        std::uint32_t within = small_cells_ ? scanTips<std::int32_t>(q0, m, p, limit, &dist2)
                                            : scanTips<std::int64_t>(q0, m, p, limit, &dist2);
        for (; within != 0; within &= within - 1) {
          const std::uint32_t q = q0 + static_cast<std::uint32_t>(std::countr_zero(within));
          const std::int64_t d2 = dist2[q - q0];
          if (d2 > limit) continue;  // the limit fell since the mask was made
          const std::uint32_t f = order_[q];
          if (f == e || !usable(f)) continue;
          if (d2 < best_d2) {  // nearer: better whatever the rest of the key
            best_d2 = d2;
            limit = d2;
            best = f;
            keyed = false;
            continue;
          }
          // A tie of distance: the rest of the key decides, straightness as its exact fraction (which
          // orders as the key's float does), then the names (those of e's pairs order as the other
          // end's name).
          if (!keyed) best_s = straightness(ends[e], ends[best]);
          keyed = true;
          const Straightness fs = straightness(ends[e], ends[f]);
          if (fs.straighterThan(best_s) || (fs == best_s && f < best)) {
            best = f;
            best_s = fs;
          }
        }
      }
    }
    if (best != kNone) *key = pairKey(ends[e], e, ends[best], best, best_d2);
    return best;
  }

 private:
  // For a neighbour cell at offset (dx+1) + 3 (dy+1) + 9 (dz+1), the smallest squared distance
  // between voxels of the two cells: the number of axes it is offset along.
  static constexpr std::array<std::uint8_t, 27> kCubeLower2 = [] {
    std::array<std::uint8_t, 27> t{};
    for (int o = 0; o < 27; ++o) t[o] = static_cast<std::uint8_t>((o % 3 != 1) + (o / 3 % 3 != 1) + (o / 9 != 1));
    return t;
  }();
  // The squared distances from p of tips [q0, q0 + m) (m <= 32) into *dist2, and the mask of those
  // at most `limit`, in Int arithmetic: int32 where the cells are small enough (small_cells_), which
  // the compiler vectorises.
  template <class Int>
  std::uint32_t scanTips(std::uint32_t q0, std::uint32_t m, const Index3& p, std::int64_t limit,
                         std::array<std::int64_t, 32>* dist2) const {
    alignas(16) std::array<Int, 32> d2;
    const auto lim = static_cast<Int>(std::min<std::int64_t>(limit, std::numeric_limits<Int>::max()));
    const std::int32_t* tx = &tips_[0][q0];
    const std::int32_t* ty = &tips_[1][q0];
    const std::int32_t* tz = &tips_[2][q0];
    for (std::uint32_t k = 0; k < m; ++k) {
      const Int dx = Int{tx[k]} - p.x(), dy = Int{ty[k]} - p.y(), dz = Int{tz[k]} - p.z();
      d2[k] = dx * dx + dy * dy + dz * dz;
    }
    std::uint32_t within = 0;
    for (std::uint32_t k = 0; k < m; ++k) {
      within |= static_cast<std::uint32_t>(d2[k] <= lim) << k;
      (*dist2)[k] = d2[k];
    }
    return within;
  }

  // A cell's occupied neighbours (itself included), nearest first: their offsets and ids.
  struct Near {
    std::uint8_t count = 0;
    std::array<std::uint8_t, 27> offset{};
    std::array<std::uint32_t, 27> cell{};
  };

  [[nodiscard]] Index3 cellOf(const Index3& v) const {
    return Index3(floorDiv(v.x()), floorDiv(v.y()), floorDiv(v.z()));
  }
  [[nodiscard]] int floorDiv(int a) const { return a >= 0 ? a / cell_ : -((-a + cell_ - 1) / cell_); }

  const std::vector<End>* ends_;
  std::int64_t reach2_;  // the squared reach, rounded down
  int cell_;
  std::vector<std::uint32_t> order_;        // the ends by cell
  // cell_ <= 2^13: tips in the 27 cells lie within 2 cell_ <= 2^14 of a search's p per axis, so
  // squared distances and their sums fit int32 (scanTips).
  bool small_cells_ = false;
  std::array<std::vector<std::int32_t>, 3> tips_;  // their tips' coordinates, in the same order
  std::vector<std::uint32_t> cell_of_end_;  // by end name
  std::vector<Index3> cell_lo_;             // per cell, its lowest voxel
  std::vector<std::uint32_t> cell_begin_;   // its ends are order_[begin, next cell's begin), and the end
  std::vector<Near> near_;
};

// Rounds of the merge with fewer searches than this run them on the calling thread: waking the pool
// costs about as much as a thousand searches.
constexpr std::size_t kParallelSearchesFrom = 2048;

// Contour merging, in rounds (the header gives the rule). A pair is possible while both ends are
// free and they lie on different contours, or on one contour long enough to close. A pair once
// impossible stays so: ends only leave the pool, and a contour whose two ends are both free cannot
// grow. So an end whose pick is still possible keeps it without searching again (nothing it could
// prefer has appeared), and an end with no possible pair within reach leaves the pool for good.
// Contours are not rebuilt between rounds: a join only links two ends (and merges the two groups'
// lengths and voxel counts); the joined contours are walked out at the end, put in canonical form
// and sorted.
void mergeEnds(std::vector<Contour>* contours, double resolution_m, double d_merge_m, bool threaded) {
  constexpr std::uint32_t kNone = EndGrid::kNone;
  std::vector<Contour>& cs = *contours;
  const std::size_t n = cs.size();
  const double reach_vox = d_merge_m / resolution_m;
  // Lattice distances are square roots of integers: comparing squared voxel distances is exact,
  // with a small tolerance so that a d_merge that is a whole number of voxels includes that distance.
  const double reach2 = reach_vox * reach_vox * (1.0 + 1e-9);
  std::vector<End> ends(2 * n);
  std::vector<std::uint32_t> pool;
  for (std::size_t c = 0; c < n; ++c) {
    if (cs[c].closed || cs[c].voxels.empty()) continue;
    for (int side = 0; side < 2; ++side) {
      const auto e = static_cast<std::uint32_t>(2 * c + side);
      ends[e] = endOf(cs[c], side == 1);
      pool.push_back(e);
    }
  }
  const EndGrid grid(ends, pool, reach_vox, reach2, threaded);
  pool = grid.order();  // by cell: neighbouring searches read the same cells

  // The joined contours so far: per contour its group and the next member of its group (a list from
  // the group's id, which is its first member), per group its last member, size, length in voxels
  // and voxel count. A join relabels the smaller group and appends its list to the other's.
  std::vector<std::uint32_t> group(n);
  std::iota(group.begin(), group.end(), 0u);
  std::vector<std::uint32_t> next_member(n, kNone);
  std::vector<std::uint32_t> last_member(group);
  std::vector<std::uint32_t> size(n, 1);
  std::vector<double> length_vox(n, 0.0);
  std::vector<std::size_t> count(n, 0);
  for (std::size_t c = 0; c < n; ++c) {
    length_vox[c] = latticeLength(cs[c]);
    count[c] = cs[c].voxels.size();
  }
  std::vector<std::uint32_t> partner(2 * n, kNone);
  std::vector<std::uint32_t> closed_at(n, kNone);  // per group: the end whose pair closed it
  // A free end f is a possible partner of free end e: another contour, or e's own contour when it
  // is long enough to close.
  const auto possible = [&](std::uint32_t e, std::uint32_t f) {
    if (partner[f] != kNone) return false;
    const std::uint32_t g = group[e / 2];
    if (g != group[f / 2]) return true;
    // The tolerance, as for the other lengths, keeps a contour of exactly the limit.
    return length_vox[g] * resolution_m >= kSelfCloseLengthFactor * d_merge_m * (1.0 - 1e-9) &&
           count[g] > 2;
  };

  std::vector<std::uint32_t> choice(2 * n, kNone);
  std::vector<PairKey> choice_key(2 * n);
  std::vector<std::uint32_t> stale;
  struct Taken {
    PairKey key;
    std::uint32_t e, f;
  };
  std::vector<Taken> mutual;
  bool any = false;
  while (!pool.empty()) {
    stale.clear();
    for (const std::uint32_t e : pool)
      if (choice[e] == kNone || !possible(e, choice[e])) stale.push_back(e);
    const auto search = [&](std::size_t k) {
      const std::uint32_t e = stale[k];
      choice[e] = grid.best(e, [&](std::uint32_t f) { return possible(e, f); }, &choice_key[e]);
    };
    // A search is a few hundred instructions: the later, small rounds stay on the calling thread.
    if (threaded && stale.size() >= kParallelSearchesFrom) {
      forEachIndex(stale.size(), threaded, search, 64);
    } else {
      for (std::size_t k = 0; k < stale.size(); ++k) search(k);
    }
    mutual.clear();
    std::size_t kept = 0;
    for (const std::uint32_t e : pool) {
      const std::uint32_t f = choice[e];
      if (f == kNone) continue;  // nothing possible within reach, now or later
      pool[kept++] = e;
      if (e < f && choice[f] == e) mutual.push_back({choice_key[e], e, f});
    }
    pool.resize(kept);
    if (mutual.empty()) break;
    std::sort(mutual.begin(), mutual.end(),
              [](const Taken& a, const Taken& b) { return a.key < b.key; });
    for (const Taken& t : mutual) {
      if (!possible(t.e, t.f)) continue;  // an earlier pair of this round joined their contours
      std::uint32_t a = group[t.e / 2], b = group[t.f / 2];
      const std::int64_t d2 = t.key.d2;
      if (a == b) {
        closed_at[a] = t.e;
      } else {
        if (size[a] < size[b]) std::swap(a, b);
        for (std::uint32_t c = b; c != kNone; c = next_member[c]) group[c] = a;
        next_member[last_member[a]] = b;
        last_member[a] = last_member[b];
        size[a] += size[b];
        length_vox[a] += length_vox[b] + std::sqrt(static_cast<double>(d2));
        count[a] += count[b] - (d2 == 0 ? 1 : 0);
      }
      partner[t.e] = t.f;
      partner[t.f] = t.e;
      any = true;
    }
    kept = 0;
    for (const std::uint32_t e : pool)
      if (partner[e] == kNone) pool[kept++] = e;
    pool.resize(kept);
  }
  if (!any) return;

  // Walks a joined contour from end `start` of its first piece: through each piece to its other
  // end, then on to that end's partner. The two tips of a join are one element when they are the
  // same voxel (two contours that met at a junction).
  const auto walk = [&](std::uint32_t start, bool closed) {
    Contour m;
    m.closed = closed;
    for (std::uint32_t entry = start;;) {
      const std::uint32_t c = entry / 2;
      const Contour& piece = cs[c];
      const std::size_t k = piece.voxels.size();
      const bool forward = entry % 2 == 0;
      const Index3& tip = forward ? piece.voxels.front() : piece.voxels.back();
      const std::size_t skip = !m.voxels.empty() && m.voxels.back() == tip ? 1 : 0;
      for (std::size_t i = skip; i < k; ++i) {
        const std::size_t j = forward ? i : k - 1 - i;
        m.voxels.push_back(piece.voxels[j]);
        m.normals.push_back(piece.normals[j]);
      }
      const std::uint32_t next = partner[entry ^ 1u];
      if (next == kNone || next == start) break;
      entry = next;
    }
    // A contour closed by a pair of ends at one voxel (a junction) would list that voxel twice.
    if (closed && m.voxels.size() > 1 && m.voxels.back() == m.voxels.front()) {
      m.voxels.pop_back();
      m.normals.pop_back();
    }
    canonicalize(&m);
    m.length_m = contourLength(m, resolution_m);  // summed in canonical order, whatever the walk's
    return m;
  };
  // Pieces joined to nothing stay as they are. Each group of joined pieces is walked once: a closed
  // one from its closing pair (the last link), an open one from the free end of its end piece of
  // smallest index. The walks are independent and run in parallel; the contours are sorted at the end,
  // so the order they are listed in changes nothing.
  std::vector<Contour> out;
  out.reserve(n);
  struct Walk {
    std::uint32_t start;
    bool closed;
  };
  std::vector<Walk> walks;
  std::vector<std::uint8_t> started(n, 0);  // per group
  for (std::size_t c = 0; c < n; ++c) {
    const auto front = static_cast<std::uint32_t>(2 * c), back = front + 1;
    if (cs[c].closed || cs[c].voxels.empty() || (partner[front] == kNone && partner[back] == kNone)) {
      out.push_back(std::move(cs[c]));
      continue;
    }
    const std::uint32_t g = group[c];
    if (started[g]) continue;
    if (closed_at[g] != kNone) {
      walks.push_back({partner[closed_at[g]], true});
    } else if (partner[front] == kNone) {
      walks.push_back({front, false});
    } else if (partner[back] == kNone) {
      walks.push_back({back, false});
    } else {
      continue;  // inside an open joined contour, walked from one of its two end pieces
    }
    started[g] = 1;
  }
  const std::size_t kept = out.size();
  out.resize(kept + walks.size());
  forEachIndex(
      walks.size(), threaded, [&](std::size_t k) { out[kept + k] = walk(walks[k].start, walks[k].closed); }, kChainGrain);
  cs.swap(out);
  sortContours(&cs);
}

// The chains of a walk, as voxel positions, one chain after another.
struct Chains {
  std::vector<std::uint32_t> voxels;
  std::vector<std::uint32_t> begin{0};  // chain c is voxels[begin[c], begin[c + 1])
  std::vector<std::uint8_t> closed;

  [[nodiscard]] std::size_t size() const { return closed.size(); }
};

// Walks the reduced graph of the sorted voxels into chains: from every end point and junction along
// each edge not walked yet, then around the cycles left over. Removed voxels are no part of it.
Chains chainVoxels(const Graph& g) {
  const std::size_t n = g.degree.size();
  const bool any_removed = !g.removed.empty();
  std::vector<std::uint32_t> used(n, 0);  // per voxel, bit k: the edge in adjacency slot k was walked
  std::vector<std::uint8_t> visited(n, 0);
  const auto markEdge = [&](std::size_t a, int slot, std::size_t b) {
    used[a] |= 1U << slot;
    used[b] |= 1U << g.slotOf(b, static_cast<std::int32_t>(a));
  };
  // The slot a walk leaves a degree-2 voxel by: the edge not walked yet; -1 when both were.
  const auto exitSlot = [&](std::size_t v) {
    return (used[v] & 1U) == 0 ? 0 : ((used[v] & 2U) == 0 ? 1 : -1);
  };
  Chains out;
  out.voxels.reserve(n + n / 8);
  const auto finish = [&](bool closed) {
    out.begin.push_back(static_cast<std::uint32_t>(out.voxels.size()));
    out.closed.push_back(closed ? 1 : 0);
  };

  // Open chains: from every end point and junction, along each edge not walked yet.
  for (std::size_t s = 0; s < n; ++s) {
    if (g.degree[s] == 2 || (any_removed && g.removed[s])) continue;
    visited[s] = 1;
    if (g.degree[s] == 0) {
      out.voxels.push_back(static_cast<std::uint32_t>(s));
      finish(false);
      continue;
    }
    for (int k = 0; k < g.degree[s]; ++k) {
      if ((used[s] >> k & 1U) != 0) continue;
      const std::size_t start = out.voxels.size();
      out.voxels.push_back(static_cast<std::uint32_t>(s));
      auto cur = g.at(s, k);
      markEdge(s, k, cur);
      for (;;) {
        out.voxels.push_back(static_cast<std::uint32_t>(cur));
        visited[cur] = 1;
        if (g.degree[cur] != 2) break;
        const int slot = exitSlot(cur);
        if (slot < 0) break;
        const auto next = g.at(cur, slot);
        markEdge(cur, slot, next);
        cur = next;
      }
      const bool loop = out.voxels.size() - start > 2 && out.voxels[start] == out.voxels.back();
      if (loop) out.voxels.pop_back();
      finish(loop);
    }
  }
  // What is left has degree 2 everywhere: cycles. Each starts at its smallest voxel (the first
  // found in sorted order) toward its smaller neighbour.
  for (std::size_t s = 0; s < n; ++s) {
    if (visited[s] || (any_removed && g.removed[s])) continue;
    out.voxels.push_back(static_cast<std::uint32_t>(s));
    visited[s] = 1;
    const int first = g.at(s, 0) < g.at(s, 1) ? 0 : 1;
    auto cur = g.at(s, first);
    markEdge(s, first, cur);
    while (cur != s) {
      out.voxels.push_back(static_cast<std::uint32_t>(cur));
      visited[cur] = 1;
      const int slot = exitSlot(cur);
      if (slot < 0) break;
      const auto next = g.at(cur, slot);
      markEdge(cur, slot, next);
      cur = next;
    }
    finish(true);
  }
  return out;
}

// The voxels of the spurs of the graph (none removed yet): the chains from an end point (degree 1) to
// a junction (degree 3 or more) shorter than max_spur_length_m, without the junction; empty when
// there are none. Each is walked from its end point only as far as it could still be a spur. Its
// length is summed in the direction chainVoxels would walk it, from the smaller of its two end
// voxels.
std::vector<std::uint8_t> findSpurs(const Graph& g, const std::vector<Index3>& voxels, double resolution_m,
                                    double max_spur_length_m, bool threaded) {
  const std::size_t n = g.degree.size();
  const double limit = max_spur_length_m * (1.0 - 1e-9);
  // The end points are walked in parallel: a spur's voxels (all but its junction) have degree 1 or 2,
  // so they lie on the chain of its end point alone, and no two walks write the same entry.
  std::vector<std::uint8_t> drop(n, 0);
  std::atomic<bool> any{false};
  forRanges(n, kGrain, threaded, [&](std::size_t begin, std::size_t end) {
    std::vector<std::uint32_t> path;
    bool found = false;
    for (std::size_t s = begin; s != end; ++s) {
      if (g.degree[s] != 1) continue;
      path.assign(1, static_cast<std::uint32_t>(s));
      std::size_t prev = s, cur = g.at(s, 0);
      // Every step is at least one voxel long: a chain of `steps` steps is at least that long.
      bool too_long = false;
      while (g.degree[cur] == 2) {
        path.push_back(static_cast<std::uint32_t>(cur));
        if (static_cast<double>(path.size() - 1) * resolution_m >= limit) {
          too_long = true;
          break;
        }
        const std::size_t next = g.at(cur, 0) == prev ? g.at(cur, 1) : g.at(cur, 0);
        prev = cur;
        cur = next;
      }
      if (too_long || g.degree[cur] < 3) continue;
      path.push_back(static_cast<std::uint32_t>(cur));
      double len = 0.0;
      const std::size_t m = path.size();
      const bool from_junction = cur < s;
      for (std::size_t k = 1; k < m; ++k) {
        const std::uint32_t a = from_junction ? path[m - k] : path[k - 1];
        const std::uint32_t b = from_junction ? path[m - 1 - k] : path[k];
        len += (voxels[b] - voxels[a]).cast<double>().norm();
      }
      if (len * resolution_m >= limit) continue;
      for (std::size_t k = 0; k + 1 < m; ++k) drop[path[k]] = 1;
      found = true;
    }
    if (found) any.store(true, std::memory_order_relaxed);
  });
  if (!any.load()) drop.clear();
  return drop;
}

// The chains as contours, with their lengths, in canonical form.
std::vector<Contour> contoursOf(const Chains& chains, const std::vector<Index3>& voxels,
                                const std::vector<Eigen::Vector3f>& normals, double resolution_m, bool threaded) {
  std::vector<Contour> out(chains.size());
  forEachIndex(
      chains.size(), threaded,
      [&](std::size_t c) {
        Contour& contour = out[c];
        contour.closed = chains.closed[c] != 0;
        const std::uint32_t b = chains.begin[c], e = chains.begin[c + 1];
        contour.voxels.reserve(e - b);
        contour.normals.reserve(e - b);
        for (std::uint32_t k = b; k < e; ++k) {
          contour.voxels.push_back(voxels[chains.voxels[k]]);
          contour.normals.push_back(normals[chains.voxels[k]]);
        }
        contour.length_m = contourLength(contour, resolution_m);
        canonicalize(&contour);
      },
      kChainGrain);
  return out;
}

}  // namespace

void validateContourParams(const ContourParams& params) {
  if (!std::isfinite(params.d_merge_m) || params.d_merge_m < 0.0) {
    throw ParameterError(
        "contours.d_merge_m must be a finite non-negative distance in metres, got " +
        std::to_string(params.d_merge_m));
  }
  if (!std::isfinite(params.min_contour_length_m) || params.min_contour_length_m < 0.0) {
    throw ParameterError(
        "contours.min_contour_length_m must be a finite non-negative length in metres, got " +
        std::to_string(params.min_contour_length_m));
  }
  if (!std::isfinite(params.max_spur_length_m) || params.max_spur_length_m < 0.0) {
    throw ParameterError(
        "contours.max_spur_length_m must be a finite non-negative length in metres, got " +
        std::to_string(params.max_spur_length_m));
  }
}

std::vector<Contour> extractContours(const VoxelSet& thinned, double resolution_m, const ContourParams& params,
                                     bool threaded) {
  validateContourParams(params);
  if (!std::isfinite(resolution_m) || !(resolution_m > 0.0)) {
    throw ParameterError("extractContours: resolution_m must be a finite positive number, got " +
                         std::to_string(resolution_m));
  }
  if (thinned.normals.size() != thinned.voxels.size()) {
    throw ParameterError("extractContours: thinned.normals must be aligned with thinned.voxels");
  }
  for (const Index3& v : thinned.voxels) {
    if (v.minCoeff() < kMinVoxelIndex || v.maxCoeff() > kMaxVoxelIndex) {
      throw ParameterError("extractContours: voxel (" + std::to_string(v.x()) + ", " + std::to_string(v.y()) +
                           ", " + std::to_string(v.z()) + ") lies outside OctoMap's key range [" +
                           std::to_string(kMinVoxelIndex) + ", " + std::to_string(kMaxVoxelIndex) + "]");
    }
  }

  // Everything below runs on the lexicographically sorted voxels, so the walk does not depend on
  // the order of the input.
  const std::size_t n = thinned.voxels.size();
  const std::vector<std::uint32_t> order = lexicographicOrder(thinned.voxels);
  std::vector<Index3> voxels(n);
  std::vector<Eigen::Vector3f> normals(n);
  std::vector<std::uint32_t> sorted_at(n);  // position of thinned.voxels[i] in `voxels`
  for (std::size_t i = 0; i < n; ++i) {
    voxels[i] = thinned.voxels[order[i]];
    normals[i] = thinned.normals[order[i]];
    sorted_at[order[i]] = static_cast<std::uint32_t>(i);
  }
  // Over the sorted voxels, built in the input's order: the thinned voxels come grouped by block.
  const NeighborIndex index(thinned.voxels, sorted_at, threaded);
  Graph graph = buildGraph(index, threaded);
  // The hit-or-miss thinning leaves short bars and forks at the ends of bands and at corners; as
  // branches they would split the rim at a false junction. They are removed (the junction voxel
  // stays) before the graph is chained.
  if (params.max_spur_length_m > 0.0) {
    std::vector<std::uint8_t> drop = findSpurs(graph, voxels, resolution_m, params.max_spur_length_m, threaded);
    if (!drop.empty()) removeFromGraph(index, std::move(drop), &graph);
  }
  const Chains chains = chainVoxels(graph);
  std::vector<Contour> contours = contoursOf(chains, voxels, normals, resolution_m, threaded);
  sortContours(&contours);
  if (params.d_merge_m > 0.0) mergeEnds(&contours, resolution_m, params.d_merge_m, threaded);

  std::vector<Contour> kept;
  // Lengths are sums of lattice steps; the tolerance keeps a contour of exactly the minimum length.
  const double min_len = params.min_contour_length_m * (1.0 - 1e-9);
  for (Contour& c : contours) {
    if (c.length_m >= min_len) kept.push_back(std::move(c));
  }
  return kept;
}

}  // namespace surfront
