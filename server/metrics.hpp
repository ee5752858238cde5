#pragma once
// Prometheus metrics of the daemon (prometheus-cpp core; the text exposition is served by
// our own HTTP server, not prometheus-cpp's civetweb exposer).
#include <memory>
#include <string>

namespace prometheus {
class Registry;
}

namespace roomtrace::server {

class Store;

class Metrics {
 public:
  Metrics();
  ~Metrics();
  void request(const std::string& method, const std::string& route, int code, double seconds);
  void stage(const std::string& stage, double seconds);
  void job_finished(const std::string& status);
  // The text format, with gauges (jobs by status, queue depth) read from the store now.
  std::string text(Store& store);

 private:
  struct Impl;
  std::unique_ptr<Impl> p_;
};

}  // namespace roomtrace::server
