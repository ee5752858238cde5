#include "server/router.hpp"

#include <openssl/crypto.h>
#include <strings.h>
#include <unistd.h>

#include <fstream>
#include <functional>
#include <set>

#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/core/json_schema.hpp"
#include "pipeline/io/manifest.hpp"
#include "pipeline/job/job.hpp"
#include "server/bundle.hpp"
#include "server/callbacks.hpp"
#include "server/ui.hpp"

namespace roomtrace::server {
namespace fs = std::filesystem;
using nlohmann::json;

Reply problem(int s, const std::string& type, const std::string& title, const std::string& detail) {
  Reply r;
  r.status = s;
  r.content_type = "application/problem+json";
  r.body = json{{"type", "/problems/" + type}, {"title", title}, {"status", s}, {"detail", detail}}.dump() + "\n";
  return r;
}

// The database is away: the client retries; nothing it sent was accepted.
Reply unavailable(const std::string& why) {
  Reply r = problem(503, "store-unavailable", "The job store is unavailable", why);
  r.headers.push_back({"Retry-After", "5"});
  return r;
}


namespace {

bool iequals(const std::string& a, const char* b) { return ::strcasecmp(a.c_str(), b) == 0; }

Reply json_reply(int s, const json& j) {
  Reply r;
  r.status = s;
  r.body = j.dump() + "\n";
  return r;
}

json job_json(const Job& j) {
  const std::string self = "/v1/jobs/" + j.id;
  json links = {{"self", self}};
  json arts = json::array();
  if (j.status == "successful") {
    links["results"] = self + "/results";
    for (auto& a : j.artifacts)
      arts.push_back({{"name", a["name"]}, {"href", self + "/artifacts/" + a["name"].get<std::string>()}, {"bytes", a["bytes"]},
                      {"content_type", a["content_type"]}, {"sha256", a["sha256"]}});
    links["artifacts"] = arts;
  }
  json out = {{"id", j.id},
              {"status", j.status},
              {"progress", {{"stage", j.stage}, {"percent", j.percent}}},
              {"created", j.created},
              {"started", j.started.empty() ? json(nullptr) : json(j.started)},
              {"finished", j.finished.empty() ? json(nullptr) : json(j.finished)},
              {"attempts", j.attempts},
              {"links", links}};
  if (!j.error.empty()) out["error"] = j.error;
  if (!j.callbacks.empty()) out["callbacks"] = j.callbacks;
  return out;
}


std::string ext_for(const std::string& format) {
  static const std::map<std::string, std::string> m = {{"ply", ".ply"}, {"xyz", ".xyz"}, {"txt", ".txt"}, {"pts", ".pts"},
                                                       {"pcd", ".pcd"}, {"uos", ".3d"},  {"xyz3dtk", ".3d"}, {"las", ".las"},
                                                       {"e57", ".e57"}};
  auto it = m.find(format);
  return it == m.end() ? "" : it->second;
}

std::map<std::string, std::string> parse_query(const std::string& q) {
  std::map<std::string, std::string> out;
  std::size_t i = 0;
  while (i <= q.size()) {
    std::size_t amp = q.find('&', i);
    if (amp == std::string::npos) amp = q.size();
    const std::string kv = q.substr(i, amp - i);
    const auto eq = kv.find('=');
    if (!kv.empty()) out[kv.substr(0, eq)] = eq == std::string::npos ? "" : kv.substr(eq + 1);
    i = amp + 1;
  }
  return out;
}

bool is_api_path(const std::string& path) { return path.rfind("/v1/", 0) == 0; }

// The methods a known path answers ("" for an unknown path): a wrong method is a 405 with
// this as Allow, not a 404.
std::string allowed_methods(const std::string& path) {
  if (path == "/v1/uploads") return "POST";
  if (path == "/v1/jobs") return "GET, POST";
  const std::string pre = "/v1/jobs/";
  if (path.rfind(pre, 0) == 0) {
    const std::string rest = path.substr(pre.size());
    const auto slash = rest.find('/');
    if (slash == std::string::npos) return rest.empty() ? "" : "GET, DELETE";
    const std::string sub = rest.substr(slash + 1);
    if (sub == "results") return "GET";
    if (sub == "retry") return "POST";
    if (sub.rfind("artifacts/", 0) == 0 && sub.size() > 10) return "GET";
    return "";
  }
  if (path == "/healthz" || path == "/readyz" || path == "/metrics" || path == "/openapi.json" || path == "/" || path.rfind("/ui/", 0) == 0 ||
      path.rfind("/schemas/", 0) == 0)
    return "GET";
  return "";
}

// Bodies POST /v1/jobs takes besides JSON (libarchive reads each).
bool is_bundle_type(const std::string& ctype) {
  const std::string t = ctype.substr(0, ctype.find(';'));
  for (const char* k : {"application/x-tar", "application/tar", "application/zip", "application/x-zip-compressed", "application/gzip",
                        "application/x-gzip", "application/x-gtar"})
    if (iequals(t, k)) return true;
  return false;
}
bool is_json_type(const std::string& ctype) { return iequals(ctype.substr(0, ctype.find(';')), "application/json"); }

Reply unsupported_type(const std::string& path, const std::string& ctype, const std::string& want) {
  Reply r = problem(415, "unsupported-media-type", "Unsupported Content-Type",
                    "POST " + path + " takes " + want + ", not " + (ctype.empty() ? "a body without Content-Type" : "'" + ctype + "'"));
  r.headers.push_back({"Accept-Post", want});
  return r;
}

// Option checks name fields from the options' root ("occlusion.cell", "VoxelOptions.voxel_size");
// the client sent them under "options".
std::string request_path_of(std::string msg) {
  if (msg.rfind("options", 0) == 0) return msg;
  if (msg.rfind("VoxelOptions.", 0) == 0) msg = "voxel." + msg.substr(13);
  return "options." + msg;
}

bool is_loopback_only(const App& a) { return a.cfg.tokens.empty(); }

// Bearer token -> tenant; nullopt when missing or unknown.
std::optional<std::string> authenticate(const App& a, const std::string& header) {
  if (is_loopback_only(a)) return std::string("default");
  const std::string h(header);
  if (h.rfind("Bearer ", 0) != 0) return std::nullopt;
  const std::string digest = sha256_hex(h.substr(7));
  for (const auto& t : a.cfg.tokens)
    if (t.sha256.size() == digest.size() && CRYPTO_memcmp(t.sha256.data(), digest.data(), digest.size()) == 0) return t.tenant;
  return std::nullopt;
}

// Creates the job's folder (input/ with the scans and scans.json, job.json) and its row.
// Bundles bring their options as input/options.json.
Reply create_job(App& a, const std::string& tenant, const std::string& idem, const std::string& id, json options,
                 const std::function<void(const fs::path& input)>& fill_input, bool options_from_input = false,
                 const json& subscriber = json()) {
  if (!idem.empty())
    if (auto prior = a.store->job_by_idempotency_key(tenant, idem)) {  // a replay must not redo the work
      Reply r = json_reply(200, job_json(*prior));
      r.headers.push_back({"Location", "/v1/jobs/" + prior->id});
      return r;
    }
  if (a.store->count("accepted") >= a.cfg.max_queue) {
    Reply r = problem(503, "queue-full", "The job queue is full",
                      "max_queue = " + std::to_string(a.cfg.max_queue) + " jobs are waiting; retry later");
    r.headers.push_back({"Retry-After", "30"});
    return r;
  }
  const fs::path dir = a.runner->job_dir(id), input = dir / "input";
  auto discard = [&] {
    std::error_code ec;
    fs::remove_all(dir, ec);
  };
  try {
    fs::create_directories(input);
    fill_input(input);
    if (options_from_input && fs::is_regular_file(input / "options.json")) options = load_json_file((input / "options.json").string());
    io::load_manifest((input / "scans.json").string());  // refuse a bad manifest now, not at run time
  } catch (const std::exception& e) {
    discard();
    return problem(400, "invalid-scans", "Invalid scans", e.what());
  }
  JobOptions jo;
  try {
    read_job_options(options, "options", jo);
  } catch (const std::exception& e) {
    discard();
    return problem(400, "invalid-options", "Invalid job options", e.what());
  }
  try {
    jo.check();
  } catch (const std::exception& e) {
    discard();
    return problem(400, "invalid-options", "Invalid job options", request_path_of(e.what()));
  }
  write_text_atomic((dir / "job.json").string(), json{{"options", options}}.dump(1) + "\n");
  Job j;
  j.id = id, j.tenant = tenant, j.created = now_iso8601(), j.idempotency_key = idem;
  j.request = {{"options", options}};
  if (subscriber.is_object()) j.request["subscriber"] = subscriber;
  bool created = false;
  Job stored = a.store->add_job(j, created);
  if (!created) discard();
  a.runner->notify();
  Reply r = json_reply(created ? 201 : 200, job_json(stored));
  r.headers.push_back({"Location", "/v1/jobs/" + stored.id});
  return r;
}

Reply create_job_from_json(App& a, const std::string& tenant, const std::string& idem, const std::string& body) {
  json req = json::parse(body, nullptr, false);
  if (req.is_discarded()) return problem(400, "invalid-json", "The body is not JSON", "could not parse the request body as JSON");
  const std::string err = validate_json(builtin_schema("job_request"), req);
  if (!err.empty()) return problem(400, "invalid-request", "The job request does not match its schema", err);
  std::vector<Upload> ups;
  for (std::size_t k = 0; k < req["scans"].size(); ++k) {
    const std::string uid = req["scans"][k]["upload"];
    auto u = a.store->upload(tenant, uid);
    if (!u) return problem(400, "unknown-upload", "Unknown upload", "scans[" + std::to_string(k) + "].upload: no upload '" + uid + "'");
    ups.push_back(*u);
  }
  json subscriber;
  if (req.contains("subscriber")) {
    if (a.cfg.callback_secret_of(tenant).empty())
      return problem(400, "invalid-subscriber", "Callbacks are not set up", "subscriber: tenant '" + tenant + "' has no callback_secret in the server config");
    for (auto& [k, v] : req["subscriber"].items()) {
      const std::string why = check_callback_uri(v.get<std::string>(), a.cfg.callbacks_allow_private);
      if (!why.empty()) return problem(400, "invalid-subscriber", "Refused callback URI", "subscriber." + k + " = \"" + v.get<std::string>() + "\": " + why);
    }
    subscriber = req["subscriber"];
  }
  const std::string id = random_id("j_");
  return create_job(a, tenant, idem, id, req.value("options", json::object()), [&](const fs::path& input) {
    json manifest = {{"units", req.value("units", "m")}, {"scans", json::array()}};
    for (std::size_t k = 0; k < ups.size(); ++k) {
      const json& s = req["scans"][k];
      const std::string name = "scan_" + std::to_string(k) + ext_for(s.value("format", ""));
      const fs::path src = a.data / "uploads" / ups[k].id;
      std::error_code ec;
      fs::create_hard_link(src, input / name, ec);
      if (ec) fs::copy_file(src, input / name, fs::copy_options::overwrite_existing);
      json e = {{"file", name}};
      for (const char* f : {"format", "columns", "frame", "origin", "pose", "scan"})
        if (s.contains(f)) e[f] = s[f];
      manifest["scans"].push_back(e);
    }
    write_text_atomic((input / "scans.json").string(), manifest.dump(1) + "\n");
  }, false, subscriber);
}

// A failed or dismissed job runs again as a new job over the same input (its scans are
// linked, not copied); the old one keeps its error for the record.
Reply retry_job(App& a, const std::string& tenant, const Job& old) {
  if (old.status != "failed" && old.status != "dismissed")
    return problem(409, "not-retryable", "Only a failed or dismissed job can be retried", "job " + old.id + " is " + old.status);
  const fs::path from = fs::path(a.runner->job_dir(old.id)) / "input";
  if (!fs::is_directory(from)) return problem(410, "input-gone", "The job's input is gone", "job " + old.id + " has no input folder");
  const json options = old.request.is_object() ? old.request.value("options", json::object()) : json::object();
  Reply r = create_job(a, tenant, "", random_id("j_"), options, [&](const fs::path& input) {
    for (auto& e : fs::recursive_directory_iterator(from)) {
      const fs::path to = input / fs::relative(e.path(), from);
      if (e.is_directory()) {
        fs::create_directories(to);
        continue;
      }
      std::error_code ec;
      fs::create_hard_link(e.path(), to, ec);
      if (ec) fs::copy_file(e.path(), to, fs::copy_options::overwrite_existing);
    }
  });
  return r;
}


// Status polling: an ETag from the body, and 304 without one when it has not changed.
Reply conditional(Reply r, const Request& req) {
  if (r.status != 200) return r;
  const std::string etag = "\"" + sha256_hex(r.body).substr(0, 32) + "\"";
  r.headers.push_back({"ETag", etag});
  r.headers.push_back({"Cache-Control", "no-cache"});
  const std::string inm = req.header("if-none-match");
  if (!inm.empty() && (inm == "*" || inm.find(etag) != std::string::npos)) {
    r.status = 304;
    r.body.clear();
  }
  return r;
}

// ----- operations: health, readiness, metrics, static files -----

std::optional<Reply> operations(App& a, const Request& req) {
  const std::string& path = req.path;
  if (path == "/healthz") {
    Reply r = json_reply(200, {{"status", "ok"}});
    r.route = path;
    return r;
  }
  if (path == "/readyz") {
    const bool ok = !a.stopping && a.store->healthy() && ::access(a.tmp.c_str(), W_OK) == 0;
    Reply r = ok ? json_reply(200, {{"status", "ready"}})
                 : problem(503, "not-ready", "Not ready", a.stopping ? "shutting down" : "database or data folder unusable");
    if (!ok) r.headers.push_back({"Retry-After", "5"});
    r.route = path;
    return r;
  }
  if (path == "/metrics") {
    Reply r;
    r.content_type = "text/plain; version=0.0.4";
    r.body = a.metrics.text(*a.store);
    r.route = path;
    return r;
  }
  if (is_api_path(path)) return std::nullopt;
  auto st = static_get(path, req.header("if-none-match"), req.header("accept-encoding"));
  if (!st) return std::nullopt;
  Reply r;
  r.route = path == "/openapi.json" ? path : path.rfind("/ui/", 0) == 0 ? "/ui/{path}" : path.rfind("/schemas/", 0) == 0 ? "/schemas/{name}" : "/";
  r.status = st->status;
  r.content_type = st->content_type;
  r.body.assign(st->body.data(), st->body.size());
  r.headers = std::move(st->headers);
  return r;
}

// ----- jobs -----

Reply list_jobs(App& a, const Request& req) {
  auto q = parse_query(req.query);
  const std::string status = q.count("status") ? q["status"] : "";
  static const std::set<std::string> known = {"", "accepted", "running", "successful", "failed", "dismissed"};
  if (!known.count(status))
    return problem(400, "invalid-query", "Invalid status filter", "status = '" + status + "': must be accepted, running, successful, failed or dismissed");
  int limit = 20;
  std::int64_t cursor = 0;
  try {
    if (q.count("limit")) limit = std::stoi(q["limit"]);
    if (q.count("cursor") && !q["cursor"].empty()) cursor = std::stoll(q["cursor"]);
  } catch (const std::exception&) {
    return problem(400, "invalid-query", "Invalid paging", "limit and cursor must be integers");
  }
  if (limit < 1 || limit > 100) return problem(400, "invalid-query", "Invalid limit", "limit = " + std::to_string(limit) + ": must be 1-100");
  auto jobs = a.store->list(req.tenant, status, limit + 1, cursor);
  json items = json::array();
  for (int k = 0; k < static_cast<int>(jobs.size()) && k < limit; ++k) items.push_back(job_json(jobs[k]));
  json next = static_cast<int>(jobs.size()) > limit ? json(std::to_string(jobs[limit - 1].seq)) : json(nullptr);
  return conditional(json_reply(200, {{"items", items}, {"next_cursor", next}}), req);
}

// ----- artifacts -----

Reply artifact(App& a, const Job& j, const std::string& name, const Request& req) {
  // Only names the job listed: never a path built from the request.
  const json* art = nullptr;
  if (j.status == "successful")
    for (auto& x : j.artifacts)
      if (x["name"] == name) art = &x;
  if (!art) return problem(404, "not-found", "No such artifact", "job " + j.id + " has no artifact '" + name + "'");
  const std::string path = (fs::path(a.runner->job_dir(j.id)) / art->value("dir", "out") / name).string();
  const std::string etag = "\"" + (*art)["sha256"].get<std::string>() + "\"";
  const std::string ctype = (*art)["content_type"];
  if (req.header("if-none-match") == etag) {
    Reply r;
    r.status = 304;
    r.headers.push_back({"ETag", etag});
    return r;
  }
  const std::uint64_t size = (*art)["bytes"];
  const std::string range = req.header("range");
  if (!range.empty() && range.rfind("bytes=", 0) == 0 && range.find(',') == std::string::npos) {
    std::uint64_t lo = 0, hi = size ? size - 1 : 0;
    const std::string spec = range.substr(6);
    const auto dash = spec.find('-');
    bool ok = dash != std::string::npos;
    try {
      if (ok && dash == 0) {  // suffix: the last N bytes
        const std::uint64_t nlast = std::stoull(spec.substr(1));
        lo = nlast >= size ? 0 : size - nlast;
      } else if (ok) {
        lo = std::stoull(spec.substr(0, dash));
        if (dash + 1 < spec.size()) hi = std::min<std::uint64_t>(std::stoull(spec.substr(dash + 1)), size - 1);
      }
    } catch (const std::exception&) {
      ok = false;
    }
    if (ok && (lo >= size || lo > hi)) {
      Reply r = problem(416, "range", "Range not satisfiable", range + " of " + std::to_string(size) + " bytes");
      r.headers.push_back({"Content-Range", "bytes */" + std::to_string(size)});
      return r;
    }
    if (ok) {
      hi = std::min<std::uint64_t>(hi, lo + (64ull << 20) - 1);  // a range answer is at most 64 MiB
      std::ifstream f(path, std::ios::binary);
      f.seekg(static_cast<std::streamoff>(lo));
      Reply r;
      r.status = 206;
      r.content_type = ctype;
      r.body.resize(hi - lo + 1);
      f.read(r.body.data(), static_cast<std::streamsize>(r.body.size()));
      r.headers.push_back({"Content-Range", "bytes " + std::to_string(lo) + "-" + std::to_string(hi) + "/" + std::to_string(size)});
      r.headers.push_back({"ETag", etag});
      r.headers.push_back({"Accept-Ranges", "bytes"});
      return r;
    }
  }
  Reply r;
  r.file = path;
  r.content_type = ctype;
  r.headers.push_back({"ETag", etag});
  r.headers.push_back({"Accept-Ranges", "bytes"});
  return r;
}

Reply job_routes(App& a, const Request& req) {
  const std::string pre = "/v1/jobs/";
  const std::string rest = req.path.substr(pre.size());
  const auto slash = rest.find('/');
  const std::string id = rest.substr(0, slash), sub = slash == std::string::npos ? "" : rest.substr(slash + 1);
  const std::string route = sub.empty() ? "/v1/jobs/{id}" : sub.rfind("artifacts/", 0) == 0 ? "/v1/jobs/{id}/artifacts/{name}" : "/v1/jobs/{id}/" + sub;
  auto j = a.store->job_cached(req.tenant, id);  // another tenant's job is simply not there
  if (!j) return problem(404, "not-found", "No such job", "no job '" + id + "'");
  Reply r;
  if (sub.empty() && req.method == "GET") {
    r.body = a.rendered(*j);
    r = conditional(std::move(r), req);
  } else if (sub == "retry") {
    r = retry_job(a, req.tenant, *j);
  } else if (sub.empty() && req.method == "DELETE") {
    auto prev = a.store->dismiss(req.tenant, id);
    if (prev && *prev == "running") a.runner->cancel(id);  // on another daemon: its heartbeat sees it
    r = json_reply(200, job_json(*a.store->job(req.tenant, id)));
  } else if (sub == "results") {
    r = j->status != "successful"
            ? problem(404, "result-not-ready", "No results yet", "job " + id + " is " + j->status + (j->error.empty() ? "" : ": " + j->error))
            : artifact(a, *j, "model.json", req);
  } else {
    r = artifact(a, *j, sub.substr(10), req);
  }
  r.route = route;
  return r;
}

}  // namespace

// ----- the router -----

std::string status_body(const Job& j) { return job_json(j).dump(); }

std::optional<Reply> check_header(const App& a, Request& req) {
  if (is_api_path(req.path)) {
    auto tenant = authenticate(a, req.header("authorization"));
    if (!tenant) {
      Reply r = problem(401, "unauthorized", "Missing or invalid bearer token", "send Authorization: Bearer <token>");
      r.headers.push_back({"WWW-Authenticate", "Bearer"});
      r.route = "/v1";
      return r;
    }
    req.tenant = *tenant;
  }
  const std::string allow = allowed_methods(req.path);
  if (!allow.empty()) {
    bool listed = false;
    for (std::size_t at = 0; at < allow.size();) {
      const auto comma = allow.find(',', at);
      const std::string m = allow.substr(at, comma == std::string::npos ? std::string::npos : comma - at);
      listed = listed || m == req.method;
      at = comma == std::string::npos ? allow.size() : comma + 2;
    }
    if (!listed) {
      Reply r = problem(405, "method-not-allowed", "Method not allowed", req.method + " " + req.path + ": allowed " + allow);
      r.headers.push_back({"Allow", allow});
      return r;
    }
  }
  if (req.method == "POST") {
    const std::string ctype = req.header("content-type");
    std::optional<Reply> r;
    if (req.path == "/v1/uploads" && !iequals(ctype.substr(0, ctype.find(';')), "application/octet-stream"))
      r = unsupported_type(req.path, ctype, "application/octet-stream");
    if (req.path == "/v1/jobs" && !is_json_type(ctype) && !is_bundle_type(ctype))
      r = unsupported_type(req.path, ctype, "application/json, application/x-tar, application/zip");
    if (r) {
      r->route = req.path;
      return r;
    }
  }
  return std::nullopt;
}

bool is_streamed(const Request& req) {
  return req.method == "POST" && (req.path == "/v1/uploads" || (req.path == "/v1/jobs" && is_bundle_type(req.header("content-type"))));
}

Reply handle(App& a, const Request& req) {
  if (req.method == "GET")
    if (auto r = operations(a, req)) return std::move(*r);
  Reply r;
  if (req.path == "/v1/jobs" && req.method == "POST") r = create_job_from_json(a, req.tenant, req.header("idempotency-key"), req.body);
  else if (req.path == "/v1/jobs" && req.method == "GET") r = list_jobs(a, req);
  else if (req.path.rfind("/v1/jobs/", 0) == 0 && allowed_methods(req.path) != "") return job_routes(a, req);
  else return problem(404, "not-found", "No such route", req.method + " " + req.path);
  r.route = req.path;
  return r;
}

Reply upload_received(App& a, const std::string& tenant, const std::string& file, std::uint64_t bytes, const std::string& sha256) {
  Upload u{random_id("u_"), tenant, sha256, now_iso8601(), bytes};
  fs::rename(file, a.data / "uploads" / u.id);
  a.store->add_upload(u);  // the file is in place before the row that points to it
  Reply r = json_reply(201, {{"id", u.id}, {"bytes", u.bytes}, {"sha256", u.sha256}, {"created", u.created}});
  r.headers.push_back({"Location", "/v1/uploads/" + u.id});
  r.route = "/v1/uploads";
  return r;
}

Reply bundle_received(App& a, const std::string& tenant, const std::string& idem, const std::string& archive) {
  Reply r = create_job(
      a, tenant, idem, random_id("j_"), json::object(),
      [&](const fs::path& input) {
        extract_bundle(archive, input.string(), a.cfg.max_upload_mb << 20, a.cfg.bundle_max_entries);
        if (!fs::is_regular_file(input / "scans.json")) throw InputError("bundle: no scans.json at the top level");
      },
      true);
  r.route = "/v1/jobs";
  return r;
}

std::string App::rendered(const Job& j) {
  {
    std::shared_lock<std::shared_mutex> l(render_m);
    auto it = bodies.find(j.id);
    if (it != bodies.end() && it->second.first == j.version) return it->second.second;
  }
  std::string body = job_json(j).dump() + "\n";
  std::unique_lock<std::shared_mutex> l(render_m);
  if (bodies.size() > 10000) bodies.clear();  // a bound, not an LRU: re-rendering is cheap
  bodies[j.id] = {j.version, body};
  return body;
}

}  // namespace roomtrace::server
