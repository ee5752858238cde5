#include "server/ui.hpp"

#include <map>
#include <mutex>
#include <nlohmann/json.hpp>

#include "pipeline/core/json_schema.hpp"
#include "server/ui_assets.hpp"

namespace roomtrace {
const std::map<std::string, std::string_view>& embedded_schemas();  // generated (schemas/)
}

namespace roomtrace::server {
using nlohmann::json;

namespace {

// No inline script or style, nothing from another origin; blob: for the images three.js
// decodes out of a GLB.
constexpr const char* kCsp =
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; connect-src 'self'; "
    "font-src 'self'; manifest-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

// Accept-Encoding: gzip (or *) listed without q=0.
bool accepts_gzip(std::string_view ae) {
  while (!ae.empty()) {
    const auto comma = ae.find(',');
    std::string_view item = ae.substr(0, comma);
    ae = comma == std::string_view::npos ? std::string_view() : ae.substr(comma + 1);
    while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
    const auto semi = item.find(';');
    std::string_view name = item.substr(0, semi);
    while (!name.empty() && name.back() == ' ') name.remove_suffix(1);
    if (name != "gzip" && name != "*") continue;
    if (semi == std::string_view::npos) return true;
    std::string_view q = item.substr(semi + 1);
    while (!q.empty() && q.front() == ' ') q.remove_prefix(1);
    if (q.rfind("q=", 0) != 0) return true;
    q.remove_prefix(2);
    return q.find_first_not_of("0.") != std::string_view::npos;  // q=0, q=0.0, q=0.000: refused
  }
  return false;
}

bool etag_matches(std::string_view inm, std::string_view etag) {
  return inm == "*" || (!inm.empty() && inm.find(etag) != std::string_view::npos);
}

std::string camel(const std::string& name) {
  std::string out;
  bool up = true;
  for (char c : name) {
    if (c == '_') {
      up = true;
      continue;
    }
    out += up ? static_cast<char>(std::toupper(static_cast<unsigned char>(c))) : c;
    up = false;
  }
  return out;
}

void rebase_defs(json& j, const std::string& base) {
  if (j.is_object()) {
    for (auto& [k, v] : j.items()) {
      if (k == "$ref" && v.is_string() && v.get<std::string>().rfind("#/$defs/", 0) == 0) v = base + v.get<std::string>().substr(1);
      else rebase_defs(v, base);
    }
  } else if (j.is_array()) {
    for (auto& v : j) rebase_defs(v, base);
  }
}

void bundle_refs(json& j, std::map<std::string, std::string>& used) {
  if (j.is_object()) {
    for (auto& [k, v] : j.items()) {
      static const std::string pre = "/schemas/", post = ".schema.json";
      if (k == "$ref" && v.is_string()) {
        const std::string ref = v;
        if (ref.rfind(pre, 0) == 0 && ref.size() > pre.size() + post.size() && ref.compare(ref.size() - post.size(), post.size(), post) == 0) {
          const std::string name = ref.substr(pre.size(), ref.size() - pre.size() - post.size());
          used[name] = camel(name);
          v = "#/components/schemas/" + camel(name);
        }
      } else {
        bundle_refs(v, used);
      }
    }
  } else if (j.is_array()) {
    for (auto& v : j) bundle_refs(v, used);
  }
}

struct Schemas {
  std::map<std::string, std::string> text;  // url -> body
  std::string openapi, openapi_etag;
};

const Schemas& schemas() {
  static Schemas s = [] {
    Schemas out;
    for (auto& [name, body] : embedded_schemas())
      if (name != "openapi") out.text["/schemas/" + name + ".schema.json"] = std::string(body);
    json doc = builtin_schema("openapi");
    std::map<std::string, std::string> used;
    bundle_refs(doc, used);
    for (auto& [name, comp] : used) {
      json sch = builtin_schema(name);
      sch.erase("$schema");
      sch.erase("$id");  // an $id would move the base of the "#/..." refs inside
      rebase_defs(sch, "#/components/schemas/" + comp);
      doc["components"]["schemas"][comp] = sch;
    }
    out.openapi = doc.dump(1) + "\n";
    std::uint64_t h = 1469598103934665603ull;
    for (unsigned char c : out.openapi) h = (h ^ c) * 1099511628211ull;
    char buf[24];
    std::snprintf(buf, sizeof buf, "\"%016llx\"", static_cast<unsigned long long>(h));
    out.openapi_etag = buf;
    return out;
  }();
  return s;
}

StaticReply not_modified(std::string_view etag, const char* cache) {
  StaticReply r;
  r.status = 304;
  r.headers = {{"ETag", std::string(etag)}, {"Cache-Control", cache}};
  return r;
}

}  // namespace

const std::string& openapi_document() { return schemas().openapi; }

std::optional<StaticReply> static_get(std::string_view path, std::string_view inm, std::string_view ae) {
  static const std::map<std::string_view, const UiAsset*> by_url = [] {
    std::map<std::string_view, const UiAsset*> m;
    for (auto& a : ui_assets()) m[a.url] = &a;
    return m;
  }();
  // Client-side routes are in the fragment (/#/jobs/ID), so "/" is the only page.
  const std::string_view key = path == "/" || path == "/index.html" ? std::string_view("/ui/index.html") : path;
  if (auto it = by_url.find(key); it != by_url.end()) {
    const UiAsset& a = *it->second;
    const char* cache = a.immutable ? "public, max-age=31536000, immutable" : "no-cache";
    if (etag_matches(inm, a.etag)) return not_modified(a.etag, cache);
    StaticReply r;
    r.content_type = std::string(a.content_type);
    const bool gz = !a.gzip.empty() && accepts_gzip(ae);
    r.body = gz ? a.gzip : a.body;
    r.headers = {{"ETag", std::string(a.etag)}, {"Cache-Control", cache}, {"X-Content-Type-Options", "nosniff"}, {"Vary", "Accept-Encoding"}};
    if (gz) r.headers.push_back({"Content-Encoding", "gzip"});
    if (a.content_type.rfind("text/html", 0) == 0) {
      r.headers.push_back({"Content-Security-Policy", kCsp});
      r.headers.push_back({"Referrer-Policy", "no-referrer"});
      r.headers.push_back({"X-Frame-Options", "DENY"});
    }
    return r;
  }
  const Schemas& s = schemas();
  if (path == "/openapi.json") {
    if (etag_matches(inm, s.openapi_etag)) return not_modified(s.openapi_etag, "no-cache");
    StaticReply r;
    r.content_type = "application/json";
    r.body = s.openapi;
    r.headers = {{"ETag", s.openapi_etag}, {"Cache-Control", "no-cache"}, {"Access-Control-Allow-Origin", "*"}};
    return r;
  }
  if (auto it = s.text.find(std::string(path)); it != s.text.end()) {
    StaticReply r;
    r.content_type = "application/schema+json";
    r.body = it->second;
    r.headers = {{"Cache-Control", "no-cache"}, {"Access-Control-Allow-Origin", "*"}};
    return r;
  }
  if (path.rfind("/ui/", 0) == 0 || path.rfind("/schemas/", 0) == 0) {
    StaticReply r;
    r.status = 404;
    r.content_type = "application/problem+json";
    static const std::string nf = R"({"type":"/problems/not-found","title":"No such file","status":404})" "\n";
    r.body = nf;
    return r;
  }
  return std::nullopt;
}

}  // namespace roomtrace::server
