// The transport: the listener and one session per connection (timeouts, size limits,
// bodies streamed to disk, files streamed out, keep-alive, two-phase shutdown). What a
// request means is server/router.cpp's business.
#include "server/http_server.hpp"

#include <fcntl.h>
#include <sys/file.h>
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
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <thread>

#include "server/router.hpp"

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

Reply problem(http::status s, const std::string& type, const std::string& title, const std::string& detail) {
  return server::problem(static_cast<int>(s), type, title, detail);
}

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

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
  Request req_;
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
    if (r.route != "unknown") route_ = r.route;
    if (!r.file.empty()) {
      auto res = std::make_shared<http::response<http::file_body>>(http::status::ok, 11);
      beast::error_code ec;
      res->body().open(r.file.c_str(), beast::file_mode::scan, ec);
      if (ec) return send(problem(http::status::internal_server_error, "storage", "Artifact unreadable", ec.message()), keep_alive);
      res->set(http::field::server, "roomtrace");
      res->set(http::field::content_type, r.content_type);
      for (auto& [k, v] : r.headers) res->set(k, v);
      res->prepare_payload();
      return write(res, keep_alive);
    }
    auto res = std::make_shared<http::response<http::string_body>>(static_cast<http::status>(r.status), 11);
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
    req_ = Request{};
    req_.method = method_;
    req_.path = target.substr(0, qpos), req_.query = qpos == std::string::npos ? "" : target.substr(qpos + 1);
    for (auto& f : req) {
      std::string name(f.name_string());
      for (auto& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      req_.headers[name] = std::string(f.value());
    }
    route_ = "unknown";
    if (auto early = check_header(app_, req_)) return send(std::move(*early), false);  // the body stays unread
    if (is_streamed(req_)) return start_stream(req_.path, req_.tenant);
    sp_.emplace(std::move(*hp_));
    sp_->body_limit(app_.cfg.max_json_kb * 1024);
    stream_.expires_after(std::chrono::seconds(app_.cfg.read_timeout_s));
    http::async_read(stream_, buf_, *sp_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec == http::error::body_limit) {
        self->route_ = self->req_.path;
        return self->send(problem(http::status::payload_too_large, "body-too-large", "Request body too large",
                                  "JSON bodies are limited to " + std::to_string(self->app_.cfg.max_json_kb) + " KiB"), false);
      }
      if (ec) return;
      const bool keep = self->sp_->get().keep_alive();
      self->req_.body = std::move(self->sp_->get().body());
      try {
        self->send(handle(self->app_, self->req_), keep);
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
    Reply r;
    if (sink_ == Sink::upload) {
      r = upload_received(app_, tenant_, tmp_, bytes_, digest);
      tmp_.clear();  // renamed into uploads/
      return send(r, keep);
    }
    try {
      r = bundle_received(app_, tenant_, idem_, tmp_);
    } catch (const StoreUnavailable& e) {
      r = unavailable(e.what());
    } catch (const std::exception& e) {
      r = problem(http::status::internal_server_error, "internal", "Internal error", e.what());
    }
    drop_stream();
    send(r, keep);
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
  app.store->render_status = status_body;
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
  app.runner->start();
  app.notifier = std::make_unique<Notifier>(*app.store, cfg);
  app.notifier->start();
  // Last, so "listening" means started: the runner's start-up sweep of interrupted runs'
  // spill files is done and logged by then (a client reading the log at "listening" raced it).
  std::cerr << "roomtrace serve: listening on http://" << bound.address().to_string() << ":" << bound.port() << "\n" << std::flush;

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
  app.notifier->stop();
  app.store.reset();  // its listener thread calls into the runner: gone before the runner is
  ::close(slot_fd);
  std::cerr << "roomtrace serve: stopped\n";
  return 0;
}

}  // namespace roomtrace::server
