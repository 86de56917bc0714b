#include <surfront/map/voxel_store.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <tbb/combinable.h>
#include <tbb/parallel_reduce.h>

#include <surfront/core/error.h>
#include <surfront/core/relayout.h>

namespace surfront {

namespace {
// Block coordinates must fit packBlockIndex's 21 bits; OctoMap's key range needs only 13.
constexpr int kMaxBlockCoord = (1 << 20) - 1;

bool blockIndexInRange(const Index3& b) {
  return b.x() >= -kMaxBlockCoord && b.x() <= kMaxBlockCoord && b.y() >= -kMaxBlockCoord &&
         b.y() <= kMaxBlockCoord && b.z() >= -kMaxBlockCoord && b.z() <= kMaxBlockCoord;
}
}  // namespace

VoxelStore::VoxelStore(double resolution_m) : resolution_m_(resolution_m) {
  if (!(resolution_m > 0.0) || !std::isfinite(resolution_m)) {
    throw ParameterError("resolution must be a finite positive number of metres, got " +
                         std::to_string(resolution_m));
  }
}

VoxelBlock& VoxelStore::touchBlock(const Index3& block_index) {
  if (!blockIndexInRange(block_index)) {
    throw ParameterError("voxel index out of the store's range (block coordinates beyond +-2^20)");
  }
  const std::uint64_t key = packBlockIndex(block_index);
  auto it = slots_.find(key);
  if (it != slots_.end()) return blocks_[it->second];
  slots_.emplace(key, static_cast<std::uint32_t>(blocks_.size()));
  VoxelBlock& b = blocks_.emplace_back();
  b.index = block_index;
  return b;
}

void VoxelStore::setState(const Index3& voxel, VoxelState s) { setStates({&voxel, 1}, {&s, 1}); }

void VoxelStore::setStates(std::span<const Index3> voxels, std::span<const VoxelState> states) {
  if (voxels.size() != states.size()) {
    throw ParameterError("VoxelStore::setStates: " + std::to_string(voxels.size()) + " voxels but " +
                         std::to_string(states.size()) + " states");
  }
  if (voxels.empty()) return;
  bool bumped = false;  // the version, once something is written
  // The run's block and its slot (-1: absent, so far only Unknown written to it).
  Index3 run_block = blockIndexOf(voxels[0]) + Index3::Ones();
  std::int64_t slot = -1;
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    const Index3 bi = blockIndexOf(voxels[i]);
    const VoxelState s = states[i];
    if (bi != run_block) {
      run_block = bi;
      slot = findSlot(bi);
    }
    if (slot < 0) {
      if (s == VoxelState::kUnknown) continue;
      touchBlock(bi);
      slot = static_cast<std::int64_t>(blocks_.size()) - 1;
    }
    if (!bumped) {
      ++version_;
      bumped = true;
    }
    VoxelBlock& b = blocks_[static_cast<std::size_t>(slot)];
    const int l = localIndexOf(voxels[i]);
    switch (s) {
      case VoxelState::kUnknown: b.known.reset(l); b.occupied.reset(l); break;
      case VoxelState::kFree: b.known.set(l); b.occupied.reset(l); break;
      case VoxelState::kOccupied: b.known.set(l); b.occupied.set(l); break;
    }
    if (b.version != version_) stamp(b);
  }
}

void VoxelStore::fillBox(const Index3& lo, const Index3& hi, VoxelState s) {
  if ((lo.array() > hi.array()).any()) return;
  ++version_;
  const Index3 blo = blockIndexOf(lo), bhi = blockIndexOf(hi);
  for (int bz = blo.z(); bz <= bhi.z(); ++bz) {
    for (int by = blo.y(); by <= bhi.y(); ++by) {
      for (int bx = blo.x(); bx <= bhi.x(); ++bx) {
        const Index3 bi(bx, by, bz);
        if (s == VoxelState::kUnknown && findSlot(bi) < 0) continue;
        VoxelBlock& b = touchBlock(bi);
        const Index3 base = bi * kBlockSide;
        const Index3 a = (lo - base).cwiseMax(0), e = (hi - base).cwiseMin(kBlockSide - 1);
        for (int z = a.z(); z <= e.z(); ++z)
          for (int y = a.y(); y <= e.y(); ++y)
            for (int x = a.x(); x <= e.x(); ++x) {
              const int l = localIndex(x, y, z);
              switch (s) {
                case VoxelState::kUnknown: b.known.reset(l); b.occupied.reset(l); break;
                case VoxelState::kFree: b.known.set(l); b.occupied.reset(l); break;
                case VoxelState::kOccupied: b.known.set(l); b.occupied.set(l); break;
              }
            }
        stamp(b);
      }
    }
  }
}

