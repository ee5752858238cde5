#pragma once
// The durable job queue and upload registry: SQLite in WAL mode, one row per job, every
// status change committed (synchronous=FULL) before the caller reports it.
#include <atomic>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <unordered_map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

struct sqlite3;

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
  nlohmann::json artifacts;  // [{name, bytes, sha256, content_type}] once successful
  std::int64_t seq = 0;
  std::uint64_t version = 0;  // changes whenever the cached row is refreshed
};

class Store {
 public:
  explicit Store(const std::string& db_path);
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  void add_upload(const Upload& u);
  std::optional<Upload> upload(const std::string& tenant, const std::string& id);

  // Inserts an accepted job; when the tenant already used the idempotency key, returns
  // that job instead (and `created` is false).
  Job add_job(const Job& j, bool& created);
  std::optional<Job> job(const std::string& tenant, const std::string& id);
  // The status hot path: served from memory (every write through this Store refreshes it).
  std::shared_ptr<const Job> job_cached(const std::string& tenant, const std::string& id);
  std::optional<Job> job_by_idempotency_key(const std::string& tenant, const std::string& key);
  // Newest first; status "" = any; cursor = seq of the last item of the previous page.
  std::vector<Job> list(const std::string& tenant, const std::string& status, int limit, std::int64_t cursor);

  // The oldest accepted job, now running (attempts + 1); nullopt when none.
  std::optional<Job> claim();
  void progress(const std::string& id, const std::string& stage, double percent);
  // Final states; only a running job changes (a dismissed one stays dismissed).
  bool finish(const std::string& id, const std::string& status, const std::string& error, const nlohmann::json& artifacts);
  // accepted/running -> dismissed; successful/failed -> dismissed. Returns the previous status.
  std::optional<std::string> dismiss(const std::string& tenant, const std::string& id);
  // Back to the queue: every running job (at start-up, after a crash or a shutdown).
  int requeue_running();
  bool requeue(const std::string& id);
  int count(const std::string& status);
  bool healthy();

 private:
  void exec(const std::string& sql);
  void forget(const std::string& id);
  std::optional<Job> one(const char* where, const std::vector<std::string>& args);
  sqlite3* db_ = nullptr;
  std::mutex m_;
  std::shared_mutex cache_m_;
  std::unordered_map<std::string, std::shared_ptr<const Job>> cache_;
  std::atomic<std::uint64_t> version_{0};
};

std::string now_iso8601();
std::string random_id(const char* prefix);

}  // namespace roomtrace::server
