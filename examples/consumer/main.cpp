// Builds an OctoMap tree, converts it to a surfront VoxelStore and prints its counts.
#include <cstdio>

#include <octomap/OcTree.h>
#include <surfront/io/octomap_io.h>

int main() {
  octomap::OcTree tree(0.1);
  for (int x = 0; x < 10; ++x)
    for (int y = 0; y < 10; ++y)
      for (int z = 0; z < 10; ++z) tree.updateNode(octomap::point3d(x * 0.1f + 0.05f, y * 0.1f + 0.05f, z * 0.1f + 0.05f), true);
  const surfront::VoxelStore store = surfront::fromOctree(tree);
  std::printf("occupied %llu exposed %zu blocks %zu\n", static_cast<unsigned long long>(store.occupiedCount()),
              store.exposedVoxels().size(), store.blockCount());
  return store.occupiedCount() == 1000 ? 0 : 1;
}
