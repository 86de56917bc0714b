// Visibility queries against the mapped surfaces (docs/design.md §5): an Embree scene over the exposed
// faces of occupied voxels, one quad per face, one geometry per chunk of 4^3 blocks (32^3 voxels) so
// that an edit rebuilds only the chunks it touched.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <embree3/rtcore.h>
#include <tsl/robin_map.h>

#include <surfront/core/error.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// An error Embree reported through its callback.
class EmbreeError : public Error {
 public:
  using Error::Error;
};

// Owns an RTCDevice. The error callback is registered at creation; it records Embree's first error,
// and check() (called by the wrappers after each Embree call that can fail) throws it as an
// EmbreeError. Throwing from inside the callback would unwind through Embree's C interface.
class EmbreeDevice {
 public:
  // `config` is Embree's device configuration string ("" for defaults, e.g. "threads=2").
  // Throws EmbreeError when Embree cannot create the device.
  explicit EmbreeDevice(const std::string& config = "");
  ~EmbreeDevice();
  // Movable (the moved-from device owns nothing), not copyable.
  EmbreeDevice(const EmbreeDevice&) = delete;
  EmbreeDevice& operator=(const EmbreeDevice&) = delete;
  EmbreeDevice(EmbreeDevice&& other) noexcept;
  EmbreeDevice& operator=(EmbreeDevice&& other) noexcept;

  // The Embree handle, for Embree calls the wrappers do not cover.
  [[nodiscard]] RTCDevice get() const { return device_; }
  // Throws EmbreeError naming `what` when Embree reported an error since the last check.
  void check(const char* what) const;

  // The callback's record of the first error (guarded: Embree may report from its threads).
  struct ErrorState {
    std::mutex mutex;
    RTCError code = RTC_ERROR_NONE;
    std::string message;
  };

 private:
  RTCDevice device_ = nullptr;
  std::unique_ptr<ErrorState> errors_;  // heap-held: the callback keeps its address across moves
};

// Owns an RTCScene of a device that must outlive it.
class EmbreeScene {
 public:
  // An empty scene with these flags and build quality. Throws EmbreeError when Embree fails.
  EmbreeScene(const EmbreeDevice& device, RTCSceneFlags flags, RTCBuildQuality quality);
  ~EmbreeScene();
  // Movable (the moved-from scene owns nothing), not copyable.
  EmbreeScene(const EmbreeScene&) = delete;
  EmbreeScene& operator=(const EmbreeScene&) = delete;
  EmbreeScene(EmbreeScene&& other) noexcept;
  EmbreeScene& operator=(EmbreeScene&& other) noexcept;

  // The Embree handle, for Embree calls the wrappers do not cover.
  [[nodiscard]] RTCScene get() const { return scene_; }
  // rtcCommitScene; throws EmbreeError on failure.
  void commit();

 private:
  const EmbreeDevice* device_ = nullptr;
  RTCScene scene_ = nullptr;
};

