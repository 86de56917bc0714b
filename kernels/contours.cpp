#include "contours.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <string>

#include <tbb/blocked_range.h>
#include <tsl/robin_map.h>

#include "../engine/error.h"
#include "../engine/parallel.h"
#include "neighbor_index.h"

namespace surfront {

namespace {

constexpr std::size_t kGrain = 512;
// Elements behind a contour end that give its outward direction: the digital staircase of a
// diagonal rim averages out over three steps.
constexpr int kEndTangentElements = 3;
// A contour may be closed on its own two ends only when it is this many merge distances long, so
// that a short hook whose ends happen to be close stays open.
constexpr double kSelfCloseLengthFactor = 4.0;

bool lexLess(const Index3& a, const Index3& b) {
  return std::lexicographical_compare(a.data(), a.data() + 3, b.data(), b.data() + 3);
}

// Three-way comparison of contours: their voxel sequences lexicographically, then open before closed.
int compareContours(const Contour& a, const Contour& b) {
  const std::size_t n = std::min(a.voxels.size(), b.voxels.size());
  for (std::size_t i = 0; i < n; ++i) {
    const Index3& u = a.voxels[i];
    const Index3& v = b.voxels[i];
    for (int k = 0; k < 3; ++k)
      if (u[k] != v[k]) return u[k] < v[k] ? -1 : 1;
  }
  if (a.voxels.size() != b.voxels.size()) return a.voxels.size() < b.voxels.size() ? -1 : 1;
  return static_cast<int>(a.closed) - static_cast<int>(b.closed);
}

template <class Body>
void forEachIndex(std::size_t n, const Body& body, std::size_t grain = kGrain) {
  parallelFor(tbb::blocked_range<std::size_t>(0, n, grain),
              [&](const tbb::blocked_range<std::size_t>& r) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) body(i);
              });
}

// Chains per task when chains become contours: each costs two allocations and a pass over its voxels.
constexpr std::size_t kChainGrain = 64;

// Sorts contours by compareContours, stably, and `ids` (empty, or one entry per contour) with them. The
// first voxels decide nearly always; only runs with equal first voxels compare whole contours.
void sortContours(std::vector<Contour>* contours, std::vector<std::array<std::uint32_t, 2>>* ids) {
  std::vector<Contour>& cs = *contours;
  struct Key {
    Index3 first;
    std::uint32_t index;
  };
  std::vector<Key> keys(cs.size());
  for (std::size_t c = 0; c < cs.size(); ++c)
    keys[c] = {cs[c].voxels.empty() ? Index3::Zero() : cs[c].voxels.front(), static_cast<std::uint32_t>(c)};
  std::sort(keys.begin(), keys.end(), [&](const Key& a, const Key& b) {
    if (lexLess(a.first, b.first)) return true;
    if (lexLess(b.first, a.first)) return false;
    const int c = compareContours(cs[a.index], cs[b.index]);
    return c != 0 ? c < 0 : a.index < b.index;
  });
  std::vector<Contour> sorted(cs.size());
  for (std::size_t k = 0; k < keys.size(); ++k) sorted[k] = std::move(cs[keys[k].index]);
  cs.swap(sorted);
  if (ids->empty()) return;
  std::vector<std::array<std::uint32_t, 2>> sorted_ids(ids->size());
  for (std::size_t k = 0; k < keys.size(); ++k) sorted_ids[k] = (*ids)[keys[k].index];
  ids->swap(sorted_ids);
}

