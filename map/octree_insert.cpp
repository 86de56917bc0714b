#include <surfront/map/octree_insert.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <new>
#include <numeric>
#include <string>
#include <typeinfo>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <tbb/blocked_range.h>
#include <tbb/task_arena.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/core/target_isa.h>
#include <surfront/map/voxel_traversal.h>

#if defined(__x86_64__) && defined(__GNUC__)
#define SURFRONT_INSERT_LANES_X86 1
#include <immintrin.h>
#endif

namespace surfront {
namespace {

// Points per task: a thousand rays of some tens of cells each.
constexpr std::size_t kChunkPoints = 1024;

// The bit grid is cut into super-bricks of 64^3 voxels aligned to multiples of 64 in key space, so
// that each is one octree node at depth 10; inside one, bit i of the free (or occupied) words is
// the voxel of 18-bit Morton code i. Super-bricks taken in Morton order then give the keys in the
// tree's depth-first order without a sort.
constexpr int kSuperBits = 6;
constexpr std::size_t kSuperWords = (std::size_t{1} << (3 * kSuperBits)) / 64;  // per bit plane
constexpr std::size_t kSuperBytes = 2 * kSuperWords * sizeof(std::uint64_t);    // free + occupied
constexpr int kKeyCount = 2 * kOctomapKeyOffset;                                // keys per axis
// kAutomatic takes the grid while its words are at most this many times the cells the rays cross:
// zeroing and scanning a grid word costs a small fraction of sorting a key into a list.
constexpr std::uint64_t kGridWordsPerCell = 16;

// Bits 0..15 of v spread to bits 0, 3, 6, ..., 45 (and back): one axis of a Morton code.
[[nodiscard]] constexpr std::uint64_t spreadBits(std::uint64_t v) {
  v &= 0xffff;
  v = (v | (v << 16)) & 0x0000ff0000ffULL;
  v = (v | (v << 8)) & 0x00f00f00f00fULL;
  v = (v | (v << 4)) & 0x0c30c30c30c3ULL;
  v = (v | (v << 2)) & 0x249249249249ULL;
  return v;
}
[[nodiscard]] constexpr std::uint32_t compactBits(std::uint64_t v) {
  v &= 0x249249249249ULL;
  v = (v | (v >> 2)) & 0x0c30c30c30c3ULL;
  v = (v | (v >> 4)) & 0x00f00f00f00fULL;
  v = (v | (v >> 8)) & 0x0000ff0000ffULL;
  v = (v | (v >> 16)) & 0xffff;
  return static_cast<std::uint32_t>(v);
}
static_assert(compactBits(spreadBits(0xffff)) == 0xffff &&
              compactBits(spreadBits(0x8421)) == 0x8421);

// Morton code of a key, x in the lowest bit of each triple: OctoMap's child index (computeChildIdx)
// at every depth, so increasing codes are the tree's depth-first order.
[[nodiscard]] std::uint64_t mortonOf(std::uint32_t kx, std::uint32_t ky, std::uint32_t kz) {
  return spreadBits(kx) | (spreadBits(ky) << 1) | (spreadBits(kz) << 2);
}
[[nodiscard]] octomap::OcTreeKey keyOfMorton(std::uint64_t m) {
  return octomap::OcTreeKey(static_cast<octomap::key_type>(compactBits(m)),
                            static_cast<octomap::key_type>(compactBits(m >> 1)),
                            static_cast<octomap::key_type>(compactBits(m >> 2)));
}

// The 18-bit Morton code of a voxel inside its super-brick, from 6-bit coordinates.
constexpr std::array<std::uint32_t, 64> kSpread6 = [] {
  std::array<std::uint32_t, 64> t{};
  for (std::uint64_t i = 0; i < 64; ++i) t[i] = static_cast<std::uint32_t>(spreadBits(i));
  return t;
}();

[[nodiscard]] Eigen::Vector3f toVector(const octomap::point3d& p) {
  return Eigen::Vector3f(p.x(), p.y(), p.z());
}

// A voxel index as OctoMap's key coordinates, in [0, 65536) on each axis.
[[nodiscard]] std::array<std::uint32_t, 3> keyCoords(const Index3& c) {
  return {static_cast<std::uint32_t>(c.x() + kOctomapKeyOffset),
          static_cast<std::uint32_t>(c.y() + kOctomapKeyOffset),
          static_cast<std::uint32_t>(c.z() + kOctomapKeyOffset)};
}

// One point's part of computeUpdate: the end of its free ray and whether that end is an occupied
// measurement (the point itself) or the ray cut at max_range. OctoMap's expressions: the norm with
// float products and sum (octomapNorm), the direction divided by its float-rounded norm, and the
// new end origin + direction * float(max_range) in float.
struct RayPlan {
  Eigen::Vector3f end;
  bool occupied = false;
};

[[nodiscard]] RayPlan planRay(const Eigen::Vector3f& p, const Eigen::Vector3f& origin,
                              double max_range) {
  const Eigen::Vector3f d(p.x() - origin.x(), p.y() - origin.y(), p.z() - origin.z());
  if (max_range < 0.0 || octomapNorm(d) <= max_range) return {p, true};
  const Eigen::Vector3f dir = octomapNormalized(d);
  const auto r = static_cast<float>(max_range);
  return {
      Eigen::Vector3f(origin.x() + dir.x() * r, origin.y() + dir.y() * r, origin.z() + dir.z() * r),
      false};
}

// A point's ray as the first pass over the cloud finds it, for the walks to read: the end of its free
// ray (planRay), that end's cell when it lies in the key range, and whether the end is the point
// (then the end's cell is the occupied key).
struct PointRay {
  Eigen::Vector3f end;
  Index3 end_cell;
  bool end_in_range;
  bool occupied;
};

std::string pointText(const octomap::point3d& p) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "(%.9g, %.9g, %.9g)", static_cast<double>(p.x()),
                static_cast<double>(p.y()), static_cast<double>(p.z()));
  return buf;
}