// How a Visibility scene is built: Embree's settings, and the parts of the map a caller's rays can
// never meet, which the scene may leave out.
struct VisibilityOptions {
  bool threaded = true;
  // LOW: planners rebuild the scene every step (docs/design.md §5).
  RTCBuildQuality build_quality = RTC_BUILD_QUALITY_LOW;
  // A scene is built as one flat BVH over all quads: it traces gain rays faster than Embree's
  // two-level layout (RTC_SCENE_FLAG_DYNAMIC, one BVH per chunk under a top-level BVH) and builds no
  // slower. true: the first update() moves the scene to the two-level layout (a one-off rebuild of
  // every chunk), so that it and later updates rebuild only the dirty chunks' BVHs.
  // false: the scene stays flat, and every update() rebuilds the whole BVH (the unchanged chunks'
  // faces are kept).
  bool incremental = true;
  // Embree's robust mode makes edges between adjacent quads watertight, so grazing rays do not slip
  // through the cracks between voxel faces.
  bool robust = true;
  // Merge the exposed faces of a chunk that lie on one face plane into maximal rectangles (greedy,
  // row by row), one quad each: the BVH gets a fraction of the primitives and builds faster. A hit's
  // voxel is then the rectangle's voxel under the hit point. false: one quad per face, the reference
  // the merged scene is tested against.
  bool merge_faces = true;
  // When set, only the chunks it returns true for are built into the scene (a planner whose rays all
  // stay in one part of the map leaves the rest out; rays through a left-out chunk see nothing
  // there). Called with the chunk's voxel index box [lo, hi] on every build and update of the chunk,
  // on the calling thread, before the scene is changed: if it throws, the scene stays as it was.
  std::function<bool(const Index3& lo, const Index3& hi)> include_chunk{};
  // When set, every ray asked of the scene starts at this height (z, metres), as a ground robot's
  // views do, and the faces no such ray can reach before it has crossed another face are left out:
  // those facing up that lie above the height and those facing down that lie below it (a ray rising
  // from the height enters a voxel above it through its bottom or a side, never its top; a falling
  // ray, through its top or a side). Occlusion answers (occluded, visible) are unchanged for rays
  // from that height that start outside occupied voxels, up to ties on the left-out faces' edges;
  // rays from other heights may slip through the missing faces.
  std::optional<double> rays_from_z_m{};
  // With rays_from_z_m: how far above or below that height any point of a ray lies at most (a
  // sensor's range times the sine of half its vertical field of view, plus the targets' offset).
  // The faces of voxel layers entirely beyond that band are left out too. Set without rays_from_z_m:
  // ParameterError.
  double rays_z_reach_m = std::numeric_limits<double>::infinity();
  // When set, every ray asked of the scene that meets the chunk [lo, hi] (its voxel index box) starts
  // inside the box this returns (metres), and the chunk's faces that face away from all of that box
  // are left out: a ray enters an occupied voxel through a face with the ray's origin on its outer
  // side, so a ray from the box meets one of them only after another face. A face whose plane the
  // box touches (within a thousandth of a voxel) stays. An empty box: no ray meets the chunk, which
  // is left out as by include_chunk. Occlusion answers are unchanged for rays from inside the boxes
  // that start outside occupied voxels, up to ties on the left-out faces' edges. Combines with the
  // other cuts (a face goes when any of them leaves it out). Called like include_chunk; a box with a
  // NaN coordinate is a ParameterError, thrown before the scene is changed.
  std::function<Eigen::AlignedBox3d(const Index3& lo, const Index3& hi)> ray_origins{};
};

// Face of a voxel: 2 * axis + (1 for the + side).
enum class VoxelFace : std::uint8_t { kMinusX, kPlusX, kMinusY, kPlusY, kMinusZ, kPlusZ };

// Where a ray first met a surface.
struct SurfaceHit {
  float distance = 0.0f;        // along the ray, in units of |direction|
  Index3 voxel = Index3::Zero();  // the occupied voxel whose face was hit
  VoxelFace face = VoxelFace::kMinusX;
};

// A closed segment [a, b], metres.
struct LineSegment {
  Eigen::Vector3f a = Eigen::Vector3f::Zero();
  Eigen::Vector3f b = Eigen::Vector3f::Zero();
};

// The scene's size and the cost of its last build or update.
struct VisibilityStats {
  std::size_t faces = 0;           // exposed faces in the scene
  std::size_t quads = 0;           // quads they make (faces when not merged)
  std::size_t chunks = 0;          // chunks with at least one block
  std::size_t excluded_chunks = 0; // of which left out by VisibilityOptions::include_chunk or ray_origins
  std::size_t rebuilt_chunks = 0;  // by the last build or update
  double build_ms = 0.0;           // wall time of the last build or update
  double faces_ms = 0.0;           // of which face extraction and per-chunk geometries
};

// The scene (see the top of this file). Its queries are const and may run on several threads at once;
// update() must not run alongside them.
class Visibility {
 public:
  // A chunk is 2^kChunkBlockBits blocks per axis: 32^3 voxels, small enough that a one-block edit
  // rebuilds a few thousand quads, large enough that the top-level BVH stays small.
  static constexpr int kChunkBlockBits = 2;
  static constexpr int kChunkVoxelBits = kChunkBlockBits + kBlockBits;

  // Builds the scene over the store's exposed faces (the store need not outlive it). Throws
  // ParameterError for bad options (a callback's exceptions pass through), EmbreeError when Embree
  // fails.
  explicit Visibility(const VoxelStore& store, const VisibilityOptions& options = {});
  // The same on a device shared with other scenes: creating a device starts Embree's thread pool
  // and costs more than building a small scene. Errors of all scenes on a device are reported
  // through it, so share one only between scenes used from one thread of control.
  Visibility(std::shared_ptr<const EmbreeDevice> device, const VoxelStore& store,
             const VisibilityOptions& options = {});
  ~Visibility();
  // Not copyable.
  Visibility(const Visibility&) = delete;
  Visibility& operator=(const Visibility&) = delete;

