// libFuzzer target: the ray-file parser of `surfront raycast`.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include <surfront/core/error.h>
#include <surfront/io/ray_file.h>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const auto rays = surfront::parseRays(std::string_view(reinterpret_cast<const char*>(data), size), "fuzz-input");
    for (const auto& r : rays) {
      if (!r.origin.allFinite() || !r.direction.allFinite() || !std::isfinite(r.max_range)) __builtin_trap();
    }
  } catch (const surfront::Error&) {
  }
  return 0;
}
