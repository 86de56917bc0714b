// The Embree visibility scene: faces, queries with known answers, batched vs single, thread counts,
// and incremental updates against scenes built from scratch.
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <surfront/core/error.h>
#include <surfront/map/octomap_io.h>
#include <surfront/visibility/visibility.h>
#include "test_utils.h"

namespace surfront {
namespace {

using Vec = Eigen::Vector3f;

VoxelStore oneVoxel() {
  VoxelStore s(0.1);
  s.setState(Index3(0, 0, 0), VoxelState::kOccupied);
  s.refreshExposed();
  return s;
}

TEST(EmbreeDevice, ErrorsBecomeExceptions) {
  EmbreeDevice device;
  RTCGeometry g = rtcNewGeometry(device.get(), static_cast<RTCGeometryType>(12345));
  EXPECT_EQ(g, nullptr);
  EXPECT_THROW(device.check("rtcNewGeometry"), EmbreeError);
  EXPECT_NO_THROW(device.check("nothing"));  // the error was reported once
}

TEST(Visibility, CountsExposedFaces) {
  const VisibilityOptions unmerged{.merge_faces = false};
  VoxelStore s(0.1);
  s.setState(Index3(0, 0, 0), VoxelState::kOccupied);
  EXPECT_EQ(Visibility(s).stats().faces, 6u);
  EXPECT_EQ(Visibility(s).stats().quads, 6u);
  s.setState(Index3(1, 0, 0), VoxelState::kOccupied);
  EXPECT_EQ(Visibility(s).stats().faces, 10u);
  EXPECT_EQ(Visibility(s, unmerged).stats().quads, 10u);
  EXPECT_EQ(Visibility(s).stats().quads, 6u);  // the four long sides are 2 x 1 rectangles
  // A solid 3^3 cube across a block border (voxels 6..8): only its 54 outer faces, six squares.
  VoxelStore c(0.1);
  c.fillBox(Index3(6, 6, 6), Index3(8, 8, 8), VoxelState::kOccupied);
  EXPECT_EQ(Visibility(c).stats().faces, 54u);
  EXPECT_EQ(Visibility(c, unmerged).stats().quads, 54u);
  EXPECT_EQ(Visibility(c).stats().quads, 6u);
  // Across a chunk border (32 voxels) faces are not merged: each chunk is its own geometry.
  VoxelStore wall(0.1);
  wall.fillBox(Index3(30, 0, 0), Index3(33, 0, 0), VoxelState::kOccupied);
  EXPECT_EQ(Visibility(wall).stats().quads, 10u);
  // An L: its two L-shaped faces are two rectangles each, and the faces at its inner corner lie
  // on other planes than the outer ones: 10 quads.
  VoxelStore l(0.1);
  l.fillBox(Index3(0, 0, 0), Index3(3, 0, 0), VoxelState::kOccupied);
  l.fillBox(Index3(0, 0, 1), Index3(0, 0, 3), VoxelState::kOccupied);
  EXPECT_EQ(Visibility(l).stats().faces, 30u);
  EXPECT_EQ(Visibility(l).stats().quads, 10u);
  VoxelStore empty(0.1);
  Visibility e(empty);
  EXPECT_EQ(e.stats().quads, 0u);
  EXPECT_FALSE(e.occluded(Vec(0, 0, 0), Vec(1, 1, 1)));
  EXPECT_FALSE(e.firstHit(Vec(0, 0, 0), Vec(1, 0, 0)).has_value());
  EXPECT_TRUE(std::isinf(e.nearestSurfaceDistance(Vec(0, 0, 0))));
}

TEST(Visibility, OcclusionAndFirstHit) {
  const VoxelStore s = oneVoxel();  // occupies [0, 0.1]^3
  Visibility v(s);
  EXPECT_TRUE(v.occluded(Vec(-0.5f, 0.05f, 0.05f), Vec(0.5f, 0.05f, 0.05f)));
  EXPECT_FALSE(v.occluded(Vec(-0.5f, 0.15f, 0.05f), Vec(0.5f, 0.15f, 0.05f)));
  EXPECT_FALSE(v.occluded(Vec(-0.5f, 0.05f, 0.05f), Vec(-0.01f, 0.05f, 0.05f)));
  // The segment is closed: ending exactly on the face counts.
  EXPECT_TRUE(v.occluded(Vec(-0.5f, 0.05f, 0.05f), Vec(0.0f, 0.05f, 0.05f)));
  const auto hit = v.firstHit(Vec(-0.5f, 0.05f, 0.05f), Vec(1, 0, 0));
  ASSERT_TRUE(hit.has_value());
  EXPECT_NEAR(hit->distance, 0.5f, 1e-6f);
  EXPECT_EQ(hit->voxel, Index3(0, 0, 0));
  EXPECT_EQ(hit->face, VoxelFace::kMinusX);
  const auto top = v.firstHit(Vec(0.03f, 0.07f, 2.0f), Vec(0, 0, -2));
  ASSERT_TRUE(top.has_value());
  EXPECT_NEAR(top->distance, 0.95f, 1e-6f);  // in units of |direction|
  EXPECT_EQ(top->face, VoxelFace::kPlusZ);
  EXPECT_FALSE(v.firstHit(Vec(-0.5f, 0.05f, 0.05f), Vec(1, 0, 0), 0.4f).has_value());
  // Through the voxel's corner edge: robust traversal does not let it slip between the faces.
  EXPECT_TRUE(v.occluded(Vec(-0.5f, -0.5f, 0.05f), Vec(0.5f, 0.5f, 0.05f)));
}

TEST(Visibility, NearestSurfaceDistance) {
  const VoxelStore s = oneVoxel();
  Visibility v(s);
  EXPECT_NEAR(v.nearestSurfaceDistance(Vec(0.05f, 0.05f, 0.35f)), 0.25f, 1e-6f);
  EXPECT_NEAR(v.nearestSurfaceDistance(Vec(0.4f, 0.5f, 0.05f)), 0.5f, 1e-6f);  // to an edge
  EXPECT_NEAR(v.nearestSurfaceDistance(Vec(-0.3f, -0.4f, 0.1f)), 0.5f, 1e-6f);  // to a corner
  EXPECT_NEAR(v.nearestSurfaceDistance(Vec(0.05f, 0.05f, 0.02f)), 0.02f, 1e-6f);  // inside
  EXPECT_TRUE(std::isinf(v.nearestSurfaceDistance(Vec(0.05f, 0.05f, 0.35f), 0.2f)));
  EXPECT_NEAR(v.nearestSurfaceDistance(Vec(0.05f, 0.05f, 0.35f), 0.3f), 0.25f, 1e-6f);
}

TEST(Visibility, TargetVoxelDoesNotOccludeItself) {
  // A wall at z = 0 (voxels z = 0), target in it, and a blocker above part of it.
  VoxelStore s(0.1);
  s.fillBox(Index3(-10, -10, 0), Index3(10, 10, 0), VoxelState::kOccupied);
  s.setState(Index3(5, 0, 3), VoxelState::kOccupied);
  s.refreshExposed();
  Visibility v(s);
  const Index3 target(0, 0, 0);
  EXPECT_TRUE(v.visible(Vec(0.05f, 0.05f, 1.0f), target));
  // The plain segment to the centre is blocked by the target's own top face.
  EXPECT_TRUE(v.occluded(Vec(0.05f, 0.05f, 1.0f), Vec(0.05f, 0.05f, 0.05f)));
  // A view entering the target exactly at the edge it shares with its neighbour's top face: the
  // neighbour's coplanar face does not occlude it either.
  EXPECT_TRUE(v.visible(Vec(-0.95f, 0.05f, 1.05f), target));
  // A low view along the wall is blocked by the neighbours' top faces before it reaches the target.
  EXPECT_FALSE(v.visible(Vec(-0.95f, 0.05f, 0.11f), target));
  // Behind the blocker at (5, 0, 3): the line from (1.05, 0.05, 0.6) to target passes through it.
  EXPECT_FALSE(v.visible(Vec(1.05f, 0.05f, 0.6f), target));
  // From below the wall: the neighbouring wall voxels' bottom faces block... only if not the
  // target's; straight below, the target's own bottom face is the entry and does not count.
  EXPECT_TRUE(v.visible(Vec(0.05f, 0.05f, -1.0f), target));
  EXPECT_FALSE(v.visible(Vec(1.05f, 0.05f, -0.5f), target));  // enters through (1..,0,0)
  EXPECT_TRUE(v.visible(Vec(0.02f, 0.03f, 0.04f), target));   // inside the target
}

struct RandomQueries {
  std::vector<LineSegment> segments;
  std::vector<Vec> points;
  std::vector<Index3> targets;
};

RandomQueries randomQueries(const VoxelStore& store, std::size_t n, unsigned seed) {
  Index3 lo;
  Index3 hi;
  RandomQueries q;
  if (!store.knownBounds(&lo, &hi)) return q;
  const double r = store.resolution();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  auto point = [&] {
    Vec p;
    for (int a = 0; a < 3; ++a) p[a] = static_cast<float>((lo[a] + u(rng) * (hi[a] - lo[a] + 1)) * r);
    return p;
  };
  const auto& exposed = store.exposedVoxels();
  std::uniform_int_distribution<std::size_t> pick(0, exposed.empty() ? 0 : exposed.size() - 1);
  for (std::size_t i = 0; i < n; ++i) {
    const Vec a = point();
    Vec dir(static_cast<float>(u(rng) - 0.5), static_cast<float>(u(rng) - 0.5),
            static_cast<float>(u(rng) - 0.5));
    q.segments.push_back({a, a + dir.normalized() * static_cast<float>(0.2 + 4.0 * u(rng))});
    q.points.push_back(point());
    q.targets.push_back(exposed.empty() ? Index3::Zero() : exposed[pick(rng)]);
  }
  return q;
}

// Entries where two answer vectors of the same queries differ; entries set in one.
std::size_t countDiffering(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b) {
  std::size_t n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) n += a[i] != b[i];
  return n;
}
std::size_t countSet(const std::vector<std::uint8_t>& a) {
  std::size_t n = 0;
  for (const std::uint8_t x : a) n += x;
  return n;
}

// Every query kind on the same inputs; two scenes answer identically when these agree.
struct Answers {
  std::vector<std::uint8_t> occluded;
  std::vector<std::uint8_t> visible;
  std::vector<float> hit_distance;
  std::vector<Index3> hit_voxel;
  std::vector<float> nearest;
  bool operator==(const Answers&) const = default;
};

Answers answer(const Visibility& v, const RandomQueries& q, bool batched) {
  Answers a;
  if (batched) {
    a.occluded = v.occluded(q.segments);
    a.visible = v.visible(q.points, q.targets);
  } else {
    for (const LineSegment& s : q.segments) a.occluded.push_back(v.occluded(s.a, s.b) ? 1 : 0);
    for (std::size_t i = 0; i < q.points.size(); ++i) {
      a.visible.push_back(v.visible(q.points[i], q.targets[i]) ? 1 : 0);
    }
  }
  for (std::size_t i = 0; i < q.segments.size(); i += 4) {
    const auto h = v.firstHit(q.segments[i].a, q.segments[i].b - q.segments[i].a);
    a.hit_distance.push_back(h ? h->distance : -1.0f);
    a.hit_voxel.push_back(h ? h->voxel : Index3::Constant(-99999));
    a.nearest.push_back(v.nearestSurfaceDistance(q.points[i], 1.0f));
  }
  return a;
}

TEST(Visibility, BatchedEqualsSingleAndThreadCountsAgree) {
  SURFRONT_DATA_OR_SKIP(path, "maps/geb079.bt");
  const LoadedMap map = loadMap(path);
  const RandomQueries q = randomQueries(map.store, 20000, 11);
  Answers one;
  Answers two;
  Answers single;
  tbb::task_arena(1).execute([&] {
    Visibility v(map.store);
    one = answer(v, q, true);
    single = answer(v, q, false);
  });
  tbb::task_arena(2).execute([&] {
    Visibility v(map.store);
    two = answer(v, q, true);
  });
  EXPECT_TRUE(one == single);
  EXPECT_TRUE(one == two);
  std::size_t occluded = 0;
  for (auto o : one.occluded) occluded += o;
  // The queries must exercise both answers for the comparison to mean anything.
  EXPECT_GT(occluded, q.segments.size() / 50);
  EXPECT_LT(occluded, q.segments.size());
  Visibility serial(map.store, VisibilityOptions{.threaded = false});
  Visibility threaded(map.store);
  EXPECT_EQ(serial.stats().quads, threaded.stats().quads);
  EXPECT_TRUE(answer(serial, q, true) == one);
}

// Merged rectangles against one quad per face (the reference): every query the same, up to rays
// that pass within float error of an edge inside a rectangle, where the reference has a crack or a
// voxel border and the rectangle has neither.
void expectMergedLikeUnmerged(const VoxelStore& store, const RandomQueries& q, const char* what) {
  const Visibility merged(store);
  const Visibility unmerged(store, VisibilityOptions{.merge_faces = false});
  EXPECT_EQ(merged.stats().faces, unmerged.stats().faces);
  EXPECT_LT(merged.stats().quads, unmerged.stats().quads);
  const Answers a = answer(merged, q, true);
  const Answers b = answer(unmerged, q, true);
  std::size_t differ = 0;
  for (std::size_t i = 0; i < a.occluded.size(); ++i) differ += a.occluded[i] != b.occluded[i];
  for (std::size_t i = 0; i < a.visible.size(); ++i) differ += a.visible[i] != b.visible[i];
  std::size_t hits = 0;
  for (std::size_t i = 0; i < a.hit_voxel.size(); ++i) {
    differ += a.hit_voxel[i] != b.hit_voxel[i];
    differ += std::abs(a.hit_distance[i] - b.hit_distance[i]) > 1e-5f;
    hits += a.hit_distance[i] >= 0.0f;
  }
  // Distances to a rectangle are the least of those to its faces, computed from the same corners.
  EXPECT_TRUE(a.nearest == b.nearest) << what;
  const std::size_t total = a.occluded.size() + a.visible.size() + 2 * a.hit_voxel.size();
  std::printf("[%s] merged %zu quads, unmerged %zu: %zu of %zu answers differ, %zu first hits\n",
              what, merged.stats().quads, unmerged.stats().quads, differ, total, hits);
  EXPECT_GT(hits, a.hit_voxel.size() / 20) << what;
  EXPECT_LE(differ, total / 10000) << what;
}

TEST(Visibility, MergedFacesAnswerLikeOneQuadPerFace) {
  // Hand-made: a floor with a hole, a wall, a stair of boxes, over block and chunk borders.
  VoxelStore s(0.1);
  s.fillBox(Index3(-40, -40, 0), Index3(40, 40, 0), VoxelState::kOccupied);
  s.fillBox(Index3(-3, -3, 0), Index3(3, 3, 0), VoxelState::kFree);
  s.fillBox(Index3(10, -40, 1), Index3(10, 40, 20), VoxelState::kOccupied);
  for (int k = 0; k < 6; ++k) {
    s.fillBox(Index3(-30 + 5 * k, 5, 1), Index3(-26 + 5 * k, 12, 1 + k), VoxelState::kOccupied);
  }
  s.refreshExposed();
  RandomQueries q = randomQueries(s, 20000, 21);
  // Rays crossing the floor and the wall at shallow angles, so that they meet the rectangles far
  // from where they enter, near many voxel borders inside them.
  for (int i = 0; i < 2000; ++i) {
    const float y = -3.0f + 0.003f * static_cast<float>(i);
    q.segments.push_back({Vec(-3.5f, y, 0.12f), Vec(3.5f, y + 0.5f, 0.08f)});
    q.segments.push_back({Vec(0.98f, y, 0.5f), Vec(1.02f, y + 0.3f, 1.5f)});
    q.points.push_back(Vec(y, 0.5f * y, 0.15f));
    q.points.push_back(Vec(1.05f, y, 0.5f));
    q.targets.push_back(Index3(static_cast<int>(std::floor(y * 10)), 20, 0));
    q.targets.push_back(Index3(10, static_cast<int>(std::floor(y * 10)), 5));
  }
  expectMergedLikeUnmerged(s, q, "hand-made");
  SURFRONT_DATA_OR_SKIP(path, "maps/geb079.bt");
  const LoadedMap map = loadMap(path);
  expectMergedLikeUnmerged(map.store, randomQueries(map.store, 100000, 23), "geb079");
}

TEST(Visibility, RaysFromOneHeightLeaveOutTheFacesTheyCannotEnter) {
  // One voxel above the height (its top face goes), one below (its bottom face goes), one straddling
  // it (both go: its top lies above, its bottom below), and one whose bottom face lies on the plane of
  // the second height tried (there it stays).
  VoxelStore s(0.1);
  s.setState(Index3(0, 0, 8), VoxelState::kOccupied);   // z in [0.8, 0.9]
  s.setState(Index3(5, 0, 1), VoxelState::kOccupied);   // z in [0.1, 0.2]
  s.setState(Index3(10, 0, 4), VoxelState::kOccupied);  // z in [0.4, 0.5], the height inside
  s.setState(Index3(15, 0, 5), VoxelState::kOccupied);  // z in [0.5, 0.6], its bottom on the plane
  s.refreshExposed();
  const VisibilityOptions cut{.rays_from_z_m = 0.45};
  EXPECT_EQ(Visibility(s).stats().faces, 24u);
  EXPECT_EQ(Visibility(s, cut).stats().faces, 19u);
  // At 0.5 the straddling voxel's top and the last voxel's bottom lie on the plane and stay.
  EXPECT_EQ(Visibility(s, VisibilityOptions{.rays_from_z_m = 0.5}).stats().faces, 20u);
  EXPECT_EQ(Visibility(s, VisibilityOptions{.merge_faces = false, .rays_from_z_m = 0.45}).stats().quads, 19u);
  const Visibility v(s, cut);
  // Rays from the height (outside the voxels) into each voxel still stop at it.
  for (const Index3& c : {Index3(0, 0, 8), Index3(5, 0, 1), Index3(10, 0, 4), Index3(15, 0, 5)}) {
    const Vec centre = s.centre(c).cast<float>();
    for (const Vec& from : {Vec(centre.x() - 0.33f, 0.41f, 0.45f), Vec(centre.x() + 0.21f, -0.37f, 0.45f),
                            Vec(centre.x() + 0.01f, -0.28f, 0.45f)}) {
      EXPECT_TRUE(v.occluded(from, centre)) << c.transpose() << " from " << from.transpose();
    }
  }
  // The missing faces are missing: a ray falling onto the high voxel's top passes through it.
  EXPECT_TRUE(v.occluded(Vec(0.05f, 0.05f, 0.45f), Vec(0.05f, 0.05f, 1.5f)));
  EXPECT_FALSE(v.occluded(Vec(0.05f, 0.05f, 1.5f), Vec(0.05f, 0.05f, 0.85f)));
  EXPECT_THROW(Visibility(s, VisibilityOptions{.rays_from_z_m = std::nan("")}), ParameterError);
  // Rays reaching at most 0.3 m from the height: the voxel at [0.8, 0.9] keeps no face, the one at
  // [0.1, 0.2] (0.25 below at its top) keeps its own.
  EXPECT_EQ(Visibility(s, VisibilityOptions{.rays_from_z_m = 0.45, .rays_z_reach_m = 0.3}).stats().faces, 14u);
  EXPECT_EQ(Visibility(s, VisibilityOptions{.rays_from_z_m = 0.45, .rays_z_reach_m = 0.2}).stats().faces, 9u);
  EXPECT_THROW(Visibility(s, VisibilityOptions{.rays_from_z_m = 0.45, .rays_z_reach_m = -1.0}), ParameterError);
  EXPECT_THROW(Visibility(s, VisibilityOptions{.rays_z_reach_m = 1.0}), ParameterError);  // a reach from no height
}

TEST(Visibility, RaysFromOneHeightGetTheFullScenesAnswers) {
  // Segments and visibility tests from points at one height in the map's free space, on the full scene
  // and on the cut one: the same answers, up to rays that touch a left-out face's edge exactly.
  SURFRONT_DATA_OR_SKIP(path, "maps/fr_078_tidyup.bt");
  const LoadedMap map = loadMap(path);
  const VoxelStore& store = map.store;
  const double height = 0.3;  // a sensor 0.5 m above the map's floor at -0.2 m
  const double reach = 1.0;   // the rays stay within 1 m of it
  const Visibility full(store);
  const Visibility cut(store, VisibilityOptions{.rays_from_z_m = height});
  const Visibility band(store, VisibilityOptions{.rays_from_z_m = height, .rays_z_reach_m = reach});
  EXPECT_LT(cut.stats().quads, full.stats().quads * 9 / 10);
  EXPECT_LT(band.stats().quads, cut.stats().quads * 9 / 10);
  RandomQueries q = randomQueries(store, 60000, 31);
  RandomQueries from_height;
  for (std::size_t i = 0; i < q.points.size(); ++i) {
    Vec a = q.segments[i].a, p = q.points[i];
    a.z() = static_cast<float>(height), p.z() = static_cast<float>(height);
    if (store.state(store.indexOf(a.cast<double>())) == VoxelState::kOccupied) continue;
    if (store.state(store.indexOf(p.cast<double>())) == VoxelState::kOccupied) continue;
    // Within the band: segments ending in it, targets whose voxel lies in it.
    if (std::abs(q.segments[i].b.z() - height) > reach) continue;
    if (std::abs((q.targets[i].z() + 0.5) * store.resolution() - height) > reach - store.resolution()) continue;
    from_height.segments.push_back({a, q.segments[i].b});
    from_height.points.push_back(p);
    from_height.targets.push_back(q.targets[i]);
  }
  const std::vector<std::uint8_t> o_full = full.occluded(from_height.segments);
  const std::vector<std::uint8_t> v_full = full.visible(from_height.points, from_height.targets);
  std::size_t differ = 0;
  for (const Visibility* v : {&cut, &band}) {
    differ += countDiffering(o_full, v->occluded(from_height.segments));
    differ += countDiffering(v_full, v->visible(from_height.points, from_height.targets));
  }
  const std::size_t occluded = countSet(o_full), visible = countSet(v_full);
  std::printf("fr_078_tidyup from z = %.2f: %zu (within %.1f m: %zu) of %zu quads kept, %zu of %zu answers differ\n",
              height, cut.stats().quads, reach, band.stats().quads, full.stats().quads, differ,
              2 * (o_full.size() + v_full.size()));
  // Both answers occur, so the comparison means something.
  EXPECT_GT(occluded, o_full.size() / 20);
  EXPECT_LT(occluded, o_full.size());
  EXPECT_GT(visible, v_full.size() / 50);
  EXPECT_LE(differ, 2 * (o_full.size() + v_full.size()) / 10000);
}

TEST(Visibility, RayOriginsLeaveOutTheFacesThatFaceAwayFromThem) {
  // One voxel, [0, 0.1]^3, and boxes of ray origins around it.
  VoxelStore s(0.1);
  s.setState(Index3(0, 0, 0), VoxelState::kOccupied);
  s.refreshExposed();
  const auto from = [](const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
    return VisibilityOptions{.ray_origins = [lo, hi](const Index3&, const Index3&) { return Eigen::AlignedBox3d(lo, hi); }};
  };
  const auto faces = [&](const VisibilityOptions& o) { return Visibility(s, o).stats().faces; };
  EXPECT_EQ(faces({}), 6u);
  // Origins all beyond x = 0.5: the face at x = 0 faces away from every one.
  EXPECT_EQ(faces(from({0.5, -1, -1}, {1, 1, 1})), 5u);
  // Beyond x and y, and inside the voxel's own z slab: the two faces toward the box stay.
  EXPECT_EQ(faces(from({0.5, 0.5, 0.05}, {1, 1, 0.05})), 2u);
  VisibilityOptions unmerged = from({0.5, 0.5, 0.05}, {1, 1, 0.05});
  unmerged.merge_faces = false;
  EXPECT_EQ(Visibility(s, unmerged).stats().quads, 2u);
  // Below x = 0: only the face at x = 0 faces the box.
  EXPECT_EQ(faces(from({-1, 0.02, 0.02}, {-0.5, 0.08, 0.08})), 1u);
  // A box touching a face's plane keeps that face: origins on it may run either way. Touching from
  // the low side (x = 0.1 is the +x face's plane, the -x face faces the box) and from the high side.
  EXPECT_EQ(faces(from({0.1, 0.02, 0.02}, {1, 0.08, 0.08})), 1u);
  EXPECT_EQ(faces(from({0.0, 0.02, 0.02}, {0.0, 0.08, 0.08})), 1u);
  EXPECT_EQ(faces(from({-1, 0.02, 0.02}, {0.1, 0.08, 0.08})), 2u);
  EXPECT_EQ(faces(from({-1, 0.02, 0.02}, {0.09, 0.08, 0.08})), 1u);
  // 0.3 / 0.1 rounds below 3: the +x face of the voxel at [0.2, 0.3] touches the box and stays.
  VoxelStore third(0.1);
  third.setState(Index3(2, 0, 0), VoxelState::kOccupied);
  third.refreshExposed();
  EXPECT_EQ(Visibility(third, from({-1, 0.02, 0.02}, {0.3, 0.08, 0.08})).stats().faces, 2u);
  EXPECT_EQ(Visibility(third, from({0.3, 0.02, 0.02}, {1, 0.08, 0.08})).stats().faces, 1u);
  // An empty box: no ray meets the chunk, which is left out.
  const Visibility none(s, VisibilityOptions{.ray_origins = [](const Index3&, const Index3&) { return Eigen::AlignedBox3d(); }});
  EXPECT_EQ(none.stats().quads, 0u);
  EXPECT_EQ(none.stats().excluded_chunks, 1u);
  const double nan = std::nan("");
  EXPECT_THROW(Visibility(s, from({nan, 0, 0}, {1, 1, 1})), ParameterError);

  // Rays from the box into the voxel still stop at it; a ray from the other side passes through the
  // face left out.
  const Visibility v(s, from({0.5, 0.5, 0.05}, {1, 1, 0.05}));
  for (const Vec& o : {Vec(0.5f, 0.5f, 0.05f), Vec(0.7f, 0.9f, 0.05f), Vec(1.0f, 0.55f, 0.05f)}) {
    EXPECT_TRUE(v.occluded(o, Vec(0.05f, 0.05f, 0.05f))) << o.transpose();
    EXPECT_TRUE(v.occluded(o, 2.0f * Vec(0.05f, 0.05f, 0.05f) - o)) << o.transpose();  // through it
  }
  EXPECT_FALSE(v.occluded(Vec(-0.5f, 0.05f, 0.05f), Vec(0.05f, 0.05f, 0.05f)));

  // The box is asked per chunk: one voxel in each of two chunks, origins on the +x side of the first
  // and the -x side of the second.
  VoxelStore two(0.1);
  two.setState(Index3(0, 0, 0), VoxelState::kOccupied);
  two.setState(Index3(100, 0, 0), VoxelState::kOccupied);
  two.refreshExposed();
  const Visibility per_chunk(two, VisibilityOptions{.ray_origins = [](const Index3& lo, const Index3& hi) {
    EXPECT_EQ(hi - lo, Index3::Constant((1 << Visibility::kChunkVoxelBits) - 1));
    return lo.x() == 0 ? Eigen::AlignedBox3d(Eigen::Vector3d(0.5, 0.02, 0.02), Eigen::Vector3d(1, 0.08, 0.08))
                       : Eigen::AlignedBox3d(Eigen::Vector3d(9, 0.02, 0.02), Eigen::Vector3d(9.5, 0.08, 0.08));
  }});
  EXPECT_EQ(per_chunk.stats().faces, 2u);
  EXPECT_TRUE(per_chunk.occluded(Vec(0.7f, 0.05f, 0.05f), Vec(-0.5f, 0.05f, 0.05f)));
  EXPECT_TRUE(per_chunk.occluded(Vec(9.2f, 0.05f, 0.05f), Vec(10.5f, 0.05f, 0.05f)));
  EXPECT_FALSE(per_chunk.occluded(Vec(-0.5f, 0.05f, 0.05f), Vec(0.05f, 0.05f, 0.05f)));
  EXPECT_FALSE(per_chunk.occluded(Vec(10.5f, 0.05f, 0.05f), Vec(10.05f, 0.05f, 0.05f)));
}

TEST(Visibility, AnUpdateWhoseOriginBoxIsBadThrowsAndLeavesTheSceneAsItWas) {
  VoxelStore s(0.1);
  s.fillBox(Index3(-20, -20, 0), Index3(20, 20, 0), VoxelState::kOccupied);
  s.refreshExposed();
  bool bad = false;
  VisibilityOptions o;
  o.ray_origins = [&bad](const Index3&, const Index3&) {
    const double z = bad ? std::nan("") : 0.5;
    return Eigen::AlignedBox3d(Eigen::Vector3d(-3, -3, z), Eigen::Vector3d(3, 3, z));
  };
  Visibility v(s, o);
  // A first update moves the scene to the two-level layout (every chunk rebuilt); after it, an
  // update rebuilds only the chunks an edit touched.
  s.setState(Index3(-15, -15, 1), VoxelState::kOccupied);
  s.refreshExposed();
  v.update(s);
  const std::size_t quads = v.stats().quads;
  ASSERT_GT(quads, 0u);
  // A voxel standing on the floor: its chunk and the chunks beside it are rebuilt.
  s.setState(Index3(3, 3, 1), VoxelState::kOccupied);
  s.refreshExposed();
  bad = true;
  EXPECT_THROW(v.update(s), ParameterError);
  EXPECT_EQ(v.stats().quads, quads);
  const Vec down_onto(0.35f, 0.35f, 0.5f);
  EXPECT_FALSE(v.occluded(down_onto, Vec(0.35f, 0.35f, 0.15f)));  // the new voxel is not in yet
  EXPECT_TRUE(v.occluded(down_onto, Vec(0.35f, 0.35f, -0.5f)));   // the floor still is
  // The next good update picks the edit up and equals a scene built from scratch.
  bad = false;
  v.update(s);
  const Visibility scratch(s, o);
  EXPECT_EQ(v.stats().quads, scratch.stats().quads);
  EXPECT_TRUE(v.occluded(down_onto, Vec(0.35f, 0.35f, 0.15f)));
  RandomQueries q = randomQueries(s, 3000, 9);
  for (LineSegment& seg : q.segments) seg.a.z() = 0.5f;
  EXPECT_EQ(v.occluded(q.segments), scratch.occluded(q.segments));
}

TEST(Visibility, RayOriginsGetTheFullScenesAnswers) {
  // Rays of at most 3 m from a 2 m box of fr_078_tidyup's free space: each chunk is told the part of
  // the box within 3 m of it (empty for the chunks beyond). The cut scene must answer as the full one,
  // up to rays that touch a left-out face's edge exactly.
  SURFRONT_DATA_OR_SKIP(path, "maps/fr_078_tidyup.bt");
  const LoadedMap map = loadMap(path);
  const VoxelStore& store = map.store;
  const double res = store.resolution();
  const Eigen::AlignedBox3d box(Eigen::Vector3d(-7.7, -4.9, -0.2), Eigen::Vector3d(-5.7, -2.9, 0.8));
  constexpr double kReach = 3.0;
  VisibilityOptions cut_options;
  cut_options.ray_origins = [&](const Index3& lo, const Index3& hi) {
    const Eigen::AlignedBox3d chunk(lo.cast<double>() * res - Eigen::Vector3d::Constant(kReach),
                                    (hi.cast<double>().array() + 1.0).matrix() * res + Eigen::Vector3d::Constant(kReach));
    return box.intersection(chunk);
  };
  const Visibility full(store);
  const Visibility cut(store, cut_options);
  EXPECT_LT(cut.stats().quads, full.stats().quads * 4 / 5);
  EXPECT_GT(cut.stats().excluded_chunks, 0u);
  std::mt19937 rng(41);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const auto origin = [&] {
    for (;;) {
      Vec p;
      for (int a = 0; a < 3; ++a) p[a] = static_cast<float>(box.min()[a] + u(rng) * box.sizes()[a]);
      if (store.state(store.indexOf(p.cast<double>())) != VoxelState::kOccupied) return p;
    }
  };
  // Targets: the exposed voxels whose centre lies within the reach of the box.
  std::vector<Index3> near;
  for (const Index3& e : store.exposedVoxels())
    if (box.exteriorDistance(store.centre(e)) < kReach - res) near.push_back(e);
  ASSERT_GT(near.size(), 1000u);
  std::uniform_int_distribution<std::size_t> pick(0, near.size() - 1);
  RandomQueries q;
  while (q.segments.size() < 60000) {
    const Vec a = origin();
    const Vec dir(static_cast<float>(u(rng) - 0.5), static_cast<float>(u(rng) - 0.5), static_cast<float>(u(rng) - 0.5));
    q.segments.push_back({a, a + dir.normalized() * static_cast<float>(0.2 + 2.7 * u(rng))});
    const Vec p = origin();
    Index3 t = near[pick(rng)];
    while ((store.centre(t).cast<float>() - p).norm() > kReach - res) t = near[pick(rng)];
    q.points.push_back(p);
    q.targets.push_back(t);
  }
  const std::vector<std::uint8_t> o_full = full.occluded(q.segments), o_cut = cut.occluded(q.segments);
  const std::vector<std::uint8_t> v_full = full.visible(q.points, q.targets), v_cut = cut.visible(q.points, q.targets);
  const std::size_t differ = countDiffering(o_full, o_cut) + countDiffering(v_full, v_cut);
  const std::size_t occluded = countSet(o_full), visible = countSet(v_full);
  std::printf("fr_078_tidyup, origins in a 2 m box: %zu of %zu quads kept, %zu of %zu answers differ (%zu occluded, %zu visible)\n",
              cut.stats().quads, full.stats().quads, differ, o_full.size() + v_full.size(), occluded, visible);
  EXPECT_GT(occluded, o_full.size() / 20);
  EXPECT_LT(occluded, o_full.size());
  EXPECT_GT(visible, v_full.size() / 50);
  EXPECT_LE(differ, (o_full.size() + v_full.size()) / 10000);
}

// Edits that reach into neighbouring blocks and chunks: the updated scene must answer exactly as a
// scene built from scratch over the edited store.
void editAndCompare(VoxelStore& store, const std::vector<std::pair<Index3, VoxelState>>& edits,
                    std::size_t queries) {
  Visibility incremental(store);
  for (const auto& [v, s] : edits) store.setState(v, s);
  store.refreshExposed();
  incremental.update(store);
  Visibility scratch(store);
  EXPECT_EQ(incremental.stats().quads, scratch.stats().quads);
  EXPECT_LT(incremental.stats().rebuilt_chunks, scratch.stats().rebuilt_chunks + 1);
  RandomQueries q = randomQueries(store, queries, 5);
  // Aim part of the queries at the edited voxels.
  for (std::size_t i = 0; i < edits.size(); ++i) {
    const Vec c = store.centre(edits[i].first).cast<float>();
    q.segments.push_back({c + Vec(0.7f, 0.3f, 0.2f), c - Vec(0.7f, 0.31f, 0.18f)});
    q.points.push_back(c + Vec(0.3f, 0.4f, 0.5f));
    q.targets.push_back(edits[i].first);
  }
  EXPECT_TRUE(answer(incremental, q, true) == answer(scratch, q, true));
}

TEST(Visibility, UpdateAfterEditEqualsScratchBuild) {
  VoxelStore s(0.1);
  s.fillBox(Index3(-40, -40, 0), Index3(40, 40, 0), VoxelState::kOccupied);
  s.fillBox(Index3(-40, -40, 1), Index3(40, 40, 20), VoxelState::kFree);
  s.refreshExposed();
  // Voxel 31 / 32 straddle a chunk border (32 voxels), 7 / 8 a block border; z = 1 sits on the floor
  // and covers its top face; removing a floor voxel uncovers its neighbours' side faces.
  editAndCompare(s,
                 {{Index3(31, 5, 1), VoxelState::kOccupied},
                  {Index3(32, 5, 1), VoxelState::kOccupied},
                  {Index3(7, 7, 1), VoxelState::kOccupied},
                  {Index3(-32, 0, 0), VoxelState::kFree},
                  {Index3(0, 31, 0), VoxelState::kUnknown},
                  {Index3(60, 60, 60), VoxelState::kOccupied}},  // a new block and chunk
                 5000);
}

TEST(Visibility, UpdateAfterEditOnRealMap) {
  SURFRONT_DATA_OR_SKIP(path, "maps/geb079.bt");
  LoadedMap map = loadMap(path);
  const std::vector<Index3>& exposed = map.store.exposedVoxels();
  std::vector<std::pair<Index3, VoxelState>> edits;
  std::mt19937 rng(9);
  std::uniform_int_distribution<std::size_t> pick(0, exposed.size() - 1);
  for (int i = 0; i < 8; ++i) {
    const Index3 v = exposed[pick(rng)];
    edits.push_back({v, VoxelState::kFree});
    edits.push_back({v + Index3(0, 0, 1), VoxelState::kOccupied});
  }
  editAndCompare(map.store, edits, 20000);
}

}  // namespace
}  // namespace surfront