  // Brings the scene up to date with `store` (the store it was built from, edited since): rebuilds
  // the chunks holding a block changed since the last build or update, and the chunks beside them
  // whose border faces that block's voxels cover or uncover. ParameterError for a store of another
  // resolution; otherwise errors as the constructor's. An update whose options' callback throws (or
  // returns a bad box) leaves the scene as it was, and the next update picks its changes up.
  void update(const VoxelStore& store);

  // True when a surface lies on the closed segment [a, b].
  [[nodiscard]] bool occluded(const Eigen::Vector3f& a, const Eigen::Vector3f& b) const;
  // occluded() for each segment (1 or 0), in parallel over segments.
  [[nodiscard]] std::vector<std::uint8_t> occluded(std::span<const LineSegment> segments) const;

  // The first surface along origin + t direction for t in [min_distance, max_distance].
  [[nodiscard]] std::optional<SurfaceHit> firstHit(
      const Eigen::Vector3f& origin, const Eigen::Vector3f& direction,
      float max_distance = std::numeric_limits<float>::infinity(),
      float min_distance = 0.0f) const;

  // Distance from p to the nearest exposed face, or +infinity when none lies within max_radius_m.
  [[nodiscard]] float nearestSurfaceDistance(
      const Eigen::Vector3f& p, float max_radius_m = std::numeric_limits<float>::infinity()) const;

  // True when the target voxel can be seen from `point`: the segment from `point` to the target's
  // centre, cut where it enters the target voxel, crosses no surface. The target's own faces (and
  // anything exactly on its boundary) do not occlude it. True when `point` lies inside the target.
  [[nodiscard]] bool visible(const Eigen::Vector3f& point, const Index3& target) const;
  // visible() for each (point, target) pair, in parallel.
  [[nodiscard]] std::vector<std::uint8_t> visible(std::span<const Eigen::Vector3f> points,
                                                  std::span<const Index3> targets) const;

  // The store's resolution; the scene's statistics; the Embree scene itself.
  [[nodiscard]] double resolution() const { return resolution_m_; }
  [[nodiscard]] const VisibilityStats& stats() const { return stats_; }
  [[nodiscard]] RTCScene scene() const { return scene_.get(); }

 private:
  struct Chunk {
    Index3 key = Index3::Zero();       // block index >> kChunkBlockBits
    std::vector<std::size_t> blocks;   // store slots of its blocks
    std::vector<std::uint32_t> prims;  // per quad: the rectangle of faces it covers (visibility.cpp)
    std::size_t faces = 0;             // exposed faces of its voxels
    bool attached = false;
    bool excluded = false;             // left out by VisibilityOptions::include_chunk or ray_origins
  };

  void assignNewBlocks(const VoxelStore& store);
  // Rebuilds the dirty chunks (ids into chunks_); `to_two_level`: into a fresh two-level scene
  // (every chunk must be dirty). Throws before changing anything when an option's callback throws or
  // returns a bad box.
  void rebuild(const VoxelStore& store, std::vector<std::uint32_t> dirty, bool to_two_level);
  // The hit of a ray (origin, direction) on quad prim_id of geometry geom_id at ray length t.
  [[nodiscard]] SurfaceHit decodeHit(unsigned geom_id, unsigned prim_id,
                                     const Eigen::Vector3f& origin,
                                     const Eigen::Vector3f& direction, float t) const;
  static bool nearestCallback(RTCPointQueryFunctionArguments* args);

  double resolution_m_;
  VisibilityOptions options_;
  std::shared_ptr<const EmbreeDevice> device_;
  EmbreeScene scene_;
  std::vector<Chunk> chunks_;  // index = Embree geometry id
  tsl::robin_map<std::uint64_t, std::uint32_t, BlockKeyHash> chunk_of_key_;
  std::size_t assigned_blocks_ = 0;  // store slots [0, assigned_blocks_) are in chunks
  std::uint64_t built_version_ = 0;
  bool two_level_ = false;  // the scene has RTC_SCENE_FLAG_DYNAMIC (see VisibilityOptions)
  VisibilityStats stats_;
};

}  // namespace surfront
