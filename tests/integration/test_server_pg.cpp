// Several daemons on one PostgreSQL queue: a private cluster per test (initdb in a temp
// folder, a free port, run as `nobody` when the test runs as root, since PostgreSQL
// refuses root), real `roomtrace serve` processes, and the database read directly to see
// who holds which lease.
#include <libpq-fe.h>

#include <cstdlib>
#include <random>

#include "server/store.hpp"
#include "tests/integration/daemon.hpp"

using namespace rt_daemon;
namespace rs = roomtrace::server;

namespace {

using Rows = std::vector<std::vector<std::string>>;

std::string find_pg_bin() {
  for (const char* v : {"15", "16", "17", "14", "13"}) {
    const std::string d = std::string("/usr/lib/postgresql/") + v + "/bin";
    if (fs::exists(d + "/initdb") && fs::exists(d + "/pg_ctl")) return d;
  }
  return "";
}

int free_port() {
  asio::io_context ioc;
  tcp::acceptor a(ioc, tcp::endpoint(asio::ip::make_address("127.0.0.1"), 0));
  return a.local_endpoint().port();
}

class Cluster {
 public:
  Cluster() {
    bin_ = find_pg_bin();
    if (bin_.empty()) return;
    char tmpl[] = "/tmp/roomtrace-pg-XXXXXX";
    dir_ = mkdtemp(tmpl);
    fs::permissions(dir_, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec | fs::perms::others_read | fs::perms::others_exec);
    if (geteuid() == 0) {
      as_ = "runuser -u nobody -- ";
      if (::chown(dir_.c_str(), 65534, 65534) != 0) ADD_FAILURE() << "chown " << dir_;
    }
    port_ = free_port();
    ok_ = sh(as_ + bin_ + "/initdb -D " + dir_ + "/data -U roomtrace --auth=trust -E UTF8 --no-sync > " + dir_ + "/initdb.log 2>&1") == 0;
    if (!ok_) ADD_FAILURE() << slurp(dir_ + "/initdb.log");
    if (ok_) ok_ = start();
  }
  ~Cluster() {
    if (!dir_.empty()) {
      sh(as_ + bin_ + "/pg_ctl -D " + dir_ + "/data -m immediate stop > /dev/null 2>&1");
      fs::remove_all(dir_);
    }
  }
  bool available() const { return !bin_.empty(); }
  bool ok() const { return ok_; }
  bool start() {
    const bool up = sh(as_ + bin_ + "/pg_ctl -D " + dir_ + "/data -l " + dir_ + "/pg.log -w -o \"-p " + std::to_string(port_) + " -k " + dir_ +
                       " -c listen_addresses=127.0.0.1 -c fsync=off -c max_connections=100\" start > /dev/null 2>&1") == 0;
    if (!up) ADD_FAILURE() << slurp(dir_ + "/pg.log");
    return up;
  }
  void stop() { sh(as_ + bin_ + "/pg_ctl -D " + dir_ + "/data -m fast -w stop > /dev/null 2>&1"); }
  std::string url(const std::string& db) const { return "postgresql://roomtrace@127.0.0.1:" + std::to_string(port_) + "/" + db; }
  std::string create_db(const std::string& name) const {
    query(url("postgres"), "CREATE DATABASE " + name);
    return url(name);
  }
  static Rows query(const std::string& url, const std::string& sql) {
    PGconn* c = PQconnectdb(url.c_str());
    Rows out;
    if (PQstatus(c) != CONNECTION_OK) {
      ADD_FAILURE() << PQerrorMessage(c);
      PQfinish(c);
      return out;
    }
    PGresult* r = PQexec(c, sql.c_str());
    if (PQresultStatus(r) != PGRES_TUPLES_OK && PQresultStatus(r) != PGRES_COMMAND_OK) ADD_FAILURE() << sql << ": " << PQresultErrorMessage(r);
    for (int i = 0; i < PQntuples(r); ++i) {
      out.emplace_back();
      for (int k = 0; k < PQnfields(r); ++k) out.back().push_back(PQgetvalue(r, i, k));
    }
    PQclear(r);
    PQfinish(c);
    return out;
  }

