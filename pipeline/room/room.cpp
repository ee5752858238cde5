#include "pipeline/room/room.hpp"

#include <cmath>
#include <sstream>

#include "pipeline/core/error.hpp"
#include "pipeline/room/storey.hpp"

namespace roomtrace {

void RoomOptions::check() const {
  auto bad = [](const char* f, double v, const char* rule) {
    std::ostringstream s;
    s << "RoomOptions." << f << " = " << v << ": " << rule;
    throw OptionError(s.str());
  };
  if (!(angle_epsilon_deg > 0 && angle_epsilon_deg < 30)) bad("angle_epsilon_deg", angle_epsilon_deg, "must be within (0, 30) degrees");
  if (!(min_floor_area > 0)) bad("min_floor_area", min_floor_area, "must be positive");
  if (!(layer_merge > 0 && layer_merge < 1)) bad("layer_merge", layer_merge, "must be within (0, 1) m");
  if (!(max_gap >= 0)) bad("max_gap", max_gap, "must be >= 0 m");
  if (!(min_support > 0)) bad("min_support", min_support, "must be positive");
  if (!(merge_angle_deg > 0 && merge_angle_deg < 30)) bad("merge_angle_deg", merge_angle_deg, "must be within (0, 30) degrees");
  if (!(merge_offset > 0)) bad("merge_offset", merge_offset, "must be positive");
  if (!(plan_cell >= 0.02 && plan_cell <= 1)) bad("plan_cell", plan_cell, "must be within [0.02, 1] m");
  if (!(extend >= 0 && extend <= 10)) bad("extend", extend, "must be within [0, 10] m");
  if (!(wall_top_tolerance > 0)) bad("wall_top_tolerance", wall_top_tolerance, "must be positive");
  if (!(min_wall_span > 0)) bad("min_wall_span", min_wall_span, "must be positive");
  if (!(door_min_width > 0 && door_max_width > door_min_width)) bad("door_max_width", door_max_width, "must exceed door_min_width > 0");
  if (!(smoothness >= 0)) bad("smoothness", smoothness, "must be >= 0");
  if (!(min_wall_length >= 0 && min_wall_length < 2)) bad("min_wall_length", min_wall_length, "must be within [0, 2) m");
  if (!(min_room_area > 0)) bad("min_room_area", min_room_area, "must be positive");
  if (!(wall_margin >= 0 && wall_margin < 0.5)) bad("wall_margin", wall_margin, "must be within [0, 0.5) m");
  if (!(max_wall_thickness > 0.03)) bad("max_wall_thickness", max_wall_thickness, "must exceed 0.03 m");
}

RoomModel build_room(const PointCloud& cloud, const PlanesResult& pr, const std::vector<Vec3d>& origins, const RoomOptions& opt) {
  Storey st = build_storey(cloud, pr, std::vector<std::optional<Vec3d>>(origins.begin(), origins.end()), opt);
  std::size_t best = 0;
  double best_area = -1;
  for (std::size_t k = 0; k < st.rooms.size(); ++k) {
    const auto& p = st.rooms[k].polygon;
    double a2 = 0;
    for (std::size_t i = 0, j = p.size() - 1; i < p.size(); j = i++) a2 += p[j][0] * p[i][1] - p[i][0] * p[j][1];
    if (std::fabs(a2) > best_area) best_area = std::fabs(a2), best = k;
  }
  RoomModel r = std::move(st.rooms[best]);
  r.id = "R1";
  for (auto& s : r.surfaces) s.id = "R1" + s.id.substr(s.id.find('.'));
  r.summary.planes_in = st.summary.planes_in, r.summary.horizontal = st.summary.horizontal, r.summary.vertical = st.summary.vertical;
  r.summary.other = st.summary.other, r.summary.discarded = st.summary.discarded, r.summary.seconds = st.summary.seconds;
  r.summary.wall_pieces = st.summary.candidates;
  r.summary.warnings = st.summary.warnings;
  return r;
}

}  // namespace roomtrace
