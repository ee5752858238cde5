#include "pipeline/room/room_json.hpp"

namespace roomtrace {
using nlohmann::json;

json to_json(const RoomModel& r) {
  json surfaces = json::array();
  for (const auto& s : r.surfaces) {
    json planes = json::array();
    for (int k : s.planes) planes.push_back("P" + std::to_string(k + 1));
    surfaces.push_back({{"id", s.id}, {"kind", s.kind}, {"plane", {{"normal", s.normal}, {"d", s.d}}}, {"corners", s.corners},
                        {"rms", s.rms}, {"inliers", s.inliers}, {"from_planes", planes}, {"openings", json::array()}});
  }
  return {{"id", r.id}, {"floor_z", r.floor_z}, {"ceiling_z", r.ceiling_z ? json(*r.ceiling_z) : json(nullptr)},
          {"polygon", r.polygon}, {"surfaces", surfaces}};
}

json to_json(const RoomSummary& s) {
  json d = json::object();
  for (auto& [why, n] : s.discarded) d[why] = n;
  return {{"planes_in", s.planes_in}, {"horizontal", s.horizontal}, {"vertical", s.vertical}, {"other", s.other},
          {"wall_pieces", s.wall_pieces}, {"walls", s.walls}, {"discarded", d}, {"alpha", s.alpha}, {"band_z", s.band}, {"seconds", s.seconds}};
}

void read_options(JsonFields& f, RoomOptions& o) {
  f.get("angle_epsilon_deg", o.angle_epsilon_deg).get("min_floor_area", o.min_floor_area).get("layer_merge", o.layer_merge)
      .get("alpha", o.alpha).get("hull_cell", o.hull_cell).get("min_support", o.min_support).get("max_gap", o.max_gap).get("corner_gap", o.corner_gap).get("merge_angle_deg", o.merge_angle_deg)
      .get("merge_offset", o.merge_offset).get("allow_missing_ceiling", o.allow_missing_ceiling);
}

}  // namespace roomtrace
