#pragma once
// The room as it appears in model.json (schemas/model.schema.json) and its options' JSON form.
#include <nlohmann/json.hpp>

#include "pipeline/core/json_fields.hpp"
#include "pipeline/room/room.hpp"

namespace roomtrace {

nlohmann::json to_json(const RoomModel& room);
nlohmann::json to_json(const RoomSummary& s);
void read_options(JsonFields& f, RoomOptions& o);

}  // namespace roomtrace
