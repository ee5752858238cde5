#include "pipeline/occlusion/occlusion.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <functional>
#include <limits>
#include <optional>
#include <unordered_map>
#include <unordered_set>

#include "pipeline/core/error.hpp"
#include "pipeline/core/integral.hpp"
#include "pipeline/core/parallel.hpp"
#include "pipeline/core/sysinfo.hpp"
#include "pipeline/preprocess/voxel.hpp"

namespace roomtrace {
using Eigen::Vector2d;
using Eigen::Vector3d;
using Eigen::Vector3f;

void OcclusionOptions::check() const {
  auto bad = [](const char* f, double v, const char* rule) {
    throw OptionError(std::string("occlusion.") + f + " = " + std::to_string(v) + ": " + rule);
  };
  if (!(cell > 0)) bad("cell", cell, "must be positive");
  if (!(distance > 0)) bad("distance", distance, "must be positive");
  if (!(voxel > 0)) bad("voxel", voxel, "must be positive");
  if (!(voxel < 2 * distance)) bad("voxel", voxel, "must be smaller than twice `distance` (rays stop `distance` before the surface)");
  if (!(fov_min_deg >= -90 && fov_min_deg < fov_max_deg)) bad("fov_min_deg", fov_min_deg, "must be in [-90, fov_max_deg)");
  if (!(fov_max_deg <= 90)) bad("fov_max_deg", fov_max_deg, "must be at most 90");
  if (!(max_range > 0)) bad("max_range", max_range, "must be positive");
  if (!(origin_height > 0)) bad("origin_height", origin_height, "must be positive");
  if (!(gap_fill >= 0)) bad("gap_fill", gap_fill, "must be >= 0");
  if (!(gap_fill_max >= 0)) bad("gap_fill_max", gap_fill_max, "must be >= 0");
  if (!(see_through >= 0)) bad("see_through", see_through, "must be >= 0 (0 = off)");
  if (max_cells < 1) bad("max_cells", static_cast<double>(max_cells), "must be at least 1");
  if (max_grid_mb < 1) bad("max_grid_mb", static_cast<double>(max_grid_mb), "must be at least 1");
  if (threads < 0) bad("threads", threads, "must be >= 0 (0 = all cores)");
}

namespace {

Vector3d v3(const Vec3d& a) { return {a[0], a[1], a[2]}; }
Vec3d a3(const Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// What one scanner measured: the farthest return (cm) per direction bin, 0 where none.
// A ray from outside a room crosses walls whose far, grazing shells a voxel walk slips
// through (storey: office scanners looking out of their windows "saw" the wing's outer
// wall behind its cabinets and made doors there); the scanner's own returns say where its
// sight really ended.
struct RangeImage {
  static constexpr double kBin = 0.25 * M_PI / 180;  // rad, about a laser's step
  int W = 0, H = 0;
  double el0 = 0;
  DirectionBins bins;
  std::vector<std::uint16_t> cm;
  RangeImage(double el_min, double el_max) : W(static_cast<int>(std::ceil(2 * M_PI / kBin))), el0(el_min) {
    H = static_cast<int>(std::ceil((el_max - el_min) / kBin)) + 1;
    bins = {el0, kBin, W, H};
    cm.assign(static_cast<std::size_t>(W) * H, 0);
  }
  bool bin(const Vector3d& d, double r, int& i, int& j) const { return bins.fast(d.x(), d.y(), d.z(), r, i, j); }
  void add(const Vector3d& d) {
    const double r = d.norm();
    int i, j;
    if (!bin(d, r, i, j)) return;
    std::uint16_t& c = cm[static_cast<std::size_t>(j) * W + i];
    c = std::max(c, static_cast<std::uint16_t>(std::clamp(std::lround(r * 100), 1L, 65535L)));
  }
  // The farthest return in the ray's bin (or, where its bin caught none, its 8 neighbours'),
  // m; a negative number when there is none.
  double reach(const Vector3d& d, double r) const {
    int i, j;
    if (!bin(d, r, i, j)) return -1;
    int best = cm[static_cast<std::size_t>(j) * W + i];
    if (best == 0)
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di) {
          const int jj = j + dj, ii = (i + di + W) % W;
          if (jj >= 0 && jj < H) best = std::max<int>(best, cm[static_cast<std::size_t>(jj) * W + ii]);
        }
    return best == 0 ? -1 : best / 100.0;
  }
};

bool inside(const std::vector<Vector2d>& poly, double x, double y) {
  bool in = false;
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++)
    if ((poly[i].y() > y) != (poly[j].y() > y) &&
        x < (poly[j].x() - poly[i].x()) * (y - poly[i].y()) / (poly[j].y() - poly[i].y()) + poly[i].x())
      in = !in;
  return in;
}

double edge_distance(const std::vector<Vector2d>& poly, const Vector2d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const Vector2d a = poly[j], e = poly[i] - a;
    const double t = std::clamp((p - a).dot(e) / std::max(e.squaredNorm(), 1e-12), 0.0, 1.0);
    best = std::min(best, (a + t * e - p).norm());
  }
  return best;
}

// A surface's cell frame: u along the wall (or x), v up the wall (or y), both in the plane.
struct Frame {
  SurfaceGrid grid;
  Vector3d n;
  double d = 0;
  std::vector<Vector2d> outline;  // corners in (s, t) cell-frame coordinates
  std::vector<std::uint8_t> mask;  // 1 where the cell centre lies inside the outline
};

