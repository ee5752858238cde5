#pragma once
// What the daemon serves besides the API: the dashboard (/ and /ui/...), the JSON Schemas
// (/schemas/NAME.schema.json) and the OpenAPI document with those schemas bundled in.
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace roomtrace::server {

struct StaticReply {
  int status = 200;
  std::string content_type;
  std::string_view body;  // points into static storage
  std::vector<std::pair<std::string, std::string>> headers;
};

// A GET of one of those paths; nullopt when the path is none of them (the API's routes).
std::optional<StaticReply> static_get(std::string_view path, std::string_view if_none_match, std::string_view accept_encoding);

// /openapi.json: schemas/openapi.schema.json with every "/schemas/..." $ref replaced by a
// component, so the document is whole by itself (validators, code generators).
const std::string& openapi_document();

}  // namespace roomtrace::server
