#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "pipeline/core/json_schema.hpp"

using nlohmann::json;
using roomtrace::validate_json;

TEST(JsonSchema, NamesThePathOfTheFirstViolation) {
  json s = json::parse(R"({"type":"object","required":["a"],"additionalProperties":false,
    "properties":{"a":{"type":"array","maxItems":3,"items":{"type":"number","minimum":0}},
                  "k":{"enum":["x","y"]}}})");
  EXPECT_EQ(validate_json(s, json::parse(R"({"a":[1,2]})")), "");
  EXPECT_EQ(validate_json(s, json::parse(R"({})")), "a: required field missing");
  EXPECT_EQ(validate_json(s, json::parse(R"({"a":[1,2,3,4]})")), "a: expected at most 3 items, got 4");
  EXPECT_EQ(validate_json(s, json::parse(R"({"a":[1,-2]})")), "a[1]: -2 is below the minimum 0");
  EXPECT_EQ(validate_json(s, json::parse(R"({"a":[1,"x"]})")), "a[1]: expected number, got string");
  EXPECT_EQ(validate_json(s, json::parse(R"({"a":[],"b":1})")), "b: unknown field");
  EXPECT_EQ(validate_json(s, json::parse(R"({"a":[],"k":"z"})")), "k: \"z\" is not one of [\"x\",\"y\"]");
}

TEST(JsonSchema, RefsAndAlternatives) {
  json s = json::parse(R"({"$defs":{"v":{"type":"integer"}},"type":"object",
    "properties":{"n":{"$ref":"#/$defs/v"},"m":{"oneOf":[{"type":"string"},{"type":"integer"}]}}})");
  EXPECT_EQ(validate_json(s, json::parse(R"({"n":3,"m":"a"})")), "");
  EXPECT_EQ(validate_json(s, json::parse(R"({"n":3.5})")), "n: expected integer, got number");
  EXPECT_NE(validate_json(s, json::parse(R"({"m":true})")), "");
}

TEST(JsonSchema, BuiltinManifestSchemaIsEmbedded) {
  const json& m = roomtrace::builtin_schema("manifest");
  EXPECT_EQ(validate_json(m, json::parse(R"({"scans":[{"file":"a.ply","origin":[0,0,1]}]})")), "");
  EXPECT_EQ(validate_json(m, json::parse(R"({"scans":[]})")), "scans: expected at least 1 items, got 0");
  EXPECT_THROW(roomtrace::builtin_schema("nope"), std::invalid_argument);
}
