// OcTree::insertPointCloud with its keys computed and applied in parallel: the same tree, node for
// node.
//
// OctoMap's insertPointCloud(cloud, origin, max_range, lazy_eval = false, discretize = false) first
// computes the scan's updates (computeUpdate: every ray's cells hashed one by one into a free and
// an occupied KeySet, on one thread), then applies them with updateNode. Here the rays are
// traversed in parallel with OctoMap's own DDA (traverseRayKeys, voxel_traversal.h), the keys are
// deduplicated in a bit grid (or sorted lists), and the same updates go to the tree in one walk with
// OctoMap's node operations (applyMortonUpdates), its disjoint subtrees in parallel.
//
// The updates are applied in Morton order (the tree's depth-first order, so consecutive updates
// share their path from the root) where OctoMap iterates its hash sets. The final tree does not
// depend on the order: every key gets exactly one update per call (free and occupied are disjoint),
// a voxel's new value depends only on its old value and that update, expanding a pruned node copies
// its value unchanged, and a node is pruned or re-summarised after the last update below it, from
// its children's final values, whichever update that was. The same holds for the early return of
// updateNode at the clamping bounds (it depends on the voxel's own value only) and for change
// detection (each key's entry is decided by its own update). test_octree_insert checks this on
// shuffled, reversed and occupied-first orders.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include <octomap/OcTree.h>
#include <octomap/OcTreeKey.h>
#include <octomap/Pointcloud.h>
#include <octomap/octomap_types.h>

namespace surfront {

// One update of a scan: a voxel key, occupied (a hit, updateNode(key, true)) or free (a miss).
struct KeyUpdate {
  octomap::OcTreeKey key;
  bool occupied = false;
};

// How computeScanUpdates deduplicates the rays' keys: in a bit grid (a free and an occupied bit per
// voxel of a box, one copy per thread, united when the keys are read out) and, for keys outside the
// grid's box, in sorted per-task lists merged pairwise in parallel. Every mode gives the same
// updates.
enum class KeyDedup : std::uint8_t {
  // A grid over the scan's box, or over the part of it around the origin, of at most 16 words (all
  // copies) per cell the rays cross, so that zeroing and scanning it costs less than sorting them.
  kAutomatic,
  // A grid over the scan's box, or the part of it around the origin, as large as kMaxDenseBytes.
  kDense,
  // No grid: sorted lists only.
  kSparse,
};

// The bit grid's memory cap, all threads' copies together: 32 MiB, a free and an occupied bit for
// 2^27 voxels (at 0.05 m a 25.6 m cube; the grid's box is made of 64^3-voxel octree nodes).
inline constexpr std::size_t kMaxDenseBytes = std::size_t{32} << 20;

// The updates OctoMap's computeUpdate(cloud, origin, free, occupied, max_range) makes for a tree of
// `resolution` (without a bounding-box limit), as one list in Morton order with each key once.
// Contract, point by point as OctoMap: when max_range < 0 or |point - origin| <= max_range (the
// norm as octomath computes it), the ray's cells (computeRayKeys(origin, point): origin's cell up
// to but excluding the point's) are free and the point's cell occupied; otherwise the ray is cut at
// max_range (origin + normalized(point - origin) * float(max_range), in float) and its cells are
// free, with no occupied end. A ray with an end or origin outside the key range has no free cells;
// a point inside it is still occupied. Cells both free and occupied are occupied. Unlike OctoMap, a
// ray of more than 100000 cells (longer than its KeyRay, which it then overruns) keeps all its
// cells. Rays in parallel when `threaded`; the result does not depend on the thread count or
// `dedup`. Throws ParameterError naming the point when a point or the origin has a NaN or infinite
// coordinate (OctoMap's result is undefined there), or when max_range is NaN or resolution is not
// positive.
// `lanes`: walk the rays eight at a time in AVX-512 lanes where the CPU has them (F, VL, DQ); the
// lanes enter the same cells as the scalar walk, so the result does not depend on it either.
[[nodiscard]] std::vector<KeyUpdate> computeScanUpdates(double resolution,
                                                        const octomap::Pointcloud& cloud,
                                                        const octomap::point3d& origin,
                                                        double max_range, bool threaded = true,
                                                        KeyDedup dedup = KeyDedup::kAutomatic,
                                                        bool lanes = true);

// Applies updates to the tree with OctoMap's updateNode(key, occupied, lazy_eval = false), in the
// order given (see the file comment: for each key once, any order gives the same tree).
void applyScanUpdates(octomap::OcTree& tree, std::span<const KeyUpdate> updates);

// The same tree, changed keys and node count as applyScanUpdates, for updates in Morton order with
// each key once (what computeScanUpdates returns), in one depth-first walk of the tree: every node
// on the updates' paths is visited, and pruned or re-summarised, once, where updateNode walks the
// whole path and re-summarises it for every update. Updates out of Morton order or repeated break
// the result. With `threaded`, large lists (8192 updates or more) walk the subtrees of 32^3 voxels in
// parallel; the tree, its node count and its changed keys (their set and the order they were made
// in) are the same for any thread count. A subclass of OcTree is always walked serially (its own node
// operations may differ).
void applyMortonUpdates(octomap::OcTree& tree, std::span<const KeyUpdate> updates, bool threaded = true);

// Drop-in for tree.insertPointCloud(cloud, origin, max_range, false, false): afterwards the tree,
// its .ot and .bt bytes and its changed keys (when change detection is on) are those OctoMap's call
// gives. computeScanUpdates then applyMortonUpdates (both in parallel when `threaded`). A tree with a
// bounding-box limit (bbxSet) goes through OctoMap's own call. Throws ParameterError as
// computeScanUpdates does, leaving the tree unchanged. OctoMap's warnings on stderr for rays that
// leave the key range are not printed.
void insertPointCloud(octomap::OcTree& tree, const octomap::Pointcloud& cloud,
                      const octomap::point3d& origin, double max_range, bool threaded = true);

}  // namespace surfront
