// Data passed between the surface frontier stages (docs/design.md §3). Every voxel list is kept in a
// deterministic order (the store's exposed-voxel order unless stated), so stage outputs do not depend on
// the thread count.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <tsl/robin_map.h>

#include <surfront/kernels/slot_index.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// Packs a voxel index (each coordinate in [-2^20, 2^20)) into 63 bits, for hash maps of voxels.
[[nodiscard]] inline std::uint64_t packVoxelIndex(const Index3& v) { return packBlockIndex(v); }

// Position of each voxel of a list, for O(1) lookups of per-voxel attributes by index.
class VoxelIndexMap {
 public:
  // An empty map.
  VoxelIndexMap() = default;
  // The positions of `voxels`; a voxel listed twice maps to its first position. O(n), serial.
  explicit VoxelIndexMap(const std::vector<Index3>& voxels) {
    map_.reserve(voxels.size());
    for (std::size_t i = 0; i < voxels.size(); ++i)
      map_.emplace(packVoxelIndex(voxels[i]), static_cast<std::uint32_t>(i));
  }
  // Position of v in the list, or -1.
  [[nodiscard]] std::int64_t find(const Index3& v) const {
    auto it = map_.find(packVoxelIndex(v));
    return it == map_.end() ? -1 : static_cast<std::int64_t>(it->second);
  }
  // Whether v is in the list.
  [[nodiscard]] bool contains(const Index3& v) const { return find(v) >= 0; }
  // The number of distinct voxels.
  [[nodiscard]] std::size_t size() const { return map_.size(); }

 private:
  tsl::robin_map<std::uint64_t, std::uint32_t, BlockKeyHash> map_;
};

// Position of each exposed voxel in the per-voxel arrays of a store's exposed list, by block and bit
// rank (SlotIndex) instead of a hash map of every voxel. It refers to the store it was built on, so it
// is valid while that store object lives unchanged (like the list itself).
class ExposedIndex {
 public:
  // An index of nothing: find() is -1 everywhere.
  ExposedIndex() = default;
  // The index of `exposed` (store.exposedVoxels() or a copy of it) over `store`'s blocks; the list's
  // order requirements and errors are SlotIndex's.
  ExposedIndex(const VoxelStore& store, const std::vector<Index3>& exposed, bool threaded = true)
      : store_(&store), slots_(store, exposed, threaded), size_(exposed.size()) {}
  // The index of the store's own exposed list (store.exposedVoxels()), from its per-block masks:
  // nothing is read per voxel. The list must be up to date (std::logic_error otherwise).
  explicit ExposedIndex(const VoxelStore& store) : store_(&store), size_(store.exposedVoxels().size()) {
    slots_ = SlotIndex::ofMasks(store, store.exposedMasks());
  }
  // The index of the store's own exposed list after its edits, taken over from `previous` (the index of
  // the list before them, on the same store object): the slots in `reread` (ascending; every slot
  // whose exposed voxels changed, and every new block's) take their masks from the store, the others
  // keep theirs. Equal to ExposedIndex(store) when `reread` holds every changed slot.
  [[nodiscard]] static ExposedIndex edited(const VoxelStore& store, ExposedIndex&& previous,
                                           std::span<const std::size_t> reread) {
    std::vector<BlockMask> masks(reread.size());
    for (std::size_t i = 0; i < reread.size(); ++i) masks[i] = store.exposedMasks()[reread[i]];
    ExposedIndex x;
    x.store_ = &store;
    x.slots_ = SlotIndex::edited(store, std::move(previous.slots_), reread, masks);
    x.size_ = store.exposedVoxels().size();
    return x;
  }
  // Position of v in the list, or -1.
  [[nodiscard]] std::int64_t find(const Index3& v) const {
    return store_ == nullptr ? -1 : slots_.find(store_->findBlock(blockIndexOf(v)), localIndexOf(v));
  }
  // Whether v is in the list.
  [[nodiscard]] bool contains(const Index3& v) const { return find(v) >= 0; }
  // The length of the list.
  [[nodiscard]] std::size_t size() const { return size_; }
  // The underlying index by block slot.
  [[nodiscard]] const SlotIndex& slots() const { return slots_; }

 private:
  const VoxelStore* store_ = nullptr;
  SlotIndex slots_;
  std::size_t size_ = 0;
};

// Stage 1 output: a normal per exposed voxel, aligned with store.exposedVoxels().
struct SurfaceNormals {
  std::vector<Index3> voxels;            // = store.exposedVoxels()
  std::vector<Eigen::Vector3f> normals;  // unit, oriented to open space; zero where !valid
  std::vector<std::uint8_t> valid;       // 0: fewer than 3 occupied neighbours, no normal
  ExposedIndex index;                    // voxel -> position in the arrays above
};

// A subset of the surface voxels with their normals (edges, frontier voxels, thinned voxels), in the
// order of the exposed-voxel list.
struct VoxelSet {
  std::vector<Index3> voxels;
  std::vector<Eigen::Vector3f> normals;
};

// Stage 5 output: an ordered chain of thinned voxels. Consecutive elements are 26-adjacent except
// across a gap that contour merging bridged (at most d_merge_m).
struct Contour {
  std::vector<Index3> voxels;
  std::vector<Eigen::Vector3f> normals;  // aligned with voxels
  bool closed = false;                   // a loop: the last element joins the first (adjacent or merged)
  double length_m = 0.0;                 // sum of distances between consecutive centres (+ closing)
};

// Stage 6 output: a piece of a contour between two corners (or its ends).
struct Segment {
  std::uint32_t contour = 0;  // index into the contour list
  std::uint32_t begin = 0;    // first element in the contour's voxels
  std::uint32_t end = 0;      // one past the last element (wraps past the end for closed contours)
  double length_m = 0.0;
};

// Stage 7 output (fields as the authors' SurfaceFrontierRepresentative message, docs/design.md §3.7).
struct Representative {
  std::uint32_t id = 0;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();  // voxel centre, metres
  double length = 0.0;                          // piece length, metres
  double parent_length = 0.0;                   // segment length, metres
  Eigen::Vector3d corner_1 = Eigen::Vector3d::Zero(), corner_2 = Eigen::Vector3d::Zero();
  Eigen::Vector3d parent_corner_1 = Eigen::Vector3d::Zero(), parent_corner_2 = Eigen::Vector3d::Zero();
  Eigen::Vector3d f_grad = Eigen::Vector3d::Zero();  // unit contour tangent
  Eigen::Vector3d n = Eigen::Vector3d::Zero();       // unit normal toward the open side
  Eigen::Vector3d s = Eigen::Vector3d::Zero();       // unit surface projection: toward the unknown
  bool is_floor = false;
  std::uint32_t segment = 0;  // index into the segment list
};

}  // namespace surfront
