// libFuzzer target: the Gazebo SDF world reader (XML, poses, numbers, geometry, includes) from memory.
// URIs resolve against a folder that does not exist, so every mesh and include is a clean "not found"
// and no input can make the target read files; what is fuzzed is the SDF walk itself.
#include <cstddef>
#include <cstdint>
#include <string>

#include <surfront/core/error.h>
#include <surfront/io/world_loader.h>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string xml(reinterpret_cast<const char*>(data), size);
  for (const bool skip_planes : {true, false}) {
    surfront::WorldLoadOptions options;
    options.skip_ground_plane = skip_planes;
    options.start = surfront::WorldStart{};  // the start search is not the reader: keep inputs fast
    try {
      const surfront::World w =
          surfront::loadSdfWorldFromString(xml, "/nonexistent/surfront-fuzz/worlds", options, "fuzz-input");
      // An accepted world is finite geometry with a region.
      if (w.mesh.empty() || w.region.isEmpty()) __builtin_trap();
      for (const auto& t : w.mesh.triangles) {
        for (const std::uint32_t i : t) {
          if (i >= w.mesh.vertices.size() || !w.mesh.vertices[i].allFinite()) __builtin_trap();
        }
      }
    } catch (const surfront::Error&) {
      // A clear error is the expected outcome for bad input.
    }
  }
  return 0;
}
