#include "server/store.hpp"

#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <random>
#include <stdexcept>

namespace roomtrace::server {
using nlohmann::json;

std::string now_iso8601() {
  using namespace std::chrono;
  const auto now = system_clock::now();
  const std::time_t t = system_clock::to_time_t(now);
  const int ms = static_cast<int>(duration_cast<milliseconds>(now.time_since_epoch()).count() % 1000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[80];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday, tm.tm_hour,
                tm.tm_min, tm.tm_sec, ms);
  return buf;
}

std::string random_id(const char* prefix) {
  static thread_local std::mt19937_64 rng{std::random_device{}() ^ (static_cast<std::uint64_t>(std::random_device{}()) << 32)};
  char buf[40];
  std::snprintf(buf, sizeof buf, "%s%016llx%08llx", prefix, static_cast<unsigned long long>(rng()),
                static_cast<unsigned long long>(rng() & 0xffffffffu));
  return buf;
}

std::string subscriber_uri(const json& request, const std::string& status) {
  if (!request.is_object() || !request.contains("subscriber") || !request["subscriber"].is_object()) return "";
  const char* key = status == "running" ? "inProgressUri" : status == "successful" ? "successUri" : status == "failed" ? "failedUri" : nullptr;
  if (!key) return "";
  return request["subscriber"].value(key, "");
}

// ----- the status cache (both stores) -----

std::optional<Job> Store::job(const std::string& tenant, const std::string& id) {
  auto j = job_by_id(id);
  if (!j || j->tenant != tenant) return std::nullopt;
  return j;
}

void Store::forget(const std::string& id) {
  ++gen_;  // a read in flight must not put back what it read before this write
  std::unique_lock<std::shared_mutex> l(cache_m_);
  if (id.empty()) cache_.clear();
  else cache_.erase(id);
}

std::shared_ptr<const Job> Store::job_cached(const std::string& tenant, const std::string& id) {
  const auto now = std::chrono::steady_clock::now();
  {
    std::shared_lock<std::shared_mutex> l(cache_m_);
    auto it = cache_.find(id);
    if (it != cache_.end() && now - it->second.at < std::chrono::milliseconds(cache_ttl_ms_))
      return it->second.job->tenant == tenant ? it->second.job : nullptr;
  }
  const std::uint64_t gen = gen_.load();
  auto j = job_by_id(id);
  if (!j) return nullptr;
  j->version = ++version_;
  auto p = std::make_shared<const Job>(std::move(*j));
  {
    std::unique_lock<std::shared_mutex> cl(cache_m_);
    if (gen_.load() == gen) {
      if (cache_.size() > 10000) cache_.clear();  // bounded memory; a miss costs one query
      cache_[id] = {p, now};
    }
  }
  return p->tenant == tenant ? p : nullptr;
}

std::string redact_conninfo(const std::string& c) {
  // postgresql://user:secret@host/db -> postgresql://user:***@host/db; password=x -> password=***
  std::string out = c;
  const auto scheme = out.find("://");
  if (scheme != std::string::npos) {
    const auto at = out.find('@', scheme + 3);
    const auto colon = out.find(':', scheme + 3);
    if (at != std::string::npos && colon != std::string::npos && colon < at) out.replace(colon + 1, at - colon - 1, "***");
  }
  const auto pw = out.find("password=");
  if (pw != std::string::npos) {
    auto end = out.find_first_of(" &", pw);
    out.replace(pw + 9, (end == std::string::npos ? out.size() : end) - pw - 9, "***");
  }
  return out;
}

std::unique_ptr<Store> open_store(const std::string& spec, const std::string& default_sqlite_path) {
  if (spec.empty()) return open_sqlite_store(default_sqlite_path);
  if (spec.rfind("sqlite:", 0) == 0) return open_sqlite_store(spec.substr(7));
  if (spec.rfind("postgresql://", 0) == 0 || spec.rfind("postgres://", 0) == 0) return open_pg_store(spec);
  throw std::runtime_error("store = \"" + redact_conninfo(spec) + "\": expected postgresql://... or sqlite:PATH (or nothing for the data folder's roomtrace.db)");
}

// ----- SQLite -----

namespace {

struct Stmt {
  sqlite3_stmt* s = nullptr;
  sqlite3* db;
  Stmt(sqlite3* d, const char* sql) : db(d) {
    if (sqlite3_prepare_v2(d, sql, -1, &s, nullptr) != SQLITE_OK) throw std::runtime_error(std::string("sqlite: ") + sqlite3_errmsg(d));
  }
  Stmt(sqlite3* d, const std::string& sql) : Stmt(d, sql.c_str()) {}
  ~Stmt() { sqlite3_finalize(s); }
  Stmt& bind(int i, const std::string& v) {
    sqlite3_bind_text(s, i, v.c_str(), static_cast<int>(v.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& bind_null_or(int i, const std::string& v) {
    if (v.empty()) sqlite3_bind_null(s, i);
    else bind(i, v);
    return *this;
  }
  Stmt& bind(int i, std::int64_t v) {
    sqlite3_bind_int64(s, i, v);
    return *this;
  }
  Stmt& bind(int i, double v) {
    sqlite3_bind_double(s, i, v);
    return *this;
  }
  bool step() {
    const int rc = sqlite3_step(s);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    throw std::runtime_error(std::string("sqlite: ") + sqlite3_errmsg(db));
  }
  std::string text(int c) const {
    const unsigned char* t = sqlite3_column_text(s, c);
    return t ? reinterpret_cast<const char*>(t) : "";
  }
  std::int64_t i64(int c) const { return sqlite3_column_int64(s, c); }
  double f64(int c) const { return sqlite3_column_double(s, c); }
};

const char* kJobCols =
    "id, tenant, status, stage, percent, created, started, finished, error, request, idem_key, artifacts, attempts, seq, lease_owner, "
    "lease_token";

Job read_job(const Stmt& q) {
  Job j;
  j.id = q.text(0), j.tenant = q.text(1), j.status = q.text(2), j.stage = q.text(3), j.percent = q.f64(4);
  j.created = q.text(5), j.started = q.text(6), j.finished = q.text(7), j.error = q.text(8);
  j.request = q.text(9).empty() ? json::object() : json::parse(q.text(9));
  j.idempotency_key = q.text(10);
  j.artifacts = q.text(11).empty() ? json::array() : json::parse(q.text(11));
  j.attempts = static_cast<int>(q.i64(12)), j.seq = q.i64(13);
  j.lease_owner = q.text(14), j.lease_token = q.i64(15);
  return j;
}

std::int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Versioned schema: PRAGMA user_version is the number of migrations applied.
const std::vector<std::vector<const char*>> kSqliteMigrations = {
    {"CREATE TABLE IF NOT EXISTS uploads(id TEXT PRIMARY KEY, tenant TEXT NOT NULL, bytes INTEGER NOT NULL, sha256 TEXT NOT NULL, created TEXT NOT NULL)",
     "CREATE TABLE IF NOT EXISTS jobs(seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT UNIQUE NOT NULL, tenant TEXT NOT NULL, "
     "status TEXT NOT NULL, stage TEXT, percent REAL DEFAULT 0, created TEXT NOT NULL, started TEXT, finished TEXT, error TEXT, "
     "request TEXT, idem_key TEXT, artifacts TEXT, attempts INTEGER DEFAULT 0)",
     "CREATE UNIQUE INDEX IF NOT EXISTS jobs_idem ON jobs(tenant, idem_key) WHERE idem_key IS NOT NULL",
     "CREATE INDEX IF NOT EXISTS jobs_status ON jobs(status, seq)"},
    // Leases: several daemons on one data folder (one machine) share the file.
    {"ALTER TABLE jobs ADD COLUMN lease_owner TEXT", "ALTER TABLE jobs ADD COLUMN lease_expires INTEGER",
     "ALTER TABLE jobs ADD COLUMN lease_token INTEGER NOT NULL DEFAULT 0"},
    // The callback outbox.
    {"CREATE TABLE callbacks(seq INTEGER PRIMARY KEY AUTOINCREMENT, job_id TEXT NOT NULL, tenant TEXT NOT NULL, event TEXT NOT NULL, "
     "uri TEXT NOT NULL, body TEXT NOT NULL, state TEXT NOT NULL DEFAULT 'pending', attempts INTEGER NOT NULL DEFAULT 0, next_at INTEGER NOT NULL, "
     "last_status INTEGER, last_error TEXT, delivered TEXT)",
     "CREATE INDEX callbacks_due ON callbacks(state, next_at)", "CREATE INDEX callbacks_job ON callbacks(job_id, seq)"},
};

class SqliteStore final : public Store {
 public:
  explicit SqliteStore(const std::string& path) {
    if (sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX, nullptr) != SQLITE_OK) {
      std::string msg = db_ ? sqlite3_errmsg(db_) : "out of memory";
      sqlite3_close(db_);
      throw std::runtime_error(path + ": cannot open the job database: " + msg);
    }
    sqlite3_busy_timeout(db_, 5000);
    exec("PRAGMA journal_mode=WAL");
    exec("PRAGMA synchronous=FULL");
    exec("BEGIN IMMEDIATE");  // one daemon migrates, the others wait for it
    try {
      Stmt v(db_, "PRAGMA user_version");
      v.step();
      const int have = static_cast<int>(v.i64(0)), known = static_cast<int>(kSqliteMigrations.size());
      if (have > known)
        throw std::runtime_error(path + ": the job database has schema version " + std::to_string(have) + ", newer than this binary's " +
                                 std::to_string(known) + " (run the newer roomtrace, or a new data folder)");
      for (int k = have; k < known; ++k)
        for (const char* sql : kSqliteMigrations[static_cast<std::size_t>(k)]) exec(sql);
      if (have < known) exec("PRAGMA user_version = " + std::to_string(known));
      exec("COMMIT");
    } catch (...) {
      exec("ROLLBACK");
      sqlite3_close(db_);
      db_ = nullptr;
      throw;
    }
  }
  ~SqliteStore() override { sqlite3_close(db_); }
  std::string kind() const override { return "sqlite"; }

  void add_upload(const Upload& u) override {
    std::lock_guard<std::mutex> l(m_);
    Stmt q(db_, "INSERT INTO uploads(id, tenant, bytes, sha256, created) VALUES(?,?,?,?,?)");
    q.bind(1, u.id).bind(2, u.tenant).bind(3, static_cast<std::int64_t>(u.bytes)).bind(4, u.sha256).bind(5, u.created).step();
  }

  std::optional<Upload> upload(const std::string& tenant, const std::string& id) override {
    std::lock_guard<std::mutex> l(m_);
    Stmt q(db_, "SELECT id, tenant, bytes, sha256, created FROM uploads WHERE id = ? AND tenant = ?");
    q.bind(1, id).bind(2, tenant);
    if (!q.step()) return std::nullopt;
    return Upload{q.text(0), q.text(1), q.text(3), q.text(4), static_cast<std::uint64_t>(q.i64(2))};
  }

  Job add_job(const Job& j, bool& created) override {
    std::lock_guard<std::mutex> l(m_);
    if (!j.idempotency_key.empty())
      if (auto prior = one("tenant = ? AND idem_key = ?", {j.tenant, j.idempotency_key})) {
        created = false;
        return *prior;
      }
    Stmt q(db_, "INSERT INTO jobs(id, tenant, status, stage, percent, created, request, idem_key, artifacts) VALUES(?,?,'accepted','',0,?,?,?,'[]')");
    q.bind(1, j.id).bind(2, j.tenant).bind(3, j.created).bind(4, j.request.dump()).bind_null_or(5, j.idempotency_key).step();
    created = true;
    Job out = j;
    out.status = "accepted";
    out.seq = sqlite3_last_insert_rowid(db_);
    return out;
  }

  std::optional<Job> job_by_id(const std::string& id) override {
    std::lock_guard<std::mutex> l(m_);
    auto j = one("id = ?", {id});
    if (!j) return j;
    Stmt q(db_, "SELECT event, uri, state, attempts, last_status, last_error, delivered FROM callbacks WHERE job_id = ? ORDER BY seq");
    q.bind(1, id);
    while (q.step()) {
      json c = {{"event", q.text(0)}, {"uri", q.text(1)}, {"state", q.text(2)}, {"attempts", q.i64(3)}};
      if (sqlite3_column_type(q.s, 4) != SQLITE_NULL) c["last_status"] = q.i64(4);
      if (!q.text(5).empty()) c["last_error"] = q.text(5);
      if (!q.text(6).empty()) c["delivered"] = q.text(6);
      j->callbacks.push_back(c);
    }
    return j;
  }

  std::vector<Callback> due_callbacks(int limit, double hold_s) override {
    std::lock_guard<std::mutex> l(m_);
    exec("BEGIN IMMEDIATE");
    try {
      std::vector<Callback> out;
      Stmt q(db_, "SELECT seq, job_id, tenant, event, uri, body, attempts FROM callbacks WHERE state = 'pending' AND next_at <= ? ORDER BY seq LIMIT ?");
      q.bind(1, now_ms()).bind(2, static_cast<std::int64_t>(limit));
      while (q.step()) out.push_back({q.i64(0), q.text(1), q.text(2), q.text(3), q.text(4), q.text(5), static_cast<int>(q.i64(6))});
      for (auto& c : out) {
        Stmt u(db_, "UPDATE callbacks SET next_at = ? WHERE seq = ?");
        u.bind(1, now_ms() + static_cast<std::int64_t>(hold_s * 1000)).bind(2, c.seq).step();
      }
      exec("COMMIT");
      return out;
    } catch (...) {
      exec("ROLLBACK");
      throw;
    }
  }

  void callback_done(const Callback& c, bool delivered, int http_status, const std::string& error, double retry_in_s) override {
    std::lock_guard<std::mutex> l(m_);
    Stmt u(db_, "UPDATE callbacks SET attempts = attempts + 1, last_status = ?, last_error = ?, state = ?, next_at = ?, delivered = ? WHERE seq = ?");
    if (http_status > 0) u.bind(1, static_cast<std::int64_t>(http_status));
    else sqlite3_bind_null(u.s, 1);
    u.bind_null_or(2, error).bind(3, std::string(delivered ? "delivered" : retry_in_s < 0 ? "failed" : "pending"))
        .bind(4, now_ms() + static_cast<std::int64_t>(std::max(0.0, retry_in_s) * 1000)).bind_null_or(5, delivered ? now_iso8601() : "").bind(6, c.seq).step();
    forget(c.job_id);
  }

  std::optional<Job> job_by_idempotency_key(const std::string& tenant, const std::string& key) override {
    std::lock_guard<std::mutex> l(m_);
    return one("tenant = ? AND idem_key = ?", {tenant, key});
  }

  std::vector<Job> list(const std::string& tenant, const std::string& status, int limit, std::int64_t cursor) override {
    std::lock_guard<std::mutex> l(m_);
    Stmt q(db_, (std::string("SELECT ") + kJobCols + " FROM jobs WHERE tenant = ? AND (? = '' OR status = ?) AND (? = 0 OR seq < ?) ORDER BY seq DESC LIMIT ?").c_str());
    q.bind(1, tenant).bind(2, status).bind(3, status).bind(4, cursor).bind(5, cursor).bind(6, static_cast<std::int64_t>(limit));
    std::vector<Job> out;
    while (q.step()) out.push_back(read_job(q));
    return out;
  }

  std::optional<Job> claim(const std::string& owner, double lease_s, const std::function<bool(const std::string& id)>& admit) override {
    std::lock_guard<std::mutex> l(m_);
    exec("BEGIN IMMEDIATE");  // other daemons on the file wait (busy_timeout) instead of claiming the same row
    try {
      auto j = one("status = 'accepted' ORDER BY seq LIMIT 1", {});
      if (!j || (admit && !admit(j->id))) {
        exec("COMMIT");
        return std::nullopt;
      }
      j->status = "running", j->started = now_iso8601(), ++j->attempts, j->stage = "", j->percent = 0;
      j->lease_owner = owner, ++j->lease_token;
      Stmt u(db_, "UPDATE jobs SET status = 'running', started = ?, attempts = ?, stage = '', percent = 0, lease_owner = ?, lease_token = ?, "
                  "lease_expires = ? WHERE id = ?");
      u.bind(1, j->started).bind(2, static_cast<std::int64_t>(j->attempts)).bind(3, owner).bind(4, j->lease_token)
          .bind(5, now_ms() + static_cast<std::int64_t>(lease_s * 1000)).bind(6, j->id).step();
      enqueue(*j);
      exec("COMMIT");
      forget(j->id);
      return j;
    } catch (...) {
      exec("ROLLBACK");
      throw;
    }
  }

  bool renew(const std::string& id, std::int64_t token, double lease_s) override {
    std::lock_guard<std::mutex> l(m_);
    Stmt q(db_, "UPDATE jobs SET lease_expires = ? WHERE id = ? AND lease_token = ? AND status = 'running'");
    q.bind(1, now_ms() + static_cast<std::int64_t>(lease_s * 1000)).bind(2, id).bind(3, token).step();
    return sqlite3_changes(db_) > 0;
  }

  bool progress(const std::string& id, std::int64_t token, const std::string& stage, double percent) override {
    std::lock_guard<std::mutex> l(m_);
    Stmt q(db_, "UPDATE jobs SET stage = ?, percent = ? WHERE id = ? AND lease_token = ? AND status = 'running'");
    q.bind(1, stage).bind(2, percent).bind(3, id).bind(4, token).step();
    const bool ok = sqlite3_changes(db_) > 0;
    forget(id);
    return ok;
  }

  bool finish(const std::string& id, std::int64_t token, const std::string& status, const std::string& error, const json& artifacts) override {
    std::lock_guard<std::mutex> l(m_);
    exec("BEGIN IMMEDIATE");  // the state and its callback together
    try {
      Stmt q(db_, "UPDATE jobs SET status = ?, error = ?, artifacts = ?, finished = ?, lease_owner = NULL, lease_expires = NULL, "
                  "percent = CASE WHEN ? = 'successful' THEN 100 ELSE percent END WHERE id = ? AND lease_token = ? AND status = 'running'");
      q.bind(1, status).bind_null_or(2, error).bind(3, artifacts.dump()).bind(4, now_iso8601()).bind(5, status).bind(6, id).bind(7, token).step();
      const bool ok = sqlite3_changes(db_) > 0;
      if (ok)
        if (auto j = one("id = ?", {id})) enqueue(*j);
      exec("COMMIT");
      forget(id);
      return ok;
    } catch (...) {
      exec("ROLLBACK");
      throw;
    }
  }

  std::optional<std::string> dismiss(const std::string& tenant, const std::string& id) override {
    std::lock_guard<std::mutex> l(m_);
    Stmt q(db_, "SELECT status FROM jobs WHERE id = ? AND tenant = ?");
    q.bind(1, id).bind(2, tenant);
    if (!q.step()) return std::nullopt;
    const std::string prev = q.text(0);
    if (prev != "dismissed") {
      Stmt u(db_, "UPDATE jobs SET status = 'dismissed', finished = COALESCE(finished, ?), lease_owner = NULL, lease_expires = NULL WHERE id = ?");
      u.bind(1, now_iso8601()).bind(2, id).step();
      forget(id);
    }
    return prev;
  }

  bool requeue(const std::string& id, std::int64_t token) override {
    std::lock_guard<std::mutex> l(m_);
    Stmt q(db_, "UPDATE jobs SET " + std::string(kBack) + " WHERE id = ? AND lease_token = ? AND status = 'running'");
    q.bind(1, id).bind(2, token).step();
    forget(id);
    return sqlite3_changes(db_) > 0;
  }

  int requeue_owner(const std::string& owner) override {
    std::lock_guard<std::mutex> l(m_);
    Stmt q(db_, "UPDATE jobs SET " + std::string(kBack) + " WHERE status = 'running' AND (lease_owner = ? OR lease_owner IS NULL)");
    q.bind(1, owner).step();
    forget("");
    return sqlite3_changes(db_);
  }

  int requeue_expired() override {
    std::lock_guard<std::mutex> l(m_);
    Stmt q(db_, "UPDATE jobs SET " + std::string(kBack) + " WHERE status = 'running' AND lease_expires < ?");
    q.bind(1, now_ms()).step();
    const int n = sqlite3_changes(db_);
    if (n > 0) forget("");
    return n;
  }

  int count(const std::string& status) override {
    std::lock_guard<std::mutex> l(m_);
    Stmt q(db_, "SELECT COUNT(*) FROM jobs WHERE status = ?");
    q.bind(1, status);
    q.step();
    return static_cast<int>(q.i64(0));
  }

  bool healthy() override {
    try {
      std::lock_guard<std::mutex> l(m_);
      Stmt q(db_, "SELECT 1");
      return q.step();
    } catch (...) {
      return false;
    }
  }

 private:
  static constexpr const char* kBack = "status = 'accepted', stage = '', percent = 0, lease_owner = NULL, lease_expires = NULL";
  void exec(const std::string& sql) {
    char* err = nullptr;
    if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
      std::string msg = err ? err : "?";
      sqlite3_free(err);
      throw std::runtime_error("sqlite: " + msg + " in: " + sql);
    }
  }
  // The callback of the job's new state, if it subscribed; inside the caller's transaction.
  void enqueue(const Job& j) {
    const std::string uri = subscriber_uri(j.request, j.status);
    if (uri.empty()) return;
    Stmt q(db_, "INSERT INTO callbacks(job_id, tenant, event, uri, body, next_at) VALUES(?,?,?,?,?,?)");
    q.bind(1, j.id).bind(2, j.tenant).bind(3, j.status).bind(4, uri).bind(5, render_status ? render_status(j) : json{{"id", j.id}, {"status", j.status}}.dump())
        .bind(6, now_ms()).step();
  }
  // One job row by a WHERE clause over text parameters; the caller holds m_.
  std::optional<Job> one(const std::string& where, const std::vector<std::string>& args) {
    Stmt q(db_, (std::string("SELECT ") + kJobCols + " FROM jobs WHERE " + where).c_str());
    for (std::size_t i = 0; i < args.size(); ++i) q.bind(static_cast<int>(i + 1), args[i]);
    if (!q.step()) return std::nullopt;
    return read_job(q);
  }
  sqlite3* db_ = nullptr;
  std::mutex m_;
};

}  // namespace

std::unique_ptr<Store> open_sqlite_store(const std::string& path) { return std::make_unique<SqliteStore>(path); }

}  // namespace roomtrace::server