// True when the float is an infinity or a NaN: its exponent bits are all set.
[[nodiscard]] bool nonFinite(float v) {
  constexpr std::uint32_t kExponent = 0x7f800000u;
  return (std::bit_cast<std::uint32_t>(v) & kExponent) == kExponent;
}

void checkArguments(double resolution, const octomap::Pointcloud& cloud,
                    const octomap::point3d& origin, double max_range) {
  if (!(resolution > 0.0) || !std::isfinite(resolution)) {
    throw ParameterError("insertPointCloud: resolution " + std::to_string(resolution) +
                         " is not a positive number");
  }
  if (std::isnan(max_range)) throw ParameterError("insertPointCloud: max_range is NaN");
  if (nonFinite(origin.x()) || nonFinite(origin.y()) || nonFinite(origin.z())) {
    throw ParameterError("insertPointCloud: origin " + pointText(origin) +
                         " is not finite (OctoMap's result is undefined for it)");
  }
  // One pass without branches; only when it finds something are the points searched for the first.
  unsigned bad = 0;
  for (const octomap::point3d& p : cloud) {
    bad |= static_cast<unsigned>(nonFinite(p.x())) | static_cast<unsigned>(nonFinite(p.y())) |
           static_cast<unsigned>(nonFinite(p.z()));
  }
  if (bad == 0) return;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const octomap::point3d& p = cloud[i];
    if (nonFinite(p.x()) || nonFinite(p.y()) || nonFinite(p.z())) {
      throw ParameterError("insertPointCloud: point " + std::to_string(i) + " " + pointText(p) +
                           " is not finite (OctoMap's result is undefined for it)");
    }
  }
}

// f(i) for every chunk i in [0, n), in parallel when `threaded`.
template <class F>
void forChunks(std::size_t n, bool threaded, const F& f) {
  if (threaded && n > 1) {
    parallelFor(std::size_t{0}, n, f);
  } else {
    for (std::size_t i = 0; i < n; ++i) f(i);
  }
}

// The box of the keys one chunk of points touches, and the cells its rays cross at most.
struct ChunkBox {
  std::array<std::uint32_t, 3> lo{kKeyCount, kKeyCount, kKeyCount};
  std::array<std::uint32_t, 3> hi{0, 0, 0};
  std::uint64_t cells = 0;

  void add(const std::array<std::uint32_t, 3>& k) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], k[a]);
      hi[a] = std::max(hi[a], k[a]);
    }
  }
  void add(const ChunkBox& o) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], o.lo[a]);
      hi[a] = std::max(hi[a], o.hi[a]);
    }
    cells += o.cells;
  }
  [[nodiscard]] bool empty() const { return lo[0] > hi[0]; }
};

// The bit grid over a box of super-bricks, one copy per thread of the arena so that the rays' tasks
// write without atomics or sharing cache lines (a key is marked in the grid if any copy has it).
// No copies when there is no grid: every key then goes to the sorted lists.
struct BitGrid {
  using Words = std::unique_ptr<std::uint64_t[], decltype(&std::free)>;
  // One thread's copy; `used` says whether that thread marked anything in it.
  struct alignas(64) Copy {
    Words words{nullptr, &std::free};
    bool used = false;
  };

  std::array<std::uint32_t, 3> lo{0, 0, 0};  // first super-brick, in key coordinates >> kSuperBits
  std::array<std::uint32_t, 3> n{0, 0, 0};   // super-bricks per axis
  std::vector<Copy> copies;

  [[nodiscard]] std::size_t superBricks() const {
    return static_cast<std::size_t>(n[0]) * n[1] * n[2];
  }
};

// A key list entry: the Morton code shifted up by one, the low bit set for an occupied key, so that
// in a sorted list a key's occupied entry follows its free one.
[[nodiscard]] std::uint64_t listCode(const std::array<std::uint32_t, 3>& k, bool occupied) {
  return (mortonOf(k[0], k[1], k[2]) << 1) | static_cast<std::uint64_t>(occupied);
}

// Sorts a key list and keeps one entry per key, the occupied one where there are both.
void sortUnique(std::vector<std::uint64_t>* codes) {
  std::sort(codes->begin(), codes->end());
  std::size_t out = 0;
  for (std::size_t i = 0; i < codes->size(); ++i) {
    const std::uint64_t c = (*codes)[i];
    if (out > 0 && ((*codes)[out - 1] >> 1) == (c >> 1)) {
      (*codes)[out - 1] = c;  // the later entry is the larger: occupied over free
    } else {
      (*codes)[out++] = c;
    }
  }
  codes->resize(out);
}

// The union of two sorted unique key lists, occupied over free.
[[nodiscard]] std::vector<std::uint64_t> mergeUnique(const std::vector<std::uint64_t>& a,
                                                     const std::vector<std::uint64_t>& b) {
  std::vector<std::uint64_t> out;
  out.reserve(a.size() + b.size());
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    const std::uint64_t ka = a[i] >> 1, kb = b[j] >> 1;
    if (ka < kb) {
      out.push_back(a[i++]);
    } else if (kb < ka) {
      out.push_back(b[j++]);
    } else {
      out.push_back(std::max(a[i++], b[j++]));
    }
  }
  out.insert(out.end(), a.begin() + static_cast<std::ptrdiff_t>(i), a.end());
  out.insert(out.end(), b.begin() + static_cast<std::ptrdiff_t>(j), b.end());
  return out;
}

