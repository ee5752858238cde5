// The PostgreSQL job store: several daemons on one queue. Claims take the oldest accepted
// row with FOR UPDATE SKIP LOCKED (daemons never wait on each other's claims); a trigger
// NOTIFYs every job change (cache invalidation) and every accepted job (waiting workers
// wake); lease expiry is measured on the database's clock, so machines need not agree.
#include <libpq-fe.h>
#include <poll.h>

#include <algorithm>
#include <condition_variable>
#include <type_traits>
#include <thread>

#include "server/store.hpp"

namespace roomtrace::server {
using nlohmann::json;

namespace {

std::string one_line(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  for (auto& c : s)
    if (c == '\n' || c == '\t') c = ' ';
  return s;
}

struct Res {
  PGresult* r = nullptr;
  explicit Res(PGresult* x) : r(x) {}
  ~Res() { PQclear(r); }
  Res(const Res&) = delete;
  int rows() const { return PQntuples(r); }
  std::string text(int row, int col) const { return PQgetisnull(r, row, col) ? "" : PQgetvalue(r, row, col); }
  std::int64_t i64(int row, int col) const { return PQgetisnull(r, row, col) ? 0 : std::stoll(PQgetvalue(r, row, col)); }
  double f64(int row, int col) const { return PQgetisnull(r, row, col) ? 0 : std::stod(PQgetvalue(r, row, col)); }
  int affected() const {
    const char* t = PQcmdTuples(r);
    return t && *t ? std::atoi(t) : 0;
  }
};

using Param = std::optional<std::string>;

const char* kCols =
    "id, tenant, status, stage, percent, created, started, finished, error, request, idem_key, artifacts, attempts, seq, lease_owner, lease_token";

Job read_job(const Res& q, int r) {
  Job j;
  j.id = q.text(r, 0), j.tenant = q.text(r, 1), j.status = q.text(r, 2), j.stage = q.text(r, 3), j.percent = q.f64(r, 4);
  j.created = q.text(r, 5), j.started = q.text(r, 6), j.finished = q.text(r, 7), j.error = q.text(r, 8);
  j.request = q.text(r, 9).empty() ? json::object() : json::parse(q.text(r, 9));
  j.idempotency_key = q.text(r, 10);
  j.artifacts = q.text(r, 11).empty() ? json::array() : json::parse(q.text(r, 11));
  j.attempts = static_cast<int>(q.i64(r, 12)), j.seq = q.i64(r, 13);
  j.lease_owner = q.text(r, 14), j.lease_token = q.i64(r, 15);
  return j;
}

// Schema versions; each applied once, in order, in its own transaction, recorded in
// roomtrace_schema. Never edit one that shipped: add the next.
const std::vector<const char*> kPgMigrations = {
    R"SQL(
CREATE TABLE uploads(id text PRIMARY KEY, tenant text NOT NULL, bytes bigint NOT NULL, sha256 text NOT NULL, created text NOT NULL);
CREATE TABLE jobs(seq bigserial PRIMARY KEY, id text UNIQUE NOT NULL, tenant text NOT NULL, status text NOT NULL,
  stage text NOT NULL DEFAULT '', percent double precision NOT NULL DEFAULT 0, created text NOT NULL, started text,
  finished text, error text, request text, idem_key text, artifacts text NOT NULL DEFAULT '[]',
  attempts integer NOT NULL DEFAULT 0, lease_owner text, lease_expires timestamptz, lease_token bigint NOT NULL DEFAULT 0);
CREATE UNIQUE INDEX jobs_idem ON jobs(tenant, idem_key) WHERE idem_key IS NOT NULL;
CREATE INDEX jobs_status ON jobs(status, seq);
CREATE INDEX jobs_tenant ON jobs(tenant, seq);
CREATE FUNCTION roomtrace_notify() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  PERFORM pg_notify('roomtrace_jobs', NEW.id);
  IF NEW.status = 'accepted' THEN PERFORM pg_notify('roomtrace_queue', ''); END IF;
  RETURN NULL;
END $$;
CREATE TRIGGER jobs_notify AFTER INSERT OR UPDATE ON jobs FOR EACH ROW EXECUTE FUNCTION roomtrace_notify();
)SQL",
    // The callback outbox.
    R"SQL(
CREATE TABLE callbacks(seq bigserial PRIMARY KEY, job_id text NOT NULL, tenant text NOT NULL, event text NOT NULL, uri text NOT NULL,
  body text NOT NULL, state text NOT NULL DEFAULT 'pending', attempts integer NOT NULL DEFAULT 0, next_at timestamptz NOT NULL DEFAULT now(),
  last_status integer, last_error text, delivered text);
CREATE INDEX callbacks_due ON callbacks(state, next_at);
CREATE INDEX callbacks_job ON callbacks(job_id, seq);
)SQL",
};

