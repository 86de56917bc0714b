#include <surfront/kernels/boundary_filter.h>

#include <array>
#include <bit>
#include <cmath>
#include <string>
#include <utility>

#include <surfront/core/error.h>
#include <surfront/kernels/internal/stage_reuse.h>
#include <surfront/kernels/internal/surface_index.h>
#include <surfront/kernels/internal/sym_eigen3.h>

namespace surfront {

void BoundaryParams::validate() const {
  using std::numbers::pi;
  if (!(d_thickness_m > 0.0 && d_thickness_m <= 10.0)) {
    throw ParameterError("BoundaryParams.d_thickness_m must be in (0, 10] metres, got " +
                         std::to_string(d_thickness_m));
  }
  if (edge_axis_radius_vox < 1 || edge_axis_radius_vox > kRowPad) {
    throw ParameterError("BoundaryParams.edge_axis_radius_vox must be 1 or 2 (voxels), got " +
                         std::to_string(edge_axis_radius_vox));
  }
  if (!(max_step_angle_rad > 0.0 && max_step_angle_rad < pi / 2)) {
    throw ParameterError("BoundaryParams.max_step_angle_rad must be in (0, pi/2) radians, got " +
                         std::to_string(max_step_angle_rad));
  }
  if (!(fold_angle_rad > 0.0 && fold_angle_rad < pi / 2)) {
    throw ParameterError("BoundaryParams.fold_angle_rad must be in (0, pi/2) radians, got " +
                         std::to_string(fold_angle_rad));
  }
}

namespace {

// A re-projected direction shorter than this (the trace direction along the new normal) is kept as it
// was: the tangent plane says nothing about where to go on.
constexpr float kMinProjection = 1e-3f;

// Walks voxels in global coordinates through a 27-block table, recentred only when a voxel's
// neighbours leave it, so a step costs no hash lookup.
class Cursor {
 public:
  Cursor(const VoxelStore& store, const SlotIndex& exposed, const Index3& block_index, const BlockNeighborhood& nb)
      : store_(&store), exposed_(&exposed), home_(block_index * kBlockSide), base_(home_) {
    setBlocks(nb);
    home_views_ = views_;
  }

  // Back to the block it was made for (a trace from there stays covered for d_thickness up to
  // 6 voxels).
  void reset() {
    if (base_ == home_) return;
    base_ = home_;
    views_ = home_views_;
  }
  // Makes the 26 neighbours of voxel v addressable.
  void cover(const Index3& v) {
    const Index3 r = v - base_;
    if ((r.array() >= -(kBlockSide - 1)).all() && (r.array() < 2 * kBlockSide - 1).all()) return;
    const Index3 b = blockIndexOf(v);
    base_ = b * kBlockSide;
    setBlocks(neighborhoodOf(*store_, b));
  }
  // The exposed 26-neighbours of voxel v (covered), as bits by kNeighborOffsets position: nine rows of
  // three bits, each from one block's mask word or, where the row crosses into the next block along
  // x, from two.
  [[nodiscard]] std::uint32_t exposedAround(const Index3& v) const {
    const Index3 r = v - base_;
    const int x0 = r.x() - 1;  // the rows' first x, in [-8, 14)
    const int column = (x0 >> kBlockBits) + 1;
    const int sx = x0 & 7;
    const unsigned keep = sx <= 5 ? 3U : static_cast<unsigned>(8 - sx);  // bits from the first block
    const std::uint64_t keep_mask = (std::uint64_t{1} << keep) - 1;
    std::uint32_t cube = 0;
    for (int dz = 0; dz < 3; ++dz) {
      const int z = r.z() - 1 + dz;
      for (int dy = 0; dy < 3; ++dy) {
        const int y = r.y() - 1 + dy;
        const int slot = column + 3 * ((y >> kBlockBits) + 1) + 9 * ((z >> kBlockBits) + 1);
        const unsigned row = static_cast<unsigned>((y & 7) * 8);
        const int w = z & 7;
        const BlockMask* a = views_[slot].mask;
        std::uint64_t bits = a != nullptr ? (a->words[w] >> (row + static_cast<unsigned>(sx))) & keep_mask : 0;
        if (keep < 3) {
          const BlockMask* b = views_[slot + 1].mask;
          if (b != nullptr) bits |= ((b->words[w] >> row) << keep) & 7U;
        }
        cube |= static_cast<std::uint32_t>(bits) << (3 * dy + 9 * dz);
      }
    }
    return offsetMaskOfCube(cube);
  }
  // The exposed voxels of the block holding voxel v (covered), and v's local index in it.
  [[nodiscard]] const SlotIndex::BlockView& exposedIn(const Index3& v, int* local) const {
    const Index3 r = v - base_;
    *local = localIndex(r.x() & 7, r.y() & 7, r.z() & 7);
    return views_[neighborBlockSlot(r.x(), r.y(), r.z())];
  }

