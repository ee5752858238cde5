#pragma once
// Openings in model.json (per wall, DESIGN.md §3), the stage summary and the options' JSON form.
#include <nlohmann/json.hpp>

#include "pipeline/core/json_fields.hpp"
#include "pipeline/openings/openings.hpp"

namespace roomtrace {

nlohmann::json to_json(const Opening& o);
nlohmann::json to_json(const OpeningsResult& r);  // the summary with per-wall counts and times
void read_options(JsonFields& f, OpeningOptions& o);

}  // namespace roomtrace
