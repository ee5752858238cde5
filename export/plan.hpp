#pragma once
// plan.png: the storey from above (rooms coloured and named with their area, walls, doors,
// windows, door links, scanner positions, a scale bar), from model.json alone.
#include <nlohmann/json.hpp>
#include <string>

namespace roomtrace::exporter {

// max_side: pixels of the longer side of the plan (the legend adds a strip below).
void write_plan_png(const nlohmann::json& model, const std::string& path, int max_side = 1400);

}  // namespace roomtrace::exporter
