// Outputs of the surface frontier pipeline: the result JSON (schema in docs/cli.md) and a coloured PLY.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include <surfront/kernels/free_space_pipeline.h>
#include <surfront/kernels/pipeline.h>

namespace surfront {

// Representative as JSON, with the field names of docs/design.md §3.7 (points as arrays of 3).
[[nodiscard]] nlohmann::json representativeJson(const Representative& r);

// The whole result: representatives, contours, segments, stages (name, count, ms), total_ms, counts,
// and the parameters used.
[[nodiscard]] nlohmann::json frontierResultJson(const FrontierResult& result, const VoxelStore& store,
                                                const PipelineParams& params);

// Binary little-endian PLY: every exposed voxel's centre coloured by the furthest stage it reached
// (surface grey, edge yellow, frontier red, thinned blue), each representative as a green vertex with
// its `s` vector drawn as an edge element to a magenta tip `s_length_m` away.
[[nodiscard]] std::string encodeFrontierPly(const FrontierResult& result, const VoxelStore& store,
                                            double s_length_m = 0.3);

// The free-space baseline's result: method "ff", patches ({id, p, n, nvx}), stages, total_ms, counts.
[[nodiscard]] nlohmann::json freeSpaceResultJson(const FreeSpaceResult& result, const VoxelStore& store,
                                                 const FreeSpaceParams& params);
// PLY of the baseline: frontier voxels (cyan) and each patch centroid (green) with its normal `n`
// drawn as an edge to a magenta tip.
[[nodiscard]] std::string encodeFreeSpacePly(const FreeSpaceResult& result, const VoxelStore& store,
                                             double n_length_m = 0.3);

// Writes frontierResultJson (one-space indent, trailing newline) to `path` atomically. Throws IoError
// naming the path when it cannot.
void writeFrontierJson(const FrontierResult& result, const VoxelStore& store,
                       const PipelineParams& params, const std::string& path);
// Writes encodeFrontierPly (default arrow length) to `path` atomically. Throws IoError naming the path
// when it cannot.
void writeFrontierPly(const FrontierResult& result, const VoxelStore& store, const std::string& path);

}  // namespace surfront