Frame make_frame(const RoomSurface& s, double cell, std::uint64_t max_cells) {
  Frame f;
  f.n = v3(s.normal).normalized();
  f.d = s.d;
  Vector3d u, ref;
  if (s.kind == "wall") {
    u = v3(s.corners[3]) - v3(s.corners[0]);
    ref = Vector3d(0, 0, 1);
  } else {
    u = Vector3d(1, 0, 0);
    ref = Vector3d(0, 1, 0);
  }
  u = (u - u.dot(f.n) * f.n).normalized();
  Vector3d v = ref - ref.dot(f.n) * f.n - ref.dot(u) * u;
  v.normalize();
  const Vector3d c0 = v3(s.corners[0]);
  double s0 = 1e300, s1 = -1e300, t0 = 1e300, t1 = -1e300;
  for (auto& c : s.corners) {
    const Vector3d q = v3(c) - c0;
    s0 = std::min(s0, q.dot(u)), s1 = std::max(s1, q.dot(u)), t0 = std::min(t0, q.dot(v)), t1 = std::max(t1, q.dot(v));
  }
  const Vector3d origin = c0 + s0 * u + t0 * v;
  // Project onto the plane so cell centres lie on it.
  const Vector3d o = origin - (f.n.dot(origin) + f.d) * f.n;
  const double w = std::ceil((s1 - s0) / cell - 1e-6), h = std::ceil((t1 - t0) / cell - 1e-6);
  if (w * h > static_cast<double>(max_cells))
    throw OptionError("surface " + s.id + " needs " + std::to_string(static_cast<long long>(w)) + " x " + std::to_string(static_cast<long long>(h)) +
                      " cells at occlusion.cell = " + std::to_string(cell) + " m, more than occlusion.max_cells = " +
                      std::to_string(max_cells) + "; raise occlusion.cell or occlusion.max_cells");
  f.grid = {a3(o), a3(u), a3(v), cell, std::max(1, static_cast<int>(w)), std::max(1, static_cast<int>(h))};
  for (auto& c : s.corners) {
    const Vector3d q = v3(c) - o;
    f.outline.push_back({q.dot(u), q.dot(v)});
  }
  f.mask.assign(static_cast<std::size_t>(f.grid.width) * f.grid.height, 0);
  for (int j = 0; j < f.grid.height; ++j)
    for (int i = 0; i < f.grid.width; ++i)
      f.mask[static_cast<std::size_t>(j) * f.grid.width + i] = inside(f.outline, (i + 0.5) * cell, (j + 0.5) * cell);
  return f;
}

// Amanatides-Woo walk from o along unit dir over t in [t0, t1] (grid-relative coordinates);
// true at the first occupied voxel.
bool blocked(const OccupancyGrid& g, const double* o, const double* dir, double t0, double t1, std::size_t& steps) {
  const double vx = g.voxel(), inv = 1.0 / vx;
  const std::int64_t n[3] = {g.nx(), g.ny(), g.nz()};
  constexpr int CB = OccupancyGrid::kCoarseBits, RB = OccupancyGrid::kRegionBits;
  std::int64_t ix[3];
  int step[3];
  double tmax[3], tdelta[3];
  // The voxel walk (Amanatides & Woo) from parameter t. After a skipped block `lo`/`hi`
  // bound each axis's voxel: the block the ray enters (rounding of p must not put it back
  // in the block it left, or two axes crossed at one corner would hand it back and forth).
  auto start = [&](double t, const std::int64_t* lo, const std::int64_t* hi) {
    for (int k = 0; k < 3; ++k) {
      const double p = o[k] + t * dir[k];
      ix[k] = static_cast<std::int64_t>(std::floor(p * inv));
      if (lo) ix[k] = std::clamp(ix[k], lo[k], hi[k]);
      if (dir[k] > 0) {
        step[k] = 1, tdelta[k] = vx / dir[k], tmax[k] = t + ((ix[k] + 1) * vx - p) / dir[k];
      } else if (dir[k] < 0) {
        step[k] = -1, tdelta[k] = -vx / dir[k], tmax[k] = t + (ix[k] * vx - p) / dir[k];
      } else {
        step[k] = 0, tdelta[k] = tmax[k] = std::numeric_limits<double>::infinity();
      }
    }
  };
  start(t0, nullptr, nullptr);
  const std::uint64_t sx = 1, sy = static_cast<std::uint64_t>(n[0]), sz = sy * static_cast<std::uint64_t>(n[1]);
  for (;;) {
    ++steps;
    if (ix[0] >= 0 && ix[1] >= 0 && ix[2] >= 0 && ix[0] < n[0] && ix[1] < n[1] && ix[2] < n[2]) {
      // An empty region, else an empty block (a room is mostly air): jump to where the ray
      // leaves it.
      const int bits = !g.region(ix[0] >> RB, ix[1] >> RB, ix[2] >> RB) ? RB : !g.coarse(ix[0] >> CB, ix[1] >> CB, ix[2] >> CB) ? CB : 0;
      if (bits) {
        const std::int64_t C = std::int64_t{1} << bits;
        double tk[3], te = std::numeric_limits<double>::infinity();
        for (int k = 0; k < 3; ++k) {
          tk[k] = std::numeric_limits<double>::infinity();
          if (dir[k] == 0) continue;
          const std::int64_t b = ix[k] >> bits;
          tk[k] = ((dir[k] > 0 ? (b + 1) * C : b * C) * vx - o[k]) / dir[k];
          te = std::min(te, tk[k]);
        }
        if (te > t1) return false;
        std::int64_t lo[3], hi[3];
        for (int k = 0; k < 3; ++k) {
          const std::int64_t b = ix[k] >> bits;
          // Axes whose edge the ray meets at te (a corner: several) move to the next block or region.
          const std::int64_t nb = tk[k] <= te + 1e-12 * (1 + std::fabs(te)) ? b + (dir[k] > 0 ? 1 : -1) : b;
          lo[k] = nb * C, hi[k] = nb * C + C - 1;
          if (nb != b && ((dir[k] > 0 && lo[k] >= n[k]) || (dir[k] < 0 && hi[k] < 0))) return false;  // leaving the grid for good
        }
        start(te, lo, hi);
        continue;
      }
      if (g.bit(ix[0] * sx + ix[1] * sy + ix[2] * sz)) return true;
    }
    const int a = tmax[0] < tmax[1] ? (tmax[0] < tmax[2] ? 0 : 2) : (tmax[1] < tmax[2] ? 1 : 2);
    if (tmax[a] > t1) return false;
    // Leaving the grid for good: nothing more can be hit.
    ix[a] += step[a];
    if ((step[a] > 0 && ix[a] >= n[a]) || (step[a] < 0 && ix[a] < 0)) return false;
    tmax[a] += tdelta[a];
  }
}

}  // namespace

bool DirectionBins::exact(double dx, double dy, double dz, double r, int& i, int& j) const {
  if (r < 1e-6) return false;
  const double el = std::asin(std::clamp(dz / r, -1.0, 1.0));
  j = static_cast<int>(std::floor((el - el0) / bin));
  i = static_cast<int>(std::floor((std::atan2(dy, dx) + M_PI) / bin));
  if (i >= W) i -= W;
  return i >= 0 && j >= 0 && j < H;
}

