// The exact caster's DDA in kLanes lanes (ExactRayCaster::castRays), included by exact_ray_caster.cpp inside
// its AVX-512 target region. Every lane runs castRay's loop for one ray with the same arithmetic as
// ExactRayCaster::cast, without the branches on the axis, the block crossings and the stop tests:
// those are selected per lane, and the only branch per step asks whether a lane's ray ended.
// A lane whose ray ends takes the next ray of the batch.

// Steps all lanes until every ray is answered: one step of all lanes, then the lanes whose rays ended
// are answered and refilled. `next` loads the next ray into a LaneRay (false when none is left);
// answers.set(i, answer) receives ray i's answer (ray_batch.h's VectorAnswers, or a RayAnswerView).
template <bool kIgnoreUnknown, class Next, class Answers>
void runLanes(const LaneTable& table, double res, Next&& next, const Answers& answers) {
  dda::DdaRegisters<LaneD, LaneI> s;
  dda::DdaIncrements<LaneD, LaneI> k;
  LaneD exact_from, range_sq;
  LaneI addr, active;
  LaneF ox, oy, oz;
  std::size_t ray[kLanes] = {};
  const auto empty_block = static_cast<std::int64_t>(reinterpret_cast<std::uintptr_t>(table.empty));
  auto load = [&](int i) {
    LaneRay r;
    if (!next(&r)) {
      active[i] = 0;
      s.tx[i] = s.ty[i] = s.tz[i] = std::numeric_limits<double>::infinity();
      k.dx[i] = k.dy[i] = k.dz[i] = 0.0;
      s.cx[i] = s.cy[i] = s.cz[i] = 0;
      k.sx[i] = k.sy[i] = k.sz[i] = 0;  // never moves
      ox[i] = oy[i] = oz[i] = 0.0f;
      exact_from[i] = std::numeric_limits<double>::infinity();
      range_sq[i] = std::numeric_limits<double>::infinity();
      addr[i] = empty_block;
      return false;
    }
    ray[i] = r.index;
    active[i] = -1;
    s.tx[i] = r.t[0], s.ty[i] = r.t[1], s.tz[i] = r.t[2];
    k.dx[i] = r.delta[0], k.dy[i] = r.delta[1], k.dz[i] = r.delta[2];
    s.cx[i] = r.cell[0], s.cy[i] = r.cell[1], s.cz[i] = r.cell[2];
    k.sx[i] = r.step[0], k.sy[i] = r.step[1], k.sz[i] = r.step[2];
    exact_from[i] = r.exact_from;
    range_sq[i] = r.range_sq;
    ox[i] = r.origin[0], oy[i] = r.origin[1], oz[i] = r.origin[2];
    addr[i] = r.slot < 0 ? empty_block
                         : static_cast<std::int64_t>(
                               reinterpret_cast<std::uintptr_t>(table.blocks + r.slot));
    return true;
  };
  int live = 0;
  for (int i = 0; i < kLanes; ++i) live += load(i) ? 1 : 0;
  const LaneI lo_x = LaneI{} + table.lo[0], lo_y = LaneI{} + table.lo[1], lo_z = LaneI{} + table.lo[2];
  const LaneI hi_x = LaneI{} + table.hi[0], hi_y = LaneI{} + table.hi[1], hi_z = LaneI{} + table.hi[2];
  while (live > 0) {
    // One step of every lane's DDA (the scalar loops' ddaChoose and ddaAdvance).
    dda::DdaChoice<LaneD> c;
    dda::ddaChoose(s, &c);
    const LaneI px = s.cx, py = s.cy, pz = s.cz;  // the cell before the step, the end of a key-range stop
    dda::ddaAdvance(&s, c, k);
    const LaneI cx = s.cx, cy = s.cy, cz = s.cz;
    // One axis moved by one cell: the step crossed into another block where the moved coordinate's
    // bits above the block's differ, and left the key range where it lies outside it (the step
    // OctoMap does not take).
    const LaneI crosses = ((cx ^ px) | (cy ^ py) | (cz ^ pz)) >> kBlockBits != 0;
    const LaneU key_span = LaneU{} + static_cast<std::uint64_t>(kMaxVoxelIndex - kMinVoxelIndex);
    const LaneI key_stop = (reinterpret_cast<LaneU>(cx - kMinVoxelIndex) > key_span) |
                         (reinterpret_cast<LaneU>(cy - kMinVoxelIndex) > key_span) |
                         (reinterpret_cast<LaneU>(cz - kMinVoxelIndex) > key_span);
    // castRay's range test of the new cell's centre, where it can fire (octomapBeyondRange).
    const LaneF fx = __builtin_convertvector((__builtin_convertvector(cx, LaneD) + 0.5) * res, LaneF) - ox;
    const LaneF fy = __builtin_convertvector((__builtin_convertvector(cy, LaneD) + 0.5) * res, LaneF) - oy;
    const LaneF fz = __builtin_convertvector((__builtin_convertvector(cz, LaneD) + 0.5) * res, LaneF) - oz;
    const LaneD dist_sq =
        (__builtin_convertvector(fx * fx, LaneD) + __builtin_convertvector(fy * fy, LaneD)) +
        __builtin_convertvector(fz * fz, LaneD);
    const LaneI beyond = (c.t_enter >= exact_from) & (dist_sq > range_sq);
    // The block of the new cell, where the step crossed into another one.
    const LaneI bx = cx >> kBlockBits, by = cy >> kBlockBits, bz = cz >> kBlockBits;
    const LaneI inside = (bx >= lo_x) & (bx <= hi_x) & (by >= lo_y) & (by <= hi_y) & (bz >= lo_z) &
                       (bz <= hi_z);
    const LaneI cell_of = inside & ((bx - lo_x) + table.nx * (by - lo_y) + table.nxy * (bz - lo_z));
    LaneI slot;
    for (int i = 0; i < kLanes; ++i) slot[i] = table.grid[cell_of[i]];
    slot = inside ? slot : LaneI{} - 1;
    const LaneI block = slot < 0 ? LaneI{} + empty_block
                               : LaneI{} + static_cast<std::int64_t>(
                                             reinterpret_cast<std::uintptr_t>(table.blocks)) +
                                     slot * static_cast<std::int64_t>(sizeof(VoxelBlock));
    addr = crosses ? block : addr;
    // The new cell's occupied and known bits: mask word z, bit x + 8 y.
    const LaneI word = (cz & (kBlockSide - 1)) * 8;
    const LaneU bit =
        reinterpret_cast<LaneU>((cx & (kBlockSide - 1)) | ((cy & (kBlockSide - 1)) << kBlockBits));
    // The mask word at `offset` in the lanes' blocks, lane by lane with scalar loads (not a gather).
    auto maskWords = [&](std::int64_t offset) {
      LaneU words;
      for (int i = 0; i < kLanes; ++i) {
        std::uint64_t w;
        const char* block = reinterpret_cast<const char*>(static_cast<std::uintptr_t>(addr[i]));
        std::memcpy(&w, block + offset + word[i], 8);
        words[i] = w;
      }
      return words;
    };
    const LaneI occupied = reinterpret_cast<LaneI>((maskWords(table.occupied_offset) >> bit) & 1u) != 0;
    LaneI stops = occupied;
    if constexpr (!kIgnoreUnknown) {
      stops |= reinterpret_cast<LaneI>((maskWords(table.known_offset) >> bit) & 1u) == 0;
    }
    const LaneI done = (key_stop | beyond | stops) & active;
    std::int64_t any_done = 0;
    for (int i = 0; i < kLanes; ++i) any_done |= done[i];
    if (any_done == 0) continue;
    for (int i = 0; i < kLanes; ++i) {
      if (done[i] == 0) continue;
      RayAnswer a;
      a.hit = key_stop[i] == 0 && beyond[i] == 0 && occupied[i] != 0;
      const bool before = key_stop[i] != 0;  // the step OctoMap does not take
      a.end = octomapCentre(Index3(static_cast<int>(before ? px[i] : cx[i]),
                                   static_cast<int>(before ? py[i] : cy[i]),
                                   static_cast<int>(before ? pz[i] : cz[i])),
                            res);
      answers.set(ray[i], a);
      if (!load(i)) --live;
    }
  }
}

