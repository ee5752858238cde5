#include "server/store.hpp"

#include <sqlite3.h>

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

namespace {

struct Stmt {
  sqlite3_stmt* s = nullptr;
  sqlite3* db;
  Stmt(sqlite3* d, const char* sql) : db(d) {
    if (sqlite3_prepare_v2(d, sql, -1, &s, nullptr) != SQLITE_OK) throw std::runtime_error(std::string("sqlite: ") + sqlite3_errmsg(d));
  }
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

const char* kJobCols = "id, tenant, status, stage, percent, created, started, finished, error, request, idem_key, artifacts, attempts, seq";

Job read_job(const Stmt& q) {
  Job j;
  j.id = q.text(0), j.tenant = q.text(1), j.status = q.text(2), j.stage = q.text(3), j.percent = q.f64(4);
  j.created = q.text(5), j.started = q.text(6), j.finished = q.text(7), j.error = q.text(8);
  j.request = q.text(9).empty() ? json::object() : json::parse(q.text(9));
  j.idempotency_key = q.text(10);
  j.artifacts = q.text(11).empty() ? json::array() : json::parse(q.text(11));
  j.attempts = static_cast<int>(q.i64(12)), j.seq = q.i64(13);
  return j;
}

}  // namespace

Store::Store(const std::string& path) {
  if (sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX, nullptr) != SQLITE_OK) {
    std::string msg = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    throw std::runtime_error(path + ": cannot open the job database: " + msg);
  }
  sqlite3_busy_timeout(db_, 5000);
  exec("PRAGMA journal_mode=WAL");
  exec("PRAGMA synchronous=FULL");
  exec("CREATE TABLE IF NOT EXISTS uploads(id TEXT PRIMARY KEY, tenant TEXT NOT NULL, bytes INTEGER NOT NULL, sha256 TEXT NOT NULL, created TEXT NOT NULL)");
  exec("CREATE TABLE IF NOT EXISTS jobs(seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT UNIQUE NOT NULL, tenant TEXT NOT NULL, "
       "status TEXT NOT NULL, stage TEXT, percent REAL DEFAULT 0, created TEXT NOT NULL, started TEXT, finished TEXT, error TEXT, "
       "request TEXT, idem_key TEXT, artifacts TEXT, attempts INTEGER DEFAULT 0)");
  exec("CREATE UNIQUE INDEX IF NOT EXISTS jobs_idem ON jobs(tenant, idem_key) WHERE idem_key IS NOT NULL");
  exec("CREATE INDEX IF NOT EXISTS jobs_status ON jobs(status, seq)");
}

Store::~Store() { sqlite3_close(db_); }

void Store::exec(const std::string& sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err) != SQLITE_OK) {
    std::string msg = err ? err : "?";
    sqlite3_free(err);
    throw std::runtime_error("sqlite: " + msg + " in: " + sql);
  }
}

void Store::add_upload(const Upload& u) {
  std::lock_guard<std::mutex> l(m_);
  Stmt q(db_, "INSERT INTO uploads(id, tenant, bytes, sha256, created) VALUES(?,?,?,?,?)");
  q.bind(1, u.id).bind(2, u.tenant).bind(3, static_cast<std::int64_t>(u.bytes)).bind(4, u.sha256).bind(5, u.created).step();
}

std::optional<Upload> Store::upload(const std::string& tenant, const std::string& id) {
  std::lock_guard<std::mutex> l(m_);
  Stmt q(db_, "SELECT id, tenant, bytes, sha256, created FROM uploads WHERE id = ? AND tenant = ?");
  q.bind(1, id).bind(2, tenant);
  if (!q.step()) return std::nullopt;
  return Upload{q.text(0), q.text(1), q.text(3), q.text(4), static_cast<std::uint64_t>(q.i64(2))};
}

// One job row by a WHERE clause over text parameters; the caller holds m_.
std::optional<Job> Store::one(const char* where, const std::vector<std::string>& args) {
  Stmt q(db_, (std::string("SELECT ") + kJobCols + " FROM jobs WHERE " + where).c_str());
  for (std::size_t i = 0; i < args.size(); ++i) q.bind(static_cast<int>(i + 1), args[i]);
  if (!q.step()) return std::nullopt;
  return read_job(q);
}

