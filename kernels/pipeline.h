// The surface frontier pipeline (docs/design.md §3): runs the seven stages in order, keeps every stage's
// output, and records each stage's wall time and output count (the paper's Fig. 6 breakdown).
#pragma once

#include <chrono>
#include <functional>
#include <string>
#include <vector>

#include <surfront/core/param_table.h>
#include <surfront/core/timing.h>
#include <surfront/kernels/boundary_filter.h>
#include <surfront/kernels/contours.h>
#include <surfront/kernels/edges.h>
#include <surfront/kernels/frontier_types.h>
#include <surfront/kernels/normals.h>
#include <surfront/kernels/representatives.h>
#include <surfront/kernels/segmentation.h>
#include <surfront/kernels/thinning.h>
#include <surfront/map/voxel_store.h>

namespace surfront {

// The parameters of the seven stages.
struct PipelineParams {
  NormalParams normals;
  EdgeParams edges;
  BoundaryParams boundary;
  ThinningParams thinning;
  ContourParams contours;
  SegmentationParams segmentation;
  RepresentativeParams representatives;

  // Throws ParameterError naming the first parameter out of its range.
  void validate() const;
};

// One tunable parameter: `stage.name` as used by `--set`, with its unit, range and why its default is
// what it is.
using ParamInfo = ParamSpec<PipelineParams>;

// Every parameter of the pipeline, in stage order.
[[nodiscard]] const std::vector<ParamInfo>& pipelineParamInfo();
// Applies "name=value". Throws ParameterError naming the parameter for an unknown name, a value that
// does not parse, or one out of range (never clamped).
void setPipelineParam(PipelineParams& params, const std::string& assignment);

// One stage of a run: its name, output count and wall time.
struct StageRecord {
  std::string name;
  std::size_t count = 0;  // the stage's output count (voxels, contours, segments, representatives)
  double ms = 0.0;
};

// Times consecutive stages into a list of StageRecord: each record() closes the stage that began at
// the previous record() (or at construction) with its name and output count.
class StageClock {
 public:
  explicit StageClock(std::vector<StageRecord>* out) : out_(out), start_(Clock::now()), last_(start_) {}
  void record(const char* name, std::size_t count) {
    const Clock::time_point now = Clock::now();
    out_->push_back({name, count, msBetween(last_, now)});
    last_ = now;
  }
  // Since construction.
  [[nodiscard]] double totalMs() const { return msSince(start_); }

 private:
  using Clock = std::chrono::steady_clock;
  std::vector<StageRecord>* out_;
  Clock::time_point start_, last_;
};

// Every stage's output of one pipeline run, and the stages' times.
struct FrontierResult {
  SurfaceNormals normals;
  VoxelSet edges;
  VoxelSet frontier;  // boundary-filtered: the surface frontier voxels
  VoxelSet thinned;
  std::vector<Contour> contours;
  std::vector<Segment> segments;
  std::vector<Representative> representatives;
  std::vector<StageRecord> stages;  // in stage order
  double total_ms = 0.0;            // wall time of the whole run
};

// The surface frontier pipeline with fixed, validated parameters.
class Pipeline {
 public:
  // Validates the parameters (throws ParameterError).
  explicit Pipeline(const PipelineParams& params = {});

  // The parameters it runs with.
  [[nodiscard]] const PipelineParams& params() const { return params_; }
  // Runs every stage on the store, whose exposed list must be up to date (std::logic_error
  // otherwise). The result is the same for any thread count (but for the times); const, so one
  // Pipeline may run on several stores at once.
  [[nodiscard]] FrontierResult run(const VoxelStore& store, bool threaded = true) const;

 private:
  PipelineParams params_;
};

}  // namespace surfront
