#include <surfront/kernels/frontier_tracker.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

#include <tsl/robin_map.h>
#include <tsl/robin_set.h>

#include <surfront/core/relayout.h>
#include <surfront/core/timing.h>
#include <surfront/kernels/internal/stage_reuse.h>
#include <surfront/kernels/internal/thinned_clusters.h>

namespace surfront {
namespace {

// How far, in voxels (Chebyshev distance), a changed voxel of the store reaches into each stage's
// output (docs/design.md §3.8).
struct Halos {
  int normals = 1, edges = 1, boundary = 1, representatives = 1;
};

// Below these sizes an update's thinning and contour extraction (voxels) and its segmentation and
// representatives (contours, segments) run on the calling thread: the few hundred voxels or few
// dozen segments of a scan take less time than handing ranges to the pool costs.
constexpr std::size_t kParallelVoxelsFrom = 4096;
constexpr std::size_t kParallelPiecesFrom = 64;

// The same in blocks.
int blocksOf(int voxels) { return std::max(1, (voxels + kBlockSide - 1) / kBlockSide); }

Halos voxelHalos(const PipelineParams& p, double resolution_m) {
  // A normal reads the (2r + 1)^3 cube; being exposed reads the six faces.
  const int normals = std::max(1, p.normals.radius_vox);
  // An edge reads its 26 neighbours' occupancy and their normals.
  const int edges = 1 + normals;
  // The boundary filter reads the Unknown faces, the edge voxels of the axis cube and, along each
  // trace, the normals of the voxels it steps on and the exposed neighbours it chooses from. A step
  // moves at least one voxel and a trace stops once it has run d_thickness (in float), one step spare.
  const double d_vox = static_cast<float>(p.boundary.d_thickness_m / resolution_m);
  const int steps = static_cast<int>(std::ceil(d_vox)) + 1;
  const int boundary = std::max({1 + normals, p.boundary.edge_axis_radius_vox + edges, steps + normals, steps + 2});
  // A representative probes up to probe_distance plus one voxel along n from a contour voxel's centre.
  const int probe_steps = std::max(1, static_cast<int>(std::lround(p.representatives.probe_distance_m / resolution_m)));
  const int representatives = probe_steps + 2;
  return {normals, edges, boundary, representatives};
}

// The squared voxel distance within which two thinned voxels are in one cluster of the contour stage:
// the merge distance, and at least 26-adjacency.
double linkReach2(const PipelineParams& p, double resolution_m) {
  const double reach_vox = p.contours.d_merge_m / resolution_m;
  return std::max(3.0, reach_vox * reach_vox * (1.0 + 1e-9));
}

// The changed voxels of one block (whose state differs from the masks seen at the previous update),
// boxed per octant of the block: a box of voxel indices (inclusive corners) and the block's slot.
struct ChangeBox {
  Index3 lo, hi;
  std::size_t slot;
};

// The boxes of the changed voxels of the `changed` slots against the masks seen before (slots past
// their end were not seen: all their known voxels changed), and the slots that hold one, ascending.
std::vector<ChangeBox> changedVoxelBoxes(const VoxelStore& store, const std::vector<std::size_t>& changed,
                                         const std::vector<BlockMask>& seen_occupied,
                                         const std::vector<BlockMask>& seen_known,
                                         std::vector<std::size_t>* with_change) {
  std::vector<ChangeBox> boxes;
  for (const std::size_t s : changed) {
    const VoxelBlock& b = store.block(s);
    BlockMask d;
    for (int w = 0; w < kMaskWords; ++w) {
      d.words[w] = s < seen_occupied.size()
                       ? (b.occupied.words[w] ^ seen_occupied[s].words[w]) | (b.known.words[w] ^ seen_known[s].words[w])
                       : b.known.words[w];
    }
    if (!d.any()) continue;
    with_change->push_back(s);
    std::array<Index3, 8> lo, hi;
    lo.fill(Index3::Constant(kBlockSide));
    hi.fill(Index3::Constant(-1));
    d.forEachSet([&](int l) {
      const Index3 c = localCoords(l);
      const int o = (c.x() >> 2) + 2 * (c.y() >> 2) + 4 * (c.z() >> 2);
      lo[o] = lo[o].cwiseMin(c);
      hi[o] = hi[o].cwiseMax(c);
    });
    const Index3 origin = b.index * kBlockSide;
    for (int o = 0; o < 8; ++o)
      if (hi[o].x() >= 0) boxes.push_back({origin + lo[o], origin + hi[o], s});
  }
  return boxes;
}

// Per slot, the voxels within Chebyshev distance radii[k] of a box, for each k: masks[k], and in
// dirty[k] 1 for the slots with one and for every slot from first_new on (blocks new since the
// previous update). One pass over the boxes and the blocks the widest radius reaches.
template <std::size_t N>
void dilateBoxes(const VoxelStore& store, const std::vector<ChangeBox>& boxes, const std::array<int, N>& radii,
                 std::size_t first_new, std::array<SlotMasks, N>* masks, std::array<std::vector<std::uint8_t>, N>* dirty) {
  const int widest = *std::max_element(radii.begin(), radii.end());
  for (std::size_t k = 0; k < N; ++k) {
    (*masks)[k].reserve(4 * boxes.size());
    (*dirty)[k].assign(store.blockCount(), 0);
    for (std::size_t s = first_new; s < store.blockCount(); ++s) (*dirty)[k][s] = 1;
  }
  for (const ChangeBox& box : boxes) {
    const Index3 lo = box.lo - Index3::Constant(widest), hi = box.hi + Index3::Constant(widest);
    const Index3 home = store.block(box.slot).index;
    for (int bz = lo.z() >> kBlockBits; bz <= hi.z() >> kBlockBits; ++bz)
      for (int by = lo.y() >> kBlockBits; by <= hi.y() >> kBlockBits; ++by)
        for (int bx = lo.x() >> kBlockBits; bx <= hi.x() >> kBlockBits; ++bx) {
          const Index3 bi(bx, by, bz);
          const Index3 d = bi - home;
          // Within a block of the box's own, the neighbour table; farther (wide halos), a lookup.
          const std::int64_t slot = d.cwiseAbs().maxCoeff() <= 1
                                        ? store.neighborSlot(box.slot, (d.x() + 1) + 3 * (d.y() + 1) + 9 * (d.z() + 1))
                                        : store.findSlot(bi);
          if (slot < 0) continue;
          const Index3 base = bi * kBlockSide;
          for (std::size_t k = 0; k < N; ++k) {
            const Index3 first = (box.lo - Index3::Constant(radii[k]) - base).cwiseMax(0);
            const Index3 last = (box.hi + Index3::Constant(radii[k]) - base).cwiseMin(kBlockSide - 1);
            if ((first.array() > last.array()).any()) continue;  // the block is beyond this radius
            const std::uint64_t xs = ((std::uint64_t{2} << last.x()) - 1) & ~((std::uint64_t{1} << first.x()) - 1);
            std::uint64_t plane = 0;
            for (int y = first.y(); y <= last.y(); ++y) plane |= xs << (kBlockSide * y);
            BlockMask& m = (*masks)[k][static_cast<std::uint32_t>(slot)];
            for (int z = first.z(); z <= last.z(); ++z) m.words[z] |= plane;
            (*dirty)[k][static_cast<std::size_t>(slot)] = 1;
          }
        }
  }
}

// Per slot, 1 for the blocks within `rings` blocks of a seed slot.
std::vector<std::uint8_t> dilateSlots(const VoxelStore& store, const std::vector<std::size_t>& seeds, int rings) {
  std::vector<std::uint8_t> mark(store.blockCount(), 0);
  if (rings == 1) {
    for (const std::size_t s : seeds)
      for (int i = 0; i < 27; ++i) {
        const std::int32_t n = store.neighborSlot(s, i);
        if (n >= 0) mark[static_cast<std::size_t>(n)] = 1;
      }
    return mark;
  }
  // Wider halos cross absent blocks, which the neighbour table does not: look the box up.
  for (const std::size_t s : seeds) {
    const Index3 c = store.block(s).index;
    for (int dz = -rings; dz <= rings; ++dz)
      for (int dy = -rings; dy <= rings; ++dy)
        for (int dx = -rings; dx <= rings; ++dx) {
          const std::int64_t n = store.findSlot(c + Index3(dx, dy, dz));
          if (n >= 0) mark[static_cast<std::size_t>(n)] = 1;
        }
  }
  return mark;
}


// Calls f(slot, local) for every voxel of the masks (slots in the map's order).
template <class F>
void forEachVoxel(const SlotMasks& m, F&& f) {
  for (const auto& entry : m) {
    const std::uint32_t slot = entry.first;
    entry.second.forEachSet([&](int l) { f(slot, l); });
  }
}

bool testIn(const SlotMasks& m, std::size_t slot, int local) {
  const auto it = m.find(static_cast<std::uint32_t>(slot));
  return it != m.end() && it->second.test(local);
}

// The neighbour of voxel `local` of block `slot` at offset k (kNeighborOffsets): its block's slot
// (-1 when absent) and local index.
std::int32_t neighborOf(const VoxelStore& store, std::size_t slot, int local, int k, int* out_local) {
  const Index3 p = localCoords(local);
  const auto& o = kNeighborOffsets[static_cast<std::size_t>(k)];
  const int x = p.x() + o[0], y = p.y() + o[1], z = p.z() + o[2];
  const int i = ((x >> kBlockBits) + 1) + 3 * ((y >> kBlockBits) + 1) + 9 * ((z >> kBlockBits) + 1);
  *out_local = localIndex(x & 7, y & 7, z & 7);
  return store.neighborSlot(slot, i);
}

// Contours in the order extractContours returns them: voxel sequences lexicographically, then open
// before closed.
bool contourLess(const Contour& a, const Contour& b) {
  const std::size_t n = std::min(a.voxels.size(), b.voxels.size());
  for (std::size_t i = 0; i < n; ++i)
    if (a.voxels[i] != b.voxels[i]) return lexLess(a.voxels[i], b.voxels[i]);
  if (a.voxels.size() != b.voxels.size()) return a.voxels.size() < b.voxels.size();
  return !a.closed && b.closed;
}

// Contours equal field for field.
bool sameContour(const Contour& a, const Contour& b) {
  return a.closed == b.closed && a.length_m == b.length_m && a.voxels == b.voxels && a.normals == b.normals;
}

// Every field but the position fields (id, segment).
bool sameRepresentative(const Representative& a, const Representative& b) {
  return a.p == b.p && a.length == b.length && a.parent_length == b.parent_length && a.corner_1 == b.corner_1 &&
         a.corner_2 == b.corner_2 && a.parent_corner_1 == b.parent_corner_1 &&
         a.parent_corner_2 == b.parent_corner_2 && a.f_grad == b.f_grad && a.n == b.n && a.s == b.s &&
         a.is_floor == b.is_floor;
}

std::uint64_t pointKey(const Eigen::Vector3d& p) {
  // Representatives sit on voxel centres; the key need only be equal for equal points.
  const Eigen::Vector3i q(static_cast<int>(std::floor(p.x() * 64.0)), static_cast<int>(std::floor(p.y() * 64.0)),
                          static_cast<int>(std::floor(p.z() * 64.0)));
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(q.x())) * 0x9E3779B97F4A7C15ULL) ^
         (static_cast<std::uint64_t>(static_cast<std::uint32_t>(q.y())) * 0xC2B2AE3D27D4EB4FULL) ^
         static_cast<std::uint64_t>(static_cast<std::uint32_t>(q.z()));
}

}  // namespace

