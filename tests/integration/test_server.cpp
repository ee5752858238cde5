// The daemon over loopback: a real `roomtrace serve` process on a free port with a temp
// data folder, driven by a Boost.Beast HTTP client (and raw sockets for the abuse cases).
#include <archive.h>
#include <archive_entry.h>
#include <gtest/gtest.h>
#include <openssl/evp.h>
#include <openssl/hmac.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <utility>  // asio 1.74 uses std::exchange without including it

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <chrono>
#include <filesystem>
#include <functional>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>

#include "pipeline/core/json_schema.hpp"
#include "server/config.hpp"
#include "server/http_server.hpp"

#include "tests/integration/daemon.hpp"

using namespace rt_daemon;  // fs, beast, http, asio, tcp, json, the Daemon and its client

namespace {

// One scan of a generated office (small) and a larger one that takes a while to reconstruct.
struct Scenes {
  std::string dir, small, big, big_e57;  // big_e57: the big scan as E57, which a job spills
  json small_origin, big_origin;
  Scenes() {
    char tmpl[] = "/tmp/roomtrace-server-scenes-XXXXXX";
    dir = mkdtemp(tmpl);
    const std::string bin = ROOMTRACE_BIN;
    EXPECT_EQ(sh(bin + " synth --preset office --seed 6 --step 0.3 --cell 0.1 -o " + dir + "/small > /dev/null 2>&1"), 0);
    EXPECT_EQ(sh(bin + " synth --preset office --seed 7 --step 0.12 --cell 0.1 -o " + dir + "/big > /dev/null 2>&1"), 0);
    small = dir + "/small/scan_000.ply", big = dir + "/big/scan_000.ply", big_e57 = dir + "/big.e57";
    EXPECT_EQ(sh(bin + " convert " + big + " -o " + big_e57 + " > /dev/null 2>&1"), 0);
    std::ifstream a(dir + "/small/scans.json"), b(dir + "/big/scans.json");
    small_origin = json::parse(a)["scans"][0]["origin"], big_origin = json::parse(b)["scans"][0]["origin"];
  }
  ~Scenes() { fs::remove_all(dir); }
};
Scenes& scenes() {
  static Scenes s;
  return s;
}

std::string make_archive(const std::string& path, const std::vector<std::pair<std::string, std::string>>& files, const std::string& symlink = "",
                         bool zip = false) {
  archive* a = archive_write_new();
  zip ? archive_write_set_format_zip(a) : archive_write_set_format_pax_restricted(a);
  archive_write_open_filename(a, path.c_str());
  for (auto& [name, data] : files) {
    archive_entry* e = archive_entry_new();
    archive_entry_set_pathname(e, name.c_str());
    archive_entry_set_size(e, static_cast<la_int64_t>(data.size()));
    archive_entry_set_filetype(e, AE_IFREG);
    archive_entry_set_perm(e, 0644);
    archive_write_header(a, e);
    archive_write_data(a, data.data(), data.size());
    archive_entry_free(e);
  }
  if (!symlink.empty()) {
    archive_entry* e = archive_entry_new();
    archive_entry_set_pathname(e, "link.ply");
    archive_entry_set_filetype(e, AE_IFLNK);
    archive_entry_set_symlink(e, symlink.c_str());
    archive_write_header(a, e);
    archive_entry_free(e);
  }
  archive_write_close(a);
  archive_write_free(a);
  return slurp(path);
}

}  // namespace

TEST(Server, UploadJobPollResultsAndEveryArtifact) {
  Daemon d;
  const std::string data = slurp(scenes().small);
  Response up = d.post("/v1/uploads", data, {{"Content-Type", "application/octet-stream"}, {"Expect", "100-continue"}});
  ASSERT_EQ(up.status, 201) << up.body;
  EXPECT_EQ(up.js()["bytes"], data.size());
  EXPECT_EQ(up.js()["sha256"], sha256(data));
  const std::string uid = up.js()["id"];

  Response jr = d.post("/v1/jobs", json{{"scans", {{{"upload", uid}, {"format", "ply"}, {"origin", scenes().small_origin}}}}}.dump(),
                       {{"Content-Type", "application/json"}});
  ASSERT_EQ(jr.status, 201) << jr.body;
  const std::string id = jr.js()["id"];
  EXPECT_EQ(jr.headers["Location"], "/v1/jobs/" + id);
  EXPECT_EQ(jr.js()["status"], "accepted");
  json j = d.wait(id, {"successful", "failed"});
  ASSERT_EQ(j["status"], "successful") << j.dump();
  EXPECT_EQ(j["progress"]["percent"], 100.0);
  EXPECT_FALSE(j["started"].is_null());
  EXPECT_FALSE(j["finished"].is_null());

  Response res = d.get("/v1/jobs/" + id + "/results");
  ASSERT_EQ(res.status, 200);
  json model = res.js();
  EXPECT_EQ(roomtrace::validate_json(roomtrace::builtin_schema("model"), model), "");
  EXPECT_EQ(model["rooms"][0]["surfaces"].size(), 6u);

  // Every listed artifact: right size, hash, content type; PNGs are PNGs.
  ASSERT_GE(j["links"]["artifacts"].size(), 13u);
  for (auto& a : j["links"]["artifacts"]) {
    Response r = d.get(a["href"]);
    ASSERT_EQ(r.status, 200) << a.dump();
    EXPECT_EQ(r.body.size(), a["bytes"].get<std::size_t>());
    EXPECT_EQ(sha256(r.body), a["sha256"]);
    EXPECT_EQ(r.headers["Content-Type"], a["content_type"]);
    EXPECT_EQ(r.headers["ETag"], "\"" + a["sha256"].get<std::string>() + "\"");
    if (a["name"].get<std::string>().find(".png") != std::string::npos) {
      EXPECT_EQ(r.body.substr(1, 3), "PNG");
    }
  }
  // Range and ETag.
  const std::string href = j["links"]["artifacts"][0]["href"];
  Response part = d.get(href, {{"Range", "bytes=2-11"}});
  EXPECT_EQ(part.status, 206);
  EXPECT_EQ(part.body, res.body.substr(2, 10));
  EXPECT_EQ(part.headers["Content-Range"], "bytes 2-11/" + std::to_string(res.body.size()));
  EXPECT_EQ(d.get(href, {{"Range", "bytes=-5"}}).body, res.body.substr(res.body.size() - 5));
  EXPECT_EQ(d.get(href, {{"Range", "bytes=999999999-"}}).status, 416);
  EXPECT_EQ(d.get(href, {{"If-None-Match", part.headers["ETag"]}}).status, 304);
  // Names outside the artifact list are 404, never a path on disk.
  for (std::string bad : {"../job.json", "..%2Fjob.json", "../../d/roomtrace.db", "%2e%2e/job.json", "/etc/passwd", "surfaces", "work/model.json"}) {
    Response r = d.get("/v1/jobs/" + id + "/artifacts/" + bad);
    EXPECT_EQ(r.status, 404) << bad;
    EXPECT_EQ(r.headers["Content-Type"], "application/problem+json") << bad;
  }
  // Listing, filtering, paging.
  Response list = d.get("/v1/jobs?status=successful&limit=1");
  ASSERT_EQ(list.status, 200);
  EXPECT_EQ(list.js()["items"].size(), 1u);
  EXPECT_EQ(d.get("/v1/jobs?status=nonsense").status, 400);
  EXPECT_EQ(d.get("/v1/jobs?limit=0").status, 400);
  // Service endpoints.
  EXPECT_EQ(d.get("/healthz").status, 200);
  EXPECT_EQ(d.get("/readyz").status, 200);
  Response m = d.get("/metrics");
  EXPECT_NE(m.body.find("roomtrace_jobs{status=\"successful\"} 1"), std::string::npos) << m.body;
  EXPECT_NE(m.body.find("roomtrace_stage_duration_seconds_count{stage=\"planes.rht\"} 1"), std::string::npos);
  EXPECT_NE(m.body.find("roomtrace_http_requests_total"), std::string::npos);
}

