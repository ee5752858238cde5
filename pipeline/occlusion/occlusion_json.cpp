#include "pipeline/occlusion/occlusion_json.hpp"

namespace roomtrace {
using nlohmann::json;

json to_json(const SurfaceGrid& g) {
  return {{"origin", g.origin}, {"u", g.u}, {"v", g.v}, {"cell", g.cell}, {"width", g.width}, {"height", g.height}};
}

json to_json(const OcclusionSummary& s) {
  return {{"cells", s.cells}, {"rays", s.rays}, {"voxel_steps", s.voxel_steps}, {"scanners", s.scanners}, {"grids", s.grids},
          {"origin_estimated", s.origin_estimated}, {"spacing_m", s.spacing}, {"voxel_m", s.voxel}, {"seconds", s.seconds}, {"ray_seconds", s.ray_seconds},
          {"voxel_steps_per_s", s.ray_seconds > 0 ? s.voxel_steps / s.ray_seconds : 0.0}};
}

void read_options(JsonFields& f, OcclusionOptions& o) {
  f.get("cell", o.cell).get("distance", o.distance).get("voxel", o.voxel).get("fov_min_deg", o.fov_min_deg)
      .get("fov_max_deg", o.fov_max_deg).get("max_range", o.max_range).get("origin_height", o.origin_height)
      .get("gap_fill", o.gap_fill).get("gap_fill_max", o.gap_fill_max).get("see_through", o.see_through).get("max_cells", o.max_cells).get("max_grid_mb", o.max_grid_mb).get("surface_hit", o.surface_hit).get("virtual_occlusion", o.virtual_occlusion).get("threads", o.threads);
}

}  // namespace roomtrace