// Merges the chunks' sorted lists pairwise, in parallel rounds, into one.
[[nodiscard]] std::vector<std::uint64_t> mergeLists(std::vector<std::vector<std::uint64_t>> lists,
                                                    bool threaded) {
  std::erase_if(lists, [](const std::vector<std::uint64_t>& l) { return l.empty(); });
  if (lists.empty()) return {};
  while (lists.size() > 1) {
    std::vector<std::vector<std::uint64_t>> next((lists.size() + 1) / 2);
    forChunks(next.size(), threaded, [&](std::size_t i) {
      next[i] = 2 * i + 1 < lists.size() ? mergeUnique(lists[2 * i], lists[2 * i + 1])
                                         : std::move(lists[2 * i]);
    });
    lists = std::move(next);
  }
  return std::move(lists.front());
}

// Marks one chunk's keys: in the calling thread's copy of the grid when inside it, else in the
// chunk's list.
class KeyMarker {
 public:
  // A grid of n super-bricks from lo; n zero (and words null) for none.
  KeyMarker(const std::array<std::uint32_t, 3>& lo, const std::array<std::uint32_t, 3>& n,
            std::uint64_t* words, std::vector<std::uint64_t>* list)
      : lo_(lo), n_(n), words_(words), list_(list) {}

  // The grid's box in super-bricks (n zero: no grid) and its words, for the lanes' own marking.
  [[nodiscard]] const std::array<std::uint32_t, 3>& lo() const { return lo_; }
  [[nodiscard]] const std::array<std::uint32_t, 3>& n() const { return n_; }
  [[nodiscard]] std::uint64_t* words() const { return words_; }

  void mark(const std::array<std::uint32_t, 3>& k, bool occupied) {
    const std::uint32_t sx = (k[0] >> kSuperBits) - lo_[0];
    const std::uint32_t sy = (k[1] >> kSuperBits) - lo_[1];
    const std::uint32_t sz = (k[2] >> kSuperBits) - lo_[2];
    // Unsigned wrap-around makes a key below the box fail the test too.
    if (sx >= n_[0] || sy >= n_[1] || sz >= n_[2]) {
      list_->push_back(listCode(k, occupied));
      return;
    }
    constexpr std::uint32_t kMask = (1u << kSuperBits) - 1;
    const std::uint32_t local =
        kSpread6[k[0] & kMask] | (kSpread6[k[1] & kMask] << 1) | (kSpread6[k[2] & kMask] << 2);
    const std::size_t super = (static_cast<std::size_t>(sz) * n_[1] + sy) * n_[0] + sx;
    words_[super * 2 * kSuperWords + (occupied ? kSuperWords : 0) + (local >> 6)] |=
        std::uint64_t{1} << (local & 63);
  }

 private:
  std::array<std::uint32_t, 3> lo_, n_;
  std::uint64_t* words_;
  std::vector<std::uint64_t>* list_;
};

// Traverses the rays of points [begin, end) and marks their keys.
void markChunk(const PointRay* rays, std::size_t begin, std::size_t end, const Eigen::Vector3f& origin,
               const Index3& origin_cell, bool origin_in_range, double resolution, KeyMarker& marker) {
  for (std::size_t i = begin; i < end; ++i) {
    const PointRay& ray = rays[i];
    if (!ray.end_in_range) continue;  // neither a free ray (computeRayKeys fails) nor an occupied key
    if (ray.occupied) marker.mark(keyCoords(ray.end_cell), true);
    if (!origin_in_range) continue;
    RayKeysStart start;
    const RayKeysOutcome outcome = startRayKeysAt(origin, origin_cell, ray.end, ray.end_cell, resolution, &start);
    if (outcome != RayKeysOutcome::kWalk) continue;
    marker.mark(keyCoords(start.origin_cell), false);
    walkRayKeys(start, [&](const Index3& c) {
      marker.mark(keyCoords(c), false);
      return true;
    });
  }
}

#if defined(SURFRONT_INSERT_LANES_X86)
constexpr int kLanes = 8;
using LaneD = double __attribute__((vector_size(8 * kLanes)));
using LaneI = std::int64_t __attribute__((vector_size(8 * kLanes)));
using LaneU = std::uint64_t __attribute__((vector_size(8 * kLanes)));

// The lanes' walk is compiled for AVX-512 (F, VL, DQ: 64-bit lane compares into mask registers and
// blends); only insertLanesAvailable() lets it run. This file is compiled with -ffp-contract=off
// (CMakeLists.txt): the target has fused multiply-adds, and a contracted a * b + c would change
// OctoMap's roundings.
SURFRONT_TARGET_BEGIN("avx2,avx512f,avx512vl,avx512dq")
// The DDA's templates again, declared in this region so that their lane instances are AVX-512 code
// (map/octomap_dda.h).
namespace dda {
#include <surfront/map/octomap_dda.h>
}  // namespace dda

// The lanes of a lane mask (all-ones or zero per lane) as the bits of an integer, lane l bit l.
[[gnu::always_inline]] inline unsigned laneBits(LaneI m) {
  return _mm512_test_epi64_mask(reinterpret_cast<__m512i>(m), reinterpret_cast<__m512i>(m));
}

// spreadBits on lanes of 6-bit values.
[[gnu::always_inline]] inline LaneI spread6(LaneI v) {
  v = (v | (v << 8)) & 0x00f00f;
  v = (v | (v << 4)) & 0x0c30c3;
  v = (v | (v << 2)) & 0x249249;
  return v;
}

