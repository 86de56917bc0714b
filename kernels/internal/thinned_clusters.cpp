#include <surfront/kernels/internal/thinned_clusters.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace surfront {
namespace {

int offsetIndex(int dx, int dy, int dz) { return (dx + 1) + 3 * (dy + 1) + 9 * (dz + 1); }

}  // namespace

ThinnedClusters::ThinnedClusters(double reach2)
    : reach2_(reach2), cell_(std::max(1, static_cast<int>(std::ceil(std::sqrt(reach2))))) {}

Index3 ThinnedClusters::cellOf(const Index3& v) const {
  auto fdiv = [this](int a) { return a >= 0 ? a / cell_ : -((-a + cell_ - 1) / cell_); };
  return Index3(fdiv(v.x()), fdiv(v.y()), fdiv(v.z()));
}

std::uint32_t ThinnedClusters::findCell(const Index3& c) const {
  const auto it = cell_index_.find(keyOf(c));
  return it == cell_index_.end() ? kNone : it->second;
}

std::uint32_t ThinnedClusters::cellAt(const Index3& c) {
  const auto [it, fresh] = cell_index_.try_emplace(keyOf(c), static_cast<std::uint32_t>(cells_.size()));
  const std::uint32_t id = it->second;
  if (!fresh) return id;
  cells_.emplace_back();
  for (int dz = -1; dz <= 1; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const std::uint32_t n = (dx | dy | dz) == 0 ? id : findCell(c + Index3(dx, dy, dz));
        cells_[id].near[static_cast<std::size_t>(offsetIndex(dx, dy, dz))] = n;
        if (n != kNone) cells_[n].near[static_cast<std::size_t>(offsetIndex(-dx, -dy, -dz))] = id;
      }
  return id;
}

bool ThinnedClusters::find(const Index3& v, std::uint32_t* cell, std::size_t* at) const {
  const std::uint32_t id = findCell(cellOf(v));
  if (id == kNone) return false;
  const Cell& c = cells_[id];
  const auto k = std::find(c.voxels.begin(), c.voxels.end(), v);
  if (k == c.voxels.end()) return false;
  *cell = id;
  *at = static_cast<std::size_t>(k - c.voxels.begin());
  return true;
}

void ThinnedClusters::insert(const std::vector<Index3>& voxels) {
  for (const Index3& v : voxels) {
    const std::uint32_t id = cellAt(cellOf(v));
    Cell& c = cells_[id];
    c.voxels.push_back(v);
    c.labels.push_back(kNone);
    unlabelled_cells_.push_back(id);
  }
  size_ += voxels.size();
}

void ThinnedClusters::erase(const std::vector<Index3>& voxels) {
  for (const Index3& v : voxels) {
    std::uint32_t id = 0;
    std::size_t at = 0;
    if (!find(v, &id, &at)) throw std::logic_error("ThinnedClusters::erase: a voxel that is not listed");
    Cell& c = cells_[id];
    c.voxels[at] = c.voxels.back();
    c.labels[at] = c.labels.back();
    c.voxels.pop_back();
    c.labels.pop_back();
    --size_;
  }
}