void VoxelStore::adoptBlocks(std::vector<VoxelBlock> blocks) {
  ++version_;
  slots_.reserve(slots_.size() + blocks.size());
  if (blocks_.empty()) {
    blocks_ = std::move(blocks);
    slots_.clear();
    for (std::size_t s = 0; s < blocks_.size(); ++s) {
      VoxelBlock& b = blocks_[s];
      if (!blockIndexInRange(b.index)) throw ParameterError("adopted block index out of range");
      if (!slots_.emplace(packBlockIndex(b.index), static_cast<std::uint32_t>(s)).second) {
        throw std::logic_error("adoptBlocks: duplicate block index");
      }
      stamp(b);
    }
    return;
  }
  for (VoxelBlock& nb : blocks) {
    VoxelBlock& b = touchBlock(nb.index);
    b.occupied = nb.occupied;
    b.known = nb.known;
    stamp(b);
  }
}

void VoxelStore::stamp(VoxelBlock& b) {
  if (b.version <= exposed_version_) touched_.push_back(static_cast<std::uint32_t>(&b - blocks_.data()));
  b.version = version_;
}

std::vector<std::size_t> VoxelStore::changedSince(std::uint64_t version) const {
  std::vector<std::size_t> out;
  for (std::size_t s = 0; s < blocks_.size(); ++s)
    if (blocks_[s].version > version) out.push_back(s);
  return out;
}

BlockNeighborhood VoxelStore::neighborhood(std::size_t slot) const {
  BlockNeighborhood n;
  if (neighborTableReady()) return fromTable(slot);
  const Index3 c = blocks_[slot].index;
  for (int dz = -1; dz <= 1; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int i = (dx + 1) + 3 * (dy + 1) + 9 * (dz + 1);
        n.blocks[i] = (i == 13) ? &blocks_[slot] : findBlock(c + Index3(dx, dy, dz));
      }
  return n;
}

BlockNeighborhood VoxelStore::fromTable(std::size_t slot) const {
  BlockNeighborhood n;
  const auto& t = neighbor_slots_[slot];
  for (int i = 0; i < 27; ++i) n.blocks[i] = t[i] < 0 ? nullptr : &blocks_[static_cast<std::size_t>(t[i])];
  return n;
}

