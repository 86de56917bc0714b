// Ray files for `surfront raycast`: one ray per line, `ox oy oz dx dy dz max_range`.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include <surfront/visibility/ray_query.h>

namespace surfront {

// Parses ray lines: seven whitespace-separated finite numbers each (max_range <= 0: unlimited); blank
// lines and lines starting with '#' are skipped. Throws IoError naming `path` and the line of anything
// else.
[[nodiscard]] std::vector<RayQuery> parseRays(std::string_view text, const std::string& path);

// Reads the file (readFile) and parses it (parseRays); throws IoError naming `path` either way.
[[nodiscard]] std::vector<RayQuery> readRayFile(const std::string& path);

}  // namespace surfront
