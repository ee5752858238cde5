#pragma once
// The daemon's routes as functions from a request to a reply, apart from the transport
// (server/http_server.cpp: listener and sessions, timeouts, limits, streamed bodies), so
// they are tested without sockets. Handlers per resource: jobs, artifacts, operations
// (health, metrics, static files); uploads and bundles arrive streamed to a file, then
// go to upload_received / bundle_received.
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <shared_mutex>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "server/config.hpp"
#include "server/metrics.hpp"
#include "server/runner.hpp"
#include "server/callbacks.hpp"
#include "server/store.hpp"

namespace roomtrace::server {

// Everything the sessions share.
struct App {
  ServerConfig cfg;
  std::filesystem::path data, tmp;  // tmp: this daemon's own folder for bodies in flight
  std::unique_ptr<Store> store;
  Metrics metrics;
  std::unique_ptr<Runner> runner;
  std::unique_ptr<Notifier> notifier;
  std::atomic<bool> stopping{false};
  // Status bodies rendered once per job version (the polling hot path).
  std::shared_mutex render_m;
  std::unordered_map<std::string, std::pair<std::uint64_t, std::string>> bodies;
  std::string rendered(const Job& j);
};

struct Request {
  std::string method, path, query, body;
  std::map<std::string, std::string> headers;  // names in lower case
  std::string tenant;                          // set by check_header
  std::string header(const std::string& lower_name) const {
    auto it = headers.find(lower_name);
    return it == headers.end() ? "" : it->second;
  }
};

struct Reply {
  int status = 200;
  std::string body, content_type = "application/json";
  std::vector<std::pair<std::string, std::string>> headers;
  std::string file;  // non-empty: the body is this file, streamed by the session
  std::string route = "unknown";  // the route template (metrics labels)
  std::string header(const std::string& name) const {
    for (auto& [k, v] : headers)
      if (k == name) return v;
    return "";
  }
};

// Before the body is read: authentication (sets req.tenant), 405 with Allow for a known
// path with another method, 415 for a body type the route does not take. nullopt: go on.
std::optional<Reply> check_header(const App& a, Request& req);
// A POST whose body is streamed to disk (an upload, a .tar/.zip bundle), not read into memory.
bool is_streamed(const Request& req);
// Every request that is not streamed, its body read.
Reply handle(App& a, const Request& req);
Reply upload_received(App& a, const std::string& tenant, const std::string& file, std::uint64_t bytes, const std::string& sha256);
Reply bundle_received(App& a, const std::string& tenant, const std::string& idempotency_key, const std::string& archive);
// Problem answers the session gives itself (limits, storage, a database away).
Reply problem(int status, const std::string& type, const std::string& title, const std::string& detail);
Reply unavailable(const std::string& why);
// GET /v1/jobs/{id}'s body (also what a callback POSTs).
std::string status_body(const Job& j);

}  // namespace roomtrace::server
