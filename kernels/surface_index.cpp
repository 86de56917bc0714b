#include "surface_index.h"

#include <stdexcept>
#include <string>

#include "../engine/error.h"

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

VoxelSet selectVoxels(const SurfaceNormals& normals, const std::vector<std::uint8_t>& flags) {
  VoxelSet out;
  std::size_t count = 0;
  for (auto f : flags) count += f != 0;
  out.voxels.reserve(count);
  out.normals.reserve(count);
  for (std::size_t i = 0; i < flags.size(); ++i) {
    if (flags[i] == 0) continue;
    out.voxels.push_back(normals.voxels[i]);
    out.normals.push_back(normals.normals[i]);
  }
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

}  // namespace surfront
