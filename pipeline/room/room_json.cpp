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
    if (s.unseen) surfaces.back()["unseen"] = true;
  }
  return {{"id", r.id}, {"floor_z", r.floor_z}, {"ceiling_z", r.ceiling_z ? json(*r.ceiling_z) : json(nullptr)}, {"ceiling_inferred", r.ceiling_inferred},
          {"polygon", r.polygon}, {"surfaces", surfaces}};
}

json to_json(const RoomSummary& s) {
  json d = json::object();
  for (auto& [why, n] : s.discarded) d[why] = n;
  return {{"planes_in", s.planes_in}, {"horizontal", s.horizontal}, {"vertical", s.vertical}, {"other", s.other},
          {"wall_pieces", s.wall_pieces}, {"walls", s.walls}, {"discarded", d}, {"seconds", s.seconds}};
}

json to_json(const StoreySummary& s) {
  json d = json::object();
  for (auto& [why, n] : s.discarded) d[why] = n;
  return {{"planes_in", s.planes_in}, {"horizontal", s.horizontal}, {"vertical", s.vertical}, {"other", s.other},
          {"candidates", s.candidates}, {"faces", s.faces}, {"inside_faces", s.inside_faces}, {"rooms", s.rooms},
          {"floor_z", s.floor_z}, {"discarded", d}, {"seconds", s.seconds}};
}

json walls_json(const Storey& s) {
  json a = json::array();
  for (auto& w : s.walls)
    a.push_back({{"id", w.id}, {"faces", w.faces}, {"thickness", w.thickness > 0 ? json(w.thickness) : json(nullptr)}, {"axis", {w.a, w.b}}});
  return a;
}

json connections_json(const Storey& s) {
  json a = json::array();
  for (auto& l : s.links)
    a.push_back({{"id", l.id}, {"kind", l.kind}, {"rooms", {l.a, l.b}}, {"at", l.at}, {"width", l.width}, {"openings", l.openings},
                 {"found", l.openings.empty() ? "plan" : "openings"}});
  return a;
}

void read_options(JsonFields& f, RoomOptions& o) {
  f.get("angle_epsilon_deg", o.angle_epsilon_deg).get("min_floor_area", o.min_floor_area).get("layer_merge", o.layer_merge)
      .get("min_support", o.min_support).get("max_gap", o.max_gap).get("merge_angle_deg", o.merge_angle_deg)
      .get("merge_offset", o.merge_offset).get("allow_missing_ceiling", o.allow_missing_ceiling)
      .get("plan_cell", o.plan_cell).get("extend", o.extend).get("wall_top_tolerance", o.wall_top_tolerance).get("min_wall_span", o.min_wall_span)
      .get("door_min_width", o.door_min_width).get("door_max_width", o.door_max_width).get("smoothness", o.smoothness)
      .get("min_room_area", o.min_room_area).get("max_wall_thickness", o.max_wall_thickness).get("wall_margin", o.wall_margin).get("min_wall_length", o.min_wall_length);
}

}  // namespace roomtrace
