// libFuzzer target: the scan graph parser (the checks before anything is trusted, then the transform).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include <surfront/core/error.h>
#include <surfront/io/scan_graph.h>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  try {
    surfront::ScanGraphInfo info;
    const auto scans = surfront::parseScanGraph(bytes, "fuzz-input", &info);
    // What was accepted is what the counts said, with points (finite before the pose applied).
    if (scans.size() != info.nodes || scans.empty()) __builtin_trap();
    std::size_t points = 0;
    for (const auto& s : scans) {
      if (s.cloud.size() == 0) __builtin_trap();
      points += s.cloud.size();
    }
    if (points != info.points) __builtin_trap();
  } catch (const surfront::Error&) {
    // A clear error is the expected outcome for bad input.
  }
  return 0;
}