SurfaceFrontierTracker::ClustersSlot::ClustersSlot() = default;
SurfaceFrontierTracker::ClustersSlot::ClustersSlot(const ClustersSlot& o)
    : clusters(o.clusters ? std::make_unique<ThinnedClusters>(*o.clusters) : nullptr) {}
SurfaceFrontierTracker::ClustersSlot::ClustersSlot(ClustersSlot&&) noexcept = default;
SurfaceFrontierTracker::ClustersSlot& SurfaceFrontierTracker::ClustersSlot::operator=(const ClustersSlot& o) {
  if (this != &o) clusters = o.clusters ? std::make_unique<ThinnedClusters>(*o.clusters) : nullptr;
  return *this;
}
SurfaceFrontierTracker::ClustersSlot& SurfaceFrontierTracker::ClustersSlot::operator=(ClustersSlot&&) noexcept =
    default;
SurfaceFrontierTracker::ClustersSlot::~ClustersSlot() = default;

SurfaceFrontierTracker::SurfaceFrontierTracker(const PipelineParams& params) : pipeline_(params) {}

void SurfaceFrontierTracker::reset() {
  result_ = FrontierResult{};
  ids_.clear();
  parts_.clear();
  store_ = nullptr;
  version_ = 0;
  block_count_ = 0;
  edge_index_ = SlotIndex();
  frontier_index_ = SlotIndex();
  thinned_index_ = SlotIndex();
  clusters_.clusters.reset();
  seen_occupied_.clear();
  seen_known_.clear();
}

