#include <surfront/map/octomap_io.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <istream>
#include <limits>
#include <sstream>
#include <streambuf>
#include <vector>

#include <octomap/ColorOcTree.h>
#include <octomap/OcTreeStamped.h>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/core/timing.h>

namespace surfront {

namespace {

constexpr int kTreeDepth = 16;
// Depth whose nodes are exactly the 8^3 blocks: 2^(16-13) = 8 voxels per side.
constexpr int kBlockDepth = kTreeDepth - kBlockBits;
constexpr std::string_view kBinaryHeader = "# Octomap OcTree binary file";
constexpr std::string_view kFullHeader = "# Octomap OcTree file";

std::string humanBytes(double b) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"};
  int u = 0;
  while (b >= 1024.0 && u < 6) {
    b /= 1024.0;
    ++u;
  }
  std::ostringstream s;
  s.precision(b < 10 ? 2 : 0);
  s << std::fixed << b << ' ' << units[u];
  return s.str();
}

// Blocks covered by a leaf at `depth` (< kBlockDepth), or the one block a depth-13 node is.
std::uint64_t blocksOfNode(int depth, bool leaf) {
  if (depth == kBlockDepth) return 1;
  if (depth < kBlockDepth && leaf) return std::uint64_t{1} << (3 * (kBlockDepth - depth));
  return 0;
}

// A read-only streambuf over a byte range, so OctoMap can parse in place without a copy.
class SpanBuf : public std::streambuf {
 public:
  SpanBuf(const char* begin, std::size_t size) {
    char* b = const_cast<char*>(begin);
    setg(b, b, b + size);
  }
};

// Parses the text header. Returns the offset of the first data byte.
MapHeader parseHeader(std::string_view bytes, const std::string& path) {
  MapHeader h;
  auto first_line_is = [&](std::string_view head) {
    if (bytes.substr(0, head.size()) != head) return false;
    const std::size_t nl = bytes.find('\n');
    std::string_view line = bytes.substr(0, nl);
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.remove_suffix(1);
    return line == head;
  };
  if (bytes.empty()) throw IoError(path, "file is empty");
  if (first_line_is(kBinaryHeader)) {
    h.format = MapFormat::kBinary;
  } else if (first_line_is(kFullHeader)) {
    h.format = MapFormat::kFull;
  } else {
    throw IoError(path, "not an OctoMap file (the first line is neither '" + std::string(kBinaryHeader) +
                            "' nor '" + std::string(kFullHeader) + "')");
  }
  std::size_t pos = bytes.find('\n');
  bool have_id = false, have_res = false, have_size = false, have_data = false;
  while (pos != std::string_view::npos && pos + 1 <= bytes.size()) {
    const std::size_t start = pos + 1;
    const std::size_t nl = bytes.find('\n', start);
    if (nl == std::string_view::npos) break;  // a header line must end before the data
    std::string_view line = bytes.substr(start, nl - start);
    pos = nl;
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t'))
      line.remove_suffix(1);
    if (line.empty() || line.front() == '#') continue;
    const std::size_t sp = line.find_first_of(" \t");
    const std::string key(line.substr(0, sp));
    std::string value;
    if (sp != std::string_view::npos) {
      std::string_view v = line.substr(sp);
      while (!v.empty() && (v.front() == ' ' || v.front() == '\t')) v.remove_prefix(1);
      value = std::string(v);
    }
    if (key == "data") {
      h.data_offset = nl + 1;
      have_data = true;
      break;
    }
    if (key == "id") {
      if (value.empty()) throw IoError(path, "header line 'id' has no tree type");
      h.id = value;
      have_id = true;
    } else if (key == "res") {
      char* end = nullptr;
      const double r = std::strtod(value.c_str(), &end);
      if (value.empty() || end == value.c_str() || *end != '\0') {
        throw IoError(path, "header 'res' is not a number: '" + value + "'");
      }
      if (!std::isfinite(r) || !(r > 0.0)) {
        throw IoError(path, "header 'res' must be a finite positive resolution in metres, got '" + value + "'");
      }
      h.resolution_m = r;
      have_res = true;
    } else if (key == "size") {
      if (value.empty() || value.find_first_not_of("0123456789") != std::string::npos ||
          value.size() > 10) {
        throw IoError(path, "header 'size' is not a node count: '" + value + "'");
      }
      h.size = std::stoull(value);
      if (h.size > std::numeric_limits<unsigned>::max()) {
        throw IoError(path, "header 'size' " + value + " exceeds OctoMap's 32-bit node count");
      }
      have_size = true;
    }
    // OctoMap skips unknown keywords; so do we.
  }
  if (!have_data) throw IoError(path, "truncated header: no 'data' line");
  if (!have_id) throw IoError(path, "header has no 'id' line");
  if (!have_res) throw IoError(path, "header has no 'res' line");
  if (!have_size) throw IoError(path, "header has no 'size' line");
  return h;
}

// Walks .bt node records: each is 2 bytes of 2-bit child codes (01 occupied leaf, 10 free leaf,
// 11 inner node whose record follows depth-first, 00 absent).
void walkBinary(std::string_view data, MapHeader& h, const std::string& path) {
  struct Frame {
    int depth;
    std::uint16_t codes;
    int next;
  };
  std::size_t pos = 0;
  std::uint64_t nodes = 0;
  auto read_record = [&](int depth) -> std::uint16_t {
    if (pos + 2 > data.size()) {
      throw IoError(path, "truncated data: node record at byte " + std::to_string(h.data_offset + pos) +
                              " is missing (header says " + std::to_string(h.size) + " nodes, " +
                              std::to_string(nodes) + " read)");
    }
    const auto lo = static_cast<std::uint8_t>(data[pos]);
    const auto hi = static_cast<std::uint8_t>(data[pos + 1]);
    pos += 2;
    ++nodes;
    const std::uint16_t codes = static_cast<std::uint16_t>(lo | (hi << 8));
    if (codes == 0) {
      // An inner node without children: OctoMap turns it into a leaf (the root an occupied one).
      h.block_count += blocksOfNode(depth, true);
      ++h.leaf_count;
    } else {
      h.block_count += blocksOfNode(depth, false);
    }
    return codes;
  };
  std::vector<Frame> stack;
  stack.push_back({0, read_record(0), 0});
  while (!stack.empty()) {
    Frame& f = stack.back();
    if (f.next == 8) {
      stack.pop_back();
      continue;
    }
    const int i = f.next++;
    const int code = (f.codes >> (2 * i)) & 3;
    if (code == 0) continue;
    const int cd = f.depth + 1;
    if (code == 3) {
      if (cd >= kTreeDepth) {
        throw IoError(path, "corrupt data: a node at depth " + std::to_string(cd) +
                                " has children (the tree depth is 16)");
      }
      stack.push_back({cd, read_record(cd), 0});
    } else {
      ++nodes;
      ++h.leaf_count;
      h.block_count += blocksOfNode(cd, true);
    }
    if (nodes > h.size) {
      throw IoError(path, "header says " + std::to_string(h.size) + " nodes but the data holds more");
    }
  }
  if (nodes != h.size) {
    throw IoError(path, "header says " + std::to_string(h.size) + " nodes but the data holds " +
                            std::to_string(nodes));
  }
}

// Walks .ot node records: node data (value_bytes) then one byte of child-present bits, children
// following depth-first.
void walkFull(std::string_view data, std::size_t value_bytes, MapHeader& h, const std::string& path) {
  struct Frame {
    int depth;
    std::uint8_t children;
    int next;
  };
  std::size_t pos = 0;
  std::uint64_t nodes = 0;
  auto read_record = [&](int depth) -> std::uint8_t {
    if (pos + value_bytes + 1 > data.size()) {
      throw IoError(path, "truncated data: node record at byte " + std::to_string(h.data_offset + pos) +
                              " is missing (header says " + std::to_string(h.size) + " nodes, " +
                              std::to_string(nodes) + " read)");
    }
    const auto c = static_cast<std::uint8_t>(data[pos + value_bytes]);
    pos += value_bytes + 1;
    ++nodes;
    if (nodes > h.size) {
      throw IoError(path, "header says " + std::to_string(h.size) + " nodes but the data holds more");
    }
    if (c != 0 && depth >= kTreeDepth) {
      throw IoError(path, "corrupt data: a node at depth 16 has children (the tree depth is 16)");
    }
    h.block_count += blocksOfNode(depth, c == 0);
    if (c == 0) ++h.leaf_count;
    return c;
  };
  std::vector<Frame> stack;
  stack.push_back({0, read_record(0), 0});
  while (!stack.empty()) {
    Frame& f = stack.back();
    if (f.next == 8) {
      stack.pop_back();
      continue;
    }
    const int i = f.next++;
    if ((f.children >> i) & 1) {
      const int cd = f.depth + 1;
      stack.push_back({cd, read_record(cd), 0});
    }
  }
  if (nodes != h.size) {
    throw IoError(path, "header says " + std::to_string(h.size) + " nodes but the data holds " +
                            std::to_string(nodes));
  }
}

std::size_t fullValueBytes(const std::string& id) {
  if (id == "OcTree" || id == "OcTreeStamped") return sizeof(float);
  if (id == "ColorOcTree") return sizeof(float) + 3;
  return 0;
}

void checkBudget(std::uint64_t blocks, std::size_t budget, const std::string& what) {
  const double est = static_cast<double>(blocks) * static_cast<double>(estimateStoreBytes(1));
  if (est > static_cast<double>(budget)) {
    throw LimitError(what + " expands to " + std::to_string(blocks) + " blocks, an estimated " +
                     humanBytes(est) + ", over the memory budget of " +
                     humanBytes(static_cast<double>(budget)) + " (raise it with --max-memory)");
  }
}

// --- conversion -------------------------------------------------------------------------------

template <class NODE>
struct BlockSource {
  const NODE* node;
  int depth;
  std::array<std::uint32_t, 3> key;  // minimum corner key of the node's cube
  std::uint64_t first_block;
};

// Sets the bits of the cube [o, o + side) of a block.
void fillCube(VoxelBlock& b, int ox, int oy, int oz, int side, bool occupied) {
  std::uint64_t row = ((std::uint64_t{1} << side) - 1) << ox;
  std::uint64_t slice = 0;
  for (int y = oy; y < oy + side; ++y) slice |= row << (8 * y);
  for (int z = oz; z < oz + side; ++z) {
    b.known.words[z] |= slice;
    if (occupied) b.occupied.words[z] |= slice;
  }
}

template <class TREE, class NODE>
void expandIntoBlock(const TREE& tree, const NODE* node, int depth, int ox, int oy, int oz,
                     VoxelBlock& b) {
  const int side = 1 << (kTreeDepth - depth);
  if (!tree.nodeHasChildren(node)) {
    fillCube(b, ox, oy, oz, side, tree.isNodeOccupied(node));
    return;
  }
  const int h = side / 2;
  for (unsigned i = 0; i < 8; ++i) {
    if (!tree.nodeChildExists(node, i)) continue;
    expandIntoBlock(tree, tree.getNodeChild(node, i), depth + 1, ox + ((i & 1) ? h : 0),
                    oy + ((i & 2) ? h : 0), oz + ((i & 4) ? h : 0), b);
  }
}

template <class TREE>
VoxelStore convertTree(const TREE& tree, const ConvertOptions& options) {
  using NODE = typename TREE::NodeType;
  if (tree.getTreeDepth() != kTreeDepth) {
    throw ParameterError("octree depth is " + std::to_string(tree.getTreeDepth()) + ", expected 16");
  }
  VoxelStore store(tree.getResolution());
  const NODE* root = tree.getRoot();
  if (root == nullptr) {
    store.refreshExposed(options.threaded);
    return store;
  }
  // Phase 1 (serial, touches only depths 0..13): the nodes that map onto whole blocks, in
  // depth-first order, with the offset of their first block.
  std::vector<BlockSource<NODE>> sources;
  std::uint64_t total = 0;
  struct Item {
    const NODE* node;
    int depth;
    std::array<std::uint32_t, 3> key;
  };
  std::vector<Item> stack{{root, 0, {0, 0, 0}}};
  while (!stack.empty()) {
    const Item it = stack.back();
    stack.pop_back();
    const bool leaf = !tree.nodeHasChildren(it.node);
    if (it.depth == kBlockDepth || leaf) {
      sources.push_back({it.node, it.depth, it.key, total});
      total += blocksOfNode(it.depth, leaf || it.depth == kBlockDepth);
      if (total > (std::uint64_t{1} << 40)) break;  // the budget check below refuses it
      continue;
    }
    const std::uint32_t h = 1U << (kTreeDepth - it.depth - 1);
    for (int i = 7; i >= 0; --i) {
      if (!tree.nodeChildExists(it.node, static_cast<unsigned>(i))) continue;
      stack.push_back({tree.getNodeChild(it.node, static_cast<unsigned>(i)), it.depth + 1,
                       {it.key[0] + ((i & 1) ? h : 0), it.key[1] + ((i & 2) ? h : 0),
                        it.key[2] + ((i & 4) ? h : 0)}});
    }
  }
  checkBudget(total, options.max_memory_bytes, "the octree");

  // Phase 2 (parallel over sources): expand each into its blocks.
  std::vector<VoxelBlock> blocks(static_cast<std::size_t>(total));
  auto expand = [&](const BlockSource<NODE>& s) {
    const Index3 base_block((static_cast<int>(s.key[0]) - kOctomapKeyOffset) >> kBlockBits,
                            (static_cast<int>(s.key[1]) - kOctomapKeyOffset) >> kBlockBits,
                            (static_cast<int>(s.key[2]) - kOctomapKeyOffset) >> kBlockBits);
    if (s.depth == kBlockDepth) {
      VoxelBlock& b = blocks[s.first_block];
      b.index = base_block;
      expandIntoBlock(tree, s.node, kBlockDepth, 0, 0, 0, b);
      return;
    }
    const int n = 1 << (kBlockDepth - s.depth);
    const bool occ = tree.isNodeOccupied(s.node);
    std::size_t k = s.first_block;
    for (int z = 0; z < n; ++z)
      for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
          VoxelBlock& b = blocks[k++];
          b.index = base_block + Index3(x, y, z);
          b.known.fill();
          if (occ) b.occupied.fill();
        }
  };
  if (options.threaded) {
    parallelFor(tbb::blocked_range<std::size_t>(0, sources.size(), 64),
                [&](const tbb::blocked_range<std::size_t>& r) {
                  for (std::size_t i = r.begin(); i != r.end(); ++i) expand(sources[i]);
                });
  } else {
    for (const auto& s : sources) expand(s);
  }
  // Inner nodes of depth 13 whose children are all absent give empty blocks; drop them so the store
  // holds only blocks with known voxels.
  blocks.erase(std::remove_if(blocks.begin(), blocks.end(),
                              [](const VoxelBlock& b) { return !b.known.any(); }),
               blocks.end());
  store.adoptBlocks(std::move(blocks));
  store.refreshExposed(options.threaded);
  return store;
}