// markChunk with the rays' walks eight at a time, one per lane of a vector: each lane takes the
// scalar walk's additions and comparisons (octomap_dda.h), so it enters the same cells; a lane whose
// ray ends takes the chunk's next one. Rays that come within two cells of the key range's edges,
// where the walk must test each step against them, take the scalar walk.
void markChunkLanes(const PointRay* rays, std::size_t begin, std::size_t end, const Eigen::Vector3f& origin,
                    const Index3& origin_cell, bool origin_in_range, double resolution, KeyMarker& marker) {
  dda::DdaRegisters<LaneD, LaneI> s{};
  dda::DdaIncrements<LaneD, LaneI> k{};
  LaneI end_x{}, end_y{}, end_z{};
  LaneD length{};
  LaneI active{};
  std::size_t next = begin;
  // Puts the chunk's next ray that needs a walk in the lanes into lane `l`, marking the keys of the
  // rays before it that do not; false when the chunk has none left.
  auto load = [&](int l) -> bool {
    while (next < end) {
      const PointRay& ray = rays[next++];
      if (!ray.end_in_range) continue;
      if (ray.occupied) marker.mark(keyCoords(ray.end_cell), true);
      if (!origin_in_range) continue;
      RayKeysStart start;
      if (startRayKeysAt(origin, origin_cell, ray.end, ray.end_cell, resolution, &start) != RayKeysOutcome::kWalk) {
        continue;
      }
      marker.mark(keyCoords(start.origin_cell), false);
      if (!start.inside) {
        walkRayKeys(start, [&](const Index3& cell) {
          marker.mark(keyCoords(cell), false);
          return true;
        });
        continue;
      }
      const auto& r = start.dda.registers();
      const auto& d = start.dda.increments();
      s.tx[l] = r.tx;
      s.ty[l] = r.ty;
      s.tz[l] = r.tz;
      s.cx[l] = r.cx;
      s.cy[l] = r.cy;
      s.cz[l] = r.cz;
      k.dx[l] = d.dx;
      k.dy[l] = d.dy;
      k.dz[l] = d.dz;
      k.sx[l] = d.sx;
      k.sy[l] = d.sy;
      k.sz[l] = d.sz;
      end_x[l] = start.end_cell.x();
      end_y[l] = start.end_cell.y();
      end_z[l] = start.end_cell.z();
      length[l] = static_cast<double>(start.length);
      return true;
    }
    return false;
  };
  int live = 0;
  for (int l = 0; l < kLanes; ++l) {
    if (load(l)) {
      active[l] = -1;
      ++live;
    }
  }
  // The free bits of the grid, addressed in the lanes as KeyMarker::mark addresses them.
  const LaneI lo_x = LaneI{} + marker.lo()[0], lo_y = LaneI{} + marker.lo()[1], lo_z = LaneI{} + marker.lo()[2];
  const LaneI n_x = LaneI{} + marker.n()[0], n_y = LaneI{} + marker.n()[1], n_z = LaneI{} + marker.n()[2];
  std::uint64_t* const words = marker.words();
  constexpr std::int64_t kLow = (std::int64_t{1} << kSuperBits) - 1;
  while (live > 0) {
    dda::DdaChoice<LaneD> c;
    dda::ddaChoose(s, &c);
    dda::ddaAdvance(&s, c, k);
    const LaneI at_end = (s.cx == end_x) & (s.cy == end_y) & (s.cz == end_z);
    const LaneD exit_xy = s.ty < s.tx ? s.ty : s.tx;  // std::min(std::min(tx, ty), tz)
    const LaneD exit = s.tz < exit_xy ? s.tz : exit_xy;
    const LaneI stop = at_end | (exit > length);
    const LaneI visit = active & ~stop;
    const LaneI kx = s.cx + kOctomapKeyOffset, ky = s.cy + kOctomapKeyOffset, kz = s.cz + kOctomapKeyOffset;
    const LaneI sx = (kx >> kSuperBits) - lo_x, sy = (ky >> kSuperBits) - lo_y, sz = (kz >> kSuperBits) - lo_z;
    // As KeyMarker::mark tests it: unsigned, a super-brick below the box wraps around past its end.
    const LaneI in_grid = (reinterpret_cast<LaneU>(sx) < reinterpret_cast<LaneU>(n_x)) &
                          (reinterpret_cast<LaneU>(sy) < reinterpret_cast<LaneU>(n_y)) &
                          (reinterpret_cast<LaneU>(sz) < reinterpret_cast<LaneU>(n_z));
    const LaneI local = spread6(kx & kLow) | (spread6(ky & kLow) << 1) | (spread6(kz & kLow) << 2);
    const LaneI word = ((sz * n_y + sy) * n_x + sx) * static_cast<std::int64_t>(2 * kSuperWords) + (local >> 6);
    const LaneI bit = local & 63;
    const unsigned visits = laneBits(visit);
    const unsigned outside = visits & ~laneBits(in_grid);
    for (unsigned in = visits & ~outside; in != 0; in &= in - 1) {
      const int l = std::countr_zero(in);
      words[word[l]] |= std::uint64_t{1} << bit[l];
    }
    for (unsigned out = outside; out != 0; out &= out - 1) {
      const int l = std::countr_zero(out);
      marker.mark(keyCoords(Index3(static_cast<int>(s.cx[l]), static_cast<int>(s.cy[l]), static_cast<int>(s.cz[l]))),
                  false);
    }
    for (unsigned ended = laneBits(active & stop); ended != 0; ended &= ended - 1) {
      const int l = std::countr_zero(ended);
      if (!load(l)) {
        active[l] = 0;
        --live;
      }
    }
  }
}
SURFRONT_TARGET_END

[[nodiscard]] bool insertLanesAvailable() {
  static const bool has = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
                          __builtin_cpu_supports("avx512dq");
  return has;
}
#endif

}  // namespace

