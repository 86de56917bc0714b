// OctoMap's DDA, written once for one ray and for lanes of rays: the setup of an axis, the choice of
// the next step's axis, and the step. The types are `double` and `int` for one ray (bool masks), or
// GCC vectors of them for the exact caster's AVX-512 lanes (masks of all-ones lanes); the operations
// are the same in both, so the lanes step each ray exactly as the scalar loops do.
//
// No include guard, on purpose: this file is included inside a namespace, once per instruction set.
// map/voxel_traversal.h includes it in surfront::detail for the scalar loops; the exact caster's lanes
// include it again in their own namespace inside their AVX-512 region, so that the lanes' copies are
// compiled for AVX-512 (a template defined outside that region would have its vector operations split
// into scalar ones before it is inlined). The includer provides <cmath>, <cstdint>, <limits>,
// <type_traits> and <utility>.

// OctoMap's DDA, written once for one ray and for lanes of rays. The types are `double` and `int` for
// one ray (bool masks), or GCC vectors of them for the exact caster's AVX-512 lanes (masks of all-ones
// lanes); the operations below are the same in both, so the lanes step each ray exactly as the scalar
// loops do.
template <class T>
inline constexpr bool kDdaLanes = !std::is_arithmetic_v<T>;

// a && b, (!a) && b, !(a || b), and m ? v : 0, on bool or lane masks.
template <class M>
[[gnu::always_inline]] inline M maskAnd(M a, M b) {
  if constexpr (kDdaLanes<M>) {
    return a & b;
  } else {
    return a && b;
  }
}
template <class M>
[[gnu::always_inline]] inline M maskAndNot(M a, M b) {
  if constexpr (kDdaLanes<M>) {
    return ~a & b;
  } else {
    return !a && b;
  }
}
template <class M>
[[gnu::always_inline]] inline M maskNor(M a, M b) {
  if constexpr (kDdaLanes<M>) {
    return ~(a | b);
  } else {
    return !a && !b;
  }
}
template <class M, class V>
[[gnu::always_inline]] inline V maskedOrZero(M m, V v) {
  if constexpr (kDdaLanes<V>) {
    return m & v;
  } else {
    return m ? v : V{0};
  }
}

// A value in every lane (or the value itself), and a lane-wise static_cast.
template <class V, class S>
[[gnu::always_inline]] inline V splat(S s) {
  if constexpr (kDdaLanes<V>) {
    return V{} + s;
  } else {
    return static_cast<V>(s);
  }
}
template <class To, class From>
[[gnu::always_inline]] inline To laneCast(From v) {
  if constexpr (kDdaLanes<To>) {
    return __builtin_convertvector(v, To);
  } else {
    return static_cast<To>(v);
  }
}

// The constants of one ray's DDA: per axis the step (-1, 0 or 1) and the ray length between two
// crossings (tDelta).
template <class Real, class Int>
struct DdaIncrements {
  Real dx, dy, dz;
  Int sx, sy, sz;
};

// The state of one ray's DDA (castRay's tMax and current key): per axis the ray length of its next
// crossing, and the current cell.
template <class Real, class Int>
struct DdaRegisters {
  Real tx, ty, tz;
  Int cx, cy, cz;
};

// OctoMap's setup of the DDA on one axis, for a ray from `origin` in cell `cell` along the unit
// direction `dir`: the step, tMax and tDelta. A direction component of zero gets step 0 and both
// lengths at double's maximum (its quotients are computed and replaced, without a branch on the
// sign). kFloatBorder: computeRayKeys rounds the half-voxel offset to the first border to float,
// castRay keeps it in double.
template <bool kFloatBorder, class Real, class Int, class Float>
[[gnu::always_inline]] inline void ddaInitAxis(Int cell, Float origin, Float dir, double resolution,
                                               Int* step, Real* t_max, Real* t_delta) {
  const Real d = laneCast<Real>(dir);
  const Int one = splat<Int>(1);
  *step = maskedOrZero(d > 0.0, one) - maskedOrZero(d < 0.0, one);
  Real border = (laneCast<Real>(cell) + 0.5) * resolution;  // octomapCentreCoord
  if constexpr (kFloatBorder) {
    static_assert(!kDdaLanes<Real>, "the lanes run castRay's DDA only");
    border += static_cast<float>(*step * resolution * 0.5);
  } else {
    border += laneCast<Real>(*step) * resolution * 0.5;
  }
  const Real t = (border - laneCast<Real>(origin)) / d;
  Real abs_d;
  if constexpr (kDdaLanes<Real>) {
    using Bits = decltype(d < d);
    abs_d = reinterpret_cast<Real>(reinterpret_cast<Bits>(d) & splat<Bits>(~(std::int64_t{1} << 63)));
  } else {
    abs_d = std::fabs(d);
  }
  const Real delta = resolution / abs_d;
  const Real none = splat<Real>(std::numeric_limits<double>::max());
  *t_max = *step != 0 ? t : none;
  *t_delta = *step != 0 ? delta : none;
}

// The step a DDA takes next: the axis whose crossing comes first (exactly one of on_x, on_y, on_z is
// set, per lane), and the ray length at which the ray enters the next cell.
template <class Real>
struct DdaChoice {
  using Mask = decltype(std::declval<Real>() < std::declval<Real>());
  Mask on_x, on_y, on_z;
  Real t_enter;
};

// OctoMap's choice of the axis, with its comparisons: x if tMax.x < tMax.y and tMax.x < tMax.z, else y
// if tMax.y < tMax.z, else z; so ties go to the higher axis. Without branches. Written into `c` field
// by field rather than returned: GCC keeps a returned struct of bools packed in one register and
// branches on its bytes.
template <class Real, class Int>
[[gnu::always_inline]] inline void ddaChoose(const DdaRegisters<Real, Int>& s, DdaChoice<Real>* c) {
  const auto x_before_y = s.tx < s.ty;
  const auto x_before_z = s.tx < s.tz;
  const auto y_before_z = s.ty < s.tz;
  c->on_x = maskAnd(x_before_y, x_before_z);
  c->on_y = maskAndNot(x_before_y, y_before_z);
  c->on_z = maskNor(c->on_x, c->on_y);
  c->t_enter = c->on_x ? s.tx : (c->on_y ? s.ty : s.tz);
}

// The step itself: the chosen axis' cell moves by its step and its tMax grows by its tDelta (one
// addition per step, as OctoMap accumulates it).
template <class Real, class Int>
[[gnu::always_inline]] inline void ddaAdvance(DdaRegisters<Real, Int>* s, const DdaChoice<Real>& c,
                                              const DdaIncrements<Real, Int>& k) {
  s->cx += maskedOrZero(c.on_x, k.sx);
  s->cy += maskedOrZero(c.on_y, k.sy);
  s->cz += maskedOrZero(c.on_z, k.sz);
  s->tx = c.on_x ? s->tx + k.dx : s->tx;
  s->ty = c.on_y ? s->ty + k.dy : s->ty;
  s->tz = c.on_z ? s->tz + k.dz : s->tz;
}
