#pragma once
// Occlusion labeling (stage `occlusion.raytrace`, after Adan & Huber 2011): every room
// surface as a grid of cells labelled occupied, occluded or empty by the points near it
// and by rays from each scanner position through a voxel occupancy grid.
#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/core/context.hpp"
#include "pipeline/core/labels.hpp"
#include "pipeline/core/point_cloud.hpp"
#include "pipeline/core/point_source.hpp"
#include "pipeline/imageio/png.hpp"
#include "pipeline/room/room.hpp"

namespace roomtrace {

struct OcclusionOptions {
  double cell = 0.02;            // m, edge of a surface cell
  double distance = 0.10;        // m, points within this of a surface (either side) occupy it
  double voxel = 0.02;           // m, occupancy voxel the rays walk (finer leaks through sparse clutter, coarser swells shadows)
  double fov_min_deg = -40;      // deg, lowest elevation a scanner sees (cells below: unobserved by it)
  double fov_max_deg = 60;       // deg, highest elevation a scanner sees
  double max_range = 100;        // m, cells farther from a scanner are unobserved by it
  double origin_height = 1.5;    // m above the floor, for an estimated scanner origin
  double gap_fill = 0.08;        // m, runs of point-less but visible cells up to this long between
                                 // occupied cells are sampling gaps, labelled occupied
  double gap_fill_max = 0.30;    // m, longer runs too when no longer than twice the runs around them (coarse far sampling)
  double see_through = 1.0;      // m, with no scanner origin known: an arriving ray makes a cell empty only if it
                                 // meets a point this far behind the surface (0 = off), see label_occlusion
  std::uint64_t max_cells = 20'000'000;  // cells per surface, a memory guard
  std::uint64_t max_grid_mb = 2048;      // MiB of the voxel occupancy grid
  bool virtual_occlusion = false;  // no origin known: a cell whose ray from the virtual viewpoint is blocked is occluded
                                  // (off: unobserved; a mapping system's path is unknown, another spot saw past the blocker)
  bool surface_hit = false;      // also occupied: a ray that arrives meets voxels within `distance`
                                 // of the surface (off by default: voxels swell opening edges)
  int threads = 0;               // 0 = all cores
  void check() const;            // throws OptionError naming the field
};

// Cell (column i, row r; row 0 at the top) centre = origin + (i + 0.5) cell u + (height - r - 0.5) cell v;
// the convention of model.json's "grid" and of the generator's truth grids. World frame.
struct SurfaceGrid {
  Vec3d origin{0, 0, 0}, u{1, 0, 0}, v{0, 1, 0};
  double cell = 0.02;
  int width = 0, height = 0;
};

struct SurfaceLabels {
  std::string id, kind;
  SurfaceGrid grid;
  Vec3d normal{0, 0, 1};       // unit, into the room (depth is measured along it)
  Image<std::uint8_t> labels;  // CellLabel values
  Image<float> depth;          // signed distance (m, + into the room) of the nearest point; NaN where none
  Image<std::uint8_t> blocked; // no origin known: 1 where the virtual viewpoint's ray met something before the surface (else empty)
  bool unseen = false;         // a wall the room stage closed where none was seen: nothing to inpaint
  double occupied = 0, occluded = 0, empty = 0, opening = 0, unobserved = 0;  // fractions of the surface's cells
};

struct OcclusionSummary {
  std::size_t cells = 0, rays = 0, voxel_steps = 0;
  int scanners = 0;
  int grids = 0;  // occupancy grids the pass filled: one over every room when origins are known
  bool origin_estimated = false;
  double spacing = 0;  // m, surface per point of the cloud, square-rooted (measured when no origin is known)
  double voxel = 0;    // m, the voxel the rays walked
  double seconds = 0, ray_seconds = 0;
  std::vector<std::string> warnings;
};

struct OcclusionResult {
  std::vector<SurfaceLabels> surfaces;  // in the room's surface order
  OcclusionSummary summary;
};

// Cells of the room's surface grids at opt.cell (the grids label_occlusion makes), known
// before any ray is cast: a job's memory is checked against its budget with it. Throws the
// OptionError of occlusion.max_cells for a surface past it.
std::uint64_t surface_cells(const RoomModel& room, const OcclusionOptions& opt);

// full: the full-resolution points (not the reduced set), attribute scan_id naming each
// point's scan; scan_origins: each scan's scanner position (world), when known. With no
// origin at all, a virtual viewpoint is placed (warning), and since nobody knows where the
// sensor looked, a cell is empty only where the ray through it shows what is behind (a door
// leaf, a window pane, the next room within see_through); every other point-less cell is
// unobserved (occluded with virtual_occlusion, where the virtual ray is blocked). Throws OptionError when a surface or the
// voxel grid would exceed its memory guard, naming the size and the option.
OcclusionResult label_occlusion(const PointCloud& full, const RoomModel& room, const std::vector<std::optional<Vec3d>>& scan_origins,
                                const OcclusionOptions& opt, const Context& ctx = {});

// Every room of a storey from one streaming pass over `full` (scan of each point from its
// chunk): one occupancy grid over all rooms and scanners, each surface cell's nearest point;
// then rays per room. `also` sees every chunk of that pass too (the job's other
// accumulators), in order, on a thread beside the pass's own work. One result per room, in order.
std::vector<OcclusionResult> label_occlusion(const PointSource& full, const std::vector<RoomModel>& rooms,
                                             const std::vector<std::optional<Vec3d>>& scan_origins, const OcclusionOptions& opt,
                                             const Context& ctx = {}, const std::function<void(const PointChunk&)>& also = {});

struct SpacingMeasures {
  double nearest = 0;  // m, median nearest-neighbour distance
  double surface = 0;  // m, sqrt of the surface per point (neighbours within a radius, median):
                       // a cloud resampled one point per 6 cm cube has neighbours 2-3 cm apart
                       // across cube faces, yet a point per ~5 cm of surface
};
// Both measures over about `samples` evenly strided points (0 for fewer than two points).
SpacingMeasures measure_spacing(const PointSource& cloud, std::size_t samples);
// Median nearest-neighbour distance of about `samples` evenly strided points (m; 0 for fewer
// than two points).
double point_spacing(const PointSource& cloud, std::size_t samples);
inline double point_spacing(const PointCloud& cloud, std::size_t samples) { return point_spacing(CloudPoints(cloud), samples); }

// The direction bins of a scanner's range image (occlusion's scanners standing outside a
// room): row j of elevation el0 + j bin, column i of azimuth -pi + i bin, W x H of them.
// exact() is the rule (asin and atan2 of the library); fast() gives the same bins from a
// polynomial arctangent (error below 1e-5 rad) and takes exact()'s path for a direction
// within 3e-5 rad of a bin edge, where the two could disagree: the storey's occlusion pass
// bins every one of its 205 M points, and asin + atan2 were 8 % of the job's CPU.
struct DirectionBins {
  double el0 = 0, bin = 1;
  int W = 0, H = 0;
  // false when the direction (d, |d| = r) has no bin: r ~ 0, or outside the elevation rows.
  bool exact(double dx, double dy, double dz, double r, int& i, int& j) const;
  bool fast(double dx, double dy, double dz, double r, int& i, int& j) const;
  static double fast_atan2(double y, double x);  // |error| <= 1e-5 rad; (0, 0): 0
};

// A scanner position for scans without one: the interior point of the floor polygon farthest
// from its edges, origin_height above the floor (below the ceiling).
Vec3d estimate_origin(const RoomModel& room, double height);

// Recomputes occupied/occluded/empty/opening/unobserved from the label image (fractions of the
// surface's cells; cells outside the surface do not count).
void update_fractions(SurfaceLabels& s);

// Writes <dir>/<id>_labels.png (palette of labels.hpp) and <dir>/<id>_depth.png
// (16 bit: 0 = no point, else depth_m = (value - 32768) / 10000).
void write_surface_images(const SurfaceLabels& s, const std::string& dir);

}  // namespace roomtrace
