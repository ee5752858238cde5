#include "server/callbacks.hpp"

#include <openssl/hmac.h>

#include <utility>  // asio 1.74 uses std::exchange without including it

#include <boost/asio.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <chrono>
#include <cmath>

namespace roomtrace::server {
namespace beast = boost::beast;
namespace http = beast::http;
namespace asio = boost::asio;
using tcp = asio::ip::tcp;

namespace {

struct Uri {
  std::string scheme, host, port, target;
};

std::optional<Uri> parse_uri(const std::string& s, std::string& why) {
  Uri u;
  const auto colon = s.find("://");
  if (colon == std::string::npos) return why = "not an absolute URI", std::nullopt;
  u.scheme = s.substr(0, colon);
  for (auto& c : u.scheme) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (u.scheme != "http" && u.scheme != "https") return why = "only http and https callbacks", std::nullopt;
  std::string rest = s.substr(colon + 3);
  const auto slash = rest.find_first_of("/?#");
  std::string authority = rest.substr(0, slash);
  u.target = slash == std::string::npos ? "/" : rest.substr(slash);
  if (u.target[0] != '/') u.target = "/" + u.target;
  if (const auto hash = u.target.find('#'); hash != std::string::npos) u.target.erase(hash);
  if (authority.find('@') != std::string::npos) return why = "credentials in the URI are not allowed", std::nullopt;
  if (!authority.empty() && authority[0] == '[') {
    const auto close = authority.find(']');
    if (close == std::string::npos) return why = "bad IPv6 literal", std::nullopt;
    u.host = authority.substr(1, close - 1);
    if (close + 1 < authority.size() && authority[close + 1] == ':') u.port = authority.substr(close + 2);
  } else {
    const auto pc = authority.rfind(':');
    u.host = authority.substr(0, pc);
    if (pc != std::string::npos) u.port = authority.substr(pc + 1);
  }
  if (u.host.empty()) return why = "no host", std::nullopt;
  if (u.port.empty()) u.port = u.scheme == "https" ? "443" : "80";
  if (u.port.find_first_not_of("0123456789") != std::string::npos || u.port.size() > 5) return why = "bad port", std::nullopt;
  return u;
}

bool is_private(const asio::ip::address& a) {
  if (a.is_loopback() || a.is_unspecified() || a.is_multicast()) return true;
  if (a.is_v4()) {
    const auto b = a.to_v4().to_bytes();
    return b[0] == 169 && b[1] == 254;  // link-local (cloud metadata endpoints live here)
  }
  const auto v6 = a.to_v6();
  if (v6.is_link_local() || v6.is_site_local()) return true;
  if (v6.is_v4_mapped()) return is_private(asio::ip::make_address_v4(asio::ip::v4_mapped, v6));
  return false;
}

// The host's addresses that may be called; the reason in why when none.
std::vector<tcp::endpoint> resolve(const Uri& u, bool allow_private, std::string& why) {
  asio::io_context ioc;
  tcp::resolver r(ioc);
  boost::system::error_code ec;
  auto res = r.resolve(u.host, u.port, ec);
  if (ec) return why = "cannot resolve " + u.host + ": " + ec.message(), std::vector<tcp::endpoint>{};
  std::vector<tcp::endpoint> out;
  for (auto& e : res) {
    if (!allow_private && is_private(e.endpoint().address())) {
      why = u.host + " is a loopback or link-local address (" + e.endpoint().address().to_string() +
            "); the server config's callbacks_allow_private allows those";
      return {};  // one bad address refuses the name (no picking the safe one now, the bad one later)
    }
    out.push_back(e.endpoint());
  }
  if (out.empty()) why = "no address for " + u.host;
  return out;
}

double now_unix() { return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count(); }

}  // namespace

std::string check_callback_uri(const std::string& uri, bool allow_private) {
  std::string why;
  auto u = parse_uri(uri, why);
  if (!u) return why;
  resolve(*u, allow_private, why);
  return why;
}

std::string hmac_sha256_hex(const std::string& key, const std::string& data) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  HMAC(EVP_sha256(), key.data(), static_cast<int>(key.size()), reinterpret_cast<const unsigned char*>(data.data()), data.size(), md, &n);
  return hex_digest(md, n);
}

Notifier::Notifier(Store& store, const ServerConfig& cfg) : store_(store), cfg_(cfg) {}
Notifier::~Notifier() { stop(); }