std::vector<KeyUpdate> computeScanUpdates(double resolution, const octomap::Pointcloud& cloud,
                                          const octomap::point3d& origin_point, double max_range,
                                          bool threaded, KeyDedup dedup, bool lanes) {
  checkArguments(resolution, cloud, origin_point, max_range);
  const Eigen::Vector3f origin = toVector(origin_point);
  Index3 origin_cell;
  const bool origin_in_range = octomapIndexChecked(origin, resolution, &origin_cell);
  const std::size_t chunks = (cloud.size() + kChunkPoints - 1) / kChunkPoints;

  // The box of the keys and the number of cells the rays cross at most (their L1 key lengths).
  // Each point's ray, kept for the walks.
  std::vector<ChunkBox> boxes(chunks);
  const auto rays = std::make_unique_for_overwrite<PointRay[]>(cloud.size());
  forChunks(chunks, threaded, [&](std::size_t chunk) {
    ChunkBox box;
    const std::size_t end = std::min(cloud.size(), (chunk + 1) * kChunkPoints);
    for (std::size_t i = chunk * kChunkPoints; i < end; ++i) {
      const Eigen::Vector3f p = toVector(cloud[i]);
      const RayPlan plan = planRay(p, origin, max_range);
      PointRay& ray = rays[i];
      ray.end = plan.end;
      ray.occupied = plan.occupied;
      Index3& c = ray.end_cell;
      ray.end_in_range = octomapIndexChecked(plan.end, resolution, &c);
      if (!ray.end_in_range) continue;
      if (origin_in_range) {
        box.cells += static_cast<std::uint64_t>((c - origin_cell).cwiseAbs().sum()) + 1;
      }
      if (origin_in_range || plan.occupied) box.add(keyCoords(c));
      box.cells += plan.occupied ? 1 : 0;
    }
    boxes[chunk] = box;
  });
  ChunkBox all;
  for (const ChunkBox& b : boxes) all.add(b);
  if (all.empty()) return {};
  if (origin_in_range) all.add(keyCoords(origin_cell));

  // The grid over the box grown by a voxel (float rounding can take a ray a cell past its end's
  // box), rounded out to super-bricks. When that is more than the grid may take, the grid keeps the
  // part around the origin, where the rays crowd together, and the keys outside it go to the lists.
  const bool parallel = threaded && chunks > 1;
  const auto threads = static_cast<std::size_t>(std::max(1, tbb::this_task_arena::max_concurrency()));
  const std::size_t copies = parallel ? std::min(chunks, threads) : 1;
  BitGrid grid;
  if (dedup != KeyDedup::kSparse) {
    const std::uint64_t cap = kMaxDenseBytes / kSuperBytes / copies;
    const std::uint64_t budget =
        dedup == KeyDedup::kDense
            ? cap
            : std::min(cap, kGridWordsPerCell * all.cells / (2 * kSuperWords * copies));
    std::array<std::uint32_t, 3> lo{}, hi{}, centre{};
    for (int a = 0; a < 3; ++a) {
      lo[a] = (all.lo[a] == 0 ? 0 : all.lo[a] - 1) >> kSuperBits;
      hi[a] = std::min<std::uint32_t>(all.hi[a] + 1, kKeyCount - 1) >> kSuperBits;
      const std::uint32_t o = origin_in_range ? keyCoords(origin_cell)[a] >> kSuperBits : lo[a];
      centre[a] = std::clamp(o, lo[a], hi[a]);
    }
    const auto count = [&] {
      std::uint64_t c = 1;
      for (int a = 0; a < 3; ++a) c *= hi[a] - lo[a] + 1;
      return c;
    };
    // Shrinks the longest axis (the first of equals) on its side farther from the centre.
    while (budget > 0 && count() > budget) {
      int a = 0;
      for (int b = 1; b < 3; ++b) {
        if (hi[b] - lo[b] > hi[a] - lo[a]) a = b;
      }
      if (hi[a] - centre[a] >= centre[a] - lo[a]) {
        --hi[a];
      } else {
        ++lo[a];
      }
    }
    if (budget > 0) {
      grid.lo = lo;
      for (int a = 0; a < 3; ++a) grid.n[a] = hi[a] - lo[a] + 1;
      grid.copies.resize(copies);
    }
  }
  const std::size_t grid_words = grid.superBricks() * 2 * kSuperWords;

  // The rays, chunk by chunk, each thread marking its copy of the grid (allocated on its first
  // chunk; calloc, so pages no ray reaches are never written); each chunk's keys outside the grid
  // are sorted and made unique.
  std::vector<std::vector<std::uint64_t>> lists(chunks);
  forChunks(chunks, threaded, [&](std::size_t chunk) {
    std::uint64_t* words = nullptr;
    if (!grid.copies.empty()) {
      const int thread = parallel ? tbb::this_task_arena::current_thread_index() : 0;
      if (thread >= 0 && static_cast<std::size_t>(thread) < copies) {
        BitGrid::Copy& copy = grid.copies[static_cast<std::size_t>(thread)];
        if (!copy.words) {
          copy.words.reset(
              static_cast<std::uint64_t*>(std::calloc(grid_words, sizeof(std::uint64_t))));
          if (!copy.words) throw std::bad_alloc();
        }
        copy.used = true;
        words = copy.words.get();
      }
    }
    // Without a copy of the grid (none, or a thread index outside the arena's range), to the lists.
    KeyMarker marker(grid.lo, words != nullptr ? grid.n : std::array<std::uint32_t, 3>{0, 0, 0},
                     words, &lists[chunk]);
    const std::size_t begin = chunk * kChunkPoints;
    const std::size_t end = std::min(cloud.size(), begin + kChunkPoints);
#if defined(SURFRONT_INSERT_LANES_X86)
    if (lanes && insertLanesAvailable()) {
      markChunkLanes(rays.get(), begin, end, origin, origin_cell, origin_in_range, resolution, marker);
    } else {
      markChunk(rays.get(), begin, end, origin, origin_cell, origin_in_range, resolution, marker);
    }
#else
    (void)lanes;
    markChunk(rays.get(), begin, end, origin, origin_cell, origin_in_range, resolution, marker);
#endif
    sortUnique(&lists[chunk]);
  });
  const std::vector<std::uint64_t> listed = mergeLists(std::move(lists), threaded);
  std::vector<const std::uint64_t*> used;
  for (const BitGrid::Copy& c : grid.copies) {
    if (c.used) used.push_back(c.words.get());
  }

  // The grid's keys in Morton order: super-bricks by the Morton code of their position, inside each
  // the bits in order, each word the union of the copies'. Counted first, then written at their
  // offsets, in parallel.
  std::vector<std::size_t> supers(used.empty() ? 0 : grid.superBricks());
  std::iota(supers.begin(), supers.end(), std::size_t{0});
  const auto superCoords = [&](std::size_t s) {
    return std::array<std::uint32_t, 3>{
        grid.lo[0] + static_cast<std::uint32_t>(s % grid.n[0]),
        grid.lo[1] + static_cast<std::uint32_t>((s / grid.n[0]) % grid.n[1]),
        grid.lo[2] +
            static_cast<std::uint32_t>(s / (static_cast<std::size_t>(grid.n[0]) * grid.n[1]))};
  };
  std::sort(supers.begin(), supers.end(), [&](std::size_t a, std::size_t b) {
    const auto ca = superCoords(a), cb = superCoords(b);
    return mortonOf(ca[0], ca[1], ca[2]) < mortonOf(cb[0], cb[1], cb[2]);
  });
  // Word j of plane `plane` (0 free, 1 occupied) of super-brick s, over all copies.
  const auto word = [&](std::size_t s, std::size_t plane, std::size_t j) {
    const std::size_t at = (s * 2 + plane) * kSuperWords + j;
    std::uint64_t w = 0;
    for (const std::uint64_t* c : used) w |= c[at];
    return w;
  };
  std::vector<std::size_t> offsets(supers.size() + 1, 0);
  forChunks(supers.size(), threaded, [&](std::size_t i) {
    std::size_t count = 0;
    for (std::size_t j = 0; j < kSuperWords; ++j) {
      count +=
          static_cast<std::size_t>(std::popcount(word(supers[i], 0, j) | word(supers[i], 1, j)));
    }
    offsets[i + 1] = count;
  });
  std::partial_sum(offsets.begin(), offsets.end(), offsets.begin());
  std::vector<KeyUpdate> gridded(offsets.back());
  forChunks(supers.size(), threaded, [&](std::size_t i) {
    const auto sc = superCoords(supers[i]);
    const std::uint64_t base =
        mortonOf(sc[0] << kSuperBits, sc[1] << kSuperBits, sc[2] << kSuperBits);
    KeyUpdate* out = gridded.data() + offsets[i];
    for (std::size_t j = 0; j < kSuperWords; ++j) {
      const std::uint64_t occupied = word(supers[i], 1, j);
      for (std::uint64_t bits = word(supers[i], 0, j) | occupied; bits != 0; bits &= bits - 1) {
        const int b = std::countr_zero(bits);
        out->key = keyOfMorton(base | (j << 6) | static_cast<std::uint64_t>(b));
        out->occupied = ((occupied >> b) & 1U) != 0;
        ++out;
      }
    }
  });
  if (listed.empty()) return gridded;

  // Keys outside the grid (all of them without one): merged in Morton order with the grid's. The
  // two never share a key.
  std::vector<KeyUpdate> out;
  out.reserve(gridded.size() + listed.size());
  std::size_t g = 0;
  for (const std::uint64_t code : listed) {
    const std::uint64_t m = code >> 1;
    while (g < gridded.size()) {
      const octomap::OcTreeKey& k = gridded[g].key;
      if (mortonOf(k[0], k[1], k[2]) > m) break;
      out.push_back(gridded[g++]);
    }
    out.push_back(KeyUpdate{keyOfMorton(m), (code & 1U) != 0});
  }
  out.insert(out.end(), gridded.begin() + static_cast<std::ptrdiff_t>(g), gridded.end());
  return out;
}

