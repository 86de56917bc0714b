#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "surface_frontier_scenes.h"
#include <surfront/core/error.h>
#include <surfront/kernels/contours.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/kernels/thinning.h>
#include <surfront/map/octomap_io.h>
#include "test_utils.h"

namespace surfront {
namespace {

constexpr double kRes = 0.1;

bool adjacent26(const Index3& a, const Index3& b) {
  return a != b && (a - b).cwiseAbs().maxCoeff() <= 1;
}

double chainLength(const Contour& c, double res = kRes) {
  double len = 0.0;
  for (std::size_t i = 1; i < c.voxels.size(); ++i)
    len += (c.voxels[i] - c.voxels[i - 1]).cast<double>().norm();
  if (c.closed) len += (c.voxels.front() - c.voxels.back()).cast<double>().norm();
  return len * res;
}

void expectSame(const std::vector<Contour>& a, const std::vector<Contour>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].voxels, b[i].voxels) << "contour " << i;
    EXPECT_EQ(a[i].normals, b[i].normals) << "contour " << i;
    EXPECT_EQ(a[i].closed, b[i].closed) << "contour " << i;
    EXPECT_EQ(a[i].length_m, b[i].length_m) << "contour " << i;
  }
}

VoxelSet line(int x0, int x1, int y = 0) {
  VoxelSet s;
  for (int x = x0; x <= x1; ++x) test::addVoxel(&s, Index3(x, y, 0), Eigen::Vector3f::UnitZ());
  return s;
}

VoxelSet join(VoxelSet a, const VoxelSet& b) {
  a.voxels.insert(a.voxels.end(), b.voxels.begin(), b.voxels.end());
  a.normals.insert(a.normals.end(), b.normals.begin(), b.normals.end());
  return a;
}

TEST(Contours, ThinnedRimBandIsOneOpenContour) {
  for (int width : {1, 2, 3}) {
    const VoxelSet thin = thinFrontier(test::rimBand(39, width, 0, 29));
    const std::vector<Contour> cs = extractContours(thin, kRes, {});
    ASSERT_EQ(cs.size(), 1u) << "width " << width;
    const Contour& c = cs[0];
    EXPECT_FALSE(c.closed);
    // The band spans y = 0 .. 29; the end bars the thinning leaves may cost the last voxel or so.
    EXPECT_NEAR(c.length_m, 2.9, 0.25) << "width " << width;
    EXPECT_NEAR(c.length_m, chainLength(c), 1e-12);
    for (std::size_t i = 1; i < c.voxels.size(); ++i)
      EXPECT_TRUE(adjacent26(c.voxels[i - 1], c.voxels[i]));
    // Canonical direction: from the lexicographically smaller end.
    EXPECT_LT(c.voxels.front().y(), c.voxels.back().y());
  }
}

TEST(Contours, SquareRingIsOneClosedContour) {
  const std::vector<Contour> thin_ring = extractContours(test::squareRing(10, 1), kRes, {});
  ASSERT_EQ(thin_ring.size(), 1u);
  EXPECT_TRUE(thin_ring[0].closed);
  EXPECT_EQ(thin_ring[0].voxels.size(), 36u);
  EXPECT_NEAR(thin_ring[0].length_m, 3.6, 1e-9);
  EXPECT_EQ(thin_ring[0].voxels.front(), Index3(0, 0, 0));  // starts at its smallest voxel
  for (std::size_t i = 0; i < 36; ++i)
    EXPECT_TRUE(adjacent26(thin_ring[0].voxels[i], thin_ring[0].voxels[(i + 1) % 36]));

  // A three-voxel-wide ring, thinned first (its corners keep short spurs, which are pruned).
  const std::vector<Contour> wide =
      extractContours(thinFrontier(test::squareRing(16, 3)), kRes, {});
  ASSERT_EQ(wide.size(), 1u);
  EXPECT_TRUE(wide[0].closed);
}

