#include "pipeline/planes/plane_common.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <array>
#include <iterator>
#include <sstream>

#include "pipeline/core/error.hpp"
#include "pipeline/geometry2d/hull2d.hpp"

namespace roomtrace {

namespace {
[[noreturn]] void bad(const std::string& field, double v, const std::string& rule) {
  std::ostringstream s;
  s << field << " = " << v << ": " << rule;
  throw OptionError(s.str());
}
}  // namespace

void PlaneFitOptions::check(const std::string& o) const {
  if (!(distance_tolerance > 0 && distance_tolerance < 1)) bad(o + ".fit.distance_tolerance", distance_tolerance, "must be within (0, 1) m");
  if (min_inliers < 3) bad(o + ".fit.min_inliers", min_inliers, "must be at least 3");
  if (!(min_area >= 0)) bad(o + ".fit.min_area", min_area, "must be >= 0 m²");
  if (!(max_rms > 0)) bad(o + ".fit.max_rms", max_rms, "must be positive");
  if (!(patch_cell > 0.001 && patch_cell < 10)) bad(o + ".fit.patch_cell", patch_cell, "must be within (0.001, 10) m");
  if (!(outline_alpha >= 0)) bad(o + ".fit.outline_alpha", outline_alpha, "must be >= 0 (0 = automatic)");
  if (max_planes < 1 || max_planes > 10000) bad(o + ".fit.max_planes", max_planes, "must be within [1, 10000]");
}

void RhtOptions::check() const {
  fit.check("RhtOptions");
  if (!(min_point_distance >= 0)) bad("RhtOptions.min_point_distance", min_point_distance, "must be >= 0 m");
  if (!(max_point_distance > min_point_distance)) bad("RhtOptions.max_point_distance", max_point_distance, "must exceed min_point_distance");
  if (!(rho_step > 0)) bad("RhtOptions.rho_step", rho_step, "must be positive");
  if (!(angle_step_deg >= 0.2 && angle_step_deg <= 15)) bad("RhtOptions.angle_step_deg", angle_step_deg, "must be within [0.2, 15] degrees");
  if (accumulator_threshold < 2 || accumulator_threshold > 60000) bad("RhtOptions.accumulator_threshold", accumulator_threshold, "must be within [2, 60000]");
  if (max_iterations < 1) bad("RhtOptions.max_iterations", static_cast<double>(max_iterations), "must be positive");
  if (stall_iterations < 1) bad("RhtOptions.stall_iterations", static_cast<double>(stall_iterations), "must be positive");
  if (max_rejections < 1) bad("RhtOptions.max_rejections", max_rejections, "must be positive");
}

void RansacOptions::check() const {
  fit.check("RansacOptions");
  if (!(max_point_distance > 0)) bad("RansacOptions.max_point_distance", max_point_distance, "must be positive");
  if (iterations < 1) bad("RansacOptions.iterations", iterations, "must be positive");
  if (score_samples < 10) bad("RansacOptions.score_samples", score_samples, "must be at least 10");
  if (max_failures < 1) bad("RansacOptions.max_failures", max_failures, "must be positive");
}

std::string PlanesSummary::brief() const {
  std::ostringstream s;
  s << method << ": " << points << " points, " << iterations << " iterations, " << candidates << " candidates, stop: " << stop_reason
    << ", " << points_unassigned << " unassigned, " << seconds << " s";
  return s.str();
}

namespace planes {

Pool::Pool(const PointCloud& c) {
  const std::size_t n = c.size();
  p.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const float* q = c.local(i);
    centre += Eigen::Vector3d(q[0], q[1], q[2]);
  }
  if (n) centre /= static_cast<double>(n);
  for (std::size_t i = 0; i < n; ++i) {
    const float* q = c.local(i);
    p[i] = (Eigen::Vector3d(q[0], q[1], q[2]) - centre).cast<float>();
  }
  alive.resize(n);
  pos.resize(n);
  spent.assign(n, 0);
  for (std::size_t i = 0; i < n; ++i) alive[i] = static_cast<std::uint32_t>(i), pos[i] = static_cast<std::int32_t>(i);
}

void Pool::remove(std::uint32_t i) {
  const std::int32_t k = pos[i];
  if (k < 0) return;
  const std::uint32_t last = alive.back();
  alive[k] = last;
  pos[last] = k;
  alive.pop_back();
  pos[i] = -1;
}

NeighbourGrid::NeighbourGrid(const Pool& pool, double cell) : cell_(cell) {
  const double inv = 1.0 / cell;
  auto coord = [&](double v) { return static_cast<std::int64_t>(std::floor(v * inv)); };
  auto key = [](std::int64_t x, std::int64_t y, std::int64_t z) {
    return (static_cast<std::uint64_t>(x + (1 << 20)) << 42) | (static_cast<std::uint64_t>(y + (1 << 20)) << 21) |
           static_cast<std::uint64_t>(z + (1 << 20));
  };
  std::unordered_map<std::uint64_t, std::uint32_t> id;
  std::vector<std::array<std::int64_t, 3>> coords;
  point_cell_.resize(pool.p.size());
  for (std::uint32_t i = 0; i < pool.p.size(); ++i) {
    const Eigen::Vector3d p = pool.at(i);
    std::array<std::int64_t, 3> c{coord(p.x()), coord(p.y()), coord(p.z())};
    auto [it, fresh] = id.emplace(key(c[0], c[1], c[2]), static_cast<std::uint32_t>(coords.size()));
    if (fresh) coords.push_back(c);
    point_cell_[i] = it->second;
  }
  neigh_start_.assign(1, 0);
  for (const auto& c : coords) {
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = id.find(key(c[0] + dx, c[1] + dy, c[2] + dz));
          if (it != id.end()) neigh_.push_back(it->second);
        }
    neigh_start_.push_back(static_cast<std::uint32_t>(neigh_.size()));
  }
  for (const auto& c : coords) centre_.emplace_back((c[0] + 0.5) * cell, (c[1] + 0.5) * cell, (c[2] + 0.5) * cell);
  cell_start_.assign(coords.size() + 1, 0);
  compact(pool);
}

