#include <surfront/visibility/ray_gain.h>

#include <climits>
#include <cmath>
#include <string>

#include <tbb/blocked_range.h>
#include <tsl/robin_set.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/map/voxel_traversal.h>

namespace surfront {

namespace {

// Dense cubes up to 2 MiB: at 0.1 m and 3.5 m the cube is 73^3 bits (48 KiB), cleared once per pose.
constexpr std::size_t kMaxDenseBits = std::size_t{1} << 24;

// The distinct voxels one pose's rays have counted: a bit cube around the sensor's cell, where every
// cell a ray reaches within range lies, and a hash set for cells outside it (only float rounding at the
// range's edge could put one there) or for all cells when the cube would be too large to clear per
// pose (fine resolutions).
class VisitedSet {
 public:
  void reset(const Index3& centre, int half) {
    const std::size_t side = 2 * static_cast<std::size_t>(half) + 1;
    side_ = side * side * side <= kMaxDenseBits ? static_cast<int>(side) : 0;
    lo_ = centre - Index3::Constant(half);
    const std::size_t bits = static_cast<std::size_t>(side_) * side_ * side_;
    bits_.assign((bits + 63) / 64, 0);
    overflow_.clear();
  }
  // True when v was not in the set.
  bool insert(const Index3& v) {
    const Index3 d = v - lo_;
    if (d.x() >= 0 && d.y() >= 0 && d.z() >= 0 && d.x() < side_ && d.y() < side_ && d.z() < side_) {
      const std::size_t i =
          (static_cast<std::size_t>(d.z()) * side_ + static_cast<std::size_t>(d.y())) * side_ + d.x();
      const std::uint64_t bit = std::uint64_t{1} << (i & 63);
      if (bits_[i >> 6] & bit) return false;
      bits_[i >> 6] |= bit;
      return true;
    }
    return overflow_.insert(packBlockIndex(v)).second;
  }

 private:
  Index3 lo_ = Index3::Zero();
  int side_ = 0;
  std::vector<std::uint64_t> bits_;
  tsl::robin_set<std::uint64_t, BlockKeyHash> overflow_;
};

// The store's blocks around one pose, each looked up in the hash map once per pose rather than at
// every ray's crossing into it (the rays of a pose cross the same few hundred blocks over and over).
class BlockCache {
 public:
  void reset(const VoxelStore& store, const Index3& centre_block, int half_blocks) {
    store_ = &store;
    side_ = 2 * half_blocks + 1;
    lo_ = centre_block - Index3::Constant(half_blocks);
    const std::size_t n = static_cast<std::size_t>(side_) * side_ * side_;
    if (stamps_.size() != n) {
      stamps_.assign(n, 0);
      blocks_.assign(n, nullptr);
      generation_ = 0;
    }
    if (++generation_ == 0) {  // wrapped: forget every entry
      std::fill(stamps_.begin(), stamps_.end(), 0);
      generation_ = 1;
    }
  }
  [[nodiscard]] const VoxelBlock* find(const Index3& block) {
    const Index3 d = block - lo_;
    if (d.x() < 0 || d.y() < 0 || d.z() < 0 || d.x() >= side_ || d.y() >= side_ || d.z() >= side_) {
      return store_->findBlock(block);
    }
    const std::size_t i = (static_cast<std::size_t>(d.z()) * side_ + static_cast<std::size_t>(d.y())) * side_ + d.x();
    if (stamps_[i] != generation_) {
      stamps_[i] = generation_;
      blocks_[i] = store_->findBlock(block);
    }
    return blocks_[i];
  }

