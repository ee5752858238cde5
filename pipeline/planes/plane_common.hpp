#pragma once
// Shared by RHT and RANSAC: the candidate → plane path (refit, patch, checks) and the
// neighbourhood sampler. Internal to pipeline/planes.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <memory>
#include <random>
#include <unordered_map>

#include "pipeline/planes/planes.hpp"

namespace roomtrace::planes {

// The points as floats centred on their centroid (accumulator ρ stays small), ordered by
// the sampling grid's cells so that a neighbourhood is contiguous in memory (the sampling
// loop is bound by cache misses), with the pool of points not yet assigned to a plane. Pool
// indices are not cloud indices: `cloud_index` maps back (finish() does).
struct Pool {
  std::vector<Eigen::Vector3f> p;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // local frame origin (world = offset + centre + p)
  std::vector<std::uint32_t> cloud_index;            // pool index → cloud index
  std::vector<std::uint32_t> alive;                  // indices of unassigned points
  std::vector<std::int32_t> pos;                     // position of each point in `alive`, -1 when assigned
  std::vector<std::uint32_t> voters;                 // alive and not spent: the points sampled
  std::vector<std::int32_t> vpos;                    // position in `voters`, -1 when not there
  std::vector<std::uint8_t> mute;                    // 1: assigned or spent (never sampled again)
  // The sampling grid (cell size given): cell of each point, integer coordinates of each cell;
  // the points of cell c are the contiguous range [cell_start[c], cell_start[c + 1]).
  double cell;                                       // m, the sampling grid's cell
  std::vector<std::uint32_t> cell_of, cell_start;
  std::vector<std::array<std::int64_t, 3>> cell_coord;
  Pool(const PointCloud& c, double cell);
  void remove(std::uint32_t i);  // assigned to a plane
  void spend(std::uint32_t i);   // part of a rejected candidate or a plane's noise tail: stays gatherable, stops voting
  Eigen::Vector3d at(std::size_t i) const { return p[i].cast<double>(); }
};

// A grid over the pool for neighbourhood sampling, flat (CSR) so the hot loop makes no
// hash lookups: each point knows its cell, each cell its occupied neighbours.
class NeighbourGrid {
 public:
  explicit NeighbourGrid(const Pool& pool);  // on the pool's cells
  // A random alive point from the cells around point i (3x3x3 of size `cell`), or -1.
  // Any generator of 64-bit words (the RHT counts the words it draws).
  template <class Rng>
  std::int64_t sample_near(std::uint32_t i, Rng& rng, const Pool& pool) const {
    const std::uint32_t c = pool.cell_of[i];
    const std::uint32_t n0 = neigh_start_[c], nn = neigh_start_[c + 1] - n0;
    for (int tries = 0; tries < 4; ++tries) {
      const std::uint64_t r = rng();
      const std::uint32_t cell = neigh_[n0 + r % nn];
      const std::uint32_t a = cell_start_[cell], count = cell_start_[cell + 1] - a;
      if (count == 0) continue;
      const std::uint32_t j = cell_pts_[a + (r >> 32) % count];
      if (!pool.mute[j] && j != i) return j;
    }
    return -1;
  }
  void compact(const Pool& pool);  // drop assigned points from the cell lists
  // Compacts once a third of the listed points are assigned (sampling skips them meanwhile).
  void maybe_compact(const Pool& pool) {
    if (3 * (cell_pts_.size() - pool.alive.size()) > cell_pts_.size()) compact(pool);
  }
  // Alive points within tol of the plane n·p = rho, visiting only the cells it crosses.
  std::vector<std::uint32_t> gather(const Pool& pool, const Eigen::Vector3d& n, double rho, double tol) const;
  // The same, only in the cells within `radius` of `centre`.
  std::vector<std::uint32_t> gather_near(const Pool& pool, const Eigen::Vector3d& n, double rho, double tol,
                                         const Eigen::Vector3d& centre, double radius) const;

 private:
  double cell_;
  std::vector<Eigen::Vector3d> centre_;
  std::vector<std::uint32_t> cell_start_, cell_pts_, neigh_start_, neigh_;
};

enum class Verdict { accepted, tiny, non_planar, small_patch };
const char* verdict_name(Verdict v);

// An accepted plane's hulls, a pure function of its patch's rim: the convex hull of the
// final inliers in the rim cells, the alpha-shape outline of the rim cells' means, (u, v) in
// the plane. Nothing in the detection reads them, so they are made on another core while it
// goes on (on `large` they were a fifth of the plane stage, all on the detecting thread).
struct HullJob {
  std::vector<std::array<double, 2>> rim_inliers, cell_means;
  double alpha2 = 0;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero(), u = Eigen::Vector3d::Zero(), v = Eigen::Vector3d::Zero();  // world
  void make(Plane& out) const;
};

// Makes the queued hulls on a thread of its own (with one core: at once, in add()).
class HullMaker {
 public:
  HullMaker();
  ~HullMaker();
  HullMaker(const HullMaker&) = delete;
  HullMaker& operator=(const HullMaker&) = delete;
  void add(std::size_t plane, HullJob job);
  // Waits for every job and fills planes[plane]'s hulls (before finish() reorders them);
  // rethrows a job's error.
  void finish(std::vector<Plane>& planes);

 private:
  struct State;
  std::unique_ptr<State> s_;
};

// From a hypothesis (n, rho) through the seed point, in the pool's frame: a local fit around
// the seed (a triple's normal is only good to a degree or so, and a wide global gather with it
// would bridge a wall and a door leaf 4 cm behind), then gather, refit, largest connected
// patch, robust band, refit, checks. On acceptance fills `out` (world frame) with its inliers; on
// rejection `rejected` holds the points that made the failed candidate, on acceptance the
// noise tails left out of the fit; the caller stops sampling both.
// With `hulls` null the hulls are made here; else they are left in *hulls for the caller.
Verdict grow_plane(const Pool& pool, const NeighbourGrid& grid, std::uint32_t seed, Eigen::Vector3d n, double rho,
                   const PlaneFitOptions& opt, const PointCloud& cloud, Plane& out, std::vector<std::uint32_t>& rejected,
                   HullJob* hulls = nullptr);

PlanesResult finish(std::vector<Plane> planes, PlanesSummary s, const Pool& pool);

}  // namespace roomtrace::planes