// Positions of `voxels` in lexicographic order. The coordinates, offset from their minimum, are packed
// into one 63-bit key when their span allows (a map's always does), so the sort compares integers.
std::vector<std::uint32_t> lexicographicOrder(const std::vector<Index3>& voxels) {
  const std::size_t n = voxels.size();
  std::vector<std::uint32_t> order(n);
  if (n == 0) return order;
  Index3 lo = voxels[0], hi = voxels[0];
  for (const Index3& v : voxels) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  constexpr std::int64_t kSpan = std::int64_t{1} << 21;
  bool packable = true;
  for (int a = 0; a < 3; ++a) packable &= static_cast<std::int64_t>(hi[a]) - lo[a] < kSpan;
  if (!packable) {
    std::iota(order.begin(), order.end(), 0u);
    std::sort(order.begin(), order.end(),
              [&](std::uint32_t a, std::uint32_t b) { return lexLess(voxels[a], voxels[b]); });
    return order;
  }
  struct Key {
    std::uint64_t key;
    std::uint32_t index;
  };
  std::vector<Key> keys(n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto u = [&](int a) {
      return static_cast<std::uint64_t>(static_cast<std::int64_t>(voxels[i][a]) - lo[a]);
    };
    keys[i] = {u(0) << 42 | u(1) << 21 | u(2), static_cast<std::uint32_t>(i)};
  }
  std::sort(keys.begin(), keys.end(), [](const Key& a, const Key& b) { return a.key < b.key; });
  for (std::size_t i = 0; i < n; ++i) order[i] = keys[i].index;
  return order;
}

int squaredNorm(const Index3& d) { return d.squaredNorm(); }

double contourLength(const Contour& c, double resolution_m) {
  double len = 0.0;
  for (std::size_t i = 1; i < c.voxels.size(); ++i)
    len += (c.voxels[i] - c.voxels[i - 1]).cast<double>().norm();
  if (c.closed && c.voxels.size() > 1)
    len += (c.voxels.front() - c.voxels.back()).cast<double>().norm();
  return len * resolution_m;
}

void reverseContour(Contour* c) {
  std::reverse(c->voxels.begin(), c->voxels.end());
  std::reverse(c->normals.begin(), c->normals.end());
}

// Puts a contour in the canonical form the header describes; true when an open contour was reversed.
bool canonicalize(Contour* c) {
  if (c->voxels.size() < 2) return false;
  if (!c->closed) {
    if (!lexLess(c->voxels.back(), c->voxels.front())) return false;
    reverseContour(c);
    return true;
  }
  const auto first =
      std::min_element(c->voxels.begin(), c->voxels.end(), lexLess) - c->voxels.begin();
  std::rotate(c->voxels.begin(), c->voxels.begin() + first, c->voxels.end());
  std::rotate(c->normals.begin(), c->normals.begin() + first, c->normals.end());
  if (lexLess(c->voxels.back(), c->voxels[1])) {
    std::reverse(c->voxels.begin() + 1, c->voxels.end());
    std::reverse(c->normals.begin() + 1, c->normals.end());
  }
  return false;
}

// The reduced voxel graph: per voxel (in lexicographic order), its neighbours in kNeighborOffsets
// order, without the edges a path of two strictly shorter edges replaces. Removing such edges keeps
// connectivity (by induction on edge length, face edges are never removed) and turns the triangles
// that 26-connectivity makes at every staircase step into plain paths.
struct Graph {
  std::vector<std::array<std::int32_t, 26>> adj;
  std::vector<std::uint8_t> degree;
  std::vector<std::uint8_t> removed;  // empty, or per voxel: taken out of the graph (degree 0, no edges)

  [[nodiscard]] int slotOf(std::size_t a, std::int32_t b) const {
    for (int k = 0; k < degree[a]; ++k)
      if (adj[a][k] == b) return k;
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
    if ((present & kReplacement.mask[k]) == 0) g->adj[a][degree++] = at[k];
  }
  g->degree[a] = static_cast<std::uint8_t>(degree);
}

