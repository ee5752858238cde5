#pragma once
// A real `roomtrace serve` process on a free port for the integration tests, and a Boost.Beast
// HTTP client for it.
#include <gtest/gtest.h>
#include <openssl/evp.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <utility>  // asio 1.74 uses std::exchange without including it

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>

namespace rt_daemon {
namespace fs = std::filesystem;
namespace beast = boost::beast;
namespace http = beast::http;
namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using nlohmann::json;

inline std::string sha256(const std::string& data) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  EVP_Digest(data.data(), data.size(), md, &n, EVP_sha256(), nullptr);
  std::string out;
  static const char* hex = "0123456789abcdef";
  for (unsigned i = 0; i < n; ++i) out += hex[md[i] >> 4], out += hex[md[i] & 15];
  return out;
}

inline std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

inline int sh(const std::string& cmd) { return std::system(cmd.c_str()); }


struct Response {
  int status = 0;
  std::map<std::string, std::string> headers;
  std::string body;
  json js() const { return json::parse(body, nullptr, false); }
};

// Removes a test's folder when it goes out of scope.
struct RemoveAtEnd {
  std::string path;
  ~RemoveAtEnd() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

class Daemon {
 public:
  // Daemons sharing one data folder need a tag each (their config and log files).
  explicit Daemon(json config = json::object(), std::string data = "", std::string tag = "") : tag_(std::move(tag)) {
    if (data.empty()) {
      char tmpl[] = "/tmp/roomtrace-server-XXXXXX";
      data_ = mkdtemp(tmpl);
      owns_ = true;
    } else {
      data_ = data;
    }
    config_ = config;
    start();
  }
  ~Daemon() {
    stop(SIGKILL);
    std::error_code ec;
    if (owns_) fs::remove_all(data_, ec);
    fs::remove(data_ + tag_ + ".config.json", ec);  // beside the data folder: not removed with it
    for (int k = 1; k <= starts_; ++k) fs::remove(data_ + tag_ + ".log." + std::to_string(k), ec);
  }
  void start() {
    const std::string cfg = data_ + tag_ + ".config.json";
    std::ofstream(cfg) << config_.dump();
    log_ = data_ + tag_ + ".log." + std::to_string(++starts_);
    pid_ = fork();
    if (pid_ == 0) {
      freopen(log_.c_str(), "w", stderr);
      execl(ROOMTRACE_BIN, ROOMTRACE_BIN, "serve", "--config", cfg.c_str(), "--listen", "127.0.0.1:0", "--data", (data_ + "/d").c_str(), nullptr);
      _exit(127);
    }
    for (int i = 0; i < 400 && port_ == 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
      const std::string l = slurp(log_);
      const auto at = l.find("listening on http://127.0.0.1:");
      if (at != std::string::npos) port_ = std::stoi(l.substr(at + 30));
    }
    ASSERT_NE(port_, 0) << slurp(log_);
  }
  // Sends sig and waits; returns the exit code (or 128 + signal).
  int stop(int sig) {
    if (pid_ <= 0) return -1;
    kill(pid_, sig);
    int st = 0;
    waitpid(pid_, &st, 0);
    pid_ = -1, port_ = 0;
    return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
  }
  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  // The daemon's lease owner name ("HOST/SLOT"), from its start line.
  std::string node() const {
    const std::string l = slurp(log_);
    const auto at = l.find(", node ");
    if (at == std::string::npos) return "";
    return l.substr(at + 7, l.find(',', at + 7) - at - 7);
  }
  const std::string& data() const { return data_; }
  std::string log() const { return slurp(log_); }

  Response request(http::verb method, const std::string& target, const std::string& body = "",
                   const std::map<std::string, std::string>& headers = {}) const {
    asio::io_context ioc;
    beast::tcp_stream s(ioc);
    s.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port_)));
    http::request<http::string_body> req(method, target, 11);
    req.set(http::field::host, "127.0.0.1");
    for (auto& [k, v] : headers) req.set(k, v);
    if (!body.empty() || method == http::verb::post) {
      req.body() = body;
      req.prepare_payload();
    }
    beast::flat_buffer buf;
    beast::error_code ec;
    http::request_serializer<http::string_body> sr(req);
    auto parser = std::make_unique<http::response_parser<http::string_body>>();
    parser->body_limit(1ull << 32);
    if (headers.count("Expect")) {
      // Like curl: the header alone, then the body only after "100 Continue".
      http::write_header(s, sr, ec);
      http::read(s, buf, *parser, ec);
      if (!ec && parser->get().result() == http::status::continue_) {
        parser = std::make_unique<http::response_parser<http::string_body>>();
        parser->body_limit(1ull << 32);
        http::write(s, sr, ec);
        http::read(s, buf, *parser, ec);
      }
    } else {
      http::write(s, sr, ec);  // a server may answer (413, 401) before the whole body went out
      ec = {};
      http::read(s, buf, *parser, ec);
    }
    auto& p = *parser;
    Response r;
    if (ec) return r;
    r.status = static_cast<int>(p.get().result_int());
    for (auto& f : p.get()) r.headers[std::string(f.name_string())] = std::string(f.value());
    r.body = p.get().body();
    return r;
  }
  Response get(const std::string& t, const std::map<std::string, std::string>& h = {}) const { return request(http::verb::get, t, "", h); }
  Response post(const std::string& t, const std::string& body, const std::map<std::string, std::string>& h) const {
    return request(http::verb::post, t, body, h);
  }
  std::string upload(const std::string& file, const std::map<std::string, std::string>& h = {}) const {
    auto hh = h;
    hh["Content-Type"] = "application/octet-stream";
    Response r = post("/v1/uploads", slurp(file), hh);
    EXPECT_EQ(r.status, 201) << r.body;
    return r.js().value("id", "");
  }
  std::string job(const std::string& upload, const json& origin, const std::map<std::string, std::string>& h = {}, json options = json::object()) const {
    auto hh = h;
    hh["Content-Type"] = "application/json";
    json req = {{"scans", {{{"upload", upload}, {"origin", origin}}}}};
    if (!options.empty()) req["options"] = options;
    Response r = post("/v1/jobs", req.dump(), hh);
    EXPECT_EQ(r.status, 201) << r.body;
    return r.js().value("id", "");
  }
  json wait(const std::string& id, const std::set<std::string>& until, const std::map<std::string, std::string>& h = {}, int seconds = 600) const {
    json j;
    for (int i = 0; i < seconds * 50; ++i) {
      Response r = get("/v1/jobs/" + id, h);
      j = r.js();
      if (r.status == 200 && until.count(j["status"])) return j;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ADD_FAILURE() << "job " << id << " never reached the state; last: " << j.dump();
    return j;
  }

 private:
  std::string tag_, data_, log_;
  json config_;
  bool owns_ = false;
  int starts_ = 0;
  pid_t pid_ = -1;
  int port_ = 0;
};

}  // namespace rt_daemon