TEST(Contours, CollinearPiecesAcrossASmallGapAreMerged) {
  // Ends at x = 9 and x = 11: 0.2 m apart, below the default d_merge of 0.3 m.
  const VoxelSet two = join(line(0, 9), line(11, 20));
  const std::vector<Contour> merged = extractContours(two, kRes, {});
  ASSERT_EQ(merged.size(), 1u);
  EXPECT_EQ(merged[0].voxels.size(), 20u);
  EXPECT_NEAR(merged[0].length_m, 2.0, 1e-9);  // 0.9 + the 0.2 gap + 0.9
  EXPECT_EQ(merged[0].voxels.front(), Index3(0, 0, 0));
  EXPECT_EQ(merged[0].voxels.back(), Index3(20, 0, 0));

  ContourParams tight;
  tight.d_merge_m = 0.15;
  EXPECT_EQ(extractContours(two, kRes, tight).size(), 2u);
}

TEST(Contours, MergingPrefersTheMutualNearestEnd) {
  // Three pieces in a row: the middle one's ends are nearest to one outer piece each.
  const VoxelSet three = join(join(line(0, 9), line(11, 20)), line(22, 31));
  const std::vector<Contour> merged = extractContours(three, kRes, {});
  ASSERT_EQ(merged.size(), 1u);
  EXPECT_EQ(merged[0].voxels.size(), 30u);
  // A side piece near the first end but farther than d_merge stays apart.
  const VoxelSet apart = join(line(0, 9), line(0, 9, 5));
  EXPECT_EQ(extractContours(apart, kRes, {}).size(), 2u);
}

TEST(Contours, AMergeDistanceBeyondTheMapJoinsPiecesAtAnyDistance) {
  // Ends 50,000 voxels apart: their squared distance (2.5e9) is beyond a 32-bit int, and a d_merge
  // of 1e7 m (1e8 voxels) or even 1e300 m is larger than any map.
  const VoxelSet far = join(line(-20009, -20000), line(30000, 30009));
  for (const double d_merge : {1e7, 1e300}) {
    ContourParams p;
    p.d_merge_m = d_merge;
    const std::vector<Contour> merged = extractContours(far, kRes, p);
    ASSERT_EQ(merged.size(), 1u) << d_merge;
    EXPECT_EQ(merged[0].voxels.size(), 20u);
    EXPECT_FALSE(merged[0].closed);  // its two ends are within reach, but it is far shorter than 4 d_merge
    EXPECT_NEAR(merged[0].length_m, 0.9 + 5000.0 + 0.9, 1e-6);
  }
}

TEST(Contours, ShortContoursAreDropped) {
  const VoxelSet s = join(line(0, 1), line(10, 12));  // 0.1 m and 0.2 m long, 0.8 m apart
  const std::vector<Contour> cs = extractContours(s, kRes, {});
  ASSERT_EQ(cs.size(), 1u);
  EXPECT_EQ(cs[0].voxels.front(), Index3(10, 0, 0));
  ContourParams keep_all;
  keep_all.min_contour_length_m = 0.0;
  EXPECT_EQ(extractContours(s, kRes, keep_all).size(), 2u);
}

TEST(Contours, SpursArePrunedAndTheLineStaysWhole) {
  // A long line with a one-voxel stub and a fork at its end.
  VoxelSet s = line(0, 30);
  test::addVoxel(&s, Index3(15, 1, 0), Eigen::Vector3f::UnitZ());
  test::addVoxel(&s, Index3(31, 1, 0), Eigen::Vector3f::UnitZ());
  test::addVoxel(&s, Index3(31, -1, 0), Eigen::Vector3f::UnitZ());
  const std::vector<Contour> cs = extractContours(s, kRes, {});
  ASSERT_EQ(cs.size(), 1u);
  EXPECT_EQ(cs[0].voxels.size(), 31u);
  // A long side branch is a real junction: the straight pair is merged through it, the branch
  // stays.
  VoxelSet t = line(0, 30);
  for (int y = 1; y <= 10; ++y) test::addVoxel(&t, Index3(15, y, 0), Eigen::Vector3f::UnitZ());
  const std::vector<Contour> ct = extractContours(t, kRes, {});
  ASSERT_EQ(ct.size(), 2u);
  std::size_t straight = ct[0].voxels.size() > ct[1].voxels.size() ? 0 : 1;
  EXPECT_EQ(ct[straight].voxels.size(), 31u);
  for (const Index3& v : ct[straight].voxels) EXPECT_EQ(v.y(), 0);
}