std::vector<std::uint32_t> ThinnedClusters::labelsNear(const std::vector<Index3>& seeds) const {
  std::vector<std::uint32_t> out;
  for (const Index3& s : seeds) {
    const Index3 c = cellOf(s);
    const std::uint32_t id = findCell(c);
    for (int k = 0; k < 27; ++k) {
      const std::uint32_t n = id != kNone ? cells_[id].near[static_cast<std::size_t>(k)]
                                          : findCell(c + Index3(k % 3 - 1, (k / 3) % 3 - 1, k / 9 - 1));
      if (n == kNone) continue;
      const Cell& cell = cells_[n];
      for (std::size_t i = 0; i < cell.voxels.size(); ++i)
        if (static_cast<double>((cell.voxels[i] - s).squaredNorm()) <= reach2_) out.push_back(cell.labels[i]);
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

std::vector<Index3> ThinnedClusters::members(std::uint32_t label) const {
  const auto it = cells_of_.find(label);
  if (it == cells_of_.end()) throw std::logic_error("ThinnedClusters::members: no such label");
  std::vector<Index3> out;
  for (const std::uint32_t id : it->second) {
    const Cell& c = cells_[id];
    for (std::size_t k = 0; k < c.voxels.size(); ++k)
      if (c.labels[k] == label) out.push_back(c.voxels[k]);
  }
  return out;
}

std::uint32_t ThinnedClusters::labelOf(const Index3& v) const {
  std::uint32_t id = 0;
  std::size_t at = 0;
  if (!find(v, &id, &at)) throw std::logic_error("ThinnedClusters::labelOf: a voxel that is not listed");
  return cells_[id].labels[at];
}

std::vector<Index3> ThinnedClusters::relabel(const std::vector<std::uint32_t>& gone) {
  // The cells to visit: those of the clusters gone and of the voxels without a label. Their voxels of
  // those clusters or without a label are unlabelled; a cell whose voxels all have their label is not
  // scanned again.
  ++visit_;
  std::vector<std::uint32_t> cells = std::move(unlabelled_cells_);
  unlabelled_cells_.clear();
  for (const std::uint32_t l : gone) {
    const auto it = cells_of_.find(l);
    if (it == cells_of_.end()) throw std::logic_error("ThinnedClusters::relabel: no such label");
    cells.insert(cells.end(), it->second.begin(), it->second.end());
    cells_of_.erase(it);
  }
  std::size_t distinct = 0;
  for (const std::uint32_t id : cells) {
    Cell& c = cells_[id];
    if (c.visit == visit_) continue;
    c.visit = visit_;
    c.unlabelled = 0;
    for (std::uint32_t& label : c.labels)
      if (label == kNone || std::binary_search(gone.begin(), gone.end(), label)) {
        label = kNone;
        ++c.unlabelled;
      }
    cells[distinct++] = id;
  }
  cells.resize(distinct);
  struct Entry {
    std::uint32_t cell;
    std::uint32_t at;
  };
  std::vector<Index3> out;
  std::vector<Entry> queue;
  std::vector<std::uint32_t> cluster_cells;
  for (const std::uint32_t start : cells) {
    for (std::uint32_t at = 0; cells_[start].unlabelled > 0 && at < cells_[start].voxels.size(); ++at) {
      if (cells_[start].labels[at] != kNone) continue;
      const std::uint32_t label = next_label_++;
      cells_[start].labels[at] = label;
      --cells_[start].unlabelled;
      queue.assign(1, {start, at});
      cluster_cells.clear();
      for (std::size_t q = 0; q < queue.size(); ++q) {
        const Cell& home = cells_[queue[q].cell];
        const Index3 u = home.voxels[queue[q].at];
        out.push_back(u);
        if (home.visit != visit_ + 1) {
          // First voxel of the cluster in this cell (visit_ + 1 marks the cells of the current one).
          cells_[queue[q].cell].visit = visit_ + 1;
          cluster_cells.push_back(queue[q].cell);
        }
        for (const std::uint32_t n : cells_[queue[q].cell].near) {
          if (n == kNone) continue;
          Cell& c = cells_[n];
          if (c.unlabelled == 0) continue;
          for (std::uint32_t k = 0; k < c.voxels.size(); ++k)
            if (c.labels[k] == kNone && static_cast<double>((c.voxels[k] - u).squaredNorm()) <= reach2_) {
              c.labels[k] = label;
              --c.unlabelled;
              queue.push_back({n, k});
            }
        }
      }
      for (const std::uint32_t id : cluster_cells) cells_[id].visit = visit_;
      cells_of_.emplace(label, cluster_cells);
    }
  }
  ++visit_;  // the marks of the clusters' cells (visit_ + 1) are spent
  return out;
}

}  // namespace surfront
