#pragma once
// A job's memory, estimated from what is known before the heavy work and held against its
// budget (JobOptions::memory_mb; the daemon's job_memory_mb), so a job too large for it is
// refused with the size, the budget and the option instead of being killed halfway.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/io/manifest.hpp"
#include "pipeline/occlusion/occlusion.hpp"

namespace roomtrace {

// Peak resident memory of a job (MiB): fixed + per input point + the occupancy grids + per
// surface cell. The constants are measured on the pipeline as it is (README "Memory budget");
// when a stage holds less per point, change them here.
struct MemoryEstimate {
  // Measured with /usr/bin/time -v and stats.peak_rss_mb_by_stage (2026-12-18): the 9 432-point
  // sample peaks at 76 MiB; the storey (25.6 M points, 3.3 M cells) at 658 MiB in planes.rht
  // (xyz of every point, the reduced cloud, the detector's pool): (658 - 76) / 25.6 M = 23.8 B;
  // the office (0.9 M points) at 100 MiB. Openings and inpainting add ~14 B per surface cell
  // on the storey. The sum is an upper bound: the grid and the cells live after the planes' peak.
  static constexpr double kBaseMiB = 80;         // the process with no points (code, OpenCV, the SVM, stacks)
  static constexpr double kBytesPerPoint = 24;   // per input point, at the peak stage
  static constexpr double kBytesPerCell = 16;    // per surface cell: labels + depth held from occlusion on, each surface's images
  std::uint64_t points = 0, grid_bytes = 0, surface_cells = 0;
  double mib() const;
  std::string describe() const;  // "25600000 points, a 600 x 400 x 150 voxel grid (4.3 MiB), ..."
  std::array<std::int64_t, 3> grid_dims{0, 0, 0};
};

// Where the budget comes from, as a user would change it: "memory_mb" (job option,
// `--memory-mb`) or the daemon's "job_memory_mb".
struct MemoryBudget {
  std::uint64_t mib = 0;  // 0 = no budget
  std::string option = "memory_mb";
};

// Throws OptionError when e needs more than the budget: "<what>: needs about X MiB (<describe>),
// more than the memory budget of B MiB (<option>)".
void check_memory(const MemoryEstimate& e, const MemoryBudget& b, const std::string& what);

// The job's input points from the file headers (io::count_inputs, which also refuses a header
// promising more points than its file holds), checked against the budget. Returns the count.
std::uint64_t check_input_memory(const std::vector<io::InputCount>& counts, const MemoryBudget& b);

// The occupancy grid label_occlusion builds for each room spans at most the cloud's extent
// (m, ingest's bounding box) padded by the ray distances (see_through too when no scanner
// origin is known); checked against
// occlusion.max_grid_mb and the budget right after ingest, before the heavy stages.
MemoryEstimate check_grid_memory(std::uint64_t points, const std::array<double, 3>& extent, bool origins_known, const OcclusionOptions& o,
                                 const MemoryBudget& b);

// With the rooms found: their surface grids' cells (occlusion.cell) added to e, checked
// before the occlusion stage makes them.
void check_surface_memory(MemoryEstimate e, const std::vector<RoomModel>& rooms, const OcclusionOptions& o, const MemoryBudget& b);

}  // namespace roomtrace
