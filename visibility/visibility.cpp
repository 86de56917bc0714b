#include <surfront/visibility/visibility.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstring>
#include <span>
#include <utility>

#include <tbb/blocked_range.h>

#include <surfront/core/parallel.h>
#include <surfront/core/timing.h>
#include <surfront/map/voxel_traversal.h>

namespace surfront {
namespace {

const char* errorName(RTCError code) {
  switch (code) {
    case RTC_ERROR_NONE: return "no error";
    case RTC_ERROR_UNKNOWN: return "unknown error";
    case RTC_ERROR_INVALID_ARGUMENT: return "invalid argument";
    case RTC_ERROR_INVALID_OPERATION: return "invalid operation";
    case RTC_ERROR_OUT_OF_MEMORY: return "out of memory";
    case RTC_ERROR_UNSUPPORTED_CPU: return "unsupported CPU";
    case RTC_ERROR_CANCELLED: return "cancelled";
  }
  return "unrecognised error";
}

void onEmbreeError(void* user, RTCError code, const char* message) {
  auto* state = static_cast<EmbreeDevice::ErrorState*>(user);
  std::lock_guard lock(state->mutex);
  if (state->code != RTC_ERROR_NONE) return;  // keep the first: later ones are usually its echoes
  state->code = code;
  state->message = message != nullptr ? message : "";
}

std::uint64_t packChunkKey(const Index3& chunk) { return packBlockIndex(chunk); }

Index3 chunkOfBlock(const Index3& block) {
  constexpr int b = Visibility::kChunkBlockBits;
  return Index3(block.x() >> b, block.y() >> b, block.z() >> b);
}

constexpr int kChunkMask = (1 << Visibility::kChunkVoxelBits) - 1;

// A quad of the scene (Chunk::prims): a rectangle of exposed faces of one chunk on one face plane.
// Packed as face (3 bits) | plane (5) | u0 (5) | w0 (5) | u extent - 1 (5) | w extent - 1 (5): the
// plane is the voxels' chunk-local coordinate on the face's axis, (u, w) the in-plane axes, (y, z),
// (z, x) and (x, y) for faces on x, y and z, and the rectangle covers voxels [u0, u0 + extent) x
// [w0, w0 + extent) of the plane. A single face has extents 1.
struct FaceRect {
  int face = 0;
  int plane = 0;
  int u0 = 0;
  int w0 = 0;
  int nu = 1;
  int nw = 1;

  [[nodiscard]] int axis() const { return face >> 1; }
  [[nodiscard]] int uAxis() const { return (axis() + 1) % 3; }
  [[nodiscard]] int wAxis() const { return (axis() + 2) % 3; }

  [[nodiscard]] std::uint32_t pack() const {
    constexpr int s = Visibility::kChunkVoxelBits;
    return static_cast<std::uint32_t>(face) | static_cast<std::uint32_t>(plane) << 3 |
           static_cast<std::uint32_t>(u0) << (3 + s) |
           static_cast<std::uint32_t>(w0) << (3 + 2 * s) |
           static_cast<std::uint32_t>(nu - 1) << (3 + 3 * s) |
           static_cast<std::uint32_t>(nw - 1) << (3 + 4 * s);
  }
  [[nodiscard]] static FaceRect unpack(std::uint32_t p) {
    constexpr int s = Visibility::kChunkVoxelBits;
    auto field = [p](int shift) { return static_cast<int>((p >> shift) & kChunkMask); };
    return FaceRect{static_cast<int>(p & 7), field(3), field(3 + s), field(3 + 2 * s),
                    field(3 + 3 * s) + 1, field(3 + 4 * s) + 1};
  }
};

// Exact squared distance from p to the rectangle r of the chunk with voxel origin `base`.
float rectDistanceSq(const Eigen::Vector3f& p, const Index3& base, const FaceRect& r, double res) {
  int lo_cell[3];
  int hi_cell[3];
  lo_cell[r.axis()] = hi_cell[r.axis()] = r.plane + (r.face & 1);
  lo_cell[r.uAxis()] = r.u0;
  hi_cell[r.uAxis()] = r.u0 + r.nu;
  lo_cell[r.wAxis()] = r.w0;
  hi_cell[r.wAxis()] = r.w0 + r.nw;
  float d2 = 0.0f;
  for (int a = 0; a < 3; ++a) {
    // The same rounding as the quad's vertices.
    const float lo = static_cast<float>(static_cast<double>(base[a] + lo_cell[a]) * res);
    const float hi = static_cast<float>(static_cast<double>(base[a] + hi_cell[a]) * res);
    const float e = p[a] < lo ? lo - p[a] : (p[a] > hi ? p[a] - hi : 0.0f);
    d2 += e * e;
  }
  return d2;
}

constexpr int kChunkSide = 1 << Visibility::kChunkVoxelBits;

// The rectangles of a chunk's exposed faces without merging (appendBlockFaces' codes, chunk-local
// voxel << 3 | face): one per face, in the faces' order, appended to `rects` packed.
void appendFaceRects(std::span<const std::uint32_t> faces, std::vector<std::uint32_t>* rects) {
  constexpr int s = Visibility::kChunkVoxelBits;
  for (const std::uint32_t code : faces) {
    const std::uint32_t local = code >> 3;
    const int c[3] = {static_cast<int>(local & kChunkMask), static_cast<int>((local >> s) & kChunkMask),
                      static_cast<int>((local >> (2 * s)) & kChunkMask)};
    FaceRect r;
    r.face = static_cast<int>(code & 7);
    r.plane = c[r.axis()];
    r.u0 = c[r.uAxis()];
    r.w0 = c[r.wAxis()];
    rects->push_back(r.pack());
  }
}

// A chunk's exposed faces as bitmaps, one per face and plane coordinate: rows w, bits u (the in-plane
// axes of FaceRect). Planes are cleared when first used: most chunks touch few of their 192.
class FacePlanes {
 public:
  using Plane = std::array<std::uint32_t, kChunkSide>;