TEST(Server, OpenApiDocumentMatchesTheRoutes) {
  Daemon d;
  Response r = d.get("/openapi.json");
  ASSERT_EQ(r.status, 200);
  json doc = r.js();
  EXPECT_EQ(doc["openapi"], "3.1.0");
  std::set<std::pair<std::string, std::string>> documented, served;
  for (auto& [path, ops] : doc["paths"].items())
    for (auto& [verb, op] : ops.items())
      if (verb != "parameters") {
        std::string v = verb;
        for (auto& c : v) c = static_cast<char>(std::toupper(c));
        documented.insert({v, path});
        EXPECT_TRUE(op.contains("responses")) << path;
      }
  for (auto& r2 : roomtrace::server::routes()) served.insert(r2);
  EXPECT_EQ(documented, served);
}

TEST(Server, OpenApiDocumentIsWholeByItself) {
  Daemon d;
  json doc = d.get("/openapi.json").js();
  std::vector<std::string> refs;
  std::function<void(const json&)> walk = [&](const json& j) {
    if (j.is_object())
      for (auto& [k, v] : j.items()) k == "$ref" ? refs.push_back(v) : walk(v);
    else if (j.is_array())
      for (auto& v : j) walk(v);
  };
  walk(doc);
  ASSERT_GT(refs.size(), 5u);
  for (auto& r : refs) {
    ASSERT_EQ(r.rfind("#/", 0), 0u) << r;  // no other host, no other file
    json at = doc;
    std::string rest = r.substr(2);
    for (std::size_t s = 0; !rest.empty(); rest = s == std::string::npos ? "" : rest.substr(s + 1)) {
      s = rest.find('/');
      const std::string key = rest.substr(0, s);
      ASSERT_TRUE(at.contains(key)) << r;
      at = at[key];
    }
  }
  EXPECT_EQ(doc["components"]["schemas"]["Model"]["title"], roomtrace::builtin_schema("model")["title"]);
  // The schemas alone, as files.
  Response m = d.get("/schemas/model.schema.json");
  EXPECT_EQ(m.status, 200);
  EXPECT_EQ(m.headers["Content-Type"], "application/schema+json");
  EXPECT_EQ(m.js(), roomtrace::builtin_schema("model"));
  EXPECT_EQ(d.get("/schemas/nothing.schema.json").status, 404);
}

TEST(Server, DashboardFilesAreEmbeddedWithCachingAndCsp) {
  Daemon d;
  Response page = d.get("/");
  ASSERT_EQ(page.status, 200);
  EXPECT_EQ(page.headers["Content-Type"], "text/html; charset=utf-8");
  EXPECT_NE(page.body.find("/ui/app.js"), std::string::npos);
  const std::string csp = page.headers["Content-Security-Policy"];
  EXPECT_NE(csp.find("default-src 'none'"), std::string::npos) << csp;
  EXPECT_NE(csp.find("script-src 'self'"), std::string::npos) << csp;
  EXPECT_EQ(csp.find("unsafe"), std::string::npos) << csp;
  EXPECT_EQ(page.headers["Cache-Control"], "no-cache");
  const std::string etag = page.headers["ETag"];
  ASSERT_FALSE(etag.empty());
  Response again = d.get("/", {{"If-None-Match", etag}});
  EXPECT_EQ(again.status, 304);
  EXPECT_TRUE(again.body.empty());

  Response js = d.get("/ui/app.js");
  EXPECT_EQ(js.status, 200);
  EXPECT_EQ(js.headers["Content-Type"], "text/javascript; charset=utf-8");
  EXPECT_EQ(d.get("/ui/app.css").headers["Content-Type"], "text/css; charset=utf-8");
  EXPECT_EQ(d.get("/ui/nothing.js").status, 404);

  // three.js: versioned path, cached for good, gzip when asked for, the bare specifier gone.
  Response viewer = d.get("/ui/viewer.js");
  const auto at = viewer.body.find("/ui/vendor/three-");
  ASSERT_NE(at, std::string::npos);
  EXPECT_EQ(viewer.body.find("from 'three'"), std::string::npos);
  const std::string vendor = viewer.body.substr(at, viewer.body.find('/', at + 17) - at);
  Response core = d.get(vendor + "/build/three.core.js");
  ASSERT_EQ(core.status, 200);
  EXPECT_EQ(core.headers["Cache-Control"], "public, max-age=31536000, immutable");
  EXPECT_EQ(core.headers.count("Content-Encoding"), 0u);
  Response gz = d.get(vendor + "/build/three.core.js", {{"Accept-Encoding", "gzip, deflate, br"}});
  EXPECT_EQ(gz.headers["Content-Encoding"], "gzip");
  EXPECT_EQ(gz.headers["Vary"], "Accept-Encoding");
  EXPECT_LT(gz.body.size() * 3, core.body.size());
  EXPECT_EQ(static_cast<unsigned char>(gz.body[0]), 0x1f);
  EXPECT_EQ(d.get(vendor + "/build/three.core.js", {{"Accept-Encoding", "br, gzip;q=0"}}).headers.count("Content-Encoding"), 0u);
  EXPECT_EQ(d.get(vendor + "/build/three.core.js", {{"Accept-Encoding", "deflate, gzip;q=0.5"}}).headers["Content-Encoding"], "gzip");
  Response loader = d.get(vendor + "/examples/jsm/loaders/GLTFLoader.js");
  EXPECT_EQ(loader.status, 200);
  EXPECT_EQ(loader.body.find("from 'three'"), std::string::npos);
  EXPECT_NE(loader.body.find("from '../../../build/three.module.js'"), std::string::npos);
}

TEST(Server, JobStatusPollingWithEtags) {
  Daemon d;
  const std::string id = d.job(d.upload(scenes().small), scenes().small_origin);
  d.wait(id, {"successful", "failed"});
  for (const std::string target : {"/v1/jobs/" + id, std::string("/v1/jobs")}) {
    Response a = d.get(target);
    ASSERT_EQ(a.status, 200);
    const std::string etag = a.headers["ETag"];
    ASSERT_FALSE(etag.empty()) << target;
    Response b = d.get(target, {{"If-None-Match", etag}});
    EXPECT_EQ(b.status, 304) << target;
    EXPECT_TRUE(b.body.empty());
    EXPECT_EQ(b.headers["ETag"], etag);
    EXPECT_EQ(d.get(target, {{"If-None-Match", "\"stale\""}}).status, 200);
  }
  // A change is a new ETag.
  const std::string before = d.get("/v1/jobs").headers["ETag"];
  d.job(d.upload(scenes().small), scenes().small_origin);
  EXPECT_NE(d.get("/v1/jobs").headers["ETag"], before);
}

