#include <surfront/kernels/internal/surface_index.h>

#include <algorithm>
#include <atomic>
#include <stdexcept>
#include <string>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>

namespace surfront {

NeighborTables::NeighborTables() {
  for (int k = 0; k < 26; ++k) {
    const auto& o = kNeighborOffsets[k];
    offsets[k] = Eigen::Vector3f(static_cast<float>(o[0]), static_cast<float>(o[1]), static_cast<float>(o[2]));
    len2[k] = offsets[k].squaredNorm();
    len[k] = std::sqrt(len2[k]);
    inv_len[k] = 1.0f / len[k];
  }
}

const NeighborTables kNeighborTables;

void checkNormalsMatch(const VoxelStore& store, const SurfaceNormals& normals, const char* caller) {
  const auto& exposed = store.exposedVoxels();
  const std::size_t n = exposed.size();
  const bool ok = normals.voxels.size() == n && normals.normals.size() == n && normals.valid.size() == n &&
                  (n == 0 || (normals.voxels.front() == exposed.front() && normals.voxels.back() == exposed.back()));
  if (!ok) {
    throw ParameterError(std::string(caller) +
                         ": normals do not belong to the store's current exposed voxels (recompute them with "
                         "computeNormals after editing the store)");
  }
}

VoxelSet selectVoxels(const std::vector<Index3>& voxels, const std::vector<Eigen::Vector3f>& normals,
                      const std::vector<std::uint8_t>& flags, bool threaded) {
  // Fixed ranges of the flags: each counts its selected voxels, then copies them from its offset.
  constexpr std::size_t kRange = 16384;
  const std::size_t n = flags.size();
  const std::size_t ranges = (n + kRange - 1) / kRange;
  const auto forEachRange = [&](const auto& body) {
    forRanges(ranges, 1, threaded, [&](std::size_t first, std::size_t last) {
      for (std::size_t c = first; c < last; ++c) body(c);
    });
  };
  std::vector<std::size_t> offset(ranges + 1, 0);
  forEachRange([&](std::size_t c) {
    std::size_t count = 0;
    for (std::size_t i = c * kRange; i < std::min(n, (c + 1) * kRange); ++i) count += flags[i] != 0;
    offset[c + 1] = count;
  });
  for (std::size_t c = 0; c < ranges; ++c) offset[c + 1] += offset[c];
  VoxelSet out;
  out.voxels.resize(offset[ranges]);
  out.normals.resize(offset[ranges]);
  forEachRange([&](std::size_t c) {
    std::size_t k = offset[c];
    for (std::size_t i = c * kRange; i < std::min(n, (c + 1) * kRange); ++i) {
      if (flags[i] == 0) continue;
      out.voxels[k] = voxels[i];
      out.normals[k] = normals[i];
      ++k;
    }
  });
  return out;
}

BlockNeighborhood neighborhoodOf(const VoxelStore& store, const Index3& block_index) {
  BlockNeighborhood n;
  for (int dz = -1; dz <= 1; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx)
        n.blocks[(dx + 1) + 3 * (dy + 1) + 9 * (dz + 1)] = store.findBlock(block_index + Index3(dx, dy, dz));
  return n;
}

std::uint64_t newKernelCall() {
  static std::atomic<std::uint64_t> calls{0};
  return calls.fetch_add(1, std::memory_order_relaxed) + 1;
}

}  // namespace surfront
