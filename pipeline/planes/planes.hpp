#pragma once
// Plane detection: the Randomized Hough Transform with a ball accumulator (stage
// `planes.rht`, Borrmann et al. 2011) and RANSAC (`planes.ransac`), one result type.
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "pipeline/core/context.hpp"
#include "pipeline/core/point_cloud.hpp"

namespace roomtrace {

// What both methods share: how a candidate becomes a plane.
struct PlaneFitOptions {
  double distance_tolerance = 0.02;  // m, inlier distance to the plane (both sides)
  int min_inliers = 150;             // points; smaller candidates are rejected ("tiny")
  double min_area = 0.04;            // m², occupied area of the connected patch
  double max_rms = 0.012;            // m, RMS of the inliers after the refit ("non-planar" above)
  double patch_cell = 0.08;          // m, grid of the connectivity test in the plane
  double outline_alpha = 0.0;        // m, alpha radius of the concave outline; 0 = 2 patch cells
  int max_planes = 250;              // a storey of 15 rooms holds ~150 (walls, floors, ceilings, furniture tops)
  void check(const std::string& owner) const;
};

struct RhtOptions {
  PlaneFitOptions fit;
  double min_point_distance = 0.05;  // m, pairwise distances of a sampled triple at least this...
  double max_point_distance = 0.40;  // m, ...and at most this (the neighbourhood of the 1st point)
  double rho_step = 0.05;            // m, accumulator step in distance from the centroid
  double angle_step_deg = 2.0;       // deg, latitude step of the ball; longitude bins shrink with cos(latitude)
  int accumulator_threshold = 40;    // votes in one cell that trigger a candidate
  double block = 8.0;                // m, votes counted per plan block of this size, ρ from its centre (0 = one global accumulator)
  std::int64_t max_iterations = 3000000;   // triples sampled at most (guarantees termination)
  std::int64_t stall_iterations = 30000;   // stop after this many triples without a new plane
  int max_rejections = 400;          // stop after this many rejected candidates in a row
  std::uint64_t random_seed = 1;
  void check() const;                // throws OptionError naming the field, value and rule
};

struct RansacOptions {
  PlaneFitOptions fit;
  double max_point_distance = 0.40;  // m, 2nd and 3rd point sampled near the 1st
  int iterations = 400;              // hypotheses per detected plane
  int score_samples = 4000;          // points scored per hypothesis
  int max_failures = 8;              // stop after this many rounds without a plane
  std::uint64_t random_seed = 1;
  void check() const;
};

struct Plane {
  std::array<double, 3> normal{0, 0, 1};  // unit; n·p + d = 0 (world frame)
  double d = 0;
  std::array<double, 3> centroid{0, 0, 0};
  double rms = 0;                          // m
  double planarity = 0;                    // λmin / Σλ of the inliers
  std::vector<std::uint32_t> inliers;      // indices into the input cloud
  std::array<double, 2> extent{0, 0};      // m, along the principal in-plane axes
  std::array<double, 3> axis_u{1, 0, 0}, axis_v{0, 1, 0};  // in-plane frame (for hull coordinates)
  double area = 0;                         // m², occupied patch cells
  std::vector<std::array<double, 3>> convex_hull, outline;  // world frame
  int votes = 0;                           // accumulator votes (RHT) or hypothesis score (RANSAC)
};

struct PlanesSummary {
  std::string method;
  std::size_t points = 0, points_unassigned = 0;
  std::int64_t iterations = 0;
  int candidates = 0;
  std::map<std::string, int> rejected;  // reason → count
  std::string stop_reason;
  double seconds = 0;
  std::vector<std::string> warnings;
  std::string brief() const;
};

struct PlanesResult {
  std::vector<Plane> planes;  // largest first
  PlanesSummary summary;
};

// Progress (the share of the points explained by planes) and cancellation through ctx.
PlanesResult detect_planes_rht(const PointCloud& cloud, const RhtOptions& opt, const Context& ctx = {});
PlanesResult detect_planes_ransac(const PointCloud& cloud, const RansacOptions& opt, const Context& ctx = {});

}  // namespace roomtrace