  Plane& plane(int face, int coordinate) {
    Plane& p = planes_[static_cast<std::size_t>(face * kChunkSide + coordinate)];
    const std::uint32_t bit = std::uint32_t{1} << coordinate;
    if ((used_[static_cast<std::size_t>(face)] & bit) == 0) {
      p.fill(0);
      used_[static_cast<std::size_t>(face)] |= bit;
    }
    return p;
  }

  // Covers each plane greedily, appending the rectangles to `rects` packed: the lowest row's first
  // run of faces, grown over the following rows while they hold the whole run. Deterministic: the
  // result depends on the set of faces only. Empties the planes.
  void cover(std::vector<std::uint32_t>* rects) {
    for (int f = 0; f < 6; ++f) {
      for (std::uint32_t m = used_[static_cast<std::size_t>(f)]; m != 0; m &= m - 1) {
        const int plane = std::countr_zero(m);
        Plane& rows = planes_[static_cast<std::size_t>(f * kChunkSide + plane)];
        for (int w = 0; w < kChunkSide; ++w) {
          while (rows[static_cast<std::size_t>(w)] != 0) {
            const std::uint32_t row = rows[static_cast<std::size_t>(w)];
            const int u0 = std::countr_zero(row);
            const int nu = std::countr_one(row >> u0);
            const std::uint32_t run =
                static_cast<std::uint32_t>(((std::uint64_t{1} << nu) - 1) << u0);
            int w1 = w + 1;
            while (w1 < kChunkSide && (rows[static_cast<std::size_t>(w1)] & run) == run) {
              rows[static_cast<std::size_t>(w1)] &= ~run;
              ++w1;
            }
            rows[static_cast<std::size_t>(w)] &= ~run;
            rects->push_back(FaceRect{f, plane, u0, w, nu, w1 - w}.pack());
          }
        }
      }
      used_[static_cast<std::size_t>(f)] = 0;
    }
  }

