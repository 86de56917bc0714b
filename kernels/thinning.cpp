#include <surfront/kernels/thinning.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <span>
#include <string>
#include <vector>

#include <tbb/blocked_range.h>

#include <surfront/core/error.h>
#include <surfront/core/parallel.h>
#include <surfront/kernels/internal/neighbor_index.h>

namespace surfront {

namespace {

// Beyond this |n_z| the projection of +z onto the tangent plane is too short to define an axis
// reliably; +x is used instead (floors and ceilings).
constexpr float kVerticalNormalCos = 0.9f;
// Chunk of voxels per task: the per-voxel work is ~30 bit operations, so chunks must be large for
// scheduling not to dominate.
constexpr std::size_t kThinningGrain = 1024;
constexpr ThinningGrid kCentreBit = 1u << 4;

constexpr int cellBit(int a, int b) { return (b + 1) * 3 + (a + 1); }

// A projected offset rounded half away from zero and clamped to [-1, 1]: the same as
// clamp(lround(x), -1, 1), without the library call (twice per neighbour).
constexpr int roundToCell(float x) { return (x >= 0.5f ? 1 : 0) - (x <= -0.5f ? 1 : 0); }

// Grid rows are written top (b = +1) to bottom (b = -1), left (a = -1) to right; '1' hit, '0' miss.
ThinningElement elementFromRows(const char* top, const char* mid, const char* bottom) {
  ThinningElement e;
  const char* rows[3] = {top, mid, bottom};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      const ThinningGrid bit = static_cast<ThinningGrid>(1u << cellBit(c - 1, 1 - r));
      if (rows[r][c] == '1') e.hit |= bit;
      if (rows[r][c] == '0') e.miss |= bit;
    }
  }
  return e;
}

// Rotation by 90 degrees counter-clockwise: the cell (a, b) moves to (-b, a).
ThinningGrid rotateGrid(ThinningGrid g) {
  ThinningGrid out = 0;
  for (int b = -1; b <= 1; ++b)
    for (int a = -1; a <= 1; ++a)
      if (g & (1u << cellBit(a, b))) out |= static_cast<ThinningGrid>(1u << cellBit(-b, a));
  return out;
}

std::array<ThinningElement, 8> makeElements() {
  std::array<ThinningElement, 8> out;
  ThinningElement b1 = elementFromRows("000", ".1.", "111");
  ThinningElement b2 = elementFromRows(".00", "110", ".1.");
  for (int r = 0; r < 4; ++r) {
    out[2 * r] = b1;
    out[2 * r + 1] = b2;
    b1 = {rotateGrid(b1.hit), rotateGrid(b1.miss)};
    b2 = {rotateGrid(b2.hit), rotateGrid(b2.miss)};
  }
  return out;
}

// Per voxel, its frontier 26-neighbours (positions in the set) and the grid cell each projects to,
// in flat arrays: voxel i's are entries [begin[i], begin[i + 1]). A voxel without a normal has none.
// A few entries per voxel, so the sub-passes' scattered reads of neighbours' hoods stay in cache.
struct Hoods {
  std::vector<std::uint32_t> begin;  // n + 1
  std::vector<std::int32_t> index;
  std::vector<std::uint8_t> cell;

  struct View {
    const std::int32_t* index;
    const std::uint8_t* cell;
    int count;
  };
  [[nodiscard]] View of(std::size_t i) const {
    return {index.data() + begin[i], cell.data() + begin[i], static_cast<int>(begin[i + 1] - begin[i])};
  }
};

// Components per task when components are thinned in parallel: most are a few voxels.
constexpr std::size_t kComponentGrain = 16;

// Below this many voxels a loop over the voxels runs on the calling thread: waking the pool would cost
// more than the loop.
constexpr std::size_t kThinningSerialBelow = 4 * kThinningGrain;

template <class Body>
void forEachVoxel(std::size_t n, bool threaded, const Body& body) {
  if (!threaded || n < kThinningSerialBelow) {
    for (std::size_t i = 0; i < n; ++i) body(i);
    return;
  }
  parallelFor(tbb::blocked_range<std::size_t>(0, n, kThinningGrain),
              [&](const tbb::blocked_range<std::size_t>& r) {
                for (std::size_t i = r.begin(); i != r.end(); ++i) body(i);
              });
}

}  // namespace

