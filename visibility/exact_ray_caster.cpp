#include <surfront/visibility/exact_ray_caster.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>

#include <tbb/blocked_range.h>

#include <surfront/core/error.h>
#include <surfront/core/target_isa.h>
#include <surfront/visibility/internal/ray_batch.h>

#if defined(__x86_64__) && defined(__GNUC__)
#define SURFRONT_RAY_LANES_X86 1
#include <immintrin.h>
#endif

namespace surfront {

namespace {

constexpr std::uint8_t kHasOccupied = 1;
constexpr std::uint8_t kHasUnknown = 2;

std::uint8_t blockFlags(const VoxelBlock& b) {
  return static_cast<std::uint8_t>((b.occupied.any() ? kHasOccupied : 0) |
                                   (b.known.all() ? 0 : kHasUnknown));
}

}  // namespace

bool rayLanesAvailable(RayLanes lanes) {
  switch (lanes) {
    case RayLanes::kAutomatic:
    case RayLanes::kScalar:
      return true;
    case RayLanes::kAvx512: {
#if defined(SURFRONT_RAY_LANES_X86)
      static const bool has = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
                              __builtin_cpu_supports("avx512dq");
      return has;
#else
      return false;
#endif
    }
  }
  return false;
}

ExactRayCaster::ExactRayCaster(const VoxelStore& store, RayLanes lanes)
    : store_(&store),
      lanes_(lanes == RayLanes::kAvx512 ||
             (lanes == RayLanes::kAutomatic && rayLanesAvailable(RayLanes::kAvx512))),
      version_(store.version()) {
  if (!rayLanesAvailable(lanes)) {
    throw ParameterError("ExactRayCaster: this CPU has no AVX-512 (F, VL, DQ) for RayLanes::kAvx512");
  }
  constexpr int kBig = std::numeric_limits<int>::max();
  blocks_lo_ = Index3::Constant(kBig);
  blocks_hi_ = Index3::Constant(-kBig);
  flags_.resize(store.blockCount());
  for (std::size_t s = 0; s < store.blockCount(); ++s) {
    const VoxelBlock& b = store.block(s);
    blocks_lo_ = blocks_lo_.cwiseMin(b.index);
    blocks_hi_ = blocks_hi_.cwiseMax(b.index);
    flags_[s] = blockFlags(b);
  }
  lo_ = blocks_lo_;
  hi_ = blocks_hi_;
  if (store.blockCount() == 0) return;
  if (denseTableFits(blocks_lo_, blocks_hi_)) placeTable(blocks_lo_, blocks_hi_);
}

bool ExactRayCaster::denseTableFits(const Index3& lo, const Index3& hi) const {
  // A dense table of a box costs 4 bytes per block index in it: kept when the box holds at most 8
  // indices per block of the store, plus 64k (indoor maps' boxes are a few indices per block).
  const Index3 n = hi - lo + Index3::Ones();
  const double cells = static_cast<double>(n.x()) * n.y() * n.z();
  return cells <= 8.0 * static_cast<double>(store_->blockCount()) + 65536.0;
}

void ExactRayCaster::placeTable(const Index3& lo, const Index3& hi) {
  lo_ = lo;
  hi_ = hi;
  const Index3 n = hi - lo + Index3::Ones();
  grid_nx_ = n.x();
  grid_nxy_ = n.x() * n.y();
  grid_.assign(static_cast<std::size_t>(n.x()) * n.y() * n.z(), -1);
  enterBlocks(0, store_->blockCount());
}

void ExactRayCaster::enterBlocks(std::size_t begin, std::size_t end) {
  for (std::size_t s = begin; s < end; ++s) {
    const Index3 d = store_->block(s).index - lo_;
    grid_[static_cast<std::size_t>(d.x() + grid_nx_ * d.y() + grid_nxy_ * d.z())] =
        static_cast<std::int32_t>(s);
  }
}

std::size_t ExactRayCaster::update() {
  const VoxelStore& store = *store_;
  const std::size_t old_count = flags_.size();
  const std::size_t count = store.blockCount();
  if (store.version() == version_ && count == old_count) return 0;
  // An edit stamps every block it appends, so the appended slots are the tail of the changed ones.
  // A store that fails this (or whose version went back) was assigned over: index it again.
  std::vector<std::size_t> changed;
  bool edited = store.version() > version_ && count >= old_count;
  if (edited) {
    changed = store.changedSince(version_);
    const std::size_t added = count - old_count;
    edited = changed.size() >= added && (added == 0 || changed[changed.size() - added] == old_count);
  }
  if (!edited) {
    *this = ExactRayCaster(store, lanes_ ? RayLanes::kAvx512 : RayLanes::kScalar);
    return count;
  }
  version_ = store.version();
  // Changed blocks keep their slots: only their flags change. The table holds slots, not pointers.
  flags_.resize(count);
  for (const std::size_t s : changed) flags_[s] = blockFlags(store.block(s));
  if (count == old_count) return changed.size();
  for (std::size_t s = old_count; s < count; ++s) {
    blocks_lo_ = blocks_lo_.cwiseMin(store.block(s).index);
    blocks_hi_ = blocks_hi_.cwiseMax(store.block(s).index);
  }
  if (!grid_.empty() && (blocks_lo_.array() >= lo_.array()).all() &&
      (blocks_hi_.array() <= hi_.array()).all()) {
    enterBlocks(old_count, count);
    return changed.size();
  }
  // The new blocks' box is the one a new caster would judge: too sparse, the hash map.
  if (!denseTableFits(blocks_lo_, blocks_hi_)) {
    grid_ = {};
    grid_nx_ = grid_nxy_ = 0;
    lo_ = blocks_lo_;
    hi_ = blocks_hi_;
    return changed.size();
  }
  // Else a table over it, with room on the sides the blocks grew past (half the box's extent on that
  // axis, within the key range) and the old table's room on the others, so that a map growing
  // outwards makes a new table a few times, not at every update; without room where the box with it
  // would be too sparse.
  Index3 lo = blocks_lo_, hi = blocks_hi_;
  if (old_count > 0) {
    constexpr int kFirstBlock = kMinVoxelIndex >> kBlockBits;
    constexpr int kLastBlock = kMaxVoxelIndex >> kBlockBits;
    const Index3 room = ((blocks_hi_ - blocks_lo_) / 2).cwiseMax(Index3::Ones());
    const bool table = !grid_.empty();
    for (int a = 0; a < 3; ++a) {
      if (blocks_lo_[a] < lo_[a]) {
        lo[a] = std::min(blocks_lo_[a], std::max(blocks_lo_[a] - room[a], kFirstBlock));
      } else if (table) {
        lo[a] = lo_[a];
      }
      if (blocks_hi_[a] > hi_[a]) {
        hi[a] = std::max(blocks_hi_[a], std::min(blocks_hi_[a] + room[a], kLastBlock));
      } else if (table) {
        hi[a] = hi_[a];
      }
    }
    if (!denseTableFits(lo, hi)) {
      lo = blocks_lo_;
      hi = blocks_hi_;
    }
  }
  placeTable(lo, hi);
  return changed.size();
}

[[gnu::always_inline]] inline std::int32_t ExactRayCaster::slotAt(const Index3& b) const {
  // The bounds test also keeps the long unknown stretches of ignore-unknown rays off the hash map.
  const bool inside = b.x() >= lo_.x() && b.x() <= hi_.x() && b.y() >= lo_.y() &&
                      b.y() <= hi_.y() && b.z() >= lo_.z() && b.z() <= hi_.z();
  if (!inside) return -1;
  if (!grid_.empty()) {
    const Index3 d = b - lo_;
    return grid_[static_cast<std::size_t>(d.x() + grid_nx_ * d.y() + grid_nxy_ * d.z())];
  }
  return static_cast<std::int32_t>(store_->findSlot(b));
}

namespace {

// What stops a ray in one block: its occupied cells, and its Unknown ones unless they are ignored.
struct BlockStops {
  const VoxelBlock* block = nullptr;  // nullptr: every cell is Unknown
  bool ignore_unknown = false;
  bool open = false;                  // no cell of the block stops the ray