 private:
  std::array<std::uint32_t, 6> used_{};
  std::array<Plane, 6 * kChunkSide> planes_;
};

RTCRay makeRay(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float tfar) {
  RTCRay ray;
  ray.org_x = o.x();
  ray.org_y = o.y();
  ray.org_z = o.z();
  ray.dir_x = d.x();
  ray.dir_y = d.y();
  ray.dir_z = d.z();
  ray.tnear = 0.0f;
  ray.tfar = tfar;
  ray.time = 0.0f;
  ray.mask = 0xFFFFFFFFu;
  ray.id = 0;
  ray.flags = 0;
  return ray;
}

}  // namespace

// --- EmbreeDevice ----------------------------------------------------------------------------------

EmbreeDevice::EmbreeDevice(const std::string& config) : errors_(std::make_unique<ErrorState>()) {
  device_ = rtcNewDevice(config.empty() ? nullptr : config.c_str());
  if (device_ == nullptr) {
    throw EmbreeError(std::string("cannot create the Embree device (config '") + config +
                      "'): " + errorName(rtcGetDeviceError(nullptr)));
  }
  rtcSetDeviceErrorFunction(device_, onEmbreeError, errors_.get());
}

EmbreeDevice::~EmbreeDevice() {
  if (device_ != nullptr) rtcReleaseDevice(device_);
}

EmbreeDevice::EmbreeDevice(EmbreeDevice&& other) noexcept
    : device_(std::exchange(other.device_, nullptr)), errors_(std::move(other.errors_)) {}

EmbreeDevice& EmbreeDevice::operator=(EmbreeDevice&& other) noexcept {
  if (this != &other) {
    if (device_ != nullptr) rtcReleaseDevice(device_);
    device_ = std::exchange(other.device_, nullptr);
    errors_ = std::move(other.errors_);
  }
  return *this;
}

void EmbreeDevice::check(const char* what) const {
  if (!errors_) return;
  std::lock_guard lock(errors_->mutex);
  if (errors_->code == RTC_ERROR_NONE) return;
  const std::string msg = std::string("Embree error in ") + what + ": " +
                          errorName(errors_->code) +
                          (errors_->message.empty() ? "" : " (" + errors_->message + ")");
  errors_->code = RTC_ERROR_NONE;
  errors_->message.clear();
  throw EmbreeError(msg);
}

// --- EmbreeScene -----------------------------------------------------------------------------------

EmbreeScene::EmbreeScene(const EmbreeDevice& device, RTCSceneFlags flags, RTCBuildQuality quality)
    : device_(&device) {
  scene_ = rtcNewScene(device.get());
  device.check("rtcNewScene");
  if (scene_ == nullptr) throw EmbreeError("rtcNewScene returned no scene");
  rtcSetSceneFlags(scene_, flags);
  rtcSetSceneBuildQuality(scene_, quality);
  device.check("rtcSetSceneFlags");
}

EmbreeScene::~EmbreeScene() {
  if (scene_ != nullptr) rtcReleaseScene(scene_);
}

EmbreeScene::EmbreeScene(EmbreeScene&& other) noexcept
    : device_(other.device_), scene_(std::exchange(other.scene_, nullptr)) {}

EmbreeScene& EmbreeScene::operator=(EmbreeScene&& other) noexcept {
  if (this != &other) {
    if (scene_ != nullptr) rtcReleaseScene(scene_);
    device_ = other.device_;
    scene_ = std::exchange(other.scene_, nullptr);
  }
  return *this;
}

void EmbreeScene::commit() {
  rtcCommitScene(scene_);
  device_->check("rtcCommitScene");
}

// --- Visibility: building ---------------------------------------------------------------------------

namespace {

RTCSceneFlags sceneFlags(const VisibilityOptions& o, bool two_level) {
  // DYNAMIC: chunks are rebuilt one by one between commits, and Embree then keeps one BVH per
  // geometry under a top-level BVH instead of one flat BVH it would rebuild whole.
  int f = two_level ? RTC_SCENE_FLAG_DYNAMIC : RTC_SCENE_FLAG_NONE;
  if (o.robust) f |= RTC_SCENE_FLAG_ROBUST;
  return static_cast<RTCSceneFlags>(f);
}

// Slots in BlockNeighborhood::blocks of the six face neighbours, in VoxelFace order.
constexpr std::array<int, 6> kFaceNeighborSlot = {12, 14, 10, 16, 4, 22};
constexpr std::uint64_t kMaskColumnX0 = 0x0101010101010101ULL;  // x = 0 of every row of a mask word
constexpr std::uint64_t kMaskColumnX7 = 0x8080808080808080ULL;

// Per mask word z of the block (the 8 x 8 slice at local z, bit x + 8 y) and face f, its occupied
// voxels whose neighbour across f is not occupied; returns their number. Word-level: the occupancy of
// each voxel's neighbour across face f is the block's words shifted by one voxel, with the edge row or
// slice taken from the neighbour block.
using ExposedFaces = std::array<std::array<std::uint64_t, 6>, kMaskWords>;
// The faces left out of a chunk by VisibilityOptions' cuts, in global voxel indices: per axis a, the
// faces facing -a of the voxels with index a <= minus_upto[a] and those facing +a of the voxels with
// index a >= plus_from[a]; and every face of the z layers outside [lowest, highest]. See
// VisibilityOptions::rays_from_z_m, rays_z_reach_m and ray_origins.
struct FaceCut {
  std::array<int, 3> minus_upto = {INT_MIN, INT_MIN, INT_MIN};
  std::array<int, 3> plus_from = {INT_MAX, INT_MAX, INT_MAX};
  int lowest = INT_MIN;
  int highest = INT_MAX;
};

// A coordinate in voxels as a voxel index, clamped to just outside the key range.
int layer(double v) { return static_cast<int>(std::clamp<double>(v, kMinVoxelIndex - 1, kMaxVoxelIndex + 1)); }

// Narrows `cut` along axis a for ray origins whose coordinate a lies in [lo, hi] (metres): a face
// facing -a enters its voxel only for origins below its plane, one facing +a only for origins above.
// A face on the plane of lo or hi (within a thousandth of a voxel) stays: a ray starting on it may run
// either way.
void narrowCut(int a, double lo, double hi, double res, FaceCut* cut) {
  const double eps = 1e-3 * res;
  cut->minus_upto[a] = std::max(cut->minus_upto[a], layer(std::ceil((lo - eps) / res) - 1.0));  // plane < lo
  cut->plus_from[a] = std::min(cut->plus_from[a], layer(std::floor((hi + eps) / res)));           // plane > hi
}

// The cut of `options` shared by every chunk, at resolution `res`; ParameterError for a bad height or
// reach.
FaceCut faceCut(const VisibilityOptions& options, double res) {
  FaceCut cut;
  if (!options.rays_from_z_m) {
    if (options.rays_z_reach_m != std::numeric_limits<double>::infinity()) {
      throw ParameterError("VisibilityOptions.rays_z_reach_m bounds rays from VisibilityOptions.rays_from_z_m, "
                           "which is not set");
    }
    return cut;
  }
  const double h = *options.rays_from_z_m;
  if (!std::isfinite(h)) throw ParameterError("VisibilityOptions.rays_from_z_m must be finite, got " + std::to_string(h));
  const double reach = options.rays_z_reach_m;
  if (!(reach >= 0.0)) throw ParameterError("VisibilityOptions.rays_z_reach_m must be >= 0, got " + std::to_string(reach));
  narrowCut(2, h, h, res, &cut);
  if (std::isfinite(reach)) {
    const double eps = 1e-3 * res;
    cut.lowest = layer(std::floor((h - reach - eps) / res));
    cut.highest = layer(std::floor((h + reach + eps) / res));
  }
  return cut;
}

// Of the eight columns (x) or rows (y) of a block starting at index `first`, the mask of those whose
// faces a cut keeps: index > minus_upto, or index < plus_from; bit k for k = 0..7.
std::uint32_t keptAbove(int first, int minus_upto) {
  const std::int64_t cut = std::clamp<std::int64_t>(std::int64_t{minus_upto} - first + 1, 0, 8);  // 0..cut-1 go
  return (0xffU << cut) & 0xffU;
}
std::uint32_t keptBelow(int first, int plus_from) {
  const std::int64_t kept = std::clamp<std::int64_t>(std::int64_t{plus_from} - first, 0, 8);  // 0..kept-1 stay
  return (1U << kept) - 1U;
}

std::size_t exposedFaces(const VoxelBlock& block, const BlockNeighborhood& nb, const FaceCut& cut,
                         ExposedFaces* exposed) {
  const auto& w = block.occupied.words;
  std::array<const std::uint64_t*, 6> side{};
  static constexpr std::array<std::uint64_t, kMaskWords> kEmpty{};
  for (int f = 0; f < 6; ++f) {
    const VoxelBlock* b = nb.blocks[static_cast<std::size_t>(kFaceNeighborSlot[f])];
    side[f] = b != nullptr ? b->occupied.words.data() : kEmpty.data();
  }
  // The x and y cuts as masks of a word (bits x of every row; rows y).
  const int bx = block.index.x() * kBlockSide, by = block.index.y() * kBlockSide;
  const auto rowsOf = [](std::uint32_t rows) {
    std::uint64_t m = 0;
    for (int y = 0; y < kBlockSide; ++y)
      if ((rows >> y) & 1U) m |= std::uint64_t{0xff} << (8 * y);
    return m;
  };
  const std::array<std::uint64_t, 4> keep = {
      keptAbove(bx, cut.minus_upto[0]) * kMaskColumnX0, keptBelow(bx, cut.plus_from[0]) * kMaskColumnX0,
      rowsOf(keptAbove(by, cut.minus_upto[1])), rowsOf(keptBelow(by, cut.plus_from[1]))};
  std::size_t total = 0;
  for (int z = 0; z < kMaskWords; ++z) {
    const std::uint64_t o = w[z];
    std::array<std::uint64_t, 6>& e = (*exposed)[z];
    e[0] = o & ~(((o << 1) & ~kMaskColumnX0) | ((side[0][z] >> 7) & kMaskColumnX0)) & keep[0];
    e[1] = o & ~(((o >> 1) & ~kMaskColumnX7) | ((side[1][z] << 7) & kMaskColumnX7)) & keep[1];
    e[2] = o & ~((o << 8) | (side[2][z] >> 56)) & keep[2];
    e[3] = o & ~((o >> 8) | (side[3][z] << 56)) & keep[3];
    const int gz = block.index.z() * kBlockSide + z;
    e[4] = gz <= cut.minus_upto[2] ? 0 : o & ~(z > 0 ? w[z - 1] : side[4][kMaskWords - 1]);
    e[5] = gz >= cut.plus_from[2] ? 0 : o & ~(z < kMaskWords - 1 ? w[z + 1] : side[5][0]);
    if (gz < cut.lowest || gz > cut.highest) e.fill(0);
    for (std::uint64_t x : e) total += static_cast<std::size_t>(std::popcount(x));
  }
  return total;
}

// The 8 x 8 bit matrix of a word (row r = byte r, column c = bit c of it) transposed.
std::uint64_t transpose8x8(std::uint64_t x) {
  std::uint64_t t = (x ^ (x >> 7)) & 0x00AA00AA00AA00AAULL;
  x ^= t ^ (t << 7);
  t = (x ^ (x >> 14)) & 0x0000CCCC0000CCCCULL;
  x ^= t ^ (t << 14);
  t = (x ^ (x >> 28)) & 0x00000000F0F0F0F0ULL;
  x ^= t ^ (t << 28);
  return x;
}

// Sets the exposed faces of the block's occupied voxels in the chunk's face planes; returns their
// number. A word's bytes are rows y of bits x: z faces take the bytes as they are (rows y, bits x),
// x faces the word transposed (rows z, bits y from the bytes x), y faces the transpose of the bytes y
// of the eight words (rows x, bits z).
std::size_t setBlockFaces(const VoxelBlock& block, const BlockNeighborhood& nb, const FaceCut& cut,
                          FacePlanes* planes) {
  ExposedFaces e;
  const std::size_t total = exposedFaces(block, nb, cut, &e);
  if (total == 0) return 0;
  constexpr int kChunkBlockMask = (1 << Visibility::kChunkBlockBits) - 1;
  const int ox = (block.index.x() & kChunkBlockMask) * kBlockSide;
  const int oy = (block.index.y() & kChunkBlockMask) * kBlockSide;
  const int oz = (block.index.z() & kChunkBlockMask) * kBlockSide;
  const auto byteOf = [](std::uint64_t word, int i) { return static_cast<std::uint32_t>((word >> (8 * i)) & 0xffU); };
  for (int f = 0; f < 6; ++f) {
    const auto fi = static_cast<std::size_t>(f);
    if (f >= 4) {  // z: plane z, rows y, bits x
      for (int z = 0; z < kMaskWords; ++z) {
        if (e[z][fi] == 0) continue;
        FacePlanes::Plane& p = planes->plane(f, oz + z);
        for (int y = 0; y < kBlockSide; ++y) p[static_cast<std::size_t>(oy + y)] |= byteOf(e[z][fi], y) << ox;
      }
    } else if (f < 2) {  // x: plane x, rows z, bits y
      for (int z = 0; z < kMaskWords; ++z) {
        if (e[z][fi] == 0) continue;
        const std::uint64_t t = transpose8x8(e[z][fi]);  // byte x: bits y
        for (int x = 0; x < kBlockSide; ++x) {
          const std::uint32_t bits = byteOf(t, x);
          if (bits != 0) planes->plane(f, ox + x)[static_cast<std::size_t>(oz + z)] |= bits << oy;
        }
      }
    } else {  // y: plane y, rows x, bits z
      for (int y = 0; y < kBlockSide; ++y) {
        std::uint64_t m = 0;  // byte z: bits x
        for (int z = 0; z < kMaskWords; ++z) m |= static_cast<std::uint64_t>(byteOf(e[z][fi], y)) << (8 * z);
        if (m == 0) continue;
        const std::uint64_t t = transpose8x8(m);  // byte x: bits z
        FacePlanes::Plane& p = planes->plane(f, oy + y);
        for (int x = 0; x < kBlockSide; ++x) p[static_cast<std::size_t>(ox + x)] |= byteOf(t, x) << oz;
      }
    }
  }
  return total;
}

// Appends the exposed faces of the block's occupied voxels to `prims`, in the order voxel by voxel
// (increasing local index), faces in VoxelFace order within a voxel.
void appendBlockFaces(const VoxelBlock& block, const BlockNeighborhood& nb, const FaceCut& cut,
                      std::vector<std::uint32_t>* prims) {
  ExposedFaces exposed;
  const std::size_t total = exposedFaces(block, nb, cut, &exposed);
  if (total == 0) return;
  // The block's voxel offset inside its chunk, already shifted into Chunk::prims' layout.
  constexpr int s = Visibility::kChunkVoxelBits;
  constexpr int kChunkBlockMask = (1 << Visibility::kChunkBlockBits) - 1;
  const std::uint32_t base =
      (static_cast<std::uint32_t>(block.index.x() & kChunkBlockMask) << kBlockBits) |
      (static_cast<std::uint32_t>(block.index.y() & kChunkBlockMask) << (kBlockBits + s)) |
      (static_cast<std::uint32_t>(block.index.z() & kChunkBlockMask) << (kBlockBits + 2 * s));
  std::size_t n = prims->size();
  prims->resize(n + total);
  std::uint32_t* out = prims->data();
  for (int z = 0; z < kMaskWords; ++z) {
    const std::array<std::uint64_t, 6>& e = exposed[z];
    const std::uint64_t any = e[0] | e[1] | e[2] | e[3] | e[4] | e[5];
    for (std::uint64_t m = any; m != 0; m &= m - 1) {
      const int bit = std::countr_zero(m);
      const std::uint32_t local =
          base + (static_cast<std::uint32_t>(bit & 7) |
                  (static_cast<std::uint32_t>(bit >> 3) << s) |
                  (static_cast<std::uint32_t>(z) << (2 * s)));
      for (int f = 0; f < 6; ++f) {
        if ((e[static_cast<std::size_t>(f)] >> bit) & 1U) {
          out[n++] = (local << 3) | static_cast<std::uint32_t>(f);
        }
      }
    }
  }
}

}  // namespace

Visibility::Visibility(const VoxelStore& store, const VisibilityOptions& options)
    : Visibility(std::make_shared<const EmbreeDevice>(), store, options) {}

Visibility::Visibility(std::shared_ptr<const EmbreeDevice> device, const VoxelStore& store,
                       const VisibilityOptions& options)
    : resolution_m_(store.resolution()),
      options_(options),
      device_(std::move(device)),
      scene_(*device_, sceneFlags(options, false), options.build_quality) {
  built_version_ = store.version();
  assignNewBlocks(store);
  std::vector<std::uint32_t> all(chunks_.size());
  for (std::uint32_t i = 0; i < all.size(); ++i) all[i] = i;
  rebuild(store, std::move(all), false);
}

Visibility::~Visibility() = default;

void Visibility::assignNewBlocks(const VoxelStore& store) {
  for (std::size_t s = assigned_blocks_; s < store.blockCount(); ++s) {
    const Index3 key = chunkOfBlock(store.block(s).index);
    auto [it, inserted] =
        chunk_of_key_.try_emplace(packChunkKey(key), static_cast<std::uint32_t>(chunks_.size()));
    if (inserted) {
      chunks_.emplace_back();
      chunks_.back().key = key;
    }
    chunks_[it->second].blocks.push_back(s);
  }
  assigned_blocks_ = store.blockCount();
}

void Visibility::update(const VoxelStore& store) {
  if (store.resolution() != resolution_m_) {
    throw ParameterError("Visibility::update: the store's resolution " +
                         std::to_string(store.resolution()) + " m differs from the scene's " +
                         std::to_string(resolution_m_) + " m");
  }
  const std::vector<std::size_t> changed = store.changedSince(built_version_);
  assignNewBlocks(store);
  std::vector<std::uint32_t> dirty;
  auto mark = [&](const Index3& block) {
    auto it = chunk_of_key_.find(packChunkKey(chunkOfBlock(block)));
    if (it != chunk_of_key_.end()) dirty.push_back(it->second);
  };
  for (std::size_t slot : changed) {
    const Index3 b = store.block(slot).index;
    mark(b);
    // A voxel on the block's border covers or uncovers the face of its neighbour across it.
    for (int f = 0; f < 6; ++f) {
      const auto& o = kNeighborOffsets[static_cast<std::size_t>(f)];
      mark(b + Index3(o[0], o[1], o[2]));
    }
  }
  // The first update moves the scene to the two-level layout: every chunk is rebuilt into a fresh
  // scene (see rebuild).
  const bool to_two_level = options_.incremental && !two_level_;
  if (to_two_level) {
    dirty.resize(chunks_.size());
    for (std::uint32_t i = 0; i < dirty.size(); ++i) dirty[i] = i;
  }
  std::sort(dirty.begin(), dirty.end());
  dirty.erase(std::unique(dirty.begin(), dirty.end()), dirty.end());
  rebuild(store, std::move(dirty), to_two_level);
  // Only now: an update that threw leaves the changes to be picked up by the next one.
  built_version_ = store.version();
}

void Visibility::rebuild(const VoxelStore& store, std::vector<std::uint32_t> dirty, bool to_two_level) {
  const auto t0 = std::chrono::steady_clock::now();
  const FaceCut shared_cut = faceCut(options_, resolution_m_);
  // Each dirty chunk's cut, from the options' callbacks, before anything is changed: a callback that
  // throws, or a bad box, leaves the scene as it was. nullopt: the chunk is left out.
  std::vector<std::optional<FaceCut>> cuts(dirty.size(), shared_cut);
  if (options_.include_chunk || options_.ray_origins) {
    for (std::size_t i = 0; i < dirty.size(); ++i) {
      const Index3 lo = chunks_[dirty[i]].key * kChunkSide, hi = lo + Index3::Constant(kChunkSide - 1);
      if (options_.include_chunk && !options_.include_chunk(lo, hi)) {
        cuts[i].reset();
        continue;
      }
      if (!options_.ray_origins) continue;
      const Eigen::AlignedBox3d box = options_.ray_origins(lo, hi);
      if (box.min().hasNaN() || box.max().hasNaN()) {
        throw ParameterError("VisibilityOptions.ray_origins returned a box with a NaN coordinate for the chunk at (" +
                             std::to_string(lo.x()) + ", " + std::to_string(lo.y()) + ", " + std::to_string(lo.z()) +
                             ")");
      }
      if (box.isEmpty()) {
        cuts[i].reset();
        continue;
      }
      for (int a = 0; a < 3; ++a) narrowCut(a, box.min()[a], box.max()[a], resolution_m_, &*cuts[i]);
    }
  }
  if (to_two_level) {
    // A fresh scene rather than new flags on the old one: Embree documents no change of layout
    // after a commit.
    scene_ = EmbreeScene(*device_, sceneFlags(options_, true), options_.build_quality);
    two_level_ = true;
    for (Chunk& c : chunks_) c.attached = false;
  }
  const RTCDevice device = device_->get();
  std::vector<RTCGeometry> geometries(dirty.size(), nullptr);
  std::atomic<bool> failed{false};
  // One task per chunk: its blocks' faces, then its geometry. Chunks are independent, so the
  // result does not depend on the thread count.
  auto chunkJob = [&](std::size_t i) {
    Chunk& chunk = chunks_[dirty[i]];
    chunk.prims.clear();
    chunk.faces = 0;
    chunk.excluded = !cuts[i];
    if (chunk.excluded) return;
    const FaceCut& cut = *cuts[i];
    // Merged, the faces go straight into their planes' bitmaps, which the cover merges into
    // rectangles; unmerged, into a list of codes, one quad each.
    FacePlanes planes;
    std::vector<std::uint32_t> faces;
    for (std::size_t slot : chunk.blocks) {
      const VoxelBlock& block = store.block(slot);
      if (!block.occupied.any()) continue;
      const int block_z = block.index.z() * kBlockSide;
      if (block_z + kBlockSide - 1 < cut.lowest || block_z > cut.highest) continue;  // no face kept
      if (options_.merge_faces) {
        chunk.faces += setBlockFaces(block, store.neighborhood(slot), cut, &planes);
      } else {
        appendBlockFaces(block, store.neighborhood(slot), cut, &faces);
      }
    }
    if (options_.merge_faces) {
      planes.cover(&chunk.prims);
    } else {
      chunk.faces = faces.size();
      appendFaceRects(faces, &chunk.prims);
    }
    if (chunk.prims.empty()) return;
    const std::size_t n = chunk.prims.size();
    RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_QUAD);
    if (g == nullptr) {
      failed = true;
      return;
    }
    geometries[i] = g;
    auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0,
                                                          RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                                          4 * n));
    auto* q = static_cast<std::uint32_t*>(rtcSetNewGeometryBuffer(
        g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT4, 4 * sizeof(std::uint32_t), n));
    if (v == nullptr || q == nullptr) {
      failed = true;
      return;
    }
    // Every corner coordinate of the chunk from one table per axis, each entry computed from the
    // integer corner in double and rounded to float once, so quads sharing an edge share its
    // coordinates bit for bit (watertight under robust traversal).
    std::array<std::array<float, kChunkSide + 1>, 3> coord;
    for (int a = 0; a < 3; ++a) {
      for (int k = 0; k <= kChunkSide; ++k) {
        coord[a][k] = static_cast<float>(
            static_cast<double>(chunk.key[a] * kChunkSide + k) * resolution_m_);
      }
    }
    // Corner k of a rectangle is (u, w) = (u0, w0), (u1, w0), (u1, w1), (u0, w1) on its plane.
    for (std::size_t p = 0; p < n; ++p) {
      const FaceRect r = FaceRect::unpack(chunk.prims[p]);
      const int axis = r.axis();
      const int ua = r.uAxis();
      const int wa = r.wAxis();
      const float plane = coord[axis][r.plane + (r.face & 1)];
      const float u[2] = {coord[ua][r.u0], coord[ua][r.u0 + r.nu]};
      const float w[2] = {coord[wa][r.w0], coord[wa][r.w0 + r.nw]};
      float* out = v + 12 * p;
      constexpr int kCornerU[4] = {0, 1, 1, 0};
      constexpr int kCornerW[4] = {0, 0, 1, 1};
      for (int k = 0; k < 4; ++k) {
        out[3 * k + axis] = plane;
        out[3 * k + ua] = u[kCornerU[k]];
        out[3 * k + wa] = w[kCornerW[k]];
      }
      const auto base = static_cast<std::uint32_t>(4 * p);
      std::uint32_t* qp = q + 4 * p;
      qp[0] = base;
      qp[1] = base + 1;
      qp[2] = base + 2;
      qp[3] = base + 3;
    }
    rtcSetGeometryBuildQuality(g, options_.build_quality);
    rtcCommitGeometry(g);
  };
  if (options_.threaded) {
    parallelFor(tbb::blocked_range<std::size_t>(0, dirty.size(), 1),
                [&](const tbb::blocked_range<std::size_t>& r) {
                  for (std::size_t i = r.begin(); i != r.end(); ++i) chunkJob(i);
                });
  } else {
    for (std::size_t i = 0; i < dirty.size(); ++i) chunkJob(i);
  }
  const auto t1 = std::chrono::steady_clock::now();

  // Serial: swap the geometries in the scene under the chunk's id.
  for (std::size_t i = 0; i < dirty.size(); ++i) {
    Chunk& chunk = chunks_[dirty[i]];
    if (chunk.attached) {
      rtcDetachGeometry(scene_.get(), dirty[i]);
      chunk.attached = false;
    }
    if (geometries[i] != nullptr) {
      rtcAttachGeometryByID(scene_.get(), geometries[i], dirty[i]);
      rtcReleaseGeometry(geometries[i]);  // the scene holds it now
      chunk.attached = true;
    }
  }
  device_->check("building the visibility scene");
  if (failed) throw EmbreeError("building the visibility scene: Embree returned no geometry");
  scene_.commit();

  stats_.rebuilt_chunks = dirty.size();
  stats_.chunks = chunks_.size();
  stats_.faces = 0;
  stats_.quads = 0;
  stats_.excluded_chunks = 0;
  for (const Chunk& c : chunks_) {
    stats_.faces += c.faces;
    stats_.quads += c.prims.size();
    stats_.excluded_chunks += c.excluded ? 1 : 0;
  }
  const auto t2 = std::chrono::steady_clock::now();
  stats_.faces_ms = msBetween(t0, t1);
  stats_.build_ms = msBetween(t0, t2);
}

