#include "contours.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <string>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tsl/robin_map.h>

#include "../engine/error.h"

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

bool contourLess(const Contour& a, const Contour& b) {
  if (std::lexicographical_compare(a.voxels.begin(), a.voxels.end(), b.voxels.begin(),
                                   b.voxels.end(), lexLess))
    return true;
  if (std::lexicographical_compare(b.voxels.begin(), b.voxels.end(), a.voxels.begin(),
                                   a.voxels.end(), lexLess))
    return false;
  return a.closed < b.closed;
}

template <class Body>
void parallelFor(std::size_t n, const Body& body) {
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kGrain),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      for (std::size_t i = r.begin(); i != r.end(); ++i) body(i);
                    });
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

// Puts a contour in the canonical form the header describes.
void canonicalize(Contour* c) {
  if (c->voxels.size() < 2) return;
  if (!c->closed) {
    if (lexLess(c->voxels.back(), c->voxels.front())) reverseContour(c);
    return;
  }
  const auto first =
      std::min_element(c->voxels.begin(), c->voxels.end(), lexLess) - c->voxels.begin();
  std::rotate(c->voxels.begin(), c->voxels.begin() + first, c->voxels.end());
  std::rotate(c->normals.begin(), c->normals.begin() + first, c->normals.end());
  if (lexLess(c->voxels.back(), c->voxels[1])) {
    std::reverse(c->voxels.begin() + 1, c->voxels.end());
    std::reverse(c->normals.begin() + 1, c->normals.end());
  }
}

// The reduced voxel graph: per voxel (in lexicographic order), its neighbours in kNeighborOffsets
// order, without the edges a path of two strictly shorter edges replaces. Removing such edges keeps
// connectivity (by induction on edge length, face edges are never removed) and turns the triangles
// that 26-connectivity makes at every staircase step into plain paths.
struct Graph {
  std::vector<std::array<std::int32_t, 26>> adj;
  std::vector<std::uint8_t> degree;

  [[nodiscard]] int slotOf(std::size_t a, std::int32_t b) const {
    for (int k = 0; k < degree[a]; ++k)
      if (adj[a][k] == b) return k;
    return -1;
  }
};

Graph buildGraph(const std::vector<Index3>& voxels) {
  const std::size_t n = voxels.size();
  const VoxelIndexMap index(voxels);
  Graph g;
  g.adj.resize(n);
  g.degree.assign(n, 0);
  parallelFor(n, [&](std::size_t a) {
    std::array<std::int32_t, 26> raw_index;
    std::array<Index3, 26> raw_offset;
    int raw = 0;
    for (const auto& o : kNeighborOffsets) {
      const Index3 d(o[0], o[1], o[2]);
      const std::int64_t j = index.find(voxels[a] + d);
      if (j < 0) continue;
      raw_index[raw] = static_cast<std::int32_t>(j);
      raw_offset[raw] = d;
      ++raw;
    }
    for (int b = 0; b < raw; ++b) {
      const int dab = squaredNorm(raw_offset[b]);
      bool replaced = false;
      for (int c = 0; c < raw && !replaced; ++c) {
        replaced = c != b && squaredNorm(raw_offset[c]) < dab &&
                   squaredNorm(raw_offset[c] - raw_offset[b]) < dab;
      }
      if (!replaced) g.adj[a][g.degree[a]++] = raw_index[b];
    }
  });
  return g;
}

// End e of the contour list: contour e / 2, its front when e is even, its back when odd.
struct End {
  Index3 voxel;
  Eigen::Vector3d outward = Eigen::Vector3d::Zero();  // unit, or zero for a single voxel
};

End endOf(const Contour& c, bool back) {
  End e;
  const int n = static_cast<int>(c.voxels.size());
  const int k = std::min(kEndTangentElements, n - 1);
  const Index3& tip = back ? c.voxels[n - 1] : c.voxels[0];
  const Index3& inner = back ? c.voxels[n - 1 - k] : c.voxels[k];
  e.voxel = tip;
  const Eigen::Vector3d d = (tip - inner).cast<double>();
  if (d.squaredNorm() > 0.0) e.outward = d.normalized();
  return e;
}