constexpr long long kMigrationLock = 0x726f6f6d74726163;  // "roomtrac"

PGconn* connect(const std::string& conninfo) {
  // connect_timeout first: the user's string may override it.
  const char* keys[] = {"connect_timeout", "application_name", "dbname", nullptr};
  const char* vals[] = {"5", "roomtrace", conninfo.c_str(), nullptr};
  PGconn* c = PQconnectdbParams(keys, vals, 1);
  PQsetNoticeProcessor(c, [](void*, const char*) {}, nullptr);  // "already exists, skipping" is no news
  return c;
}

class PgStore final : public Store {
 public:
  explicit PgStore(const std::string& conninfo) : conninfo_(conninfo), where_(redact_conninfo(conninfo)) {
    notifies_ = true;
    PGconn* c = connect(conninfo_);
    if (PQstatus(c) != CONNECTION_OK) {
      const std::string msg = one_line(PQerrorMessage(c));
      PQfinish(c);
      throw std::runtime_error("store " + where_ + ": cannot connect: " + msg);
    }
    try {
      migrate(c);
    } catch (...) {
      PQfinish(c);
      throw;
    }
    pool_.push_back(c);
    for (int k = 1; k < kPool; ++k) pool_.push_back(nullptr);
  }
  ~PgStore() override {
    stop_ = true;
    if (listener_.joinable()) listener_.join();
    for (PGconn* c : pool_)
      if (c) PQfinish(c);
  }
  std::string kind() const override { return "postgresql"; }

  void add_upload(const Upload& u) override {
    exec("INSERT INTO uploads(id, tenant, bytes, sha256, created) VALUES($1,$2,$3,$4,$5)",
         {u.id, u.tenant, std::to_string(u.bytes), u.sha256, u.created});
  }
  std::optional<Upload> upload(const std::string& tenant, const std::string& id) override {
    auto r = exec("SELECT id, tenant, bytes, sha256, created FROM uploads WHERE id = $1 AND tenant = $2", {id, tenant});
    if (r->rows() == 0) return std::nullopt;
    return Upload{r->text(0, 0), r->text(0, 1), r->text(0, 3), r->text(0, 4), static_cast<std::uint64_t>(r->i64(0, 2))};
  }

  Job add_job(const Job& j, bool& created) override {
    const Param idem = j.idempotency_key.empty() ? Param{} : Param{j.idempotency_key};
    // ON CONFLICT: two daemons given the same key at once insert one row.
    auto r = exec("INSERT INTO jobs(id, tenant, status, created, request, idem_key) VALUES($1,$2,'accepted',$3,$4,$5) "
                  "ON CONFLICT (tenant, idem_key) WHERE idem_key IS NOT NULL DO NOTHING RETURNING seq",
                  {j.id, j.tenant, j.created, j.request.dump(), idem});
    if (r->rows() == 0) {
      created = false;
      auto prior = job_by_idempotency_key(j.tenant, j.idempotency_key);
      if (!prior) throw std::runtime_error("postgresql: idempotency key conflict without a row");
      return *prior;
    }
    created = true;
    Job out = j;
    out.status = "accepted";
    out.seq = r->i64(0, 0);
    return out;
  }

  std::optional<Job> job_by_id(const std::string& id) override {
    auto j = one("id = $1", {id});
    if (!j) return j;
    auto r = exec("SELECT event, uri, state, attempts, last_status, COALESCE(last_error, ''), COALESCE(delivered, ''), last_status IS NULL FROM callbacks "
                  "WHERE job_id = $1 ORDER BY seq", {id});
    for (int k = 0; k < r->rows(); ++k) {
      json c = {{"event", r->text(k, 0)}, {"uri", r->text(k, 1)}, {"state", r->text(k, 2)}, {"attempts", r->i64(k, 3)}};
      if (r->text(k, 7) == "f") c["last_status"] = r->i64(k, 4);
      if (!r->text(k, 5).empty()) c["last_error"] = r->text(k, 5);
      if (!r->text(k, 6).empty()) c["delivered"] = r->text(k, 6);
      j->callbacks.push_back(c);
    }
    return j;
  }