namespace {

// OctoMap keeps the root, the node count, its change flag, the changed keys and the occupancy
// parameters protected. A pointer to member formed through a derived class reaches them on any OcTree;
// the derived class is never made.
struct TreeAccess : octomap::OcTree {
  static octomap::OcTreeNode*& rootOf(octomap::OcTree& t) { return t.*(&TreeAccess::root); }
  static std::size_t& sizeOf(octomap::OcTree& t) { return t.*(&TreeAccess::tree_size); }
  static bool& sizeChangedOf(octomap::OcTree& t) { return t.*(&TreeAccess::size_changed); }
  static octomap::KeyBoolMap& changedKeysOf(octomap::OcTree& t) { return t.*(&TreeAccess::changed_keys); }
  // The log-odds parameters, bit for bit (the probability setters round through logodds()).
  static void copyParameters(const octomap::OcTree& from, octomap::OcTree& to) {
    to.*(&TreeAccess::clamping_thres_min) = from.*(&TreeAccess::clamping_thres_min);
    to.*(&TreeAccess::clamping_thres_max) = from.*(&TreeAccess::clamping_thres_max);
    to.*(&TreeAccess::prob_hit_log) = from.*(&TreeAccess::prob_hit_log);
    to.*(&TreeAccess::prob_miss_log) = from.*(&TreeAccess::prob_miss_log);
    to.*(&TreeAccess::occ_prob_thres_log) = from.*(&TreeAccess::occ_prob_thres_log);
  }
};

// The walk below splits into independent subtrees at this depth (nodes of 32^3 voxels), which run in
// parallel when there are enough updates to pay for the pool.
constexpr unsigned kSplitDepth = 11;
constexpr std::size_t kParallelApplyFrom = 8192;

// What updateNode does to the change set for one key, recorded by a subtree walked in parallel and
// replayed afterwards in the updates' order (each key once, so what the key finds in the set is the
// same whenever its step runs; replayed in order, the set is the one the serial walk builds).
struct ChangeStep {
  octomap::OcTreeKey key;
  bool created;  // a new leaf: insert (key, true); else its occupancy flipped
};

// updateNode(key, occupied, false) for every update of a Morton-ordered list, in one depth-first walk:
// each node on the updates' paths is visited once, and pruned or re-summarised once, after the last
// update below it, where OctoMap's updateNode does both on the whole path of every update. The tree
// is the one the updates give one by one (see the file comment); so is the early return at the
// clamping bounds, decided as OctoMap's search decides it: on the leaf the key falls in before the
// call, whose value no other update of the list changes (an expanded node copies it).
//
// In parallel, the walk above kSplitDepth runs on the calling thread and the subtrees below it are
// tasks. OctoMap's node operations count nodes in the tree object they are called on, so a task calls
// them on a scratch OcTree of the same parameters (its node count, a difference, is added to the
// tree's afterwards) and records its change-set steps; the nodes above are pruned or re-summarised
// once the tasks are done, children before parents, as the serial walk does.
class MortonApplier {
 public:
  MortonApplier(octomap::OcTree& tree, std::span<const KeyUpdate> updates)
      : tree_(tree),
        u_(updates),
        depth_(tree.getTreeDepth()),
        hit_(tree.getProbHitLog()),
        miss_(tree.getProbMissLog()),
        min_(tree.getClampingThresMinLog()),
        max_(tree.getClampingThresMaxLog()),
        detect_(tree.isChangeDetectionEnabled()) {}