TEST(Server, RetryRunsAFailedJobAgainAsANewJob) {
  Daemon d;
  const std::string dir = scenes().dir;
  {
    std::ofstream(dir + "/truncated.ply") << "ply\nformat binary_little_endian 1.0\nelement vertex 5000\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
                                          << std::string(100, 'x');
  }
  const std::string bad = d.job(d.upload(dir + "/truncated.ply"), scenes().small_origin);
  json failed = d.wait(bad, {"successful", "failed"});
  ASSERT_EQ(failed["status"], "failed");
  ASSERT_FALSE(failed.value("error", "").empty());
  Response r = d.post("/v1/jobs/" + bad + "/retry", "", {});
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string again = r.js()["id"];
  EXPECT_NE(again, bad);
  EXPECT_EQ(r.headers["Location"], "/v1/jobs/" + again);
  json j = d.wait(again, {"successful", "failed"});
  EXPECT_EQ(j["status"], "failed");
  const std::string err = failed["error"];
  ASSERT_NE(err.find("truncated"), std::string::npos) << err;
  const std::string why = err.substr(err.find("truncated"));
  EXPECT_NE(j.value("error", "").find(why), std::string::npos) << j.dump();  // the same input (the error names the job's folder)
  EXPECT_EQ(d.get("/v1/jobs/" + bad).js()["error"], failed["error"]);  // the old one keeps its record

  const std::string good = d.job(d.upload(scenes().small), scenes().small_origin);
  d.wait(good, {"successful", "failed"});
  EXPECT_EQ(d.post("/v1/jobs/" + good + "/retry", "", {}).status, 409);
  EXPECT_EQ(d.post("/v1/jobs/j_000000000000000000000000/retry", "", {}).status, 404);
}

TEST(Server, BundlesAreUnpackedSafely) {
  Daemon d;
  const std::string dir = scenes().dir;
  json manifest = {{"scans", {{{"file", "scan_000.ply"}, {"origin", scenes().small_origin}}}}};
  std::string tar = make_archive(dir + "/ok.tar", {{"scans.json", manifest.dump()}, {"scan_000.ply", slurp(scenes().small)}});
  Response r = d.post("/v1/jobs", tar, {{"Content-Type", "application/x-tar"}});
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(d.wait(r.js()["id"], {"successful", "failed"})["status"], "successful");

  std::string zip = make_archive(dir + "/ok.zip", {{"scans.json", manifest.dump()}, {"scan_000.ply", slurp(scenes().small)}}, "", true);
  Response z = d.post("/v1/jobs", zip, {{"Content-Type", "application/zip"}});
  ASSERT_EQ(z.status, 201) << z.body;
  EXPECT_EQ(d.wait(z.js()["id"], {"successful", "failed"})["status"], "successful");

  auto refused = [&](const std::string& body, const std::string& expect) {
    Response b = d.post("/v1/jobs", body, {{"Content-Type", "application/x-tar"}});
    EXPECT_EQ(b.status, 400) << b.body;
    EXPECT_NE(b.js().value("detail", "").find(expect), std::string::npos) << b.body;
  };
  refused(make_archive(dir + "/slip.tar", {{"scans.json", manifest.dump()}, {"../../evil.ply", "x"}}), "'../../evil.ply' climbs out");
  refused(make_archive(dir + "/abs.tar", {{"/tmp/evil.ply", "x"}}), "absolute path");
  refused(make_archive(dir + "/link.tar", {{"scans.json", manifest.dump()}}, "/etc/passwd"), "'link.ply' is a link");
  refused(make_archive(dir + "/noman.tar", {{"scan_000.ply", "x"}}), "no scans.json");
  refused("this is not an archive", "not a .tar");
  EXPECT_FALSE(fs::exists("/tmp/evil.ply"));
  EXPECT_FALSE(fs::exists(d.data() + "/evil.ply"));
}

// An E57 upload (no format given: found by its magic) and a bundle holding one.
TEST(Server, E57UploadsAndBundles) {
  Daemon d;
  const std::string dir = scenes().dir, e57 = dir + "/small.e57";
  ASSERT_EQ(sh(std::string(ROOMTRACE_BIN) + " convert --manifest " + dir + "/small/scans.json -o " + e57 + " > /dev/null 2>&1"), 0);
  Response up = d.post("/v1/uploads", slurp(e57), {{"Content-Type", "application/octet-stream"}});
  ASSERT_EQ(up.status, 201) << up.body;
  Response jr = d.post("/v1/jobs", json{{"scans", {{{"upload", up.js()["id"]}}}}}.dump(), {{"Content-Type", "application/json"}});
  ASSERT_EQ(jr.status, 201) << jr.body;
  json j = d.wait(jr.js()["id"], {"successful", "failed"});
  ASSERT_EQ(j["status"], "successful") << j.dump();
  EXPECT_EQ(d.get("/v1/jobs/" + j["id"].get<std::string>() + "/results").js()["rooms"][0]["surfaces"].size(), 6u);

  json manifest = {{"scans", {{{"file", "site.e57"}, {"scan", 0}}}}};
  std::string tar = make_archive(dir + "/e57.tar", {{"scans.json", manifest.dump()}, {"site.e57", slurp(e57)}});
  Response b = d.post("/v1/jobs", tar, {{"Content-Type", "application/x-tar"}});
  ASSERT_EQ(b.status, 201) << b.body;
  EXPECT_EQ(d.wait(b.js()["id"], {"successful", "failed"})["status"], "successful");
  // A scan the file does not hold fails the job with the reader's message.
  json bad = {{"scans", {{{"file", "site.e57"}, {"scan", 3}}}}};
  Response bb = d.post("/v1/jobs", make_archive(dir + "/e57bad.tar", {{"scans.json", bad.dump()}, {"site.e57", slurp(e57)}}),
                       {{"Content-Type", "application/x-tar"}});
  ASSERT_EQ(bb.status, 201) << bb.body;
  json f = d.wait(bb.js()["id"], {"successful", "failed"});
  EXPECT_EQ(f["status"], "failed");
  EXPECT_NE(f.value("error", "").find("no scan '3'"), std::string::npos) << f.dump();
}

TEST(Server, BadRequestsGetClearProblems) {
  Daemon d;
  auto post_json = [&](const json& j) { return d.post("/v1/jobs", j.dump(), {{"Content-Type", "application/json"}}); };
  Response r = d.post("/v1/jobs", "{not json", {{"Content-Type", "application/json"}});
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(r.headers["Content-Type"], "application/problem+json");
  r = post_json({{"scans", json::array()}});
  EXPECT_EQ(r.status, 400);
  EXPECT_NE(r.js()["detail"].get<std::string>().find("scans"), std::string::npos) << r.body;
  r = post_json({{"scans", {{{"upload", "u_000000000000000000000000"}}}}});
  EXPECT_EQ(r.status, 400);
  EXPECT_NE(r.js()["detail"].get<std::string>().find("scans[0].upload"), std::string::npos) << r.body;
  const std::string uid = d.upload(scenes().small);
  r = post_json({{"scans", {{{"upload", uid}}}}, {"options", {{"rht", {{"max_planes", -3}}}}}});
  EXPECT_EQ(r.status, 400);
  EXPECT_NE(r.js()["detail"].get<std::string>().find("max_planes"), std::string::npos) << r.body;
  r = post_json({{"scans", {{{"upload", uid}}}}, {"options", {{"room", {{"no_such_option", 1}}}}}});
  EXPECT_EQ(r.status, 400);
  EXPECT_NE(r.js()["detail"].get<std::string>().find("options.room.no_such_option"), std::string::npos) << r.body;
  // A check's message names the field by the request's path.
  r = post_json({{"scans", {{{"upload", uid}}}}, {"options", {{"voxel", {{"voxel_size", -1}}}}}});
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(r.js()["detail"].get<std::string>().rfind("options.voxel.voxel_size = -1", 0), 0u) << r.body;
  r = post_json({{"scans", {{{"upload", uid}}}}, {"options", {{"occlusion", {{"cell", 0}}}}}});
  EXPECT_EQ(r.status, 400);
  EXPECT_EQ(r.js()["detail"].get<std::string>().rfind("options.occlusion.cell", 0), 0u) << r.body;
  EXPECT_EQ(d.get("/v1/jobs/j_nope").status, 404);
  EXPECT_EQ(d.get("/v1/nothing").status, 404);

  // A malformed PLY: the job fails with the reader's message; the daemon keeps serving.
  const std::string bad = scenes().dir + "/bad.ply";
  std::ofstream(bad) << "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 five 6\n7 8 9\n";
  const std::string bid = d.upload(bad);
  const std::string jid = d.job(bid, json::array({0, 0, 1}), {}, json::object());
  json j = d.wait(jid, {"successful", "failed"});
  EXPECT_EQ(j["status"], "failed");
  EXPECT_NE(j.value("error", "").find("line 9"), std::string::npos) << j.dump();
  EXPECT_EQ(d.get("/v1/jobs/" + jid + "/results").js()["type"], "/problems/result-not-ready");
  EXPECT_EQ(d.get("/healthz").status, 200);
}