// --- encoding ---------------------------------------------------------------------------------

// Morton code of a block index shifted into [0, 2^13): x in the lowest bit, as OctoMap's child
// index (bit 0 x, bit 1 y, bit 2 z).
std::uint64_t mortonOfBlock(const Index3& b) {
  std::uint64_t m = 0;
  const std::uint32_t c[3] = {static_cast<std::uint32_t>(b.x() + 4096),
                              static_cast<std::uint32_t>(b.y() + 4096),
                              static_cast<std::uint32_t>(b.z() + 4096)};
  for (int bit = 12; bit >= 0; --bit)
    for (int a = 2; a >= 0; --a) m = (m << 1) | ((c[a] >> bit) & 1U);
  return m;
}

enum Code : std::uint8_t { kAbsent = 0, kOccupiedLeaf = 1, kFreeLeaf = 2, kInner = 3 };

// Codes of a cube [o, o+side) of a block's voxels.
Code cubeCode(const VoxelBlock& b, int ox, int oy, int oz, int side) {
  bool any_known = false, all_known = true, any_occ = false, all_occ = true;
  for (int z = oz; z < oz + side; ++z)
    for (int y = oy; y < oy + side; ++y)
      for (int x = ox; x < ox + side; ++x) {
        const int l = localIndex(x, y, z);
        const bool k = b.known.test(l), o = b.occupied.test(l);
        any_known |= k;
        all_known &= k;
        any_occ |= o;
        all_occ &= o;
      }
  if (!any_known) return kAbsent;
  if (all_known && all_occ) return kOccupiedLeaf;
  if (all_known && !any_occ) return kFreeLeaf;
  return kInner;
}

