#pragma once
// A JSON Schema (draft 2020-12 subset) validator. Hand-written because Debian 12 packages
// no C++ validator; it covers the keywords our schemas in schemas/ use.
#include <nlohmann/json_fwd.hpp>
#include <string>

namespace roomtrace {

// Returns "" when `doc` satisfies the schema, else the first violation as
// "<json path>: <what is wrong>", e.g. "scans[1].origin: expected at most 3 items, got 4".
std::string validate_json(const nlohmann::json& schema, const nlohmann::json& doc);

// A schema embedded at build time from schemas/<name>.schema.json; throws if unknown.
const nlohmann::json& builtin_schema(const std::string& name);

}  // namespace roomtrace