Job Store::add_job(const Job& j, bool& created) {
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

std::optional<Job> Store::job(const std::string& tenant, const std::string& id) {
  std::lock_guard<std::mutex> l(m_);
  return one("id = ? AND tenant = ?", {id, tenant});
}

void Store::forget(const std::string& id) {
  std::unique_lock<std::shared_mutex> l(cache_m_);
  if (id.empty()) cache_.clear();
  else cache_.erase(id);
}

std::shared_ptr<const Job> Store::job_cached(const std::string& tenant, const std::string& id) {
  {
    std::shared_lock<std::shared_mutex> l(cache_m_);
    auto it = cache_.find(id);
    if (it != cache_.end()) return it->second->tenant == tenant ? it->second : nullptr;
  }
  // Read and cache under the database lock: writers refresh the cache under it too, after
  // their write, so a stale row can never be put back.
  std::lock_guard<std::mutex> l(m_);
  auto j = one("id = ?", {id});
  if (!j) return nullptr;
  j->version = ++version_;
  auto p = std::make_shared<const Job>(std::move(*j));
  {
    std::unique_lock<std::shared_mutex> cl(cache_m_);
    if (cache_.size() > 10000) cache_.clear();  // bounded memory; a miss costs one query
    cache_[id] = p;
  }
  return p->tenant == tenant ? p : nullptr;
}

std::optional<Job> Store::job_by_idempotency_key(const std::string& tenant, const std::string& key) {
  std::lock_guard<std::mutex> l(m_);
  return one("tenant = ? AND idem_key = ?", {tenant, key});
}

std::vector<Job> Store::list(const std::string& tenant, const std::string& status, int limit, std::int64_t cursor) {
  std::lock_guard<std::mutex> l(m_);
  Stmt q(db_, (std::string("SELECT ") + kJobCols + " FROM jobs WHERE tenant = ? AND (? = '' OR status = ?) AND (? = 0 OR seq < ?) ORDER BY seq DESC LIMIT ?").c_str());
  q.bind(1, tenant).bind(2, status).bind(3, status).bind(4, cursor).bind(5, cursor).bind(6, static_cast<std::int64_t>(limit));
  std::vector<Job> out;
  while (q.step()) out.push_back(read_job(q));
  return out;
}

std::optional<Job> Store::claim() {
  std::lock_guard<std::mutex> l(m_);
  exec("BEGIN IMMEDIATE");
  try {
    Stmt q(db_, (std::string("SELECT ") + kJobCols + " FROM jobs WHERE status = 'accepted' ORDER BY seq LIMIT 1").c_str());
    if (!q.step()) {
      exec("COMMIT");
      return std::nullopt;
    }
    Job j = read_job(q);
    j.status = "running", j.started = now_iso8601(), ++j.attempts, j.stage = "", j.percent = 0;
    Stmt u(db_, "UPDATE jobs SET status = 'running', started = ?, attempts = ?, stage = '', percent = 0 WHERE id = ?");
    u.bind(1, j.started).bind(2, static_cast<std::int64_t>(j.attempts)).bind(3, j.id).step();
    exec("COMMIT");
    forget(j.id);
    return j;
  } catch (...) {
    exec("ROLLBACK");
    throw;
  }
}

void Store::progress(const std::string& id, const std::string& stage, double percent) {
  std::lock_guard<std::mutex> l(m_);
  Stmt q(db_, "UPDATE jobs SET stage = ?, percent = ? WHERE id = ? AND status = 'running'");
  q.bind(1, stage).bind(2, percent).bind(3, id).step();
  forget(id);
}

bool Store::finish(const std::string& id, const std::string& status, const std::string& error, const json& artifacts) {
  std::lock_guard<std::mutex> l(m_);
  Stmt q(db_, "UPDATE jobs SET status = ?, error = ?, artifacts = ?, finished = ?, percent = CASE WHEN ? = 'successful' THEN 100 ELSE percent END WHERE id = ? AND status = 'running'");
  q.bind(1, status).bind_null_or(2, error).bind(3, artifacts.dump()).bind(4, now_iso8601()).bind(5, status).bind(6, id).step();
  forget(id);
  return sqlite3_changes(db_) > 0;
}

std::optional<std::string> Store::dismiss(const std::string& tenant, const std::string& id) {
  std::lock_guard<std::mutex> l(m_);
  Stmt q(db_, "SELECT status FROM jobs WHERE id = ? AND tenant = ?");
  q.bind(1, id).bind(2, tenant);
  if (!q.step()) return std::nullopt;
  const std::string prev = q.text(0);
  if (prev != "dismissed") {
    Stmt u(db_, "UPDATE jobs SET status = 'dismissed', finished = COALESCE(finished, ?) WHERE id = ?");
    u.bind(1, now_iso8601()).bind(2, id).step();
    forget(id);
  }
  return prev;
}

int Store::requeue_running() {
  std::lock_guard<std::mutex> l(m_);
  exec("UPDATE jobs SET status = 'accepted', stage = '', percent = 0 WHERE status = 'running'");
  forget("");
  return sqlite3_changes(db_);
}

bool Store::requeue(const std::string& id) {
  std::lock_guard<std::mutex> l(m_);
  Stmt q(db_, "UPDATE jobs SET status = 'accepted', stage = '', percent = 0 WHERE id = ? AND status = 'running'");
  q.bind(1, id).step();
  forget(id);
  return sqlite3_changes(db_) > 0;
}

int Store::count(const std::string& status) {
  std::lock_guard<std::mutex> l(m_);
  Stmt q(db_, "SELECT COUNT(*) FROM jobs WHERE status = ?");
  q.bind(1, status);
  q.step();
  return static_cast<int>(q.i64(0));
}

bool Store::healthy() {
  try {
    std::lock_guard<std::mutex> l(m_);
    Stmt q(db_, "SELECT 1");
    return q.step();
  } catch (...) {
    return false;
  }
}

}  // namespace roomtrace::server
