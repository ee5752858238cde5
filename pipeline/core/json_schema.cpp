#include "pipeline/core/json_schema.hpp"

#include <cmath>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <regex>
#include <stdexcept>
#include <string_view>

namespace roomtrace {

const std::map<std::string, std::string_view>& embedded_schemas();  // generated

namespace {
using nlohmann::json;

std::string type_of(const json& v) {
  switch (v.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return "boolean";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned: return "integer";
    case json::value_t::number_float: return "number";
    case json::value_t::string: return "string";
    case json::value_t::array: return "array";
    default: return "object";
  }
}

bool has_type(const json& v, const std::string& t) {
  const std::string a = type_of(v);
  if (t == a) return true;
  if (t == "number") return a == "integer" || a == "number";
  if (t == "integer" && a == "number") {
    double d = v.get<double>();
    return std::isfinite(d) && std::floor(d) == d;
  }
  return false;
}

std::string join(const std::string& path, const std::string& key) {
  return path.empty() ? key : path + "." + key;
}

class Validator {
 public:
  explicit Validator(const json& root) : root_(root) {}

  std::string check(const json& s, const json& v, const std::string& path) {
    const std::string where = path.empty() ? "(document)" : path;
    if (s.is_boolean()) return s.get<bool>() ? "" : where + ": not allowed";
    if (!s.is_object()) return "";
    if (auto it = s.find("$ref"); it != s.end()) {
      std::string e = check(resolve(it->get<std::string>()), v, path);
      if (!e.empty()) return e;
    }
    if (auto it = s.find("type"); it != s.end()) {
      bool ok = false;
      std::string want;
      if (it->is_string()) {
        ok = has_type(v, *it);
        want = *it;
      } else {
        for (const auto& t : *it) {
          ok = ok || has_type(v, t);
          want += (want.empty() ? "" : " or ") + t.get<std::string>();
        }
      }
      if (!ok) return where + ": expected " + want + ", got " + type_of(v);
    }
    if (auto it = s.find("const"); it != s.end() && *it != v)
      return where + ": must be " + it->dump();
    if (auto it = s.find("enum"); it != s.end()) {
      bool ok = false;
      for (const auto& e : *it) ok = ok || e == v;
      if (!ok) return where + ": " + v.dump() + " is not one of " + it->dump();
    }
    if (v.is_number()) {
      const double d = v.get<double>();
      if (auto it = s.find("minimum"); it != s.end() && d < it->get<double>())
        return where + ": " + v.dump() + " is below the minimum " + it->dump();
      if (auto it = s.find("maximum"); it != s.end() && d > it->get<double>())
        return where + ": " + v.dump() + " is above the maximum " + it->dump();
      if (auto it = s.find("exclusiveMinimum"); it != s.end() && d <= it->get<double>())
        return where + ": " + v.dump() + " must be greater than " + it->dump();
      if (auto it = s.find("exclusiveMaximum"); it != s.end() && d >= it->get<double>())
        return where + ": " + v.dump() + " must be less than " + it->dump();
    }
    if (v.is_string()) {
      const auto& str = v.get_ref<const std::string&>();
      if (auto it = s.find("minLength"); it != s.end() && str.size() < it->get<std::size_t>())
        return where + ": string shorter than " + it->dump() + " characters";
      if (auto it = s.find("maxLength"); it != s.end() && str.size() > it->get<std::size_t>())
        return where + ": string longer than " + it->dump() + " characters";
      if (auto it = s.find("pattern"); it != s.end() &&
          !std::regex_search(str, std::regex(it->get<std::string>(), std::regex::ECMAScript)))
        return where + ": " + v.dump() + " does not match " + it->dump();
    }
    if (v.is_array()) {
      if (auto it = s.find("minItems"); it != s.end() && v.size() < it->get<std::size_t>())
        return where + ": expected at least " + it->dump() + " items, got " + std::to_string(v.size());
      if (auto it = s.find("maxItems"); it != s.end() && v.size() > it->get<std::size_t>())
        return where + ": expected at most " + it->dump() + " items, got " + std::to_string(v.size());
      std::size_t first = 0;
      if (auto it = s.find("prefixItems"); it != s.end()) {
        for (; first < it->size() && first < v.size(); ++first) {
          std::string e = check((*it)[first], v[first], path + "[" + std::to_string(first) + "]");
          if (!e.empty()) return e;
        }
      }
      if (auto it = s.find("items"); it != s.end())
        for (std::size_t i = first; i < v.size(); ++i) {
          std::string e = check(*it, v[i], path + "[" + std::to_string(i) + "]");
          if (!e.empty()) return e;
        }
    }
    if (v.is_object()) {
      if (auto it = s.find("required"); it != s.end())
        for (const auto& r : *it)
          if (!v.contains(r.get<std::string>()))
            return join(path, r.get<std::string>()) + ": required field missing";
      const json* props = s.contains("properties") ? &s["properties"] : nullptr;
      for (auto kv = v.begin(); kv != v.end(); ++kv) {
        const std::string p = join(path, kv.key());
        if (props && props->contains(kv.key())) {
          std::string e = check((*props)[kv.key()], kv.value(), p);
          if (!e.empty()) return e;
        } else if (auto ap = s.find("additionalProperties"); ap != s.end()) {
          if (ap->is_boolean() && !ap->get<bool>()) return p + ": unknown field";
          std::string e = check(*ap, kv.value(), p);
          if (!e.empty()) return e;
        }
      }
    }
    if (auto it = s.find("allOf"); it != s.end())
      for (const auto& sub : *it) {
        std::string e = check(sub, v, path);
        if (!e.empty()) return e;
      }
    if (auto it = s.find("anyOf"); it != s.end()) {
      std::string first_err;
      for (const auto& sub : *it) {
        std::string e = check(sub, v, path);
        if (e.empty()) return "";
        if (first_err.empty()) first_err = e;
      }
      return first_err;
    }
    if (auto it = s.find("oneOf"); it != s.end()) {
      int n = 0;
      std::string first_err;
      for (const auto& sub : *it) {
        std::string e = check(sub, v, path);
        if (e.empty()) ++n;
        else if (first_err.empty()) first_err = e;
      }
      if (n == 0) return first_err;
      if (n > 1) return where + ": matches more than one alternative";
    }
    if (auto it = s.find("not"); it != s.end() && check(*it, v, path).empty())
      return where + ": matches a forbidden form";
    return "";
  }

 private:
  const json& resolve(const std::string& ref) {
    if (ref.rfind("#", 0) != 0) throw std::invalid_argument("schema $ref must be local: " + ref);
    return root_.at(json::json_pointer(ref.substr(1)));
  }
  const json& root_;
};
}  // namespace

std::string validate_json(const json& schema, const json& doc) {
  return Validator(schema).check(schema, doc, "");
}

const json& builtin_schema(const std::string& name) {
  static std::mutex mu;
  static std::map<std::string, json> parsed;
  std::lock_guard<std::mutex> lock(mu);
  if (auto it = parsed.find(name); it != parsed.end()) return it->second;
  const auto& m = embedded_schemas();
  auto it = m.find(name);
  if (it == m.end()) throw std::invalid_argument("no built-in schema named " + name);
  return parsed[name] = json::parse(it->second);
}

}  // namespace roomtrace