  void run(bool threaded) {
    if (u_.empty()) return;
    octomap::OcTreeNode*& root = TreeAccess::rootOf(tree_);
    bool created = false;
    if (root == nullptr) {  // as updateNode makes it
      root = new octomap::OcTreeNode();
      ++TreeAccess::sizeOf(tree_);
      created = true;
    }
    // A subclass may override the node operations; the scratch trees would not.
    const bool parallel = threaded && u_.size() >= kParallelApplyFrom && depth_ > kSplitDepth &&
                          typeid(tree_) == typeid(octomap::OcTree);
    Walk serial{tree_, nullptr};
    if (!parallel) {
      (void)apply(serial, root, created, 0, 0, u_.size());
      return;
    }
    plan(root, created, 0, 0, u_.size(), kNoFrame);
    runTasks();
    finish();
  }

 private:
  static constexpr std::uint32_t kNoFrame = 0xFFFFFFFFu;

  // Where a walk's node operations and change-set steps go: the tree itself (steps null), or a task's
  // scratch tree and step list.
  struct Walk {
    octomap::OcTree& ops;
    std::vector<ChangeStep>* steps;
  };

  // A node of the walk above kSplitDepth (task false), or a subtree below it to walk as a task.
  struct Frame {
    Frame(octomap::OcTreeNode* n, std::uint32_t up, bool is_task, bool created, std::size_t first, std::size_t last)
        : node(n), parent(up), task(is_task), just_created(created), b(first), e(last) {}
    octomap::OcTreeNode* node;
    std::uint32_t parent;
    bool task;
    bool just_created;
    std::size_t b, e;
    bool applied = false;
    std::vector<ChangeStep> steps;
  };

  [[nodiscard]] float logOdds(const KeyUpdate& k) const { return k.occupied ? hit_ : miss_; }
  // updateNode's early return for a key whose leaf has log-odds v.
  [[nodiscard]] bool skips(float v, const KeyUpdate& k) const {
    const float lu = logOdds(k);
    return (lu >= 0 && v >= max_) || (lu <= 0 && v <= min_);
  }

  // A leaf above the last level, where search stops for keys [b, e): true when one of them would not
  // return early, so the leaf is expanded.
  [[nodiscard]] bool anyApplies(const octomap::OcTreeNode* node, std::size_t b, std::size_t e) const {
    const float v = node->getLogOdds();
    for (std::size_t i = b; i < e; ++i)
      if (!skips(v, u_[i])) return true;
    return false;
  }

  // Calls f(pos, i, j) for each run [i, j) of updates in [b, e) below child `pos` of a node at `depth`.
  template <class F>
  void forChildren(unsigned depth, std::size_t b, std::size_t e, const F& f) const {
    const int level = static_cast<int>(depth_ - 1 - depth);
    for (std::size_t i = b; i < e;) {
      const unsigned pos = octomap::computeChildIdx(u_[i].key, level);
      std::size_t j = i + 1;
      while (j < e && octomap::computeChildIdx(u_[j].key, level) == pos) ++j;
      f(pos, i, j);
      i = j;
    }
  }

  // Before the children of a node on the paths of keys [b, e) are walked: a leaf above the last level
  // (where search stops for these keys) is expanded when one of them applies. False when none does;
  // then nothing is touched.
  bool open(octomap::OcTree& ops, octomap::OcTreeNode* node, bool just_created, std::size_t b, std::size_t e) const {
    if (just_created || ops.nodeHasChildren(node)) return true;
    if (!anyApplies(node, b, e)) return false;
    ops.expandNode(node);
    return true;
  }

  // Child `pos` of a node, made when missing (*created true then).
  static octomap::OcTreeNode* child(octomap::OcTree& ops, octomap::OcTreeNode* node, unsigned pos, bool* created) {
    *created = !ops.nodeChildExists(node, pos);
    if (*created) ops.createNodeChild(node, pos);
    return ops.getNodeChild(node, pos);
  }

  // Applies updates [b, e), whose keys share the path to `node` at `depth`; false when all of them
  // returned early (then OctoMap touches nothing on their paths).
  bool apply(Walk& w, octomap::OcTreeNode* node, bool just_created, unsigned depth, std::size_t b, std::size_t e) {
    if (depth == depth_) return applyLeaf(w, node, just_created, u_[b]);
    if (!open(w.ops, node, just_created, b, e)) return false;
    bool applied = false;
    forChildren(depth, b, e, [&](unsigned pos, std::size_t i, std::size_t j) {
      bool created = false;
      octomap::OcTreeNode* c = child(w.ops, node, pos, &created);
      applied = apply(w, c, created, depth + 1, i, j) || applied;
    });
    if (applied && !w.ops.pruneNode(node)) node->updateOccupancyChildren();
    return applied;
  }

