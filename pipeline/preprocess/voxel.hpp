#pragma once
// Voxel reduction (one uniformly random point per occupied voxel) and the dense voxel
// occupancy grid that the ray tracer walks.
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/core/context.hpp"
#include "pipeline/core/point_cloud.hpp"
#include "pipeline/core/point_source.hpp"

namespace roomtrace {

struct VoxelOptions {
  double voxel_size = 0.02;          // m, edge of a voxel; > 0
  std::uint64_t random_seed = 1;     // same seed, same points
  // random: keep one point of each voxel, each with equal probability (the default: a
  // voxel-centre reduction aligns points on a lattice and makes false planes).
  // centre: replace each voxel's points by its centre (for comparison only).
  enum class Pick { random, centre } pick = Pick::random;
  void check() const;                // throws OptionError naming the field
};

// Pick::random over a stream, in one pass: per voxel the point with the smallest
// hash(seed, index) wins, a uniform pick that does not depend on the order points come in.
// The lattice is anchored at the source's lower bounds. Kept points ascending by index.
struct ReducedPoints {
  std::vector<std::size_t> index;
  std::vector<float> xyz;  // 3 per point, local frame of the source
  std::vector<int> scan;   // the chunk's scan (-1: not known)
};
// The same reduction fed chunk by chunk, so that another pass over the points (the job's
// ingest) can carry it: add() every chunk of one pass over src (on every core), then finish().
// The lattice is src's bounds at construction.
class VoxelReducer {
 public:
  VoxelReducer(const PointSource& src, const VoxelOptions& opt);
  ~VoxelReducer();
  VoxelReducer(const VoxelReducer&) = delete;
  VoxelReducer& operator=(const VoxelReducer&) = delete;
  void add(const PointChunk& c);
  ReducedPoints finish(const Context& ctx = {});  // progress of stage "preprocess.voxel": 50 once sorted, then to 100
  struct State;