double DirectionBins::fast_atan2(double y, double x) {
  // Abramowitz & Stegun 4.4.49 on [0, 1] (|error| <= 1e-5), then the octant.
  const double ax = std::fabs(x), ay = std::fabs(y), mx = std::max(ax, ay);
  if (!(mx > 0)) return 0;
  const double t = std::min(ax, ay) / mx, t2 = t * t;
  double a = t * (0.9998660 + t2 * (-0.3302995 + t2 * (0.1801410 + t2 * (-0.0851330 + t2 * 0.0208351))));
  if (ay > ax) a = M_PI_2 - a;
  if (x < 0) a = M_PI - a;
  return y < 0 ? -a : a;
}

bool DirectionBins::fast(double dx, double dy, double dz, double r, int& i, int& j) const {
  if (r < 1e-6) return false;
  const double h = std::sqrt(dx * dx + dy * dy);
  // asin(z / r) = atan2(z, h); at most 3e-5 rad from the library's values (the polynomial's
  // 1e-5, the roundings, a product by 1 / bin for the quotient), so a bin edge farther than
  // that from here is on the same side. Truncation is floor for x >= 0 (std::floor is a
  // call on this target).
  constexpr double kEdge = 3e-5;
  const double inv = 1 / bin, m = kEdge * inv;
  const double fj = (fast_atan2(dz, h) - el0) * inv, fi = (fast_atan2(dy, dx) + M_PI) * inv;
  auto down = [](double x) { return x >= 0 ? static_cast<double>(static_cast<std::int64_t>(x)) : std::floor(x); };
  if (!(h > 0) || !(fj > -1e9 && fj < 1e9)) return exact(dx, dy, dz, r, i, j);
  const double bj = down(fj), bi = down(fi);
  if (fj - bj < m || fj - bj > 1 - m || fi - bi < m || fi - bi > 1 - m) return exact(dx, dy, dz, r, i, j);
  // Outside the rows by more than a bin: no bin, as exact() says.
  if (bj < -1 || bj > H) return false;
  j = static_cast<int>(bj), i = static_cast<int>(bi);
  if (i >= W) i -= W;
  return i >= 0 && j >= 0 && j < H;
}

SpacingMeasures measure_spacing(const PointSource& cloud, std::size_t samples) {
  SpacingMeasures out;
  const std::size_t n = cloud.size();
  if (n < 2) return out;
  // Cells sized so that a cell holds a few dozen points (a pass per size tried, one set of
  // cells held at a time), then the neighbours of evenly strided samples among the 27
  // cells around each.
  double h = 0.2;
  for (int round = 0; round < 5; ++round) {
    std::unordered_set<std::uint64_t> cells;
    cloud.for_each([&](const PointChunk& c) {
      for (std::size_t j = 0; j < c.n; ++j) {
        const float* p = c.xyz + 3 * j;
        auto k = [&](float v) { return static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(v * (1 / h))) + (1 << 20)) & 0x1fffff; };
        cells.insert((k(p[0]) << 42) | (k(p[1]) << 21) | k(p[2]));
      }
    });
    if (static_cast<double>(n) / cells.size() <= 64 || h <= 0.0125) break;
    h /= 2;
  }
  const std::size_t stride = std::max<std::size_t>(1, n / std::max<std::size_t>(1, samples));
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < n; i += stride) idx.push_back(i);
  const std::vector<float> at = cloud.fetch(idx);
  std::vector<double> best(idx.size(), 1e300);
  std::vector<int> within(idx.size(), 0);
  for_each_near(cloud, at, h, [&](std::uint32_t s, const float* q) {
    const float* p = &at[3 * s];
    const double d2 = (p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]);
    if (d2 > 1e-12 && d2 < best[s]) best[s] = d2;
    if (d2 > 1e-12 && d2 <= h * h) ++within[s];
  });
  std::vector<double> nn, area;
  for (std::size_t s = 0; s < best.size(); ++s) {
    if (best[s] < h * h) nn.push_back(std::sqrt(best[s]));
    // On a surface k neighbours within h say pi h^2 / k of it per point.
    if (within[s] > 0) area.push_back(h * std::sqrt(M_PI / within[s]));
  }
  auto median = [](std::vector<double>& v) {
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  out.nearest = nn.empty() ? h : median(nn);
  out.surface = area.empty() ? h : median(area);
  return out;
}

double point_spacing(const PointSource& cloud, std::size_t samples) { return measure_spacing(cloud, samples).nearest; }

Vec3d estimate_origin(const RoomModel& room, double height) {
  std::vector<Vector2d> poly;
  for (auto& p : room.polygon) poly.push_back({p[0], p[1]});
  Vector2d best(0, 0);
  if (!poly.empty()) {
    Vector2d lo = poly[0], hi = poly[0];
    for (auto& p : poly) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
    best = (lo + hi) / 2;
    double best_d = -1e300;
    const double step = std::max((hi - lo).maxCoeff() / 100, 0.01);
    for (double y = lo.y() + step / 2; y < hi.y(); y += step)
      for (double x = lo.x() + step / 2; x < hi.x(); x += step)
        if (inside(poly, x, y)) {
          // Ties (a rectangle's long axis) go to the point nearest the bounding-box centre.
          const double dd = edge_distance(poly, {x, y}) - 1e-3 * (Vector2d(x, y) - (lo + hi) / 2).norm();
          if (dd > best_d) best_d = dd, best = {x, y};
        }
  }
  double z = room.floor_z + height;
  if (room.ceiling_z) z = std::min(z, *room.ceiling_z - 0.2);
  return {best.x(), best.y(), std::max(z, room.floor_z + 0.1)};
}

std::uint64_t surface_cells(const RoomModel& room, const OcclusionOptions& opt) {
  std::uint64_t n = 0;
  for (const auto& s : room.surfaces) {
    const Frame f = make_frame(s, opt.cell, opt.max_cells);
    n += static_cast<std::uint64_t>(f.grid.width) * f.grid.height;
  }
  return n;
}