// --- Visibility: queries ----------------------------------------------------------------------------

SurfaceHit Visibility::decodeHit(unsigned geom_id, unsigned prim_id,
                                 const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
                                 float t) const {
  const Chunk& chunk = chunks_[geom_id];
  const FaceRect r = FaceRect::unpack(chunk.prims[prim_id]);
  const Index3 base = chunk.key * kChunkSide;
  SurfaceHit h;
  h.distance = t;
  h.face = static_cast<VoxelFace>(r.face);
  h.voxel[r.axis()] = base[r.axis()] + r.plane;
  // The voxel of the rectangle under the hit point. Clamped to the rectangle: a hit on its border
  // may round to the voxel beside it, which need not be occupied.
  auto under = [&](int a, int lo, int n) {
    const double x = static_cast<double>(origin[a]) +
                     static_cast<double>(t) * static_cast<double>(direction[a]);
    const double cell = std::floor(x / resolution_m_) - base[a];
    return base[a] + static_cast<int>(std::clamp<double>(cell, lo, lo + n - 1));
  };
  h.voxel[r.uAxis()] = under(r.uAxis(), r.u0, r.nu);
  h.voxel[r.wAxis()] = under(r.wAxis(), r.w0, r.nw);
  return h;
}

bool Visibility::occluded(const Eigen::Vector3f& a, const Eigen::Vector3f& b) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay ray = makeRay(a, b - a, 1.0f);
  rtcOccluded1(scene_.get(), &context, &ray);
  return ray.tfar < 0.0f;  // Embree sets tfar to -inf on an occlusion
}