class BtEncoder {
 public:
  BtEncoder(const std::vector<const VoxelBlock*>& sorted, const std::vector<std::uint64_t>& morton,
            const std::vector<Code>& block_codes)
      : sorted_(sorted), morton_(morton), codes_(block_codes) {}

  std::string data;
  std::uint64_t nodes = 0;

  // Code of the node at `depth` (< 13) whose blocks are [lo, hi).
  Code rangeCode(std::size_t lo, std::size_t hi, int depth) const {
    if (lo == hi) return kAbsent;
    const std::uint64_t full = std::uint64_t{1} << (3 * (kBlockDepth - depth));
    const Code first = codes_[lo];
    if (first == kAbsent || first == kInner) return (first == kAbsent && allAbsent(lo, hi)) ? kAbsent : kInner;
    if (hi - lo != full) return kInner;
    for (std::size_t i = lo; i < hi; ++i)
      if (codes_[i] != first) return kInner;
    return first;
  }

  bool allAbsent(std::size_t lo, std::size_t hi) const {
    for (std::size_t i = lo; i < hi; ++i)
      if (codes_[i] != kAbsent) return false;
    return true;
  }

  // Writes the record of an inner node at depth (< 13) covering blocks [lo, hi), then its subtrees.
  void writeRange(std::size_t lo, std::size_t hi, int depth) {
    std::array<std::size_t, 9> cut{};
    cut[0] = lo;
    const int shift = 3 * (kBlockDepth - depth - 1);
    std::size_t p = lo;
    for (unsigned c = 0; c < 8; ++c) {
      while (p < hi && ((morton_[p] >> shift) & 7U) == c) ++p;
      cut[c + 1] = p;
    }
    std::array<Code, 8> codes{};
    for (int c = 0; c < 8; ++c) {
      codes[c] = (depth + 1 == kBlockDepth)
                     ? (cut[c] == cut[c + 1] ? kAbsent : codes_[cut[c]])
                     : rangeCode(cut[c], cut[c + 1], depth + 1);
    }
    emit(codes);
    for (int c = 0; c < 8; ++c) {
      if (codes[c] != kInner) continue;
      if (depth + 1 == kBlockDepth) {
        writeCube(*sorted_[cut[c]], 0, 0, 0, kBlockSide);
      } else {
        writeRange(cut[c], cut[c + 1], depth + 1);
      }
    }
  }

