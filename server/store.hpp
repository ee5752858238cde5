#pragma once
// The durable job queue and upload registry behind one interface, two implementations:
// SQLite (WAL, one machine; the default) and PostgreSQL (several daemons on one queue).
// Every status change is committed before the caller reports it. A running job holds a
// lease (owner, expiry, fencing token): writes about a run carry its token and are
// refused once another claim has replaced it.
#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <shared_mutex>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <vector>

namespace roomtrace::server {

struct Upload {
  std::string id, tenant, sha256, created;
  std::uint64_t bytes = 0;
};

struct Job {
  std::string id, tenant, status, stage, created, started, finished, error, idempotency_key;
  double percent = 0;
  int attempts = 0;
  nlohmann::json request;    // what was submitted (normalized)
  nlohmann::json artifacts;  // [{name, bytes, sha256, content_type, dir}] once successful
  std::int64_t seq = 0;
  std::string lease_owner;   // the daemon running it (running only)
  std::int64_t lease_token = 0;  // fencing token of the current (or last) claim
  nlohmann::json callbacks = nlohmann::json::array();  // deliveries: [{event, uri, state, attempts, last_status, last_error, delivered}]
  std::uint64_t version = 0;  // changes whenever the cached row is refreshed
};

// One notification in the outbox: written in the same transaction as the state change it
// reports (so a crash loses none), delivered by any daemon, retried with backoff.
struct Callback {
  std::int64_t seq = 0;
  std::string job_id, tenant, event, uri, body;
  int attempts = 0;
};

// The subscriber URI of a state ("running" -> inProgressUri, "successful" -> successUri,
// "failed" -> failedUri); "" when the request has none.
std::string subscriber_uri(const nlohmann::json& request, const std::string& status);

// The database cannot be reached (now): the request gets 503 + Retry-After.
struct StoreUnavailable : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Store {
 public:
  virtual ~Store() = default;
  virtual std::string kind() const = 0;  // "sqlite" | "postgresql"

  virtual void add_upload(const Upload& u) = 0;
  virtual std::optional<Upload> upload(const std::string& tenant, const std::string& id) = 0;

  // Inserts an accepted job; when the tenant already used the idempotency key, returns
  // that job instead (and `created` is false).
  virtual Job add_job(const Job& j, bool& created) = 0;
  std::optional<Job> job(const std::string& tenant, const std::string& id);
  virtual std::optional<Job> job_by_id(const std::string& id) = 0;
  // The status hot path: served from memory. This daemon's writes invalidate an entry at
  // once, another daemon's by notification (PostgreSQL) and in any case after
  // cache_ttl_ms (the bound on staleness).
  std::shared_ptr<const Job> job_cached(const std::string& tenant, const std::string& id);
  virtual std::optional<Job> job_by_idempotency_key(const std::string& tenant, const std::string& key) = 0;
  // Newest first; status "" = any; cursor = seq of the last item of the previous page.
  virtual std::vector<Job> list(const std::string& tenant, const std::string& status, int limit, std::int64_t cursor) = 0;

  // The oldest accepted job, now running for `owner` (attempts + 1, a new fencing token,
  // lease until now + lease_s); nullopt when none.
  // admit (when given) sees the oldest accepted job's id inside the claim's transaction; false
  // leaves it in the queue (the daemon's memory admission).
  virtual std::optional<Job> claim(const std::string& owner, double lease_s, const std::function<bool(const std::string& id)>& admit = {}) = 0;
  // Extends the lease; false when the run lost it (expired and requeued, or dismissed).
  virtual bool renew(const std::string& id, std::int64_t token, double lease_s) = 0;
  // false: the token is stale (nothing written).
  virtual bool progress(const std::string& id, std::int64_t token, const std::string& stage, double percent) = 0;
  // Final states of the run holding `token`; false (nothing written) for a stale token or
  // a job no longer running (a dismissed one stays dismissed).
  virtual bool finish(const std::string& id, std::int64_t token, const std::string& status, const std::string& error,
                      const nlohmann::json& artifacts) = 0;
  // accepted/running -> dismissed; successful/failed -> dismissed. Returns the previous status.
  virtual std::optional<std::string> dismiss(const std::string& tenant, const std::string& id) = 0;
  // Back to the queue: the run holding `token` (a shutdown), every job still leased to
  // `owner` (a restart of the same daemon slot), every job whose lease expired.
  virtual bool requeue(const std::string& id, std::int64_t token) = 0;
  virtual int requeue_owner(const std::string& owner) = 0;
  virtual int requeue_expired() = 0;
  virtual int count(const std::string& status) = 0;
  // Pending callbacks that are due, held for hold_s (no other daemon takes them meanwhile).
  virtual std::vector<Callback> due_callbacks(int limit, double hold_s) = 0;
  // The outcome of one delivery; retry_in_s < 0: given up (or delivered).
  virtual void callback_done(const Callback& c, bool delivered, int http_status, const std::string& error, double retry_in_s) = 0;
  // The body of a callback: the job's status as GET /v1/jobs/{id} shows it.
  std::function<std::string(const Job&)> render_status;
  virtual bool healthy() = 0;

  // Starts listening for other daemons' changes (PostgreSQL: cache invalidation, and
  // on_queue, from another thread, when a job may be waiting); SQLite has no such channel
  // (its waiters poll, its cache entries age out).
  void listen(std::function<void()> on_queue) {
    on_queue_ = std::move(on_queue);
    start_listening();
  }
  bool notifies() const { return notifies_; }
  void set_cache_ttl_ms(int ms) { cache_ttl_ms_ = ms; }

 protected:
  void forget(const std::string& id);  // "" = everything
  virtual void start_listening() {}
  bool notifies_ = false;
  std::function<void()> on_queue_;

 private:
  struct Entry {
    std::shared_ptr<const Job> job;
    std::chrono::steady_clock::time_point at;
  };
  std::shared_mutex cache_m_;
  std::unordered_map<std::string, Entry> cache_;
  std::atomic<std::uint64_t> version_{0}, gen_{0};
  int cache_ttl_ms_ = 1000;
};

// "" or "sqlite:PATH" -> SQLite (default_sqlite_path when ""), "postgresql://..." or
// "postgres://..." -> PostgreSQL. Applies the schema migrations; throws with one clear
// line (a bad connection string, an unreachable database, a schema newer than this binary).
std::unique_ptr<Store> open_store(const std::string& spec, const std::string& default_sqlite_path);
std::unique_ptr<Store> open_sqlite_store(const std::string& path);
std::unique_ptr<Store> open_pg_store(const std::string& conninfo);

// The connection string without its password (for logs and errors).
std::string redact_conninfo(const std::string& conninfo);

std::string now_iso8601();
std::string random_id(const char* prefix);

}  // namespace roomtrace::server
