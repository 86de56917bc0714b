// Builds an OctoMap tree, converts it to a surfront VoxelStore, prints its counts, and casts a ray
// through surfront's castRay against the tree's own.
#include <cstdio>
#include <vector>

#include <octomap/OcTree.h>
#include <surfront/map/octomap_io.h>
#include <surfront/visibility/exact_ray_caster.h>

int main() {
  octomap::OcTree tree(0.1);
  for (int x = 0; x < 10; ++x)
    for (int y = 0; y < 10; ++y)
      for (int z = 0; z < 10; ++z) tree.updateNode(octomap::point3d(x * 0.1f + 0.05f, y * 0.1f + 0.05f, z * 0.1f + 0.05f), true);
  const surfront::VoxelStore store = surfront::fromOctree(tree);
  std::printf("occupied %llu exposed %zu blocks %zu\n", static_cast<unsigned long long>(store.occupiedCount()),
              store.exposedVoxels().size(), store.blockCount());
  if (store.occupiedCount() != 1000) return 1;

  // From Unknown space into the cube: the same hit and end cell as OcTree::castRay, alone and batched.
  const octomap::point3d origin(-1.0f, 0.55f, 0.55f);
  const octomap::point3d direction(1.0f, 0.02f, 0.0f);
  octomap::point3d want;
  octomap::point3d got;
  const bool want_hit = tree.castRay(origin, direction, want, /*ignoreUnknownCells=*/true, 5.0);
  const surfront::ExactRayCaster caster(store);
  const bool got_hit = caster.castRay(origin, direction, got, true, 5.0);
  const std::vector<surfront::RayQuery> batch = {
      {surfront::toEigen(origin), surfront::toEigen(direction), 5.0}};
  const std::vector<surfront::RayAnswer> answers = caster.castRays(batch, true);
  std::printf("castRay hit %d end %.2f %.2f %.2f (OctoMap: %d %.2f %.2f %.2f)\n", got_hit, got.x(), got.y(),
              got.z(), want_hit, want.x(), want.y(), want.z());
  const bool same = want_hit && got_hit == want_hit && got == want && answers[0].hit == want_hit &&
                    surfront::toPoint3d(answers[0].end) == want;
  return same ? 0 : 1;
}
