#include "server/metrics.hpp"

#include <prometheus/counter.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>

#include <mutex>
#include <sstream>

#include "server/store.hpp"

namespace roomtrace::server {

struct Metrics::Impl {
  std::shared_ptr<prometheus::Registry> reg = std::make_shared<prometheus::Registry>();
  prometheus::Family<prometheus::Counter>& requests =
      prometheus::BuildCounter().Name("roomtrace_http_requests_total").Help("HTTP requests by method, route and status code").Register(*reg);
  prometheus::Family<prometheus::Histogram>& latency =
      prometheus::BuildHistogram().Name("roomtrace_http_request_duration_seconds").Help("HTTP request latency by route").Register(*reg);
  prometheus::Family<prometheus::Histogram>& stages =
      prometheus::BuildHistogram().Name("roomtrace_stage_duration_seconds").Help("Pipeline stage durations of finished jobs").Register(*reg);
  prometheus::Family<prometheus::Counter>& finished =
      prometheus::BuildCounter().Name("roomtrace_jobs_finished_total").Help("Jobs that ended, by final status").Register(*reg);
  prometheus::Family<prometheus::Gauge>& jobs =
      prometheus::BuildGauge().Name("roomtrace_jobs").Help("Jobs in the store by status").Register(*reg);
  prometheus::Gauge& queue = prometheus::BuildGauge().Name("roomtrace_queue_depth").Help("Accepted jobs waiting for a worker").Register(*reg).Add({});
  std::mutex m;  // Family::Add is thread-safe; the histogram buckets vector is shared below
  const prometheus::Histogram::BucketBoundaries http_buckets{0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 5};
  const prometheus::Histogram::BucketBoundaries stage_buckets{0.01, 0.05, 0.1, 0.5, 1, 2, 5, 10, 30, 60, 300, 1800};
};

Metrics::Metrics() : p_(std::make_unique<Impl>()) {}
Metrics::~Metrics() = default;

void Metrics::request(const std::string& method, const std::string& route, int code, double seconds) {
  p_->requests.Add({{"method", method}, {"route", route}, {"code", std::to_string(code)}}).Increment();
  p_->latency.Add({{"route", route}}, p_->http_buckets).Observe(seconds);
}

void Metrics::stage(const std::string& stage, double seconds) { p_->stages.Add({{"stage", stage}}, p_->stage_buckets).Observe(seconds); }

void Metrics::job_finished(const std::string& status) { p_->finished.Add({{"status", status}}).Increment(); }

std::string Metrics::text(Store& store) {
  for (const char* s : {"accepted", "running", "successful", "failed", "dismissed"}) p_->jobs.Add({{"status", s}}).Set(store.count(s));
  p_->queue.Set(store.count("accepted"));
  std::ostringstream out;
  prometheus::TextSerializer().Serialize(out, p_->reg->Collect());
  return out.str();
}

}  // namespace roomtrace::server