 private:
  void setBlocks(const BlockNeighborhood& nb) {
    for (int i = 0; i < 27; ++i) views_[i] = exposed_->view(nb.blocks[i]);
  }

  const VoxelStore* store_;
  const SlotIndex* exposed_;
  Index3 home_;
  Index3 base_;
  std::array<SlotIndex::BlockView, 27> views_, home_views_;
};

// For a row of 2r + 1 bits (bit i: dx = i - r), their count, sum of dx and sum of dx^2; r = 1, 2.
struct RowMoments {
  std::array<std::int8_t, 32> count{}, sum{}, sum2{};
};
const std::array<RowMoments, 2> kRowMoments = [] {
  std::array<RowMoments, 2> t{};
  for (int r = 1; r <= 2; ++r)
    for (std::uint32_t bits = 0; bits < (1U << (2 * r + 1)); ++bits)
      for (int i = 0; i < 2 * r + 1; ++i) {
        if (((bits >> i) & 1U) == 0) continue;
        const int dx = i - r;
        ++t[r - 1].count[bits];
        t[r - 1].sum[bits] = static_cast<std::int8_t>(t[r - 1].sum[bits] + dx);
        t[r - 1].sum2[bits] = static_cast<std::int8_t>(t[r - 1].sum2[bits] + dx * dx);
      }
  return t;
}();

struct Trace {
  Index3 p;
  int back = -1;  // offset number of the step back to the previous voxel; -1 at the start
  Eigen::Vector3f u;
  float run_vox = 0.0f;
  bool done = false;
};

class BoundaryOp {
 public:
  BoundaryOp(const VoxelStore& store, const SlotIndex& exposed, const SurfaceNormals& normals,
             const SlotIndex& edges, const BoundaryParams& p, std::uint8_t* flags,
             const StageReuse* reuse = nullptr)
      : store_(&store),
        exposed_(&exposed),
        normals_(normals.normals.data()),
        valid_(normals.valid.data()),
        edges_(&edges),
        flags_(flags),
        reuse_(reuse),
        axis_radius_(p.edge_axis_radius_vox),
        d_vox_(static_cast<float>(p.d_thickness_m / store.resolution())),
        cos_step_(static_cast<float>(std::cos(p.max_step_angle_rad))),
        cos_fold_(static_cast<float>(std::cos(p.fold_angle_rad))) {}

  void operator()(const VoxelBlock& block, std::size_t slot) {
    if (edges_->empty(slot)) return;
    const BlockMask* which = recomputedVoxels(reuse_, slot);
    const BlockNeighborhood nb = store_->neighborhood(slot);
    known_.build(nb, [](const VoxelBlock& b) { return &b.known; }, 1);
    bool edge_rows_built = false;
    Cursor cursor(*store_, *exposed_, block.index, nb);
    std::uint32_t pos = edges_->begin(slot);
    edges_->mask(slot).forEachSet([&](int l) {
      if (which != nullptr && !which->test(l)) {
        ++pos;
        return;
      }
      const Index3 c = localCoords(l);
      std::uint8_t keep = 0;
      const std::int64_t j = exposed_->find(&block, l);
      if (j >= 0 && touchesUnknown(c)) {
        if (valid_[j] == 0) {
          keep = 1;  // no tangent plane to trace on: nothing shows a surface going on
        } else {
          if (!edge_rows_built) {
            edge_.build(nb, [this](const VoxelBlock& b) { return &edges_->mask(edges_->slotOf(&b)); });
            edge_rows_built = true;
          }
          cursor.reset();
          keep = onBoundary(block.voxelIndex(l), c, normals_[j], &cursor);
        }
      }
      flags_[pos++] = keep;
    });
  }

