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

// Peak resident memory of a job (MiB): fixed + per point of the largest scan (raw points are
// streamed: one scan is held while it is read and spilled) + the occupancy grids + per surface
// cell. The constants are measured on the pipeline as it is (README "Memory budget").
struct MemoryEstimate {
  // Measured with /usr/bin/time -v and stats.peak_rss_mb_by_stage (2026-12-18): the 9 432-point
  // sample peaks at 76 MiB; `large` (28.8 M points in two scans of 14.4 M) at 329 MiB while a
  // scan is read: (329 - 76) / 14.4 M = 18.4 B; the storey (25.6 M points in 16 scans, 15 rooms,
  // 3.3 M cells) at 584-607 MiB in occlusion, every room's grid held at once (37 MiB each) and
  // one grown copy; a 205 M-point storey at 627 MiB. Openings and inpainting add ~14 B per cell.
  static constexpr double kBaseMiB = 80;              // the process with no points (code, OpenCV, the SVM, stacks)
  static constexpr double kBytesPerHeldPoint = 20;    // per point of the largest scan, while it is read
  static constexpr double kBytesPerCell = 16;         // per surface cell: labels + depth held from occlusion on, each surface's images
  std::uint64_t points = 0;       // all the inputs' (for the message)
  std::uint64_t held_points = 0;  // the largest scan's
  std::uint64_t grid_bytes = 0, surface_cells = 0;
  int grid_copies = 2;  // the occupancy grid(s) held through occlusion's pass, and grown copies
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
MemoryEstimate check_input_memory(const std::vector<io::InputCount>& counts, const MemoryBudget& b);

// The occupancy grid label_occlusion builds for each room spans at most the cloud's extent
// (m, ingest's bounding box) padded by the ray distances (see_through too when no scanner
// origin is known); checked against
// occlusion.max_grid_mb and the budget right after ingest, before the heavy stages.
MemoryEstimate check_grid_memory(MemoryEstimate points, const std::array<double, 3>& extent, bool origins_known, const OcclusionOptions& o,
                                 const MemoryBudget& b);

// With the rooms found: their surface grids' cells (occlusion.cell) added to e, checked
// before the occlusion stage makes them.
MemoryEstimate check_surface_memory(MemoryEstimate e, const std::vector<RoomModel>& rooms, bool origins_known, const OcclusionOptions& o,
                                    const MemoryBudget& b);

}  // namespace roomtrace