 private:
  std::unique_ptr<State> s_;
};
// Progress (stage "preprocess.voxel", per chunk) and cancellation through ctx.
ReducedPoints voxel_reduce_stream(const PointSource& src, const VoxelOptions& opt, const Context& ctx = {});
// As a cloud at the source's offset; attribute scan_id when the source knows scans.
PointCloud reduced_cloud(const PointSource& src, ReducedPoints r);

// Indices (ascending) of the points kept by Pick::random.
std::vector<std::size_t> voxel_select(const PointCloud& cloud, const VoxelOptions& opt, const Context& ctx = {});
// The reduced cloud (attributes kept; Pick::centre snaps positions to voxel centres).
PointCloud voxel_reduce(const PointCloud& cloud, const VoxelOptions& opt, const Context& ctx = {});

// A dense bitset over the cloud's bounds (local coordinates, padded by one voxel).
class OccupancyGrid {
 public:
  // Throws OptionError when the grid would need more than max_bytes, naming the size.
  static OccupancyGrid build(const PointCloud& cloud, double voxel_size, std::uint64_t max_bytes = 2ull << 30);
  // Only over [lo, hi] (local frame), padded by one voxel; points outside are left out.
  static OccupancyGrid build(const PointCloud& cloud, double voxel_size, const Vec3d& lo, const Vec3d& hi,
                             std::uint64_t max_bytes = 2ull << 30);
  // An empty grid over [lo, hi] (local frame) padded by one voxel, filled by add().
  static OccupancyGrid empty(double voxel_size, const Vec3d& lo, const Vec3d& hi, std::uint64_t max_bytes = 2ull << 30);
  // Marks the voxel of a local position; positions outside the grid are left out.
  void add(const float* p) {
    // index()'s voxels without its floor calls (a storey's pass makes billions of these):
    // truncation is floor for x >= 0, and every x < 0 is outside.
    const double x = (p[0] - min_[0]) * inv_, y = (p[1] - min_[1]) * inv_, z = (p[2] - min_[2]) * inv_;
    if (!(x >= 0 && y >= 0 && z >= 0)) return;
    const std::int64_t ix = static_cast<std::int64_t>(x), iy = static_cast<std::int64_t>(y), iz = static_cast<std::int64_t>(z);
    if (ix >= nx_ || iy >= ny_ || iz >= nz_) return;
    std::uint64_t k = (static_cast<std::uint64_t>(iz) * ny_ + iy) * nx_ + ix;
    std::uint64_t& w = bits_[k >> 6];
    const std::uint64_t b = 1ull << (k & 63);
    if (w & b) return;  // its block is marked already
    w |= b;
    k = (static_cast<std::uint64_t>(iz >> kCoarseBits) * cny_ + (iy >> kCoarseBits)) * cnx_ + (ix >> kCoarseBits);
    coarse_[k >> 6] |= 1ull << (k & 63);
  }
  // Raw bit of a voxel inside the grid (no bounds check; the ray walker's hot path).
  bool bit(std::uint64_t k) const { return (bits_[k >> 6] >> (k & 63)) & 1u; }
  // Blocks of kCoarse^3 voxels with any voxel occupied: a ray walker skips empty blocks
  // (a room is mostly air) instead of stepping through each voxel. Block indices = voxel >> kCoarseBits.
  static constexpr int kCoarseBits = 3, kCoarse = 1 << kCoarseBits;
  bool coarse(std::int64_t bx, std::int64_t by, std::int64_t bz) const {
    const std::uint64_t k = (static_cast<std::uint64_t>(bz) * cny_ + by) * cnx_ + bx;
    return (coarse_[k >> 6] >> (k & 63)) & 1u;
  }
  // Regions of kRegion^3 voxels (4 blocks a side) with any block occupied, made from the
  // blocks by summarise() once the grid is filled: a ray crossing a hall skips 64 cm of air
  // at a time instead of 16 cm (large: 34 M voxel steps -> 15 M; regions of 32 or 128
  // voxels skipped less). Before summarise() every region counts as occupied.
  static constexpr int kRegionBits = 5, kRegion = 1 << kRegionBits;
  void summarise();
  bool region(std::int64_t rx, std::int64_t ry, std::int64_t rz) const {
    if (region_.empty()) return true;
    const std::uint64_t k = (static_cast<std::uint64_t>(rz) * rny_ + ry) * rnx_ + rx;
    return (region_[k >> 6] >> (k & 63)) & 1u;
  }
  bool occupied(std::int64_t ix, std::int64_t iy, std::int64_t iz) const {
    if (ix < 0 || iy < 0 || iz < 0 || ix >= nx_ || iy >= ny_ || iz >= nz_) return false;
    std::uint64_t k = (static_cast<std::uint64_t>(iz) * ny_ + iy) * nx_ + ix;
    return (bits_[k >> 6] >> (k & 63)) & 1u;
  }
  bool occupied_local(float x, float y, float z) const {
    return occupied(index(x, 0), index(y, 1), index(z, 2));
  }
  // Voxel index along axis k of a local coordinate (the one rule build() also uses).
  std::int64_t index(double p, int k) const { return static_cast<std::int64_t>(std::floor((p - min_[k]) * inv_)); }
  std::int64_t nx() const { return nx_; }
  std::int64_t ny() const { return ny_; }
  std::int64_t nz() const { return nz_; }
  double voxel() const { return voxel_; }
  const Vec3d& min_local() const { return min_; }  // corner of voxel (0,0,0), local frame
  std::size_t count() const;
  // Every occupied voxel grown by its 6 neighbours: a shell of samples one voxel thick leaves
  // diagonal gaps a grazing ray slips through; grown, it is closed.
  OccupancyGrid dilated() const;

 private:
  std::vector<std::uint64_t> bits_, coarse_, region_;
  std::int64_t nx_ = 0, ny_ = 0, nz_ = 0, cnx_ = 0, cny_ = 0, cnz_ = 0, rnx_ = 0, rny_ = 0, rnz_ = 0;
  double voxel_ = 1, inv_ = 1;
  Vec3d min_{0, 0, 0};
};

}  // namespace roomtrace