std::vector<std::uint32_t> NeighbourGrid::gather(const Pool& pool, const Eigen::Vector3d& n, double rho, double tol) const {
  const double reach = tol + 0.5 * cell_ * (std::fabs(n.x()) + std::fabs(n.y()) + std::fabs(n.z()));
  std::vector<std::uint32_t> out;
  for (std::size_t c = 0; c < centre_.size(); ++c) {
    if (std::fabs(n.dot(centre_[c]) - rho) > reach) continue;
    for (std::uint32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
      const std::uint32_t i = cell_pts_[k];
      if (pool.pos[i] >= 0 && std::fabs(n.dot(pool.at(i)) - rho) <= tol) out.push_back(i);
    }
  }
  return out;  // in cell order: deterministic, not sorted
}

std::vector<std::uint32_t> NeighbourGrid::gather_near(const Pool& pool, const Eigen::Vector3d& n, double rho, double tol,
                                                      const Eigen::Vector3d& centre, double radius) const {
  const double reach = tol + 0.5 * cell_ * (std::fabs(n.x()) + std::fabs(n.y()) + std::fabs(n.z()));
  const double r2 = (radius + cell_) * (radius + cell_);
  std::vector<std::uint32_t> out;
  for (std::size_t c = 0; c < centre_.size(); ++c) {
    if ((centre_[c] - centre).squaredNorm() > r2 || std::fabs(n.dot(centre_[c]) - rho) > reach) continue;
    for (std::uint32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
      const std::uint32_t i = cell_pts_[k];
      if (pool.pos[i] >= 0 && std::fabs(n.dot(pool.at(i)) - rho) <= tol) out.push_back(i);
    }
  }
  return out;
}

