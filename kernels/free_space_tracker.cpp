#include <surfront/kernels/free_space_tracker.h>

#include <algorithm>
#include <array>
#include <tuple>
#include <utility>

#include <tbb/blocked_range.h>
#include <tsl/robin_map.h>
#include <tsl/robin_set.h>

#include <surfront/core/parallel.h>
#include <surfront/kernels/internal/cluster_tiles.h>

namespace surfront {

namespace {

using detail::ClusterGeometry;
using detail::floorDiv;
using detail::FrontierHash;
using detail::PatchStatsOp;
using detail::TileClusterOp;
using detail::TilePatches;
using detail::tileColour;

// Every field but the position in the list.
[[nodiscard]] bool samePatch(const FrontierPatch& a, const FrontierPatch& b) {
  return a.p == b.p && a.n == b.n && a.nvx == b.nvx && a.voxels == b.voxels;
}

// Whether two tiles' patches claimed the same voxels in the same patches (what later tiles read).
[[nodiscard]] bool sameClaims(const std::vector<FrontierPatch>& a, const std::vector<FrontierPatch>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (a[i].voxels != b[i].voxels) return false;
  return true;
}

template <class F>
void forEachIndexIn(const Index3& lo, const Index3& hi, F&& f) {
  for (int z = lo.z(); z <= hi.z(); ++z)
    for (int y = lo.y(); y <= hi.y(); ++y)
      for (int x = lo.x(); x <= hi.x(); ++x) f(Index3(x, y, z));
}

// Grains up to which a range runs on the calling thread: a colour phase of a scan's update holds a
// few tiles, less work than handing them to the pool (two hand-offs per phase, eight phases).
constexpr std::size_t kSerialItems = 4;

// body over [0, n) in ranges of `grain`, in parallel when `threaded` and n is more than
// kSerialItems grains.
template <class Body>
void runRange(std::size_t n, std::size_t grain, bool threaded, const Body& body) {
  const tbb::blocked_range<std::size_t> all(0, n, grain);
  if (threaded && n > kSerialItems * grain) {
    parallelFor(all, body);
  } else {
    body(all);
  }
}

}  // namespace

std::string freeSpaceDifference(const FreeSpaceResult& a, const FreeSpaceResult& b) {
  if (a.frontier.size() != b.frontier.size()) {
    return "frontier: " + std::to_string(a.frontier.size()) + " voxels against " + std::to_string(b.frontier.size());
  }
  if (a.frontier != b.frontier) return "frontier: other voxels";
  if (a.patches.size() != b.patches.size()) {
    return "patches: " + std::to_string(a.patches.size()) + " against " + std::to_string(b.patches.size());
  }
  for (std::size_t i = 0; i < a.patches.size(); ++i) {
    if (a.patches[i].id != b.patches[i].id || !samePatch(a.patches[i], b.patches[i])) {
      return "patch " + std::to_string(i) + " differs";
    }
  }
  if (a.stages.size() != b.stages.size()) return "stages differ";
  for (std::size_t i = 0; i < a.stages.size(); ++i) {
    if (a.stages[i].name != b.stages[i].name || a.stages[i].count != b.stages[i].count) {
      return "stage " + a.stages[i].name + " differs";
    }
  }
  return {};
}

FreeSpaceFrontierTracker::FreeSpaceFrontierTracker(const FreeSpaceParams& params) : params_(params) {}

void FreeSpaceFrontierTracker::reset() {
  store_ = nullptr;
  version_ = 0;
  block_count_ = 0;
}

std::size_t FreeSpaceFrontierTracker::firstSlot(const VoxelStore& store, const Index3& tile, int tile_blocks) const {
  std::size_t first = SIZE_MAX;
  const Index3 lo = tile * tile_blocks;
  forEachIndexIn(lo, lo + Index3::Constant(tile_blocks - 1), [&](const Index3& b) {
    const std::int64_t s = store.findSlot(b);
    if (s >= 0 && masks_[static_cast<std::size_t>(s)].any()) first = std::min(first, static_cast<std::size_t>(s));
  });
  return first;
}

const FreeSpaceResult& FreeSpaceFrontierTracker::result() const {
  if (!assembled_) assemble();
  return result_;
}

const std::vector<std::uint64_t>& FreeSpaceFrontierTracker::patchIds() const {
  if (!assembled_) assemble();
  return ids_;
}

void FreeSpaceFrontierTracker::assemble() const {
  // The frontier as maskedVoxels writes it, from the kept block indices.
  std::vector<std::size_t> offset(masks_.size() + 1, 0);
  for (std::size_t s = 0; s < masks_.size(); ++s) offset[s + 1] = offset[s] + masks_[s].count();
  result_.frontier.resize(offset.back());
  runRange(masks_.size(), 64, threaded_, [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t slot = r.begin(); slot != r.end(); ++slot) {
      std::size_t i = offset[slot];
      const Index3 base = block_index_[slot] * kBlockSide;
      masks_[slot].forEachSet([&](int l) { result_.frontier[i++] = base + localCoords(l); });
    }
  });
  std::vector<std::tuple<int, std::size_t, const Tile*>> order;
  order.reserve(tiles_.size());
  for (const auto& [key, tile] : tiles_) order.emplace_back(tileColour(tile.coord), tile.first_slot, &tile);
  std::sort(order.begin(), order.end());
  // Assigned in place: most patches' voxel lists reuse the storage they had.
  std::size_t n = 0;
  for (const auto& entry : order) n += std::get<2>(entry)->patches.size();
  result_.patches.resize(n);
  ids_.resize(n);
  std::size_t k = 0;
  for (const auto& entry : order) {
    const Tile& t = *std::get<2>(entry);
    for (std::size_t i = 0; i < t.patches.size(); ++i, ++k) {
      result_.patches[k] = t.patches[i];
      result_.patches[k].id = static_cast<std::uint32_t>(k);
      ids_[k] = t.ids[i];
    }
  }
  assembled_ = true;
}

