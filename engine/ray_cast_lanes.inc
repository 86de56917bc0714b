// The exact caster's DDA in four lanes (ExactRayCaster::castRays), included by ray_cast.cpp once per
// instruction set. Every lane runs castRay's loop for one ray with the same arithmetic as
// ExactRayCaster::cast, without the branches on the axis, the block crossings and the stop tests:
// those are selected per lane, and the only branch per step asks whether a lane's ray ended.
// A lane whose ray ends takes the next ray of the batch.

// One step of all four lanes, then the lanes whose rays ended are answered and refilled. `next`
// loads the next ray into a LaneRay (false when none is left); `out` receives the answers.
template <bool kIgnoreUnknown, class Next>
void runLanes(const LaneTable& table, double res, Next&& next, RayAnswer* out) {
  V4d tx, ty, tz, dx, dy, dz, exact_from, range_sq;
  V4l cx, cy, cz, sx, sy, sz, addr, active;
  V4f ox, oy, oz;
  std::size_t ray[kLanes] = {};
  const auto empty_block = static_cast<std::int64_t>(reinterpret_cast<std::uintptr_t>(table.empty));
  auto load = [&](int i) {
    LaneRay r;
    if (!next(&r)) {
      active[i] = 0;
      tx[i] = ty[i] = tz[i] = std::numeric_limits<double>::infinity();
      dx[i] = dy[i] = dz[i] = 0.0;
      cx[i] = cy[i] = cz[i] = 0;
      sx[i] = sy[i] = sz[i] = 0;  // never moves
      exact_from[i] = std::numeric_limits<double>::infinity();
      range_sq[i] = std::numeric_limits<double>::infinity();
      addr[i] = empty_block;
      return false;
    }
    ray[i] = r.index;
    active[i] = -1;
    tx[i] = r.t[0], ty[i] = r.t[1], tz[i] = r.t[2];
    dx[i] = r.delta[0], dy[i] = r.delta[1], dz[i] = r.delta[2];
    cx[i] = r.cell[0], cy[i] = r.cell[1], cz[i] = r.cell[2];
    sx[i] = r.step[0], sy[i] = r.step[1], sz[i] = r.step[2];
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
  const V4l lo_x = V4l{} + table.lo[0], lo_y = V4l{} + table.lo[1], lo_z = V4l{} + table.lo[2];
  const V4l hi_x = V4l{} + table.hi[0], hi_y = V4l{} + table.hi[1], hi_z = V4l{} + table.hi[2];
  while (live > 0) {
    // OctoMap's comparisons, ties to the higher axis (as in ExactRayCaster::cast).
    const V4l x_before_y = tx < ty;
    const V4l x_before_z = tx < tz;
    const V4l y_before_z = ty < tz;
    const V4l on_x = x_before_y & x_before_z;
    const V4l on_y = ~x_before_y & y_before_z;
    const V4l on_z = ~(on_x | on_y);
    const V4d t_enter = on_x ? tx : (on_y ? ty : tz);
    const V4l px = cx, py = cy, pz = cz;  // the cell before the step, the end of a key-range stop
    cx += on_x & sx;
    cy += on_y & sy;
    cz += on_z & sz;
    tx = on_x ? tx + dx : tx;
    ty = on_y ? ty + dy : ty;
    tz = on_z ? tz + dz : tz;
    // One axis moved by one cell: the step crossed into another block where the moved coordinate's
    // bits above the block's differ, and left the key range where it lies outside it (the step
    // OctoMap does not take).
    const V4l crosses = ((cx ^ px) | (cy ^ py) | (cz ^ pz)) >> kBlockBits != 0;
    const V4u key_span = V4u{} + static_cast<std::uint64_t>(kMaxVoxelIndex - kMinVoxelIndex);
    const V4l key_stop = (reinterpret_cast<V4u>(cx - kMinVoxelIndex) > key_span) |
                         (reinterpret_cast<V4u>(cy - kMinVoxelIndex) > key_span) |
                         (reinterpret_cast<V4u>(cz - kMinVoxelIndex) > key_span);
    // castRay's range test of the new cell's centre, where it can fire (octomapBeyondRange).
    const V4f fx = __builtin_convertvector((__builtin_convertvector(cx, V4d) + 0.5) * res, V4f) - ox;
    const V4f fy = __builtin_convertvector((__builtin_convertvector(cy, V4d) + 0.5) * res, V4f) - oy;
    const V4f fz = __builtin_convertvector((__builtin_convertvector(cz, V4d) + 0.5) * res, V4f) - oz;
    const V4d dist_sq = (__builtin_convertvector(fx * fx, V4d) + __builtin_convertvector(fy * fy, V4d)) +
                        __builtin_convertvector(fz * fz, V4d);
    const V4l beyond = (t_enter >= exact_from) & (dist_sq > range_sq);
    // The block of the new cell, where the step crossed into another one.
    const V4l bx = cx >> kBlockBits, by = cy >> kBlockBits, bz = cz >> kBlockBits;
    const V4l inside = (bx >= lo_x) & (bx <= hi_x) & (by >= lo_y) & (by <= hi_y) & (bz >= lo_z) &
                       (bz <= hi_z);
    const V4l cell_of = inside & ((bx - lo_x) + table.nx * (by - lo_y) + table.nxy * (bz - lo_z));
    V4l slot;
    for (int i = 0; i < kLanes; ++i) slot[i] = table.grid[cell_of[i]];
    slot = inside ? slot : V4l{} - 1;
    const V4l block = slot < 0 ? V4l{} + empty_block
                               : V4l{} + static_cast<std::int64_t>(
                                             reinterpret_cast<std::uintptr_t>(table.blocks)) +
                                     slot * static_cast<std::int64_t>(sizeof(VoxelBlock));
    addr = crosses ? block : addr;
    // The new cell's occupied and known bits: mask word z, bit x + 8 y.
    const V4l word = (cz & (kBlockSide - 1)) * 8;
    const V4u bit = reinterpret_cast<V4u>((cx & (kBlockSide - 1)) | ((cy & (kBlockSide - 1)) << kBlockBits));
    V4u occupied_word;
    for (int i = 0; i < kLanes; ++i) {
      const char* b = reinterpret_cast<const char*>(static_cast<std::uintptr_t>(addr[i]));
      std::uint64_t w;
      std::memcpy(&w, b + table.occupied_offset + word[i], 8);
      occupied_word[i] = w;
    }
    const V4l occupied = reinterpret_cast<V4l>((occupied_word >> bit) & 1u) != 0;
    V4l stops = occupied;
    if constexpr (!kIgnoreUnknown) {
      V4u known_word;
      for (int i = 0; i < kLanes; ++i) {
        const char* b = reinterpret_cast<const char*>(static_cast<std::uintptr_t>(addr[i]));
        std::uint64_t w;
        std::memcpy(&w, b + table.known_offset + word[i], 8);
        known_word[i] = w;
      }
      stops |= reinterpret_cast<V4l>((known_word >> bit) & 1u) == 0;
    }
    const V4l done = (key_stop | beyond | stops) & active;
    if ((done[0] | done[1] | done[2] | done[3]) == 0) continue;
    for (int i = 0; i < kLanes; ++i) {
      if (done[i] == 0) continue;
      RayAnswer& a = out[ray[i]];
      a.hit = key_stop[i] == 0 && beyond[i] == 0 && occupied[i] != 0;
      a.end = key_stop[i] != 0
                  ? octomapCentre(Index3(static_cast<int>(px[i]), static_cast<int>(py[i]),
                                         static_cast<int>(pz[i])), res)
                  : octomapCentre(Index3(static_cast<int>(cx[i]), static_cast<int>(cy[i]),
                                         static_cast<int>(cz[i])), res);
      if (!load(i)) --live;
    }
  }
}