void VoxelStore::refreshExposed(bool threaded) {
  // Incremental when the last refresh saw a prefix of today's slots (blocks are only appended): only
  // the blocks edited since, and their face neighbours, can change exposure. Otherwise every block.
  const std::size_t old_count = exposed_masks_.size();
  const bool incremental = old_count > 0 && neighbor_slots_.size() == old_count && old_count <= blocks_.size();
  if (!incremental) {
    neighbor_slots_.clear();
    exposed_masks_.clear();
    exposed_offset_.clear();
  }
  if (incremental && old_count == blocks_.size() && exposed_version_ == version_) return;  // no edit since
  const std::size_t first_new = incremental ? old_count : 0;

  // The neighbour table: rows of the new blocks by hash lookups, and the new blocks entered in the
  // rows of their neighbours (neighborhood() below falls back to hash lookups while it is stale).
  neighbor_slots_.resize(blocks_.size());
  auto fill_row = [&](std::size_t slot) {
    auto& t = neighbor_slots_[slot];
    const Index3 c = blocks_[slot].index;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int i = (dx + 1) + 3 * (dy + 1) + 9 * (dz + 1);
          t[i] = (i == 13) ? static_cast<std::int32_t>(slot)
                           : static_cast<std::int32_t>(findSlot(c + Index3(dx, dy, dz)));
        }
  };
  if (!incremental) {
    forEachBlock([&](const VoxelBlock&, std::size_t slot) { fill_row(slot); }, threaded, 64);
  } else {
    for (std::size_t s = first_new; s < blocks_.size(); ++s) fill_row(s);
    for (std::size_t s = first_new; s < blocks_.size(); ++s)
      for (int i = 0; i < 27; ++i) {
        const std::int32_t n = neighbor_slots_[s][static_cast<std::size_t>(i)];
        if (n >= 0 && static_cast<std::size_t>(n) < first_new)
          neighbor_slots_[static_cast<std::size_t>(n)][static_cast<std::size_t>(26 - i)] = static_cast<std::int32_t>(s);
      }
  }

  // The exposed voxels of a block: occupied with a face neighbour that is not. Word by word (a word
  // is a z slice of eight rows y of eight bits x): each face neighbour's occupancy is the slice
  // shifted by one voxel along its axis, the voxels shifted in from the neighbour block's facing
  // side (none from an absent block).
  exposed_masks_.resize(blocks_.size());
  auto exposed_of = [&](std::size_t slot) {
    const VoxelBlock& b = blocks_[slot];
    BlockMask out;
    if (b.occupied.any()) {
      const BlockNeighborhood nb = fromTable(slot);
      static const BlockMask kEmpty{};
      auto occ = [&](int i) -> const BlockMask& { return nb.blocks[i] != nullptr ? nb.blocks[i]->occupied : kEmpty; };
      const BlockMask &xm = occ(12), &xp = occ(14), &ym = occ(10), &yp = occ(16), &zm = occ(4), &zp = occ(22);
      constexpr std::uint64_t kCol0 = 0x0101010101010101ULL, kCol7 = 0x8080808080808080ULL;
      const auto& o = b.occupied.words;
      for (int z = 0; z < kMaskWords; ++z) {
        const std::uint64_t w = o[z];
        if (w == 0) continue;
        const std::uint64_t at_xm = ((w << 1) & ~kCol0) | ((xm.words[z] >> 7) & kCol0);
        const std::uint64_t at_xp = ((w >> 1) & ~kCol7) | ((xp.words[z] << 7) & kCol7);
        const std::uint64_t at_ym = (w << 8) | (ym.words[z] >> 56);
        const std::uint64_t at_yp = (w >> 8) | (yp.words[z] << 56);
        const std::uint64_t at_zm = z > 0 ? o[z - 1] : zm.words[kMaskWords - 1];
        const std::uint64_t at_zp = z + 1 < kMaskWords ? o[z + 1] : zp.words[0];
        out.words[z] = w & ~(at_xm & at_xp & at_ym & at_yp & at_zm & at_zp);
      }
    }
    exposed_masks_[slot] = out;
  };
  if (!incremental) {
    forEachBlock([&](const VoxelBlock&, std::size_t slot) { exposed_of(slot); }, threaded, 8);
  } else {
    // The edited blocks and their six face neighbours (table indices 4, 10, 12, 14, 16, 22), once each.
    std::vector<std::size_t> dirty;
    for (const std::uint32_t s : touched_) {
      dirty.push_back(s);
      for (int i : {4, 10, 12, 14, 16, 22}) {
        const std::int32_t n = neighbor_slots_[s][static_cast<std::size_t>(i)];
        if (n >= 0) dirty.push_back(static_cast<std::size_t>(n));
      }
    }
    std::sort(dirty.begin(), dirty.end());
    dirty.erase(std::unique(dirty.begin(), dirty.end()), dirty.end());
    // The blocks whose exposed voxels change are written anew in the list (with every new block);
    // the others keep their runs, which move.
    std::vector<BlockMask> before(dirty.size());
    for (std::size_t i = 0; i < dirty.size(); ++i) before[i] = exposed_masks_[dirty[i]];
    forRanges(dirty.size(), 32, threaded && dirty.size() > 64, [&](std::size_t first, std::size_t last) {
      for (std::size_t i = first; i < last; ++i) exposed_of(dirty[i]);
    });
    std::vector<std::size_t> rewrite;
    for (std::size_t i = 0; i < dirty.size(); ++i)
      if (dirty[i] < old_count && !(before[i] == exposed_masks_[dirty[i]])) rewrite.push_back(dirty[i]);
    for (std::size_t s = old_count; s < blocks_.size(); ++s) rewrite.push_back(s);
    if (exposed_offset_.size() == old_count + 1 && exposed_offset_.back() == exposed_.size()) {
      refreshList(old_count, rewrite);
      touched_.clear();
      exposed_version_ = version_;
      return;
    }
  }

  // The list: each block's exposed voxels in local order, blocks in slot order, so it does not depend
  // on the thread count or on how the masks were brought up to date.
  std::vector<std::size_t>& offset = exposed_offset_;
  offset.assign(blocks_.size() + 1, 0);
  for (std::size_t s = 0; s < blocks_.size(); ++s)
    offset[s + 1] = offset[s] + static_cast<std::size_t>(exposed_masks_[s].count());
  exposed_.resize(offset.back());
  forEachBlock(
      [&](const VoxelBlock& b, std::size_t slot) {
        std::size_t i = offset[slot];
        exposed_masks_[slot].forEachSet([&](int l) { exposed_[i++] = b.voxelIndex(l); });
      },
      threaded, 64);
  touched_.clear();
  exposed_version_ = version_;
}

