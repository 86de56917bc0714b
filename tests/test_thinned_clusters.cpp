// The clusters the incremental contour stage keeps (kernels/internal/thinned_clusters.h), against a
// serial reference: the connected components of the links (squared distance within reach), found by
// comparing every pair.
#include <algorithm>
#include <array>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include <surfront/kernels/internal/thinned_clusters.h>

namespace surfront {
namespace {

using Key = std::array<int, 3>;
Key keyOf(const Index3& v) { return {v.x(), v.y(), v.z()}; }

// Per voxel, the smallest position in `voxels` of its component (every pair compared).
std::vector<std::size_t> referenceComponents(const std::vector<Index3>& voxels, double reach2) {
  std::vector<std::size_t> parent(voxels.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto root = [&](std::size_t i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  for (std::size_t i = 0; i < voxels.size(); ++i)
    for (std::size_t j = i + 1; j < voxels.size(); ++j)
      if (static_cast<double>((voxels[i] - voxels[j]).squaredNorm()) <= reach2) {
        const std::size_t a = root(i), b = root(j);
        parent[std::max(a, b)] = std::min(a, b);
      }
  std::vector<std::size_t> out(voxels.size());
  for (std::size_t i = 0; i < voxels.size(); ++i) out[i] = root(i);
  return out;
}

// The clusters' labels split `voxels` as the reference components do, and each label's members are
// its component.
void expectSamePartition(const ThinnedClusters& clusters, const std::vector<Index3>& voxels) {
  ASSERT_EQ(clusters.size(), voxels.size());
  const std::vector<std::size_t> ref = referenceComponents(voxels, clusters.reach2());
  std::map<std::uint32_t, std::size_t> label_to_ref;
  std::map<std::size_t, std::uint32_t> ref_to_label;
  std::map<std::uint32_t, std::set<Key>> expected_members;
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    const std::uint32_t label = clusters.labelOf(voxels[i]);
    const auto [a, fa] = label_to_ref.emplace(label, ref[i]);
    const auto [b, fb] = ref_to_label.emplace(ref[i], label);
    ASSERT_EQ(a->second, ref[i]) << "one label over two components";
    ASSERT_EQ(b->second, label) << "one component under two labels";
    expected_members[label].insert(keyOf(voxels[i]));
  }
  for (const auto& [label, keys] : expected_members) {
    std::set<Key> got;
    for (const Index3& v : clusters.members(label)) got.insert(keyOf(v));
    EXPECT_EQ(got, keys);
    EXPECT_EQ(clusters.members(label).size(), keys.size());
  }
}

// Random distinct voxels along a few random walks (thinned voxels lie on curves), negative indices
// included.
std::vector<Index3> randomCurves(std::mt19937& rng, std::size_t count, int half_side) {
  std::uniform_int_distribution<int> coord(-half_side, half_side - 1), step(-1, 1);
  std::set<Key> seen;
  std::vector<Index3> out;
  Index3 p(coord(rng), coord(rng), coord(rng));
  while (out.size() < count) {
    if (rng() % 40 == 0) p = Index3(coord(rng), coord(rng), coord(rng));
    p += Index3(step(rng), step(rng), step(rng));
    if (seen.insert(keyOf(p)).second) out.push_back(p);
  }
  return out;
}

TEST(ThinnedClusters, LabelsAreTheComponentsOfTheLinks) {
  for (const double reach2 : {3.0, 9.000000009, 20.0}) {
    std::mt19937 rng(7);
    const std::vector<Index3> voxels = randomCurves(rng, 300, 24);
    ThinnedClusters clusters(reach2);
    clusters.insert(voxels);
    const std::vector<Index3> all = clusters.relabel({});
    EXPECT_EQ(all.size(), voxels.size());
    expectSamePartition(clusters, voxels);
  }
}

// Rounds of voxels taken off and added, relabelled as the tracker does: the clusters near the changed
// voxels before the change and the added voxels. The voxels relabelled are the reference's closure of
// the changed voxels after the change, and the labels stay the components.
TEST(ThinnedClusters, IncrementalRelabelEqualsTheComponents) {
  for (const double reach2 : {3.0, 9.000000009}) {
    std::mt19937 rng(11);
    std::vector<Index3> listed = randomCurves(rng, 250, 20);
    ThinnedClusters clusters(reach2);
    clusters.insert(listed);
    (void)clusters.relabel({});
    for (int round = 0; round < 40; ++round) {
      std::shuffle(listed.begin(), listed.end(), rng);
      const std::size_t drop = rng() % 12;
      std::vector<Index3> removed(listed.begin(), listed.begin() + static_cast<std::ptrdiff_t>(drop));
      std::vector<Index3> kept(listed.begin() + static_cast<std::ptrdiff_t>(drop), listed.end());
      std::set<Key> present;
      for (const Index3& v : kept) present.insert(keyOf(v));
      for (const Index3& v : removed) present.insert(keyOf(v));
      std::vector<Index3> added;
      for (const Index3& v : randomCurves(rng, rng() % 12, 20))
        if (present.insert(keyOf(v)).second) added.push_back(v);
      std::vector<Index3> seeds = removed;
      seeds.insert(seeds.end(), added.begin(), added.end());

      // The labels near the seeds: the reference's components with a voxel within reach of a seed.
      const std::vector<std::uint32_t> near = clusters.labelsNear(seeds);
      std::set<std::uint32_t> expected_near;
      for (const Index3& v : listed)
        for (const Index3& s : seeds)
          if (static_cast<double>((v - s).squaredNorm()) <= reach2) expected_near.insert(clusters.labelOf(v));
      ASSERT_EQ(std::set<std::uint32_t>(near.begin(), near.end()), expected_near) << "round " << round;

      clusters.erase(removed);
      clusters.insert(added);
      const std::vector<Index3> around = clusters.relabel(near);

      listed = kept;
      listed.insert(listed.end(), added.begin(), added.end());
      expectSamePartition(clusters, listed);
      // `around` is the closure of the seeds in the new set: the components holding a voxel within
      // reach of a seed.
      const std::vector<std::size_t> ref = referenceComponents(listed, reach2);
      std::set<std::size_t> touched;
      for (std::size_t i = 0; i < listed.size(); ++i)
        for (const Index3& s : seeds)
          if (static_cast<double>((listed[i] - s).squaredNorm()) <= reach2) touched.insert(ref[i]);
      std::set<Key> closure, got;
      for (std::size_t i = 0; i < listed.size(); ++i)
        if (touched.count(ref[i])) closure.insert(keyOf(listed[i]));
      for (const Index3& v : around) got.insert(keyOf(v));
      ASSERT_EQ(got, closure) << "round " << round;
      ASSERT_EQ(around.size(), closure.size());
    }
  }
}

TEST(ThinnedClusters, UnlistedVoxelsAreALogicError) {
  ThinnedClusters clusters(3.0);
  clusters.insert({Index3(0, 0, 0), Index3(1, 1, 1)});
  (void)clusters.relabel({});
  EXPECT_EQ(clusters.labelOf(Index3(0, 0, 0)), clusters.labelOf(Index3(1, 1, 1)));
  EXPECT_THROW((void)clusters.labelOf(Index3(5, 0, 0)), std::logic_error);
  EXPECT_THROW(clusters.erase({Index3(5, 0, 0)}), std::logic_error);
  EXPECT_THROW((void)clusters.relabel({12345}), std::logic_error);
  EXPECT_THROW((void)clusters.members(12345), std::logic_error);
}

}  // namespace
}  // namespace surfront