void NeighbourGrid::compact(const Pool& pool) {
  std::fill(cell_start_.begin(), cell_start_.end(), 0);
  for (std::uint32_t i : pool.alive) ++cell_start_[point_cell_[i] + 1];
  for (std::size_t c = 1; c < cell_start_.size(); ++c) cell_start_[c] += cell_start_[c - 1];
  std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  cell_pts_.resize(pool.alive.size());
  // Ascending point order inside each cell keeps the result independent of pool order.
  for (std::uint32_t i = 0; i < pool.pos.size(); ++i)
    if (pool.pos[i] >= 0) cell_pts_[fill[point_cell_[i]]++] = i;
}

std::int64_t NeighbourGrid::sample_near(std::uint32_t i, std::mt19937_64& rng, const Pool& pool) const {
  const std::uint32_t c = point_cell_[i];
  const std::uint32_t n0 = neigh_start_[c], nn = neigh_start_[c + 1] - n0;
  for (int tries = 0; tries < 4; ++tries) {
    const std::uint64_t r = rng();
    const std::uint32_t cell = neigh_[n0 + r % nn];
    const std::uint32_t a = cell_start_[cell], count = cell_start_[cell + 1] - a;
    if (count == 0) continue;
    const std::uint32_t j = cell_pts_[a + (r >> 32) % count];
    if (pool.pos[j] >= 0 && !pool.spent[j] && j != i) return j;
  }
  return -1;
}

const char* verdict_name(Verdict v) {
  switch (v) {
    case Verdict::accepted: return "accepted";
    case Verdict::tiny: return "tiny";
    case Verdict::non_planar: return "non_planar";
    case Verdict::small_patch: return "small_patch";
  }
  return "?";
}