std::vector<SurfaceFrontierTracker::ContourPart> SurfaceFrontierTracker::partsOf(
    std::size_t contours, std::span<const Segment> segments, std::span<const Representative> reps) {
  std::vector<ContourPart> parts(contours);
  std::vector<std::uint32_t> local_segment(segments.size());
  for (std::size_t i = 0; i < segments.size(); ++i) {
    ContourPart& part = parts[segments[i].contour];
    local_segment[i] = static_cast<std::uint32_t>(part.segments.size());
    Segment s = segments[i];
    s.contour = 0;
    part.segments.push_back(s);
  }
  for (const Representative& r : reps) {
    ContourPart& part = parts[segments[r.segment].contour];
    Representative q = r;
    q.segment = local_segment[r.segment];
    q.id = 0;
    part.representatives.push_back(q);
  }
  return parts;
}

void SurfaceFrontierTracker::assemble(std::vector<Contour> contours, std::vector<ContourPart> parts,
                                      std::size_t sorted_prefix) {
  // Pipeline::run's order: the sorted prefix merged with the rest, sorted (ties keep the entries'
  // order, as a stable sort of the whole does).
  std::vector<std::uint32_t> order(contours.size());
  std::iota(order.begin(), order.end(), 0u);
  const auto less = [&](std::uint32_t a, std::uint32_t b) { return contourLess(contours[a], contours[b]); };
  const auto middle = order.begin() + static_cast<std::ptrdiff_t>(std::min(sorted_prefix, order.size()));
  if (!std::is_sorted(middle, order.end(), less)) std::stable_sort(middle, order.end(), less);
  std::inplace_merge(order.begin(), middle, order.end(), less);
  result_.contours.clear();
  result_.segments.clear();
  result_.representatives.clear();
  ids_.clear();
  parts_.clear();
  result_.contours.reserve(contours.size());
  parts_.reserve(contours.size());
  for (const std::uint32_t c : order) {
    const auto contour_index = static_cast<std::uint32_t>(result_.contours.size());
    const auto first_segment = static_cast<std::uint32_t>(result_.segments.size());
    for (Segment s : parts[c].segments) {
      s.contour = contour_index;
      result_.segments.push_back(s);
    }
    for (std::size_t k = 0; k < parts[c].representatives.size(); ++k) {
      Representative r = parts[c].representatives[k];
      r.segment += first_segment;
      r.id = static_cast<std::uint32_t>(result_.representatives.size());
      result_.representatives.push_back(r);
      ids_.push_back(parts[c].ids[k]);
    }
    result_.contours.push_back(std::move(contours[c]));
    parts_.push_back(std::move(parts[c]));
  }
}