TEST(Server, TokensAndTenants) {
  json cfg = {{"tokens", {{{"tenant", "acme"}, {"sha256", sha256("secret-a")}}, {{"tenant", "globex"}, {"sha256", sha256("secret-b")}}}}};
  Daemon d(cfg);
  const std::map<std::string, std::string> a = {{"Authorization", "Bearer secret-a"}}, b = {{"Authorization", "Bearer secret-b"}};
  EXPECT_EQ(d.get("/v1/jobs").status, 401);
  EXPECT_EQ(d.get("/v1/jobs", {{"Authorization", "Bearer wrong"}}).status, 401);
  EXPECT_EQ(d.get("/v1/jobs", {{"Authorization", "Basic c2VjcmV0LWE="}}).status, 401);
  Response up = d.post("/v1/uploads", "x", {{"Content-Type", "application/octet-stream"}});
  EXPECT_EQ(up.status, 401);
  EXPECT_TRUE(fs::is_empty(d.data() + "/d/uploads"));
  EXPECT_EQ(d.get("/healthz").status, 200);  // probes need no token

  const std::string uid = d.upload(scenes().small, a);
  const std::string jid = d.job(uid, scenes().small_origin, a);
  EXPECT_EQ(d.get("/v1/jobs/" + jid, a).status, 200);
  EXPECT_EQ(d.get("/v1/jobs/" + jid, b).status, 404);  // another tenant's job does not exist for them
  EXPECT_EQ(d.request(http::verb::delete_, "/v1/jobs/" + jid, "", b).status, 404);
  EXPECT_EQ(d.get("/v1/jobs", b).js()["items"].size(), 0u);
  Response cross = d.post("/v1/jobs", json{{"scans", {{{"upload", uid}}}}}.dump(), {{"Content-Type", "application/json"}, {"Authorization", "Bearer secret-b"}});
  EXPECT_EQ(cross.status, 400);  // nor their uploads
  EXPECT_EQ(d.wait(jid, {"successful", "failed"}, a)["status"], "successful");
  EXPECT_EQ(d.get("/v1/jobs/" + jid + "/results", b).status, 404);
}

TEST(Server, OversizedUploadsAre413AndLeaveNothing) {
  Daemon d(json{{"max_upload_mb", 1}});
  const std::string big(3 << 20, 'x');
  Response r = d.post("/v1/uploads", big, {{"Content-Type", "application/octet-stream"}, {"Expect", "100-continue"}});
  EXPECT_EQ(r.status, 413);  // answered before the body is sent
  EXPECT_NE(r.js()["detail"].get<std::string>().find("max_upload_mb = 1"), std::string::npos) << r.body;
  r = d.post("/v1/uploads", big, {{"Content-Type", "application/octet-stream"}});
  EXPECT_EQ(r.status, 413);  // a client that sends anyway still reads the answer
  // Chunked, no Content-Length: cut off while streaming.
  asio::io_context ioc;
  tcp::socket s(ioc);
  s.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(d.port())));
  std::string head = "POST /v1/uploads HTTP/1.1\r\nHost: x\r\nContent-Type: application/octet-stream\r\nTransfer-Encoding: chunked\r\n\r\n";
  asio::write(s, asio::buffer(head));
  const std::string chunk = "100000\r\n" + std::string(0x100000, 'y') + "\r\n";
  beast::error_code ec;
  for (int k = 0; k < 3 && !ec; ++k) asio::write(s, asio::buffer(chunk), ec);
  std::string reply(4096, '\0');
  const std::size_t n = s.read_some(asio::buffer(reply), ec);
  EXPECT_NE(reply.substr(0, n).find("413"), std::string::npos) << reply.substr(0, n);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_TRUE(fs::is_empty(d.data() + "/d/uploads"));
  EXPECT_TRUE(fs::is_empty(d.data() + "/d/tmp/0"));  // this daemon's slot
  EXPECT_EQ(d.get("/healthz").status, 200);
}

TEST(Server, SlowClientsAreCutOff) {
  Daemon d(json{{"read_timeout_s", 1}, {"idle_timeout_s", 1}});
  asio::io_context ioc;
  tcp::socket s(ioc);
  s.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(d.port())));
  asio::write(s, asio::buffer(std::string("GET /healthz HTTP/1.1\r\nHost: x\r\n")));  // and never the blank line
  const auto t0 = std::chrono::steady_clock::now();
  char c;
  beast::error_code ec;
  s.read_some(asio::buffer(&c, 1), ec);
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_TRUE(ec == asio::error::eof || ec == asio::error::connection_reset) << ec.message();
  EXPECT_LT(waited, 5.0);
  EXPECT_EQ(d.get("/healthz").status, 200);
}

