// Procedural scenes with known surface frontiers, and checks shared by the normal, edge and boundary
// filter tests.
#pragma once

#include <cstdint>
#include <random>
#include <set>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include <surfront/kernels/frontier_types.h>
#include <surfront/map/voxel_store.h>

namespace surfront::test {

inline constexpr double kSceneRes = 0.1;

// A floor `thickness` voxels thick (top at z = 0) over x in [0, kRimX], y in [0, kFloorY], Free above
// and below and around it on the three sides away from the rim; everything at x > kRimX is Unknown.
// The only mapped/unmapped boundary of the floor is its rim x = kRimX.
inline constexpr int kRimX = 15;
inline constexpr int kFloorY = 19;
inline VoxelStore floorScene(int thickness) {
  VoxelStore s(kSceneRes);
  s.fillBox(Index3(-5, -5, -thickness - 4), Index3(kRimX, kFloorY + 5, 6), VoxelState::kFree);
  s.fillBox(Index3(0, 0, 1 - thickness), Index3(kRimX, kFloorY, 0), VoxelState::kOccupied);
  s.refreshExposed();
  return s;
}

// The floor scene with a wall `kWallY` standing on it (z in [1, kWallTop]), both mapped up to kRimX.
inline constexpr int kWallY = 9;
inline constexpr int kWallTop = 10;
inline VoxelStore wallOnFloorScene() {
  VoxelStore s(kSceneRes);
  s.fillBox(Index3(-5, -5, -4), Index3(kRimX, kFloorY + 5, kWallTop + 4), VoxelState::kFree);
  s.fillBox(Index3(0, 0, 0), Index3(kRimX, kFloorY, 0), VoxelState::kOccupied);
  s.fillBox(Index3(0, kWallY, 1), Index3(kRimX, kWallY, kWallTop), VoxelState::kOccupied);
  s.refreshExposed();
  return s;
}

// A closed box room with walls `thickness` voxels thick, outer size 20 x 16 x 12 with one corner at
// `origin`, Free inside, Unknown outside.
inline VoxelStore roomScene(int thickness, const Index3& origin = Index3(-3, -5, -2)) {
  VoxelStore s(kSceneRes);
  const Index3 hi = origin + Index3(19, 15, 11);
  s.fillBox(origin, hi, VoxelState::kOccupied);
  s.fillBox(origin + Index3::Constant(thickness), hi - Index3::Constant(thickness), VoxelState::kFree);
  s.refreshExposed();
  return s;
}

// Random blobs and sheets of occupied voxels in a partly known volume across block borders and
// negative coordinates: no known answer, but every kind of neighbourhood, for the serial references.
inline VoxelStore randomScene(std::uint32_t seed) {
  VoxelStore s(0.05);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> pos(-14, 14), size(0, 6), coin(0, 3);
  s.fillBox(Index3(-12, -12, -12), Index3(12, 12, 12), VoxelState::kFree);
  for (int i = 0; i < 40; ++i) {
    const Index3 lo(pos(rng), pos(rng), pos(rng));
    Index3 ext(size(rng), size(rng), size(rng));
    ext[coin(rng) % 3] = coin(rng) == 0 ? 1 : 0;  // many sheets
    s.fillBox(lo, lo + ext, coin(rng) == 0 ? VoxelState::kUnknown : VoxelState::kOccupied);
  }
  std::uniform_int_distribution<int> speck(-16, 16);
  for (int i = 0; i < 300; ++i) {
    s.setState(Index3(speck(rng), speck(rng), speck(rng)),
               coin(rng) == 0 ? VoxelState::kFree : VoxelState::kOccupied);
  }
  s.refreshExposed();
  return s;
}

inline bool hasUnknownFace(const VoxelStore& s, const Index3& v) {
  for (int i = 0; i < 6; ++i) {
    const auto& o = kNeighborOffsets[i];
    if (s.state(v + Index3(o[0], o[1], o[2])) == VoxelState::kUnknown) return true;
  }
  return false;
}

inline Index3 offsetOf(int k) {
  const auto& o = kNeighborOffsets[k];
  return Index3(o[0], o[1], o[2]);
}

// Checks that a VoxelSet is a subset of the exposed voxels, in exposed order, with the normals given.
inline void expectInExposedOrder(const SurfaceNormals& n, const VoxelSet& set) {
  ASSERT_EQ(set.voxels.size(), set.normals.size());
  std::int64_t last = -1;
  for (std::size_t i = 0; i < set.voxels.size(); ++i) {
    const std::int64_t j = n.index.find(set.voxels[i]);
    ASSERT_GE(j, 0) << "not an exposed voxel";
    ASSERT_GT(j, last) << "not in exposed order";
    last = j;
    ASSERT_EQ(set.normals[i], n.normals[static_cast<std::size_t>(j)]);
  }
}

inline std::set<std::tuple<int, int, int>> asSet(const std::vector<Index3>& v) {
  std::set<std::tuple<int, int, int>> out;
  for (const auto& p : v) out.emplace(p.x(), p.y(), p.z());
  return out;
}

}  // namespace surfront::test