// Reference spur pruning from the unpruned chains: a voxel's degree in the reduced graph is the
// number of chain steps at it (every edge is one step of exactly one chain); a spur is an open chain
// from a voxel of degree 1 to one of degree 3 or more, shorter than max_spur_length_m. The expected
// contours are the chains of the voxels left after dropping the spurs (junctions stay).
std::vector<Contour> referencePruned(const VoxelSet& thin, double res, double max_spur_m) {
  ContourParams raw;
  raw.d_merge_m = 0.0;
  raw.min_contour_length_m = 0.0;
  raw.max_spur_length_m = 0.0;
  const std::vector<Contour> chains = extractContours(thin, res, raw);
  std::map<test::Key, int> degree;
  for (const Contour& c : chains) {
    const std::size_t n = c.voxels.size();
    for (std::size_t i = 0; i + 1 < n; ++i) {
      ++degree[test::keyOf(c.voxels[i])];
      ++degree[test::keyOf(c.voxels[i + 1])];
    }
    if (c.closed && n > 1) {
      ++degree[test::keyOf(c.voxels.front())];
      ++degree[test::keyOf(c.voxels.back())];
    }
  }
  std::set<test::Key> drop;
  for (const Contour& c : chains) {
    if (c.closed || c.voxels.size() < 2) continue;
    const int front = degree[test::keyOf(c.voxels.front())], back = degree[test::keyOf(c.voxels.back())];
    if (!((front == 1 && back >= 3) || (front >= 3 && back == 1))) continue;
    if (chainLength(c, res) >= max_spur_m * (1.0 - 1e-9)) continue;
    for (std::size_t i = 0; i < c.voxels.size(); ++i) {
      const bool junction = (i == 0 && front >= 3) || (i + 1 == c.voxels.size() && back >= 3);
      if (!junction) drop.insert(test::keyOf(c.voxels[i]));
    }
  }
  VoxelSet kept;
  for (std::size_t i = 0; i < thin.voxels.size(); ++i)
    if (drop.count(test::keyOf(thin.voxels[i])) == 0) test::addVoxel(&kept, thin.voxels[i], thin.normals[i]);
  return extractContours(kept, res, raw);
}

TEST(Contours, SpurPruningEqualsChainingWithoutTheSpurs) {
  for (const double max_spur : {0.2, 0.35, 0.6}) {
    for (std::uint32_t seed = 21; seed <= 24; ++seed) {
      const VoxelSet thin = thinFrontier(test::randomFloorBlobs(seed, 40, 140));
      ContourParams pruned;
      pruned.d_merge_m = 0.0;
      pruned.min_contour_length_m = 0.0;
      pruned.max_spur_length_m = max_spur;
      const std::vector<Contour> expected = referencePruned(thin, kRes, max_spur);
      SCOPED_TRACE("max_spur " + std::to_string(max_spur) + " seed " + std::to_string(seed));
      expectSame(extractContours(thin, kRes, pruned), expected);
    }
  }
}

TEST(Contours, SpurPruningEqualsChainingWithoutTheSpursOnARealMap) {
  SURFRONT_DATA_OR_SKIP(path, "maps/fr_078_tidyup.bt");
  SURFRONT_SKIP_UNSELECTED_MAP("fr_078_tidyup.bt");
  const LoadedMap map = loadMap(path);
  const FrontierResult r = Pipeline().run(map.store);
  ContourParams pruned;
  pruned.d_merge_m = 0.0;
  pruned.min_contour_length_m = 0.0;
  const std::vector<Contour> got = extractContours(r.thinned, map.store.resolution(), pruned);
  const std::vector<Contour> expected =
      referencePruned(r.thinned, map.store.resolution(), pruned.max_spur_length_m);
  ASSERT_GT(expected.size(), 500u);
  expectSame(got, expected);
}