TEST(Server, CancelARunningJob) {
  Daemon d;
  const std::string uid = d.upload(scenes().big);
  const std::string jid = d.job(uid, scenes().big_origin);
  ASSERT_EQ(d.wait(jid, {"running", "successful", "failed"})["status"], "running");
  // The job process runs below the daemon (job_nice, default 10): /proc/PID/stat field 19.
  // "running" is written at the claim, just before the fork: look for a few seconds.
  int nice = -100;
  for (int tries = 0; tries < 50 && nice == -100; ++tries) {
    std::error_code ec;
    for (const auto& e : fs::directory_iterator("/proc", ec)) {
      const std::string cmd = slurp(e.path().string() + "/cmdline");
      if (cmd.find("run-job") == std::string::npos || cmd.find(jid) == std::string::npos) continue;
      const std::string stat = slurp(e.path().string() + "/stat");
      if (stat.rfind(')') == std::string::npos) continue;
      std::istringstream rest(stat.substr(stat.rfind(')') + 2));  // fields from 3 on
      std::string f;
      for (int k = 3; k <= 19 && rest >> f; ++k)
        if (k == 19) nice = std::stoi(f);
    }
    if (nice == -100) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_EQ(nice, 10);
  Response r = d.request(http::verb::delete_, "/v1/jobs/" + jid);
  ASSERT_EQ(r.status, 200);
  EXPECT_EQ(r.js()["status"], "dismissed");
  std::this_thread::sleep_for(std::chrono::seconds(2));
  EXPECT_EQ(d.get("/v1/jobs/" + jid).js()["status"], "dismissed");
  EXPECT_EQ(d.get("/v1/jobs/" + jid + "/results").status, 404);
  // The worker is free again: the next job runs.
  const std::string j2 = d.job(d.upload(scenes().small), scenes().small_origin);
  EXPECT_EQ(d.wait(j2, {"successful", "failed"})["status"], "successful");
}

TEST(Server, TimeoutAndMemoryGuardFailTheJobNotTheDaemon) {
  Daemon d(json{{"job_timeout_s", 1}});
  const std::string uid = d.upload(scenes().big);
  json j = d.wait(d.job(uid, scenes().big_origin), {"successful", "failed"});
  EXPECT_EQ(j["status"], "failed");
  EXPECT_NE(j.value("error", "").find("timed out after 1 s"), std::string::npos) << j.dump();
  d.stop(SIGTERM);

  // Past the limit's resident memory the job is killed: the guard behind the estimate, seen
  // with a job process that takes 300 MiB whatever its estimate (the small office's, 80 MiB, fits).
  const std::string hog = d.data() + "/hog.sh";
  std::ofstream(hog) << "#!/bin/sh\nexec perl -e '$x = \"x\" x (300 * 1048576); sleep 60'\n";
  fs::permissions(hog, fs::perms::owner_all);
  Daemon m(json{{"job_memory_mb", 200}, {"binary", hog}});
  j = m.wait(m.job(m.upload(scenes().small), scenes().small_origin), {"successful", "failed"});
  EXPECT_EQ(j["status"], "failed");
  EXPECT_NE(j.value("error", "").find("memory limit of 200 MiB"), std::string::npos) << j.dump();
  m.stop(SIGTERM);

  // The limit is also the job's budget: a job estimated past it from its headers (the big
  // office, 2.5 M points in one scan: about 128 MiB) is refused by the daemon before a job
  // process starts (so in every build: under AddressSanitizer the process alone passes 100 MiB),
  // with the size, the limit and the config key.
  Daemon b(json{{"job_memory_mb", 100}});
  j = b.wait(b.job(b.upload(scenes().big), scenes().big_origin), {"successful", "failed"});
  EXPECT_EQ(j["status"], "failed");
  const std::string err = j.value("error", "");
  EXPECT_NE(err.find("points), more than the memory budget of 100 MiB (server config job_memory_mb)"), std::string::npos) << j.dump();
  EXPECT_NE(err.find("needs about "), std::string::npos) << j.dump();
  EXPECT_EQ(b.get("/healthz").status, 200);
}

namespace {
std::vector<pid_t> job_processes(pid_t daemon) {  // forked by the daemon's worker threads
  std::vector<pid_t> out;
  for (auto& t : fs::directory_iterator("/proc/" + std::to_string(daemon) + "/task")) {
    std::ifstream f(t.path() / "children");
    for (pid_t p; f >> p;) out.push_back(p);
  }
  return out;
}
std::vector<std::string> spill_files(const std::string& dir) {
  std::vector<std::string> out;
  for (auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().filename() == "points.spill.tmp") out.push_back(e.path().string());
  return out;
}
bool wait_for_file(const std::string& dir, int seconds) {
  for (int i = 0; i < seconds * 50; ++i) {
    if (!spill_files(dir).empty()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}
}  // namespace

// A job's spilled points (E57 and text uploads: 12 bytes a point, OUT/points.spill.tmp) are removed by the job
// when it ends; a job process killed with -9 cannot, so the daemon does: when such a run
// ends, and at its start for runs its dead predecessor left.
TEST(Server, NoSpillFileRemainsAfterAJobOrTheDaemonIsKilledWithNine) {
  auto d = std::make_unique<Daemon>(json{{"workers", 1}});
  const std::string jobs = d->data() + "/d/jobs";
  const std::string uid = d->upload(scenes().big_e57);  // E57 spills; a PLY upload is replayed
  const std::string j1 = d->job(uid, scenes().big_origin);
  ASSERT_TRUE(wait_for_file(jobs + "/" + j1, 120)) << "the job never spilled its points";
  for (pid_t p : job_processes(d->pid())) ::kill(p, SIGKILL);
  json j = d->wait(j1, {"successful", "failed"});
  EXPECT_EQ(j["status"], "failed");
  EXPECT_NE(j.value("error", "").find("signal 9"), std::string::npos) << j.dump();
  EXPECT_EQ(spill_files(jobs), std::vector<std::string>{});

  // The daemon killed with -9 mid-job (its job process dies with it): the next start removes
  // the spill file, and the job, requeued, succeeds without leaving one.
  const std::string j2 = d->job(uid, scenes().big_origin);
  ASSERT_TRUE(wait_for_file(jobs + "/" + j2, 120)) << "the job never spilled its points";
  d->stop(SIGKILL);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // PDEATHSIG
  ASSERT_EQ(spill_files(jobs).size(), 1u);
  d->start();
  EXPECT_NE(d->log().find("1 spill file(s) of interrupted runs removed"), std::string::npos) << d->log();
  j = d->wait(j2, {"successful", "failed"});
  EXPECT_EQ(j["status"], "successful") << j.dump();
  EXPECT_EQ(spill_files(jobs), std::vector<std::string>{});
  EXPECT_EQ(d->get("/v1/jobs/" + j2 + "/results").js()["stats"]["points_source"], "spilled");

  // A binary PLY upload is read again from the job's input at each pass: nothing spilled.
  const std::string j3 = d->job(d->upload(scenes().big), scenes().big_origin);
  EXPECT_EQ(d->wait(j3, {"successful", "failed"})["status"], "successful");
  EXPECT_EQ(d->get("/v1/jobs/" + j3 + "/results").js()["stats"]["points_source"], "replayed");
}

// The stages between a job's grid and surfaces estimates are in no estimate: a job there
// whose resident memory would take the daemon's total past job_memory_mb is paused, not
// killed, until the other job is done. The job processes are stand-ins that speak run-job's
// protocol: estimates of 100 MiB each, then 200 MiB taken between the grid and the surfaces.
TEST(Server, AJobGrowingPastItsEstimateBesideAnotherIsPausedThenSucceeds) {
  char tmpl[] = "/tmp/roomtrace-grow-XXXXXX";
  const std::string dir = mkdtemp(tmpl), job = dir + "/job.sh";
  // Each job grows by 200 MiB before its last estimate. The first then waits (up to 30 s) until
  // the second is stopped, so that the second grows beside it however slow the machine is (a
  // fixed 3 s failed once while a fuzz build held both cores); the second's pid is in a file.
  std::ofstream(dir + "/job.pl") << "$| = 1; my $first = mkdir('" << dir << "/first');\n"
                                 << "if (!$first) { open(my $f, '>', '" << dir << "/second.pid'); print $f $$; close $f; }\n"
                                 << "print \"memory 100 inputs\\n\"; <STDIN>; print \"memory 100 grid\\n\"; <STDIN>;\n"
                                 << "my @a; for (1..20) { push @a, 'x' x (10 * 1048576); select(undef, undef, undef, 0.05); }\n"
                                 << "print \"memory 100 surfaces\\n\"; <STDIN>;\n"
                                 << "for (1..300) { last unless $first; if (open(my $p, '<', '" << dir << "/second.pid')) { my $pid = <$p>;\n"
                                 << "  if ($pid && open(my $s, '<', \"/proc/$pid/stat\")) { my $st = <$s>; last if $st =~ /^\\d+ \\(.*\\) T/; } }\n"
                                 << "  select(undef, undef, undef, 0.1); }\n"
                                 << "print \"artifacts []\\n\";\n";
  std::ofstream(job) << "#!/bin/sh\nexec perl " << dir << "/job.pl\n";
  fs::permissions(job, fs::perms::owner_all);
  Daemon d(json{{"workers", 2}, {"job_memory_mb", 350}, {"binary", job}});
  const std::string uid = d.upload(scenes().small);
  const std::string a = d.job(uid, scenes().small_origin), b = d.job(uid, scenes().small_origin);
  const json ja = d.wait(a, {"successful", "failed"}), jb = d.wait(b, {"successful", "failed"});
  EXPECT_EQ(ja["status"], "successful") << ja.dump();
  EXPECT_EQ(jb["status"], "successful") << jb.dump();
  const std::string log = d.log();
  EXPECT_NE(log.find("job " + b + " paused at "), std::string::npos) << log;
  EXPECT_EQ(log.find("job " + a + " paused at "), std::string::npos) << log;  // alone when it grew
  EXPECT_GE(jb["finished"].get<std::string>(), ja["finished"].get<std::string>());
  fs::remove_all(dir);
}

// The big office's estimates are 128 MiB from its header, 223 with the grid, 227 with the
// surfaces (its peak resident memory 156 MiB): at 300 one fits, two (227 + 128) do not.
constexpr int kTwoOfficesDoNotFitMiB = 300;

// job_memory_mb is what the daemon's jobs may use together. Two big offices, each fitting
// alone, do not fit side by side: the second waits in the queue (not refused, not killed)
// until the first is done, then succeeds.
TEST(Server, AJobThatDoesNotFitBesideTheRunningOneWaitsInTheQueueThenSucceeds) {
#ifdef __SANITIZE_ADDRESS__
  GTEST_SKIP() << "AddressSanitizer's shadow memory (about 200 MiB a process) is not in the estimates: the resident-memory guard would stop the jobs";
#endif
  Daemon d(json{{"workers", 2}, {"job_memory_mb", kTwoOfficesDoNotFitMiB}});
  const std::string uid = d.upload(scenes().big);
  const std::string a = d.job(uid, scenes().big_origin), b = d.job(uid, scenes().big_origin);
  bool b_waited = false;  // b accepted while a runs
  json ja, jb;
  for (int i = 0; i < 600 * 20; ++i) {
    ja = d.get("/v1/jobs/" + a).js(), jb = d.get("/v1/jobs/" + b).js();
    b_waited = b_waited || (ja["status"] == "running" && jb["status"] == "accepted");
    if ((jb["status"] == "successful" || jb["status"] == "failed") && (ja["status"] == "successful" || ja["status"] == "failed")) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(ja["status"], "successful") << ja.dump();
  EXPECT_EQ(jb["status"], "successful") << jb.dump();
  EXPECT_TRUE(b_waited);
  EXPECT_GE(jb["started"].get<std::string>(), ja["finished"].get<std::string>());
  EXPECT_EQ(jb["attempts"], 1);
  EXPECT_NE(d.log().find("job " + b + " (about "), std::string::npos) << d.log();
}

// What a client polling a job sees: the percent only grows, ends at 100, and moves while a
// stage runs, not only from one stage to the next.
// At the default 250 ms between updates a stage of the big office shorter than half a second
// shows one percent on a fast machine (CI: one stage of nine moved); at 20 ms each stage
// longer than a few polls shows two.
TEST(Server, ProgressPercentOnlyGrowsAndMovesWithinStages) {
  Daemon d(json{{"progress_interval_ms", 20}});
  const std::string jid = d.job(d.upload(scenes().big), scenes().big_origin);
  std::vector<std::pair<std::string, double>> seen;
  json j;
  for (int i = 0; i < 600 * 50; ++i) {
    j = d.get("/v1/jobs/" + jid).js();
    const json p = j.value("progress", json::object());
    if (p.value("stage", json()).is_string()) seen.emplace_back(p["stage"].get<std::string>(), p.value("percent", 0.0));
    if (j["status"] == "successful" || j["status"] == "failed") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_EQ(j["status"], "successful") << j.dump();
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back().second, 100.0);
  std::set<double> inside;
  std::map<std::string, std::set<double>> per_stage;
  for (std::size_t k = 0; k < seen.size(); ++k) {
    if (k > 0) EXPECT_GE(seen[k].second, seen[k - 1].second) << seen[k - 1].first << " -> " << seen[k].first;
    if (seen[k].second > 0 && seen[k].second < 100) inside.insert(seen[k].second);
    per_stage[seen[k].first].insert(seen[k].second);
  }
  EXPECT_GE(inside.size(), 5u);
  std::size_t moving = 0;  // stages seen at two or more percents
  for (auto& [stage, v] : per_stage) moving += v.size() >= 2;
  EXPECT_GE(moving, 2u);
}

TEST(Server, QueueFullIs503WithRetryAfter) {
  Daemon d(json{{"max_queue", 1}, {"workers", 1}});
  const std::string uid = d.upload(scenes().big);
  const std::string j1 = d.job(uid, scenes().big_origin);
  d.wait(j1, {"running", "successful", "failed"});
  d.job(uid, scenes().big_origin);  // waits in the queue
  Response r = d.post("/v1/jobs", json{{"scans", {{{"upload", uid}}}}}.dump(), {{"Content-Type", "application/json"}});
  EXPECT_EQ(r.status, 503) << r.body;
  EXPECT_EQ(r.headers["Retry-After"], "30");
}

TEST(Server, IdempotencyKeyGivesTheSameJob) {
  Daemon d;
  const std::string uid = d.upload(scenes().small);
  const std::map<std::string, std::string> h = {{"Idempotency-Key", "order-17"}, {"Content-Type", "application/json"}};
  const std::string body = json{{"scans", {{{"upload", uid}, {"origin", scenes().small_origin}}}}}.dump();
  Response a = d.post("/v1/jobs", body, h), b = d.post("/v1/jobs", body, h);
  EXPECT_EQ(a.status, 201);
  EXPECT_EQ(b.status, 200);
  EXPECT_EQ(a.js()["id"], b.js()["id"]);
  EXPECT_EQ(d.get("/v1/jobs").js()["items"].size(), 1u);
}

TEST(Server, KillNineMidJobThenRestartFinishesIt) {
  auto d = std::make_unique<Daemon>();
  const std::string data = d->data();
  const std::string uid = d->upload(scenes().big);
  const std::string jid = d->job(uid, scenes().big_origin);
  ASSERT_EQ(d->wait(jid, {"running", "successful", "failed"})["status"], "running");
  d->stop(SIGKILL);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the orphaned child dies with it (PDEATHSIG)
  d->start();
  EXPECT_NE(d->log().find("1 interrupted job(s) requeued"), std::string::npos) << d->log();
  json j = d->wait(jid, {"successful", "failed"});
  ASSERT_EQ(j["status"], "successful") << j.dump();
  EXPECT_EQ(j["attempts"], 2);
  Response res = d->get("/v1/jobs/" + jid + "/results");
  EXPECT_EQ(roomtrace::validate_json(roomtrace::builtin_schema("model"), res.js()), "");
  for (auto& a : j["links"]["artifacts"]) EXPECT_EQ(sha256(d->get(a["href"]).body), a["sha256"]);
  // One published attempt (the second claim's), no attempt folder left behind.
  std::vector<std::string> left;
  for (auto& e : fs::directory_iterator(data + "/d/jobs/" + jid))
    if (e.is_directory() && e.path().filename() != "input") left.push_back(e.path().filename().string());
  EXPECT_EQ(left, std::vector<std::string>{"out-2"});
}

// The multi-daemon bug: two daemons on one data folder, one killed and restarted; the
// restarted one must put back only its own (dead) run, never the live daemon's.
TEST(Server, TwoDaemonsOnOneFolderRestartRequeuesOnlyTheDeadOnesJob) {
  char tmpl[] = "/tmp/roomtrace-server-two-XXXXXX";
  const std::string data = mkdtemp(tmpl);
  {
    const json cfg = {{"workers", 1}, {"lease_s", 30}};
    auto a = std::make_unique<Daemon>(cfg, data, ".a");
    auto b = std::make_unique<Daemon>(cfg, data, ".b");
    ASSERT_NE(a->node(), b->node());
    const std::string uid = a->upload(scenes().big);
    const std::string j1 = a->job(uid, scenes().big_origin), j2 = b->job(uid, scenes().big_origin);
    ASSERT_EQ(a->wait(j1, {"running", "successful", "failed"})["status"], "running");
    ASSERT_EQ(a->wait(j2, {"running", "successful", "failed"})["status"], "running");  // each daemon runs one
    b->stop(SIGKILL);
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    b->start();
    EXPECT_NE(b->log().find("1 interrupted job(s) requeued"), std::string::npos) << b->log();
    std::multiset<int> attempts;
    for (const auto& id : {j1, j2}) {
      json j = b->wait(id, {"successful", "failed"});
      EXPECT_EQ(j["status"], "successful") << j.dump();
      attempts.insert(j["attempts"].get<int>());
    }
    EXPECT_EQ(attempts, (std::multiset<int>{1, 2}));  // the live daemon's job ran once
  }
  fs::remove_all(data);
}

TEST(Server, WrongMethodIs405WithAllowAndWrongContentTypeIs415) {
  Daemon d;
  Response r = d.request(http::verb::put, "/v1/jobs");
  EXPECT_EQ(r.status, 405);
  EXPECT_EQ(r.headers["Allow"], "GET, POST");
  r = d.request(http::verb::post, "/v1/jobs/j_x", "{}", {{"Content-Type", "application/json"}});
  EXPECT_EQ(r.status, 405);
  EXPECT_EQ(r.headers["Allow"], "GET, DELETE");
  r = d.request(http::verb::delete_, "/healthz");
  EXPECT_EQ(r.status, 405);
  EXPECT_EQ(r.headers["Allow"], "GET");
  EXPECT_EQ(d.request(http::verb::put, "/v1/nothing").status, 404);
  r = d.post("/v1/jobs", R"({"scans": []})", {{"Content-Type", "text/plain"}});
  EXPECT_EQ(r.status, 415) << r.body;
  EXPECT_EQ(r.headers["Content-Type"], "application/problem+json");
  EXPECT_NE(r.js()["detail"].get<std::string>().find("'text/plain'"), std::string::npos) << r.body;
  EXPECT_EQ(d.post("/v1/uploads", "x", {{"Content-Type", "application/json"}}).status, 415);
  EXPECT_EQ(d.post("/v1/jobs", "{}", {{"Content-Type", "application/json; charset=utf-8"}}).status, 400);  // JSON, read as such
  EXPECT_EQ(d.get("/v1/jobs").js()["items"].size(), 0u);
}

TEST(Server, SigtermRequeuesTheRunningJobAndExitsZero) {
  auto d = std::make_unique<Daemon>();
  const std::string uid = d->upload(scenes().big);
  const std::string jid = d->job(uid, scenes().big_origin);
  ASSERT_EQ(d->wait(jid, {"running", "successful", "failed"})["status"], "running");
  EXPECT_EQ(d->stop(SIGTERM), 0);
  d->start();
  EXPECT_EQ(d->wait(jid, {"successful", "failed"})["status"], "successful");
  EXPECT_EQ(d->stop(SIGTERM), 0);
}

TEST(Server, ConfigIsCheckedAtStart) {
  const std::string bin = ROOMTRACE_BIN;
  char tmpl[] = "/tmp/roomtrace-server-cfg-XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  auto run = [&](const std::string& args) {
    const std::string out = dir + "/out.txt";
    const int rc = std::system((bin + " serve " + args + " > " + out + " 2>&1").c_str());
    return std::make_pair(WEXITSTATUS(rc), slurp(out));
  };
  auto [rc, out] = run("--listen 0.0.0.0:0 --data " + dir + "/d");
  EXPECT_NE(rc, 0);
  EXPECT_NE(out.find("loopback only"), std::string::npos) << out;
  std::ofstream(dir + "/bad.json") << R"({"max_queue": 0})";
  std::tie(rc, out) = run("--config " + dir + "/bad.json --data " + dir + "/d");
  EXPECT_NE(rc, 0);
  EXPECT_NE(out.find("max_queue = 0"), std::string::npos) << out;
  std::ofstream(dir + "/unknown.json") << R"({"max_qeue": 3})";
  std::tie(rc, out) = run("--config " + dir + "/unknown.json --data " + dir + "/d");
  EXPECT_NE(out.find("max_qeue: unknown option"), std::string::npos) << out;
  fs::remove_all(dir);
}

TEST(ServerConfig, ExampleConfigLoadsAndEnvironmentOverrides) {
  const std::string example = std::string(ROOMTRACE_TEST_DATA) + "/../../deploy/roomtrace.example.json";
  roomtrace::server::ServerConfig c = roomtrace::server::load_config(example);
  EXPECT_NO_THROW(c.check());
  EXPECT_EQ(c.listen, "127.0.0.1:8080");
  setenv("ROOMTRACE_MAX_QUEUE", "7", 1);
  setenv("ROOMTRACE_LISTEN", "127.0.0.1:9999", 1);
  setenv("ROOMTRACE_JOB_THREADS", "1", 1);
  c = roomtrace::server::load_config(example);
  EXPECT_EQ(c.max_queue, 7);
  EXPECT_EQ(c.port(), 9999);
  EXPECT_EQ(c.job_threads, 1);
  unsetenv("ROOMTRACE_JOB_THREADS");
  EXPECT_EQ(c.job_nice, 10);
  c.job_nice = 20;
  EXPECT_THROW(c.check(), std::exception);
  c.job_nice = 10;
  EXPECT_EQ(c.progress_interval_ms, 250);
  c.progress_interval_ms = 0;
  EXPECT_THROW(c.check(), std::exception);
  c.progress_interval_ms = 250;
  setenv("ROOMTRACE_MAX_QUEUE", "many", 1);
  EXPECT_THROW(roomtrace::server::load_config(example), std::exception);
  unsetenv("ROOMTRACE_MAX_QUEUE");
  unsetenv("ROOMTRACE_LISTEN");
  c.tokens.push_back({"acme", "not-a-hash"});
  try {
    c.check();
    FAIL();
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("tokens[0].sha256"), std::string::npos) << e.what();
  }
}

namespace {

// A loopback HTTP receiver of callbacks: records every request; /flaky answers 500 twice.
class Receiver {
 public:
  struct Got {
    std::string target, body;
    std::map<std::string, std::string> headers;
  };
  explicit Receiver(unsigned short port = 0) : acc_(ioc_) {
    const tcp::endpoint ep(asio::ip::make_address("127.0.0.1"), port);
    acc_.open(ep.protocol());
    acc_.set_option(asio::socket_base::reuse_address(true));
    acc_.bind(ep);
    acc_.listen();
    port_ = acc_.local_endpoint().port();
    th_ = std::thread([this] { loop(); });
  }
  ~Receiver() {
    stop_ = true;
    beast::error_code ec;
    asio::io_context c;
    tcp::socket s(c);
    s.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port_), ec);  // wakes accept()
    th_.join();
  }
  unsigned short port() const { return port_; }
  std::string url(const std::string& path) const { return "http://127.0.0.1:" + std::to_string(port_) + path; }
  std::vector<Got> got() {
    std::lock_guard<std::mutex> l(m_);
    return got_;
  }

 private:
  void loop() {
    while (!stop_) {
      tcp::socket s(ioc_);
      beast::error_code ec;
      acc_.accept(s, ec);
      if (stop_ || ec) continue;
      beast::flat_buffer b;
      http::request<http::string_body> req;
      http::read(s, b, req, ec);
      if (ec) continue;
      Got g{std::string(req.target()), req.body(), {}};
      for (auto& f : req) g.headers[std::string(f.name_string())] = std::string(f.value());
      int status = 200;
      {
        std::lock_guard<std::mutex> l(m_);
        if (g.target == "/flaky" && flaky_++ < 2) status = 500;
        got_.push_back(g);
      }
      http::response<http::string_body> res(static_cast<http::status>(status), 11);
      res.body() = "ok";
      res.prepare_payload();
      http::write(s, res, ec);
    }
  }
  asio::io_context ioc_;
  tcp::acceptor acc_;
  unsigned short port_ = 0;
  std::thread th_;
  std::atomic<bool> stop_{false};
  std::mutex m_;
  std::vector<Got> got_;
  int flaky_ = 0;
};

std::string hmac_hex(const std::string& key, const std::string& data) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  HMAC(EVP_sha256(), key.data(), static_cast<int>(key.size()), reinterpret_cast<const unsigned char*>(data.data()), data.size(), md, &n);
  std::string out;
  static const char* hex = "0123456789abcdef";
  for (unsigned i = 0; i < n; ++i) out += hex[md[i] >> 4], out += hex[md[i] & 15];
  return out;
}