  // Writes the record of an inner cube of a block, then its subtrees.
  void writeCube(const VoxelBlock& b, int ox, int oy, int oz, int side) {
    const int h = side / 2;
    std::array<Code, 8> codes{};
    for (int c = 0; c < 8; ++c) {
      codes[c] = cubeCode(b, ox + ((c & 1) ? h : 0), oy + ((c & 2) ? h : 0), oz + ((c & 4) ? h : 0), h);
    }
    emit(codes);
    for (int c = 0; c < 8; ++c) {
      if (codes[c] == kInner) writeCube(b, ox + ((c & 1) ? h : 0), oy + ((c & 2) ? h : 0), oz + ((c & 4) ? h : 0), h);
    }
  }

 private:
  void emit(const std::array<Code, 8>& codes) {
    // Bit pair (2i, 2i+1) of the record: (1,0) free leaf, (0,1) occupied leaf, (1,1) inner.
    std::uint16_t bits = 0;
    for (int c = 0; c < 8; ++c) {
      std::uint16_t v = 0;
      switch (codes[c]) {
        case kAbsent: v = 0; break;
        case kFreeLeaf: v = 1; break;      // bit 2i set
        case kOccupiedLeaf: v = 2; break;  // bit 2i+1 set
        case kInner: v = 3; break;
      }
      bits |= static_cast<std::uint16_t>(v << (2 * c));
      if (codes[c] != kAbsent) ++nodes;
    }
    data.push_back(static_cast<char>(bits & 0xff));
    data.push_back(static_cast<char>(bits >> 8));
  }