std::vector<std::uint8_t> Visibility::occluded(std::span<const LineSegment> segments) const {
  std::vector<std::uint8_t> out(segments.size(), 0);
  parallelFor(tbb::blocked_range<std::size_t>(0, segments.size(), 256),
              [&](const tbb::blocked_range<std::size_t>& r) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                  out[i] = occluded(segments[i].a, segments[i].b) ? 1 : 0;
                }
              });
  return out;
}

std::optional<SurfaceHit> Visibility::firstHit(const Eigen::Vector3f& origin,
                                               const Eigen::Vector3f& direction,
                                               float max_distance, float min_distance) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh;
  rh.ray = makeRay(origin, direction, max_distance);
  rh.ray.tnear = min_distance;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.primID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene_.get(), &context, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return std::nullopt;
  return decodeHit(rh.hit.geomID, rh.hit.primID, origin, direction, rh.ray.tfar);
}

namespace {

struct NearestQuery {
  const Visibility* self;
  Eigen::Vector3f p;
  double res;
  float best_sq;  // starts at the squared search radius
  bool found = false;
};

}  // namespace

bool Visibility::nearestCallback(RTCPointQueryFunctionArguments* args) {
  auto* q = static_cast<NearestQuery*>(args->userPtr);
  const Chunk& chunk = q->self->chunks_[args->geomID];
  const float d2 = rectDistanceSq(q->p, chunk.key * kChunkSide,
                                  FaceRect::unpack(chunk.prims[args->primID]), q->res);
  if (!(d2 <= q->best_sq)) return false;
  q->best_sq = d2;
  q->found = true;
  const float d = std::sqrt(d2);
  if (!(d < args->query->radius)) return false;
  args->query->radius = d;
  return true;
}