// Every notification of a job, signed; waits until `n` arrived at `path`.
std::vector<Receiver::Got> wait_for(Receiver& r, const std::string& path, std::size_t n, int seconds = 60) {
  std::vector<Receiver::Got> at;
  for (int t = 0; t <= seconds * 20; ++t) {  // at least one look
    at.clear();
    for (auto& g : r.got())
      if (g.target == path) at.push_back(g);
    if (at.size() >= n) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return at;
}

void expect_signed(const Receiver::Got& g, const std::string& secret) {
  const std::string ts = g.headers.count("X-Roomtrace-Timestamp") ? g.headers.at("X-Roomtrace-Timestamp") : "";
  ASSERT_FALSE(ts.empty());
  const long long now = std::chrono::duration_cast<std::chrono::seconds>(std::chrono::system_clock::now().time_since_epoch()).count();
  EXPECT_LT(std::llabs(now - std::stoll(ts)), 120);
  EXPECT_EQ(g.headers.at("X-Roomtrace-Signature"), "sha256=" + hmac_hex(secret, ts + "." + g.body));
  EXPECT_NE(g.headers.at("X-Roomtrace-Signature"), "sha256=" + hmac_hex("wrong", ts + "." + g.body));
}

}  // namespace

TEST(Server, CallbacksAreSignedRetriedAndRefusedForLoopbackUnlessAllowed) {
  const std::string secret = "s3cret";
  {
    Daemon strict(json{{"callback_secret", secret}});
    const std::string uid = strict.upload(scenes().small);
    Response r = strict.post("/v1/jobs", json{{"scans", {{{"upload", uid}}}}, {"subscriber", {{"successUri", "http://127.0.0.1:9/x"}}}}.dump(),
                             {{"Content-Type", "application/json"}});
    EXPECT_EQ(r.status, 400);
    EXPECT_NE(r.js()["detail"].get<std::string>().find("subscriber.successUri"), std::string::npos) << r.body;
    EXPECT_NE(r.js()["detail"].get<std::string>().find("loopback"), std::string::npos) << r.body;
    r = strict.post("/v1/jobs", json{{"scans", {{{"upload", uid}}}}, {"subscriber", {{"failedUri", "ftp://example.org/x"}}}}.dump(),
                    {{"Content-Type", "application/json"}});
    EXPECT_NE(r.js()["detail"].get<std::string>().find("only http and https"), std::string::npos) << r.body;
    r = strict.post("/v1/jobs", json{{"scans", {{{"upload", uid}}}}, {"subscriber", {{"failedUri", "http://169.254.169.254/latest"}}}}.dump(),
                    {{"Content-Type", "application/json"}});
    EXPECT_EQ(r.status, 400) << r.body;
  }
  Receiver rx;
  const json cfg = {{"callback_secret", secret}, {"callbacks_allow_private", true}, {"callback_backoff_s", 0.2}, {"workers", 1}};
  Daemon d(cfg);
  const std::string uid = d.upload(scenes().small);
  const json sub = {{"inProgressUri", rx.url("/progress")}, {"successUri", rx.url("/flaky")}, {"failedUri", rx.url("/failed")}};
  Response r = d.post("/v1/jobs", json{{"scans", {{{"upload", uid}, {"origin", scenes().small_origin}}}}, {"subscriber", sub}}.dump(),
                      {{"Content-Type", "application/json"}});
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string jid = r.js()["id"];
  EXPECT_EQ(d.wait(jid, {"successful", "failed"})["status"], "successful");
  auto flaky = wait_for(rx, "/flaky", 3);
  ASSERT_EQ(flaky.size(), 3u);  // 500, 500, then 200
  for (auto& g : flaky) {
    expect_signed(g, secret);
    EXPECT_EQ(json::parse(g.body)["status"], "successful");
    EXPECT_EQ(json::parse(g.body)["id"], jid);
    EXPECT_EQ(g.headers.at("X-Roomtrace-Delivery"), flaky[0].headers.at("X-Roomtrace-Delivery"));  // one notification, retried
  }
  auto progress = wait_for(rx, "/progress", 1);
  ASSERT_EQ(progress.size(), 1u);
  expect_signed(progress[0], secret);
  EXPECT_EQ(json::parse(progress[0].body)["status"], "running");
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_EQ(wait_for(rx, "/flaky", 4, 0).size(), 3u);  // nothing after the 200
  EXPECT_EQ(wait_for(rx, "/failed", 1, 0).size(), 0u);
  json st = d.get("/v1/jobs/" + jid).js();
  ASSERT_EQ(st["callbacks"].size(), 2u) << st.dump();
  EXPECT_EQ(st["callbacks"][1]["event"], "successful");
  EXPECT_EQ(st["callbacks"][1]["state"], "delivered");
  EXPECT_EQ(st["callbacks"][1]["attempts"], 3);
  EXPECT_EQ(st["callbacks"][1]["last_status"], 200);
}