namespace {

// One room's share of the pass: its surfaces' frames, scanners and what the points gave.
struct RoomPass {
  std::vector<Frame> frames;
  std::vector<Vec3d> origins;  // world
  std::vector<int> scan_of;    // the scan of each origin (-1: estimated)
  std::vector<char> outside;   // per origin: it stands outside the room's outline
  Vector3d lo, hi, room_mid;   // world, the surfaces' corners
  Vector3f a, b;               // local, the box a point must lie in to touch a surface
  bool need_behind = false;
  double t_start = 0;
  OcclusionResult res;
};

RoomPass start_room(const RoomModel& room, const std::vector<std::optional<Vec3d>>& scan_origins, const OcclusionOptions& opt) {
  RoomPass rp;
  rp.t_start = now_seconds();
  OcclusionSummary& sum = rp.res.summary;
  std::vector<Vec3d>& origins = rp.origins;
  for (std::size_t k = 0; k < scan_origins.size(); ++k)
    if (scan_origins[k]) origins.push_back(*scan_origins[k]), rp.scan_of.push_back(static_cast<int>(k));
  if (origins.empty()) {
    origins.push_back(estimate_origin(room, opt.origin_height));
    rp.scan_of.push_back(-1);
    sum.origin_estimated = true;
    char buf[400];
    std::snprintf(buf, sizeof buf,
                  "no scanner origin known: point-less cells are unobserved%s; a virtual viewpoint (%.2f, %.2f, %.2f), the room's interior "
                  "point farthest from its walls, makes a cell empty only where its ray sees points behind the surface",
                  opt.virtual_occlusion ? " (occluded where the virtual viewpoint's ray is blocked)" : "", origins[0][0], origins[0][1],
                  origins[0][2]);
    sum.warnings.push_back(buf);
  }
  std::vector<Vector2d> poly;
  for (auto& p : room.polygon) poly.push_back({p[0], p[1]});
  for (auto& o : origins) rp.outside.push_back(!poly.empty() && !inside(poly, o[0], o[1]));
  for (std::size_t k = 0; k < origins.size(); ++k) {
    const Vec3d& o = origins[k];
    char buf[200];
    if (rp.outside[k]) {
      std::snprintf(buf, sizeof buf, "scanner origin (%.2f, %.2f, %.2f) is outside the room outline: its rays cross walls, so cells seen only by it are occluded",
                    o[0], o[1], o[2]);
      sum.warnings.push_back(buf);
    } else if (!poly.empty() && edge_distance(poly, {o[0], o[1]}) < opt.distance) {
      std::snprintf(buf, sizeof buf, "scanner origin (%.2f, %.2f, %.2f) lies on a wall (within %.2f m): cells behind it are occluded",
                    o[0], o[1], o[2], opt.distance);
      sum.warnings.push_back(buf);
    } else if (o[2] < room.floor_z || (room.ceiling_z && o[2] > *room.ceiling_z)) {
      std::snprintf(buf, sizeof buf, "scanner origin (%.2f, %.2f, %.2f) is below the floor or above the ceiling", o[0], o[1], o[2]);
      sum.warnings.push_back(buf);
    }
  }
  sum.scanners = static_cast<int>(origins.size());

  Vector3d lo(1e300, 1e300, 1e300), hi(-1e300, -1e300, -1e300);
  for (const auto& s : room.surfaces) {
    rp.frames.push_back(make_frame(s, opt.cell, opt.max_cells));
    for (auto& c : s.corners) lo = lo.cwiseMin(v3(c)), hi = hi.cwiseMax(v3(c));
  }
  rp.lo = lo, rp.hi = hi, rp.room_mid = 0.5 * (lo + hi);
  rp.need_behind = sum.origin_estimated && opt.see_through > 0;
  return rp;
}

// Rays and sampling gaps, once the points have been through (depth and the occupancy grid).
// grown: the grid grown by a voxel, made once per grid on first use (rooms share grids).
void finish_room(RoomPass& rp, const OccupancyGrid& grid, const std::function<const OccupancyGrid&()>& grown, const Vector3d& offv,
                 const std::vector<std::optional<RangeImage>>& ranges, const OcclusionOptions& opt, const Context& ctx, int nt) {
  const std::vector<Frame>& frames = rp.frames;
  OcclusionResult& res = rp.res;
  OcclusionSummary& sum = res.summary;
  const std::vector<Vec3d>& origins = rp.origins;
  const bool need_behind = rp.need_behind;
  const Vector3d room_mid = rp.room_mid;
  // Empty or occluded: rays from each scanner to every cell without points.
  std::vector<std::pair<int, int>> rows;  // (surface, row)
  for (std::size_t k = 0; k < frames.size(); ++k)
    for (int r = 0; r < frames[k].grid.height; ++r) rows.push_back({static_cast<int>(k), r});
  std::atomic<std::size_t> n_rays{0}, n_steps{0};
  // grid-relative, and whether the scanner stands outside the room: its rays cross walls,
  // whose sampled shells leak at grazing angles (storey seed 4242: the wall behind a
  // cabinet was "seen" through two walls from the next room's scanner and became a door),
  // so they walk the grid grown by a voxel.
  struct Org {
    Vector3d at;
    bool outside;
    const RangeImage* range;  // outside: what this scanner measured, when known
  };
  std::vector<Org> org;
  for (std::size_t k = 0; k < origins.size(); ++k) {
    const int sc = rp.scan_of[k];
    const bool out = rp.outside[k];
    const RangeImage* ri = out && sc >= 0 && static_cast<std::size_t>(sc) < ranges.size() && ranges[sc] ? &*ranges[sc] : nullptr;
    org.push_back({v3(origins[k]) - offv - v3(grid.min_local()), out, ri});
  }
  bool any_outside = false;
  for (auto& o : org) any_outside = any_outside || o.outside;
  const OccupancyGrid* thick = any_outside ? &grown() : nullptr;
  const double fov0 = std::sin(opt.fov_min_deg * M_PI / 180), fov1 = std::sin(opt.fov_max_deg * M_PI / 180);
  std::vector<Image<std::uint8_t>> behind;  // need_behind: 1 where a ray through the cell met a point behind it
  if (need_behind)
    for (auto& f : frames) behind.emplace_back(f.grid.width, f.grid.height, 0);
  if (sum.origin_estimated)
    for (std::size_t k = 0; k < frames.size(); ++k) res.surfaces[k].blocked = Image<std::uint8_t>(frames[k].grid.width, frames[k].grid.height, 0);
  // A blocked ray from a virtual viewpoint says nothing about where the real sensor went.
  const auto hidden = static_cast<std::uint8_t>(sum.origin_estimated && !opt.virtual_occlusion ? CellLabel::unobserved : CellLabel::occluded);
  // With origins known and no surface_hit, one scanner that sees the cell decides it: the
  // others are not traced, and the nearest go first (a cell is most often seen from its own room).
  const bool first_sight = !opt.surface_hit && !need_behind && !sum.origin_estimated;
  {
    const Vector3d mid = room_mid - offv - v3(grid.min_local());
    std::stable_sort(org.begin(), org.end(), [&](const auto& a, const auto& b) { return (a.at - mid).squaredNorm() < (b.at - mid).squaredNorm(); });
  }
  const double t_ray = now_seconds();
  parallel_for(rows.size(), nt, [&](std::size_t job) {
    if ((job & 63) == 0) {
      ctx.check_cancel();
      ctx.progress("occlusion.raytrace", 20 + 75.0 * job / rows.size());
    }
    const auto [k, r] = rows[job];
    const Frame& f = frames[k];
    SurfaceLabels& out = res.surfaces[k];
    const Vector3d u = v3(f.grid.u), v = v3(f.grid.v), o = v3(f.grid.origin) - offv - v3(grid.min_local());
    const double c = f.grid.cell;
    std::size_t rays = 0, steps = 0;
    for (int i = 0; i < f.grid.width; ++i) {
      std::uint8_t& lab = out.labels.at(i, r);
      if (lab != static_cast<std::uint8_t>(CellLabel::empty)) continue;
      const Vector3d p = o + (i + 0.5) * c * u + (f.grid.height - r - 0.5) * c * v;
      bool seen_empty = false, seen_surface = false, was_blocked = false;
      for (const auto& [s, outside, range] : org) {
        const OccupancyGrid& g = outside ? *thick : grid;
        Vector3d dir = p - s;
        const double T = dir.norm();
        if (T < 1e-9 || T > opt.max_range) continue;
        dir /= T;
        if (dir.z() < fov0 || dir.z() > fov1) continue;  // outside the scanner's field of view
        const double cosi = std::fabs(dir.dot(f.n));
        if (cosi < 1e-3) continue;
        const double t1 = T - opt.distance / cosi, t0 = std::min(0.05, std::max(t1, 0.0));
        ++rays;
        // From outside the room: the scanner's own returns in that direction ended well
        // short of the cell (deeper than a door's reveal in front of it, which a bin's
        // neighbouring return may graze), so it did not see it, whatever gaps the walk found.
        if (range) {
          const double got = range->reach(dir * T, T);
          if (got >= 0 && got < T - 1.5 * opt.distance / cosi) {
            was_blocked = true;
            continue;
          }
        }
        if (t1 <= t0 || !blocked(g, s.data(), dir.data(), t0, t1, steps)) {
          // Arrived: material within `distance` of the surface along the ray (a reveal, a
          // spot between samples) means the scanner saw the surface here.
          if (opt.surface_hit && blocked(grid, s.data(), dir.data(), std::max(t1, t0), T + opt.distance / cosi, steps)) {
            seen_surface = true;
            break;
          }
          if (need_behind && blocked(grid, s.data(), dir.data(), T + opt.distance / cosi, T + opt.see_through / cosi, steps))
            behind[k].at(i, r) = 1;
          seen_empty = true;
          if (first_sight) break;  // nothing another scanner finds can change the label
        } else {
          was_blocked = true;
        }
      }
      lab = seen_surface ? static_cast<std::uint8_t>(CellLabel::occupied) : seen_empty ? static_cast<std::uint8_t>(CellLabel::empty) : hidden;
      if (sum.origin_estimated && was_blocked && !seen_surface && !seen_empty) out.blocked.at(i, r) = 1;
    }
    n_rays += rays, n_steps += steps;
  });
  sum.ray_seconds = now_seconds() - t_ray;
  sum.rays = n_rays, sum.voxel_steps = n_steps;

  // Sampling gaps: a run of empty cells no longer than gap_fill with measured cells at both
  // ends (along a row or a column) is surface the scan pattern skipped, not a hole. Far and
  // grazing parts of a large room are sampled more coarsely than gap_fill: there a run up
  // to gap_fill_max that is no longer than twice the median of the runs around it (within
  // 1 m on its line; at least three of them: a regular pattern of scan lines) is a gap too,
  // when (scanner origins known) the measured cells at its two ends lie on one surface
  // (depths within 3 cm); a
  // window is one long run among short ones and stays, and so does the band of a window
  // between a fan mounted in it and the recessed frame (whether a cell-count median around
  // it reached 3 or stayed at 2 came and went with one point).
  const int gap = static_cast<int>(std::floor(opt.gap_fill / opt.cell + 1e-9));
  const int gap_max = std::max(gap, static_cast<int>(std::floor(opt.gap_fill_max / opt.cell + 1e-9)));
  const int reach = std::max(1, static_cast<int>(std::lround(1.0 / opt.cell)));
  parallel_for(res.surfaces.size(), nt, [&](std::size_t k) {
    SurfaceLabels& s = res.surfaces[k];
    const auto E = static_cast<std::uint8_t>(CellLabel::empty), O = static_cast<std::uint8_t>(CellLabel::occupied);
    Image<std::uint8_t> fill(s.labels.width, s.labels.height, 0);
    struct Run {
      int start, len;
      float da, db;  // depth of the measured (or filled) cells at its two ends
    };
    std::vector<Run> runs;
    std::vector<int> near;
    // Depth per cell for the ends of runs: the measured one, or a filled cell's (the mean of
    // the ends of the run it filled). NaN where neither.
    Image<float> fd = s.depth;
    auto scan_line = [&](int n, auto&& at, auto&& dep, auto&& mark) {
      runs.clear();
      int last_occ = -1;
      for (int x = 0; x < n; ++x) {
        if (at(x) != O) continue;
        if (last_occ >= 0 && x - last_occ > 1) {
          bool all_empty = true;
          for (int y = last_occ + 1; y < x && all_empty; ++y) all_empty = at(y) == E;
          if (all_empty) runs.push_back({last_occ + 1, x - last_occ - 1, dep(last_occ), dep(x)});
        }
        last_occ = x;
      }
      for (std::size_t a = 0, lo = 0, hi = 0; a < runs.size(); ++a) {
        const Run& r = runs[a];
        bool is_gap = r.len <= gap;
        // Both ends on one surface (an end without a depth, ray-occupied, does not object);
        // asked only where real scanners' rays said the run is empty (with an estimated
        // origin the fill is most of the evidence there is: merged clouds lost a door's half).
        const bool one_surface = sum.origin_estimated || !(std::fabs(r.da - r.db) > 0.03f);
        if (!is_gap && r.len <= gap_max && one_surface) {
          while (runs[lo].start + reach < r.start) ++lo;
          while (hi < runs.size() && runs[hi].start <= r.start + reach) ++hi;
          if (hi - lo >= 3) {
            near.clear();
            for (std::size_t b = lo; b < hi; ++b) near.push_back(runs[b].len);
            std::nth_element(near.begin(), near.begin() + near.size() / 2, near.end());
            is_gap = r.len <= 2 * near[near.size() / 2];
          }
        }
        if (is_gap) {
          const float d = std::isnan(r.da) ? r.db : std::isnan(r.db) ? r.da : 0.5f * (r.da + r.db);
          for (int y = r.start; y < r.start + r.len; ++y) mark(y, d);
        }
      }
    };
    // Points on a lattice (every few rows and columns) leave cells that see no sample in
    // their row nor their column: a second round, over the first round's result, closes them.
    for (int round = 0; gap > 0 && round < 3; ++round) {
      std::fill(fill.data.begin(), fill.data.end(), 0);
      Image<float> fill_d(s.labels.width, s.labels.height, std::numeric_limits<float>::quiet_NaN());
      auto mark = [&](int x, int y, float d) {
        fill.at(x, y) = 1;
        if (std::isnan(fill_d.at(x, y))) fill_d.at(x, y) = d;
      };
      for (int r = 0; r < s.labels.height; ++r)
        scan_line(
            s.labels.width, [&](int x) { return s.labels.at(x, r); }, [&](int x) { return fd.at(x, r); },
            [&](int x, float d) { mark(x, r, d); });
      for (int c = 0; c < s.labels.width; ++c)
        scan_line(
            s.labels.height, [&](int y) { return s.labels.at(c, y); }, [&](int y) { return fd.at(c, y); },
            [&](int y, float d) { mark(c, y, d); });
      bool changed = false;
      for (std::size_t i = 0; i < fill.data.size(); ++i)
        if (fill.data[i]) s.labels.data[i] = O, fd.data[i] = fill_d.data[i], changed = true;
      if (!changed) break;
    }
    // No origin known: an empty cell needs a ray that met something behind the surface
    // within 10 cm of it (RGB-D door leaves are sampled every 3 cm or so: single rays slip
    // between their voxels); otherwise nobody is known to have looked there: unobserved.
    if (need_behind) {
      const int R = std::max(1, static_cast<int>(std::lround(0.10 / opt.cell)));
      Integral seen;
      seen.build(s.labels.width, s.labels.height, [&](int x, int y) { return behind[k].at(x, y); });
      for (int y = 0; y < s.labels.height; ++y)
        for (int x = 0; x < s.labels.width; ++x)
          if (s.labels.at(x, y) == E && seen.sum(x - R, y - R, x + R + 1, y + R + 1) == 0)
            s.labels.at(x, y) = static_cast<std::uint8_t>(CellLabel::unobserved);
    }
    update_fractions(s);
  });
  sum.cells = 0;
  for (auto& s : res.surfaces)
    for (auto l : s.labels.data) sum.cells += l != static_cast<std::uint8_t>(CellLabel::none);
  sum.seconds = now_seconds() - rp.t_start;
}

}  // namespace

