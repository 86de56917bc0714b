#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <set>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <surfront/core/error.h>
#include <surfront/map/octomap_io.h>
#include <surfront/visibility/ray_gain.h>
#include "test_utils.h"

namespace surfront {
namespace {

struct ReferenceGain {
  std::uint64_t distinct = 0;  // the gain
  std::uint64_t per_ray_sum = 0;  // Unknown cells summed over rays, repeats included
};

// Serial reference, independent of the DDA: every cell of each ray's bounding box is tested against the
// ray with the slab method, the crossed cells are sorted by entry distance, and the documented rules
// are applied in that order: stop at the first cell whose centre is beyond range or that is Occupied,
// count Unknown cells once over all rays. Agrees with the traversal except where a ray passes within
// float rounding of a cell edge, which the scenes' positions avoid.
ReferenceGain referenceGain(const VoxelStore& store, const SensorPose& pose, const RayGainParams& params) {
  const double res = store.resolution();
  const Eigen::Vector3d o = pose.position_m;
  std::set<std::array<int, 3>> seen;
  ReferenceGain g;
  for (const Eigen::Vector3d& d : gainRayDirections(pose.yaw_rad, params)) {
    const Eigen::Vector3d e = o + (params.range_m + 2 * res) * d;
    const Index3 lo = store.indexOf(o.cwiseMin(e)), hi = store.indexOf(o.cwiseMax(e));
    std::vector<std::pair<double, Index3>> crossed;
    for (int z = lo.z(); z <= hi.z(); ++z)
      for (int y = lo.y(); y <= hi.y(); ++y)
        for (int x = lo.x(); x <= hi.x(); ++x) {
          const Index3 c(x, y, z);
          double t0 = -INFINITY, t1 = INFINITY;
          bool inside = true;
          for (int a = 0; a < 3; ++a) {
            const double b0 = c[a] * res, b1 = (c[a] + 1) * res;
            if (d[a] == 0.0) {
              if (o[a] < b0 || o[a] >= b1) inside = false;
              continue;
            }
            const double ta = (b0 - o[a]) / d[a], tb = (b1 - o[a]) / d[a];
            t0 = std::max(t0, std::min(ta, tb));
            t1 = std::min(t1, std::max(ta, tb));
          }
          if (inside && t1 > t0 && t1 > 0.0) crossed.emplace_back(t0, c);
        }
    std::sort(crossed.begin(), crossed.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
    for (const auto& [t, c] : crossed) {
      if ((store.centre(c) - o).squaredNorm() > params.range_m * params.range_m) break;
      const VoxelState s = store.state(c);
      if (s == VoxelState::kOccupied) break;
      if (s == VoxelState::kUnknown) {
        ++g.per_ray_sum;
        if (seen.insert({c.x(), c.y(), c.z()}).second) ++g.distinct;
      }
    }
  }
  return g;
}

// Positions exactly representable in float (the traversal works in float) and off every cell edge.
const Eigen::Vector3d kOrigin(0.013671875, 0.0263671875, 0.0419921875);

TEST(RayGain, GridCoversTheFieldOfView) {
  const RayGainParams p;
  const double yaw = 0.7;
  const auto dirs = gainRayDirections(yaw, p);
  ASSERT_EQ(dirs.size(), 30u * 24u);  // ceil(58 / 2) + 1 by ceil(45 / 2) + 1
  double max_el = -1, min_el = 1, max_az = -1, min_az = 1;
  for (const Eigen::Vector3d& d : dirs) {
    EXPECT_NEAR(d.norm(), 1.0, 1e-12);
    const double el = std::asin(d.z());
    const double az = std::remainder(std::atan2(d.y(), d.x()) - yaw, 2 * std::numbers::pi);
    max_el = std::max(max_el, el), min_el = std::min(min_el, el);
    max_az = std::max(max_az, az), min_az = std::min(min_az, az);
  }
  EXPECT_NEAR(max_el, p.fov_v_rad / 2, 1e-12);
  EXPECT_NEAR(min_el, -p.fov_v_rad / 2, 1e-12);
  EXPECT_NEAR(max_az, p.fov_h_rad / 2, 1e-12);
  EXPECT_NEAR(min_az, -p.fov_h_rad / 2, 1e-12);
}

TEST(RayGain, FacingAKnownWallIsZero) {
  VoxelStore s(0.1);
  s.fillBox(Index3(-3, -12, -12), Index3(4, 12, 12), VoxelState::kFree);
  s.fillBox(Index3(5, -12, -12), Index3(5, 12, 12), VoxelState::kOccupied);
  const RayGainParams params;
  EXPECT_EQ(rayCastGain(s, {kOrigin, 0.0}, params), 0u);
  EXPECT_EQ(referenceGain(s, {kOrigin, 0.0}, params).distinct, 0u);
  // Facing away, the rays leave the free box at x = -3 into Unknown.
  const SensorPose back{kOrigin, std::numbers::pi};
  const std::uint64_t g = rayCastGain(s, back, params);
  EXPECT_GT(g, 0u);
  EXPECT_EQ(g, referenceGain(s, back, params).distinct);
}

TEST(RayGain, FacingUnknownCountsEachVoxelOnce) {
  const VoxelStore s(0.1);  // all Unknown
  const RayGainParams params;
  for (double yaw : {0.0, 0.3, -2.1, 3.0}) {
    const SensorPose pose{kOrigin, yaw};
    const ReferenceGain ref = referenceGain(s, pose, params);
    EXPECT_EQ(rayCastGain(s, pose, params), ref.distinct) << "yaw " << yaw;
    // Rays overlap near the sensor: counting per ray would count those voxels many times.
    EXPECT_LT(ref.distinct, ref.per_ray_sum);
  }
}

VoxelStore randomScene(std::uint32_t seed, double res = 0.1) {
  VoxelStore s(res);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> c(-40, 40);
  std::uniform_int_distribution<int> st(0, 9);
  s.fillBox(Index3(-15, -15, -6), Index3(15, 15, 6), VoxelState::kFree);
  for (int i = 0; i < 20000; ++i) {
    const int k = st(rng);
    s.setState(Index3(c(rng), c(rng), c(rng) / 4),
               k < 1 ? VoxelState::kOccupied : (k < 5 ? VoxelState::kUnknown : VoxelState::kFree));
  }
  s.setState(Index3(0, 0, 0), VoxelState::kFree);
  return s;
}

TEST(RayGain, RandomScenesMatchSerialReference) {
  for (std::uint32_t seed : {1u, 2u}) {
    const VoxelStore s = randomScene(seed);
    for (double yaw : {0.1, 1.9, -2.6}) {
      const SensorPose pose{kOrigin + Eigen::Vector3d(0.25, -0.125, 0.0), yaw};
      EXPECT_EQ(rayCastGain(s, pose), referenceGain(s, pose, {}).distinct)
          << "seed " << seed << " yaw " << yaw;
    }
  }
}

TEST(RayGain, FineResolutionUsesTheHashSetAndStillMatches) {
  // At 0.01 m the visited cube around the sensor would be 703^3 bits: the hash set takes over.
  VoxelStore s(0.01);
  s.fillBox(Index3(-50, -50, -20), Index3(120, 50, 20), VoxelState::kFree);
  s.fillBox(Index3(200, -100, -100), Index3(210, 100, 100), VoxelState::kOccupied);
  RayGainParams params;
  params.fov_h_rad = params.fov_v_rad = 4.0 * std::numbers::pi / 180.0;
  const SensorPose pose{Eigen::Vector3d(0.00341796875, 0.00146484375, 0.00244140625), 0.0};
  const std::uint64_t g = rayCastGain(s, pose, params);
  EXPECT_GT(g, 0u);
  EXPECT_EQ(g, referenceGain(s, pose, params).distinct);
}

TEST(RayGain, OccupiedOrFarOriginGivesZero) {
  VoxelStore s(0.1);
  s.setState(Index3(0, 0, 0), VoxelState::kOccupied);
  EXPECT_EQ(rayCastGain(s, {kOrigin, 0.0}), 0u);
  EXPECT_EQ(rayCastGain(s, {Eigen::Vector3d(1e7, 0, 0), 0.0}), 0u);  // outside OctoMap's key range
}

TEST(RayGain, RejectsBadParameters) {
  const VoxelStore s(0.1);
  auto expectNamed = [&](const RayGainParams& p, const SensorPose& pose, const std::string& name) {
    try {
      (void)rayCastGain(s, pose, p);
      ADD_FAILURE() << name << " accepted";
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  const SensorPose ok{kOrigin, 0.0};
  RayGainParams p;
  p.fov_h_rad = 0.0;
  expectNamed(p, ok, "fov_h_rad");
  p = {};
  p.fov_v_rad = 4.0;
  expectNamed(p, ok, "fov_v_rad");
  p = {};
  p.range_m = -1.0;
  expectNamed(p, ok, "range_m");
  p = {};
  p.ray_spacing_rad = std::nan("");
  expectNamed(p, ok, "ray_spacing_rad");
  p.ray_spacing_rad = 1e-6;
  expectNamed(p, ok, "ray_spacing_rad");
  expectNamed({}, {Eigen::Vector3d(NAN, 0, 0), 0.0}, "position_m");
}

std::vector<SensorPose> posesAtFreeVoxels(const VoxelStore& s, std::size_t n) {
  std::vector<SensorPose> poses;
  const std::size_t stride = std::max<std::size_t>(1, s.blockCount() / n);
  for (std::size_t slot = 0; slot < s.blockCount() && poses.size() < n; slot += stride) {
    const VoxelBlock& b = s.block(slot);
    for (int l = 0; l < kBlockVoxels; ++l) {
      if (b.state(l) != VoxelState::kFree) continue;
      // Off-centre, so that no ray runs along cell edges.
      const Eigen::Vector3d off = Eigen::Vector3d(0.123, -0.217, 0.071) * s.resolution();
      poses.push_back({s.centre(b.voxelIndex(l)) + off,
                       0.37 * static_cast<double>(poses.size())});
      break;
    }
  }
  return poses;
}

TEST(RayGain, BatchEqualsSinglePosesForAnyThreadCount) {
  const VoxelStore s = randomScene(5);
  const std::vector<SensorPose> poses = posesAtFreeVoxels(s, 24);
  ASSERT_GE(poses.size(), 8u);
  std::vector<std::uint64_t> one, two;
  tbb::task_arena(1).execute([&] { one = rayCastGains(s, poses); });
  tbb::task_arena(2).execute([&] { two = rayCastGains(s, poses); });
  EXPECT_EQ(one, two);
  EXPECT_EQ(one, rayCastGains(s, poses, {}, false));
  for (std::size_t i = 0; i < poses.size(); ++i) EXPECT_EQ(one[i], rayCastGain(s, poses[i])) << i;
}

TEST(RayGain, RealMapsMatchReference) {
  for (const std::string& name : test::selectedRealMapNames()) {
    SURFRONT_DATA_OR_SKIP(path, "maps/" + name);
    const LoadedMap map = loadMap(path);
    const std::vector<SensorPose> poses = posesAtFreeVoxels(map.store, 32);
    ASSERT_FALSE(poses.empty()) << name;
    const std::vector<std::uint64_t> gains = rayCastGains(map.store, poses);
    std::vector<std::uint64_t> one;
    tbb::task_arena(1).execute([&] { one = rayCastGains(map.store, poses); });
    EXPECT_EQ(gains, one) << name;
    for (std::size_t i = 0; i < 2 && i < poses.size(); ++i) {
      EXPECT_EQ(gains[i], referenceGain(map.store, poses[i], {}).distinct) << name << " pose " << i;
    }
  }
}

}  // namespace
}  // namespace surfront
