// The router's handlers called directly: no socket, no daemon process (the runner is not
// started, so jobs stay accepted).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "server/router.hpp"

namespace fs = std::filesystem;
namespace rs = roomtrace::server;
using nlohmann::json;

namespace {

struct Fixture {
  fs::path dir;
  rs::App app;
  explicit Fixture(std::vector<rs::Token> tokens = {}) {
    char tmpl[] = "/tmp/roomtrace-router-XXXXXX";
    dir = mkdtemp(tmpl);
    app.cfg.data_dir = dir.string();
    app.cfg.tokens = std::move(tokens);
    app.data = dir;
    app.tmp = dir / "tmp" / "0";
    for (const char* d : {"uploads", "jobs", "tmp/0"}) fs::create_directories(dir / d);
    app.store = rs::open_store("", (dir / "roomtrace.db").string());
    app.runner = std::make_unique<rs::Runner>(*app.store, app.metrics, app.cfg, "/bin/false", "test/0");
  }
  ~Fixture() {
    app.runner.reset();
    app.store.reset();
    fs::remove_all(dir);
  }
  rs::Reply call(const std::string& method, const std::string& target, const std::string& body = "", std::map<std::string, std::string> headers = {}) {
    rs::Request r;
    r.method = method;
    const auto q = target.find('?');
    r.path = target.substr(0, q), r.query = q == std::string::npos ? "" : target.substr(q + 1);
    r.headers = std::move(headers);
    r.body = body;
    if (auto early = rs::check_header(app, r)) return *early;
    return rs::handle(app, r);
  }
  std::string upload(const std::string& bytes, const std::string& tenant = "default") {
    const fs::path f = app.tmp / "body";
    std::ofstream(f) << bytes;
    rs::Reply r = rs::upload_received(app, tenant, f.string(), bytes.size(), "0");
    EXPECT_EQ(r.status, 201);
    return json::parse(r.body)["id"];
  }
};

const std::string kPly = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n";

}  // namespace

TEST(Router, MethodsContentTypesAndUnknownPaths) {
  Fixture f;
  rs::Reply r = f.call("PATCH", "/v1/jobs/j_1/results");
  EXPECT_EQ(r.status, 405);
  EXPECT_EQ(r.header("Allow"), "GET");
  EXPECT_EQ(f.call("GET", "/v1/jobs/j_1/retry").header("Allow"), "POST");
  EXPECT_EQ(f.call("POST", "/v1/uploads", "", {{"content-type", "text/plain"}}).status, 415);
  r = f.call("POST", "/v1/jobs", "{}", {});
  EXPECT_EQ(r.status, 415);
  EXPECT_NE(json::parse(r.body)["detail"].get<std::string>().find("without Content-Type"), std::string::npos) << r.body;
  EXPECT_EQ(f.call("GET", "/v1/elsewhere").status, 404);
  EXPECT_EQ(f.call("GET", "/healthz").status, 200);
  EXPECT_EQ(f.call("GET", "/readyz").status, 200);
}

TEST(Router, JobsByTenantWithPagingAndOptionPaths) {
  Fixture f({{"acme", std::string(64, 'a')}});
  // A token that hashes to none of the configured ones.
  EXPECT_EQ(f.call("GET", "/v1/jobs", "", {{"authorization", "Bearer nope"}}).status, 401);
  f.app.cfg.tokens.clear();  // loopback mode: every request is tenant "default"
  const std::string uid = f.upload(kPly);
  auto post = [&](const json& body, std::map<std::string, std::string> h = {}) {
    h["content-type"] = "application/json";
    return f.call("POST", "/v1/jobs", body.dump(), h);
  };
  std::vector<std::string> ids;
  for (int k = 0; k < 3; ++k) {
    rs::Reply r = post({{"scans", {{{"upload", uid}, {"origin", {0, 0, 1}}}}}});
    ASSERT_EQ(r.status, 201) << r.body;
    EXPECT_EQ(r.route, "/v1/jobs");
    ids.push_back(json::parse(r.body)["id"]);
    EXPECT_EQ(r.header("Location"), "/v1/jobs/" + ids.back());
  }
  rs::Reply page = f.call("GET", "/v1/jobs?limit=2");
  json p = json::parse(page.body);
  ASSERT_EQ(p["items"].size(), 2u);
  EXPECT_EQ(p["items"][0]["id"], ids[2]);  // newest first
  json rest = json::parse(f.call("GET", "/v1/jobs?limit=2&cursor=" + p["next_cursor"].get<std::string>()).body);
  ASSERT_EQ(rest["items"].size(), 1u);
  EXPECT_EQ(rest["items"][0]["id"], ids[0]);
  EXPECT_TRUE(rest["next_cursor"].is_null());
  // The status, then 304 for its ETag.
  rs::Reply st = f.call("GET", "/v1/jobs/" + ids[0]);
  EXPECT_EQ(json::parse(st.body)["status"], "accepted");
  EXPECT_EQ(st.route, "/v1/jobs/{id}");
  EXPECT_EQ(f.call("GET", "/v1/jobs/" + ids[0], "", {{"if-none-match", st.header("ETag")}}).status, 304);
  EXPECT_EQ(f.call("GET", "/v1/jobs/" + ids[0] + "/results").status, 404);
  EXPECT_EQ(json::parse(f.call("DELETE", "/v1/jobs/" + ids[0]).body)["status"], "dismissed");
  // Another tenant's upload and job are not there.
  const std::string other = f.upload(kPly, "acme");
  rs::Reply r = post({{"scans", {{{"upload", other}}}}});
  EXPECT_EQ(r.status, 400);
  EXPECT_NE(r.body.find("scans[0].upload"), std::string::npos);
  // Option errors by the request's path.
  r = post({{"scans", {{{"upload", uid}}}}, {"options", {{"voxel", {{"voxel_size", 0}}}}}});
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(json::parse(r.body)["detail"].get<std::string>().rfind("options.voxel.voxel_size = 0", 0), 0u) << r.body;
  r = post({{"scans", {{{"upload", uid}}}}, {"options", {{"method", "magic"}}}});
  EXPECT_EQ(json::parse(r.body)["detail"].get<std::string>().rfind("options.method = \"magic\"", 0), 0u) << r.body;
  // Idempotency: the same key gives the same job.
  rs::Reply a = post({{"scans", {{{"upload", uid}}}}}, {{"idempotency-key", "k1"}}), b = post({{"scans", {{{"upload", uid}}}}}, {{"idempotency-key", "k1"}});
  EXPECT_EQ(a.status, 201);
  EXPECT_EQ(b.status, 200);
  EXPECT_EQ(json::parse(a.body)["id"], json::parse(b.body)["id"]);
}