float Visibility::nearestSurfaceDistance(const Eigen::Vector3f& p, float max_radius_m) const {
  RTCPointQuery query;
  query.x = p.x();
  query.y = p.y();
  query.z = p.z();
  query.radius = max_radius_m;
  query.time = 0.0f;
  RTCPointQueryContext context;
  rtcInitPointQueryContext(&context);
  const float inf = std::numeric_limits<float>::infinity();
  NearestQuery data{this, p, resolution_m_,
                    max_radius_m == inf ? inf : max_radius_m * max_radius_m, false};
  rtcPointQuery(scene_.get(), &query, &context, nearestCallback, &data);
  if (!data.found) return inf;
  return std::sqrt(data.best_sq);
}

bool Visibility::visible(const Eigen::Vector3f& point, const Index3& target) const {
  const double r = resolution_m_;
  const Eigen::Vector3f lo = (target.cast<double>() * r).cast<float>();
  const Eigen::Vector3f hi = ((target.cast<double>().array() + 1.0) * r).matrix().cast<float>();
  const Eigen::Vector3f centre = ((target.cast<double>().array() + 0.5) * r).matrix().cast<float>();
  if ((point.array() >= lo.array()).all() && (point.array() <= hi.array()).all()) return true;
  const Eigen::Vector3f d = centre - point;
  // Slab entry into the target's box: the largest of the per-axis entry parameters.
  float t_enter = 0.0f;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0f) continue;
    const float t0 = (lo[a] - point[a]) / d[a];
    const float t1 = (hi[a] - point[a]) / d[a];
    t_enter = std::max(t_enter, std::min(t0, t1));
  }
  // Stop a hair before the boundary so the target's entry face (and coplanar neighbours' edges
  // touching it) cannot count; 1e-3 voxel is far above float error at map scales.
  const float len = d.norm();
  const float t_end = t_enter - static_cast<float>(1e-3 * r) / len;
  if (t_end <= 0.0f) return true;
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay ray = makeRay(point, d, t_end);
  rtcOccluded1(scene_.get(), &context, &ray);
  return !(ray.tfar < 0.0f);
}

std::vector<std::uint8_t> Visibility::visible(std::span<const Eigen::Vector3f> points,
                                              std::span<const Index3> targets) const {
  if (points.size() != targets.size()) {
    throw ParameterError("Visibility::visible: " + std::to_string(points.size()) + " points but " +
                         std::to_string(targets.size()) + " targets");
  }
  std::vector<std::uint8_t> out(points.size(), 0);
  parallelFor(tbb::blocked_range<std::size_t>(0, points.size(), 256),
              [&](const tbb::blocked_range<std::size_t>& r) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) {
                  out[i] = visible(points[i], targets[i]) ? 1 : 0;
                }
              });
  return out;
}

}  // namespace surfront
