#include "pipeline/job/budget.hpp"

#include <cmath>
#include <cstdio>

#include "pipeline/core/error.hpp"

namespace roomtrace {

double MemoryEstimate::mib() const {
  return kBaseMiB + (static_cast<double>(held_points) * kBytesPerHeldPoint + static_cast<double>(grid_copies) * static_cast<double>(grid_bytes) +
                     static_cast<double>(surface_cells) * kBytesPerCell) / 1048576.0;
}

std::string MemoryEstimate::describe() const {
  char b[256];
  std::string s = std::to_string(points) + " points";
  if (grid_bytes > 0) {
    std::snprintf(b, sizeof b, ", a %lld x %lld x %lld voxel occupancy grid (%.0f MiB)", static_cast<long long>(grid_dims[0]),
                  static_cast<long long>(grid_dims[1]), static_cast<long long>(grid_dims[2]), grid_bytes / 1048576.0);
    s += b;
  }
  if (surface_cells > 0) s += ", " + std::to_string(surface_cells) + " surface cells";
  return s;
}

void check_memory(const MemoryEstimate& e, const MemoryBudget& b, const std::string& what) {
  if (b.mib == 0 || e.mib() <= static_cast<double>(b.mib)) return;
  char m[160];
  std::snprintf(m, sizeof m, "needs about %.0f MiB", std::ceil(e.mib()));
  throw OptionError(what + ": " + m + " (" + e.describe() + "), more than the memory budget of " + std::to_string(b.mib) + " MiB (" + b.option +
                    "); raise " + b.option + " or give fewer points");
}

MemoryEstimate check_input_memory(const std::vector<io::InputCount>& counts, const MemoryBudget& b) {
  MemoryEstimate e;
  for (const auto& c : counts) e.points += c.points, e.held_points = std::max(e.held_points, c.points);
  e.grid_copies = 0;
  check_memory(e, b, counts.size() == 1 ? counts[0].file : std::to_string(counts.size()) + " scans");
  return e;
}

MemoryEstimate check_grid_memory(MemoryEstimate points, const std::array<double, 3>& extent, bool origins_known, const OcclusionOptions& o,
                                 const MemoryBudget& b) {
  // label_occlusion: a room's grid covers its surfaces and every scanner, padded by
  // distance + voxel (+ see_through without origins), plus 3 voxels of OccupancyGrid::build;
  // no room's grid is larger than the whole cloud's so padded.
  MemoryEstimate e = points;
  e.grid_copies = 2;
  const double pad = o.distance + o.voxel + (origins_known ? 0.0 : o.see_through);
  double cells = 1;
  for (int k = 0; k < 3; ++k) {
    e.grid_dims[k] = static_cast<std::int64_t>(std::ceil((extent[k] + 2 * pad) / o.voxel)) + 3;
    cells *= static_cast<double>(e.grid_dims[k]);
  }
  e.grid_bytes = static_cast<std::uint64_t>(cells / 8);
  if (static_cast<double>(e.grid_bytes) > static_cast<double>(o.max_grid_mb) * 1048576.0)
    throw OptionError("occupancy grid of " + std::to_string(e.grid_dims[0]) + " x " + std::to_string(e.grid_dims[1]) + " x " +
                      std::to_string(e.grid_dims[2]) + " voxels (the cloud's extent at occlusion.voxel = " + std::to_string(o.voxel) +
                      " m) needs " + std::to_string(e.grid_bytes >> 20) + " MiB, more than occlusion.max_grid_mb = " + std::to_string(o.max_grid_mb) +
                      "; raise occlusion.voxel or occlusion.max_grid_mb");
  // Occlusion holds the grid and, for scanners outside the room (every storey), a copy grown
  // by a voxel (OccupancyGrid::dilated).
  check_memory(e, b, "the occupancy grid");
  return e;
}

MemoryEstimate check_surface_memory(MemoryEstimate e, const std::vector<RoomModel>& rooms, bool origins_known, const OcclusionOptions& o,
                                    const MemoryBudget& b) {
  for (const RoomModel& r : rooms) e.surface_cells += surface_cells(r, o);
  // label_occlusion's one grid over every room, and its grown copy; with no scanner known a
  // grid per room (as before 2026-12-21) and a grown copy.
  e.grid_copies = origins_known ? 2 : static_cast<int>(rooms.size()) + 1;
  check_memory(e, b, "the surface grids");
  return e;
}

}  // namespace roomtrace