TEST(Contours, LShapedRimIsOneContour) {
  const VoxelSet l = test::wallOnFloorFrontier(19, 10, 29, 15);
  const std::vector<Contour> cs = extractContours(l, kRes, {});
  ASSERT_EQ(cs.size(), 1u);
  EXPECT_EQ(cs[0].voxels.size(), l.voxels.size());
  EXPECT_NEAR(cs[0].length_m, 3.4, 1e-9);
}

TEST(Contours, IndependentOfInputOrderAndThreadCount) {
  for (std::uint32_t seed = 1; seed <= 4; ++seed) {
    const VoxelSet thin = thinFrontier(test::randomFloorBlobs(seed, 40, 120));
    const std::vector<Contour> ref = extractContours(thin, kRes, {});
    EXPECT_FALSE(ref.empty());
    VoxelSet shuffled = thin;
    std::mt19937 rng(seed);
    std::vector<std::size_t> perm(thin.voxels.size());
    for (std::size_t i = 0; i < perm.size(); ++i) perm[i] = i;
    std::shuffle(perm.begin(), perm.end(), rng);
    for (std::size_t i = 0; i < perm.size(); ++i) {
      shuffled.voxels[i] = thin.voxels[perm[i]];
      shuffled.normals[i] = thin.normals[perm[i]];
    }
    expectSame(extractContours(shuffled, kRes, {}), ref);
    expectSame(test::inArena(1, [&] { return extractContours(thin, kRes, {}); }), ref);
    expectSame(test::inArena(2, [&] { return extractContours(thin, kRes, {}); }), ref);
  }
}

TEST(Contours, WithoutMergingPruningOrDroppingEveryVoxelIsChained) {
  // Serial reference of the chaining's invariants: every voxel in some contour, consecutive
  // elements 26-adjacent, each voxel of degree two in exactly one contour.
  ContourParams raw;
  raw.d_merge_m = 0.0;
  raw.min_contour_length_m = 0.0;
  raw.max_spur_length_m = 0.0;
  for (std::uint32_t seed = 5; seed <= 8; ++seed) {
    const VoxelSet thin = thinFrontier(test::randomFloorBlobs(seed, 30, 100));
    const std::vector<Contour> cs = extractContours(thin, kRes, raw);
    std::set<test::Key> covered;
    for (const Contour& c : cs) {
      for (std::size_t i = 0; i < c.voxels.size(); ++i) {
        covered.insert(test::keyOf(c.voxels[i]));
        if (i > 0) {
          EXPECT_TRUE(adjacent26(c.voxels[i - 1], c.voxels[i]));
        }
      }
      if (c.closed) {
        EXPECT_TRUE(adjacent26(c.voxels.front(), c.voxels.back()));
      }
      EXPECT_NEAR(c.length_m, chainLength(c), 1e-12);
    }
    EXPECT_EQ(covered, test::keySet(thin));
  }
}

// Serial reference of the merging, by brute force: rounds in which every free end picks the free end
// within reach that it may pair with and that comes first by distance, then the straighter
// continuation, then the end numbers (2 c + side in the unmerged order); the pairs that picked each
// other are taken in that order, each if still possible: joining two contours by concatenation, or
// closing one that is long enough. Then canonical form and order. Its input is extractContours' own
// output without merging or dropping, which is canonical.
struct RefEnd {
  Index3 tip, out;
};

RefEnd refEndOf(const Contour& c, bool back) {
  const int n = static_cast<int>(c.voxels.size());
  const int k = std::min(3, n - 1);
  const Index3 tip = back ? c.voxels[n - 1] : c.voxels[0];
  const Index3 inner = back ? c.voxels[n - 1 - k] : c.voxels[k];
  return {tip, tip - inner};
}

// The cosine -(a.b)/(|a||b|) between one end's outward direction and the reverse of the other's, in
// long double; 0 when either is a single voxel. Lattice vectors this short give cosines that are
// equal or far apart.
long double refCosine(const Index3& a, const Index3& b) {
  if (a.squaredNorm() == 0 || b.squaredNorm() == 0) return 0.0L;
  return -static_cast<long double>(a.dot(b)) /
         std::sqrt(static_cast<long double>(a.squaredNorm()) * static_cast<long double>(b.squaredNorm()));
}

