// Surface frontiers kept up to date as the map changes (docs/design.md §3.8): after each batch of edits
// of a VoxelStore, every stage is recomputed only where its input changed, and the result is the one a
// full Pipeline::run on the store gives.
//
// The stencil stages (normals, edges, boundary filter) redo the voxels within their halo of a changed
// voxel (the tracker keeps each block's occupied and known masks as of the last update, so a changed
// voxel is a bit of their difference): a voxel's output depends only on the store within a fixed
// distance of it (the normals' cube, the edge stencil's neighbours, the boundary traces' length), so
// elsewhere it is copied. Thinning is
// redone for the connected frontier components (26-connectivity) that hold or touch a voxel whose
// frontier membership or normal changed: the hit-or-miss elements read a voxel's 26 neighbours only,
// so components thin independently. Contours are redone for the clusters of thinned voxels (linked
// within the merge distance, or 26-adjacent) that hold or come within that distance of a changed
// thinned voxel: chaining, spur pruning and end merging never reach across clusters. Segments follow
// their contours: a contour extracted again equal to one it replaces keeps its segments and
// representatives. Representatives are made for the new contours, and redone on a known contour's
// segments that hold one whose store probes reach a changed voxel.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <surfront/kernels/frontier_types.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/kernels/slot_index.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

class ThinnedClusters;

// What one SurfaceFrontierTracker::update did.
struct FrontierUpdate {
  // True when the whole pipeline ran: the first update, or a store the tracker does not follow.
  bool full = false;
  std::size_t changed_blocks = 0;     // blocks edited since the previous update
  std::size_t recomputed_blocks = 0;  // blocks the boundary filter (the widest stencil) redid
  std::size_t rethinned_voxels = 0;   // frontier voxels of the components thinned again
  std::size_t recomputed_contours = 0;  // contours extracted again or whose representatives were redone
  // Stable ids (SurfaceFrontierTracker::representativeIds) of the representatives that appeared and
  // of those that are gone, ascending. A representative whose every field but its position in the list
  // is unchanged keeps its id and is in neither list.
  std::vector<std::uint64_t> added;
  std::vector<std::uint64_t> removed;
  std::vector<StageRecord> stages;  // the seven stages' times and output counts, as Pipeline::run's
  double total_ms = 0.0;
};

// The first difference between two frontier results, stage by stage (the normals, edges, frontier
// and thinned voxels with their normals, the contours, segments and representatives field for field,
// the stages' names and counts; times aside), as a short description; empty when they are equal.
// `surfront live --compare-full` checks SurfaceFrontierTracker against Pipeline::run with it.
[[nodiscard]] std::string frontierDifference(const FrontierResult& a, const FrontierResult& b);

// Follows one VoxelStore (the object given to the first update) through its edits. Not thread-safe;
// the stages run in parallel when `threaded`, and the result is the same for any thread count.
class SurfaceFrontierTracker {
 public:
  // Validates the parameters (throws ParameterError).
  explicit SurfaceFrontierTracker(const PipelineParams& params = {});

  [[nodiscard]] const PipelineParams& params() const { return pipeline_.params(); }

  // Brings the frontiers up to date with `store`, whose exposed list must be up to date
  // (std::logic_error otherwise). Incremental when `store` is the store of the previous update, edited
  // since only by VoxelStore's edits (blocks appended, versions growing); otherwise the full pipeline.
  FrontierUpdate update(const VoxelStore& store, bool threaded = true);

  // The frontiers of the store as of the last update: equal, field for field, to Pipeline::run on it
  // (representative ids included: their positions in the list). Empty before the first update.
  [[nodiscard]] const FrontierResult& result() const { return result_; }
  // Per representative of result(), an id that stays with it across updates while it is unchanged.
  [[nodiscard]] const std::vector<std::uint64_t>& representativeIds() const { return ids_; }

  // Forgets the followed store: the next update runs the full pipeline.
  void reset();

 private:
  // The segments and representatives of one contour, with their contour and segment fields relative to
  // it (0 and 0-based), and the representatives' stable ids.
  struct ContourPart {
    std::vector<Segment> segments;
    std::vector<Representative> representatives;
    std::vector<std::uint64_t> ids;
    // The box of the representatives' voxels, once `bounded` (worked out when first needed).
    Index3 lo = Index3::Zero(), hi = Index3::Zero();
    bool bounded = false;
  };

  FrontierUpdate runFull(const VoxelStore& store, bool threaded);
  // update() for the followed store, edited since the last update.
  FrontierUpdate updateIncremental(const VoxelStore& store, bool threaded);
  // Writes result_'s contours, segments and representatives (and ids_, parts_) from the contours with
  // their parts, the first `sorted_prefix` of which are in Pipeline::run's order.
  void assemble(std::vector<Contour> contours, std::vector<ContourPart> parts, std::size_t sorted_prefix);
  // The parts of `contours` contours from their segments and representatives (Pipeline::run's fields).
  [[nodiscard]] static std::vector<ContourPart> partsOf(std::size_t contours, std::span<const Segment> segments,
                                                        std::span<const Representative> reps);

  Pipeline pipeline_;
  FrontierResult result_;
  std::vector<std::uint64_t> ids_;
  std::vector<ContourPart> parts_;  // aligned with result_.contours
  std::uint64_t next_id_ = 0;
  // The followed store as of the last update.
  const VoxelStore* store_ = nullptr;
  std::uint64_t version_ = 0;
  std::size_t block_count_ = 0;
  SlotIndex edge_index_, frontier_index_;  // of result_.edges and result_.frontier
  SlotIndex thinned_index_;                // of result_.thinned
  // Per slot, the store's occupied and known voxels as of the last update: what changed since is the
  // difference, voxel by voxel.
  std::vector<BlockMask> seen_occupied_, seen_known_;
  // The clusters of result_.thinned that the contour stage extracts together
  // (kernels/internal/thinned_clusters.h), held through a pointer that copies deeply: the class is
  // not a public header.
  class ClustersSlot {
   public:
    ClustersSlot();
    ClustersSlot(const ClustersSlot&);
    ClustersSlot(ClustersSlot&&) noexcept;
    ClustersSlot& operator=(const ClustersSlot&);
    ClustersSlot& operator=(ClustersSlot&&) noexcept;
    ~ClustersSlot();
    std::unique_ptr<ThinnedClusters> clusters;
  };
  ClustersSlot clusters_;
};

}  // namespace surfront
