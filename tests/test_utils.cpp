#include "test_utils.h"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace surfront::test {

namespace fs = std::filesystem;

bool dataRequired() {
  const char* v = std::getenv("SURFRONT_REQUIRE_DATA");
  return v != nullptr && std::string(v) == "1";
}

std::string dataPath(const std::string& relative) {
  const char* env = std::getenv("SURFRONT_DATA_DIR");
  const fs::path root = env ? fs::path(env) : fs::path(SURFRONT_DATA_DIR);
  const fs::path p = root / relative;
  return fs::exists(p) ? p.string() : std::string();
}

std::vector<std::string> realMapNames() {
  return {"geb079.bt", "fr_078_tidyup.bt", "freiburg1_360.bt", "fr_campus.bt"};
}

std::vector<std::string> selectedRealMapNames() {
  const std::vector<std::string> all = realMapNames();
  const char* env = std::getenv("SURFRONT_TEST_MAPS");
  if (env == nullptr || *env == '\0') return all;
  std::vector<std::string> chosen;
  std::stringstream list(env);
  for (std::string name; std::getline(list, name, ',');) {
    if (std::find(all.begin(), all.end(), name) == all.end()) {
      ADD_FAILURE() << "SURFRONT_TEST_MAPS names " << name << ", which is not one of the real maps";
      continue;
    }
    chosen.push_back(name);
  }
  return chosen;
}

bool realMapSelected(const std::string& name) {
  const std::vector<std::string> chosen = selectedRealMapNames();
  return std::find(chosen.begin(), chosen.end(), name) != chosen.end();
}

std::size_t realMapRayCount(std::size_t full) {
  const char* env = std::getenv("SURFRONT_TEST_RAYS");
  if (env == nullptr || *env == '\0') return full;
  char* end = nullptr;
  const unsigned long long n = std::strtoull(env, &end, 10);
  if (*end != '\0' || n == 0 || env[0] == '-') {
    ADD_FAILURE() << "SURFRONT_TEST_RAYS must be a positive count, got '" << env << "'";
    return full;
  }
  return static_cast<std::size_t>(n);
}

VoxelStore referenceStoreFromLeaves(const octomap::OcTree& tree) {
  VoxelStore store(tree.getResolution());
  const unsigned depth = tree.getTreeDepth();
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    const int side = 1 << (depth - it.getDepth());
    // getIndexKey() is the key of the leaf's minimum corner.
    const octomap::OcTreeKey k = it.getIndexKey();
    const Index3 lo(static_cast<int>(k[0]) - kOctomapKeyOffset, static_cast<int>(k[1]) - kOctomapKeyOffset,
                    static_cast<int>(k[2]) - kOctomapKeyOffset);
    store.fillBox(lo, lo + Index3::Constant(side - 1),
                  tree.isNodeOccupied(*it) ? VoxelState::kOccupied : VoxelState::kFree);
  }
  store.refreshExposed(false);
  return store;
}

LeafCounts referenceCounts(const octomap::OcTree& tree) {
  LeafCounts c;
  const unsigned depth = tree.getTreeDepth();
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    const std::uint64_t side = std::uint64_t{1} << (depth - it.getDepth());
    (tree.isNodeOccupied(*it) ? c.occupied : c.free) += side * side * side;
  }
  return c;
}

std::vector<Index3> referenceExposed(const VoxelStore& store) {
  std::vector<Index3> out;
  for (const auto& b : store.blocks()) {
    for (int l = 0; l < kBlockVoxels; ++l) {
      if (!b.occupied.test(l)) continue;
      const Index3 v = b.voxelIndex(l);
      for (int i = 0; i < 6; ++i) {
        const auto& o = kNeighborOffsets[i];
        if (store.state(v + Index3(o[0], o[1], o[2])) != VoxelState::kOccupied) {
          out.push_back(v);
          break;
        }
      }
    }
  }
  return out;
}

TempDir::TempDir() {
  std::string tmpl = (fs::temp_directory_path() / "surfront_test_XXXXXX").string();
  std::vector<char> buf(tmpl.begin(), tmpl.end());
  buf.push_back('\0');
  if (::mkdtemp(buf.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
  path_ = buf.data();
}

TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path_, ec);
}

void writeBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

RunResult run(const std::string& command) {
  TempDir d;
  const std::string o = d.file("out"), e = d.file("err");
  const std::string full = command + " >" + o + " 2>" + e + " </dev/null";
  const int raw = std::system(full.c_str());
  RunResult r;
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  auto slurp = [](const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  };
  r.out = slurp(o);
  r.err = slurp(e);
  return r;
}

std::string cliPath() { return SURFRONT_CLI; }

int lineCount(const std::string& s) {
  int n = 0;
  for (char c : s) n += (c == '\n');
  return n;
}

QuietStderr::QuietStderr() {
  std::fflush(stderr);
  saved_ = dup(2);
  const int null_fd = open("/dev/null", O_WRONLY);
  if (null_fd >= 0) {
    dup2(null_fd, 2);
    close(null_fd);
  }
}

QuietStderr::~QuietStderr() {
  std::fflush(stderr);
  if (saved_ >= 0) {
    dup2(saved_, 2);
    close(saved_);
  }
}

}  // namespace surfront::test
