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
    Cell& c = cells_[cellAt(cellOf(v))];
    c.voxels.push_back(v);
    c.labels.push_back(kNone);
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

const std::vector<Index3>& ThinnedClusters::members(std::uint32_t label) const {
  const auto it = members_.find(label);
  if (it == members_.end()) throw std::logic_error("ThinnedClusters::members: no such label");
  return it->second;
}

std::uint32_t ThinnedClusters::labelOf(const Index3& v) const {
  std::uint32_t id = 0;
  std::size_t at = 0;
  if (!find(v, &id, &at)) throw std::logic_error("ThinnedClusters::labelOf: a voxel that is not listed");
  return cells_[id].labels[at];
}

void ThinnedClusters::relabel(const std::vector<Index3>& voxels, const std::vector<std::uint32_t>& gone) {
  for (const std::uint32_t l : gone) members_.erase(l);
  // The voxels' places, unlabelled; a cell whose voxels all have their label is not scanned again.
  struct Entry {
    std::uint32_t cell;
    std::uint32_t at;
  };
  std::vector<Entry> entries(voxels.size());
  for (std::size_t i = 0; i < voxels.size(); ++i) {
    std::size_t at = 0;
    if (!find(voxels[i], &entries[i].cell, &at)) {
      throw std::logic_error("ThinnedClusters::relabel: a voxel that is not listed");
    }
    entries[i].at = static_cast<std::uint32_t>(at);
    cells_[entries[i].cell].labels[at] = kNone;
    cells_[entries[i].cell].unlabelled = 0;
  }
  for (const Entry& e : entries) ++cells_[e.cell].unlabelled;
  std::vector<Entry> queue;
  std::vector<Index3> cluster;
  for (const Entry& e : entries) {
    if (cells_[e.cell].labels[e.at] != kNone) continue;
    const std::uint32_t label = next_label_++;
    cells_[e.cell].labels[e.at] = label;
    --cells_[e.cell].unlabelled;
    queue.assign(1, e);
    cluster.clear();
    for (std::size_t q = 0; q < queue.size(); ++q) {
      const Index3 u = cells_[queue[q].cell].voxels[queue[q].at];
      cluster.push_back(u);
      for (const std::uint32_t n : cells_[queue[q].cell].near) {
        if (n == kNone) continue;
        Cell& c = cells_[n];
        if (c.unlabelled == 0) continue;
        for (std::size_t k = 0; k < c.voxels.size(); ++k)
          if (c.labels[k] == kNone && static_cast<double>((c.voxels[k] - u).squaredNorm()) <= reach2_) {
            c.labels[k] = label;
            --c.unlabelled;
            queue.push_back({n, static_cast<std::uint32_t>(k)});
          }
      }
    }
    members_.emplace(label, cluster);
  }
}

}  // namespace surfront