void validateThinningParams(const ThinningParams& params) {
  if (params.max_passes < 1) {
    throw ParameterError("thinning.max_passes must be at least 1, got " +
                         std::to_string(params.max_passes));
  }
}

const std::array<ThinningElement, 8>& thinningElements() {
  static const std::array<ThinningElement, 8> elements = makeElements();
  return elements;
}

void tangentFrame(const Eigen::Vector3f& n, Eigen::Vector3f* u, Eigen::Vector3f* w) {
  const Eigen::Vector3f ref =
      std::abs(n.z()) > kVerticalNormalCos ? Eigen::Vector3f::UnitX() : Eigen::Vector3f::UnitZ();
  *u = (ref - ref.dot(n) * n).normalized();
  *w = n.cross(*u);
}

int thinningCell(const Eigen::Vector3f& d, const Eigen::Vector3f& u, const Eigen::Vector3f& w) {
  return cellBit(roundToCell(d.dot(u)), roundToCell(d.dot(w)));
}

VoxelSet thinFrontier(const VoxelSet& frontier, const ThinningParams& params, bool threaded) {
  validateThinningParams(params);
  if (frontier.normals.size() != frontier.voxels.size()) {
    throw ParameterError("thinFrontier: frontier.normals must be aligned with frontier.voxels");
  }
  const std::size_t n = frontier.voxels.size();
  const NeighborIndex index(frontier.voxels, threaded);

  // Neighbours and their cells never change (the frame depends on the voxel's own normal only), so
  // they are found once; the sub-passes then only test liveness bits.
  Hoods hoods;
  std::vector<std::uint8_t> has_normal(n, 0);
  hoods.begin.assign(n + 1, 0);
  forEachVoxel(n, threaded, [&](std::size_t i) {
    has_normal[i] = frontier.normals[i].squaredNorm() > 0.5f ? 1 : 0;
    if (has_normal[i]) hoods.begin[i + 1] = static_cast<std::uint32_t>(std::popcount(index.neighborMask(i)));
  });
  for (std::size_t i = 0; i < n; ++i) hoods.begin[i + 1] += hoods.begin[i];
  hoods.index.resize(hoods.begin[n]);
  hoods.cell.resize(hoods.begin[n]);
  // A voxel with a stacked neighbour above it, i.e. on its open side along the normal.
  std::vector<std::uint8_t> covered(n, 0);
  std::vector<Eigen::Vector3f> frame_u(n, Eigen::Vector3f::Zero()),
      frame_w(n, Eigen::Vector3f::Zero());
  forEachVoxel(n, threaded, [&](std::size_t i) {
    if (!has_normal[i]) return;
    const Eigen::Vector3f nn = frontier.normals[i].normalized();
    Eigen::Vector3f& u = frame_u[i];
    Eigen::Vector3f& w = frame_w[i];
    tangentFrame(nn, &u, &w);
    std::uint32_t at = hoods.begin[i];
    index.forEachNeighbor(i, [&](int k, std::size_t j) {
      const auto& o = kNeighborOffsets[k];
      const Eigen::Vector3f d(static_cast<float>(o[0]), static_cast<float>(o[1]),
                              static_cast<float>(o[2]));
      const auto cell = static_cast<std::uint8_t>(thinningCell(d, u, w));
      hoods.index[at] = static_cast<std::int32_t>(j);
      hoods.cell[at] = cell;
      if (cell == 4 && d.dot(nn) > 0.0f) covered[i] = 1;
      ++at;
    });
  });

  std::vector<std::uint8_t> alive(n, 1);
  // Each voxel's grid is kept up to date as voxels go, instead of being rebuilt from its hood at every
  // judgement: per cell the number of live neighbours projecting into it (several may: a stack along
  // the normal), and the grid's bit set while that number is not zero.
  std::vector<std::array<std::uint8_t, 9>> cell_count(n);
  std::vector<ThinningGrid> grids(n, kCentreBit);
  forEachVoxel(n, threaded, [&](std::size_t i) {
    const Hoods::View h = hoods.of(i);
    cell_count[i].fill(0);
    for (int k = 0; k < h.count; ++k) {
      ++cell_count[i][h.cell[k]];
      grids[i] |= static_cast<ThinningGrid>(1u << h.cell[k]);
    }
  });
  // Voxel r leaves the grids of its neighbours (those with a normal hold it in their hoods).
  const auto removeFromGrids = [&](std::uint32_t r) {
    const Hoods::View h = hoods.of(r);
    for (int k = 0; k < h.count; ++k) {
      const auto j = static_cast<std::size_t>(h.index[k]);
      if (!has_normal[j]) continue;
      const Hoods::View hj = hoods.of(j);
      for (int q = 0; q < hj.count; ++q) {
        if (hj.index[q] != static_cast<std::int32_t>(r)) continue;
        const std::uint8_t c = hj.cell[q];
        // The centre cell stays set: it is the voxel itself.
        if (--cell_count[j][c] == 0 && (1u << c) != kCentreBit) grids[j] &= static_cast<ThinningGrid>(~(1u << c));
        break;
      }
    }
  };
  // A voxel's verdicts depend only on voxels with a normal in its hood, and a voxel without one never
  // changes, so the connected components of the voxels with a normal (joined through their hoods) thin
  // independently: each runs the passes below on its own, and together they give exactly what one
  // run over all voxels gives (a component whose pass removes nothing is done; the others' passes
  // would leave it as it is). Components are many and small, so they are thinned in parallel and
  // each on one thread.
  // One spare entry: the search writes every neighbour at the end and counts it only when it is new.
  std::vector<std::uint32_t> component_begin{0}, component_voxels(n + 1);
  {
    // Breadth first through the hoods, without a branch on whether a neighbour is new: which it is
    // does not follow any pattern, so such a branch would be mispredicted often.
    std::vector<std::uint8_t> seen(n, 0);
    std::size_t size = 0;
    for (std::size_t s = 0; s < n; ++s) {
      if (!has_normal[s] || seen[s]) continue;
      seen[s] = 1;
      std::size_t head = size;
      component_voxels[size++] = static_cast<std::uint32_t>(s);
      for (; head < size; ++head) {
        const Hoods::View h = hoods.of(component_voxels[head]);
        for (int k = 0; k < h.count; ++k) {
          const auto j = static_cast<std::uint32_t>(h.index[k]);
          const std::uint8_t take = has_normal[j] & static_cast<std::uint8_t>(seen[j] ^ 1U);
          seen[j] = 1;  // harmless for a voxel without a normal: it is never a seed
          component_voxels[size] = j;
          size += take;
        }
      }
      component_begin.push_back(static_cast<std::uint32_t>(size));
    }
  }
  const std::size_t kinds = thinningElements().size() + (params.remove_stacked ? 1 : 0);
  std::vector<std::uint32_t> stamp(n, 0);
  // Per task: the lists of one component's run, reused from component to component.
  struct Scratch {
    std::vector<std::vector<std::uint32_t>> removed_in;  // by sub-pass modulo kinds
    std::vector<std::uint32_t> candidates;
  };
  const auto thinComponent = [&](std::span<const std::uint32_t> members, Scratch& scratch) {
    // A sub-pass judges each voxel on the liveness of its neighbours only, so a voxel whose neighbours
    // are unchanged since the last sub-pass of the same kind (one pass earlier), which kept it, keeps
    // it again and is not judged: after the first pass, only the neighbours of the voxels removed in
    // the last `kinds` sub-passes are.
    std::vector<std::vector<std::uint32_t>>& removed_in = scratch.removed_in;
    removed_in.resize(kinds);
    for (auto& r : removed_in) r.clear();
    std::vector<std::uint32_t>& candidates = scratch.candidates;
    std::size_t sub_pass = 0;
    // The voxels the current sub-pass judges: in the first pass every voxel of the component, later
    // the live neighbours of the voxels removed since the last sub-pass of the same kind.
    const auto judged = [&]() -> std::span<const std::uint32_t> {
      if (sub_pass < kinds) return members;
      // A removed voxel has a normal, so its hood holds all its neighbours, and every voxel whose
      // hood holds it is among them. Stamps are sub-pass numbers plus one, to drop repeats.
      candidates.clear();
      const auto mark = static_cast<std::uint32_t>(sub_pass + 1);
      for (const auto& removed : removed_in)
        for (std::uint32_t r : removed) {
          const Hoods::View h = hoods.of(r);
          for (int k = 0; k < h.count; ++k) {
            const auto j = static_cast<std::uint32_t>(h.index[k]);
            if (stamp[j] == mark || !alive[j] || !has_normal[j]) continue;
            stamp[j] = mark;
            candidates.push_back(j);
          }
        }
      return candidates;
    };
    // Ends a sub-pass whose verdicts are in removed_in[sub_pass % kinds]: they all go at once.
    const auto finishSubPass = [&]() {
      const std::vector<std::uint32_t>& removed = removed_in[sub_pass % kinds];
      for (std::uint32_t r : removed) {
        alive[r] = 0;
        removeFromGrids(r);
      }
      ++sub_pass;
      return !removed.empty();
    };
    // A sub-pass removes the live judged voxels that `remove` selects, all at once at its end, so each
    // is judged on the liveness before it. The judged list is gathered before this sub-pass's slot of
    // removed_in is reused: it still holds the voxels removed `kinds` sub-passes ago.
    const auto subPass = [&](const auto& remove) {
      const std::span<const std::uint32_t> list = judged();
      std::vector<std::uint32_t>& removed = removed_in[sub_pass % kinds];
      removed.clear();
      for (const std::uint32_t i : list)
        if (alive[i] && remove(i)) removed.push_back(i);
      return finishSubPass();
    };

    for (int pass = 0; pass < params.max_passes; ++pass) {
      bool changed = false;
      if (params.remove_stacked) {
        // Stacks are resolved from the open side inward: the outermost voxel of a stack is never
        // covered, so every stack keeps at least one voxel.
        changed |= subPass([&](std::size_t i) {
          if (!covered[i]) return false;
          const Hoods::View h = hoods.of(i);
          for (int k = 0; k < h.count; ++k) {
            const std::size_t j = static_cast<std::size_t>(h.index[k]);
            if (h.cell[k] != 4 || !alive[j]) continue;
            const Eigen::Vector3f d = (frontier.voxels[j] - frontier.voxels[i]).cast<float>();
            if (d.dot(frontier.normals[i]) <= 0.0f) continue;
            // Two voxels whose normals point at each other cover each other; only one may go.
            const bool mutual = has_normal[j] != 0 && d.dot(frontier.normals[j]) < 0.0f &&
                                thinningCell(-d, frame_u[j], frame_w[j]) == 4;
            if (!mutual || lexLess(frontier.voxels[j], frontier.voxels[i])) return true;
          }
          return false;
        });
      }
      // The hit-or-miss elements: a test of two masks per voxel.
      for (const ThinningElement& e : thinningElements()) {
        changed |= subPass([&](std::uint32_t i) { return (grids[i] & e.hit) == e.hit && (grids[i] & e.miss) == 0; });
      }
      if (!changed) break;
    }
  };
  const std::size_t components = component_begin.size() - 1;
  const auto thinComponents = [&](std::size_t begin, std::size_t end) {
    Scratch scratch;
    for (std::size_t c = begin; c < end; ++c) {
      thinComponent(std::span<const std::uint32_t>(component_voxels.data() + component_begin[c],
                                                   component_begin[c + 1] - component_begin[c]),
                    scratch);
    }
  };
  forRanges(components, kComponentGrain, threaded, thinComponents);

  VoxelSet out;
  for (std::size_t i = 0; i < n; ++i) {
    if (!alive[i]) continue;
    out.voxels.push_back(frontier.voxels[i]);
    out.normals.push_back(frontier.normals[i]);
  }
  return out;
}

}  // namespace surfront