 private:
  std::string bin_, dir_, as_;
  int port_ = 0;
  bool ok_ = false;
};

#define NEED_POSTGRES(cluster)                                                                                                  \
  if (!(cluster).available()) GTEST_SKIP() << "PostgreSQL server binaries not found under /usr/lib/postgresql/*/bin: install " \
                                               "postgresql-15 (deploy/install-deps.sh does) to run the multi-daemon tests";  \
  ASSERT_TRUE((cluster).ok())

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

// Small generated rooms (a second or two each).
struct Inputs {
  std::string dir;
  std::vector<std::string> ply;
  std::vector<json> origin;
  Inputs(int n, double step, int seed0) {
    char tmpl[] = "/tmp/roomtrace-pg-scenes-XXXXXX";
    dir = mkdtemp(tmpl);
    for (int k = 0; k < n; ++k) {
      const std::string d = dir + "/s" + std::to_string(k);
      EXPECT_EQ(sh(std::string(ROOMTRACE_BIN) + " synth --preset office --seed " + std::to_string(seed0 + k) + " --step " + std::to_string(step) +
                   " --cell 0.1 -o " + d + " > /dev/null 2>&1"),
                0);
      ply.push_back(d + "/scan_000.ply");
      std::ifstream f(d + "/scans.json");
      origin.push_back(json::parse(f)["scans"][0]["origin"]);
    }
  }
  ~Inputs() { fs::remove_all(dir); }
};

// What must not depend on which daemon ran a job, or how often: every artifact's bytes but
// model.ifc's header (a timestamp, the job id) and model.json's stats (timings).
std::map<std::string, std::string> fingerprint(const Daemon& d, const json& status) {
  std::map<std::string, std::string> out;
  for (auto& a : status["links"]["artifacts"]) {
    const std::string name = a["name"];
    const std::string body = d.get(a["href"]).body;
    EXPECT_EQ(sha256(body), a["sha256"]) << name;
    if (name == "model.ifc") continue;
    if (name == "model.json") {
      json m = json::parse(body);
      m.erase("stats");
      out[name] = sha256(m.dump());
    } else {
      out[name] = a["sha256"];
    }
  }
  return out;
}

std::string owner_of(const std::string& url, const std::string& job) {
  auto r = Cluster::query(url, "SELECT COALESCE(lease_owner, ''), status, lease_token FROM jobs WHERE id = '" + job + "'");
  return r.empty() ? "" : r[0][0];
}

}  // namespace