  const std::vector<const VoxelBlock*>& sorted_;
  const std::vector<std::uint64_t>& morton_;
  const std::vector<Code>& codes_;
};

}  // namespace

std::size_t estimateStoreBytes(std::uint64_t blocks) {
  // A block, its hash bucket at robin_map's load factor, and its row of the neighbour table.
  constexpr std::size_t kPerBlock = sizeof(VoxelBlock) + 32 + 27 * sizeof(std::int32_t);
  return static_cast<std::size_t>(blocks) * kPerBlock;
}

MapHeader validateMapBytes(std::string_view bytes, const std::string& path) {
  MapHeader h = parseHeader(bytes, path);
  const std::string_view data = bytes.substr(h.data_offset);
  if (h.format == MapFormat::kBinary) {
    if (h.id != "OcTree" && h.id != "ColorOcTree" && h.id != "OcTreeStamped") {
      throw IoError(path, "unsupported tree type '" + h.id +
                              "' in a .bt file (surfront reads OcTree, ColorOcTree and OcTreeStamped)");
    }
    if (h.size > 0) {
      // Every node but the root is named by 2 bits of its parent's 2-byte record.
      if ((h.size - 1) > 4 * static_cast<std::uint64_t>(data.size())) {
        throw IoError(path, "truncated data: header says " + std::to_string(h.size) + " nodes but the " +
                                std::to_string(data.size()) + " data bytes cannot hold that many");
      }
      walkBinary(data, h, path);
    }
  } else {
    const std::size_t vb = fullValueBytes(h.id);
    if (vb == 0) {
      throw IoError(path, "unsupported tree type '" + h.id +
                              "' in a .ot file (surfront reads OcTree, ColorOcTree and OcTreeStamped)");
    }
    if (h.size > 0) {
      if (h.size > data.size() / (vb + 1)) {
        throw IoError(path, "truncated data: header says " + std::to_string(h.size) + " nodes but the " +
                                std::to_string(data.size()) + " data bytes cannot hold that many");
      }
      walkFull(data, vb, h, path);
    }
  }
  return h;
}