std::vector<OcclusionResult> label_occlusion(const PointSource& full, const std::vector<RoomModel>& rooms,
                                             const std::vector<std::optional<Vec3d>>& scan_origins, const OcclusionOptions& opt,
                                             const Context& ctx, const std::function<void(const PointChunk&)>& also) {
  opt.check();
  const Vec3d& off = full.offset();
  const Vector3d offv = v3(off);
  const int nt = thread_count(opt.threads);
  std::vector<RoomPass> rps;
  for (const RoomModel& room : rooms) rps.push_back(start_room(room, scan_origins, opt));
  // One occupancy grid over every room's box and its scanners' (a ray from a scanner to a
  // cell stays inside both), filled by the one pass. A grid per room (each anchored at its own
  // box, as when rooms were labelled one at a time) cost a storey of 15 rooms 15 bit sets a
  // point and 15 grids of ~38 MB; one room's grid is anchored as before. Without known
  // origins the voxel follows the spacing (up to 15 cm on a sparse merged cloud) and a shared
  // lattice moves a room's voxels by that much: there (small clouds) each room keeps its own.
  const bool estimated = std::any_of(rps.begin(), rps.end(), [](const RoomPass& r) { return r.res.summary.origin_estimated; });
  // A virtual viewpoint's rays meet sparse clouds (a mapping system's 5-7 cm) through voxels
  // no finer than the spacing: at 2 cm a shelf sampled every 6 cm is a sieve. The surface
  // per point, not the nearest neighbour: a cloud resampled per 6 cm cube has pairs 2 cm
  // apart across cube faces, and at 3.6 cm voxels a column was a sieve (its shadow a door).
  double voxel = opt.voxel, spacing = 0;
  if (estimated) {
    spacing = measure_spacing(full, 4000).surface;
    voxel = std::clamp(1.25 * spacing, opt.voxel, std::max(opt.voxel, 0.8 * opt.distance));
  }
  std::vector<std::pair<Vector3d, Vector3d>> boxes;  // per grid, local
  std::vector<std::size_t> grid_of;
  for (RoomPass& rp : rps) {
    OcclusionSummary& sum = rp.res.summary;
    if (sum.origin_estimated) sum.spacing = spacing;
    sum.voxel = voxel;
    // The points near the room's surfaces: its box, padded by the occupancy distance.
    rp.a = (rp.lo - offv).cast<float>() - Vector3f::Constant(static_cast<float>(opt.distance + 0.01));
    rp.b = (rp.hi - offv).cast<float>() + Vector3f::Constant(static_cast<float>(opt.distance + 0.01));
    Vector3d lo = rp.lo, hi = rp.hi;
    for (auto& o : rp.origins) lo = lo.cwiseMin(v3(o)), hi = hi.cwiseMax(v3(o));
    const Vector3d pad = Vector3d::Constant(opt.distance + voxel + (rp.need_behind ? opt.see_through : 0.0));
    lo = lo - pad - offv, hi = hi + pad - offv;
    std::size_t g = 0;
    if (estimated)
      while (g < boxes.size() && boxes[g].first != lo) ++g;
    if (g == boxes.size()) boxes.push_back({lo, hi});
    boxes[g].first = boxes[g].first.cwiseMin(lo), boxes[g].second = boxes[g].second.cwiseMax(hi);
    grid_of.push_back(g);
  }
  ctx.check_cancel();
  for (RoomPass& rp : rps) rp.res.summary.grids = static_cast<int>(boxes.size());
  std::vector<OccupancyGrid> grids;
  for (auto& [lo, hi] : boxes) grids.push_back(OccupancyGrid::empty(voxel, a3(lo), a3(hi), opt.max_grid_mb << 20));
  std::vector<std::optional<OccupancyGrid>> grown(grids.size());

  // Per surface what the pass needs: the nearest point within `distance` of each cell
  // (full-resolution points), seen through the cell its scanner's ray crossed.
  struct Surf {
    const Frame* f;
    RoomPass* room;
    SurfaceLabels* out;
    Vector3d u, v, o;
    double dl, inv;
    float nx, ny, nz;
  };
  std::vector<std::vector<Surf>> surfs(rps.size());
  for (std::size_t r = 0; r < rps.size(); ++r) {
    RoomPass& rp = rps[r];
    rp.res.surfaces.resize(rp.frames.size());
    for (std::size_t k = 0; k < rp.frames.size(); ++k) {
      const Frame& f = rp.frames[k];
      SurfaceLabels& out = rp.res.surfaces[k];
      out.id = rooms[r].surfaces[k].id, out.kind = rooms[r].surfaces[k].kind, out.grid = f.grid, out.normal = a3(f.n);
      out.unseen = rooms[r].surfaces[k].unseen;
      out.labels = Image<std::uint8_t>(f.grid.width, f.grid.height, static_cast<std::uint8_t>(CellLabel::none));
      out.depth = Image<float>(f.grid.width, f.grid.height, std::numeric_limits<float>::quiet_NaN());
      surfs[r].push_back({&f, &rp, &out, v3(f.grid.u), v3(f.grid.v), v3(f.grid.origin) - offv, f.d + f.n.dot(offv), 1.0 / f.grid.cell,
                          static_cast<float>(f.n.x()), static_cast<float>(f.n.y()), static_cast<float>(f.n.z())});
    }
  }
  std::vector<std::optional<Vector3d>> local_origin;
  for (auto& o : scan_origins) local_origin.push_back(o ? std::optional<Vector3d>(v3(*o) - offv) : std::nullopt);
  // Without any scan information a single known scanner saw every point.
  const bool scans = !full.scan_starts().empty();
  const bool one_scan = !scans && local_origin.size() == 1 && local_origin[0];
  const double dist = opt.distance;
  // The surfaces' depth is worked out by groups of rooms (each room's images its own) and,
  // when there are fewer rooms than jobs to keep every core busy (a hall), by parts of each
  // chunk too: parts after the first write images of their own, merged in point order after
  // the pass (the first nearest point wins as in one thread).
  const std::size_t want = 2 * static_cast<std::size_t>(nt);
  const std::size_t groups = std::max<std::size_t>(1, std::min(rps.size(), want));
  const std::size_t parts = (want + groups - 1) / groups;
  std::vector<std::vector<std::vector<Image<float>>>> own(parts);  // [part][room][surface], parts >= 1
  for (std::size_t q = 1; q < parts; ++q) {
    own[q].resize(rps.size());
    for (std::size_t r = 0; r < rps.size(); ++r)
      for (const Surf& sf : surfs[r]) own[q][r].emplace_back(sf.f->grid.width, sf.f->grid.height, std::numeric_limits<float>::quiet_NaN());
  }
  const std::size_t depth_jobs = groups * parts;
  // Scanners standing outside some room: what each measured, per direction (about 1.2 MB a
  // scan; past 128 MB, an RGB-D sweep's hundreds of frames, the rest walk the voxels alone).
  std::vector<std::optional<RangeImage>> ranges(local_origin.size());
  std::size_t range_bytes = 0;
  if (scans)
    for (const RoomPass& rp : rps)
      for (std::size_t k = 0; k < rp.origins.size(); ++k) {
        const int sc = rp.scan_of[k];
        if (sc >= 0 && !ranges[sc] && rp.outside[k] && range_bytes < (128u << 20)) {
          ranges[sc].emplace(opt.fov_min_deg * M_PI / 180, opt.fov_max_deg * M_PI / 180);
          range_bytes += ranges[sc]->cm.size() * sizeof(std::uint16_t);
        }
      }
  std::size_t seen = 0;
  full.for_each([&](const PointChunk& c) {
    ctx.check_cancel();
    ctx.progress("occlusion.raytrace", 20.0 * seen / std::max<std::size_t>(1, full.size()));
    seen += c.n;
    const std::optional<Vector3d>* so = nullptr;
    if (one_scan) so = &local_origin[0];
    else if (scans && c.scan >= 0 && static_cast<std::size_t>(c.scan) < local_origin.size() && local_origin[c.scan]) so = &local_origin[c.scan];
    // Jobs over the chunk: each grid's bits, then the surfaces' depth by (group, part), the
    // range images and `also`, on every core.
    const std::size_t per = (c.n + parts - 1) / parts;
    RangeImage* ri = so && scans && ranges[c.scan] ? &*ranges[c.scan] : nullptr;
    parallel_for(grids.size() + depth_jobs + 2, nt, [&](std::size_t job) {
      if (job == grids.size() + depth_jobs + 1) {
        if (also) also(c);  // beside the jobs (it was a tenth of a second on one core, on large)
        return;
      }
      if (job < grids.size()) {
        for (std::size_t j = 0; j < c.n; ++j) grids[job].add(c.xyz + 3 * j);
        return;
      }
      if (job == grids.size() + depth_jobs) {
        if (ri)
          for (std::size_t j = 0; j < c.n; ++j) ri->add(Vector3d(c.xyz[3 * j], c.xyz[3 * j + 1], c.xyz[3 * j + 2]) - **so);
        return;
      }
      const std::size_t group = (job - grids.size()) % groups, part = (job - grids.size()) / groups;
      for (std::size_t j = part * per, je = std::min(c.n, (part + 1) * per); j < je; ++j) {
        const float* p = c.xyz + 3 * j;
        for (std::size_t r = group; r < rps.size(); r += groups) {
          const RoomPass& rp = rps[r];
          if (!(p[0] >= rp.a.x() && p[0] <= rp.b.x() && p[1] >= rp.a.y() && p[1] <= rp.b.y() && p[2] >= rp.a.z() && p[2] <= rp.b.z())) continue;
          for (std::size_t k = 0; k < surfs[r].size(); ++k) {
            const Surf& sf = surfs[r][k];
            const double e = sf.nx * p[0] + sf.ny * p[1] + sf.nz * p[2] + sf.dl;
            if (std::fabs(e) > dist) continue;
            Vector3d q = Vector3d(p[0], p[1], p[2]);
            // A point off the plane (a window reveal, a frame) occupies the cell its scanner saw it
            // through: where the ray to it crosses the plane, not the foot of its normal.
            if (so) {
              const Vector3d ray = q - **so;
              const double dn = ray.dot(sf.f->n);
              // |dn| > 1e-6 |ray|, squared: no square root per point (a tenth of the pass).
              if (dn * dn > 1e-12 * ray.squaredNorm()) q -= ray * (e / dn);
            }
            q -= sf.o;
            const int W = sf.f->grid.width, H = sf.f->grid.height;
            const double s = q.dot(sf.u) * sf.inv, t = q.dot(sf.v) * sf.inv;
            if (s < 0 || t < 0 || s >= W || t >= H) continue;
            const int ci = static_cast<int>(s), cj = static_cast<int>(t);
            if (!sf.f->mask[static_cast<std::size_t>(cj) * W + ci]) continue;
            float& dd = (part ? own[part][r][k] : sf.out->depth).at(ci, H - 1 - cj);
            if (!(std::fabs(dd) <= std::fabs(e))) dd = static_cast<float>(e);
          }
        }
      }
    });
  });
  for (std::size_t q = 1; q < parts; ++q)
    for (std::size_t r = 0; r < rps.size(); ++r)
      for (std::size_t k = 0; k < surfs[r].size(); ++k) {
        std::vector<float>& a = surfs[r][k].out->depth.data;
        const std::vector<float>& b = own[q][r][k].data;
        for (std::size_t i = 0; i < a.size(); ++i)
          if (!std::isnan(b[i]) && !(std::fabs(a[i]) <= std::fabs(b[i]))) a[i] = b[i];
      }
  own.clear();
  for (OccupancyGrid& g : grids) g.summarise();
  ctx.check_cancel();
  std::vector<OcclusionResult> out;
  for (std::size_t r = 0; r < rps.size(); ++r) {
    RoomPass& rp = rps[r];
    for (std::size_t k = 0; k < rp.frames.size(); ++k) {
      const Frame& f = rp.frames[k];
      SurfaceLabels& o = rp.res.surfaces[k];
      const int W = f.grid.width, H = f.grid.height;
      for (int j = 0; j < H; ++j)
        for (int i = 0; i < W; ++i)
          if (f.mask[static_cast<std::size_t>(j) * W + i])
            o.labels.at(i, H - 1 - j) = static_cast<std::uint8_t>(std::isnan(o.depth.at(i, H - 1 - j)) ? CellLabel::empty : CellLabel::occupied);
    }
    ctx.progress("occlusion.raytrace", 20);
    // A room's seconds are its rays; the shared pass (and the setup) count in the first's.
    rp.t_start = r == 0 ? rps[0].t_start : now_seconds();
    const std::size_t gi = grid_of[r];
    finish_room(rp, grids[gi], [&]() -> const OccupancyGrid& {
      if (!grown[gi]) grown[gi] = grids[gi].dilated();
      return *grown[gi];
    }, offv, ranges, opt, ctx, nt);
    out.push_back(std::move(rp.res));
    // The last room of a grid frees it (and its grown copy).
    if (std::find(grid_of.begin() + r + 1, grid_of.end(), gi) == grid_of.end()) grids[gi] = OccupancyGrid(), grown[gi].reset();
  }
  ctx.progress("occlusion.raytrace", 100);
  return out;
}

