#pragma once
// The occlusion stage in model.json (surface grids and label fractions, the summary) and
// its options' JSON form.
#include <nlohmann/json.hpp>

#include "pipeline/core/json_fields.hpp"
#include "pipeline/occlusion/occlusion.hpp"

namespace roomtrace {

nlohmann::json to_json(const SurfaceGrid& g);
nlohmann::json to_json(const OcclusionSummary& s);
void read_options(JsonFields& f, OcclusionOptions& o);

}  // namespace roomtrace
