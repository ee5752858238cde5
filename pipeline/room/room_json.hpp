#pragma once
// The room as it appears in model.json (schemas/model.schema.json) and its options' JSON form.
#include <nlohmann/json.hpp>

#include "pipeline/core/json_fields.hpp"
#include "pipeline/room/room.hpp"
#include "pipeline/room/storey.hpp"

namespace roomtrace {

nlohmann::json to_json(const RoomModel& room);
nlohmann::json to_json(const RoomSummary& s);
nlohmann::json to_json(const StoreySummary& s);
// model.json's storey-level fields: "walls" (elements) and "connections" (door links).
nlohmann::json walls_json(const Storey& s);
nlohmann::json connections_json(const Storey& s);
void read_options(JsonFields& f, RoomOptions& o);

}  // namespace roomtrace
