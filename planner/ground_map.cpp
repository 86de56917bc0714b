#include <surfront/planner/ground_map.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <climits>
#include <cmath>
#include <limits>
#include <string>

#include <tbb/blocked_range.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>

namespace surfront {

namespace {

// A cell is infinitely far from a feature; large enough to lose every min, small enough not to
// overflow when a squared offset is added.
constexpr std::int64_t kFar = std::int64_t{1} << 60;

// Squared distance transform of one line in place (Felzenszwalb & Huttenlocher 2012, Alg. 1), on
// integer values. v and z are scratch buffers of n and n + 1 entries.
void transformLine(std::int64_t* f, int n, std::int64_t stride, std::vector<std::int64_t>& d,
                   std::vector<int>& v, std::vector<double>& z) {
  d.resize(n);
  v.resize(n);
  z.resize(n + 1);
  int k = -1;
  for (int q = 0; q < n; ++q) {
    const std::int64_t fq = f[q * stride];
    if (fq >= kFar) continue;  // no parabola from an empty cell
    const double fqd = static_cast<double>(fq) + static_cast<double>(q) * q;
    double s = 0;
    while (k >= 0) {
      const int p = v[k];
      const double fpd = static_cast<double>(f[p * stride]) + static_cast<double>(p) * p;
      s = (fqd - fpd) / (2.0 * (q - p));
      if (s > z[k]) break;
      --k;
    }
    ++k;
    v[k] = q;
    z[k] = k == 0 ? -std::numeric_limits<double>::infinity() : s;
    z[k + 1] = std::numeric_limits<double>::infinity();
  }
  if (k < 0) return;  // the line has no finite value: stays far
  int j = 0;
  for (int q = 0; q < n; ++q) {
    while (z[j + 1] < q) ++j;
    const std::int64_t dq = q - v[j];
    d[q] = dq * dq + f[v[j] * stride];
  }
  for (int q = 0; q < n; ++q) f[q * stride] = d[q];
}

}  // namespace

std::vector<std::int64_t> squaredDistanceTransform(const std::vector<std::uint8_t>& feature, int width,
                                                   int height, bool threaded) {
  std::vector<std::int64_t> g(feature.size());
  for (std::size_t i = 0; i < feature.size(); ++i) g[i] = feature[i] ? 0 : kFar;
  auto columns = [&](const tbb::blocked_range<int>& r) {
    std::vector<std::int64_t> d;
    std::vector<int> v;
    std::vector<double> z;
    for (int x = r.begin(); x != r.end(); ++x) transformLine(g.data() + x, height, width, d, v, z);
  };
  auto rows = [&](const tbb::blocked_range<int>& r) {
    std::vector<std::int64_t> d;
    std::vector<int> v;
    std::vector<double> z;
    for (int y = r.begin(); y != r.end(); ++y)
      transformLine(g.data() + static_cast<std::int64_t>(y) * width, width, 1, d, v, z);
  };
  if (threaded) {
    parallelFor(tbb::blocked_range<int>(0, width, 16), columns);
    parallelFor(tbb::blocked_range<int>(0, height, 16), rows);
  } else {
    columns(tbb::blocked_range<int>(0, width));
    rows(tbb::blocked_range<int>(0, height));
  }
  for (auto& x : g)
    if (x >= kFar) x = -1;
  return g;
}

void validateGroundMapParams(const GroundMapParams& p) {
  if (!std::isfinite(p.floor_z_m)) throw ParameterError("ground.floor_z_m: must be finite");
  if (!std::isfinite(p.step_height_m) || p.step_height_m < 0)
    throw ParameterError("robot.step_height_m: must be finite and >= 0");
  if (!std::isfinite(p.unknown_clearance_m) || p.unknown_clearance_m < 0)
    throw ParameterError("ground.unknown_clearance_m: must be finite and >= 0");
  if (!std::isfinite(p.robot_height_m) || p.robot_height_m <= p.step_height_m)
    throw ParameterError("robot.height_m: must be finite and above robot.step_height_m");
  const Eigen::AlignedBox2d& r = p.region;
  if (!r.isEmpty() && !(r.min().allFinite() && r.max().allFinite()))
    throw ParameterError("ground.region: the bounds must be finite (an empty box is unbounded)");
}

namespace {

// VoxelStore::knownBounds from the mask words instead of voxel by voxel: the same box.
bool knownBoundsFast(const VoxelStore& store, Index3* lo, Index3* hi) {
  bool any = false;
  Index3 a = Index3::Constant(INT32_MAX), e = Index3::Constant(INT32_MIN);
  store.forEachBlock(
      [&](const VoxelBlock& b, std::size_t) {
        std::uint64_t m = 0;
        int z0 = -1, z1 = -1;
        for (int z = 0; z < kMaskWords; ++z) {
          const std::uint64_t w = b.known.words[z];
          if (w == 0) continue;
          m |= w;
          if (z0 < 0) z0 = z;
          z1 = z;
        }
        if (m == 0) return;
        const int y0 = std::countr_zero(m) >> 3, y1 = (63 - std::countl_zero(m)) >> 3;
        std::uint64_t x = m | (m >> 32);
        x |= x >> 16;
        x |= x >> 8;
        x &= 0xFF;
        const int x0 = std::countr_zero(x), x1 = 63 - std::countl_zero(x);
        const Index3 base = b.index * kBlockSide;
        a = a.cwiseMin(base + Index3(x0, y0, z0));
        e = e.cwiseMax(base + Index3(x1, y1, z1));
        any = true;
      },
      false);
  if (any) {
    *lo = a;
    *hi = e;
  }
  return any;
}

// estimateFloorZ over the known bounds [lo, hi]: per block and slice, the occupied voxels whose
// upper neighbour (the next slice, or the block above's first) is known Free.
bool estimateFloorZIn(const VoxelStore& store, const Index3& lo, const Index3& hi, double* floor_z_m) {
  const int layers = hi.z() - lo.z() + 1;
  std::vector<std::atomic<std::uint64_t>> hist(static_cast<std::size_t>(layers));
  store.forEachBlock([&](const VoxelBlock& b, std::size_t) {
    if (!b.occupied.any()) return;
    const VoxelBlock* above = nullptr;
    bool looked = false;
    for (int z = 0; z < kMaskWords; ++z) {
      const std::uint64_t occ = b.occupied.words[z];
      if (occ == 0) continue;
      std::uint64_t free_above = 0;
      if (z + 1 < kMaskWords) {
        free_above = b.known.words[z + 1] & ~b.occupied.words[z + 1];
      } else {
        if (!looked) {
          above = store.findBlock(b.index + Index3(0, 0, 1));
          looked = true;
        }
        if (above != nullptr) free_above = above->known.words[0] & ~above->occupied.words[0];
      }
      const int n = std::popcount(occ & free_above);
      if (n > 0) {
        hist[b.index.z() * kBlockSide + z - lo.z()].fetch_add(static_cast<std::uint64_t>(n),
                                                            std::memory_order_relaxed);
      }
    }
  });
  std::uint64_t best = 0;
  int best_z = 0;
  for (int i = 0; i < layers; ++i) {
    const std::uint64_t c = hist[i].load();
    if (c > best) {
      best = c;
      best_z = lo.z() + i;
    }
  }
  if (best == 0) return false;
  *floor_z_m = (best_z + 1) * store.resolution();
  return true;
}

}  // namespace

std::pair<int, int> bandLayers(double floor_z_m, double step_height_m, double robot_height_m, double resolution_m) {
  // The tolerance keeps a bound that is a multiple of the resolution from flipping with rounding.
  return {static_cast<int>(std::floor((floor_z_m + step_height_m) / resolution_m + 1e-9)),
          static_cast<int>(std::floor((floor_z_m + robot_height_m) / resolution_m + 1e-9))};
}

bool estimateFloorZ(const VoxelStore& store, double* floor_z_m) {
  Index3 lo, hi;
  if (!knownBoundsFast(store, &lo, &hi)) return false;
  return estimateFloorZIn(store, lo, hi, floor_z_m);
}

GroundMap::GroundMap(const VoxelStore& store, const GroundMapParams& params, bool threaded)
    : resolution_m_(store.resolution()),
      floor_z_m_(params.floor_z_m),
      region_(params.region),
      unknown_clearance_m_(params.unknown_clearance_m) {
  validateGroundMapParams(params);
  Index3 lo, hi;
  const bool known = knownBoundsFast(store, &lo, &hi);
  if (params.estimate_floor && known) floor_estimated_ = estimateFloorZIn(store, lo, hi, &floor_z_m_);
  if (!known) return;
  origin_ = Eigen::Vector2i(lo.x() - 1, lo.y() - 1);
  width_ = hi.x() - lo.x() + 3;
  height_ = hi.y() - lo.y() + 3;
  const double res = resolution_m_;
  // Plain ints, not a structured binding: the lambda below captures them (clang 14 cannot).
  const std::pair<int, int> layers = bandLayers(floor_z_m_, params.step_height_m, params.robot_height_m, res);
  const int z_lo = layers.first, z_hi = layers.second;
  const int band = std::max(0, z_hi - z_lo + 1);
  const std::size_t n = static_cast<std::size_t>(width_) * height_;
  std::vector<std::uint8_t> obstacle(n, 0);
  std::vector<std::uint16_t> free_count(n, 0);
  // The floor voxel layer: the one holding the floor surface, or just below it when the surface lies
  // on a layer boundary (a return is mapped into the surface it hit).
  const int z_floor = static_cast<int>(std::floor(floor_z_m_ / res - 1e-6));
  std::vector<std::uint8_t> floor_seen(params.seen_floor_traversable ? n : 0, 0);
  const int bz_lo = z_lo >> kBlockBits, bz_hi = z_hi >> kBlockBits;
  // Blocks of one column at different z write the same cells: atomic updates keep it exact. Word by
  // word: mask word lz is the block's slice at z = lz, bit lx + 8 ly.
  store.forEachBlock(
      [&](const VoxelBlock& b, std::size_t) {
        const int cx0 = b.index.x() * kBlockSide - origin_.x();
        const int cy0 = b.index.y() * kBlockSide - origin_.y();
        if (!floor_seen.empty() && b.index.z() == (z_floor >> kBlockBits)) {
          // Each cell of the layer belongs to this block alone.
          for (std::uint64_t m = b.occupied.words[z_floor & (kBlockSide - 1)]; m != 0; m &= m - 1) {
            const int bit = std::countr_zero(m);
            floor_seen[static_cast<std::size_t>(cy0 + (bit >> 3)) * width_ + (cx0 + (bit & 7))] = 1;
          }
        }
        if (band == 0 || b.index.z() < bz_lo || b.index.z() > bz_hi) return;
        for (int lz = 0; lz < kBlockSide; ++lz) {
          const int z = b.index.z() * kBlockSide + lz;
          if (z < z_lo || z > z_hi) continue;
          const std::uint64_t k = b.known.words[lz], o = b.occupied.words[lz];
          for (std::uint64_t m = o; m != 0; m &= m - 1) {
            const int bit = std::countr_zero(m);
            const std::size_t i = static_cast<std::size_t>(cy0 + (bit >> 3)) * width_ + (cx0 + (bit & 7));
            std::atomic_ref<std::uint8_t>(obstacle[i]).store(1, std::memory_order_relaxed);
          }
          for (std::uint64_t m = k & ~o; m != 0; m &= m - 1) {
            const int bit = std::countr_zero(m);
            const std::size_t i = static_cast<std::size_t>(cy0 + (bit >> 3)) * width_ + (cx0 + (bit & 7));
            std::atomic_ref<std::uint16_t>(free_count[i]).fetch_add(1, std::memory_order_relaxed);
          }
        }
      },
      threaded);
  cells_.assign(n, static_cast<std::uint8_t>(GroundCell::kUnknown));
  for (std::size_t i = 0; i < n; ++i) {
    // Every band voxel known Free: a column with an Unknown voxel may hide a table top or a shelf.
    if (obstacle[i]) cells_[i] = static_cast<std::uint8_t>(GroundCell::kObstacle);
    else if (band > 0 && free_count[i] == band) cells_[i] = static_cast<std::uint8_t>(GroundCell::kTraversable);
    else if (band > 0 && !floor_seen.empty() && floor_seen[i]) cells_[i] = static_cast<std::uint8_t>(GroundCell::kTraversable);
  }
  dist2_ = squaredDistanceTransform(obstacle, width_, height_, threaded);
  if (unknown_clearance_m_ > 0.0) {
    std::vector<std::uint8_t> unknown(n);
    for (std::size_t i = 0; i < n; ++i) unknown[i] = cells_[i] == static_cast<std::uint8_t>(GroundCell::kUnknown);
    unknown_dist2_ = squaredDistanceTransform(unknown, width_, height_, threaded);
  }
}

Eigen::Vector2i GroundMap::cellOf(double x_m, double y_m) const {
  return Eigen::Vector2i(static_cast<int>(std::floor(x_m / resolution_m_)) - origin_.x(),
                         static_cast<int>(std::floor(y_m / resolution_m_)) - origin_.y());
}

Eigen::Vector2d GroundMap::cellCentre(int cx, int cy) const {
  return Eigen::Vector2d((cx + origin_.x() + 0.5) * resolution_m_, (cy + origin_.y() + 0.5) * resolution_m_);
}

double GroundMap::clearance(int cx, int cy) const {
  const std::int64_t d2 = dist2_[linear(cx, cy)];
  if (d2 < 0) return std::numeric_limits<double>::infinity();
  return std::sqrt(static_cast<double>(d2)) * resolution_m_;
}

double GroundMap::unknownClearance(int cx, int cy) const {
  const std::int64_t d2 = unknown_dist2_.empty() ? -1 : unknown_dist2_[linear(cx, cy)];
  if (d2 < 0) return std::numeric_limits<double>::infinity();
  return std::sqrt(static_cast<double>(d2)) * resolution_m_;
}

bool GroundMap::inRegion(int cx, int cy) const {
  return region_.isEmpty() || region_.contains(cellCentre(cx, cy));
}

bool GroundMap::inCFree(int cx, int cy, double radius_m) const {
  if (!inside(cx, cy) || cell(cx, cy) != GroundCell::kTraversable || !inRegion(cx, cy)) return false;
  // Compare in cells^2, exactly, so a radius that is a whole number of cells is not lost to rounding.
  const auto clear = [this](std::int64_t d2, double radius) {
    const double r = radius / resolution_m_;
    return d2 < 0 || static_cast<double>(d2) >= r * r - 1e-9;
  };
  if (unknown_clearance_m_ > 0.0 && !clear(unknown_dist2_[linear(cx, cy)], unknown_clearance_m_)) return false;
  return clear(dist2_[linear(cx, cy)], radius_m);
}

}  // namespace surfront