FreeSpaceUpdate FreeSpaceFrontierTracker::runFull(const VoxelStore& store, bool threaded) {
  FreeSpaceUpdate up;
  up.full = true;
  for (const auto& entry : tiles_) up.removed.insert(up.removed.end(), entry.second.ids.begin(), entry.second.ids.end());
  std::sort(up.removed.begin(), up.removed.end());
  threaded_ = threaded;
  StageClock clock(&up.stages);
  masks_ = freeSpaceFrontierMasks(store, threaded);
  block_index_.resize(store.blockCount());
  seen_known_.resize(store.blockCount());
  for (std::size_t s = 0; s < store.blockCount(); ++s) {
    block_index_[s] = store.block(s).index;
    seen_known_[s] = store.block(s).known;
  }
  result_.frontier = maskedVoxels(store, masks_, threaded);
  frontier_count_ = result_.frontier.size();
  clock.record("detect", result_.frontier.size());
  std::vector<FrontierPatch> patches = clusterFrontiers(store, result_.frontier, params_.cluster, threaded);
  // Each patch belongs to the tile of its seed.
  const ClusterGeometry g(params_.cluster.radius_m, store.resolution());
  tiles_.clear();
  for (FrontierPatch& p : patches) {
    const Index3 t = floorDiv(blockIndexOf(p.voxels.front()), g.tile_blocks);
    auto [it, inserted] = tiles_.try_emplace(packBlockIndex(t));
    Tile& tile = it.value();
    if (inserted) {
      tile.coord = t;
      tile.first_slot = firstSlot(store, t, g.tile_blocks);
    }
    tile.patches.push_back(std::move(p));
    tile.ids.push_back(next_id_++);
  }
  assemble();
  patch_count_ = result_.patches.size();
  clock.record("cluster", result_.patches.size());
  up.added = ids_;
  std::sort(up.added.begin(), up.added.end());
  up.changed_blocks = store.blockCount();
  up.redetected_blocks = store.blockCount();
  up.reclustered_tiles = tiles_.size();
  result_.stages = up.stages;
  result_.total_ms = up.total_ms = clock.totalMs();
  store_ = &store;
  version_ = store.version();
  block_count_ = store.blockCount();
  return up;
}