// The lexicographically smallest of the sequences that describe the contour: an open one read
// either way, a closed one from any element either way round.
void refCanonicalize(Contour* c) {
  const std::size_t n = c->voxels.size();
  if (n < 2) return;
  std::vector<std::pair<std::vector<Index3>, std::vector<Eigen::Vector3f>>> readings;
  for (std::size_t s = 0; s < (c->closed ? n : 1); ++s) {
    for (int dir : {1, -1}) {
      std::vector<Index3> v;
      std::vector<Eigen::Vector3f> nn;
      for (std::size_t i = 0; i < n; ++i) {
        const std::size_t k = c->closed ? (dir > 0 ? (s + i) % n : (s + n - i) % n) : (dir > 0 ? i : n - 1 - i);
        v.push_back(c->voxels[k]);
        nn.push_back(c->normals[k]);
      }
      readings.emplace_back(std::move(v), std::move(nn));
    }
  }
  const auto smallest = std::min_element(readings.begin(), readings.end(), [&](const auto& a, const auto& b) {
    return std::lexicographical_compare(a.first.begin(), a.first.end(), b.first.begin(), b.first.end(), lexLess);
  });
  c->voxels = smallest->first;
  c->normals = smallest->second;
}

bool refLess(const Contour& a, const Contour& b) {
  if (std::lexicographical_compare(a.voxels.begin(), a.voxels.end(), b.voxels.begin(), b.voxels.end(), lexLess))
    return true;
  if (std::lexicographical_compare(b.voxels.begin(), b.voxels.end(), a.voxels.begin(), a.voxels.end(), lexLess))
    return false;
  return a.closed < b.closed;
}