// One merging round; returns false when nothing was merged.
bool mergeRound(std::vector<Contour>* contours, double resolution_m, double d_merge_m) {
  std::vector<Contour>& cs = *contours;
  const double reach_vox = d_merge_m / resolution_m;
  // Lattice distances are square roots of integers: comparing squared voxel distances is exact,
  // with a small tolerance so that a d_merge that is a whole number of voxels includes that
  // distance.
  const double reach2 = reach_vox * reach_vox * (1.0 + 1e-9);
  const int cell = std::max(1, static_cast<int>(std::ceil(reach_vox)));
  const auto cellOf = [cell](const Index3& v) {
    return Index3(static_cast<int>(std::floor(static_cast<double>(v.x()) / cell)),
                  static_cast<int>(std::floor(static_cast<double>(v.y()) / cell)),
                  static_cast<int>(std::floor(static_cast<double>(v.z()) / cell)));
  };

  std::vector<End> ends(2 * cs.size());
  std::vector<std::uint32_t> end_ids;
  for (std::size_t c = 0; c < cs.size(); ++c) {
    if (cs[c].closed || cs[c].voxels.empty()) continue;
    ends[2 * c] = endOf(cs[c], false);
    ends[2 * c + 1] = endOf(cs[c], true);
    end_ids.push_back(static_cast<std::uint32_t>(2 * c));
    end_ids.push_back(static_cast<std::uint32_t>(2 * c + 1));
  }
  if (end_ids.empty()) return false;
  tsl::robin_map<std::uint64_t, std::vector<std::uint32_t>, BlockKeyHash> grid;
  for (std::uint32_t e : end_ids) grid[packVoxelIndex(cellOf(ends[e].voxel))].push_back(e);

  std::vector<std::int64_t> nearest(ends.size(), -1);
  parallelFor(end_ids.size(), [&](std::size_t k) {
    const std::uint32_t e = end_ids[k];
    const std::size_t contour = e / 2;
    const bool may_close =
        cs[contour].length_m >= kSelfCloseLengthFactor * d_merge_m && cs[contour].voxels.size() > 2;
    const Index3 home = cellOf(ends[e].voxel);
    int best_d2 = std::numeric_limits<int>::max();
    double best_align = -2.0;
    std::int64_t best = -1;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          auto it = grid.find(packVoxelIndex(home + Index3(dx, dy, dz)));
          if (it == grid.end()) continue;
          for (std::uint32_t f : it->second) {
            if (f == e) continue;
            if (f / 2 == contour && !may_close) continue;
            const int d2 = squaredNorm(ends[f].voxel - ends[e].voxel);
            if (d2 > reach2) continue;
            // Outward directions of a straight continuation are opposite.
            const double align = -ends[e].outward.dot(ends[f].outward);
            if (d2 < best_d2 || (d2 == best_d2 && (align > best_align + 1e-12 ||
                                                   (align > best_align - 1e-12 && f < best)))) {
              best_d2 = d2;
              best_align = align;
              best = f;
            }
          }
        }
    nearest[e] = best;
  });

  std::vector<std::uint8_t> touched(cs.size(), 0);
  std::vector<Contour> out;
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

  for (std::size_t c = 0; c < cs.size(); ++c) {
    if (!touched[c]) {
      out.push_back(std::move(cs[c]));
      continue;
    }
    if (partner_of[c] < 0) continue;  // absorbed by its partner, which has the smaller index
    const auto [e, f] = pair_of[c];
    const std::size_t b = static_cast<std::size_t>(partner_of[c]);
    if (b == c) {
      cs[c].closed = true;
      cs[c].length_m = contourLength(cs[c], resolution_m);
      out.push_back(std::move(cs[c]));
      continue;
    }
    Contour joined = std::move(cs[c]);
    if (e % 2 == 0) reverseContour(&joined);  // the joining end goes last
    Contour tail = std::move(cs[b]);
    if (f % 2 == 1) reverseContour(&tail);  // the joining end goes first
    const std::size_t skip = joined.voxels.back() == tail.voxels.front() ? 1 : 0;
    joined.voxels.insert(joined.voxels.end(), tail.voxels.begin() + skip, tail.voxels.end());
    joined.normals.insert(joined.normals.end(), tail.normals.begin() + skip, tail.normals.end());
    joined.length_m = contourLength(joined, resolution_m);
    out.push_back(std::move(joined));
  }
  cs.swap(out);
  return true;
}

// A chain of the walk, with what its end voxels are in the graph.
struct Chain {
  Contour contour;
  bool spur = false;            // one end is a free end point, the other a junction
  bool junction_front = false;  // the front voxel is a junction
};

