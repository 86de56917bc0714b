// Shared by the benchmark binaries: the short mode CI runs, real-map paths, and a cache of loaded
// stores (benchmark inputs are loaded once and kept frozen).
#pragma once

#include <cstdlib>
#include <map>
#include <memory>
#include <string>

#include <surfront/map/octomap_io.h>

namespace surfront::bench {

// SURFRONT_BENCH_SHORT=1: fewer iterations and smaller inputs, so CI prints the figures in seconds.
inline bool shortMode() {
  const char* v = std::getenv("SURFRONT_BENCH_SHORT");
  return v != nullptr && std::string(v) == "1";
}

// A file of the shared data folder, by its path there; SURFRONT_DATA_DIR in the environment
// overrides the folder configured at build time.
inline std::string dataPath(const std::string& relative) {
  const char* env = std::getenv("SURFRONT_DATA_DIR");
  return std::string(env != nullptr ? env : SURFRONT_DATA_DIR) + "/" + relative;
}

// A real map of the data folder's maps/.
inline std::string mapPath(const std::string& name) { return dataPath("maps/" + name); }

// The store of a real map, loaded on first use; nullptr when the map cannot be read.
inline const VoxelStore* loadedStore(const std::string& name) {
  static std::map<std::string, std::unique_ptr<VoxelStore>> cache;
  auto it = cache.find(name);
  if (it == cache.end()) {
    std::unique_ptr<VoxelStore> s;
    try {
      s = std::make_unique<VoxelStore>(std::move(loadMap(mapPath(name)).store));
    } catch (const std::exception&) {
    }
    it = cache.emplace(name, std::move(s)).first;
  }
  return it->second.get();
}

}  // namespace surfront::bench