namespace {

struct Fit {
  Eigen::Vector3d n, c, u, v;
  double rho = 0, planarity = 0;
};

template <class Idx>
Fit pca(const Pool& pool, const Idx& idx) {
  Fit f;
  f.c = Eigen::Vector3d::Zero();
  for (auto i : idx) f.c += pool.at(i);
  f.c /= static_cast<double>(idx.size());
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (auto i : idx) {
    Eigen::Vector3d d = pool.at(i) - f.c;
    C += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  f.n = es.eigenvectors().col(0);
  f.v = es.eigenvectors().col(1);
  f.u = es.eigenvectors().col(2);
  const double tot = es.eigenvalues().sum();
  f.planarity = tot > 0 ? es.eigenvalues()(0) / tot : 0;
  f.rho = f.n.dot(f.c);
  return f;
}


}  // namespace

Verdict grow_plane(const Pool& pool, const NeighbourGrid& grid, std::uint32_t seed, Eigen::Vector3d n, double rho,
                   const PlaneFitOptions& opt, const PointCloud& cloud, Plane& out, std::vector<std::uint32_t>& rejected) {
  auto reject = [&](Verdict v, std::vector<std::uint32_t>& pts) {
    rejected.swap(pts);
    return v;
  };
  std::vector<std::uint32_t> in = grid.gather_near(pool, n, rho, opt.distance_tolerance, pool.at(seed), 1.0);
  if (static_cast<int>(in.size()) < 3) return reject(Verdict::tiny, in);
  Fit f = pca(pool, in);
  in = grid.gather(pool, f.n, f.rho, opt.distance_tolerance);
  if (static_cast<int>(in.size()) < opt.min_inliers) return reject(Verdict::tiny, in);
  f = pca(pool, in);
  in = grid.gather(pool, f.n, f.rho, opt.distance_tolerance);
  if (static_cast<int>(in.size()) < opt.min_inliers) return reject(Verdict::tiny, in);
  f = pca(pool, in);
  // Largest 8-connected patch on a grid in the plane; the rest stay in the pool.
  const double cell = opt.patch_cell;
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> cells;
  auto ckey = [](std::int64_t a, std::int64_t b) { return (static_cast<std::uint64_t>(a + (1 << 30)) << 32) | static_cast<std::uint64_t>(b + (1 << 30)); };
  for (std::uint32_t i : in) {
    Eigen::Vector3d d = pool.at(i) - f.c;
    cells[ckey(static_cast<std::int64_t>(std::floor(d.dot(f.u) / cell)), static_cast<std::int64_t>(std::floor(d.dot(f.v) / cell)))].push_back(i);
  }
  std::unordered_map<std::uint64_t, int> comp;
  int best = -1;
  std::size_t best_n = 0, best_cells = 0;
  int ncomp = 0;
  std::vector<std::pair<std::int64_t, std::int64_t>> stack;
  for (auto& [k, pts] : cells) {
    if (comp.count(k)) continue;
    const int id = ncomp++;
    std::size_t np = 0, nc = 0;
    stack.push_back({static_cast<std::int64_t>(k >> 32) - (1 << 30), static_cast<std::int64_t>(k & 0xffffffffu) - (1 << 30)});
    comp[k] = id;
    while (!stack.empty()) {
      auto [a, b] = stack.back();
      stack.pop_back();
      np += cells[ckey(a, b)].size();
      ++nc;
      for (int da = -1; da <= 1; ++da)
        for (int db = -1; db <= 1; ++db) {
          std::uint64_t q = ckey(a + da, b + db);
          if ((da || db) && cells.count(q) && !comp.count(q)) comp[q] = id, stack.push_back({a + da, b + db});
        }
    }
    if (np > best_n) best_n = np, best = id, best_cells = nc;
  }
  std::vector<std::uint32_t> patch;
  patch.reserve(best_n);
  for (auto& [k, pts] : cells)
    if (comp[k] == best) patch.insert(patch.end(), pts.begin(), pts.end());
  std::sort(patch.begin(), patch.end());  // deterministic order whatever the hash map did
  const std::vector<std::uint32_t> region = patch;  // the patch before the robust band: its tails are spent on success
  // No sizable connected support: the whole gathered layer is scattered leftovers.
  if (static_cast<int>(patch.size()) < opt.min_inliers) return reject(Verdict::tiny, in);
  const double area = static_cast<double>(best_cells) * cell * cell;
  if (area < opt.min_area) return reject(Verdict::small_patch, in);
  f = pca(pool, patch);
  // Robust tightening around the densest layer: clutter a centimetre or two off a wall (a
  // whiteboard) makes the residuals bimodal and would pull the wall towards it. Take the
  // mode of the residual histogram, a band of 3 sigma (MAD near the mode), refit; twice.
  for (int round = 0; round < 2; ++round) {
    const double tol = opt.distance_tolerance, bin = tol / 20;
    std::vector<double> res(patch.size());
    std::vector<int> hist(41, 0);
    for (std::size_t k = 0; k < patch.size(); ++k) {
      res[k] = f.n.dot(pool.at(patch[k])) - f.rho;
      const int b = static_cast<int>(std::lround(res[k] / bin)) + 20;
      if (b >= 0 && b <= 40) ++hist[b];
    }
    int peak = 20, best_sum = -1;
    for (int b = 2; b <= 38; ++b) {
      int sum = 0;
      for (int q = b - 2; q <= b + 2; ++q) sum += hist[q];
      if (sum > best_sum) best_sum = sum, peak = b;
    }
    const double mode = (peak - 20) * bin;
    std::vector<double> near;
    for (double r : res)
      if (std::fabs(r - mode) <= tol / 2) near.push_back(std::fabs(r - mode));
    if (near.empty()) break;
    std::nth_element(near.begin(), near.begin() + near.size() / 2, near.end());
    const double band = std::clamp(3 * 1.4826 * near[near.size() / 2], 0.25 * tol, tol);
    std::vector<std::uint32_t> kept;
    kept.reserve(patch.size());
    for (std::size_t k = 0; k < patch.size(); ++k)
      if (std::fabs(res[k] - mode) <= band) kept.push_back(patch[k]);
    if (static_cast<int>(kept.size()) < opt.min_inliers) break;
    const bool same = kept.size() == patch.size();
    patch.swap(kept);
    f = pca(pool, patch);
    if (same) break;
  }
  double sq = 0;
  double u0 = 1e300, u1 = -1e300, v0 = 1e300, v1 = -1e300;
  std::vector<P2> proj;
  proj.reserve(patch.size());
  for (auto i : patch) {
    Eigen::Vector3d d = pool.at(i) - f.c;
    const double h = d.dot(f.n), u = d.dot(f.u), v = d.dot(f.v);
    sq += h * h;
    u0 = std::min(u0, u), u1 = std::max(u1, u), v0 = std::min(v0, v), v1 = std::max(v1, v);
    proj.push_back({u, v});
  }
  const double rms = std::sqrt(sq / patch.size());
  if (rms > opt.max_rms) return reject(Verdict::non_planar, patch);

  // World frame; the normal faces the centroid of the whole cloud (into a room).
  const auto& off = cloud.offset();
  const Eigen::Vector3d base = Eigen::Vector3d(off[0], off[1], off[2]) + pool.centre;
  if (f.n.dot(-f.c) < 0) f.n = -f.n, f.v = -f.v;  // keep (u, v, n) right-handed
  const Eigen::Vector3d cw = base + f.c;
  out.normal = {f.n.x(), f.n.y(), f.n.z()};
  out.d = -f.n.dot(cw);
  out.centroid = {cw.x(), cw.y(), cw.z()};
  out.axis_u = {f.u.x(), f.u.y(), f.u.z()};
  out.axis_v = {f.v.x(), f.v.y(), f.v.z()};
  out.rms = rms;
  out.planarity = f.planarity;
  out.extent = {u1 - u0, v1 - v0};
  out.area = area;
  // Noise tails of an accepted plane (outside the robust band, inside the tolerance) would
  // keep voting for the same plane: they are spent. `rejected` carries them out.
  rejected.clear();
  std::set_difference(region.begin(), region.end(), patch.begin(), patch.end(), std::back_inserter(rejected));
  out.inliers = std::move(patch);
  auto to3 = [&](const P2& q) {
    Eigen::Vector3d w = cw + q[0] * f.u + q[1] * f.v;
    return std::array<double, 3>{w.x(), w.y(), w.z()};
  };
  for (auto& q : convex_hull_2d(proj)) out.convex_hull.push_back(to3(q));
  // Concave outline from the occupied patch cells (cheap: one point per cell).
  std::vector<P2> cc;
  for (auto& [k, pts] : cells) {
    if (comp[k] != best) continue;
    P2 m{0, 0};
    for (auto i : pts) {
      Eigen::Vector3d d = pool.at(i) - f.c;
      m[0] += d.dot(f.u), m[1] += d.dot(f.v);
    }
    cc.push_back({m[0] / pts.size(), m[1] / pts.size()});
  }
  std::sort(cc.begin(), cc.end());
  const double alpha = opt.outline_alpha > 0 ? opt.outline_alpha : 2 * cell;
  auto loops = alpha_shape_loops(cc, alpha * alpha);
  if (!loops.empty())
    for (auto& q : loops[0]) out.outline.push_back(to3(q));
  return Verdict::accepted;
}

PlanesResult finish(std::vector<Plane> planes, PlanesSummary s, const Pool& pool) {
  std::stable_sort(planes.begin(), planes.end(), [](const Plane& a, const Plane& b) { return a.inliers.size() > b.inliers.size(); });
  s.points_unassigned = pool.alive.size();
  if (planes.empty()) s.warnings.push_back(s.method + ": no plane found in " + std::to_string(s.points) + " points (" + s.stop_reason + ")");
  return {std::move(planes), std::move(s)};
}

}  // namespace planes
}  // namespace roomtrace