 private:
  bool touchesUnknown(const Index3& c) const {
    for (int i = 0; i < 6; ++i) {
      const auto& o = kNeighborOffsets[i];
      if (!known_.test(c.x() + o[0], c.y() + o[1], c.z() + o[2])) return true;
    }
    return false;
  }

  // Principal axis of the edge voxels in the cube around c; false when c has no edge neighbour.
  bool edgeAxis(const Index3& c, Eigen::Vector3f* e) const {
    const int r = axis_radius_;
    int n = 0, sx = 0, sy = 0, sz = 0, sxx = 0, syy = 0, szz = 0, sxy = 0, sxz = 0, syz = 0;
    // Row by row: the 2r + 1 bits of x in [c.x - r, c.x + r] index a table of their count and their
    // sums of dx and dx^2, so a row costs a shift and three lookups instead of 2r + 1 tests.
    const unsigned shift = static_cast<unsigned>(c.x() - r + kRowPad);
    const std::uint32_t width_mask = (1U << (2 * r + 1)) - 1;
    const RowMoments& table = kRowMoments[r - 1];
    // Rows first summed per plane (fixed dz), whose sums the plane's dz then weights.
    for (int dz = -r; dz <= r; ++dz) {
      int pn = 0, psx = 0, psy = 0, psxx = 0, psyy = 0, psxy = 0;
      for (int dy = -r; dy <= r; ++dy) {
        const std::uint32_t bits = (static_cast<std::uint32_t>(edge_.row(c.y() + dy, c.z() + dz)) >> shift) & width_mask;
        if (bits == 0) continue;
        const int cnt = table.count[bits], sdx = table.sum[bits];
        pn += cnt, psx += sdx, psxx += table.sum2[bits];
        psy += dy * cnt, psyy += dy * dy * cnt, psxy += dy * sdx;
      }
      n += pn, sx += psx, sy += psy, sz += dz * pn;
      sxx += psxx, syy += psyy, szz += dz * dz * pn;
      sxy += psxy, sxz += dz * psx, syz += dz * psy;
    }
    if (n < 2) return false;
    // n^2 times the covariance, exact in integers.
    *e = symmetricEigenvector(symmetricEigen({n * sxx - sx * sx, n * syy - sy * sy, n * szz - sz * sz,
                                              n * sxy - sx * sy, n * sxz - sx * sz, n * syz - sy * sz}),
                              2)
             .cast<float>();
    return true;
  }

  bool onBoundary(const Index3& v, const Index3& c, const Eigen::Vector3f& n, Cursor* cursor) const {
    // Across the edge axis; along the tangent basis' first axis when there is none to go across.
    Eigen::Vector3f u;
    Eigen::Vector3f e;
    bool across = false;
    if (edgeAxis(c, &e)) {
      const Eigen::Vector3f w = e.cross(n);
      const float len = w.norm();
      across = len > kMinProjection;
      if (across) u = w / len;  // w.normalized(), without taking the norm again
    }
    if (!across) {
      Eigen::Vector3f t2;
      tangentBasis(n, &u, &t2);
    }
    Trace a{v, -1, u}, b{v, -1, -u};
    for (;;) {
      if (!a.done) {
        if (!step(&a, cursor)) return true;
        a.done = a.run_vox >= d_vox_;
      }
      if (!b.done) {
        if (!step(&b, cursor)) return true;
        b.done = b.run_vox >= d_vox_;
      }
      if (a.u.dot(b.u) > cos_fold_) return true;
      if (a.done && b.done) return false;
    }
  }