std::unique_ptr<octomap::AbstractOccupancyOcTree> readOctree(const std::string& path,
                                                             const LoadOptions& options,
                                                             MapHeader* header_out) {
  return readOctreeBytes(readFile(path), path, options, header_out);
}

std::unique_ptr<octomap::AbstractOccupancyOcTree> readOctreeBytes(std::string_view bytes,
                                                                  const std::string& path,
                                                                  const LoadOptions& options,
                                                                  MapHeader* header_out) {
  MapHeader h = validateMapBytes(bytes, path);
  checkBudget(h.block_count, options.max_memory_bytes, path + ": the map");
  SpanBuf buf(bytes.data() + h.data_offset, bytes.size() - h.data_offset);
  std::istream in(&buf);
  std::unique_ptr<octomap::AbstractOccupancyOcTree> tree;
  if (h.format == MapFormat::kBinary) {
    tree = std::make_unique<octomap::OcTree>(h.resolution_m);
    if (h.size > 0) tree->readBinaryData(in);
  } else {
    if (h.id == "OcTree") tree = std::make_unique<octomap::OcTree>(h.resolution_m);
    else if (h.id == "ColorOcTree") tree = std::make_unique<octomap::ColorOcTree>(h.resolution_m);
    else tree = std::make_unique<octomap::OcTreeStamped>(h.resolution_m);
    if (h.size > 0) tree->readData(in);
  }
  if (tree->size() != h.size) {
    throw IoError(path, "OctoMap read " + std::to_string(tree->size()) + " nodes, the header says " +
                            std::to_string(h.size));
  }
  if (header_out) *header_out = h;
  return tree;
}

