// The clusters of the thinned voxels that the contour stage treats together, kept from one update of
// the incremental pipeline (kernels/frontier_tracker.h) to the next.
//
// Two thinned voxels are linked when their squared voxel distance is at most reach2 (the contours'
// merge distance, at least 26-adjacency); a cluster is a connected component of that relation.
// Chaining, spur pruning and end merging never reach across clusters, so the contours of a union of
// whole clusters are extracted from its voxels alone. The voxels sit in cubic cells at least as wide
// as the reach (the 27 cells around a voxel's cell hold every voxel it links to), each with its
// cluster's label; a label lists the cells its cluster's voxels are in.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include <tsl/robin_map.h>

#include <surfront/map/voxel_store.h>

namespace surfront {

class ThinnedClusters {
 public:
  ThinnedClusters() = default;
  // Empty, for links within squared voxel distance reach2 (> 0).
  explicit ThinnedClusters(double reach2);

  [[nodiscard]] double reach2() const { return reach2_; }
  [[nodiscard]] std::size_t size() const { return size_; }

  // Lists `voxels` (distinct, not listed yet) without a cluster; the next relabel() gives them one.
  void insert(const std::vector<Index3>& voxels);
  // Takes listed voxels off the list; their clusters must be among the next relabel()'s `gone`.
  void erase(const std::vector<Index3>& voxels);

  // The labels of the clusters holding a listed voxel within reach of a seed (listed or not),
  // ascending.
  [[nodiscard]] std::vector<std::uint32_t> labelsNear(const std::vector<Index3>& seeds) const;
  // The label of a listed voxel's cluster (none before the relabel() after its insert()).
  [[nodiscard]] std::uint32_t labelOf(const Index3& v) const;
  // The listed voxels of a cluster (in no particular order).
  [[nodiscard]] std::vector<Index3> members(std::uint32_t label) const;

  // Labels anew the listed voxels of the clusters `gone` (ascending) and those without a label (inserted since
  // the last relabel), by the connected components of the links among the listed voxels, and
  // returns them. They must be a union of whole clusters: no voxel outside them is linked to one of
  // them (the clusters near every change since the last relabel, as labelsNear() gave them before the
  // change, are).
  std::vector<Index3> relabel(const std::vector<std::uint32_t>& gone);

 private:
  static constexpr std::uint32_t kNone = 0xFFFFFFFFu;
  struct Cell {
    std::vector<Index3> voxels;
    std::vector<std::uint32_t> labels;  // aligned with voxels
    std::uint32_t unlabelled = 0;       // during relabel(): the voxels still without a label
    std::uint32_t visit = 0;            // the last relabel() that listed it
    // The 27 cells around it (itself included) by offset (dx + 1) + 3 (dy + 1) + 9 (dz + 1): their
    // places in cells_, kNone where there is none. Linked when a cell is made; cells are never
    // removed, an emptied one stays (the cells of a map's thinned voxels are few).
    std::array<std::uint32_t, 27> near;
  };
  [[nodiscard]] Index3 cellOf(const Index3& v) const;
  [[nodiscard]] static std::uint64_t keyOf(const Index3& c) { return packBlockIndex(c); }
  // The place of cell c in cells_, kNone when there is none; cellAt makes it when missing.
  [[nodiscard]] std::uint32_t findCell(const Index3& c) const;
  std::uint32_t cellAt(const Index3& c);
  // The listed voxel v's cell and place there; false when v is not listed.
  [[nodiscard]] bool find(const Index3& v, std::uint32_t* cell, std::size_t* at) const;

  double reach2_ = 3.0;
  int cell_ = 2;
  std::size_t size_ = 0;
  std::uint32_t next_label_ = 0;
  std::uint32_t visit_ = 0;
  std::vector<Cell> cells_;
  tsl::robin_map<std::uint64_t, std::uint32_t, BlockKeyHash> cell_index_;
  std::vector<std::uint32_t> unlabelled_cells_;  // cells of the voxels inserted since the last relabel
  tsl::robin_map<std::uint32_t, std::vector<std::uint32_t>> cells_of_;  // per label, its cells
};

}  // namespace surfront