  std::vector<Callback> due_callbacks(int limit, double hold_s) override {
    auto r = exec("UPDATE callbacks SET next_at = now() + make_interval(secs => $2::double precision) WHERE seq IN (SELECT seq FROM callbacks "
                  "WHERE state = 'pending' AND next_at <= now() ORDER BY seq FOR UPDATE SKIP LOCKED LIMIT $1) "
                  "RETURNING seq, job_id, tenant, event, uri, body, attempts",
                  {std::to_string(limit), std::to_string(hold_s)});
    std::vector<Callback> out;
    for (int k = 0; k < r->rows(); ++k)
      out.push_back({r->i64(k, 0), r->text(k, 1), r->text(k, 2), r->text(k, 3), r->text(k, 4), r->text(k, 5), static_cast<int>(r->i64(k, 6))});
    return out;
  }

  void callback_done(const Callback& c, bool delivered, int http_status, const std::string& error, double retry_in_s) override {
    exec("UPDATE callbacks SET attempts = attempts + 1, last_status = $2, last_error = $3, state = $4, "
         "next_at = now() + make_interval(secs => $5::double precision), delivered = $6 WHERE seq = $1",
         {std::to_string(c.seq), http_status > 0 ? Param{std::to_string(http_status)} : Param{}, error.empty() ? Param{} : Param{error},
          std::string(delivered ? "delivered" : retry_in_s < 0 ? "failed" : "pending"), std::to_string(std::max(0.0, retry_in_s)),
          delivered ? Param{now_iso8601()} : Param{}});
    forget(c.job_id);
  }
  std::optional<Job> job_by_idempotency_key(const std::string& tenant, const std::string& key) override {
    return one("tenant = $1 AND idem_key = $2", {tenant, key});
  }
  std::vector<Job> list(const std::string& tenant, const std::string& status, int limit, std::int64_t cursor) override {
    auto r = exec(std::string("SELECT ") + kCols + " FROM jobs WHERE tenant = $1 AND ($2 = '' OR status = $2) AND ($3::bigint = 0 OR seq < $3::bigint) ORDER BY seq DESC LIMIT $4",
                  {tenant, status, std::to_string(cursor), std::to_string(limit)});
    std::vector<Job> out;
    for (int k = 0; k < r->rows(); ++k) out.push_back(read_job(*r, k));
    return out;
  }

  std::optional<Job> claim(const std::string& owner, double lease_s, const std::function<bool(const std::string& id)>& admit) override {
    auto j = tx([&](PGconn* c) -> std::optional<Job> {
      auto next = exec_on(c, "SELECT seq, id FROM jobs WHERE status = 'accepted' ORDER BY seq FOR UPDATE SKIP LOCKED LIMIT 1", {});
      if (next->rows() == 0 || (admit && !admit(next->text(0, 1)))) return std::nullopt;
      auto r = exec_on(c, std::string("UPDATE jobs SET status = 'running', started = $1, attempts = attempts + 1, stage = '', percent = 0, "
                                      "lease_owner = $2, lease_token = lease_token + 1, lease_expires = now() + make_interval(secs => $3::double precision) "
                                      "WHERE seq = $4 RETURNING ") + kCols,
                       {now_iso8601(), owner, std::to_string(lease_s), next->text(0, 0)});
      if (r->rows() == 0) return std::nullopt;
      Job got = read_job(*r, 0);
      enqueue(c, got);
      return got;
    });
    if (j) forget(j->id);
    return j;
  }

  bool renew(const std::string& id, std::int64_t token, double lease_s) override {
    auto r = exec("UPDATE jobs SET lease_expires = now() + make_interval(secs => $3::double precision) WHERE id = $1 AND lease_token = $2 AND status = 'running'",
                  {id, std::to_string(token), std::to_string(lease_s)});
    return r->affected() > 0;
  }

  bool progress(const std::string& id, std::int64_t token, const std::string& stage, double percent) override {
    auto r = exec("UPDATE jobs SET stage = $3, percent = $4 WHERE id = $1 AND lease_token = $2 AND status = 'running'",
                  {id, std::to_string(token), stage, std::to_string(percent)});
    forget(id);
    return r->affected() > 0;
  }

  bool finish(const std::string& id, std::int64_t token, const std::string& status, const std::string& error, const json& artifacts) override {
    const bool ok = tx([&](PGconn* c) {
      auto r = exec_on(c, std::string("UPDATE jobs SET status = $3, error = $4, artifacts = $5, finished = $6, lease_owner = NULL, lease_expires = NULL, "
                                      "percent = CASE WHEN $3 = 'successful' THEN 100 ELSE percent END WHERE id = $1 AND lease_token = $2 AND status = 'running' "
                                      "RETURNING ") + kCols,
                       {id, std::to_string(token), status, error.empty() ? Param{} : Param{error}, artifacts.dump(), now_iso8601()});
      if (r->rows() == 0) return false;
      enqueue(c, read_job(*r, 0));  // the state and its callback in one commit
      return true;
    });
    forget(id);
    return ok;
  }