std::vector<Contour> referenceMerge(const std::vector<Contour>& cs, double d_merge_m, double min_length_m,
                                    double res = kRes) {
  const double reach = d_merge_m / res, reach2 = reach * reach * (1.0 + 1e-9);
  struct Pair {
    int d2;
    long double cosine;
    std::size_t e, f;
  };
  const auto first = [](const Pair& a, const Pair& b) {
    if (a.d2 != b.d2) return a.d2 < b.d2;
    if (std::abs(a.cosine - b.cosine) >= 1e-12L) return a.cosine > b.cosine;
    const std::size_t a_lo = std::min(a.e, a.f), b_lo = std::min(b.e, b.f);
    if (a_lo != b_lo) return a_lo < b_lo;
    return std::max(a.e, a.f) < std::max(b.e, b.f);
  };
  std::vector<RefEnd> ends(2 * cs.size());
  for (std::size_t c = 0; c < cs.size(); ++c) {
    ends[2 * c] = refEndOf(cs[c], false);
    ends[2 * c + 1] = refEndOf(cs[c], true);
  }
  // The joined contours, each with the numbers of its two free ends (front, back).
  struct Piece {
    Contour c;
    std::size_t front, back;
    bool alive = true;
    bool merged = false;
  };
  std::vector<Piece> pieces;
  std::vector<std::size_t> holder(ends.size());
  for (std::size_t c = 0; c < cs.size(); ++c) {
    pieces.push_back({cs[c], 2 * c, 2 * c + 1});
    holder[2 * c] = holder[2 * c + 1] = c;
  }
  std::vector<bool> taken(ends.size(), false);
  const auto possible = [&](std::size_t e, std::size_t f) {
    if (e == f || taken[e] || taken[f] || cs[e / 2].closed || cs[f / 2].closed) return false;
    if ((ends[f].tip - ends[e].tip).squaredNorm() > reach2) return false;
    const Piece& x = pieces[holder[e]];
    return holder[e] != holder[f] ||
           (x.c.length_m >= 4.0 * d_merge_m * (1.0 - 1e-9) && x.c.voxels.size() > 2);
  };
  const auto reversePiece = [](Piece* p) {
    std::reverse(p->c.voxels.begin(), p->c.voxels.end());
    std::reverse(p->c.normals.begin(), p->c.normals.end());
    std::swap(p->front, p->back);
  };
  for (;;) {
    std::vector<long> pick(ends.size(), -1);
    std::vector<Pair> best(ends.size());
    for (std::size_t e = 0; e < ends.size(); ++e) {
      for (std::size_t f = 0; f < ends.size(); ++f) {
        if (!possible(e, f)) continue;
        const Pair p{(ends[f].tip - ends[e].tip).squaredNorm(), refCosine(ends[e].out, ends[f].out), e, f};
        if (pick[e] < 0 || first(p, best[e])) {
          pick[e] = static_cast<long>(f);
          best[e] = p;
        }
      }
    }
    std::vector<Pair> mutual;
    for (std::size_t e = 0; e < ends.size(); ++e) {
      const long f = pick[e];
      if (f > static_cast<long>(e) && pick[static_cast<std::size_t>(f)] == static_cast<long>(e)) mutual.push_back(best[e]);
    }
    if (mutual.empty()) break;
    std::sort(mutual.begin(), mutual.end(), first);
    for (const Pair& pr : mutual) {
      if (!possible(pr.e, pr.f)) continue;
      Piece& x = pieces[holder[pr.e]];
      Piece& y = pieces[holder[pr.f]];
      if (&x == &y) {
        x.c.closed = true;
        if (x.c.voxels.back() == x.c.voxels.front()) {  // closed at one voxel: listed once
          x.c.voxels.pop_back();
          x.c.normals.pop_back();
        }
      } else {
        if (x.front == pr.e) reversePiece(&x);  // e goes last
        if (y.back == pr.f) reversePiece(&y);   // f goes first
        const std::size_t skip = x.c.voxels.back() == y.c.voxels.front() ? 1 : 0;
        x.c.voxels.insert(x.c.voxels.end(), y.c.voxels.begin() + skip, y.c.voxels.end());
        x.c.normals.insert(x.c.normals.end(), y.c.normals.begin() + skip, y.c.normals.end());
        x.back = y.back;
        holder[y.back] = holder[pr.e];
        y.alive = false;
      }
      x.c.length_m = chainLength(x.c, res);
      x.merged = true;
      taken[pr.e] = taken[pr.f] = true;
    }
  }
  std::vector<Contour> kept;
  for (Piece& p : pieces) {
    if (!p.alive) continue;
    refCanonicalize(&p.c);
    if (p.merged) p.c.length_m = chainLength(p.c, res);  // in canonical order
    if (p.c.length_m >= min_length_m * (1.0 - 1e-9)) kept.push_back(std::move(p.c));
  }
  std::sort(kept.begin(), kept.end(), refLess);
  return kept;
}

TEST(Contours, MergingEqualsBruteForceReference) {
  for (const double d_merge : {0.3, 0.5, 1.0}) {
    for (std::uint32_t seed = 11; seed <= 14; ++seed) {
      const VoxelSet thin = thinFrontier(test::randomFloorBlobs(seed, 40, 140));
      ContourParams unmerged;
      unmerged.d_merge_m = 0.0;
      unmerged.min_contour_length_m = 0.0;
      ContourParams merged;
      merged.d_merge_m = d_merge;
      const std::vector<Contour> chains = extractContours(thin, kRes, unmerged);
      ASSERT_GT(chains.size(), 10u);
      const std::vector<Contour> expected = referenceMerge(chains, d_merge, merged.min_contour_length_m);
      SCOPED_TRACE("d_merge " + std::to_string(d_merge) + " seed " + std::to_string(seed));
      expectSame(extractContours(thin, kRes, merged), expected);
    }
  }
}

