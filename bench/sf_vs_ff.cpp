// The paper's Fig. 6 and Fig. 7 on static maps: detection time and frontier counts of the surface
// frontier pipeline (sf) and the free-space baseline (ff) on the same stores.
//
//   sf_vs_ff --data DIR --out DIR [--steps N] [--repeats R] [--maps a.bt,b.bt] [--sequence-map m.bt]
//
// Writes OUT/sf_vs_ff_maps.csv (one row per real map) and OUT/sf_vs_ff_steps.csv (two sequences of
// partial maps of one map: "region", where a growing x-range of the map is known, so surfaces and
// free space grow together; "free_only", the whole map plus a free slab of growing height above it, so
// only free space grows). Every time is the minimum over R runs, both methods threaded.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <surfront/core/atomic_file.h>
#include <surfront/core/error.h>
#include <surfront/kernels/free_space_pipeline.h>
#include <surfront/kernels/pipeline.h>
#include <surfront/map/octomap_io.h>

namespace {

using namespace surfront;

struct Row {
  std::string sequence, map;
  int step = 0;
  std::uint64_t free_voxels = 0, exposed_voxels = 0;
  std::vector<StageRecord> sf_stages;
  double sf_total_ms = 0;
  std::vector<StageRecord> ff_stages;
  double ff_total_ms = 0;
  std::size_t sf_frontier = 0, sf_reps = 0, ff_frontier = 0, ff_patches = 0;
};

Row measure(const VoxelStore& store, int repeats) {
  Row row;
  row.free_voxels = store.freeCount();
  row.exposed_voxels = store.exposedVoxels().size();
  const Pipeline sf;
  row.sf_total_ms = row.ff_total_ms = std::numeric_limits<double>::infinity();
  for (int i = 0; i < repeats; ++i) {
    FrontierResult r = sf.run(store);
    if (r.total_ms < row.sf_total_ms) {
      row.sf_total_ms = r.total_ms;
      row.sf_stages = r.stages;
      row.sf_frontier = r.frontier.voxels.size();
      row.sf_reps = r.representatives.size();
    }
    FreeSpaceResult f = runFreeSpacePipeline(store);
    if (f.total_ms < row.ff_total_ms) {
      row.ff_total_ms = f.total_ms;
      row.ff_stages = f.stages;
      row.ff_frontier = f.frontier.size();
      row.ff_patches = f.patches.size();
    }
  }
  return row;
}

// The voxels of `full` with x index < x_end (the rest Unknown).
VoxelStore regionOf(const VoxelStore& full, int x_end) {
  std::vector<VoxelBlock> blocks;
  for (const VoxelBlock& b : full.blocks()) {
    const int x0 = b.index.x() * kBlockSide;
    if (x0 >= x_end) continue;
    VoxelBlock c = b;
    if (x0 + kBlockSide > x_end) {
      std::uint64_t keep_row = 0;
      for (int x = 0; x < x_end - x0; ++x) keep_row |= std::uint64_t{1} << x;
      std::uint64_t keep = 0;
      for (int y = 0; y < kBlockSide; ++y) keep |= keep_row << (8 * y);
      for (int w = 0; w < kMaskWords; ++w) {
        c.known.words[w] &= keep;
        c.occupied.words[w] &= keep;
      }
    }
    if (c.known.any()) blocks.push_back(c);
  }
  VoxelStore s(full.resolution());
  s.adoptBlocks(std::move(blocks));
  s.refreshExposed();
  return s;
}

std::string header(const Row& r) {
  std::string h = "sequence,map,step,free_voxels,exposed_voxels";
  for (const auto& s : r.sf_stages) h += ",sf_" + s.name + "_ms";
  h += ",sf_total_ms";
  for (const auto& s : r.ff_stages) h += ",ff_" + s.name + "_ms";
  h += ",ff_total_ms,sf_frontier_voxels,sf_representatives,ff_frontier_voxels,ff_patches\n";
  return h;
}

std::string line(const Row& r) {
  std::ostringstream o;
  o << r.sequence << ',' << r.map << ',' << r.step << ',' << r.free_voxels << ',' << r.exposed_voxels;
  for (const auto& s : r.sf_stages) o << ',' << s.ms;
  o << ',' << r.sf_total_ms;
  for (const auto& s : r.ff_stages) o << ',' << s.ms;
  o << ',' << r.ff_total_ms << ',' << r.sf_frontier << ',' << r.sf_reps << ',' << r.ff_frontier << ','
    << r.ff_patches << '\n';
  return o.str();
}

void print(const Row& r) {
  std::printf("%-10s %-18s %3d  free %10llu  exposed %8llu  sf %8.2f ms (%6zu frontier, %5zu reps)  "
              "ff %8.2f ms (%7zu frontier, %6zu patches)  ff/sf %.2f\n",
              r.sequence.c_str(), r.map.c_str(), r.step, static_cast<unsigned long long>(r.free_voxels),
              static_cast<unsigned long long>(r.exposed_voxels), r.sf_total_ms, r.sf_frontier, r.sf_reps,
              r.ff_total_ms, r.ff_frontier, r.ff_patches, r.ff_total_ms / r.sf_total_ms);
  std::fflush(stdout);
}

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  std::string data = std::string(SURFRONT_DATA_DIR), out = "out/sf_vs_ff";
  std::string maps_arg = "geb079.bt,fr_078_tidyup.bt,freiburg1_360.bt,fr_campus.bt", seq_map = "geb079.bt";
  int steps = 8, repeats = 3;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "sf_vs_ff: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--data") data = next();
    else if (a == "--out") out = next();
    else if (a == "--steps") steps = std::atoi(next().c_str());
    else if (a == "--repeats") repeats = std::atoi(next().c_str());
    else if (a == "--maps") maps_arg = next();
    else if (a == "--sequence-map") seq_map = next();
    else {
      std::fprintf(stderr, "usage: sf_vs_ff [--data DIR] [--out DIR] [--steps N] [--repeats R] [--maps a.bt,...] "
                           "[--sequence-map m.bt]\n");
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }
  if (steps < 1 || repeats < 1) {
    std::fprintf(stderr, "sf_vs_ff: --steps and --repeats must be positive\n");
    return 2;
  }
  try {
    std::filesystem::create_directories(out);
    std::string maps_csv, steps_csv;
    for (const std::string& m : split(maps_arg)) {
      const LoadedMap lm = loadMap(data + "/maps/" + m);
      Row r = measure(lm.store, repeats);
      r.sequence = "map";
      r.map = m;
      print(r);
      if (maps_csv.empty()) maps_csv = header(r);
      maps_csv += line(r);
    }
    writeFileAtomic(out + "/sf_vs_ff_maps.csv", maps_csv);

    const LoadedMap lm = loadMap(data + "/maps/" + seq_map);
    Index3 lo, hi;
    if (!lm.store.knownBounds(&lo, &hi)) throw Error(seq_map + ": empty map");
    for (int k = 1; k <= steps; ++k) {
      const int x_end = lo.x() + static_cast<int>((static_cast<long>(hi.x() + 1 - lo.x()) * k) / steps);
      Row r = measure(regionOf(lm.store, x_end), repeats);
      r.sequence = "region";
      r.map = seq_map;
      r.step = k;
      print(r);
      if (steps_csv.empty()) steps_csv = header(r);
      steps_csv += line(r);
    }
    for (int k = 0; k <= steps; ++k) {
      // A free slab over the whole footprint, k * 4 voxels thick, starting two voxels above the map:
      // it touches no surface, so the surface frontiers cannot change while free space grows.
      VoxelStore s = lm.store;
      if (k > 0) s.fillBox(Index3(lo.x(), lo.y(), hi.z() + 2), Index3(hi.x(), hi.y(), hi.z() + 1 + 4 * k), VoxelState::kFree);
      s.refreshExposed();
      Row r = measure(s, repeats);
      r.sequence = "free_only";
      r.map = seq_map;
      r.step = k;
      print(r);
      steps_csv += line(r);
    }
    writeFileAtomic(out + "/sf_vs_ff_steps.csv", steps_csv);
    std::printf("wrote %s/sf_vs_ff_maps.csv and %s/sf_vs_ff_steps.csv\n", out.c_str(), out.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "sf_vs_ff: %s\n", e.what());
    return 1;
  }
  return 0;
}