void VoxelStore::refreshList(std::size_t old_count, const std::vector<std::size_t>& rewrite) {
  // The same list as a full rewrite gives: the blocks that keep their voxels move in place (a range
  // of them between two rewritten blocks as one block), then the others are written. The offsets
  // change from the first rewritten block on only.
  const std::size_t n = blocks_.size();
  std::vector<std::size_t>& offset = exposed_offset_;
  const std::vector<std::pair<std::size_t, std::size_t>> kept = keptSlotRanges(old_count, rewrite);
  std::vector<KeptRange> moves(kept.size());
  for (std::size_t i = 0; i < kept.size(); ++i)
    moves[i] = {offset[kept[i].first], 0, offset[kept[i].second] - offset[kept[i].first]};
  const std::size_t first = rewrite.empty() ? n : std::min(rewrite.front(), old_count);
  offset.resize(n + 1);
  for (std::size_t s = first; s < n; ++s) offset[s + 1] = offset[s] + static_cast<std::size_t>(exposed_masks_[s].count());
  for (std::size_t i = 0; i < kept.size(); ++i) moves[i].to = offset[kept[i].first];
  moveKeptRanges(moves, offset.back(), exposed_);
  for (const std::size_t s : rewrite) {
    std::size_t i = offset[s];
    const VoxelBlock& b = blocks_[s];
    exposed_masks_[s].forEachSet([&](int l) { exposed_[i++] = b.voxelIndex(l); });
  }
}

const std::vector<Index3>& VoxelStore::exposedVoxels() const {
  if (!exposedUpToDate()) {
    throw std::logic_error("VoxelStore::exposedVoxels: the store was edited; call refreshExposed()");
  }
  return exposed_;
}

std::uint64_t VoxelStore::occupiedCount() const {
  std::uint64_t n = 0;
  for (const auto& b : blocks_) n += static_cast<std::uint64_t>(b.occupied.count());
  return n;
}

std::uint64_t VoxelStore::knownCount() const {
  std::uint64_t n = 0;
  for (const auto& b : blocks_) n += static_cast<std::uint64_t>(b.known.count());
  return n;
}

std::size_t VoxelStore::memoryBytes() const {
  // robin_map stores the pair plus a small bucket header per bucket.
  constexpr std::size_t kBucketBytes = sizeof(std::uint64_t) + sizeof(std::uint32_t) + 8;
  return blocks_.capacity() * sizeof(VoxelBlock) + slots_.bucket_count() * kBucketBytes +
         exposed_.capacity() * sizeof(Index3) + exposed_masks_.capacity() * sizeof(BlockMask) + neighbor_slots_.capacity() * sizeof(neighbor_slots_[0]) +
         exposed_offset_.capacity() * sizeof(std::size_t) + touched_.capacity() * sizeof(std::uint32_t) +
         sizeof(*this);
}

bool VoxelStore::knownBounds(Index3* lo, Index3* hi) const {
  bool any = false;
  Index3 a = Index3::Constant(INT32_MAX), e = Index3::Constant(INT32_MIN);
  for (const auto& b : blocks_) {
    if (!b.known.any()) continue;
    if (b.known.all()) {
      a = a.cwiseMin(b.index * kBlockSide);
      e = e.cwiseMax(b.index * kBlockSide + Index3::Constant(kBlockSide - 1));
      any = true;
      continue;
    }
    b.known.forEachSet([&](int l) {
      const Index3 v = b.voxelIndex(l);
      a = a.cwiseMin(v);
      e = e.cwiseMax(v);
      any = true;
    });
  }
  if (any) {
    if (lo) *lo = a;
    if (hi) *hi = e;
  }
  return any;
}

Index3 VoxelStore::indexOf(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d q = p / resolution_m_;
  return Index3(static_cast<int>(std::floor(q.x())), static_cast<int>(std::floor(q.y())),
                static_cast<int>(std::floor(q.z())));
}

bool VoxelStore::sameStates(const VoxelStore& other) const {
  if (resolution_m_ != other.resolution_m_) return false;
  auto covered = [](const VoxelStore& a, const VoxelStore& b) {
    for (const auto& blk : a.blocks_) {
      const VoxelBlock* o = b.findBlock(blk.index);
      if (o == nullptr) {
        if (blk.known.any()) return false;
        continue;
      }
      if (!(o->known == blk.known) || !(o->occupied == blk.occupied)) return false;
    }
    return true;
  };
  return covered(*this, other) && covered(other, *this);
}

}  // namespace surfront