OcclusionResult label_occlusion(const PointCloud& full, const RoomModel& room, const std::vector<std::optional<Vec3d>>& scan_origins,
                                const OcclusionOptions& opt, const Context& ctx) {
  return std::move(label_occlusion(CloudPoints(full), std::vector<RoomModel>{room}, scan_origins, opt, ctx).front());
}

void update_fractions(SurfaceLabels& s) {
  std::size_t cnt[6] = {};
  for (auto l : s.labels.data) ++cnt[std::min<std::size_t>(l, 5)];
  const double tot = static_cast<double>(cnt[1] + cnt[2] + cnt[3] + cnt[4] + cnt[5]);
  if (tot > 0)
    s.occupied = cnt[1] / tot, s.occluded = cnt[2] / tot, s.empty = cnt[3] / tot, s.opening = cnt[4] / tot, s.unobserved = cnt[5] / tot;
}

void write_surface_images(const SurfaceLabels& s, const std::string& dir) {
  namespace fs = std::filesystem;
  fs::create_directories(dir);
  std::vector<std::uint8_t> rgb(s.labels.data.size() * 3);
  for (std::size_t i = 0; i < s.labels.data.size(); ++i) {
    const auto& c = kLabelPalette[std::min<std::size_t>(s.labels.data[i], kLabelPalette.size() - 1)];
    rgb[3 * i] = c[0], rgb[3 * i + 1] = c[1], rgb[3 * i + 2] = c[2];
  }
  write_png_rgb((fs::path(dir) / (s.id + "_labels.png")).string(), s.labels.width, s.labels.height, rgb);
  Image<std::uint16_t> d(s.depth.width, s.depth.height, 0);
  for (std::size_t i = 0; i < d.data.size(); ++i) {
    const float v = s.depth.data[i];
    if (!std::isnan(v)) d.data[i] = static_cast<std::uint16_t>(std::clamp(std::lround(32768 + v * 10000.0), 1L, 65535L));
  }
  write_png((fs::path(dir) / (s.id + "_depth.png")).string(), d);
}

}  // namespace roomtrace
