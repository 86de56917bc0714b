// OctoMap files and trees <-> VoxelStore.
//
// Reading goes through the OctoMap library, but every file is first checked by a walk over its bytes
// that allocates nothing the file describes: a bad, truncated or hostile file gets an IoError naming
// the file and what is wrong, and a map too big for the memory budget a LimitError with its estimated
// size, before anything is allocated for it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include <octomap/AbstractOccupancyOcTree.h>
#include <octomap/OcTree.h>

#include <surfront/map/voxel_store.h>

namespace surfront {

// Default memory budget for one map's VoxelStore: 4 GiB, a sixth of a 24 GiB robot computer, far
// above the 0.2 m, 292 m fr_campus map (tens of MB) yet refusing a hostile 2-byte "all free" file.
inline constexpr std::size_t kDefaultMaxMemoryBytes = std::size_t{4} << 30;

enum class MapFormat { kBinary, kFull };  // .bt (occupancy bits) or .ot (full node data)

// What validateMapBytes learnt about a map file: its header and the counts of its checked data.
struct MapHeader {
  MapFormat format = MapFormat::kBinary;
  std::string id;                 // tree type named in the header
  double resolution_m = 0.0;
  std::uint64_t size = 0;         // node count stated by the header (and checked against the data)
  std::size_t data_offset = 0;    // byte offset of the node data
  std::uint64_t block_count = 0;  // exact number of 8^3 blocks the map expands to
  std::uint64_t leaf_count = 0;   // leaves in the data (pruned ones counted once)
};

// Bytes a VoxelStore of `blocks` blocks takes (blocks and hash table).
[[nodiscard]] std::size_t estimateStoreBytes(std::uint64_t blocks);

// Checks the bytes of a .bt or .ot file (the format is taken from the first line). Throws IoError
// naming `path` for anything OctoMap's reader would misread.
[[nodiscard]] MapHeader validateMapBytes(std::string_view bytes, const std::string& path);

// Limits of reading a map file.
struct LoadOptions {
  std::size_t max_memory_bytes = kDefaultMaxMemoryBytes;  // budget for the map's expanded VoxelStore
};

// Reads a .bt or .ot file through OctoMap. .bt files give an octomap::OcTree whatever their header id
// (OcTree, ColorOcTree, OcTreeStamped: the binary format holds occupancy only); .ot files give the
// tree type of their header (OcTree, ColorOcTree or OcTreeStamped). The bytes are checked first
// (validateMapBytes): IoError naming `path` for an unreadable or bad file, LimitError when the map
// would expand beyond options.max_memory_bytes. `header`, when given, receives the checked header.
[[nodiscard]] std::unique_ptr<octomap::AbstractOccupancyOcTree> readOctree(
    const std::string& path, const LoadOptions& options = {}, MapHeader* header = nullptr);

// readOctree on bytes already in memory; `name` stands for the file in error messages.
[[nodiscard]] std::unique_ptr<octomap::AbstractOccupancyOcTree> readOctreeBytes(
    std::string_view bytes, const std::string& name, const LoadOptions& options = {},
    MapHeader* header = nullptr);

// How fromOctree expands a tree.
struct ConvertOptions {
  bool threaded = true;
  std::size_t max_memory_bytes = kDefaultMaxMemoryBytes;  // budget for the resulting store
};

// Expands the tree's leaves (pruned ones included) into a store, in parallel over subtrees. The block
// order is the tree's depth-first order, so the store is the same for any thread count. Accepts
// OcTree, ColorOcTree and OcTreeStamped (ParameterError for another type or a tree depth other than
// 16); computes the exposed voxels. LimitError when the store would exceed options.max_memory_bytes.
[[nodiscard]] VoxelStore fromOctree(const octomap::AbstractOccupancyOcTree& tree,
                                    const ConvertOptions& options = {});

// The .bt encoding of a store (maximum-likelihood occupancy, uniform regions pruned).
[[nodiscard]] std::string encodeBt(const VoxelStore& store);
// Writes the store as a .bt file (encodeBt), atomically. Throws IoError naming the path when it cannot.
void writeBt(const VoxelStore& store, const std::string& path);
// An octomap::OcTree with the store's occupancy.
[[nodiscard]] std::unique_ptr<octomap::OcTree> toOctree(const VoxelStore& store);

// A map file loaded into a store, with the time each step took.
struct LoadedMap {
  VoxelStore store;
  std::string tree_type;
  double load_ms = 0.0;     // reading, validating and OctoMap's parse
  double convert_ms = 0.0;  // fromOctree, exposed voxels included
};

// readOctree + fromOctree (with the same budget) and their times; their errors.
[[nodiscard]] LoadedMap loadMap(const std::string& path, const LoadOptions& options = {},
                                bool threaded = true);

}  // namespace surfront