// The state change is committed with its notification: a daemon that dies before the POST
// got through leaves it in the outbox, and the next start delivers it, once.
TEST(Server, CallbackSurvivesACrashBeforeDelivery) {
  const std::string secret = "k";
  unsigned short port;
  {
    Receiver probe;
    port = probe.port();
  }  // closed: deliveries fail for now
  const json cfg = {{"callback_secret", secret}, {"callbacks_allow_private", true}, {"callback_backoff_s", 0.5}};
  auto d = std::make_unique<Daemon>(cfg);
  const std::string uid = d->upload(scenes().small);
  const json sub = {{"successUri", "http://127.0.0.1:" + std::to_string(port) + "/done"}};
  Response r = d->post("/v1/jobs", json{{"scans", {{{"upload", uid}, {"origin", scenes().small_origin}}}}, {"subscriber", sub}}.dump(),
                       {{"Content-Type", "application/json"}});
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string jid = r.js()["id"];
  json st = d->wait(jid, {"successful", "failed"});
  ASSERT_EQ(st["status"], "successful");
  for (int t = 0; t < 100 && d->get("/v1/jobs/" + jid).js()["callbacks"][0]["attempts"] < 1; ++t) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  st = d->get("/v1/jobs/" + jid).js();
  EXPECT_EQ(st["callbacks"][0]["state"], "pending");
  EXPECT_NE(st["callbacks"][0].value("last_error", "").find("connect"), std::string::npos) << st.dump();
  d->stop(SIGKILL);
  Receiver rx(port);
  d->start();
  auto got = wait_for(rx, "/done", 1, 30);
  ASSERT_EQ(got.size(), 1u);
  expect_signed(got[0], secret);
  EXPECT_EQ(json::parse(got[0].body)["status"], "successful");
  std::this_thread::sleep_for(std::chrono::seconds(1));
  EXPECT_EQ(wait_for(rx, "/done", 2, 0).size(), 1u);
  EXPECT_EQ(d->get("/v1/jobs/" + jid).js()["callbacks"][0]["state"], "delivered");
}