VoxelStore fromOctree(const octomap::AbstractOccupancyOcTree& tree, const ConvertOptions& options) {
  if (const auto* t = dynamic_cast<const octomap::OcTree*>(&tree)) return convertTree(*t, options);
  if (const auto* t = dynamic_cast<const octomap::ColorOcTree*>(&tree)) return convertTree(*t, options);
  if (const auto* t = dynamic_cast<const octomap::OcTreeStamped*>(&tree)) return convertTree(*t, options);
  throw ParameterError("unsupported octree type '" + tree.getTreeType() +
                       "' (surfront converts OcTree, ColorOcTree and OcTreeStamped)");
}

std::string encodeBt(const VoxelStore& store) {
  std::vector<const VoxelBlock*> sorted;
  sorted.reserve(store.blockCount());
  for (const auto& b : store.blocks())
    if (b.known.any()) sorted.push_back(&b);
  std::vector<std::pair<std::uint64_t, const VoxelBlock*>> keyed;
  keyed.reserve(sorted.size());
  for (const auto* b : sorted) keyed.emplace_back(mortonOfBlock(b->index), b);
  std::sort(keyed.begin(), keyed.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<std::uint64_t> morton(keyed.size());
  std::vector<Code> codes(keyed.size());
  for (std::size_t i = 0; i < keyed.size(); ++i) {
    morton[i] = keyed[i].first;
    sorted[i] = keyed[i].second;
    const VoxelBlock& b = *sorted[i];
    codes[i] = b.known.all() ? (b.occupied.all() ? kOccupiedLeaf : (b.occupied.any() ? kInner : kFreeLeaf))
                             : kInner;
  }
  BtEncoder enc(sorted, morton, codes);
  if (!sorted.empty()) {
    ++enc.nodes;  // the root
    enc.writeRange(0, sorted.size(), 0);
  }
  std::ostringstream head;
  head << kBinaryHeader << "\n# written by surfront\nid OcTree\nsize " << enc.nodes << "\nres ";
  head.precision(17);
  head << store.resolution() << "\ndata\n";
  return head.str() + enc.data;
}

void writeBt(const VoxelStore& store, const std::string& path) {
  writeFileAtomic(path, encodeBt(store));
}

std::unique_ptr<octomap::OcTree> toOctree(const VoxelStore& store) {
  const std::string bytes = encodeBt(store);
  const MapHeader h = validateMapBytes(bytes, "<encoded store>");
  auto tree = std::make_unique<octomap::OcTree>(store.resolution());
  if (h.size > 0) {
    SpanBuf buf(bytes.data() + h.data_offset, bytes.size() - h.data_offset);
    std::istream in(&buf);
    tree->readBinaryData(in);
  }
  return tree;
}

LoadedMap loadMap(const std::string& path, const LoadOptions& options, bool threaded) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  MapHeader header;
  auto tree = readOctree(path, options, &header);
  const auto t1 = Clock::now();
  ConvertOptions co;
  co.threaded = threaded;
  co.max_memory_bytes = options.max_memory_bytes;
  VoxelStore store = fromOctree(*tree, co);
  const auto t2 = Clock::now();
  LoadedMap m{std::move(store), header.id,
              msBetween(t0, t1), msBetween(t1, t2)};
  return m;
}

}  // namespace surfront
