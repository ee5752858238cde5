#include "pipeline/openings/openings_json.hpp"

namespace roomtrace {
using nlohmann::json;

json to_json(const Opening& o) {
  json j = {{"id", o.id}, {"kind", o.kind}, {"confidence", o.confidence}, {"corners", o.corners},
            {"width", o.width}, {"height", o.height}, {"sill", o.sill}, {"rect_uv", {o.u0, o.v0, o.u1, o.v1}}};
  if (!o.leaf.empty()) j["leaf"] = o.leaf;  // an open leaf seen standing into the room at that side
  return j;
}

json to_json(const OpeningsResult& r) {
  json walls = json::array();
  for (auto& w : r.walls)
    walls.push_back({{"surface", w.surface}, {"lines", w.lines}, {"positions", {w.positions_u, w.positions_v}}, {"candidates", w.candidates},
                     {"accepted", w.accepted}, {"clusters", w.clusters}, {"openings", w.openings.size()}, {"seconds", w.seconds}});
  return {{"candidates", r.summary.candidates}, {"accepted", r.summary.accepted}, {"openings", r.summary.openings},
          {"model", r.summary.model}, {"seconds", r.summary.seconds}, {"walls", walls}};
}

void read_options(JsonFields& f, OpeningOptions& o) {
  f.get("min_width", o.min_width).get("max_width", o.max_width).get("min_height", o.min_height).get("max_height", o.max_height)
      .get("min_area", o.min_area).get("line_angle_deg", o.line_angle_deg).get("min_line", o.min_line).get("line_gap", o.line_gap)
      .get("min_side_support", o.min_side_support).get("door_floor_tolerance", o.door_floor_tolerance).get("recess", o.recess).get("reveal", o.reveal).get("pier", o.pier).get("door_hidden_width", o.door_hidden_width).get("min_head", o.min_head).get("door_min_height", o.door_min_height).get("shadow_cover", o.shadow_cover).get("sieve_cols", o.sieve_cols).get("sieve_rows", o.sieve_rows).get("leaf_coverage", o.leaf_coverage)
      .get("max_positions", o.max_positions).get("max_candidates", o.max_candidates).get("model", o.model).get("debug_dir", o.debug_dir);
}

}  // namespace roomtrace