FrontierUpdate SurfaceFrontierTracker::runFull(const VoxelStore& store, bool threaded) {
  FrontierUpdate up;
  up.full = true;
  up.changed_blocks = store.blockCount();
  up.recomputed_blocks = store.blockCount();
  for (const std::uint64_t id : ids_) up.removed.push_back(id);
  std::sort(up.removed.begin(), up.removed.end());

  FrontierResult r = pipeline_.run(store, threaded);
  up.stages = r.stages;
  up.total_ms = r.total_ms;
  std::vector<ContourPart> parts = partsOf(r.contours.size(), r.segments, r.representatives);
  for (ContourPart& part : parts)
    for (std::size_t k = 0; k < part.representatives.size(); ++k) {
      part.ids.push_back(next_id_);
      up.added.push_back(next_id_++);
    }
  up.rethinned_voxels = r.frontier.voxels.size();
  up.recomputed_contours = r.contours.size();
  result_ = std::move(r);
  std::vector<Contour> contours = std::move(result_.contours);
  const std::size_t sorted = contours.size();
  assemble(std::move(contours), std::move(parts), sorted);

  edge_index_ = SlotIndex(store, result_.edges.voxels, threaded);
  frontier_index_ = SlotIndex(store, result_.frontier.voxels, threaded);
  thinned_index_ = SlotIndex(store, result_.thinned.voxels, threaded);
  clusters_.clusters = std::make_unique<ThinnedClusters>(linkReach2(pipeline_.params(), store.resolution()));
  clusters_.clusters->insert(result_.thinned.voxels);
  (void)clusters_.clusters->relabel({});
  seen_occupied_.resize(store.blockCount());
  seen_known_.resize(store.blockCount());
  for (std::size_t s = 0; s < store.blockCount(); ++s) {
    seen_occupied_[s] = store.block(s).occupied;
    seen_known_[s] = store.block(s).known;
  }
  store_ = &store;
  version_ = store.version();
  block_count_ = store.blockCount();
  return up;
}

std::string frontierDifference(const FrontierResult& a, const FrontierResult& b) {
  auto sets = [](const VoxelSet& x, const VoxelSet& y, const char* what) -> std::string {
    if (x.voxels.size() != y.voxels.size()) {
      return std::string(what) + ": " + std::to_string(x.voxels.size()) + " voxels against " +
             std::to_string(y.voxels.size());
    }
    if (x.voxels != y.voxels) return std::string(what) + ": other voxels";
    if (x.normals != y.normals) return std::string(what) + ": other normals";
    return {};
  };
  if (a.normals.voxels != b.normals.voxels || a.normals.normals != b.normals.normals ||
      a.normals.valid != b.normals.valid) {
    return "normals differ";
  }
  for (const std::string& d : {sets(a.edges, b.edges, "edges"), sets(a.frontier, b.frontier, "frontier"),
                               sets(a.thinned, b.thinned, "thinned")}) {
    if (!d.empty()) return d;
  }
  if (a.contours.size() != b.contours.size()) {
    return "contours: " + std::to_string(a.contours.size()) + " against " + std::to_string(b.contours.size());
  }
  for (std::size_t c = 0; c < a.contours.size(); ++c) {
    const Contour &x = a.contours[c], &y = b.contours[c];
    if (x.voxels != y.voxels || x.normals != y.normals || x.closed != y.closed || x.length_m != y.length_m) {
      return "contour " + std::to_string(c) + " differs";
    }
  }
  if (a.segments.size() != b.segments.size()) {
    return "segments: " + std::to_string(a.segments.size()) + " against " + std::to_string(b.segments.size());
  }
  for (std::size_t i = 0; i < a.segments.size(); ++i) {
    const Segment &x = a.segments[i], &y = b.segments[i];
    if (x.contour != y.contour || x.begin != y.begin || x.end != y.end || x.length_m != y.length_m) {
      return "segment " + std::to_string(i) + " differs";
    }
  }
  if (a.representatives.size() != b.representatives.size()) {
    return "representatives: " + std::to_string(a.representatives.size()) + " against " +
           std::to_string(b.representatives.size());
  }
  for (std::size_t i = 0; i < a.representatives.size(); ++i) {
    const Representative &x = a.representatives[i], &y = b.representatives[i];
    const bool same = x.id == y.id && x.segment == y.segment && x.p == y.p && x.length == y.length &&
                      x.parent_length == y.parent_length && x.corner_1 == y.corner_1 && x.corner_2 == y.corner_2 &&
                      x.parent_corner_1 == y.parent_corner_1 && x.parent_corner_2 == y.parent_corner_2 &&
                      x.f_grad == y.f_grad && x.n == y.n && x.s == y.s && x.is_floor == y.is_floor;
    if (!same) return "representative " + std::to_string(i) + " differs";
  }
  if (a.stages.size() != b.stages.size()) return "the stage lists differ";
  for (std::size_t k = 0; k < a.stages.size(); ++k) {
    if (a.stages[k].name != b.stages[k].name || a.stages[k].count != b.stages[k].count) {
      return "stage " + a.stages[k].name + ": count " + std::to_string(a.stages[k].count) + " against " +
             std::to_string(b.stages[k].count);
    }
  }
  return {};
}

