#include "server/http_server.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <unistd.h>

#include <utility>  // asio 1.74 uses std::exchange without including it

#include <boost/asio.hpp>
#include <boost/asio/signal_set.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <chrono>
#include <cstring>
#include <limits>
#include <map>
#include <set>
#include <shared_mutex>
#include <unordered_map>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <thread>

#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/core/json_schema.hpp"
#include "pipeline/io/manifest.hpp"
#include "pipeline/job/job.hpp"
#include "server/bundle.hpp"
#include "server/metrics.hpp"
#include "server/runner.hpp"
#include "server/store.hpp"
#include "server/ui.hpp"

namespace roomtrace::server {
namespace fs = std::filesystem;
namespace beast = boost::beast;
namespace http = beast::http;
namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using nlohmann::json;

std::vector<std::pair<std::string, std::string>> routes() {
  return {{"POST", "/v1/uploads"},          {"POST", "/v1/jobs"},
          {"GET", "/v1/jobs"},              {"GET", "/v1/jobs/{id}"},
          {"DELETE", "/v1/jobs/{id}"},      {"GET", "/v1/jobs/{id}/results"},
          {"GET", "/v1/jobs/{id}/artifacts/{name}"},
          {"GET", "/healthz"},              {"GET", "/readyz"},
          {"GET", "/metrics"},              {"GET", "/openapi.json"},
          {"POST", "/v1/jobs/{id}/retry"},  {"GET", "/"},
          {"GET", "/ui/{path}"},            {"GET", "/schemas/{name}"}};
}

namespace {

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

// Everything the sessions share.
struct App {
  ServerConfig cfg;
  fs::path data, tmp;  // tmp: this daemon's own folder for bodies in flight
  std::unique_ptr<Store> store;
  Metrics metrics;
  std::unique_ptr<Runner> runner;
  std::atomic<bool> stopping{false};
  // Status bodies rendered once per job version (the polling hot path).
  std::shared_mutex render_m;
  std::unordered_map<std::string, std::pair<std::uint64_t, std::string>> bodies;
  std::string rendered(const Job& j);
};

struct Reply {
  http::status status = http::status::ok;
  std::string body, content_type = "application/json";
  std::vector<std::pair<std::string, std::string>> headers;
};

Reply problem(http::status s, const std::string& type, const std::string& title, const std::string& detail) {
  Reply r;
  r.status = s;
  r.content_type = "application/problem+json";
  r.body = json{{"type", "/problems/" + type}, {"title", title}, {"status", static_cast<int>(s)}, {"detail", detail}}.dump() + "\n";
  return r;
}

// The database is away: the client retries; nothing it sent was accepted.
Reply unavailable(const std::string& why) {
  Reply r = problem(http::status::service_unavailable, "store-unavailable", "The job store is unavailable", why);
  r.headers.push_back({"Retry-After", "5"});
  return r;
}

Reply json_reply(http::status s, const json& j) {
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
  return out;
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

std::string_view sv(beast::string_view s) { return {s.data(), s.size()}; }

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
    if (beast::iequals(t, k)) return true;
  return false;
}
bool is_json_type(const std::string& ctype) { return beast::iequals(ctype.substr(0, ctype.find(';')), "application/json"); }

Reply unsupported_type(const std::string& path, const std::string& ctype, const std::string& want) {
  Reply r = problem(http::status::unsupported_media_type, "unsupported-media-type", "Unsupported Content-Type",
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
std::optional<std::string> authenticate(const App& a, beast::string_view header) {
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
                 const std::function<void(const fs::path& input)>& fill_input, bool options_from_input = false) {
  if (!idem.empty())
    if (auto prior = a.store->job_by_idempotency_key(tenant, idem)) {  // a replay must not redo the work
      Reply r = json_reply(http::status::ok, job_json(*prior));
      r.headers.push_back({"Location", "/v1/jobs/" + prior->id});
      return r;
    }
  if (a.store->count("accepted") >= a.cfg.max_queue) {
    Reply r = problem(http::status::service_unavailable, "queue-full", "The job queue is full",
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
    return problem(http::status::bad_request, "invalid-scans", "Invalid scans", e.what());
  }
  JobOptions jo;
  try {
    read_job_options(options, "options", jo);
  } catch (const std::exception& e) {
    discard();
    return problem(http::status::bad_request, "invalid-options", "Invalid job options", e.what());
  }
  try {
    jo.check();
  } catch (const std::exception& e) {
    discard();
    return problem(http::status::bad_request, "invalid-options", "Invalid job options", request_path_of(e.what()));
  }
  write_text_atomic((dir / "job.json").string(), json{{"options", options}}.dump(1) + "\n");
  Job j;
  j.id = id, j.tenant = tenant, j.created = now_iso8601(), j.idempotency_key = idem;
  j.request = {{"options", options}};
  bool created = false;
  Job stored = a.store->add_job(j, created);
  if (!created) discard();
  a.runner->notify();
  Reply r = json_reply(created ? http::status::created : http::status::ok, job_json(stored));
  r.headers.push_back({"Location", "/v1/jobs/" + stored.id});
  return r;
}

Reply create_job_from_json(App& a, const std::string& tenant, const std::string& idem, const std::string& body) {
  json req = json::parse(body, nullptr, false);
  if (req.is_discarded()) return problem(http::status::bad_request, "invalid-json", "The body is not JSON", "could not parse the request body as JSON");
  const std::string err = validate_json(builtin_schema("job_request"), req);
  if (!err.empty()) return problem(http::status::bad_request, "invalid-request", "The job request does not match its schema", err);
  std::vector<Upload> ups;
  for (std::size_t k = 0; k < req["scans"].size(); ++k) {
    const std::string uid = req["scans"][k]["upload"];
    auto u = a.store->upload(tenant, uid);
    if (!u) return problem(http::status::bad_request, "unknown-upload", "Unknown upload", "scans[" + std::to_string(k) + "].upload: no upload '" + uid + "'");
    ups.push_back(*u);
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
  });
}

// A failed or dismissed job runs again as a new job over the same input (its scans are
// linked, not copied); the old one keeps its error for the record.
Reply retry_job(App& a, const std::string& tenant, const Job& old) {
  if (old.status != "failed" && old.status != "dismissed")
    return problem(http::status::conflict, "not-retryable", "Only a failed or dismissed job can be retried", "job " + old.id + " is " + old.status);
  const fs::path from = fs::path(a.runner->job_dir(old.id)) / "input";
  if (!fs::is_directory(from)) return problem(http::status::gone, "input-gone", "The job's input is gone", "job " + old.id + " has no input folder");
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

// ---------------------------------------------------------------------------------------

class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(tcp::socket s, App& a) : stream_(std::move(s)), app_(a) {}
  ~Session() { drop_stream(); }
  void start() { read_header(); }

 private:
  beast::tcp_stream stream_;
  beast::flat_buffer buf_;
  App& app_;
  std::optional<http::request_parser<http::empty_body>> hp_;
  std::optional<http::request_parser<http::string_body>> sp_;
  std::optional<http::request_parser<http::buffer_body>> bp_;
  std::shared_ptr<void> res_;
  std::shared_ptr<std::vector<char>> drain_;
  std::string route_ = "unknown", method_;
  double t0_ = 0;
  // A streamed body (an upload or a bundle).
  enum class Sink { upload, bundle } sink_ = Sink::upload;
  int fd_ = -1;
  std::string tmp_, tenant_, idem_;
  std::vector<char> chunk_;
  EVP_MD_CTX* sha_ = nullptr;
  std::uint64_t bytes_ = 0, remaining_ = 0;
  bool raw_ = false, keep_alive_ = true;

  void drop_stream() {
    if (fd_ >= 0) ::close(fd_), fd_ = -1;
    if (!tmp_.empty()) {
      std::error_code ec;
      fs::remove(tmp_, ec);
      tmp_.clear();
    }
    if (sha_) EVP_MD_CTX_free(sha_), sha_ = nullptr;
  }

  void read_header() {
    hp_.emplace();
    hp_->header_limit(static_cast<std::uint32_t>(app_.cfg.header_limit_kb * 1024));
    // The real caps are set per route once the header is known (a header-time body_limit
    // error would drop the connection without an answer).
    hp_->body_limit(std::numeric_limits<std::uint64_t>::max());
    // An idle connection, or a header trickling in (slow loris), is cut off.
    stream_.expires_after(std::chrono::seconds(app_.cfg.idle_timeout_s));
    http::async_read_header(stream_, buf_, *hp_, beast::bind_front_handler(&Session::on_header, shared_from_this()));
  }

  template <class Body>
  void write(std::shared_ptr<http::response<Body>> res, bool keep_alive) {
    res->keep_alive(keep_alive);
    app_.metrics.request(method_, route_, static_cast<int>(res->result_int()), now_s() - t0_);
    res_ = res;
    stream_.expires_after(std::chrono::seconds(std::max(app_.cfg.read_timeout_s, 60)));
    http::async_write(stream_, *res, [self = shared_from_this(), res, keep_alive](beast::error_code ec, std::size_t) {
      self->res_.reset();
      if (ec) return;
      if (!keep_alive) return self->linger();

      self->read_header();
    });
  }

  // Closing with request bytes unread makes the kernel send a reset, which can destroy the
  // answer in flight (a 413 the client never reads); so shut down our side and discard
  // what the client still sends for a moment first.
  void linger() {
    beast::error_code ig;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ig);
    if (!drain_) drain_ = std::make_shared<std::vector<char>>(1 << 16);
    stream_.expires_after(std::chrono::seconds(2));
    stream_.async_read_some(asio::buffer(*drain_), [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (!ec) self->linger_more();
    });
  }
  void linger_more() {
    stream_.async_read_some(asio::buffer(*drain_), [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (!ec) self->linger_more();
    });
  }

  void send(Reply r, bool keep_alive = true) {
    auto res = std::make_shared<http::response<http::string_body>>(r.status, 11);
    res->set(http::field::server, "roomtrace");
    res->set(http::field::content_type, r.content_type);
    for (auto& [k, v] : r.headers) res->set(k, v);
    res->body() = std::move(r.body);
    res->prepare_payload();
    write(res, keep_alive);
  }

  void on_header(beast::error_code ec, std::size_t) {
    t0_ = now_s();
    if (ec == http::error::header_limit) {
      route_ = "unknown", method_ = "?";
      return send(problem(http::status::request_header_fields_too_large, "header-too-large", "Request header too large",
                          "the limit is " + std::to_string(app_.cfg.header_limit_kb) + " KiB"), false);
    }
    if (ec) return;  // closed, timed out or garbage: drop the connection
    auto& req = hp_->get();
    method_ = std::string(req.method_string());
    const std::string target(req.target());
    const auto qpos = target.find('?');
    const std::string path = target.substr(0, qpos), query = qpos == std::string::npos ? "" : target.substr(qpos + 1);
    const bool is_api = path.rfind("/v1/", 0) == 0;
    std::optional<std::string> tenant;
    if (is_api) {
      tenant = authenticate(app_, req[http::field::authorization]);
      if (!tenant) {
        route_ = "/v1";
        Reply r = problem(http::status::unauthorized, "unauthorized", "Missing or invalid bearer token", "send Authorization: Bearer <token>");
        r.headers.push_back({"WWW-Authenticate", "Bearer"});
        return send(r, false);
      }
    }
    const auto ctype = std::string(req[http::field::content_type]);
    if (req.method() == http::verb::post) {
      route_ = path;
      if (path == "/v1/uploads" && !beast::iequals(ctype.substr(0, ctype.find(';')), "application/octet-stream"))
        return send(unsupported_type(path, ctype, "application/octet-stream"), false);
      if (path == "/v1/jobs" && !is_json_type(ctype) && !is_bundle_type(ctype))
        return send(unsupported_type(path, ctype, "application/json, application/x-tar, application/zip"), false);
    }
    const bool streamed = req.method() == http::verb::post && (path == "/v1/uploads" || (path == "/v1/jobs" && is_bundle_type(ctype)));
    if (streamed) return start_stream(path, *tenant);
    sp_.emplace(std::move(*hp_));
    sp_->body_limit(app_.cfg.max_json_kb * 1024);
    stream_.expires_after(std::chrono::seconds(app_.cfg.read_timeout_s));
    http::async_read(stream_, buf_, *sp_,
                     [self = shared_from_this(), path, query, tenant](beast::error_code ec, std::size_t) {
                       if (ec == http::error::body_limit) {
                         self->route_ = path;
                         return self->send(problem(http::status::payload_too_large, "body-too-large", "Request body too large",
                                                   "JSON bodies are limited to " + std::to_string(self->app_.cfg.max_json_kb) + " KiB"), false);
                       }
                       if (ec) return;
                       try {
                         self->handle(path, query, tenant.value_or(""));
                       } catch (const StoreUnavailable& e) {
                         self->send(unavailable(e.what()), false);
                       } catch (const std::exception& e) {  // never let a request take an I/O thread down
                         self->send(problem(http::status::internal_server_error, "internal", "Internal error", e.what()), false);
                       }
                     });
  }

  // ----- streamed bodies: uploads and bundles go to disk chunk by chunk -----
  void start_stream(const std::string& path, const std::string& tenant) {
    route_ = path;
    tenant_ = tenant;
    sink_ = path == "/v1/uploads" ? Sink::upload : Sink::bundle;
    auto& req = hp_->get();
    idem_ = std::string(req["Idempotency-Key"]);
    const std::uint64_t cap = app_.cfg.max_upload_mb << 20;
    if (hp_->content_length() && *hp_->content_length() > cap)
      return send(problem(http::status::payload_too_large, "body-too-large", "Upload too large",
                          "Content-Length " + std::to_string(*hp_->content_length()) + " exceeds max_upload_mb = " + std::to_string(app_.cfg.max_upload_mb)), false);
    if (sink_ == Sink::bundle && app_.store->count("accepted") >= app_.cfg.max_queue) {
      Reply r = problem(http::status::service_unavailable, "queue-full", "The job queue is full", "retry later");
      r.headers.push_back({"Retry-After", "30"});
      return send(r, false);
    }
    tmp_ = (app_.tmp / random_id("body_")).string();
    fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd_ < 0) return send(problem(http::status::internal_server_error, "storage", "Cannot store the body", std::strerror(errno)), false);
    sha_ = EVP_MD_CTX_new();
    EVP_DigestInit_ex(sha_, EVP_sha256(), nullptr);
    bytes_ = 0;
    chunk_.resize(1 << 20);
    const bool expect_continue = beast::iequals(req[http::field::expect], "100-continue");
    keep_alive_ = req.keep_alive();
    // A Content-Length body is read straight from the socket in 1 MiB pieces (the parser
    // path copies through its own buffer 64 KiB at a time); chunked bodies go through it.
    raw_ = hp_->content_length() && !hp_->chunked();
    remaining_ = raw_ ? *hp_->content_length() : 0;
    if (!raw_) {
      bp_.emplace(std::move(*hp_));
      bp_->body_limit(cap);
    }
    auto go = [self = shared_from_this()] { self->raw_ ? self->read_raw_leftover() : self->read_chunk(); };
    if (expect_continue) {
      auto cont = std::make_shared<http::response<http::empty_body>>(http::status::continue_, 11);
      http::async_write(stream_, *cont, [self = shared_from_this(), cont, go](beast::error_code ec, std::size_t) {
        if (ec) return self->drop_stream();
        go();
      });
      return;
    }
    go();
  }

  bool sink(const char* p, std::size_t n) {
    for (std::size_t left = n; left > 0;) {
      const ssize_t w = ::write(fd_, p, left);
      if (w < 0) {
        if (errno == EINTR) continue;
        return false;
      }
      p += w, left -= static_cast<std::size_t>(w);
    }
    EVP_DigestUpdate(sha_, p - n, n);
    // Start writeback every 64 MiB so the final fsync does not wait for the whole body.
    const std::uint64_t before = bytes_;
    bytes_ += n;
    if ((before >> 26) != (bytes_ >> 26)) ::sync_file_range(fd_, static_cast<off64_t>((before >> 26) << 26), 1 << 26, SYNC_FILE_RANGE_WRITE);
    return true;
  }

  void read_raw_leftover() {
    // Body bytes that arrived with the header.
    const std::size_t have = std::min<std::uint64_t>(buf_.size(), remaining_);
    if (have > 0) {
      if (!sink(static_cast<const char*>(buf_.data().data()), have)) {
        drop_stream();
        return send(problem(http::status::insufficient_storage, "storage", "Cannot store the body", std::strerror(errno)), false);
      }
      buf_.consume(have);
      remaining_ -= have;
    }
    read_raw();
  }

  void read_raw() {
    if (remaining_ == 0) {
      try {
        finish_stream();
      } catch (const StoreUnavailable& e) {
        drop_stream();
        send(unavailable(e.what()), false);
      } catch (const std::exception& e) {
        drop_stream();
        send(problem(http::status::internal_server_error, "internal", "Internal error", e.what()), false);
      }
      return;
    }
    stream_.expires_after(std::chrono::seconds(app_.cfg.read_timeout_s));
    stream_.async_read_some(asio::buffer(chunk_.data(), std::min<std::uint64_t>(chunk_.size(), remaining_)),
                            [self = shared_from_this()](beast::error_code ec, std::size_t n) {
                              if (ec) return self->drop_stream();  // client went away or stalled: nothing is kept
                              if (!self->sink(self->chunk_.data(), n)) {
                                self->drop_stream();
                                return self->send(problem(http::status::insufficient_storage, "storage", "Cannot store the body", std::strerror(errno)), false);
                              }
                              self->remaining_ -= n;
                              self->read_raw();
                            });
  }

  void read_chunk() {
    bp_->get().body().data = chunk_.data();
    bp_->get().body().size = chunk_.size();
    stream_.expires_after(std::chrono::seconds(app_.cfg.read_timeout_s));
    http::async_read_some(stream_, buf_, *bp_, beast::bind_front_handler(&Session::on_chunk, shared_from_this()));
  }

  void on_chunk(beast::error_code ec, std::size_t) {
    if (ec == http::error::need_buffer) ec = {};
    const std::size_t got = chunk_.size() - bp_->get().body().size;
    if (got > 0 && !ec && !sink(chunk_.data(), got)) {
      drop_stream();
      return send(problem(http::status::insufficient_storage, "storage", "Cannot store the body", std::strerror(errno)), false);
    }
    if (ec == http::error::body_limit || bytes_ > (app_.cfg.max_upload_mb << 20)) {
      drop_stream();
      return send(problem(http::status::payload_too_large, "body-too-large", "Upload too large",
                          "the body exceeds max_upload_mb = " + std::to_string(app_.cfg.max_upload_mb)), false);
    }
    if (ec) return drop_stream();  // client went away or stalled: nothing is kept
    if (!bp_->is_done()) return read_chunk();
    try {
      finish_stream();
    } catch (const StoreUnavailable& e) {
      drop_stream();
      send(unavailable(e.what()), false);
    } catch (const std::exception& e) {
      drop_stream();
      send(problem(http::status::internal_server_error, "internal", "Internal error", e.what()), false);
    }
  }

  void finish_stream() {
    ::fsync(fd_);
    ::close(fd_);
    fd_ = -1;
    unsigned char md[EVP_MAX_MD_SIZE];
    unsigned int n = 0;
    EVP_DigestFinal_ex(sha_, md, &n);
    EVP_MD_CTX_free(sha_);
    sha_ = nullptr;
    const std::string digest = hex_digest(md, n);
    const bool keep = keep_alive_;
    if (sink_ == Sink::upload) {
      Upload u{random_id("u_"), tenant_, digest, now_iso8601(), bytes_};
      const fs::path final_path = app_.data / "uploads" / u.id;
      fs::rename(tmp_, final_path);
      tmp_.clear();
      app_.store->add_upload(u);  // the file is in place before the row that points to it
      Reply r = json_reply(http::status::created, {{"id", u.id}, {"bytes", u.bytes}, {"sha256", u.sha256}, {"created", u.created}});
      r.headers.push_back({"Location", "/v1/uploads/" + u.id});
      return send(r, keep);
    }
    // A bundle: unpack into the new job's input folder.
    const std::string archive = tmp_;
    const std::string id = random_id("j_");
    Reply r;
    try {
      r = create_job(
          app_, tenant_, idem_, id, json::object(),
          [&](const fs::path& input) {
            extract_bundle(archive, input.string(), app_.cfg.max_upload_mb << 20, app_.cfg.bundle_max_entries);
            if (!fs::is_regular_file(input / "scans.json")) throw InputError("bundle: no scans.json at the top level");
          },
          true);
    } catch (const StoreUnavailable& e) {
      r = unavailable(e.what());
    } catch (const std::exception& e) {
      r = problem(http::status::internal_server_error, "internal", "Internal error", e.what());
    }
    drop_stream();
    send(r, keep);
  }

  // ----- everything else -----
  void handle(const std::string& path, const std::string& query, const std::string& tenant) {
    auto& req = sp_->get();
    const auto verb = req.method();
    const bool keep = req.keep_alive();
    route_ = path;
    const std::string allow = allowed_methods(path);
    if (!allow.empty() && allow.find(std::string(req.method_string())) == std::string::npos) {
      route_ = "unknown";
      Reply r = problem(http::status::method_not_allowed, "method-not-allowed", "Method not allowed", method_ + " " + path + ": allowed " + allow);
      r.headers.push_back({"Allow", allow});
      return send(r, keep);
    }
    if (path == "/healthz" && verb == http::verb::get) return send(json_reply(http::status::ok, {{"status", "ok"}}), keep);
    if (path == "/readyz" && verb == http::verb::get) {
      const bool ok = !app_.stopping && app_.store->healthy() && ::access(app_.tmp.c_str(), W_OK) == 0;
      return send(ok ? json_reply(http::status::ok, {{"status", "ready"}})
                     : problem(http::status::service_unavailable, "not-ready", "Not ready", app_.stopping ? "shutting down" : "database or data folder unusable"),
                  keep);
    }
    if (path == "/metrics" && verb == http::verb::get) {
      Reply r;
      r.content_type = "text/plain; version=0.0.4";
      r.body = app_.metrics.text(*app_.store);
      return send(r, keep);
    }
    if (verb == http::verb::get && !is_api_path(path))
      if (auto st = static_get(path, sv(req[http::field::if_none_match]), sv(req[http::field::accept_encoding]))) {
        route_ = path == "/openapi.json"                ? path
                 : path.rfind("/ui/", 0) == 0         ? "/ui/{path}"
                 : path.rfind("/schemas/", 0) == 0    ? "/schemas/{name}"
                                                      : "/";
        Reply r;
        r.status = static_cast<http::status>(st->status);
        r.content_type = st->content_type;
        r.body.assign(st->body.data(), st->body.size());
        r.headers = std::move(st->headers);
        return send(std::move(r), keep);
      }
    if (path == "/v1/jobs" && verb == http::verb::post) {
      route_ = "/v1/jobs";
      return send(create_job_from_json(app_, tenant, std::string(req["Idempotency-Key"]), req.body()), keep);
    }
    if (path == "/v1/jobs" && verb == http::verb::get) return send(conditional(list_jobs(tenant, query), req), keep);
    const std::string pre = "/v1/jobs/";
    if (path.rfind(pre, 0) == 0) {
      std::string rest = path.substr(pre.size());
      const auto slash = rest.find('/');
      const std::string id = rest.substr(0, slash), sub = slash == std::string::npos ? "" : rest.substr(slash + 1);
      auto j = app_.store->job_cached(tenant, id);  // another tenant's job is simply not there
      if (!j) {
        route_ = "/v1/jobs/{id}";
        return send(problem(http::status::not_found, "not-found", "No such job", "no job '" + id + "'"), keep);
      }
      if (sub.empty() && verb == http::verb::get) {
        route_ = "/v1/jobs/{id}";
        Reply r;
        r.body = app_.rendered(*j);
        return send(conditional(std::move(r), req), keep);
      }
      if (sub == "retry" && verb == http::verb::post) {
        route_ = "/v1/jobs/{id}/retry";
        return send(retry_job(app_, tenant, *j), keep);
      }
      if (sub.empty() && verb == http::verb::delete_) {
        route_ = "/v1/jobs/{id}";
        auto prev = app_.store->dismiss(tenant, id);
        if (prev && *prev == "running") app_.runner->cancel(id);
        return send(json_reply(http::status::ok, job_json(*app_.store->job(tenant, id))), keep);
      }
      if (sub == "results" && verb == http::verb::get) {
        route_ = "/v1/jobs/{id}/results";
        if (j->status != "successful")
          return send(problem(http::status::not_found, "result-not-ready", "No results yet",
                              "job " + id + " is " + j->status + (j->error.empty() ? "" : ": " + j->error)), keep);
        return send_artifact(*j, "model.json", req, keep);
      }
      if (sub.rfind("artifacts/", 0) == 0 && verb == http::verb::get) {
        route_ = "/v1/jobs/{id}/artifacts/{name}";
        return send_artifact(*j, sub.substr(10), req, keep);
      }
    }
    route_ = "unknown";
    return send(problem(http::status::not_found, "not-found", "No such route", method_ + " " + path), keep);
  }

  // Status polling: an ETag from the body, and 304 without one when it has not changed.
  static Reply conditional(Reply r, const http::request<http::string_body>& req) {
    if (r.status != http::status::ok) return r;
    const std::string etag = "\"" + sha256_hex(r.body).substr(0, 32) + "\"";
    r.headers.push_back({"ETag", etag});
    r.headers.push_back({"Cache-Control", "no-cache"});
    const std::string inm(req[http::field::if_none_match]);
    if (!inm.empty() && (inm == "*" || inm.find(etag) != std::string::npos)) {
      r.status = http::status::not_modified;
      r.body.clear();
    }
    return r;
  }

  Reply list_jobs(const std::string& tenant, const std::string& query) {
    route_ = "/v1/jobs";
    auto q = parse_query(query);
    const std::string status = q.count("status") ? q["status"] : "";
    static const std::set<std::string> known = {"", "accepted", "running", "successful", "failed", "dismissed"};
    if (!known.count(status)) return problem(http::status::bad_request, "invalid-query", "Invalid status filter", "status = '" + status + "': must be accepted, running, successful, failed or dismissed");
    int limit = 20;
    std::int64_t cursor = 0;
    try {
      if (q.count("limit")) limit = std::stoi(q["limit"]);
      if (q.count("cursor") && !q["cursor"].empty()) cursor = std::stoll(q["cursor"]);
    } catch (const std::exception&) {
      return problem(http::status::bad_request, "invalid-query", "Invalid paging", "limit and cursor must be integers");
    }
    if (limit < 1 || limit > 100) return problem(http::status::bad_request, "invalid-query", "Invalid limit", "limit = " + std::to_string(limit) + ": must be 1-100");
    auto jobs = app_.store->list(tenant, status, limit + 1, cursor);
    json items = json::array();
    for (int k = 0; k < static_cast<int>(jobs.size()) && k < limit; ++k) items.push_back(job_json(jobs[k]));
    json next = static_cast<int>(jobs.size()) > limit ? json(std::to_string(jobs[limit - 1].seq)) : json(nullptr);
    return json_reply(http::status::ok, {{"items", items}, {"next_cursor", next}});
  }

  void send_artifact(const Job& j, const std::string& name, const http::request<http::string_body>& req, bool keep) {
    // Only names the job listed: never a path built from the request.
    const json* art = nullptr;
    if (j.status == "successful")
      for (auto& a : j.artifacts)
        if (a["name"] == name) art = &a;
    if (!art) return send(problem(http::status::not_found, "not-found", "No such artifact", "job " + j.id + " has no artifact '" + name + "'"), keep);
    const std::string path = (fs::path(app_.runner->job_dir(j.id)) / art->value("dir", "out") / name).string();
    const std::string etag = "\"" + (*art)["sha256"].get<std::string>() + "\"";
    const std::string ctype = (*art)["content_type"];
    if (std::string(req[http::field::if_none_match]) == etag) {
      Reply r;
      r.status = http::status::not_modified;
      r.headers.push_back({"ETag", etag});
      return send(r, keep);
    }
    const std::uint64_t size = (*art)["bytes"];
    const std::string range(req[http::field::range]);
    if (!range.empty() && range.rfind("bytes=", 0) == 0 && range.find(',') == std::string::npos) {
      std::uint64_t a = 0, b = size ? size - 1 : 0;
      const std::string spec = range.substr(6);
      const auto dash = spec.find('-');
      bool ok = dash != std::string::npos;
      try {
        if (ok && dash == 0) {  // suffix: the last N bytes
          const std::uint64_t nlast = std::stoull(spec.substr(1));
          a = nlast >= size ? 0 : size - nlast;
        } else if (ok) {
          a = std::stoull(spec.substr(0, dash));
          if (dash + 1 < spec.size()) b = std::min<std::uint64_t>(std::stoull(spec.substr(dash + 1)), size - 1);
        }
      } catch (const std::exception&) {
        ok = false;
      }
      if (ok && (a >= size || a > b)) {
        Reply r = problem(http::status::range_not_satisfiable, "range", "Range not satisfiable", range + " of " + std::to_string(size) + " bytes");
        r.headers.push_back({"Content-Range", "bytes */" + std::to_string(size)});
        return send(r, keep);
      }
      if (ok) {
        b = std::min<std::uint64_t>(b, a + (64ull << 20) - 1);  // a range answer is at most 64 MiB
        std::ifstream f(path, std::ios::binary);
        f.seekg(static_cast<std::streamoff>(a));
        Reply r;
        r.status = http::status::partial_content;
        r.content_type = ctype;
        r.body.resize(b - a + 1);
        f.read(r.body.data(), static_cast<std::streamsize>(r.body.size()));
        r.headers.push_back({"Content-Range", "bytes " + std::to_string(a) + "-" + std::to_string(b) + "/" + std::to_string(size)});
        r.headers.push_back({"ETag", etag});
        r.headers.push_back({"Accept-Ranges", "bytes"});
        return send(r, keep);
      }
    }
    auto res = std::make_shared<http::response<http::file_body>>(http::status::ok, 11);
    beast::error_code ec;
    res->body().open(path.c_str(), beast::file_mode::scan, ec);
    if (ec) return send(problem(http::status::internal_server_error, "storage", "Artifact unreadable", ec.message()), keep);
    res->set(http::field::server, "roomtrace");
    res->set(http::field::content_type, ctype);
    res->set(http::field::etag, etag);
    res->set(http::field::accept_ranges, "bytes");
    res->prepare_payload();
    write(res, keep);
  }
};

}  // namespace

int serve(const ServerConfig& cfg_in) {
  ServerConfig cfg = cfg_in;
  cfg.check();
  App app;
  app.cfg = cfg;
  app.data = fs::absolute(cfg.data_dir);
  for (const char* d : {"uploads", "jobs", "tmp", "nodes"}) fs::create_directories(app.data / d);
  // Several daemons may share the data folder: each holds a slot (a locked file) while it
  // lives. A slot's owner name is reused by the next daemon that takes it, so jobs still
  // leased to it are a dead predecessor's and go back to the queue at once; another live
  // daemon's jobs keep their leases.
  int slot = 0, slot_fd = -1;
  for (;; ++slot) {
    const std::string f = (app.data / "nodes" / ("slot-" + std::to_string(slot) + ".lock")).string();
    slot_fd = ::open(f.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (slot_fd < 0) throw std::runtime_error(f + ": " + std::strerror(errno));
    if (::flock(slot_fd, LOCK_EX | LOCK_NB) == 0) break;
    ::close(slot_fd);
    if (slot > 1000) throw std::runtime_error("more than 1000 daemons on " + app.data.string() + "?");
  }
  char host[256] = "localhost";
  ::gethostname(host, sizeof host - 1);
  const std::string owner = std::string(host) + "/" + std::to_string(slot);
  app.tmp = app.data / "tmp" / std::to_string(slot);
  fs::create_directories(app.tmp);
  for (auto& e : fs::directory_iterator(app.tmp)) fs::remove_all(e.path());  // bodies cut off by a crash of this slot's daemon
  app.store = open_store(cfg.store, (app.data / "roomtrace.db").string());
  app.store->set_cache_ttl_ms(cfg.status_cache_ms);
  int requeued = app.store->requeue_owner(owner);
  // Other free slots on this host: their daemons are gone too (held while we requeue, so no
  // daemon can start on one meanwhile).
  for (auto& e : fs::directory_iterator(app.data / "nodes")) {
    const std::string n = e.path().filename().string();
    if (n.rfind("slot-", 0) != 0 || n == "slot-" + std::to_string(slot) + ".lock") continue;
    const int fd = ::open(e.path().c_str(), O_RDWR | O_CLOEXEC);
    if (fd < 0) continue;
    if (::flock(fd, LOCK_EX | LOCK_NB) == 0) requeued += app.store->requeue_owner(std::string(host) + "/" + n.substr(5, n.size() - 10));
    ::close(fd);
  }
  std::string binary = cfg.binary.empty() ? fs::read_symlink("/proc/self/exe").string() : cfg.binary;
  app.runner = std::make_unique<Runner>(*app.store, app.metrics, cfg, binary, owner);
  app.store->listen([&app] { app.runner->notify(); });

  asio::io_context ioc(cfg.io_threads);
  tcp::acceptor acceptor(ioc);
  const tcp::endpoint ep(asio::ip::make_address(cfg.host()), cfg.port());
  acceptor.open(ep.protocol());
  acceptor.set_option(asio::socket_base::reuse_address(true));
  acceptor.bind(ep);
  acceptor.listen(asio::socket_base::max_listen_connections);
  const auto bound = acceptor.local_endpoint();
  std::cerr << "roomtrace serve: data " << app.data.string() << ", store " << app.store->kind() << ", node " << owner << ", " << requeued
            << " interrupted job(s) requeued\n";
  std::cerr << "roomtrace serve: listening on http://" << bound.address().to_string() << ":" << bound.port() << "\n" << std::flush;
  app.runner->start();

  std::function<void()> do_accept = [&] {
    acceptor.async_accept(asio::make_strand(ioc), [&](beast::error_code ec, tcp::socket s) {
      if (ec) {
        if (!acceptor.is_open()) return;
      } else {
        std::make_shared<Session>(std::move(s), app)->start();
      }
      do_accept();
    });
  };
  do_accept();

  std::thread stopper;
  asio::signal_set signals(ioc, SIGTERM, SIGINT);
  signals.async_wait([&](beast::error_code, int sig) {
    std::cerr << "roomtrace serve: signal " << sig << ", shutting down\n" << std::flush;
    app.stopping = true;
    beast::error_code ig;
    acceptor.close(ig);
    // Running jobs are stopped and go back to the queue; the next start runs them again.
    stopper = std::thread([&] {
      app.runner->stop();
      ioc.stop();
    });
  });
  std::vector<std::thread> io;
  for (int k = 1; k < cfg.io_threads; ++k) io.emplace_back([&] { ioc.run(); });
  ioc.run();
  for (auto& t : io) t.join();
  if (stopper.joinable()) stopper.join();
  app.runner->stop();
  app.store.reset();  // its listener thread calls into the runner: gone before the runner is
  ::close(slot_fd);
  std::cerr << "roomtrace serve: stopped\n";
  return 0;
}

}  // namespace roomtrace::server
