// Test helpers: real-data paths, serial references, scene builders.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <surfront/map/voxel_store.h>

namespace surfront::test {

// Path of a file in the real-data folder (SURFRONT_DATA_DIR, docs/design.md §9), or "" when missing.
// Missing data skips the test with a message, unless SURFRONT_REQUIRE_DATA=1 (set by .ci/run), when it
// fails.
std::string dataPath(const std::string& relative);
#define SURFRONT_DATA_OR_SKIP(var, relative)                                                   \
  const std::string var = ::surfront::test::dataPath(relative);                                \
  if (var.empty()) {                                                                            \
    if (::surfront::test::dataRequired()) FAIL() << "missing required test data: " << relative; \
    GTEST_SKIP() << "test data not found: " << relative << " (../shared/data beside the repo)"; \
  }
bool dataRequired();

// The four real maps in the data folder's maps/.
std::vector<std::string> realMapNames();
// The real maps a test should run on: all four, or the comma-separated subset of them named by
// SURFRONT_TEST_MAPS (scripts/sanitize and scripts/tsan run their instrumented, slower suites on fewer
// maps; the plain suite always runs all four). A name that is not a real map fails the test.
std::vector<std::string> selectedRealMapNames();
bool realMapSelected(const std::string& name);
// The number of random rays per real map for the ray-cast agreement tests: `full`, or
// SURFRONT_TEST_RAYS when set (scripts/tsan casts fewer under ThreadSanitizer, where the point is the
// parallel batch code, not the agreement statistics; the plain suite always casts `full`). A value
// that is not a positive count fails the test.
std::size_t realMapRayCount(std::size_t full);
// In a test parameterised over realMapNames(): skips a map that SURFRONT_TEST_MAPS leaves out.
#define SURFRONT_SKIP_UNSELECTED_MAP(name)                                          \
  if (!::surfront::test::realMapSelected(name)) {                                   \
    GTEST_SKIP() << name << " is not in SURFRONT_TEST_MAPS";                        \
  }

// Serial reference of the conversion: every leaf of the tree from OctoMap's own leaf iterator,
// expanded with fillBox.
VoxelStore referenceStoreFromLeaves(const octomap::OcTree& tree);

struct LeafCounts {
  std::uint64_t occupied = 0;
  std::uint64_t free = 0;
};
// Voxel counts at full resolution from OctoMap's leaves.
LeafCounts referenceCounts(const octomap::OcTree& tree);

// Serial reference of the exposed voxel list, in the store's order.
std::vector<Index3> referenceExposed(const VoxelStore& store);

// A temporary directory removed at destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const std::string& path() const { return path_; }
  [[nodiscard]] std::string file(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

void writeBytes(const std::string& path, const std::string& bytes);
// Number of '\n' in s (the lines of a command's output).
int lineCount(const std::string& s);

// Runs a shell command; returns its exit status, stdout and stderr.
struct RunResult {
  int status = -1;
  std::string out;
  std::string err;
};
RunResult run(const std::string& command);

// Sends this process's stderr to /dev/null while it lives. OctoMap prints a warning for every ray
// that reaches the edge of its key range; tests that cast such rays on purpose discard the noise.
class QuietStderr {
 public:
  QuietStderr();
  ~QuietStderr();
  QuietStderr(const QuietStderr&) = delete;
  QuietStderr& operator=(const QuietStderr&) = delete;

 private:
  int saved_ = -1;
};
// The built surfront binary.
std::string cliPath();

}  // namespace surfront::test