TEST(Contours, MergingEqualsBruteForceReferenceOnARealMap) {
  // Thousands of ends in 3-D: the rounds' parallel searches and every neighbouring cell row.
  SURFRONT_DATA_OR_SKIP(path, "maps/geb079.bt");
  SURFRONT_SKIP_UNSELECTED_MAP("geb079.bt");
  const LoadedMap map = loadMap(path);
  const double res = map.store.resolution();
  const FrontierResult r = Pipeline().run(map.store);
  // The 45% of the thinned voxels with the smallest x: enough ends for the parallel rounds, few
  // enough for the brute-force reference (quadratic in the ends) under the sanitizers.
  std::vector<int> xs;
  for (const Index3& v : r.thinned.voxels) xs.push_back(v.x());
  std::nth_element(xs.begin(), xs.begin() + static_cast<std::ptrdiff_t>(xs.size() * 45 / 100), xs.end());
  const int x_cut = xs[xs.size() * 45 / 100];
  VoxelSet part;
  for (std::size_t i = 0; i < r.thinned.voxels.size(); ++i)
    if (r.thinned.voxels[i].x() < x_cut) test::addVoxel(&part, r.thinned.voxels[i], r.thinned.normals[i]);
  ContourParams unmerged;
  unmerged.d_merge_m = 0.0;
  unmerged.min_contour_length_m = 0.0;
  const ContourParams merged;
  const std::vector<Contour> chains = extractContours(part, res, unmerged);
  ASSERT_GT(chains.size(), 1100u);  // more than 2048 ends: the first round searches in parallel
  expectSame(extractContours(part, res, merged),
             referenceMerge(chains, merged.d_merge_m, merged.min_contour_length_m, res));
}

TEST(Contours, AContourClosedAtAJunctionListsItOnce) {
  // Four branches leave J = (0, 0, 0): A (-x) and C (+x) continue each other and join at J; B (+y,
  // then +z, then back -y) and D (+z) leave it at right angles, their far ends 3 voxels apart. The
  // far ends join (round 1), then the joined contour, 2 m long, closes on its two ends at J.
  VoxelSet s;
  const auto add = [&](int x, int y, int z) { test::addVoxel(&s, Index3(x, y, z), Eigen::Vector3f::UnitX()); };
  add(0, 0, 0);
  for (int k = 1; k <= 8; ++k) add(-k, 0, 0), add(k, 0, 0);
  for (int k = 1; k <= 5; ++k) add(0, k, 0), add(0, 5, k), add(0, 0, k);
  add(0, 4, 5);
  add(0, 3, 5);
  ContourParams p;
  p.max_spur_length_m = 0.0;
  const std::vector<Contour> cs = extractContours(s, kRes, p);
  ASSERT_EQ(cs.size(), 2u);
  const Contour& line = cs[0].closed ? cs[1] : cs[0];
  const Contour& loop = cs[0].closed ? cs[0] : cs[1];
  EXPECT_FALSE(line.closed);
  EXPECT_EQ(line.voxels.size(), 17u);
  EXPECT_TRUE(loop.closed);
  EXPECT_EQ(loop.voxels.size(), 18u);  // J once
  EXPECT_EQ(test::keySet(VoxelSet{loop.voxels, loop.normals}).size(), 18u);
  EXPECT_EQ(loop.voxels.front(), Index3(0, 0, 0));  // its smallest voxel
  EXPECT_NEAR(loop.length_m, 2.0, 1e-9);
  // The reference does the same.
  ContourParams raw = p;
  raw.d_merge_m = 0.0;
  raw.min_contour_length_m = 0.0;
  expectSame(cs, referenceMerge(extractContours(s, kRes, raw), p.d_merge_m, p.min_contour_length_m));
}

TEST(Contours, BadParametersThrowNamingThem) {
  const VoxelSet s = line(0, 5);
  const auto expectNamed = [&](const ContourParams& p, const std::string& name) {
    try {
      (void)extractContours(s, kRes, p);
      ADD_FAILURE() << "expected ParameterError for " << name;
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  ContourParams p;
  p.d_merge_m = -0.1;
  expectNamed(p, "d_merge_m");
  p = {};
  p.min_contour_length_m = std::nan("");
  expectNamed(p, "min_contour_length_m");
  p = {};
  p.max_spur_length_m = -1.0;
  expectNamed(p, "max_spur_length_m");
  EXPECT_THROW((void)extractContours(s, 0.0, {}), ParameterError);
}

}  // namespace
}  // namespace surfront