  std::optional<std::string> dismiss(const std::string& tenant, const std::string& id) override {
    auto r = exec("WITH p AS (SELECT id, status FROM jobs WHERE id = $1 AND tenant = $2 FOR UPDATE), "
                  "u AS (UPDATE jobs j SET status = 'dismissed', finished = COALESCE(j.finished, $3), lease_owner = NULL, lease_expires = NULL "
                  "FROM p WHERE j.id = p.id AND p.status <> 'dismissed') SELECT status FROM p",
                  {id, tenant, now_iso8601()});
    forget(id);
    if (r->rows() == 0) return std::nullopt;
    return r->text(0, 0);
  }

  bool requeue(const std::string& id, std::int64_t token) override {
    auto r = exec(std::string("UPDATE jobs SET ") + kBack + " WHERE id = $1 AND lease_token = $2 AND status = 'running'", {id, std::to_string(token)});
    forget(id);
    return r->affected() > 0;
  }
  int requeue_owner(const std::string& owner) override {
    auto r = exec(std::string("UPDATE jobs SET ") + kBack + " WHERE status = 'running' AND lease_owner = $1", {owner});
    forget("");
    return r->affected();
  }
  int requeue_expired() override {
    auto r = exec(std::string("UPDATE jobs SET ") + kBack + " WHERE status = 'running' AND lease_expires < now()", {});
    if (r->affected() > 0) forget("");
    return r->affected();
  }
  int count(const std::string& status) override {
    auto r = exec("SELECT COUNT(*) FROM jobs WHERE status = $1", {status});
    return static_cast<int>(r->i64(0, 0));
  }
  bool healthy() override {
    try {
      exec("SELECT 1", {});
      return true;
    } catch (...) {
      return false;
    }
  }

 private:
  void start_listening() override {
    if (!listener_.joinable()) listener_ = std::thread([this] { listen_loop(); });
  }
  static constexpr int kPool = 4;
  static constexpr const char* kBack = "status = 'accepted', stage = '', percent = 0, lease_owner = NULL, lease_expires = NULL";

  void migrate(PGconn* c) {
    auto run = [&](const std::string& sql) {
      Res r(PQexec(c, sql.c_str()));
      const auto st = PQresultStatus(r.r);
      if (st != PGRES_COMMAND_OK && st != PGRES_TUPLES_OK) throw std::runtime_error("store " + where_ + ": migration: " + one_line(PQresultErrorMessage(r.r)));
    };
    // One daemon migrates at a time; the others wait here and then find nothing to do.
    run("SELECT pg_advisory_lock(" + std::to_string(kMigrationLock) + ")");
    try {
      run("CREATE TABLE IF NOT EXISTS roomtrace_schema(version integer PRIMARY KEY, applied timestamptz NOT NULL DEFAULT now())");
      Res v(PQexec(c, "SELECT COALESCE(MAX(version), 0) FROM roomtrace_schema"));
      if (PQresultStatus(v.r) != PGRES_TUPLES_OK) throw std::runtime_error("store " + where_ + ": " + one_line(PQresultErrorMessage(v.r)));
      const int have = std::atoi(PQgetvalue(v.r, 0, 0)), known = static_cast<int>(kPgMigrations.size());
      if (have > known)
        throw std::runtime_error("store " + where_ + ": the database has schema version " + std::to_string(have) + ", newer than this binary's " +
                                 std::to_string(known) + " (upgrade this daemon to the version the others run)");
      for (int k = have; k < known; ++k) {
        run("BEGIN");
        try {
          run(kPgMigrations[static_cast<std::size_t>(k)]);
          run("INSERT INTO roomtrace_schema(version) VALUES(" + std::to_string(k + 1) + ")");
          run("COMMIT");
        } catch (...) {
          PQclear(PQexec(c, "ROLLBACK"));
          throw;
        }
      }
    } catch (...) {
      PQclear(PQexec(c, ("SELECT pg_advisory_unlock(" + std::to_string(kMigrationLock) + ")").c_str()));
      throw;
    }
    run("SELECT pg_advisory_unlock(" + std::to_string(kMigrationLock) + ")");
  }