void Notifier::start() { thread_ = std::thread([this] { loop(); }); }

void Notifier::stop() {
  {
    std::lock_guard<std::mutex> l(m_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void Notifier::loop() {
  for (;;) {
    std::vector<Callback> due;
    try {
      due = store_.due_callbacks(16, 2.0 * cfg_.callback_timeout_s + 5);
    } catch (const std::exception&) {
    }
    for (const auto& c : due) {
      std::string error;
      const int status = deliver(c, error);
      const bool ok = status >= 200 && status < 300;
      if (!ok && error.empty()) error = "HTTP " + std::to_string(status);
      const int attempt = c.attempts + 1;
      const double retry = ok || attempt >= cfg_.callback_max_attempts ? -1 : std::min(600.0, cfg_.callback_backoff_s * std::pow(2.0, attempt - 1));
      try {
        store_.callback_done(c, ok, status, ok ? "" : error, retry);
      } catch (const std::exception&) {
      }
    }
    std::unique_lock<std::mutex> l(m_);
    if (cv_.wait_for(l, std::chrono::milliseconds(due.empty() ? 250 : 0), [&] { return stopping_; })) return;
  }
}

int Notifier::deliver(const Callback& c, std::string& error) {
  const std::string secret = cfg_.callback_secret_of(c.tenant);
  if (secret.empty()) return error = "no callback_secret for tenant " + c.tenant, 0;
  auto u = parse_uri(c.uri, error);
  if (!u) return 0;
  // Resolved and checked again now (a name may point elsewhere than at submission).
  auto eps = resolve(*u, cfg_.callbacks_allow_private, error);
  if (eps.empty()) return 0;
  const std::string ts = std::to_string(static_cast<long long>(now_unix()));
  http::request<http::string_body> req(http::verb::post, u->target, 11);
  req.set(http::field::host, u->host);
  req.set(http::field::user_agent, "roomtrace");
  req.set(http::field::content_type, "application/json");
  req.set("X-Roomtrace-Event", c.event);
  req.set("X-Roomtrace-Delivery", std::to_string(c.seq));  // the same for every retry of one notification
  req.set("X-Roomtrace-Timestamp", ts);
  req.set("X-Roomtrace-Signature", "sha256=" + hmac_sha256_hex(secret, ts + "." + c.body));
  req.body() = c.body;
  req.prepare_payload();
  const auto timeout = std::chrono::seconds(cfg_.callback_timeout_s);
  try {
    asio::io_context ioc;
    beast::flat_buffer buf;
    http::response<http::string_body> res;
    beast::error_code ec;
    const auto done = [&](beast::error_code e, auto&&...) { ec = e; };
    const auto wait = [&] {
      ioc.run();
      ioc.restart();
      return !ec;
    };
    // Connect (TCP), then over `s` (plain or TLS) write the request and read the answer;
    // each step has its own timeout.
    const auto connect = [&](beast::tcp_stream& t) {
      t.expires_after(timeout);
      t.async_connect(eps, done);
      return wait();
    };
    const auto exchange = [&](auto& s) {
      beast::get_lowest_layer(s).expires_after(timeout);
      http::async_write(s, req, done);
      if (wait()) http::async_read(s, buf, res, done);
      return wait();
    };
    if (u->scheme == "http") {
      beast::tcp_stream s(ioc);
      if (!connect(s)) return error = "connect: " + ec.message(), 0;
      if (!exchange(s)) return error = ec.message(), 0;
    } else {
      asio::ssl::context ctx(asio::ssl::context::tls_client);
      ctx.set_default_verify_paths();
      ctx.set_verify_mode(asio::ssl::verify_peer);
      beast::ssl_stream<beast::tcp_stream> s(ioc, ctx);
      s.set_verify_callback(asio::ssl::host_name_verification(u->host));
      SSL_set_tlsext_host_name(s.native_handle(), u->host.c_str());
      if (!connect(beast::get_lowest_layer(s))) return error = "connect: " + ec.message(), 0;
      beast::get_lowest_layer(s).expires_after(timeout);
      s.async_handshake(asio::ssl::stream_base::client, done);
      if (!wait()) return error = "TLS: " + ec.message(), 0;
      if (!exchange(s)) return error = ec.message(), 0;
    }
    return static_cast<int>(res.result_int());
  } catch (const std::exception& e) {
    error = e.what();
    return 0;
  }
}

}  // namespace roomtrace::server