FreeSpaceUpdate FreeSpaceFrontierTracker::update(const VoxelStore& store, bool threaded) {
  validateClusterParams(params_.cluster, store.resolution());
  const bool follows = store_ == &store && store.blockCount() >= block_count_ && store.version() >= version_ &&
                       masks_.size() == block_count_;
  if (!follows) return runFull(store, threaded);
  FreeSpaceUpdate up;
  if (store.version() == version_ && store.blockCount() == block_count_) {
    // Not edited since: the result stands (the stages with their counts, no time spent).
    up.stages = result_.stages;
    for (StageRecord& r : up.stages) r.ms = 0.0;
    return up;
  }
  StageClock clock(&up.stages);
  const std::vector<std::size_t> changed = store.changedSince(version_);
  up.changed_blocks = changed.size();

  // Detection: the changed blocks and their face neighbours, whose masks read the changed ones'.
  std::vector<std::uint8_t> touched(store.blockCount(), 0);
  for (const std::size_t s : changed) {
    touched[s] = 1;
    const Index3 b = store.block(s).index;
    for (int f = 0; f < 6; ++f) {
      const auto& o = kNeighborOffsets[f];
      const std::int64_t n = store.findSlot(b + Index3(o[0], o[1], o[2]));
      if (n >= 0) touched[static_cast<std::size_t>(n)] = 1;
    }
  }
  std::vector<std::size_t> redo;
  for (std::size_t s = 0; s < touched.size(); ++s)
    if (touched[s]) redo.push_back(s);
  up.redetected_blocks = redo.size();
  threaded_ = threaded;
  masks_.resize(store.blockCount());
  for (std::size_t s = block_index_.size(); s < store.blockCount(); ++s) block_index_.push_back(store.block(s).index);
  std::vector<BlockMask> fresh(redo.size());
  runRange(redo.size(), 64, threaded, [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) fresh[i] = freeSpaceFrontierMask(store, redo[i]);
  });
  std::vector<BlockMask> diff(redo.size());  // per redetected block, its frontier voxels that changed
  for (std::size_t i = 0; i < redo.size(); ++i) {
    for (int w = 0; w < kMaskWords; ++w) diff[i].words[w] = fresh[i].words[w] ^ masks_[redo[i]].words[w];
    frontier_count_ += static_cast<std::size_t>(fresh[i].count());
    frontier_count_ -= static_cast<std::size_t>(masks_[redo[i]].count());
    masks_[redo[i]] = fresh[i];
  }
  assembled_ = false;
  clock.record("detect", frontier_count_);

  // Clustering. A tile's patches depend on the frontier within `reach` voxels of it and, through
  // their normals, on which face neighbours of its patch voxels are Unknown, one voxel farther. So a
  // tile is redone when a frontier voxel within `reach` of it changed, or the knownness of a voxel
  // within `reach` + 1; each block's changed voxels count by their box.
  const ClusterGeometry g(params_.cluster.radius_m, store.resolution());
  const int tb = g.tile_blocks;
  const Index3 ring = Index3::Constant(g.ring);
  tsl::robin_map<std::uint64_t, Index3, BlockKeyHash> dirty;
  // The tiles within `reach` voxels of the voxels of `d`, a mask of the block in `slot`.
  const auto markNear = [&](std::size_t slot, const BlockMask& d, int reach) {
    if (!d.any()) return;
    Index3 lo = Index3::Constant(kBlockSide), hi = Index3::Constant(-1);
    d.forEachSet([&](int l) {
      const Index3 c = localCoords(l);
      lo = lo.cwiseMin(c);
      hi = hi.cwiseMax(c);
    });
    const Index3 base = store.block(slot).index * kBlockSide;
    const auto tileOf = [&](const Index3& v) { return floorDiv(blockIndexOf(v), tb); };
    forEachIndexIn(tileOf(base + lo - Index3::Constant(reach)), tileOf(base + hi + Index3::Constant(reach)),
                   [&](const Index3& t) { dirty.emplace(packBlockIndex(t), t); });
  };
  for (std::size_t i = 0; i < redo.size(); ++i) markNear(redo[i], diff[i], g.reach);
  seen_known_.resize(store.blockCount());
  for (const std::size_t s : changed) {
    BlockMask d;
    for (int w = 0; w < kMaskWords; ++w) d.words[w] = store.block(s).known.words[w] ^ seen_known_[s].words[w];
    markNear(s, d, g.reach + 1);
    seen_known_[s] = store.block(s).known;
  }
  // Only face, edge or corner neighbours read each other's claims: a voxel claimed by one tile and
  // read by another lies within `reach` of a voxel of each, but tiles two apart are at least
  // 8 tile_blocks >= 2 reach voxels apart, one voxel more than that allows.
  const Index3 span = Index3::Constant(1);
  const PatchStatsOp stats{store.resolution()};

  for (int colour = 0; colour < 8; ++colour) {
    std::vector<Index3> phase;
    for (const auto& entry : dirty)
      if (tileColour(entry.second) == colour) phase.push_back(entry.second);
    if (phase.empty()) continue;
    std::sort(phase.begin(), phase.end(), [](const Index3& a, const Index3& b) {
      return std::tie(a.z(), a.y(), a.x()) < std::tie(b.z(), b.y(), b.x());
    });
    up.reclustered_tiles += phase.size();

    // The frontier voxels the phase's tiles read, in the store's (slot, local) order, so that seeds and
    // patch voxels come in the order the full clustering visits them.
    std::vector<std::size_t> slots;
    for (const Index3& t : phase) {
      const Index3 lo = t * tb - ring;
      forEachIndexIn(lo, lo + Index3::Constant(tb - 1 + 2 * g.ring), [&](const Index3& b) {
        const std::int64_t s = store.findSlot(b);
        if (s >= 0 && masks_[static_cast<std::size_t>(s)].any()) slots.push_back(static_cast<std::size_t>(s));
      });
    }
    std::sort(slots.begin(), slots.end());
    slots.erase(std::unique(slots.begin(), slots.end()), slots.end());
    std::vector<Index3> voxels;
    std::vector<Index3> blocks;
    std::vector<const BlockMask*> block_masks;
    for (const std::size_t s : slots) {
      const VoxelBlock& b = store.block(s);
      masks_[s].forEachSet([&](int l) { voxels.push_back(b.voxelIndex(l)); });
      blocks.push_back(b.index);
      block_masks.push_back(&masks_[s]);
    }
    // The hash of `voxels`, from the masks they were listed from.
    FrontierHash hash(blocks, block_masks, tb);
    // What the tiles of earlier colours claimed there.
    tsl::robin_set<std::uint64_t, BlockKeyHash> earlier;
    for (const Index3& t : phase) {
      forEachIndexIn(t - span, t + span, [&](const Index3& n) {
        if (tileColour(n) < colour && tiles_.count(packBlockIndex(n)) != 0) earlier.insert(packBlockIndex(n));
      });
    }
    for (const std::uint64_t key : earlier) {
      for (const FrontierPatch& p : tiles_.find(key)->second.patches)
        for (const Index3& v : p.voxels) hash.claim(v);
    }

    // The phase's tiles claim in parallel, as in clusterFrontiers: their reaches do not overlap.
    std::vector<TilePatches> claimed(phase.size());
    const TileClusterOp op{&voxels, &hash, tb, g.ring, g.reach, g.radius2};
    runRange(phase.size(), 4, threaded, [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) {
        const std::int64_t at = hash.findTile(phase[i]);
        if (at >= 0) op(static_cast<std::size_t>(at), &claimed[i]);
      }
    });
    std::vector<std::vector<FrontierPatch>> patches(phase.size());
    runRange(phase.size(), 4, threaded, [&](const tbb::blocked_range<std::size_t>& r) {
      VoxelAccessor acc(store);
      for (std::size_t i = r.begin(); i != r.end(); ++i) {
        const TilePatches& tp = claimed[i];
        std::uint32_t begin = 0;
        for (const std::uint32_t end : tp.ends) {
          FrontierPatch& p = patches[i].emplace_back();
          p.voxels.reserve(end - begin);
          for (std::uint32_t k = begin; k < end; ++k) p.voxels.push_back(voxels[tp.ids[k]]);
          begin = end;
          stats(acc, &p);
        }
      }
    });

    for (std::size_t i = 0; i < phase.size(); ++i) {
      const std::uint64_t key = packBlockIndex(phase[i]);
      auto it = tiles_.find(key);
      static const std::vector<FrontierPatch> kNone;
      const std::vector<FrontierPatch>& before = it == tiles_.end() ? kNone : it->second.patches;
      if (!sameClaims(before, patches[i])) {
        // Later colours within reach read these claims.
        forEachIndexIn(phase[i] - span, phase[i] + span, [&](const Index3& n) {
          if (tileColour(n) > colour) dirty.emplace(packBlockIndex(n), n);
        });
      }
      // Stable ids: a patch equal to one the tile had keeps its id.
      std::vector<std::uint64_t> ids(patches[i].size());
      std::vector<std::uint8_t> used(before.size(), 0);
      for (std::size_t k = 0; k < patches[i].size(); ++k) {
        std::size_t match = before.size();
        for (std::size_t j = 0; j < before.size() && match == before.size(); ++j)
          if (!used[j] && samePatch(before[j], patches[i][k])) match = j;
        if (match < before.size()) {
          used[match] = 1;
          ids[k] = it->second.ids[match];
        } else {
          ids[k] = next_id_++;
          up.added.push_back(ids[k]);
        }
      }
      for (std::size_t j = 0; j < before.size(); ++j)
        if (!used[j]) up.removed.push_back(it->second.ids[j]);
      patch_count_ += patches[i].size();
      patch_count_ -= before.size();
      if (patches[i].empty()) {
        if (it != tiles_.end()) tiles_.erase(it);
        continue;
      }
      Tile& tile = tiles_[key];
      tile.coord = phase[i];
      tile.first_slot = firstSlot(store, phase[i], tb);
      tile.patches = std::move(patches[i]);
      tile.ids = std::move(ids);
    }
  }
  clock.record("cluster", patch_count_);
  std::sort(up.added.begin(), up.added.end());
  std::sort(up.removed.begin(), up.removed.end());
  result_.stages = up.stages;
  result_.total_ms = up.total_ms = clock.totalMs();
  version_ = store.version();
  block_count_ = store.blockCount();
  return up;
}

}  // namespace surfront