  // A pooled connection for one statement; a broken one is reset first.
  std::unique_ptr<Res> exec(const std::string& sql, const std::vector<Param>& params) {
    PGconn* c = acquire();
    try {
      auto r = exec_on(c, sql, params);
      release(c);
      return r;
    } catch (...) {
      release(c);
      throw;
    }
  }
  static std::unique_ptr<Res> exec_on(PGconn* c, const std::string& sql, const std::vector<Param>& params) {
    std::vector<const char*> vals;
    for (auto& p : params) vals.push_back(p ? p->c_str() : nullptr);
    auto r = std::make_unique<Res>(PQexecParams(c, sql.c_str(), static_cast<int>(vals.size()), nullptr, vals.data(), nullptr, nullptr, 0));
    const auto st = PQresultStatus(r->r);
    const std::string msg = (st == PGRES_COMMAND_OK || st == PGRES_TUPLES_OK) ? "" : one_line(PQresultErrorMessage(r->r));
    if (PQstatus(c) != CONNECTION_OK) throw StoreUnavailable("the database is unreachable: " + msg);
    if (!msg.empty()) throw std::runtime_error("postgresql: " + msg);
    return r;
  }
  // fn(conn) inside BEGIN ... COMMIT on one pooled connection.
  template <class F>
  std::invoke_result_t<F, PGconn*> tx(F&& fn) {
    PGconn* c = acquire();
    try {
      exec_on(c, "BEGIN", {});
      auto out = fn(c);
      exec_on(c, "COMMIT", {});
      release(c);
      return out;
    } catch (...) {
      PQclear(PQexec(c, "ROLLBACK"));
      release(c);
      throw;
    }
  }
  void enqueue(PGconn* c, const Job& j) {
    const std::string uri = subscriber_uri(j.request, j.status);
    if (uri.empty()) return;
    exec_on(c, "INSERT INTO callbacks(job_id, tenant, event, uri, body) VALUES($1,$2,$3,$4,$5)",
            {j.id, j.tenant, j.status, uri, render_status ? render_status(j) : json{{"id", j.id}, {"status", j.status}}.dump()});
  }
  std::optional<Job> one(const std::string& where, const std::vector<Param>& params) {
    auto r = exec(std::string("SELECT ") + kCols + " FROM jobs WHERE " + where, params);
    if (r->rows() == 0) return std::nullopt;
    return read_job(*r, 0);
  }

  PGconn* acquire() {
    std::unique_lock<std::mutex> l(pool_m_);
    pool_cv_.wait(l, [&] { return !pool_.empty(); });
    PGconn* c = pool_.back();
    pool_.pop_back();
    l.unlock();
    if (c && PQstatus(c) == CONNECTION_OK) return c;
    if (c) PQreset(c);
    else c = connect(conninfo_);
    if (PQstatus(c) != CONNECTION_OK) {
      const std::string msg = one_line(PQerrorMessage(c));
      release(c);
      throw StoreUnavailable("the database is unreachable: " + msg);
    }
    return c;
  }
  void release(PGconn* c) {
    {
      std::lock_guard<std::mutex> l(pool_m_);
      pool_.push_back(c);
    }
    pool_cv_.notify_one();
  }

  // LISTEN on a connection of its own; after a reconnect everything cached may be stale
  // and a queued job may have been missed.
  void listen_loop() {
    PGconn* c = nullptr;
    while (!stop_) {
      if (!c || PQstatus(c) != CONNECTION_OK) {
        if (c) PQfinish(c);
        c = connect(conninfo_);
        if (PQstatus(c) == CONNECTION_OK) {
          PQclear(PQexec(c, "LISTEN roomtrace_jobs"));
          PQclear(PQexec(c, "LISTEN roomtrace_queue"));
          forget("");
          if (on_queue_) on_queue_();
        } else {
          for (int k = 0; k < 10 && !stop_; ++k) std::this_thread::sleep_for(std::chrono::milliseconds(100));
          continue;
        }
      }
      pollfd p{PQsocket(c), POLLIN, 0};
      if (::poll(&p, 1, 200) <= 0) continue;
      if (!PQconsumeInput(c)) continue;  // broken: reconnect above
      bool queued = false;
      while (PGnotify* n = PQnotifies(c)) {
        if (std::string(n->relname) == "roomtrace_queue") queued = true;
        else forget(n->extra);
        PQfreemem(n);
      }
      if (queued && on_queue_) on_queue_();
    }
    if (c) PQfinish(c);
  }

  std::string conninfo_, where_;
  std::mutex pool_m_;
  std::condition_variable pool_cv_;
  std::vector<PGconn*> pool_;
  std::thread listener_;
  std::atomic<bool> stop_{false};
};

}  // namespace

std::unique_ptr<Store> open_pg_store(const std::string& conninfo) { return std::make_unique<PgStore>(conninfo); }

}  // namespace roomtrace::server
