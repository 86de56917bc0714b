// Hand-built scenes and helpers shared by the thinning, contour, segmentation, representative and
// tracker tests: a VoxelStore with a known answer plus the frontier VoxelSet the boundary filter would
// give for it, a room revealed box by box, and the trackers' id bookkeeping check.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <iterator>
#include <map>
#include <queue>
#include <random>
#include <set>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <surfront/kernels/frontier_types.h>

namespace surfront::test {

using Key = std::tuple<int, int, int>;
inline Key keyOf(const Index3& v) { return {v.x(), v.y(), v.z()}; }

inline void addVoxel(VoxelSet* set, const Index3& v, const Eigen::Vector3f& n) {
  set->voxels.push_back(v);
  set->normals.push_back(n);
}

inline std::set<Key> keySet(const VoxelSet& s) {
  std::set<Key> out;
  for (const Index3& v : s.voxels) out.insert(keyOf(v));
  return out;
}

// Number of 26-connected components of a voxel list.
inline int componentCount(const std::vector<Index3>& voxels) {
  std::set<Key> left;
  for (const Index3& v : voxels) left.insert(keyOf(v));
  int count = 0;
  while (!left.empty()) {
    ++count;
    std::queue<Key> q;
    q.push(*left.begin());
    left.erase(left.begin());
    while (!q.empty()) {
      const auto [x, y, z] = q.front();
      q.pop();
      for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            auto it = left.find({x + dx, y + dy, z + dz});
            if (it == left.end()) continue;
            q.push(*it);
            left.erase(it);
          }
    }
  }
  return count;
}

// A floor at z = 0 spanning x in [0, x_rim], y in [0, y_max], observed from above (Free for z in
// [1, 6]) and Unknown for x > x_rim: the far half of the room was never seen.
inline VoxelStore halfMappedFloor(int x_rim, int y_max, double resolution_m = 0.1) {
  VoxelStore store(resolution_m);
  store.fillBox(Index3(0, 0, 1), Index3(x_rim, y_max, 6), VoxelState::kFree);
  store.fillBox(Index3(0, 0, 0), Index3(x_rim, y_max, 0), VoxelState::kOccupied);
  return store;
}

// The frontier band along that floor's rim: `width` voxels (x in [x_rim - width + 1, x_rim]) over
// y in [y0, y1], normals up, in a scrambled but fixed order (the boundary filter's order is the
// store's, which is not lexicographic either).
inline VoxelSet rimBand(int x_rim, int width, int y0, int y1, std::uint32_t seed = 7) {
  VoxelSet band;
  for (int y = y0; y <= y1; ++y)
    for (int x = x_rim - width + 1; x <= x_rim; ++x)
      addVoxel(&band, Index3(x, y, 0), Eigen::Vector3f::UnitZ());
  std::mt19937 rng(seed);
  std::vector<std::size_t> perm(band.voxels.size());
  for (std::size_t i = 0; i < perm.size(); ++i) perm[i] = i;
  std::shuffle(perm.begin(), perm.end(), rng);
  VoxelSet out;
  for (std::size_t i : perm) addVoxel(&out, band.voxels[i], band.normals[i]);
  return out;
}

// A wall at y = y_wall standing on the edge of a floor (y in [y_wall, y_max]), both mapped for
// x in [0, x_end] and Unknown beyond: the wall's end (a vertical line) meets the floor's rim (a
// horizontal line) in an L. Free space fills the room above the floor.
inline VoxelStore wallOnFloor(int x_end, int y_wall, int y_max, int z_top,
                              double resolution_m = 0.1) {
  VoxelStore store(resolution_m);
  store.fillBox(Index3(0, y_wall + 1, 1), Index3(x_end, y_max, z_top), VoxelState::kFree);
  store.fillBox(Index3(0, y_wall, 0), Index3(x_end, y_max, 0), VoxelState::kOccupied);
  store.fillBox(Index3(0, y_wall, 0), Index3(x_end, y_wall, z_top), VoxelState::kOccupied);
  return store;
}

// Its frontier: the wall's end column (normals +y, toward the room) from z_top down to 1, the
// corner voxel, then the floor's rim (normals +z) along y.
inline VoxelSet wallOnFloorFrontier(int x_end, int y_wall, int y_max, int z_top) {
  VoxelSet s;
  for (int z = z_top; z >= 1; --z) addVoxel(&s, Index3(x_end, y_wall, z), Eigen::Vector3f::UnitY());
  addVoxel(&s, Index3(x_end, y_wall, 0), Eigen::Vector3f(0.0f, 1.0f, 1.0f).normalized());
  for (int y = y_wall + 1; y <= y_max; ++y)
    addVoxel(&s, Index3(x_end, y, 0), Eigen::Vector3f::UnitZ());
  return s;
}