// Walks the reduced graph of `voxels` (sorted) into chains: from every end point and junction along
// each edge not walked yet, then around the cycles left over.
std::vector<Chain> chainVoxels(const std::vector<Index3>& voxels,
                               const std::vector<Eigen::Vector3f>& normals, double resolution_m) {
  const std::size_t n = voxels.size();
  const Graph g = buildGraph(voxels);

  std::vector<std::array<std::uint8_t, 26>> used(n);
  for (auto& u : used) u.fill(0);
  std::vector<std::uint8_t> visited(n, 0);
  const auto markEdge = [&](std::size_t a, std::size_t b) {
    used[a][g.slotOf(a, static_cast<std::int32_t>(b))] = 1;
    used[b][g.slotOf(b, static_cast<std::int32_t>(a))] = 1;
  };
  const auto emit = [&](const std::vector<std::size_t>& chain, bool closed,
                        std::vector<Chain>* out) {
    Contour c;
    c.closed = closed;
    for (std::size_t i : chain) {
      c.voxels.push_back(voxels[i]);
      c.normals.push_back(normals[i]);
    }
    c.length_m = contourLength(c, resolution_m);
    const int d_front = g.degree[chain.front()], d_back = g.degree[chain.back()];
    Chain ch;
    ch.spur = !closed && ((d_front == 1 && d_back >= 3) || (d_front >= 3 && d_back == 1));
    ch.junction_front = d_front >= 3;
    ch.contour = std::move(c);
    out->push_back(std::move(ch));
  };

  std::vector<Chain> contours;
  // Open chains: from every end point and junction, along each edge not walked yet.
  for (std::size_t s = 0; s < n; ++s) {
    if (g.degree[s] == 2) continue;
    visited[s] = 1;
    if (g.degree[s] == 0) {
      emit({s}, false, &contours);
      continue;
    }
    for (int k = 0; k < g.degree[s]; ++k) {
      if (used[s][k]) continue;
      std::vector<std::size_t> chain{s};
      std::size_t prev = s, cur = static_cast<std::size_t>(g.adj[s][k]);
      markEdge(prev, cur);
      for (;;) {
        chain.push_back(cur);
        visited[cur] = 1;
        if (g.degree[cur] != 2) break;
        const int slot = used[cur][0] ? 1 : 0;
        if (used[cur][slot]) break;
        prev = cur;
        cur = static_cast<std::size_t>(g.adj[prev][slot]);
        markEdge(prev, cur);
      }
      const bool loop = chain.size() > 2 && chain.front() == chain.back();
      if (loop) chain.pop_back();
      emit(chain, loop, &contours);
    }
  }
  // What is left has degree 2 everywhere: cycles. Each starts at its smallest voxel (the first
  // found in sorted order) toward its smaller neighbour.
  for (std::size_t s = 0; s < n; ++s) {
    if (visited[s]) continue;
    std::vector<std::size_t> chain{s};
    visited[s] = 1;
    std::size_t prev = s;
    std::size_t cur = static_cast<std::size_t>(std::min(g.adj[s][0], g.adj[s][1]));
    markEdge(prev, cur);
    while (cur != s) {
      chain.push_back(cur);
      visited[cur] = 1;
      const int slot = used[cur][0] ? 1 : 0;
      if (used[cur][slot]) break;
      prev = cur;
      cur = static_cast<std::size_t>(g.adj[prev][slot]);
      markEdge(prev, cur);
    }
    emit(chain, true, &contours);
  }

  return contours;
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
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) {
    return lexLess(thinned.voxels[a], thinned.voxels[b]);
  });
  std::vector<Index3> voxels(n);
  std::vector<Eigen::Vector3f> normals(n);
  for (std::size_t i = 0; i < n; ++i) {
    voxels[i] = thinned.voxels[order[i]];
    normals[i] = thinned.normals[order[i]];
  }
  std::vector<Chain> chains = chainVoxels(voxels, normals, resolution_m);
  // The hit-or-miss thinning leaves short bars and forks at the ends of bands and at corners; as
  // branches they would split the rim at a false junction. They are removed (the junction voxel
  // stays) and the rest chained again.
  if (params.max_spur_length_m > 0.0) {
    std::vector<std::uint8_t> drop(n, 0);
    bool any = false;
    const VoxelIndexMap where(voxels);
    for (const Chain& ch : chains) {
      if (!ch.spur || ch.contour.length_m >= params.max_spur_length_m * (1.0 - 1e-9)) continue;
      const std::vector<Index3>& vs = ch.contour.voxels;
      for (std::size_t i = 0; i < vs.size(); ++i) {
        const bool is_junction = ch.junction_front ? i == 0 : i + 1 == vs.size();
        if (!is_junction) drop[static_cast<std::size_t>(where.find(vs[i]))] = 1;
      }
      any = true;
    }
    if (any) {
      std::vector<Index3> kept_voxels;
      std::vector<Eigen::Vector3f> kept_normals;
      for (std::size_t i = 0; i < n; ++i) {
        if (drop[i]) continue;
        kept_voxels.push_back(voxels[i]);
        kept_normals.push_back(normals[i]);
      }
      chains = chainVoxels(kept_voxels, kept_normals, resolution_m);
    }
  }
  std::vector<Contour> contours;
  for (Chain& ch : chains) contours.push_back(std::move(ch.contour));

  for (Contour& c : contours) canonicalize(&c);
  std::sort(contours.begin(), contours.end(), contourLess);
  if (params.d_merge_m > 0.0) {
    while (mergeRound(&contours, resolution_m, params.d_merge_m)) {
      for (Contour& c : contours) canonicalize(&c);
      std::sort(contours.begin(), contours.end(), contourLess);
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
