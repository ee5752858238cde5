#include "pipeline/planes/planes_json.hpp"

namespace roomtrace {
using nlohmann::json;

void read_options(JsonFields& f, PlaneFitOptions& o) {
  f.get("distance_tolerance", o.distance_tolerance).get("min_inliers", o.min_inliers).get("min_area", o.min_area)
      .get("max_rms", o.max_rms).get("patch_cell", o.patch_cell).get("outline_alpha", o.outline_alpha).get("max_planes", o.max_planes);
}
void read_options(JsonFields& f, RhtOptions& o) {
  f.object("fit", [&](JsonFields& s) { read_options(s, o.fit); })
      .get("min_point_distance", o.min_point_distance).get("max_point_distance", o.max_point_distance)
      .get("rho_step", o.rho_step).get("angle_step_deg", o.angle_step_deg).get("accumulator_threshold", o.accumulator_threshold).get("block", o.block)
      .get("max_iterations", o.max_iterations).get("stall_iterations", o.stall_iterations).get("max_rejections", o.max_rejections)
      .get("random_seed", o.random_seed);
}
void read_options(JsonFields& f, RansacOptions& o) {
  f.object("fit", [&](JsonFields& s) { read_options(s, o.fit); })
      .get("max_point_distance", o.max_point_distance).get("iterations", o.iterations).get("score_samples", o.score_samples)
      .get("max_failures", o.max_failures).get("random_seed", o.random_seed);
}

namespace {
json fit_json(const PlaneFitOptions& o) {
  return {{"distance_tolerance", o.distance_tolerance}, {"min_inliers", o.min_inliers}, {"min_area", o.min_area}, {"max_rms", o.max_rms},
          {"patch_cell", o.patch_cell}, {"outline_alpha", o.outline_alpha}, {"max_planes", o.max_planes}};
}
}  // namespace

json to_json(const RhtOptions& o) {
  return {{"fit", fit_json(o.fit)}, {"min_point_distance", o.min_point_distance}, {"max_point_distance", o.max_point_distance},
          {"rho_step", o.rho_step}, {"angle_step_deg", o.angle_step_deg}, {"accumulator_threshold", o.accumulator_threshold}, {"block", o.block},
          {"max_iterations", o.max_iterations}, {"stall_iterations", o.stall_iterations}, {"max_rejections", o.max_rejections},
          {"random_seed", o.random_seed}};
}
json to_json(const RansacOptions& o) {
  return {{"fit", fit_json(o.fit)}, {"max_point_distance", o.max_point_distance}, {"iterations", o.iterations},
          {"score_samples", o.score_samples}, {"max_failures", o.max_failures}, {"random_seed", o.random_seed}};
}

json to_json(const Plane& p, bool with_inliers) {
  json j = {{"normal", p.normal}, {"d", p.d}, {"centroid", p.centroid}, {"rms", p.rms}, {"planarity", p.planarity},
            {"points", p.inliers.size()}, {"extent", p.extent}, {"area", p.area}, {"axis_u", p.axis_u}, {"axis_v", p.axis_v},
            {"convex_hull", p.convex_hull}, {"outline", p.outline}, {"votes", p.votes}};
  if (with_inliers) j["inliers"] = p.inliers;
  return j;
}

json to_json(const PlanesSummary& s) {
  return {{"method", s.method}, {"points", s.points}, {"points_unassigned", s.points_unassigned}, {"iterations", s.iterations},
          {"candidates", s.candidates}, {"rejected", s.rejected}, {"stop_reason", s.stop_reason}, {"seconds", s.seconds},
          {"warnings", s.warnings}};
}

}  // namespace roomtrace