  // Moves t onto the exposed neighbour best aligned with t->u (first in kNeighborOffsets order on
  // ties), never straight back; false when none lies within max_step_angle.
  bool step(Trace* t, Cursor* cursor) const {
    cursor->cover(t->p);
    // All 26 scores at once.
    const OffsetCosines scores(t->u);
    const std::array<float, OffsetCosines::kLanes>& score = scores.cos;
    // Only exposed neighbours can be stepped on: the candidates are those within max_step_angle,
    // and the best of them (the first in kNeighborOffsets order on ties) the one looked up.
    std::uint32_t candidates = scores.above(cos_step_) & cursor->exposedAround(t->p);
    if (t->back >= 0) candidates &= ~(1U << t->back);
    int best = -1;
    float best_score = cos_step_;
    for (; candidates != 0; candidates &= candidates - 1) {
      const int k = std::countr_zero(candidates);
      if (score[k] > best_score) {
        best = k;
        best_score = score[k];
      }
    }
    if (best < 0) return false;
    const auto& o = kNeighborOffsets[best];
    const Index3 next = t->p + Index3(o[0], o[1], o[2]);
    int local;
    const std::int64_t best_j = cursor->exposedIn(next, &local).find(local);
    t->p = next;
    t->back = kNeighborColumns.opposite[best];
    t->run_vox += kNeighborTables.len[best];
    if (valid_[best_j] != 0) {
      const Eigen::Vector3f& m = normals_[best_j];
      const Eigen::Vector3f w = t->u - t->u.dot(m) * m;
      const float len = w.norm();
      if (len > kMinProjection) t->u = w / len;  // w.normalized(), without taking the norm again
    }
    return true;
  }

  const VoxelStore* store_;
  const SlotIndex* exposed_;
  const Eigen::Vector3f* normals_;
  const std::uint8_t* valid_;
  const SlotIndex* edges_;
  std::uint8_t* flags_;
  const StageReuse* reuse_;
  int axis_radius_;
  float d_vox_, cos_step_, cos_fold_;
  PaddedRows known_;
  PaddedRows edge_;
};

VoxelSet boundaryImpl(const VoxelStore& store, const SurfaceNormals& normals, const VoxelSet& edges,
                      const SlotIndex* edge_index_given, const BoundaryParams& params, VoxelSet* previous,
                      SlotIndex* previous_index, const StageReuse& reuse, SlotIndex* index, SlotMasks* changed,
                      bool threaded) {
  params.validate();
  checkNormalsMatch(store, normals, "filterBoundary");
  if (edges.normals.size() != edges.voxels.size()) {
    throw ParameterError("filterBoundary: edges.normals and edges.voxels differ in length");
  }
  SlotIndex own;
  const SlotIndex& exposed = exposedSlots(store, normals, &own, threaded);
  SlotIndex own_edges;
  if (edge_index_given == nullptr) own_edges = SlotIndex(store, edges.voxels, threaded);
  const SlotIndex& edge_index = edge_index_given != nullptr ? *edge_index_given : own_edges;
  std::vector<std::uint8_t> flags(edges.voxels.size(), 0);
  const BoundaryOp op(store, exposed, normals, edge_index, params, flags.data(), previous != nullptr ? &reuse : nullptr);
  if (previous == nullptr) {
    store.forEachBlock(op, threaded, 4);
    return selectVoxels(edges.voxels, edges.normals, flags, threaded);
  }
  const std::vector<std::size_t> redo = recomputedSlots(store, reuse);
  forEachListedBlock(store, redo, op, threaded, 4);
  return assembleSelection(store, edge_index, edges.voxels, edges.normals, flags, reuse, redo, std::move(*previous),
                           std::move(*previous_index), index, changed);
}

}  // namespace

VoxelSet filterBoundary(const VoxelStore& store, const SurfaceNormals& normals, const VoxelSet& edges,
                        const BoundaryParams& params, bool threaded) {
  return boundaryImpl(store, normals, edges, nullptr, params, nullptr, nullptr, {}, nullptr, nullptr, threaded);
}

VoxelSet filterBoundaryReusing(const VoxelStore& store, const SurfaceNormals& normals, const VoxelSet& edges,
                               const SlotIndex& edge_index, const BoundaryParams& params,
                               VoxelSet&& previous_frontier, SlotIndex&& previous_index, const StageReuse& reuse,
                               SlotIndex* index, SlotMasks* changed, bool threaded) {
  return boundaryImpl(store, normals, edges, &edge_index, params, &previous_frontier, &previous_index, reuse, index,
                      changed, threaded);
}

}  // namespace surfront