// The store's own contract, two daemons' stores on one database: a stale token writes
// nothing, an expired lease goes back to the queue, a change by one is seen by the other.
TEST(PgStore, LeasesFenceStaleWritersAndNotifyOtherDaemons) {
  Cluster pg;
  NEED_POSTGRES(pg);
  const std::string url = pg.create_db("fence");
  auto a = rs::open_pg_store(url), b = rs::open_pg_store(url);  // the second finds the schema in place
  a->set_cache_ttl_ms(60000);  // only a notification can refresh it
  a->listen([] {});
  rs::Job j;
  j.id = "j_1", j.tenant = "t", j.created = rs::now_iso8601(), j.idempotency_key = "k";
  j.request = {{"subscriber", {{"inProgressUri", "http://fm.example/p"}, {"successUri", "http://fm.example/s"}}}};
  bool created = false;
  a->add_job(j, created);
  EXPECT_TRUE(created);
  rs::Job again = j;
  again.id = "j_2";
  EXPECT_EQ(b->add_job(again, created).id, "j_1");  // the key, across daemons
  EXPECT_FALSE(created);

  auto first = a->claim("A", 1.0);
  ASSERT_TRUE(first);
  EXPECT_EQ(first->lease_token, 1);
  EXPECT_FALSE(b->claim("B", 1.0));  // nothing else waiting
  EXPECT_EQ(a->job_cached("t", "j_1")->status, "running");
  EXPECT_TRUE(a->renew("j_1", 1, 1.0));
  EXPECT_EQ(b->requeue_expired(), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(1300));
  EXPECT_EQ(b->requeue_expired(), 1);
  auto second = b->claim("B", 30);
  ASSERT_TRUE(second);
  EXPECT_EQ(second->lease_token, 2);
  EXPECT_EQ(second->attempts, 2);
  // A, resumed, is fenced off.
  EXPECT_FALSE(a->renew("j_1", 1, 30));
  EXPECT_FALSE(a->progress("j_1", 1, "planes.rht", 40));
  EXPECT_FALSE(a->finish("j_1", 1, "failed", "late", json::array()));
  EXPECT_FALSE(a->requeue("j_1", 1));
  EXPECT_TRUE(b->progress("j_1", 2, "room", 55));
  EXPECT_TRUE(b->finish("j_1", 2, "successful", "", json::array({{{"name", "model.json"}, {"dir", "out-2"}}})));
  EXPECT_FALSE(b->finish("j_1", 2, "failed", "twice", json::array()));
  std::shared_ptr<const rs::Job> seen;
  for (int k = 0; k < 100; ++k) {
    seen = a->job_cached("t", "j_1");
    if (seen->status == "successful") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(seen->status, "successful");
  EXPECT_EQ(seen->artifacts[0]["dir"], "out-2");
  // The outbox: each state change once, in order, written with it; a held one is not
  // handed to another daemon.
  auto due = b->due_callbacks(10, 30);
  ASSERT_EQ(due.size(), 3u);
  EXPECT_EQ(due[0].event, "running");
  EXPECT_EQ(due[1].event, "running");  // the second claim
  EXPECT_EQ(due[2].event, "successful");
  EXPECT_EQ(due[2].uri, "http://fm.example/s");
  EXPECT_TRUE(a->due_callbacks(10, 30).empty());
  b->callback_done(due[2], false, 500, "HTTP 500", 0);
  b->callback_done(due[0], true, 204, "", -1);
  auto retry = a->due_callbacks(10, 30);
  ASSERT_EQ(retry.size(), 1u);
  EXPECT_EQ(retry[0].seq, due[2].seq);
  EXPECT_EQ(retry[0].attempts, 1);
  auto rec = b->job_by_id("j_1")->callbacks;
  ASSERT_EQ(rec.size(), 3u);
  EXPECT_EQ(rec[0]["state"], "delivered");
  EXPECT_EQ(rec[0]["last_status"], 204);
  EXPECT_EQ(rec[2]["state"], "pending");
  EXPECT_EQ(rec[2]["last_error"], "HTTP 500");
  EXPECT_EQ(b->dismiss("t", "j_1"), std::optional<std::string>("successful"));
  EXPECT_EQ(a->dismiss("other", "j_1"), std::nullopt);  // another tenant's job is not there
}

TEST(PgStore, BadStoresStopTheStartWithOneLine) {
  Cluster pg;
  NEED_POSTGRES(pg);
  const std::string url = pg.create_db("newer");
  rs::open_pg_store(url);
  Cluster::query(url, "INSERT INTO roomtrace_schema(version) VALUES (99)");
  char tmpl[] = "/tmp/roomtrace-pg-bad-XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  auto serve = [&](const std::string& store) {
    const int rc = sh("ROOMTRACE_STORE='" + store + "' " + std::string(ROOMTRACE_BIN) + " serve --listen 127.0.0.1:0 --data " + dir + "/d > " + dir + "/out 2>&1");
    std::string out = slurp(dir + "/out");
    EXPECT_NE(WEXITSTATUS(rc), 0) << out;
    EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
    return out;
  };
  EXPECT_NE(serve(url).find("schema version 99, newer than this binary's"), std::string::npos);
  const std::string closed = "postgresql://roomtrace:hunter2@127.0.0.1:" + std::to_string(free_port()) + "/x";
  std::string out = serve(closed);
  EXPECT_NE(out.find("cannot connect"), std::string::npos) << out;
  EXPECT_EQ(out.find("hunter2"), std::string::npos) << out;  // no password in logs
  EXPECT_NE(serve("postgresql://roomtrace@127.0.0.1:99999999/x").find("cannot connect"), std::string::npos);
  EXPECT_NE(serve("mysql://x").find("store = \"mysql://x\""), std::string::npos);
  fs::remove_all(dir);
}

