// RANSAC for planes: localized sampling, hypotheses scored on a random subset of the pool.
#include <cmath>

#include "pipeline/core/sysinfo.hpp"
#include "pipeline/planes/plane_common.hpp"

namespace roomtrace {

PlanesResult detect_planes_ransac(const PointCloud& cloud, const RansacOptions& opt, const Context& ctx) {
  opt.check();
  const double t0 = now_seconds();
  PlanesSummary sum;
  sum.method = "planes.ransac";
  sum.points = cloud.size();
  planes::Pool pool(cloud, opt.max_point_distance / 2);
  std::vector<Plane> out;
  planes::HullMaker hulls;
  if (static_cast<int>(cloud.size()) < std::max(3, opt.fit.min_inliers)) {
    sum.stop_reason = "too few points";
    sum.seconds = now_seconds() - t0;
    return planes::finish(std::move(out), std::move(sum), pool);
  }
  planes::NeighbourGrid grid(pool);
  std::mt19937_64 rng(opt.random_seed);
  int failures = 0;
  std::vector<std::uint32_t> sample;
  for (;;) {
    if (static_cast<int>(out.size()) >= opt.fit.max_planes) { sum.stop_reason = "max_planes"; break; }
    if (failures >= opt.max_failures) { sum.stop_reason = "max_failures"; break; }
    if (static_cast<int>(pool.alive.size()) < opt.fit.min_inliers || pool.voters.size() < 3) { sum.stop_reason = "few points left"; break; }
    const std::size_t na = pool.alive.size();
    ctx.check_cancel();  // once per plane tried: the share of the points explained so far
    ctx.progress("planes.ransac", 100.0 * (1.0 - static_cast<double>(na) / static_cast<double>(cloud.size())));
    sample.clear();
    for (int k = 0; k < opt.score_samples; ++k) sample.push_back(pool.alive[rng() % na]);
    int best = -1;
    std::uint32_t bseed = 0;
    Eigen::Vector3d bn;
    double brho = 0;
    for (int it = 0; it < opt.iterations; ++it) {
      ++sum.iterations;
      const std::uint32_t i1 = pool.voters[rng() % pool.voters.size()];
      const std::int64_t i2 = grid.sample_near(i1, rng, pool), i3 = grid.sample_near(i1, rng, pool);
      if (i2 < 0 || i3 < 0 || i2 == i3) continue;
      Eigen::Vector3d n = (pool.at(i3) - pool.at(i2)).cross(pool.at(i1) - pool.at(i2));
      if (n.norm() < 1e-9) continue;
      n.normalize();
      const double rho = n.dot(pool.at(i1));
      int score = 0;
      for (auto j : sample) score += std::fabs(n.dot(pool.at(j)) - rho) <= opt.fit.distance_tolerance;
      if (score > best) best = score, bn = n, brho = rho, bseed = i1;
    }
    const double expected = best * static_cast<double>(na) / opt.score_samples;
    if (best < 0 || expected < opt.fit.min_inliers) {
      ++failures;
      continue;
    }
    ++sum.candidates;
    Plane pl;
    std::vector<std::uint32_t> rejected;
    planes::HullJob hull;
    planes::Verdict v = planes::grow_plane(pool, grid, bseed, bn, brho, opt.fit, cloud, pl, rejected, &hull);
    if (v != planes::Verdict::accepted) {
      ++sum.rejected[planes::verdict_name(v)];
      for (auto i : rejected) pool.spend(i);  // they keep their place in the pool, but stop voting
      ++failures;
      continue;
    }
    pl.votes = best;
    for (auto i : pl.inliers) pool.remove(i);
    for (auto i : rejected) pool.spend(i);
    grid.maybe_compact(pool);
    hulls.add(out.size(), std::move(hull));
    out.push_back(std::move(pl));
    failures = 0;
  }
  hulls.finish(out);
  sum.seconds = now_seconds() - t0;
  return planes::finish(std::move(out), std::move(sum), pool);
}

}  // namespace roomtrace
