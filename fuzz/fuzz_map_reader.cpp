// libFuzzer target: the .bt/.ot reader (validation walk, OctoMap's parse, conversion to a store).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include <surfront/core/error.h>
#include <surfront/map/octomap_io.h>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  surfront::LoadOptions options;
  // Keep each input's expansion small: a few hundred bytes can describe a tree that fills its budget,
  // and the conversion's loops carry libFuzzer's comparison callbacks (CMakeLists.txt), so a large
  // budget lets single small inputs expand for long enough to stall the fuzzer. 1 MiB (about 2,600
  // blocks) keeps every input short while every reader path stays reachable.
  options.max_memory_bytes = std::size_t{1} << 20;
  try {
    const auto tree = surfront::readOctreeBytes(bytes, "fuzz-input", options);
    surfront::ConvertOptions co;
    co.max_memory_bytes = options.max_memory_bytes;
    const surfront::VoxelStore store = surfront::fromOctree(*tree, co);
    // The round trip must hold for anything that was accepted.
    const std::string bt = surfront::encodeBt(store);
    const auto back = surfront::readOctreeBytes(bt, "fuzz-roundtrip", options);
    if (!surfront::fromOctree(*back, co).sameStates(store)) __builtin_trap();
  } catch (const surfront::Error&) {
    // A clear error is the expected outcome for bad input.
  }
  return 0;
}