  bool applyLeaf(Walk& w, octomap::OcTreeNode* node, bool just_created, const KeyUpdate& k) {
    if (!just_created && skips(node->getLogOdds(), k)) return false;
    if (!detect_) {
      w.ops.updateNodeLogOdds(node, logOdds(k));
      return true;
    }
    const bool before = w.ops.isNodeOccupied(node);
    w.ops.updateNodeLogOdds(node, logOdds(k));
    if (just_created || before != w.ops.isNodeOccupied(node)) {
      if (w.steps != nullptr) {
        w.steps->push_back({k.key, just_created});
      } else {
        step(k.key, just_created);
      }
    }
    return true;
  }

  // updateNode's change-set step for a key.
  void step(const octomap::OcTreeKey& key, bool created) {
    octomap::KeyBoolMap& changed = TreeAccess::changedKeysOf(tree_);
    if (created) {
      changed.insert({key, true});
      return;
    }
    auto it = changed.find(key);
    if (it == changed.end()) {
      changed.insert({key, false});
    } else if (!it->second) {
      changed.erase(it);
    }
  }

  // The walk above kSplitDepth, on the tree itself: nodes expanded and children made as apply() does,
  // each node a frame after its parent's, the subtrees at kSplitDepth task frames.
  void plan(octomap::OcTreeNode* node, bool just_created, unsigned depth, std::size_t b, std::size_t e,
            std::uint32_t parent) {
    if (depth == kSplitDepth) {
      frames_.emplace_back(node, parent, true, just_created, b, e);
      return;
    }
    if (!open(tree_, node, just_created, b, e)) return;
    const auto self = static_cast<std::uint32_t>(frames_.size());
    frames_.emplace_back(node, parent, false, just_created, b, e);
    forChildren(depth, b, e, [&](unsigned pos, std::size_t i, std::size_t j) {
      bool created = false;
      octomap::OcTreeNode* c = child(tree_, node, pos, &created);
      plan(c, created, depth + 1, i, j, self);
    });
  }

  // The task frames in parallel, each thread with its scratch tree (made on its first task).
  void runTasks() {
    std::vector<std::uint32_t> tasks;
    for (std::uint32_t f = 0; f < frames_.size(); ++f)
      if (frames_[f].task) tasks.push_back(f);
    const auto threads = static_cast<std::size_t>(std::max(1, tbb::this_task_arena::max_concurrency()));
    std::vector<std::unique_ptr<octomap::OcTree>> scratch(threads);
    // The scratch trees count the nodes their tasks make and delete, modulo 2^64: the sum of their
    // counts' changes is the tree's.
    std::atomic<std::size_t> grown{0};
    std::atomic<bool> size_changed{false};
    const auto scratchTree = [&] {
      auto t = std::make_unique<octomap::OcTree>(tree_.getResolution());
      TreeAccess::copyParameters(tree_, *t);
      return t;
    };
    parallelFor(tbb::blocked_range<std::size_t>(0, tasks.size(), 1), [&](const tbb::blocked_range<std::size_t>& r) {
      const int index = tbb::this_task_arena::current_thread_index();
      std::unique_ptr<octomap::OcTree> own;  // for a thread outside the arena's index range
      octomap::OcTree* ops = nullptr;
      if (index >= 0 && static_cast<std::size_t>(index) < threads) {
        std::unique_ptr<octomap::OcTree>& mine = scratch[static_cast<std::size_t>(index)];
        if (!mine) mine = scratchTree();
        ops = mine.get();
      } else {
        own = scratchTree();
        ops = own.get();
      }
      const std::size_t before = TreeAccess::sizeOf(*ops);
      for (std::size_t k = r.begin(); k != r.end(); ++k) {
        Frame& f = frames_[tasks[k]];
        Walk w{*ops, &f.steps};
        f.applied = apply(w, f.node, f.just_created, kSplitDepth, f.b, f.e);
      }
      grown.fetch_add(TreeAccess::sizeOf(*ops) - before, std::memory_order_relaxed);
      if (TreeAccess::sizeChangedOf(*ops)) size_changed.store(true, std::memory_order_relaxed);
    });
    TreeAccess::sizeOf(tree_) += grown.load();
    if (size_changed.load()) TreeAccess::sizeChangedOf(tree_) = true;
    // Their roots are empty: destroying them touches none of the tree's nodes.
  }

  // The change-set steps in the updates' order, then the nodes above the split, children first.
  void finish() {
    for (const Frame& f : frames_)
      for (const ChangeStep& c : f.steps) step(c.key, c.created);
    for (std::size_t k = frames_.size(); k-- > 0;) {
      Frame& f = frames_[k];
      if (!f.task && f.applied && !tree_.pruneNode(f.node)) f.node->updateOccupancyChildren();
      if (f.applied && f.parent != kNoFrame) frames_[f.parent].applied = true;
    }
  }

  octomap::OcTree& tree_;
  std::span<const KeyUpdate> u_;
  unsigned depth_;
  float hit_, miss_, min_, max_;
  bool detect_;
  std::vector<Frame> frames_;
};

}  // namespace

void applyScanUpdates(octomap::OcTree& tree, std::span<const KeyUpdate> updates) {
  for (const KeyUpdate& u : updates) tree.updateNode(u.key, u.occupied, false);
}

void applyMortonUpdates(octomap::OcTree& tree, std::span<const KeyUpdate> updates, bool threaded) {
  MortonApplier(tree, updates).run(threaded);
}

void insertPointCloud(octomap::OcTree& tree, const octomap::Pointcloud& cloud,
                      const octomap::point3d& origin, double max_range, bool threaded) {
  if (tree.bbxSet()) {
    checkArguments(tree.getResolution(), cloud, origin, max_range);
    tree.insertPointCloud(cloud, origin, max_range, false, false);
    return;
  }
  const std::vector<KeyUpdate> updates =
      computeScanUpdates(tree.getResolution(), cloud, origin, max_range, threaded);
  applyMortonUpdates(tree, updates, threaded);
}

}  // namespace surfront