 private:
  const VoxelStore* store_ = nullptr;
  Index3 lo_ = Index3::Zero();
  int side_ = 0;
  std::uint32_t generation_ = 0;
  std::vector<std::uint32_t> stamps_;
  std::vector<const VoxelBlock*> blocks_;
};

[[nodiscard]] int anglesFor(double fov, double spacing) {
  // The tolerance keeps a field of view that is an exact multiple of the spacing from gaining a ray.
  return static_cast<int>(std::ceil(fov / spacing - 1e-9)) + 1;
}

// The grid at yaw 0. Every pose's grid is this one rotated about z, so all yaws share one rounding.
[[nodiscard]] std::vector<Eigen::Vector3d> baseGrid(const RayGainParams& p) {
  const int nh = anglesFor(p.fov_h_rad, p.ray_spacing_rad);
  const int nv = anglesFor(p.fov_v_rad, p.ray_spacing_rad);
  std::vector<Eigen::Vector3d> dirs;
  dirs.reserve(static_cast<std::size_t>(nh) * static_cast<std::size_t>(nv));
  for (int j = 0; j < nv; ++j) {
    const double el = -0.5 * p.fov_v_rad + p.fov_v_rad * j / (nv - 1);
    for (int i = 0; i < nh; ++i) {
      const double az = -0.5 * p.fov_h_rad + p.fov_h_rad * i / (nh - 1);
      dirs.emplace_back(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
    }
  }
  return dirs;
}

[[nodiscard]] Eigen::Vector3d rotateYaw(const Eigen::Vector3d& d, double c, double s) {
  return Eigen::Vector3d(c * d.x() - s * d.y(), s * d.x() + c * d.y(), d.z());
}

void validatePose(const SensorPose& pose) {
  if (!pose.position_m.allFinite() || !std::isfinite(pose.yaw_rad)) {
    throw ParameterError("SensorPose: position_m and yaw_rad must be finite");
  }
}

// The cells traverseCastRay(origin, direction, resolution, range_m, visit) visits, the same DDA step
// for step (detail::OctomapDda, ddaChoose, ddaAdvance), with two shortcuts that do not change which
// cells are visited:
// - the range test is skipped while the cell's centre is certainly within range: the cell is entered
//   at ray length t (the DDA's crossing distance), so its centre lies within t + sqrt(3)/2 res of the
//   origin; below `safe_t` (range minus that half diagonal and a margin far above float rounding)
//   castRay's test cannot fail;
// - the block is looked up only when a step crosses into another block.
// Stops at the first Occupied cell; calls unknown(cell) for each Unknown cell visited.
template <class OnUnknown>
void castGainRay(BlockCache& blocks, const Eigen::Vector3f& origin, const Index3& start,
                 const VoxelBlock* start_block, const Eigen::Vector3f& direction, double resolution,
                 double range_m, double safe_t, OnUnknown&& unknown) {
  // The origin's cell (castRay visits it whatever the range).
  {
    const int local = localIndexOf(start);
    if (start_block != nullptr && start_block->occupied.test(local)) return;
    if (start_block == nullptr || !start_block->known.test(local)) unknown(start);
  }
  const Eigen::Vector3f dir = octomapNormalized(direction);
  detail::OctomapDda dda;
  dda.init<false>(start, origin, dir, resolution);
  if (!dda.moving()) return;
  const double max_range_sq = range_m * range_m;
  const VoxelBlock* block = start_block;
  // The DDA's state and constants as local copies, which the compiler keeps in registers.
  detail::DdaRegisters<double, int> s = dda.registers();
  const detail::DdaIncrements<double, int> k = dda.increments();
  const int step[3] = {k.sx, k.sy, k.sz};
  int key_limit[3];    // the cell from which a step leaves the key range
  int entry_local[3];  // the local coordinate a step into another block arrives at
  for (int a = 0; a < 3; ++a) {
    key_limit[a] = step[a] < 0 ? kMinVoxelIndex : (step[a] > 0 ? kMaxVoxelIndex : INT_MIN);
    entry_local[a] = dir[a] > 0.0f ? 0 : kBlockSide - 1;
  }
  for (;;) {
    detail::DdaChoice<double> c;
    detail::ddaChoose(s, &c);
    const int axis = detail::axisOf(c);
    if ((c.on_x ? s.cx : (c.on_y ? s.cy : s.cz)) == key_limit[axis]) return;  // would leave the key range
    detail::ddaAdvance(&s, c, k);
    const Index3 cell(s.cx, s.cy, s.cz);
    if (!(c.t_enter < safe_t) && octomapBeyondRange(octomapCentre(cell, resolution), origin, max_range_sq)) return;
    if (((c.on_x ? s.cx : (c.on_y ? s.cy : s.cz)) & (kBlockSide - 1)) == entry_local[axis]) {  // into another block
      block = blocks.find(blockIndexOf(cell));
    }
    if (block == nullptr) {
      unknown(cell);
      continue;
    }
    const int local = localIndexOf(cell);
    if (!block->known.test(local)) {
      unknown(cell);
    } else if (block->occupied.test(local)) {
      return;
    }
  }
}

// One pose's gain. `visited` and `blocks` are the calling task's own.
struct PoseGainOp {
  const std::vector<Eigen::Vector3d>* base;
  double resolution_m;
  double range_m;
  int half;  // half width of the visited cube, in voxels

  [[nodiscard]] std::uint64_t operator()(const VoxelStore& store, VisitedSet& visited, BlockCache& blocks,
                                         const SensorPose& pose) const {
    const Eigen::Vector3f origin = pose.position_m.cast<float>();
    Index3 origin_cell;
    if (!octomapIndexChecked(origin, resolution_m, &origin_cell)) return 0;
    visited.reset(origin_cell, half);
    blocks.reset(store, blockIndexOf(origin_cell), (half + kBlockSide - 1) / kBlockSide + 1);
    const VoxelBlock* origin_block = blocks.find(blockIndexOf(origin_cell));
    // Margin for the float rounding of the cell centres and differences (relative to the
    // coordinates' magnitude) and of the normalised direction: far above both.
    const double magnitude = static_cast<double>(origin.cwiseAbs().maxCoeff()) + range_m;
    const double safe_t = range_m - 0.8661 * resolution_m - 0.01 * resolution_m - 1e-5 * magnitude;
    const double c = std::cos(pose.yaw_rad), s = std::sin(pose.yaw_rad);
    std::uint64_t gain = 0;
    auto unknown = [&](const Index3& v) {
      if (visited.insert(v)) ++gain;
    };
    for (const Eigen::Vector3d& d : *base) {
      castGainRay(blocks, origin, origin_cell, origin_block, rotateYaw(d, c, s).cast<float>(), resolution_m, range_m,
                  safe_t, unknown);
    }
    return gain;
  }
};

[[nodiscard]] PoseGainOp makeOp(const VoxelStore& store, const RayGainParams& params,
                                const std::vector<Eigen::Vector3d>* base) {
  // A visited cell's centre is within range of the position, so it is within range / resolution + 1
  // cells of the position's cell on each axis; one more absorbs float rounding.
  const int half = static_cast<int>(std::ceil(params.range_m / store.resolution())) + 2;
  return PoseGainOp{base, store.resolution(), params.range_m, half};
}

}  // namespace

void validateRayGainParams(const RayGainParams& p) {
  auto fail = [](const std::string& name, const std::string& what, double v) {
    throw ParameterError("RayGainParams::" + name + " " + what + ", got " + std::to_string(v));
  };
  if (!std::isfinite(p.fov_h_rad) || !(p.fov_h_rad > 0.0) || p.fov_h_rad > 2.0 * std::numbers::pi) {
    fail("fov_h_rad", "must be in (0, 2 pi] radians", p.fov_h_rad);
  }
  if (!std::isfinite(p.fov_v_rad) || !(p.fov_v_rad > 0.0) || !(p.fov_v_rad < std::numbers::pi)) {
    fail("fov_v_rad", "must be in (0, pi) radians", p.fov_v_rad);
  }
  if (!std::isfinite(p.range_m) || !(p.range_m > 0.0)) {
    fail("range_m", "must be a finite positive number of metres", p.range_m);
  }
  if (!std::isfinite(p.ray_spacing_rad) || !(p.ray_spacing_rad > 0.0)) {
    fail("ray_spacing_rad", "must be a finite positive angle in radians", p.ray_spacing_rad);
  }
  const double rays = (std::ceil(p.fov_h_rad / p.ray_spacing_rad) + 1) *
                      (std::ceil(p.fov_v_rad / p.ray_spacing_rad) + 1);
  if (rays > static_cast<double>(kMaxGainRays)) {
    fail("ray_spacing_rad", "gives more than " + std::to_string(kMaxGainRays) + " rays",
         p.ray_spacing_rad);
  }
}

std::vector<Eigen::Vector3d> gainRayDirections(double yaw_rad, const RayGainParams& params) {
  validateRayGainParams(params);
  std::vector<Eigen::Vector3d> dirs = baseGrid(params);
  const double c = std::cos(yaw_rad), s = std::sin(yaw_rad);
  for (Eigen::Vector3d& d : dirs) d = rotateYaw(d, c, s);
  return dirs;
}

std::uint64_t rayCastGain(const VoxelStore& store, const SensorPose& pose,
                          const RayGainParams& params) {
  validateRayGainParams(params);
  validatePose(pose);
  const std::vector<Eigen::Vector3d> base = baseGrid(params);
  VisitedSet visited;
  BlockCache blocks;
  return makeOp(store, params, &base)(store, visited, blocks, pose);
}

std::vector<std::uint64_t> rayCastGains(const VoxelStore& store,
                                        const std::vector<SensorPose>& poses,
                                        const RayGainParams& params, bool threaded) {
  validateRayGainParams(params);
  for (const SensorPose& p : poses) validatePose(p);
  const std::vector<Eigen::Vector3d> base = baseGrid(params);
  const PoseGainOp op = makeOp(store, params, &base);
  std::vector<std::uint64_t> gains(poses.size(), 0);
  auto run = [&](const tbb::blocked_range<std::size_t>& r) {
    VisitedSet visited;
    BlockCache blocks;
    for (std::size_t i = r.begin(); i != r.end(); ++i) gains[i] = op(store, visited, blocks, poses[i]);
  };
  const tbb::blocked_range<std::size_t> all(0, poses.size(), 1);
  if (threaded) {
    parallelFor(all, run);
  } else {
    run(all);
  }
  return gains;
}

}  // namespace surfront
