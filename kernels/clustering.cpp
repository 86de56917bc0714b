#include <surfront/kernels/clustering.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>

#include <tbb/blocked_range.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/kernels/internal/cluster_tiles.h>

namespace surfront {

using detail::ClusterGeometry;
using detail::FrontierHash;
using detail::PatchStatsOp;
using detail::TileClusterOp;
using detail::TilePatches;

void validateClusterParams(const ClusterParams& params, double resolution_m) {
  const double r = params.radius_m;
  if (!std::isfinite(r) || !(r > 0.0)) {
    throw ParameterError("ClusterParams::radius_m must be a finite positive number of metres, got " +
                         std::to_string(r));
  }
  if (r / resolution_m > kMaxClusterRadiusVoxels) {
    throw ParameterError("ClusterParams::radius_m = " + std::to_string(r) + " m is " +
                         std::to_string(r / resolution_m) + " voxels at resolution " +
                         std::to_string(resolution_m) + " m; at most " +
                         std::to_string(kMaxClusterRadiusVoxels) + " voxels are supported");
  }
}

std::vector<FrontierPatch> clusterFrontiers(const VoxelStore& store,
                                            const std::vector<Index3>& frontier,
                                            const ClusterParams& params, bool threaded) {
  validateClusterParams(params, store.resolution());
  if (frontier.size() >= std::numeric_limits<std::uint32_t>::max()) {
    throw ParameterError("clusterFrontiers: more than 2^32 - 2 frontier voxels");
  }
  // Tiles of one colour are one tile apart; tiles of at least 2 * reach voxels keep their claim
  // regions (tile + reach) disjoint.
  const ClusterGeometry g(params.radius_m, store.resolution());
  FrontierHash hash(frontier, g.tile_blocks);

  std::array<std::vector<std::uint32_t>, 8> by_colour;
  for (std::size_t t = 0; t < hash.tileCount(); ++t) {
    const Index3& c = hash.tile(t);
    by_colour[detail::tileColour(c)].push_back(static_cast<std::uint32_t>(t));
  }

  std::vector<TilePatches> tile_patches(hash.tileCount());
  const TileClusterOp op{&frontier, &hash, g.tile_blocks, g.ring, g.reach, g.radius2};
  for (const auto& tiles : by_colour) {
    auto run = [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) op(tiles[i], &tile_patches[tiles[i]]);
    };
    const tbb::blocked_range<std::size_t> all(0, tiles.size(), 4);
    if (threaded) {
      parallelFor(all, run);
    } else {
      run(all);
    }
  }

  // Output order: colour, tile, seed. Each tile's first patch id by a prefix sum, so the patches are
  // built in parallel.
  std::vector<std::uint32_t> order;
  order.reserve(hash.tileCount());
  for (const auto& tiles : by_colour) order.insert(order.end(), tiles.begin(), tiles.end());
  std::vector<std::size_t> first(order.size() + 1, 0);
  for (std::size_t k = 0; k < order.size(); ++k)
    first[k + 1] = first[k] + tile_patches[order[k]].ends.size();
  std::vector<FrontierPatch> patches(first.back());
  const PatchStatsOp stats{store.resolution()};
  auto build = [&](const tbb::blocked_range<std::size_t>& r) {
    VoxelAccessor acc(store);
    for (std::size_t k = r.begin(); k != r.end(); ++k) {
      const TilePatches& tp = tile_patches[order[k]];
      std::uint32_t begin = 0;
      for (std::size_t j = 0; j < tp.ends.size(); ++j) {
        FrontierPatch& p = patches[first[k] + j];
        p.id = static_cast<std::uint32_t>(first[k] + j);
        p.voxels.reserve(tp.ends[j] - begin);
        for (std::uint32_t i = begin; i < tp.ends[j]; ++i) p.voxels.push_back(frontier[tp.ids[i]]);
        begin = tp.ends[j];
        stats(acc, &p);
      }
    }
  };
  const tbb::blocked_range<std::size_t> all(0, order.size(), 8);
  if (threaded) {
    parallelFor(all, build);
  } else {
    build(all);
  }
  return patches;
}

}  // namespace surfront