// A square ring of `width` voxels on the floor z = 0 with outer corners (0, 0) and (side-1,
// side-1).
inline VoxelSet squareRing(int side, int width) {
  VoxelSet s;
  for (int y = 0; y < side; ++y)
    for (int x = 0; x < side; ++x) {
      const bool inner = x >= width && x < side - width && y >= width && y < side - width;
      if (!inner) addVoxel(&s, Index3(x, y, 0), Eigen::Vector3f::UnitZ());
    }
  return s;
}

// Random blobs on the floor plane (unions of discs), normals up: thick, irregular frontier regions.
inline VoxelSet randomFloorBlobs(std::uint32_t seed, int discs = 12, int extent = 60) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> c(0, extent);
  std::uniform_int_distribution<int> r(1, 5);
  std::set<Key> cells;
  for (int i = 0; i < discs; ++i) {
    const int cx = c(rng), cy = c(rng), rad = r(rng);
    for (int y = cy - rad; y <= cy + rad; ++y)
      for (int x = cx - rad; x <= cx + rad; ++x)
        if ((x - cx) * (x - cx) + (y - cy) * (y - cy) <= rad * rad) cells.insert({x, y, 0});
  }
  VoxelSet s;
  for (const auto& [x, y, z] : cells) addVoxel(&s, Index3(x, y, z), Eigen::Vector3f::UnitZ());
  std::shuffle(s.voxels.begin(), s.voxels.end(), rng);  // normals are all equal
  return s;
}

// The surface of a vertical cylinder (radius in voxels) for z in [z0, z1], normals radial: a curved
// frontier band whose normals vary, so the tangent frames differ from voxel to voxel.
inline VoxelSet cylinderBand(int radius, int z0, int z1) {
  VoxelSet s;
  for (int z = z0; z <= z1; ++z)
    for (int y = -radius - 1; y <= radius + 1; ++y)
      for (int x = -radius - 1; x <= radius + 1; ++x) {
        const double d = std::sqrt(static_cast<double>(x * x + y * y));
        if (std::abs(d - radius) <= 0.5) {
          const Eigen::Vector3f n(static_cast<float>(x), static_cast<float>(y), 0.0f);
          addVoxel(&s, Index3(x, y, z), n.normalized());
        }
      }
  return s;
}

// Runs f inside an arena of `threads` threads.
template <class F>
auto inArena(int threads, F&& f) {
  tbb::task_arena arena(threads);
  return arena.execute(std::forward<F>(f));
}

// A room seen in part: a floor, walls and a table, with what was seen growing in rounds of boxes.
struct GrowingRoom {
  VoxelStore truth{0.1};
  std::mt19937 rng{3};

  GrowingRoom() {
    truth.fillBox(Index3(0, 0, 1), Index3(79, 59, 25), VoxelState::kFree);
    truth.fillBox(Index3(0, 0, 0), Index3(79, 59, 0), VoxelState::kOccupied);
    truth.fillBox(Index3(0, 0, 0), Index3(0, 59, 25), VoxelState::kOccupied);
    truth.fillBox(Index3(0, 59, 0), Index3(79, 59, 25), VoxelState::kOccupied);
    truth.fillBox(Index3(30, 20, 7), Index3(45, 32, 8), VoxelState::kOccupied);  // a table top
    truth.fillBox(Index3(60, 10, 0), Index3(63, 13, 14), VoxelState::kOccupied);  // a pillar
  }
  // Copies the truth's states in a random box into `map`.
  void reveal(VoxelStore* map, int max_side) {
    std::uniform_int_distribution<int> x(0, 79), y(0, 59), z(0, 25), side(2, max_side);
    const Index3 lo(x(rng), y(rng), z(rng));
    const Index3 hi = lo + Index3(side(rng), side(rng), side(rng));
    for (int k = lo.z(); k <= hi.z(); ++k)
      for (int j = lo.y(); j <= hi.y(); ++j)
        for (int i = lo.x(); i <= hi.x(); ++i) {
          const Index3 v(i, j, k);
          const VoxelState s = truth.state(v);
          if (s != VoxelState::kUnknown) map->setState(v, s);
        }
  }
};

// A tracker update's added and removed ids (SurfaceFrontierTracker's, FreeSpaceFrontierTracker's)
// against the ids before and after.
template <class Update>
void expectIdBookkeeping(const std::vector<std::uint64_t>& before, const Update& up,
                         const std::vector<std::uint64_t>& after) {
  const std::set<std::uint64_t> b(before.begin(), before.end()), a(after.begin(), after.end());
  ASSERT_EQ(b.size(), before.size()) << "ids are not unique";
  ASSERT_EQ(a.size(), after.size()) << "ids are not unique";
  std::vector<std::uint64_t> added, removed;
  std::set_difference(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(added));
  std::set_difference(b.begin(), b.end(), a.begin(), a.end(), std::back_inserter(removed));
  ASSERT_EQ(up.added, added);
  ASSERT_EQ(up.removed, removed);
}

}  // namespace surfront::test
