#pragma once
// Reading options structs from JSON config files: each known field is read with a type
// check, and finish() refuses unknown fields, naming them with their path.
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "pipeline/core/error.hpp"

namespace roomtrace {

class JsonFields {
 public:
  JsonFields(const nlohmann::json& j, std::string path) : j_(j), path_(std::move(path)) {
    if (!j_.is_object()) throw OptionError(path_ + ": expected an object");
  }
  template <class T>
  JsonFields& get(const char* name, T& v) {
    seen_.insert(name);
    auto it = j_.find(name);
    if (it == j_.end()) return *this;
    try {
      if constexpr (std::is_same_v<T, bool>) {
        if (!it->is_boolean()) throw std::invalid_argument("expected true or false");
      } else if constexpr (std::is_arithmetic_v<T>) {
        if (!it->is_number()) throw std::invalid_argument("expected a number");
        if (std::is_integral_v<T> && !it->is_number_integer() && !it->is_number_unsigned()) throw std::invalid_argument("expected an integer");
      } else if constexpr (std::is_same_v<T, std::string>) {
        if (!it->is_string()) throw std::invalid_argument("expected a string");
      }
      v = it->template get<T>();
    } catch (const std::exception& e) {
      throw OptionError(path_ + "." + name + ": " + e.what() + ", got " + it->dump());
    }
    return *this;
  }
  // A field read by the caller itself (arrays of objects, say).
  JsonFields& known(const char* name) {
    seen_.insert(name);
    return *this;
  }
  // A nested object, read by fn(JsonFields&).
  template <class F>
  JsonFields& object(const char* name, F&& fn) {
    seen_.insert(name);
    auto it = j_.find(name);
    if (it == j_.end()) return *this;
    JsonFields sub(*it, path_ + "." + name);
    fn(sub);
    sub.finish();
    return *this;
  }
  void finish() const {
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (!seen_.count(it.key())) throw OptionError(path_ + "." + it.key() + ": unknown option");
  }

 private:
  const nlohmann::json& j_;
  std::string path_;
  std::set<std::string> seen_;
};

}  // namespace roomtrace