  BlockStops(const VoxelBlock* b, std::uint8_t flags, bool ignore)
      : block(b),
        ignore_unknown(ignore),
        open(b == nullptr ? ignore
                          : (flags & (ignore ? kHasOccupied : kHasOccupied | kHasUnknown)) == 0) {}

  // The block in `slot` (-1: none) of `blocks`, whose flags are `flags[slot]`.
  static BlockStops ofSlot(const VoxelBlock* blocks, const std::uint8_t* flags, std::int32_t slot,
                           bool ignore) {
    return slot < 0 ? BlockStops(nullptr, 0, ignore) : BlockStops(blocks + slot, flags[slot], ignore);
  }

  // For a block that is not open: 1 when the cell is occupied, 2 when it is an Unknown cell that
  // stops the ray, 0 when the ray goes on.
  [[nodiscard]] int at(int local) const {
    if (block == nullptr) return 2;
    if (block->occupied.test(local)) return 1;
    return ignore_unknown || block->known.test(local) ? 0 : 2;
  }
};

// Half the diagonal of a unit cube, rounded up: no point of a cell is farther from its centre.
constexpr double kHalfDiagonal = 0.8661;

// The ray length from which castRay's range test can fire, for a set max_range and a direction that
// octomapNormalizesToUnit: the centre of a cell entered at ray length t is at most
// t + kHalfDiagonal * res from the origin, and the margin lies far above the float error of OctoMap's
// test. Any other direction normalises to a length other than 1, so that t is no distance: every
// cell is tested (-infinity).
double exactRangeFrom(double max_range, double res, const Eigen::Vector3f& origin,
                      const Eigen::Vector3f& direction) {
  if (!octomapNormalizesToUnit(direction)) return -std::numeric_limits<double>::infinity();
  return max_range - kHalfDiagonal * res - 1e-5 * (res + max_range + origin.cwiseAbs().maxCoeff());
}

// Rays whose range spans more cells than this take the scalar loop in castRays even where the
// lanes run: its jumps across open blocks pay on long stretches.
constexpr double kMaxLaneCells = 2048.0;

// The DDA's state: per axis the ray length of its next crossing and the current cell.
struct DdaState {
  double t[3];
  int cell[3];
};

// Moves the DDA through a block that cannot stop the ray to just before the step that leaves it,
// without stepping cell by cell. The DDA is a merge of the three axes' crossing sequences
// t_a, t_a + d_a, (t_a + d_a) + d_a, ..., ordered by length with ties to the higher axis (OctoMap's
// comparisons pick exactly that order, see the loop in cast). So the step that leaves the block is
// the first, in that order, of each axis' crossing of the block face, and before it each other axis
// has taken the steps that precede it. Each axis' sequence is computed with the same additions as
// the loop's, so the state after the skip is the state the loop reaches. Returns false, doing
// nothing, when the step that leaves the block lies at or beyond ray length `until` (the caller then
// steps cell by cell, for the range test).
//   n_steps[a]: steps along a before a leaves the block; 0 for an axis that does not move.
inline bool skipBlock(DdaState* s, const int n_steps[3], const double t_delta[3],
                      const int step[3], double until) {
  constexpr int kMax = kBlockSide;  // at most kBlockSide - 1 steps stay inside a block
  double v[3][kMax];
  for (int a = 0; a < 3; ++a) {
    v[a][0] = s->t[a];
    for (int k = 1; k < kMax; ++k) v[a][k] = v[a][k - 1] + t_delta[a];
  }
  const double tx = v[0][n_steps[0]], ty = v[1][n_steps[1]], tz = v[2][n_steps[2]];
  const bool on_x = tx < ty && tx < tz;
  const bool on_y = !(tx < ty) && ty < tz;
  const int e = on_x ? 0 : (on_y ? 1 : 2);
  const double t_exit = on_x ? tx : (on_y ? ty : tz);
  if (!(t_exit < until)) return false;
  for (int a = 0; a < 3; ++a) {
    int taken = n_steps[a];
    if (a != e) {
      // The steps of a that precede the exit: shorter, or as long and on a higher axis.
      taken = 0;
      for (int k = 0; k < kMax; ++k) {
        taken += (v[a][k] < t_exit || (v[a][k] == t_exit && a > e)) ? 1 : 0;
      }
    }
    taken = std::min(taken, n_steps[a]);  // holds already: the sequences increase
    s->t[a] = v[a][taken];
    s->cell[a] += step[a] * taken;
  }
  return true;
}

}  // namespace

[[gnu::always_inline]] inline ExactRayCaster::OriginCell ExactRayCaster::originCell(
    const Eigen::Vector3f& origin, bool ignore_unknown) const {
  OriginCell o;
  o.inside = octomapIndexChecked(origin, store_->resolution(), &o.cell);
  if (!o.inside) return o;
  o.slot = slotAt(blockIndexOf(o.cell));
  const BlockStops stops =
      BlockStops::ofSlot(store_->blocks().data(), flags_.data(), o.slot, ignore_unknown);
  o.stop = stops.open ? 0 : stops.at(localIndexOf(o.cell));
  return o;
}

// traverseCastRay with castRay's visitor, restructured around blocks. The DDA is the same
// (detail::OctomapDda's setup, detail::ddaChoose and ddaAdvance), so the cells and the stop are the
// same; what changes is the work per step:
// - the block is looked up (in the caster's table of slots) when the ray crosses into another block,
//   not per cell; a block that cannot stop the ray (no occupied cell, and every cell known or Unknown
//   ignored; the caster's flags say which) is crossed in one jump (skipBlock), without reading it;
// - the key range can only be left across a block face (its limits are block borders), so it is
//   tested only on block crossings;
// - castRay's max-range test of each cell centre is skipped while it cannot fire: the centre of a
//   cell entered at ray length t is at most t + kHalfDiagonal * res from the origin, so the exact test
//   (OctoMap's float expression) runs only for cells entered within that distance, plus a margin far
//   above float error, of max_range.
bool ExactRayCaster::cast(const OriginCell& from, const Eigen::Vector3f& origin,
                          const Eigen::Vector3f& direction, Eigen::Vector3f* end,
                          bool ignore_unknown, double max_range) const {
  const double res = store_->resolution();
  if (!from.inside) return false;  // OctoMap leaves `end` alone
  const Index3& start = from.cell;
  if (from.stop != 0) {
    *end = octomapCentre(start, res);
    return from.stop == 1;
  }
  const VoxelBlock* const blocks = store_->blocks().data();
  const std::uint8_t* const flags = flags_.data();
  auto stopsAt = [&](std::int32_t slot) {
    return BlockStops::ofSlot(blocks, flags, slot, ignore_unknown);
  };
  BlockStops stops = stopsAt(from.slot);
  int local = localIndexOf(start);
  detail::OctomapDda dda;
  dda.init<false>(start, origin, octomapNormalized(direction), res);
  if (!dda.moving()) return false;  // OctoMap returns before touching `end`

  // The DDA's state and constants as local copies, which the compiler keeps in registers; the
  // per-axis tables of the block loop are indexed by the chosen axis.
  detail::DdaRegisters<double, int> s = dda.registers();
  const detail::DdaIncrements<double, int> k = dda.increments();
  const double t_delta[3] = {k.dx, k.dy, k.dz};
  const int step[3] = {k.sx, k.sy, k.sz};
  int exit_local[3];   // the local coordinate from which the next step leaves the block
  int key_limit[3];    // the cell from which the next step leaves the key range
  int local_step[3];   // change of the local index per step
  for (int a = 0; a < 3; ++a) {
    exit_local[a] = step[a] < 0 ? 0 : kBlockSide - 1;
    key_limit[a] = step[a] < 0 ? kMinVoxelIndex : kMaxVoxelIndex;
    local_step[a] = step[a] << (kBlockBits * a);
  }
  const bool range_set = rayRangeSet(max_range);
  const double max_range_sq = max_range * max_range;
  const double exact_range_from = range_set ? exactRangeFrom(max_range, res, origin, direction)
                                            : std::numeric_limits<double>::infinity();
  auto stopAt = [&](const detail::DdaRegisters<double, int>& at, bool hit) {
    *end = octomapCentre(Index3(at.cx, at.cy, at.cz), res);
    return hit;
  };
  // In a block that cannot stop the ray, entered across a face, jump to the step that leaves it
  // (skipBlock). Not in the origin's block: rays leave it after a few cells on average, too few for
  // the jump to pay.
  auto skipOpenBlock = [&](detail::DdaRegisters<double, int>* at) {
    DdaState st{{at->tx, at->ty, at->tz}, {at->cx, at->cy, at->cz}};
    int n_steps[3];
    for (int a = 0; a < 3; ++a) {
      const int l = st.cell[a] & (kBlockSide - 1);
      n_steps[a] = step[a] > 0 ? kBlockSide - 1 - l : (step[a] < 0 ? l : 0);
    }
    if (!skipBlock(&st, n_steps, t_delta, step, exact_range_from)) return;
    *at = {st.t[0], st.t[1], st.t[2], st.cell[0], st.cell[1], st.cell[2]};
    local = localIndexOf(Index3(at->cx, at->cy, at->cz));
  };
  for (;;) {
    detail::DdaChoice<double> c;
    detail::ddaChoose(s, &c);
    const int axis = detail::axisOf(c);
    const int c_axis = c.on_x ? s.cx : (c.on_y ? s.cy : s.cz);
    const bool crosses = (c_axis & (kBlockSide - 1)) == exit_local[axis];
    if (crosses && c_axis == key_limit[axis]) return stopAt(s, false);
    detail::ddaAdvance(&s, c, k);
    if (c.t_enter >= exact_range_from &&
        octomapBeyondRange(octomapCentre(Index3(s.cx, s.cy, s.cz), res), origin, max_range_sq)) {
      return stopAt(s, false);
    }
    if (crosses) {
      const Index3 cell(s.cx, s.cy, s.cz);
      stops = stopsAt(slotAt(blockIndexOf(cell)));
      local = localIndexOf(cell);
      if (stops.open) skipOpenBlock(&s);
    } else {
      local += local_step[axis];
    }
    if (!stops.open) {
      const int stop = stops.at(local);
      if (stop != 0) return stopAt(s, stop == 1);
    }
  }
}

void ExactRayCaster::checkCurrent() const {
  // The block count too: a store assigned over by another of the same version would otherwise pass,
  // and the table's slots index its blocks.
  if (store_->version() != version_ || store_->blockCount() != flags_.size()) {
    throw std::logic_error(
        "ExactRayCaster: the store was edited after the caster was made or updated; call update()");
  }
}

bool ExactRayCaster::castRay(const octomap::point3d& origin, const octomap::point3d& direction,
                             octomap::point3d& end, bool ignore_unknown_cells,
                             double max_range) const {
  checkCurrent();
  checkRayArguments(origin, direction);
  Eigen::Vector3f e = toEigen(end);
  const Eigen::Vector3f o = toEigen(origin);
  const bool hit =
      cast(originCell(o, ignore_unknown_cells), o, toEigen(direction), &e, ignore_unknown_cells,
           max_range);
  end = toPoint3d(e);
  return hit;
}

#if defined(SURFRONT_RAY_LANES_X86)
namespace {

constexpr int kLanes = 8;
using LaneD = double __attribute__((vector_size(8 * kLanes)));
using LaneI = std::int64_t __attribute__((vector_size(8 * kLanes)));
using LaneU = std::uint64_t __attribute__((vector_size(8 * kLanes)));
using LaneF = float __attribute__((vector_size(4 * kLanes)));

// What the lanes read of the caster: its dense table of block slots and the store's blocks.
struct LaneTable {
  const std::int32_t* grid = nullptr;
  std::int64_t lo[3] = {0, 0, 0};
  std::int64_t hi[3] = {0, 0, 0};
  std::int64_t nx = 0;
  std::int64_t nxy = 0;
  const VoxelBlock* blocks = nullptr;
  const VoxelBlock* empty = nullptr;  // an all-Unknown block, for the cells of absent blocks
  std::int64_t occupied_offset = 0;   // of the masks' words in a VoxelBlock, in bytes
  std::int64_t known_offset = 0;
};

// A ray ready for a lane: castRay's DDA state at the origin's cell.
struct LaneRay {
  std::size_t index = 0;
  double t[3] = {0, 0, 0};
  double delta[3] = {0, 0, 0};
  int cell[3] = {0, 0, 0};
  int step[3] = {0, 0, 0};
  double exact_from = 0.0;  // as in ExactRayCaster::cast
  double range_sq = 0.0;
  float origin[3] = {0, 0, 0};
  std::int32_t slot = -1;   // of the origin's block
};

const VoxelBlock kUnknownBlock{};

// The lanes' loop is compiled for AVX-512 (F, VL, DQ: 64-bit lane shifts, products, conversions and
// compares into mask registers); only rayLanesAvailable(RayLanes::kAvx512) lets it run. Eight lanes are
// one 512-bit vector of doubles: more spill out of the registers. AVX2 alone has no 64-bit lane
// products and conversions, which GCC would split into scalar operations.
SURFRONT_TARGET_BEGIN("avx2,avx512f,avx512vl,avx512dq")
// The DDA's templates again, declared in this region so that their lane instances are AVX-512 code
// (map/octomap_dda.h).
namespace dda {
#include <surfront/map/octomap_dda.h>
}  // namespace dda
// exact_ray_caster.cpp is compiled with -ffp-contract=off (CMakeLists.txt): this target has fused
// multiply-adds, and a contracted a * b + c changes OctoMap's roundings (the agreement tests fail).
#include <surfront/visibility/internal/exact_ray_caster_lanes.inc>
SURFRONT_TARGET_END

}  // namespace
#endif

template <class Rays, class Answers>
void ExactRayCaster::castLanes(const Rays& rays, const Answers& answers,
                               bool ignore_unknown_cells) const {
#if defined(SURFRONT_RAY_LANES_X86)
  const double res = store_->resolution();
  LaneTable table;
  table.grid = grid_.data();
  for (int a = 0; a < 3; ++a) {
    table.lo[a] = lo_[a];
    table.hi[a] = hi_[a];
  }
  table.nx = grid_nx_;
  table.nxy = grid_nxy_;
  table.blocks = store_->blocks().data();
  table.empty = &kUnknownBlock;
  const char* base = reinterpret_cast<const char*>(&kUnknownBlock);
  table.occupied_offset = reinterpret_cast<const char*>(kUnknownBlock.occupied.words.data()) - base;
  table.known_offset = reinterpret_cast<const char*>(kUnknownBlock.known.words.data()) - base;
  const double lane_range = kMaxLaneCells * res;
  castInParallel(rays.size(), [&](const tbb::blocked_range<std::size_t>& r) {
    // Consecutive rays from one point (a sensor's) share its originCell.
    OriginCell from;
    Eigen::Vector3f last_origin = Eigen::Vector3f::Zero();
    std::size_t i = r.begin();
    // The next ray for a lane, from the next kLanes rays the lanes take, whose DDA states are made
    // together. The rays the lanes do not take on the way (the origin's cell decides, no range, a
    // long one) are answered here, by the scalar loop.
    LaneCandidate candidates[kLanes];
    LaneRay ready[kLanes];
    int n_ready = 0;
    int taken = 0;
    auto next = [&](LaneRay* lane) {
      while (taken == n_ready) {
        int n = 0;
        for (; i != r.end() && n < kLanes; ++i) {
          const Eigen::Vector3f origin = rays.origin(i);
          const Eigen::Vector3f direction = rays.direction(i);
          const double max_range = rays.maxRange(i);
          if (i == r.begin() || !(origin == last_origin)) {
            from = originCell(origin, ignore_unknown_cells);
          }
          last_origin = origin;
          if (!from.inside || from.stop != 0 || !rayRangeSet(max_range) ||
              max_range > lane_range || !octomapNormalizesToUnit(direction)) {
            RayAnswer a;
            a.hit = cast(from, origin, direction, &a.end, ignore_unknown_cells, max_range);
            answers.set(i, a);
            continue;
          }
          LaneCandidate& c = candidates[n++];
          c.index = i;
          for (int a = 0; a < 3; ++a) {
            c.origin[a] = origin[a];
            c.direction[a] = direction[a];
            c.cell[a] = from.cell[a];
          }
          c.slot = from.slot;
          c.exact_from = exactRangeFrom(max_range, res, origin, direction);
          c.range_sq = max_range * max_range;
        }
        if (n == 0) return false;
        n_ready = initLanes(candidates, n, res, ready);
        taken = 0;
      }
      *lane = ready[taken++];
      return true;
    };
    if (ignore_unknown_cells) {
      runLanes<true>(table, res, next, answers);
    } else {
      runLanes<false>(table, res, next, answers);
    }
  });
#else
  (void)rays;
  (void)answers;
  (void)ignore_unknown_cells;
  throw std::logic_error("ExactRayCaster: this build has no ray lanes");
#endif
}

template <class Rays, class Answers>
void ExactRayCaster::castBatch(const Rays& rays, const Answers& answers,
                               bool ignore_unknown_cells) const {
#if defined(SURFRONT_RAY_LANES_X86)
  if (usesLanes()) {
    castLanes(rays, answers, ignore_unknown_cells);
    return;
  }
#endif
  castInParallel(rays.size(), [&](const tbb::blocked_range<std::size_t>& r) {
    // Consecutive rays from one point (a sensor's) share its originCell.
    OriginCell from;
    Eigen::Vector3f last_origin = Eigen::Vector3f::Zero();
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const Eigen::Vector3f origin = rays.origin(i);
      if (i == r.begin() || !(origin == last_origin)) {
        from = originCell(origin, ignore_unknown_cells);
      }
      last_origin = origin;
      RayAnswer a;
      a.hit = cast(from, origin, rays.direction(i), &a.end, ignore_unknown_cells, rays.maxRange(i));
      answers.set(i, a);
    }
  });
}

std::vector<RayAnswer> ExactRayCaster::castRays(std::span<const RayQuery> rays,
                                                bool ignore_unknown_cells) const {
  checkCurrent();
  checkRayQueries(rays);
  std::vector<RayAnswer> out(rays.size());
  castBatch(QueryRays{rays}, VectorAnswers{out.data()}, ignore_unknown_cells);
  return out;
}

void ExactRayCaster::castRays(const RayBatchView& rays, const RayAnswerView& answers,
                              bool ignore_unknown_cells) const {
  checkCurrent();
  checkRayBatch(rays);
  castBatch(ViewRays{&rays}, answers, ignore_unknown_cells);
}

}  // namespace surfront