FrontierUpdate SurfaceFrontierTracker::update(const VoxelStore& store, bool threaded) {
  (void)store.exposedVoxels();  // std::logic_error when stale
  const bool follows = store_ == &store && store.blockCount() >= block_count_ && store.version() >= version_ &&
                       result_.normals.voxels.size() == result_.normals.valid.size() &&
                       clusters_.clusters != nullptr;
  if (!follows) return runFull(store, threaded);
  if (store.version() == version_ && store.blockCount() == block_count_) {
    // Not edited since: the result stands (the stages with their counts, no time spent).
    FrontierUpdate up;
    up.stages = result_.stages;
    for (StageRecord& r : up.stages) r.ms = 0.0;
    return up;
  }
  try {
    return updateIncremental(store, threaded);
  } catch (...) {
    reset();  // the stages take the previous output over: it is gone
    throw;
  }
}

FrontierUpdate SurfaceFrontierTracker::updateIncremental(const VoxelStore& store, bool threaded) {
  FrontierUpdate up;
  StageClock clock(&up.stages);
  auto record = [&](const char* name, std::size_t count) { clock.record(name, count); };
  const PipelineParams& p = pipeline_.params();
  const double res = store.resolution();
  const std::vector<std::size_t> edited = store.changedSince(version_);
  up.changed_blocks = edited.size();
  const Halos halo = voxelHalos(p, res);

  // 1-3: the stencil stages on the voxels within their halos of a changed voxel (the blocks edited
  // since the last update, against the states seen then).
  std::vector<std::size_t> changed;
  const std::vector<ChangeBox> boxes = changedVoxelBoxes(store, edited, seen_occupied_, seen_known_, &changed);
  std::array<SlotMasks, 3> halo_voxels;
  std::array<std::vector<std::uint8_t>, 3> halo_dirty;
  dilateBoxes(store, boxes, std::array<int, 3>{halo.normals, halo.edges, halo.boundary}, block_count_, &halo_voxels,
              &halo_dirty);
  const SlotMasks &voxels_n = halo_voxels[0], &voxels_e = halo_voxels[1], &voxels_b = halo_voxels[2];
  const std::vector<std::uint8_t> &dirty_n = halo_dirty[0], &dirty_e = halo_dirty[1], &dirty_b = halo_dirty[2];
  up.recomputed_blocks = static_cast<std::size_t>(std::count(dirty_b.begin(), dirty_b.end(), 1));
  SurfaceNormals normals =
      computeNormalsReusing(store, p.normals, std::move(result_.normals), {&dirty_n, block_count_, &voxels_n}, threaded);
  record("normals", normals.voxels.size());
  SlotIndex edge_index, frontier_index;
  VoxelSet edges = detectEdgesReusing(store, normals, p.edges, std::move(result_.edges), std::move(edge_index_),
                                      {&dirty_e, block_count_, &voxels_e}, &edge_index, threaded);
  record("edges", edges.voxels.size());
  // 4 needs the frontier voxels whose membership or normal changed (only in blocks the filter redid).
  SlotMasks delta_f;
  VoxelSet frontier = filterBoundaryReusing(store, normals, edges, edge_index, p.boundary, std::move(result_.frontier),
                                            std::move(frontier_index_), {&dirty_b, block_count_, &voxels_b},
                                            &frontier_index, &delta_f, threaded);
  record("boundary", frontier.voxels.size());

  // 4: the components that hold or touch a changed frontier voxel, thinned again.
  SlotMasks component;
  std::vector<std::pair<std::uint32_t, std::uint16_t>> queue;
  auto enter = [&](std::size_t slot, int local) {
    if (!frontier_index.mask(slot).test(local)) return;
    BlockMask& m = component[static_cast<std::uint32_t>(slot)];
    if (m.test(local)) return;
    m.set(local);
    queue.emplace_back(static_cast<std::uint32_t>(slot), static_cast<std::uint16_t>(local));
  };
  auto enterNeighbours = [&](std::size_t slot, int local) {
    for (int k = 0; k < 26; ++k) {
      int nl = 0;
      const std::int32_t ns = neighborOf(store, slot, local, k, &nl);
      if (ns >= 0) enter(static_cast<std::size_t>(ns), nl);
    }
  };
  forEachVoxel(delta_f, [&](std::uint32_t slot, int l) {
    enter(slot, l);
    enterNeighbours(slot, l);
  });
  for (std::size_t k = 0; k < queue.size(); ++k) enterNeighbours(queue[k].first, queue[k].second);
  std::vector<std::uint32_t> component_slots;
  for (const auto& entry : component) component_slots.push_back(entry.first);
  std::sort(component_slots.begin(), component_slots.end());
  VoxelSet to_thin;
  for (const std::uint32_t s : component_slots) {
    const SlotIndex::BlockView view = frontier_index.viewOfSlot(s);
    component.at(s).forEachSet([&](int l) {
      to_thin.voxels.push_back(store.block(s).voxelIndex(l));
      to_thin.normals.push_back(frontier.normals[view.position(l)]);
    });
  }
  up.rethinned_voxels = to_thin.voxels.size();
  const VoxelSet thinned_part = thinFrontier(to_thin, p.thinning, threaded && to_thin.voxels.size() >= kParallelVoxelsFrom);
  SlotMasks thinned_now;
  for (const Index3& v : thinned_part.voxels)
    thinned_now[static_cast<std::uint32_t>(store.findSlot(blockIndexOf(v)))].set(localIndexOf(v));
  // The thinned voxels that changed (appeared, went, or changed their normal).
  std::vector<Index3> delta_t, thinned_gone, thinned_new;
  auto was_thinned = [&](std::size_t s, int l) { return s < thinned_index_.slotCount() && thinned_index_.mask(s).test(l); };
  forEachVoxel(component, [&](std::uint32_t slot, int l) {
    const bool was = was_thinned(slot, l), is = testIn(thinned_now, slot, l);
    if (was == is && !(was && testIn(delta_f, slot, l))) return;
    const Index3 v = store.block(slot).voxelIndex(l);
    delta_t.push_back(v);
    if (was != is) (was ? thinned_gone : thinned_new).push_back(v);
  });
  forEachVoxel(delta_f, [&](std::uint32_t slot, int l) {
    if (frontier_index.mask(slot).test(l) || !was_thinned(slot, l)) return;
    const Index3 v = store.block(slot).voxelIndex(l);
    delta_t.push_back(v);
    thinned_gone.push_back(v);
  });
  // The thinned list brought to the new layout in place: the slots with a changed frontier voxel or
  // a voxel of a component thinned again are written anew; the others keep their runs (their thinned
  // voxels, and their normals, as no frontier normal changed there).
  std::vector<std::size_t> rewrite;
  for (const auto& entry : delta_f) rewrite.push_back(entry.first);
  for (const auto& entry : component) rewrite.push_back(entry.first);
  std::sort(rewrite.begin(), rewrite.end());
  rewrite.erase(std::unique(rewrite.begin(), rewrite.end()), rewrite.end());
  const std::size_t thinned_before = thinned_index_.slotCount();
  std::vector<BlockMask> rewritten(rewrite.size());
  for (std::size_t i = 0; i < rewrite.size(); ++i) {
    const std::size_t s = rewrite[i];
    BlockMask m = s < thinned_before ? thinned_index_.mask(s) : BlockMask{};
    const auto f = delta_f.find(static_cast<std::uint32_t>(s));
    const auto c = component.find(static_cast<std::uint32_t>(s));
    const auto t = thinned_now.find(static_cast<std::uint32_t>(s));
    for (int w = 0; w < kMaskWords; ++w) {
      if (f != delta_f.end()) m.words[w] &= ~f->second.words[w];
      if (c != component.end()) m.words[w] &= ~c->second.words[w];
      if (t != thinned_now.end()) m.words[w] |= t->second.words[w];
    }
    rewritten[i] = m;
  }
  KeptRuns kept_runs(thinned_index_, rewrite);
  thinned_index_ = SlotIndex::edited(store, std::move(thinned_index_), rewrite, rewritten);
  kept_runs.place(thinned_index_);
  VoxelSet thinned = std::move(result_.thinned);
  moveKeptRanges(kept_runs.moves, thinned_index_.size(), thinned.voxels, thinned.normals);
  for (const std::size_t s : rewrite) {
    const SlotIndex::BlockView view = frontier_index.viewOfSlot(s);
    std::uint32_t k = thinned_index_.begin(s);
    thinned_index_.mask(s).forEachSet([&](int l) {
      thinned.voxels[k] = store.block(s).voxelIndex(l);
      thinned.normals[k] = frontier.normals[view.position(l)];
      ++k;
    });
  }
  record("thinning", thinned.voxels.size());

  // 5-7: contours of the clusters near a changed thinned voxel extracted again; segments and
  // representatives taken over where the contour is unchanged, but where their probes reach a changed
  // voxel.
  std::vector<Contour> fresh;
  std::vector<std::uint8_t> kept(result_.contours.size(), 1);
  if (!delta_t.empty()) {
    // The clusters near a changed thinned voxel: before the change, those with a voxel within reach
    // of one; after it, the same voxels less the thinned voxels gone, plus the new ones (a path of
    // links to a changed voxel, before or after, runs within reach of a changed voxel through voxels
    // that are thinned both times, so both sides are whole clusters). Their contours are dropped and
    // extracted again.
    ThinnedClusters& clusters = *clusters_.clusters;
    const std::vector<std::uint32_t> near = clusters.labelsNear(delta_t);
    for (std::size_t c = 0; c < result_.contours.size(); ++c)
      if (std::binary_search(near.begin(), near.end(), clusters.labelOf(result_.contours[c].voxels.front()))) kept[c] = 0;
    clusters.erase(thinned_gone);
    clusters.insert(thinned_new);
    VoxelSet part;
    part.voxels = clusters.relabel(near);
    part.normals.reserve(part.voxels.size());
    // The voxels come cluster by cluster in search order, so mostly several of one block in a row.
    Index3 block = Index3::Constant(std::numeric_limits<int>::min());
    SlotIndex::BlockView view{};
    for (const Index3& v : part.voxels) {
      if (const Index3 b = blockIndexOf(v); b != block) {
        block = b;
        view = frontier_index.viewOfSlot(static_cast<std::size_t>(store.findSlot(block)));
      }
      part.normals.push_back(frontier.normals[view.position(localIndexOf(v))]);
    }
    fresh = extractContours(part, res, p.contours, threaded && part.voxels.size() >= kParallelVoxelsFrom);
  }
  record("contours", result_.contours.size() - static_cast<std::size_t>(std::count(kept.begin(), kept.end(), 0)) +
                         fresh.size());
  // Every contour of the new result is known or new. Known: a kept contour, or a fresh one equal to
  // a contour it replaces (the same voxels, normals and closure): it has that contour's segments
  // (segmentation reads the contour alone) and representatives, but where a representative's probes
  // reach a changed voxel (its segment is redone). New: segmented, its representatives made.
  std::vector<Contour> contours;
  std::vector<ContourPart> parts;
  std::vector<std::uint8_t> known;  // per entry of contours
  for (std::size_t c = 0; c < result_.contours.size(); ++c) {
    if (!kept[c]) continue;
    contours.push_back(std::move(result_.contours[c]));
    parts.push_back(std::move(parts_[c]));
    known.push_back(1);
  }
  const std::size_t kept_count = contours.size();
  std::vector<std::uint8_t> taken(result_.contours.size(), 0);  // dropped contours a fresh one equals
  {
    tsl::robin_map<std::uint64_t, std::vector<std::uint32_t>> dropped;  // by first voxel
    for (std::size_t c = 0; c < result_.contours.size(); ++c)
      if (!kept[c] && !result_.contours[c].voxels.empty())
        dropped[packVoxelIndex(result_.contours[c].voxels.front())].push_back(static_cast<std::uint32_t>(c));
    for (Contour& f : fresh) {
      std::size_t match = result_.contours.size();
      const auto it = f.voxels.empty() ? dropped.end() : dropped.find(packVoxelIndex(f.voxels.front()));
      if (it != dropped.end())
        for (const std::uint32_t c : it->second)
          if (!taken[c] && sameContour(result_.contours[c], f)) {
            match = c;
            break;
          }
      contours.push_back(std::move(f));
      if (match < result_.contours.size()) {
        taken[match] = 1;
        parts.push_back(std::move(parts_[match]));
        known.push_back(1);
      } else {
        parts.emplace_back();
        known.push_back(0);
      }
    }
  }

  // One makeRepresentatives call: the new contours with all their segments, then the known contours
  // with a changed probe with the segments that hold one (renumbered to the batch's contours).
  std::vector<std::uint32_t> batch_of;  // the batch's contours, as entries of `contours`
  std::vector<Contour> batch;
  for (std::size_t i = 0; i < contours.size(); ++i)
    if (!known[i]) {
      batch_of.push_back(static_cast<std::uint32_t>(i));
      batch.push_back(std::move(contours[i]));
    }
  const std::size_t new_count = batch.size();
  std::vector<Segment> batch_segments = segmentContours(batch, res, p.segmentation, threaded && batch.size() >= kParallelPiecesFrom);
  record("segmentation", batch_segments.size());
  const std::size_t new_segment_count = batch_segments.size();
  const std::vector<std::uint8_t> dirty_r = dilateSlots(store, changed, blocksOf(halo.representatives));
  // A representative's probes read the store within halo.representatives of its point.
  auto probesChanged = [&](const Representative& r) {
    const Index3 v = store.indexOf(r.p);
    const std::int64_t slot = store.findSlot(blockIndexOf(v));
    if (slot < 0 || !dirty_r[static_cast<std::size_t>(slot)]) return false;
    const Index3 reach = Index3::Constant(halo.representatives);
    for (const ChangeBox& box : boxes)
      if (((box.lo - reach).array() <= v.array()).all() && (v.array() <= (box.hi + reach).array()).all()) return true;
    return false;
  };
  // The change boxes' hull, widened by the probes' reach: a contour whose representatives all lie
  // outside it has none with a changed probe.
  Index3 hull_lo = Index3::Constant(std::numeric_limits<int>::max());
  Index3 hull_hi = Index3::Constant(std::numeric_limits<int>::min());
  for (const ChangeBox& box : boxes) {
    hull_lo = hull_lo.cwiseMin(box.lo - Index3::Constant(halo.representatives));
    hull_hi = hull_hi.cwiseMax(box.hi + Index3::Constant(halo.representatives));
  }
  std::vector<std::uint32_t> redo_of;  // per batch segment after the new ones: its segment in its part
  for (std::size_t i = 0; i < contours.size(); ++i) {
    if (!known[i]) continue;
    ContourPart& part = parts[i];
    if (part.representatives.empty()) continue;
    if (!part.bounded) {
      part.lo = Index3::Constant(std::numeric_limits<int>::max());
      part.hi = Index3::Constant(std::numeric_limits<int>::min());
      for (const Representative& r : part.representatives) {
        const Index3 v = store.indexOf(r.p);
        part.lo = part.lo.cwiseMin(v);
        part.hi = part.hi.cwiseMax(v);
      }
      part.bounded = true;
    }
    if (!((part.lo.array() <= hull_hi.array()).all() && (hull_lo.array() <= part.hi.array()).all())) continue;
    std::vector<std::uint8_t> redo(part.segments.size(), 0);
    bool any = false;
    for (const Representative& r : part.representatives)
      if (!redo[r.segment] && probesChanged(r)) {
        redo[r.segment] = 1;
        any = true;
      }
    if (!any) continue;
    for (std::size_t k = 0; k < redo.size(); ++k) {
      if (!redo[k]) continue;
      Segment sg = part.segments[k];
      sg.contour = static_cast<std::uint32_t>(batch.size());
      batch_segments.push_back(sg);
      redo_of.push_back(static_cast<std::uint32_t>(k));
    }
    batch_of.push_back(static_cast<std::uint32_t>(i));
    batch.push_back(std::move(contours[i]));
  }
  std::vector<Representative> reps = makeRepresentatives(store, batch, batch_segments, p.representatives,
                                                               threaded && batch_segments.size() >= kParallelPiecesFrom);
  for (std::size_t k = 0; k < batch.size(); ++k) contours[batch_of[k]] = std::move(batch[k]);
  up.recomputed_contours = fresh.size();
  for (std::size_t k = new_count; k < batch_of.size(); ++k) up.recomputed_contours += batch_of[k] < kept_count;

  std::vector<std::uint64_t> added, removed;
  // The representatives of the dropped contours no fresh one equals, by point, for new ones equal to
  // them to keep their ids.
  tsl::robin_map<std::uint64_t, std::vector<std::pair<Representative, std::uint64_t>>> pool;
  for (std::size_t c = 0; c < result_.contours.size(); ++c) {
    if (kept[c] || taken[c]) continue;
    for (std::size_t k = 0; k < parts_[c].representatives.size(); ++k)
      pool[pointKey(parts_[c].representatives[k].p)].emplace_back(parts_[c].representatives[k], parts_[c].ids[k]);
  }
  auto take_id = [&](const Representative& r) {
    const auto it = pool.find(pointKey(r.p));
    if (it != pool.end()) {
      auto& v = it.value();
      for (std::size_t k = 0; k < v.size(); ++k)
        if (sameRepresentative(v[k].first, r)) {
          const std::uint64_t id = v[k].second;
          v.erase(v.begin() + static_cast<std::ptrdiff_t>(k));
          return id;
        }
    }
    added.push_back(next_id_);
    return next_id_++;
  };
  // The batch's representatives come in batch segment order: those of the new contours first.
  std::size_t at = 0;
  while (at < reps.size() && reps[at].segment < new_segment_count) ++at;
  std::vector<ContourPart> new_parts = partsOf(new_count, std::span(batch_segments).first(new_segment_count),
                                               std::span(reps).first(at));
  for (std::size_t k = 0; k < new_count; ++k) {
    ContourPart& part = parts[batch_of[k]];
    part = std::move(new_parts[k]);
    for (const Representative& r : part.representatives) part.ids.push_back(take_id(r));
  }
  // A known contour's redone segments: their new representatives keep the ids of equal old ones.
  std::size_t segment = new_segment_count;
  for (std::size_t k = new_count; k < batch_of.size(); ++k) {
    ContourPart& part = parts[batch_of[k]];
    ContourPart next;
    next.segments = part.segments;
    std::size_t old = 0;
    for (std::uint32_t sg = 0; sg < part.segments.size(); ++sg) {
      const std::size_t old_begin = old;
      while (old < part.representatives.size() && part.representatives[old].segment == sg) ++old;
      const bool redone = segment < batch_segments.size() && batch_segments[segment].contour == k &&
                          redo_of[segment - new_segment_count] == sg;
      if (!redone) {
        for (std::size_t j = old_begin; j < old; ++j) {
          next.representatives.push_back(part.representatives[j]);
          next.ids.push_back(part.ids[j]);
        }
        continue;
      }
      std::vector<std::uint8_t> used(old - old_begin, 0);
      for (; at < reps.size() && reps[at].segment == segment; ++at) {
        Representative r = reps[at];
        r.segment = sg;
        r.id = 0;
        std::size_t match = old;
        for (std::size_t j = old_begin; j < old; ++j)
          if (!used[j - old_begin] && sameRepresentative(part.representatives[j], r)) {
            match = j;
            break;
          }
        if (match < old) {
          used[match - old_begin] = 1;
          next.ids.push_back(part.ids[match]);
        } else {
          added.push_back(next_id_);
          next.ids.push_back(next_id_++);
        }
        next.representatives.push_back(r);
      }
      for (std::size_t j = old_begin; j < old; ++j)
        if (!used[j - old_begin]) removed.push_back(part.ids[j]);
      ++segment;
    }
    part = std::move(next);
  }
  for (const auto& [key, left] : pool)
    for (const auto& entry : left) removed.push_back(entry.second);

  result_.normals = std::move(normals);
  result_.edges = std::move(edges);
  result_.frontier = std::move(frontier);
  result_.thinned = std::move(thinned);
  if (batch_of.empty() && kept_count == contours.size() && kept_count == result_.contours.size()) {
    // Every contour kept, in its place, and no representative redone: the lists stand as they are.
    result_.contours = std::move(contours);
    parts_ = std::move(parts);
  } else {
    assemble(std::move(contours), std::move(parts), kept_count);
  }
  record("representatives", result_.representatives.size());
  // The stage records count the stage's whole output, as Pipeline::run's do.
  up.stages[3].count = result_.thinned.voxels.size();
  up.stages[4].count = result_.contours.size();
  up.stages[5].count = result_.segments.size();
  result_.stages = up.stages;
  up.total_ms = clock.totalMs();
  result_.total_ms = up.total_ms;

  std::sort(added.begin(), added.end());
  std::sort(removed.begin(), removed.end());
  up.added = std::move(added);
  up.removed = std::move(removed);
  edge_index_ = std::move(edge_index);
  frontier_index_ = std::move(frontier_index);
  seen_occupied_.resize(store.blockCount());
  seen_known_.resize(store.blockCount());
  for (const std::size_t s : edited) {
    seen_occupied_[s] = store.block(s).occupied;
    seen_known_[s] = store.block(s).known;
  }
  version_ = store.version();
  block_count_ = store.blockCount();
  return up;
}

}  // namespace surfront