// Three daemons, one database, one data root; jobs submitted round-robin; daemons killed
// (-9) mid-job, each kill either left dead until another daemon has its job (lease
// expiry) and then restarted, or restarted at once (its slot's dead runs go back at
// start). Every job ends successful, its artifacts equal a single-daemon run of its input,
// one published attempt, none left running, the killed runs retried.
namespace {

struct Kill {
  int daemon;       // which of the three
  bool leave_dead;  // until the lease runs out; else restarted at once
};

void three_daemons_one_queue(int njobs, const std::vector<Kill>& kills, bool random_moments) {
  Cluster pg;
  NEED_POSTGRES(pg);
  const std::string url = pg.create_db("queue");
  Inputs in(3, 0.5, 101);
  const double lease = 3;

  // The single-daemon reference (SQLite), one run per input; its shortest run bounds the
  // random moment of a kill after a job started.
  std::vector<std::map<std::string, std::string>> want;
  double shortest = 1e9;
  {
    Daemon ref(json{{"workers", 1}});
    for (std::size_t k = 0; k < in.ply.size(); ++k) {
      const double t0 = now_s();
      json s = ref.wait(ref.job(ref.upload(in.ply[k]), in.origin[k]), {"successful", "failed"});
      shortest = std::min(shortest, now_s() - t0);
      ASSERT_EQ(s["status"], "successful") << s.dump();
      want.push_back(fingerprint(ref, s));
    }
  }

  char tmpl[] = "/tmp/roomtrace-pg-root-XXXXXX";
  const std::string root = mkdtemp(tmpl);
  const RemoveAtEnd remove_root{root};
  const json cfg = {{"workers", 1}, {"store", url}, {"lease_s", lease}};
  std::vector<std::unique_ptr<Daemon>> d;
  for (int k = 0; k < 3; ++k) d.push_back(std::make_unique<Daemon>(cfg, root, "." + std::to_string(k)));
  std::vector<std::string> uploads;
  for (std::size_t k = 0; k < in.ply.size(); ++k) uploads.push_back(d[k % 3]->upload(in.ply[k]));  // used by jobs on any daemon
  std::vector<std::string> ids;
  std::vector<int> input_of;
  for (int k = 0; k < njobs; ++k) {
    const int i = k % static_cast<int>(in.ply.size());
    ids.push_back(d[(k + 1) % 3]->job(uploads[i], in.origin[i]));
    input_of.push_back(i);
  }

  std::mt19937 rng(std::random_device{}());
  std::set<std::string> interrupted;  // each kill takes another job, so each kill is one more retried job
  auto running_of = [&](const std::string& node) {
    std::vector<std::string> out;
    for (auto& r : Cluster::query(url, "SELECT id FROM jobs WHERE status = 'running' AND lease_owner = '" + node + "'"))
      if (!interrupted.count(r[0])) out.push_back(r[0]);
    return out;
  };
  // On a quiet machine the other daemons may drain the queue while the first kill's lease
  // runs out: the next kill needs jobs still to come, so the queue is topped up.
  const std::size_t most = static_cast<std::size_t>(njobs) + 12;
  auto top_up = [&]() {
    if (ids.size() >= most || Cluster::query(url, "SELECT COUNT(*) FROM jobs WHERE status = 'accepted'")[0][0] != "0") return;
    for (int k = 0; k < 3; ++k) {
      const int i = static_cast<int>(ids.size() % in.ply.size());
      ids.push_back(d[(ids.size() + 1) % 3]->job(uploads[i], in.origin[i]));
      input_of.push_back(i);
    }
  };
  for (const Kill& kill : kills) {
    Daemon& v = *d[static_cast<std::size_t>(kill.daemon)];
    const std::string node = v.node();
    // Once a job runs on it: at once, or at a random moment within the shortest run (tried
    // again if the job ended meanwhile).
    bool hit = false;
    for (int tries = 0; tries < 20 && !hit; ++tries) {
      top_up();
      std::vector<std::string> mine;
      for (int t = 0; t < 3000 && mine.empty(); ++t) {
        mine = running_of(node);
        if (mine.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(10));
        if (t % 50 == 49) top_up();  // the others took the last queued jobs
      }
      ASSERT_FALSE(mine.empty()) << "no job ran on daemon " << kill.daemon;
      if (random_moments) {
        std::this_thread::sleep_for(std::chrono::duration<double>(std::uniform_real_distribution<double>(0, 0.6 * shortest)(rng)));
        hit = running_of(node) == mine;
      } else {
        hit = true;
      }
    }
    ASSERT_TRUE(hit);
    v.stop(SIGKILL);
    const double killed = now_s();
    std::vector<std::string> mine = running_of(node);  // what it held when it died (it writes nothing any more)
    ASSERT_EQ(mine.size(), 1u) << "daemon " << kill.daemon << " was killed between two jobs";
    const std::string x = mine[0];
    interrupted.insert(x);
    std::cerr << "daemon " << kill.daemon << " killed (-9) while running " << x << "\n";
    if (kill.leave_dead) {
      double failover = -1;
      while (now_s() - killed < lease + 30) {
        auto st = Cluster::query(url, "SELECT status FROM jobs WHERE id = '" + x + "'");
        if (owner_of(url, x) != node || st[0][0] == "successful") {  // back in the queue, or already taken by another daemon
          failover = now_s() - killed;
          break;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      ASSERT_GE(failover, 0);
      EXPECT_LT(failover, lease + 5) << "the job of the dead daemon was free for others after " << failover << " s";
      std::cerr << "failover after " << failover << " s (lease " << lease << " s)\n";
      v.start();
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
      v.start();
      EXPECT_NE(v.log().find("1 interrupted job(s) requeued"), std::string::npos) << v.log();
    }
  }

  njobs = static_cast<int>(ids.size());
  int retried = 0;
  for (int k = 0; k < njobs; ++k) {
    json s = d[static_cast<std::size_t>(k % 3)]->wait(ids[static_cast<std::size_t>(k)], {"successful", "failed"}, {}, 300);
    ASSERT_EQ(s["status"], "successful") << s.dump();
    EXPECT_EQ(fingerprint(*d[static_cast<std::size_t>((k + 2) % 3)], s), want[static_cast<std::size_t>(input_of[static_cast<std::size_t>(k)])]) << ids[k];
    if (interrupted.count(ids[static_cast<std::size_t>(k)])) EXPECT_GE(s["attempts"].get<int>(), 2) << s.dump();
    retried += s["attempts"].get<int>() > 1;
    // Exactly one published attempt, the one the status names.
    std::vector<std::string> dirs;
    for (auto& e : fs::directory_iterator(root + "/d/jobs/" + ids[static_cast<std::size_t>(k)]))
      if (e.is_directory() && e.path().filename() != "input") dirs.push_back(e.path().filename().string());
    EXPECT_EQ(dirs, std::vector<std::string>{"out-" + std::to_string(s["attempts"].get<int>())}) << ids[k];
  }
  EXPECT_GE(retried, static_cast<int>(interrupted.size()));
  std::cerr << njobs << " jobs successful, " << retried << " retried\n";
  EXPECT_EQ(Cluster::query(url, "SELECT COUNT(*) FROM jobs WHERE status <> 'successful'")[0][0], "0");
  EXPECT_EQ(Cluster::query(url, "SELECT COUNT(*) FROM jobs")[0][0], std::to_string(njobs));
  EXPECT_EQ(d[2]->get("/v1/jobs?limit=100").js()["items"].size(), static_cast<std::size_t>(njobs));  // the list, from any daemon
  d.clear();
  fs::remove_all(root);
}

}  // namespace

// CI: 9 jobs; one daemon killed and left dead, another killed and restarted at once.
TEST(PgServer, ThreeDaemonsOneQueueSurviveKillNine) { three_daemons_one_queue(9, {{0, true}, {1, false}}, false); }

// The full case (opt-in, about 2-4 min on 2 cores: ROOMTRACE_PG_FULL=1 ctest -R
// PgServerFull): 30 jobs, one daemon killed twice at random moments mid-job (first left
// dead past its lease, then restarted at once).
TEST(PgServerFull, ThirtyJobsOneDaemonKilledTwiceAtRandomMoments) {
  const char* full = std::getenv("ROOMTRACE_PG_FULL");
  if (!full || std::string(full) != "1") GTEST_SKIP() << "opt-in: ROOMTRACE_PG_FULL=1";
  three_daemons_one_queue(30, {{0, true}, {0, false}}, true);
}

// A daemon paused (SIGSTOP) past its lease loses the job to the other; resumed, its late
// result is refused and the winner's artifacts stay.
TEST(PgServer, PausedDaemonLosesItsLeaseAndItsLateWritesAreRefused) {
  Cluster pg;
  NEED_POSTGRES(pg);
  const std::string url = pg.create_db("pause");
  Inputs in(1, 0.15, 7);
  char tmpl[] = "/tmp/roomtrace-pg-root-XXXXXX";
  const std::string root = mkdtemp(tmpl);
  const RemoveAtEnd remove_root{root};
  const json cfg = {{"workers", 1}, {"store", url}, {"lease_s", 2}};
  Daemon a(cfg, root, ".a"), b(cfg, root, ".b");
  const std::string jid = a.job(a.upload(in.ply[0]), in.origin[0]);
  std::string owner;
  for (int t = 0; t < 1000 && owner.empty(); ++t) {
    owner = owner_of(url, jid);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_FALSE(owner.empty());
  Daemon& paused = owner == a.node() ? a : b;
  Daemon& other = owner == a.node() ? b : a;
  kill(paused.pid(), SIGSTOP);
  json s = other.wait(jid, {"successful", "failed"}, {}, 120);
  ASSERT_EQ(s["status"], "successful") << s.dump();
  EXPECT_EQ(s["attempts"], 2);
  const auto before = fingerprint(other, s);
  kill(paused.pid(), SIGCONT);
  const std::string job_dir = root + "/d/jobs/" + jid;
  bool refused = false;
  for (int t = 0; t < 600 && !refused; ++t) {
    const std::string l = paused.log();
    refused = l.find("lost its lease") != std::string::npos || l.find("refused the result") != std::string::npos;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(refused) << paused.log();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  json after = paused.get("/v1/jobs/" + jid).js();
  EXPECT_EQ(after["status"], "successful");
  EXPECT_EQ(after["attempts"], 2);
  EXPECT_EQ(fingerprint(paused, after), before);
  std::vector<std::string> dirs;
  for (auto& e : fs::directory_iterator(job_dir))
    if (e.is_directory() && e.path().filename() != "input") dirs.push_back(e.path().filename().string());
  EXPECT_EQ(dirs, std::vector<std::string>{"out-2"});
  EXPECT_EQ(Cluster::query(url, "SELECT lease_token FROM jobs WHERE id = '" + jid + "'")[0][0], "2");
}

// The database goes away: /readyz fails, requests get 503 + Retry-After; when it is back,
// the job accepted before runs to the end and new jobs are taken again.
TEST(PgServer, DatabaseOutageIs503AndNoAcceptedJobIsLost) {
  Cluster pg;
  NEED_POSTGRES(pg);
  const std::string url = pg.create_db("outage");
  Inputs in(1, 0.3, 21);
  Daemon d(json{{"workers", 1}, {"store", url}, {"lease_s", 5}});
  const std::string uid = d.upload(in.ply[0]);
  EXPECT_EQ(d.get("/readyz").status, 200);
  const std::string j1 = d.job(uid, in.origin[0]);
  pg.stop();
  Response r = d.get("/readyz");
  EXPECT_EQ(r.status, 503);
  r = d.post("/v1/jobs", json{{"scans", {{{"upload", uid}, {"origin", in.origin[0]}}}}}.dump(), {{"Content-Type", "application/json"}});
  EXPECT_EQ(r.status, 503) << r.body;
  EXPECT_EQ(r.headers["Retry-After"], "5");
  EXPECT_EQ(r.js()["type"], "/problems/store-unavailable");
  ASSERT_TRUE(pg.start());
  bool ready = false;
  for (int t = 0; t < 200 && !ready; ++t) {
    ready = d.get("/readyz").status == 200;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(ready);
  EXPECT_EQ(d.wait(j1, {"successful", "failed"}, {}, 120)["status"], "successful");
  EXPECT_EQ(d.wait(d.job(uid, in.origin[0]), {"successful", "failed"}, {}, 120)["status"], "successful");
}
