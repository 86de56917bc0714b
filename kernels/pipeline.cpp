#include <surfront/kernels/pipeline.h>

#include <cmath>
#include <cstdlib>
#include <numbers>
#include <sstream>

#include <surfront/core/error.h>
#include <surfront/core/timing.h>

namespace surfront {

namespace {

// Open bounds (an angle of exactly 0, a length of exactly 0) are expressed by a tiny epsilon.
constexpr double kOpen = 1e-9;

template <class T>
ParamInfo param(std::string name, std::string unit, std::string reason, double min, double max,
                T PipelineParams::*stage_ptr, auto member_ptr) {
  using Value = std::remove_reference_t<decltype(std::declval<T&>().*member_ptr)>;
  ParamInfo p;
  p.name = std::move(name);
  p.unit = std::move(unit);
  p.reason = std::move(reason);
  p.min = min;
  p.max = max;
  p.integer = std::is_integral_v<Value>;
  p.get = [stage_ptr, member_ptr](const PipelineParams& pp) {
    return static_cast<double>(pp.*stage_ptr.*member_ptr);
  };
  p.set = [stage_ptr, member_ptr](PipelineParams& pp, double v) {
    if constexpr (std::is_same_v<Value, bool>) {
      pp.*stage_ptr.*member_ptr = v != 0.0;
    } else {
      pp.*stage_ptr.*member_ptr = static_cast<Value>(v);
    }
  };
  return p;
}

std::vector<ParamInfo> buildPipelineInfo() {
  using P = PipelineParams;
  std::vector<ParamInfo> v;
  v.push_back(param("normals.radius_vox", "voxels", "3^3 PCA cube keeps crease faces and thin rims apart, ~15% cheaper than 5^3", 1, 2,
                    &P::normals, &NormalParams::radius_vox));
  v.push_back(param("edges.theta_gap_rad", "rad", "pi/2: a sheet's rim leaves a half plane empty, its interior gaps of pi/4",
                    kOpen, std::numbers::pi - kOpen, &P::edges, &EdgeParams::theta_gap_rad));
  v.push_back(param("edges.theta_t_rad", "rad", "50 deg: reaches the diagonal voxels of a thick slab's rounded rim",
                    kOpen, std::numbers::pi / 2 - kOpen, &P::edges, &EdgeParams::theta_t_rad));
  v.push_back(param("edges.kappa", "1", "0.35: thick rims score ~0.5, voxelised slanted walls mostly below",
                    kOpen, 1 - kOpen, &P::edges, &EdgeParams::kappa));
  v.push_back(param("boundary.d_thickness_m", "m", "0.3 m: the paper's value, folds around surfaces up to 0.3 m thick",
                    kOpen, 10, &P::boundary, &BoundaryParams::d_thickness_m));
  v.push_back(param("boundary.edge_axis_radius_vox", "voxels", "2: five voxels along an edge outvote three across a thick rim",
                    1, 2, &P::boundary, &BoundaryParams::edge_axis_radius_vox));
  v.push_back(param("boundary.max_step_angle_rad", "rad", "60 deg: allows the 45 deg step around a crease, refuses sideways steps",
                    kOpen, std::numbers::pi / 2 - kOpen, &P::boundary, &BoundaryParams::max_step_angle_rad));
  v.push_back(param("boundary.fold_angle_rad", "rad", "45 deg: traces over a crease stay 90 deg apart, around a rim they meet",
                    kOpen, std::numbers::pi / 2 - kOpen, &P::boundary, &BoundaryParams::fold_angle_rad));
  v.push_back(param("thinning.max_passes", "count", "256: far above any band width; only guards malformed input",
                    1, 1e6, &P::thinning, &ThinningParams::max_passes));
  v.push_back(param("thinning.remove_stacked", "bool", "1: a rim two voxels thick along its normal thins to one",
                    0, 1, &P::thinning, &ThinningParams::remove_stacked));
  v.push_back(param("contours.d_merge_m", "m", "0.3 m: bridges 1-2 voxel holes, well below the 0.5 m interval",
                    0, 10, &P::contours, &ContourParams::d_merge_m));
  v.push_back(param("contours.min_contour_length_m", "m", "0.2 m: drops noise fragments, keeps rims worth a look",
                    0, 1000, &P::contours, &ContourParams::min_contour_length_m));
  v.push_back(param("contours.max_spur_length_m", "m", "0.3 m: clears the end bars thinning leaves on bands up to ~6 voxels wide",
                    0, 1000, &P::contours, &ContourParams::max_spur_length_m));
  v.push_back(param("segmentation.curvature_k", "voxels", "3: the design's arc offset; 1-2 sees digital staircases as bends",
                    1, 100, &P::segmentation, &SegmentationParams::curvature_k));
  v.push_back(param("segmentation.theta_corner_rad", "rad", "120 deg: catches turns of 60 deg or more (wall meets floor: 90)",
                    kOpen, std::numbers::pi, &P::segmentation, &SegmentationParams::theta_corner_rad));
  v.push_back(param("segmentation.theta_collinear_rad", "rad", "150 deg: a one-voxel jog of a straight rim is not a corner",
                    kOpen, std::numbers::pi, &P::segmentation, &SegmentationParams::theta_collinear_rad));
  v.push_back(param("representatives.interval_m", "m", "0.5 m: the paper's sampling interval",
                    kOpen, 100, &P::representatives, &RepresentativeParams::interval_m));
  v.push_back(param("representatives.window_k", "voxels", "3: tangent chord long enough to smooth the staircase",
                    1, 100, &P::representatives, &RepresentativeParams::window_k));
  v.push_back(param("representatives.probe_distance_m", "m", "0.3 m: reaches past a ragged rim to tell mapped from unknown",
                    kOpen, 10, &P::representatives, &RepresentativeParams::probe_distance_m));
  v.push_back(param("representatives.floor_max_angle_rad", "rad", "30 deg: steeper is not floor for a ground robot",
                    0, std::numbers::pi / 2, &P::representatives, &RepresentativeParams::floor_max_angle_rad));
  return v;
}

}  // namespace

const std::vector<ParamInfo>& pipelineParamInfo() {
  static const std::vector<ParamInfo> info = buildPipelineInfo();
  return info;
}

void PipelineParams::validate() const {
  checkAllParams(pipelineParamInfo(), *this);
  // The kernels' own checks, for constraints between parameters.
  normals.validate();
  edges.validate();
  boundary.validate();
  validateThinningParams(thinning);
  validateContourParams(contours);
  validateSegmentationParams(segmentation);
  validateRepresentativeParams(representatives);
}

void setPipelineParam(PipelineParams& params, const std::string& assignment) {
  applyParam(pipelineParamInfo(), params, assignment, "surfront frontiers --list-params");
}

Pipeline::Pipeline(const PipelineParams& params) : params_(params) { params_.validate(); }

FrontierResult Pipeline::run(const VoxelStore& store, bool threaded) const {
  FrontierResult r;
  StageClock clock(&r.stages);
  auto record = [&](const char* name, std::size_t count) { clock.record(name, count); };
  r.normals = computeNormals(store, params_.normals, threaded);
  record("normals", r.normals.voxels.size());
  r.edges = detectEdges(store, r.normals, params_.edges, threaded);
  record("edges", r.edges.voxels.size());
  r.frontier = filterBoundary(store, r.normals, r.edges, params_.boundary, threaded);
  record("boundary", r.frontier.voxels.size());
  r.thinned = thinFrontier(r.frontier, params_.thinning, threaded);
  record("thinning", r.thinned.voxels.size());
  r.contours = extractContours(r.thinned, store.resolution(), params_.contours, threaded);
  record("contours", r.contours.size());
  r.segments = segmentContours(r.contours, store.resolution(), params_.segmentation, threaded);
  record("segmentation", r.segments.size());
  r.representatives = makeRepresentatives(store, r.contours, r.segments, params_.representatives, threaded);
  record("representatives", r.representatives.size());
  r.total_ms = clock.totalMs();
  return r;
}

}  // namespace surfront
