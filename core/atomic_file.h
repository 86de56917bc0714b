// Atomic file output: write to a temporary file in the target's directory, then rename it into place,
// so a reader (or a run killed mid-write) never sees a half-written file.
#pragma once

#include <string>
#include <string_view>

namespace surfront {

// Replaces `path` with `data`. Throws IoError naming the path when it cannot.
void writeFileAtomic(const std::string& path, std::string_view data);

// Reads a whole regular file. Throws IoError for a missing file, a directory or a read failure.
[[nodiscard]] std::string readFile(const std::string& path);

}  // namespace surfront
