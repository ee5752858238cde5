#pragma once
// planes.json (schemas/planes.schema.json) and the options' JSON form for --config files.
#include <nlohmann/json.hpp>

#include "pipeline/core/json_fields.hpp"
#include "pipeline/planes/planes.hpp"

namespace roomtrace {

void read_options(JsonFields& f, PlaneFitOptions& o);
void read_options(JsonFields& f, RhtOptions& o);
void read_options(JsonFields& f, RansacOptions& o);
nlohmann::json to_json(const RhtOptions& o);
nlohmann::json to_json(const RansacOptions& o);

nlohmann::json to_json(const Plane& p, bool with_inliers);
nlohmann::json to_json(const PlanesSummary& s);

}  // namespace roomtrace