Graph buildGraph(const NeighborIndex& index) {
  const std::size_t n = index.size();
  Graph g;
  g.adj.resize(n);
  g.degree.assign(n, 0);
  forEachIndex(n, [&](std::size_t a) { fillGraphRow(index, a, &g); });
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

// How straight end f continues end e: the cosine between e's outward direction and the reverse of
// f's, as the exact fraction num / sqrt(den) over e's length (den 1, num 0 when either is a single
// voxel), so that equal alignments compare equal whatever the vectors' lengths.
struct Alignment {
  std::int64_t num = 0, den = 1;
};

Alignment alignmentOf(const End& e, const End& f) {
  Alignment a;
  const std::int64_t len2 = f.outward.squaredNorm();
  if (len2 == 0 || e.outward.squaredNorm() == 0) return a;
  a.num = -static_cast<std::int64_t>(e.outward.dot(f.outward));
  a.den = len2;
  return a;
}

// a > b, exactly.
bool straighter(const Alignment& a, const Alignment& b) {
  const int sa = (a.num > 0) - (a.num < 0), sb = (b.num > 0) - (b.num < 0);
  if (sa != sb) return sa > sb;
  const std::int64_t l = a.num * a.num * b.den, r = b.num * b.num * a.den;
  return sa >= 0 ? l > r : l < r;
}

// Contour merging. An end keeps its tip voxel through every round (merging joins two contours at
// two of their ends; the others stay where they were), and ends only ever leave the pool. So an end
// that has no candidate within reach never gets one: it is set aside for the rounds after. Ends are
// named by a persistent id, 2 c + side in the contour order before the first round.
class EndMerger {
 public:
  EndMerger(std::size_t contours, double resolution_m, double d_merge_m)
      : resolution_m_(resolution_m),
        d_merge_m_(d_merge_m),
        reach_vox_(d_merge_m / resolution_m),
        // Lattice distances are square roots of integers: comparing squared voxel distances is
        // exact, with a small tolerance so that a d_merge that is a whole number of voxels includes
        // that distance.
        reach2_(reach_vox_ * reach_vox_ * (1.0 + 1e-9)),
        // Cells the size of the reach: 27 of them hold every end within reach. They are searched in
        // order of their smallest possible distance, and skipped when that exceeds the best so far.
        cell_(std::max(1, static_cast<int>(std::ceil(reach_vox_)))),
        ids_(contours),
        isolated_(2 * contours, 0) {
    for (std::size_t c = 0; c < contours; ++c)
      ids_[c] = {static_cast<std::uint32_t>(2 * c), static_cast<std::uint32_t>(2 * c + 1)};
    const int span = static_cast<int>(std::ceil(reach_vox_ / cell_)) + 1;
    const auto gap = [this](int d) { return d == 0 ? 0 : (std::abs(d) - 1) * cell_ + 1; };
    for (int dz = -span; dz <= span; ++dz)
      for (int dy = -span; dy <= span; ++dy)
        for (int dx = -span; dx <= span; ++dx) {
          const int l2 = gap(dx) * gap(dx) + gap(dy) * gap(dy) + gap(dz) * gap(dz);
          if (l2 <= reach2_) offsets_.push_back({Index3(dx, dy, dz), l2});
        }
    std::stable_sort(offsets_.begin(), offsets_.end(),
                     [](const Offset& a, const Offset& b) { return a.lower2 < b.lower2; });
  }

  // Persistent ids of contour c's front and back.
  std::vector<std::array<std::uint32_t, 2>>& ids() { return ids_; }

  // One merging round; returns false when nothing was merged.
  bool round(std::vector<Contour>* contours);

 private:
  struct Offset {
    Index3 d;
    int lower2;  // smallest squared distance between voxels of two cells this far apart
  };

  [[nodiscard]] Index3 cellOf(const Index3& v) const {
    return Index3(floorDiv(v.x()), floorDiv(v.y()), floorDiv(v.z()));
  }
  [[nodiscard]] int floorDiv(int a) const { return a >= 0 ? a / cell_ : -((-a + cell_ - 1) / cell_); }

  double resolution_m_, d_merge_m_, reach_vox_, reach2_;
  int cell_;
  std::vector<Offset> offsets_;
  std::vector<std::array<std::uint32_t, 2>> ids_;
  std::vector<std::uint8_t> isolated_;  // by persistent id
};

bool EndMerger::round(std::vector<Contour>* contours) {
  std::vector<Contour>& cs = *contours;
  std::vector<End> ends(2 * cs.size());
  std::vector<std::uint32_t> end_ids;  // the open ends still in the pool
  for (std::size_t c = 0; c < cs.size(); ++c) {
    if (cs[c].closed || cs[c].voxels.empty()) continue;
    for (int side = 0; side < 2; ++side) {
      const auto e = static_cast<std::uint32_t>(2 * c + side);
      ends[e] = endOf(cs[c], side == 1);
      if (!isolated_[ids_[c][side]]) end_ids.push_back(e);
    }
  }
  if (end_ids.empty()) return false;

  // The pool sorted by cell; the map gives each occupied cell's range.
  std::vector<std::pair<std::uint64_t, std::uint32_t>> by_cell(end_ids.size());
  for (std::size_t k = 0; k < end_ids.size(); ++k)
    by_cell[k] = {packVoxelIndex(cellOf(ends[end_ids[k]].voxel)), end_ids[k]};
  std::sort(by_cell.begin(), by_cell.end());
  tsl::robin_map<std::uint64_t, std::pair<std::uint32_t, std::uint32_t>, BlockKeyHash> cells;
  cells.reserve(by_cell.size());
  for (std::uint32_t k = 0; k < by_cell.size();) {
    std::uint32_t e = k;
    while (e < by_cell.size() && by_cell[e].first == by_cell[k].first) ++e;
    cells.emplace(by_cell[k].first, std::make_pair(k, e));
    k = e;
  }

  std::vector<std::int64_t> nearest(ends.size(), -1);
  forEachIndex(end_ids.size(), [&](std::size_t k) {
    const std::uint32_t e = end_ids[k];
    const std::size_t contour = e / 2;
    const bool may_close =
        cs[contour].length_m >= kSelfCloseLengthFactor * d_merge_m_ && cs[contour].voxels.size() > 2;
    const Index3& p = ends[e].voxel;
    const Index3 home = cellOf(p);
    // The best candidate by (distance, alignment, end id): a total order, so the result does not
    // depend on the order the cells are searched in.
    int best_d2 = std::numeric_limits<int>::max();
    Alignment best_align;
    std::int64_t best = -1;
    for (const Offset& off : offsets_) {
      if (off.lower2 > best_d2) break;
      const Index3 c = home + off.d;
      int l2 = 0;  // the exact smallest distance from p to the cell's voxels
      for (int a = 0; a < 3; ++a) {
        const int lo = c[a] * cell_, hi = lo + cell_ - 1;
        const int g = p[a] < lo ? lo - p[a] : (p[a] > hi ? p[a] - hi : 0);
        l2 += g * g;
      }
      if (l2 > best_d2 || l2 > reach2_) continue;
      const auto it = cells.find(packVoxelIndex(c));
      if (it == cells.end()) continue;
      for (std::uint32_t q = it->second.first; q < it->second.second; ++q) {
        const std::uint32_t f = by_cell[q].second;
        if (f == e || (f / 2 == contour && !may_close)) continue;
        const int d2 = squaredNorm(ends[f].voxel - p);
        if (d2 > reach2_ || d2 > best_d2) continue;
        const Alignment align = alignmentOf(ends[e], ends[f]);
        if (d2 < best_d2 || straighter(align, best_align) || (!straighter(best_align, align) && f < best)) {
          best_d2 = d2;
          best_align = align;
          best = f;
        }
      }
    }
    nearest[e] = best;
    // Nothing within reach, the contour's own other end included: nothing ever will be (that end
    // is only replaced by an end of a contour it merges with, which was a candidate already).
    if (best < 0) isolated_[ids_[contour][e % 2]] = 1;
  });

  std::vector<std::uint8_t> touched(cs.size(), 0);
  std::vector<std::int64_t> partner_of(cs.size(), -1);
  std::vector<std::pair<std::uint32_t, std::uint32_t>> pair_of(cs.size());
  bool merged = false;
  for (std::uint32_t e : end_ids) {
    const std::int64_t f = nearest[e];
    if (f < 0 || static_cast<std::int64_t>(e) >= f || nearest[static_cast<std::size_t>(f)] != e)
      continue;
    const std::size_t a = e / 2, b = static_cast<std::size_t>(f) / 2;
    if (touched[a] || touched[b]) continue;
    touched[a] = touched[b] = 1;
    partner_of[a] = static_cast<std::int64_t>(b);
    pair_of[a] = {e, static_cast<std::uint32_t>(f)};
    merged = true;
  }
  if (!merged) return false;

  std::vector<Contour> out;
  std::vector<std::array<std::uint32_t, 2>> out_ids;
  out.reserve(cs.size());
  out_ids.reserve(cs.size());
  for (std::size_t c = 0; c < cs.size(); ++c) {
    if (!touched[c]) {
      out.push_back(std::move(cs[c]));
      out_ids.push_back(ids_[c]);
      continue;
    }
    if (partner_of[c] < 0) continue;  // absorbed by its partner, which has the smaller index
    const auto [e, f] = pair_of[c];
    const std::size_t b = static_cast<std::size_t>(partner_of[c]);
    if (b == c) {
      cs[c].closed = true;
      cs[c].length_m = contourLength(cs[c], resolution_m_);
      out.push_back(std::move(cs[c]));
      out_ids.push_back(ids_[c]);
      continue;
    }
    Contour joined = std::move(cs[c]);
    if (e % 2 == 0) reverseContour(&joined);  // the joining end goes last
    Contour tail = std::move(cs[b]);
    if (f % 2 == 1) reverseContour(&tail);  // the joining end goes first
    const std::size_t skip = joined.voxels.back() == tail.voxels.front() ? 1 : 0;
    joined.voxels.insert(joined.voxels.end(), tail.voxels.begin() + skip, tail.voxels.end());
    joined.normals.insert(joined.normals.end(), tail.normals.begin() + skip, tail.normals.end());
    joined.length_m = contourLength(joined, resolution_m_);
    out.push_back(std::move(joined));
    out_ids.push_back({ids_[c][e % 2 == 0 ? 1 : 0], ids_[b][f % 2 == 1 ? 0 : 1]});
  }
  cs.swap(out);
  ids_.swap(out_ids);
  return true;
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
      auto cur = static_cast<std::size_t>(g.adj[s][k]);
      markEdge(s, k, cur);
      for (;;) {
        out.voxels.push_back(static_cast<std::uint32_t>(cur));
        visited[cur] = 1;
        if (g.degree[cur] != 2) break;
        const int slot = exitSlot(cur);
        if (slot < 0) break;
        const auto next = static_cast<std::size_t>(g.adj[cur][slot]);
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
    const int first = g.adj[s][0] < g.adj[s][1] ? 0 : 1;
    auto cur = static_cast<std::size_t>(g.adj[s][first]);
    markEdge(s, first, cur);
    while (cur != s) {
      out.voxels.push_back(static_cast<std::uint32_t>(cur));
      visited[cur] = 1;
      const int slot = exitSlot(cur);
      if (slot < 0) break;
      const auto next = static_cast<std::size_t>(g.adj[cur][slot]);
      markEdge(cur, slot, next);
      cur = next;
    }
    finish(true);
  }
  return out;
}

// Length of open chain c, exactly as contourLength gives it for the chain's contour.
double chainLength(const Chains& chains, std::size_t c, const std::vector<Index3>& voxels,
                   double resolution_m) {
  double len = 0.0;
  for (std::uint32_t k = chains.begin[c] + 1; k < chains.begin[c + 1]; ++k)
    len += (voxels[chains.voxels[k]] - voxels[chains.voxels[k - 1]]).cast<double>().norm();
  return len * resolution_m;
}

// The chains as contours, with their lengths, in canonical form.
std::vector<Contour> contoursOf(const Chains& chains, const std::vector<Index3>& voxels,
                                const std::vector<Eigen::Vector3f>& normals, double resolution_m) {
  std::vector<Contour> out(chains.size());
  forEachIndex(
      chains.size(),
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

std::vector<Contour> extractContours(const VoxelSet& thinned, double resolution_m,
                                     const ContourParams& params) {
  validateContourParams(params);
  if (!std::isfinite(resolution_m) || !(resolution_m > 0.0)) {
    throw ParameterError("extractContours: resolution_m must be a finite positive number, got " +
                         std::to_string(resolution_m));
  }
  if (thinned.normals.size() != thinned.voxels.size()) {
    throw ParameterError("extractContours: thinned.normals must be aligned with thinned.voxels");
  }

  // Everything below runs on the lexicographically sorted voxels, so the walk does not depend on
  // the order of the input.
  const std::size_t n = thinned.voxels.size();
  const std::vector<std::uint32_t> order = lexicographicOrder(thinned.voxels);
  std::vector<Index3> voxels(n);
  std::vector<Eigen::Vector3f> normals(n);
  for (std::size_t i = 0; i < n; ++i) {
    voxels[i] = thinned.voxels[order[i]];
    normals[i] = thinned.normals[order[i]];
  }
  const NeighborIndex index(voxels);
  Graph graph = buildGraph(index);
  Chains chains = chainVoxels(graph);
  // The hit-or-miss thinning leaves short bars and forks at the ends of bands and at corners; as
  // branches they would split the rim at a false junction. They are removed (the junction voxel
  // stays) and the rest chained again.
  if (params.max_spur_length_m > 0.0) {
    std::vector<std::uint8_t> drop(n, 0);
    bool any = false;
    for (std::size_t c = 0; c < chains.size(); ++c) {
      if (chains.closed[c]) continue;
      const std::uint32_t b = chains.begin[c], e = chains.begin[c + 1];
      const int d_front = graph.degree[chains.voxels[b]], d_back = graph.degree[chains.voxels[e - 1]];
      // A spur: one end is a free end point, the other a junction.
      if (!((d_front == 1 && d_back >= 3) || (d_front >= 3 && d_back == 1))) continue;
      if (chainLength(chains, c, voxels, resolution_m) >= params.max_spur_length_m * (1.0 - 1e-9))
        continue;
      const bool junction_front = d_front >= 3;
      for (std::uint32_t k = junction_front ? b + 1 : b; k < (junction_front ? e : e - 1); ++k)
        drop[chains.voxels[k]] = 1;
      any = true;
    }
    if (any) {
      removeFromGraph(index, std::move(drop), &graph);
      chains = chainVoxels(graph);
    }
  }
  std::vector<Contour> contours = contoursOf(chains, voxels, normals, resolution_m);
  std::vector<std::array<std::uint32_t, 2>> no_ids;
  sortContours(&contours, &no_ids);
  if (params.d_merge_m > 0.0) {
    EndMerger merger(contours.size(), resolution_m, params.d_merge_m);
    std::vector<std::array<std::uint32_t, 2>>& ids = merger.ids();
    while (merger.round(&contours)) {
      for (std::size_t c = 0; c < contours.size(); ++c)
        if (canonicalize(&contours[c])) std::swap(ids[c][0], ids[c][1]);
      sortContours(&contours, &ids);
    }
  }

  std::vector<Contour> kept;
  // Lengths are sums of lattice steps; the tolerance keeps a contour of exactly the minimum length.
  const double min_len = params.min_contour_length_m * (1.0 - 1e-9);
  for (Contour& c : contours) {
    if (c.length_m >= min_len) kept.push_back(std::move(c));
  }
  return kept;
}

}  // namespace surfront