// A ray the lanes will take, before its DDA state is known.
struct LaneCandidate {
  std::size_t index = 0;
  float origin[3] = {0, 0, 0};
  float direction[3] = {0, 0, 0};
  int cell[3] = {0, 0, 0};
  std::int32_t slot = -1;
  double exact_from = 0.0;
  double range_sq = 0.0;
};

// castRay's DDA state at the origins of candidates [0, n), n <= kLanes, computed together:
// octomapNormalized(direction) with the same operations in the same order lane by lane, then
// dda::ddaInitAxis in the lanes. Writes the rays that move (a direction that normalises to zero does
// not) to `ready` in order and returns how many.
int initLanes(const LaneCandidate* candidates, int n, double res, LaneRay* ready) {
  using LaneI32 = std::int32_t __attribute__((vector_size(4 * kLanes)));
  LaneF d[3] = {};
  LaneF o[3] = {};
  LaneI cell[3] = {};
  for (int k = 0; k < n; ++k) {
    for (int a = 0; a < 3; ++a) {
      d[a][k] = candidates[k].direction[a];
      o[a][k] = candidates[k].origin[a];
      cell[a][k] = candidates[k].cell[a];
    }
  }
  // octomapNormalized: the squared norm summed in float, its root in double, divided by in float; a
  // zero norm leaves the direction as it is.
  const LaneF sq = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
  const LaneD sq_d = __builtin_convertvector(sq, LaneD);
  LaneD len;
  for (int k = 0; k < kLanes; ++k) len[k] = std::sqrt(sq_d[k]);
  const LaneF len_f = __builtin_convertvector(len, LaneF);
  const LaneI32 normalise = __builtin_convertvector(len > 0.0, LaneI32);
  LaneD t[3], delta[3];
  LaneI step[3];
  LaneI moving = LaneI{};
  for (int a = 0; a < 3; ++a) {
    const LaneF unit = normalise ? d[a] / len_f : d[a];
    dda::ddaInitAxis<false>(cell[a], o[a], unit, res, &step[a], &t[a], &delta[a]);
    moving |= step[a];
  }
  int m = 0;
  for (int k = 0; k < n; ++k) {
    if (moving[k] == 0) continue;  // OctoMap returns false before touching `end`
    LaneRay& r = ready[m++];
    const LaneCandidate& c = candidates[k];
    r.index = c.index;
    for (int a = 0; a < 3; ++a) {
      r.t[a] = t[a][k];
      r.delta[a] = delta[a][k];
      r.cell[a] = c.cell[a];
      r.step[a] = static_cast<int>(step[a][k]);
      r.origin[a] = c.origin[a];
    }
    r.exact_from = c.exact_from;
    r.range_sq = c.range_sq;
    r.slot = c.slot;
  }
  return m;
}
