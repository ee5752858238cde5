#include "server/config.hpp"

#include <openssl/evp.h>

#include <boost/asio/ip/address.hpp>
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "pipeline/core/error.hpp"
#include "pipeline/core/json_fields.hpp"
#include "pipeline/job/job.hpp"
#include "server/store.hpp"

namespace roomtrace::server {

std::string hex_digest(const unsigned char* md, unsigned n) {
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (unsigned i = 0; i < n; ++i) out += hex[md[i] >> 4], out += hex[md[i] & 15];
  return out;
}

std::string sha256_hex(const std::string& data) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  EVP_Digest(data.data(), data.size(), md, &n, EVP_sha256(), nullptr);
  return hex_digest(md, n);
}

std::string ServerConfig::callback_secret_of(const std::string& tenant) const {
  if (tokens.empty()) return tenant == "default" ? callback_secret : "";
  for (const auto& t : tokens)
    if (t.tenant == tenant && !t.callback_secret.empty()) return t.callback_secret;
  return "";
}

std::string ServerConfig::host() const { return listen.substr(0, listen.rfind(':')); }
unsigned short ServerConfig::port() const { return static_cast<unsigned short>(std::stoi(listen.substr(listen.rfind(':') + 1))); }

void ServerConfig::check() const {
  auto bad = [](const std::string& f, const std::string& v, const std::string& rule) {
    throw OptionError("server config: " + f + " = " + v + ": " + rule);
  };
  const auto colon = listen.rfind(':');
  if (colon == std::string::npos || colon == 0) bad("listen", "\"" + listen + "\"", "must be ADDR:PORT, e.g. 127.0.0.1:8080");
  boost::system::error_code ec;
  const auto addr = boost::asio::ip::make_address(host(), ec);
  if (ec) bad("listen", "\"" + listen + "\"", "the address is not an IP address");
  try {
    const int p = std::stoi(listen.substr(colon + 1));
    if (p < 0 || p > 65535) throw std::out_of_range("port");
  } catch (const std::exception&) {
    bad("listen", "\"" + listen + "\"", "the port must be 0-65535");
  }
  if (tokens.empty() && !addr.is_loopback())
    bad("listen", "\"" + listen + "\"", "without tokens the daemon listens on loopback only; add tokens to the config or listen on 127.0.0.1");
  if (data_dir.empty()) bad("data_dir", "\"\"", "must not be empty");
  if (!store.empty() && store.rfind("sqlite:", 0) != 0 && store.rfind("postgresql://", 0) != 0 && store.rfind("postgres://", 0) != 0)
    bad("store", "\"" + redact_conninfo(store) + "\"", "must be postgresql://USER@HOST:PORT/DB, sqlite:PATH or empty (SQLite in data_dir)");
  if (!(lease_s >= 1 && lease_s <= 3600)) bad("lease_s", std::to_string(lease_s), "must be 1-3600 s");
  if (!(callback_backoff_s > 0 && callback_backoff_s <= 600)) bad("callback_backoff_s", std::to_string(callback_backoff_s), "must be in (0, 600] s");
  if (callback_max_attempts < 1) bad("callback_max_attempts", std::to_string(callback_max_attempts), "must be >= 1");
  if (callback_timeout_s < 1) bad("callback_timeout_s", std::to_string(callback_timeout_s), "must be >= 1");
  if (status_cache_ms < 0 || status_cache_ms > 60000) bad("status_cache_ms", std::to_string(status_cache_ms), "must be 0-60000 ms");
  if (workers < 0) bad("workers", std::to_string(workers), "must be >= 0 (0 = one per 2 cores)");
  if (job_threads < 0) bad("job_threads", std::to_string(job_threads), "must be >= 0 (0 = all cores)");
  if (job_nice < 0 || job_nice > 19) bad("job_nice", std::to_string(job_nice), "must be 0-19 (0 = the daemon's own priority)");
  if (progress_interval_ms < 1 || progress_interval_ms > 60000) bad("progress_interval_ms", std::to_string(progress_interval_ms), "must be 1-60000 ms");
  if (io_threads < 1) bad("io_threads", std::to_string(io_threads), "must be >= 1");
  if (max_upload_mb < 1) bad("max_upload_mb", std::to_string(max_upload_mb), "must be >= 1");
  if (max_json_kb < 1) bad("max_json_kb", std::to_string(max_json_kb), "must be >= 1");
  if (header_limit_kb < 1) bad("header_limit_kb", std::to_string(header_limit_kb), "must be >= 1");
  if (max_queue < 1) bad("max_queue", std::to_string(max_queue), "must be >= 1");
  if (job_timeout_s < 1) bad("job_timeout_s", std::to_string(job_timeout_s), "must be >= 1");
  if (read_timeout_s < 1) bad("read_timeout_s", std::to_string(read_timeout_s), "must be >= 1");
  if (idle_timeout_s < 1) bad("idle_timeout_s", std::to_string(idle_timeout_s), "must be >= 1");
  if (bundle_max_entries < 1) bad("bundle_max_entries", std::to_string(bundle_max_entries), "must be >= 1");
  for (std::size_t k = 0; k < tokens.size(); ++k) {
    const auto& t = tokens[k];
    const std::string at = "tokens[" + std::to_string(k) + "]";
    if (t.tenant.empty()) bad(at + ".tenant", "\"\"", "must not be empty");
    if (t.sha256.size() != 64 || t.sha256.find_first_not_of("0123456789abcdef") != std::string::npos)
      bad(at + ".sha256", "\"" + t.sha256 + "\"", "must be 64 lower-case hex digits (sha256sum of the token)");
  }
}

ServerConfig load_config(const std::string& path) {
  ServerConfig c;
  nlohmann::json j = nlohmann::json::object();
  if (!path.empty()) j = load_json_file(path);
  const std::string where = path.empty() ? "config" : path;
  JsonFields f(j, where);
  f.get("listen", c.listen).get("data_dir", c.data_dir).get("workers", c.workers).get("job_threads", c.job_threads).get("job_nice", c.job_nice).get("progress_interval_ms", c.progress_interval_ms).get("io_threads", c.io_threads)
      .get("max_upload_mb", c.max_upload_mb).get("max_json_kb", c.max_json_kb).get("header_limit_kb", c.header_limit_kb)
      .get("max_queue", c.max_queue).get("job_timeout_s", c.job_timeout_s).get("job_memory_mb", c.job_memory_mb)
      .get("read_timeout_s", c.read_timeout_s).get("idle_timeout_s", c.idle_timeout_s)
      .get("bundle_max_entries", c.bundle_max_entries).get("binary", c.binary).get("store", c.store).get("lease_s", c.lease_s)
      .get("status_cache_ms", c.status_cache_ms).get("callback_secret", c.callback_secret).get("callbacks_allow_private", c.callbacks_allow_private)
      .get("callback_backoff_s", c.callback_backoff_s).get("callback_max_attempts", c.callback_max_attempts).get("callback_timeout_s", c.callback_timeout_s);
  f.known("tokens").finish();
  if (j.contains("tokens")) {
    if (!j["tokens"].is_array()) throw OptionError(where + ".tokens: expected an array");
    for (std::size_t k = 0; k < j["tokens"].size(); ++k) {
      Token t;
      JsonFields tf(j["tokens"][k], where + ".tokens[" + std::to_string(k) + "]");
      tf.get("tenant", t.tenant).get("sha256", t.sha256).get("callback_secret", t.callback_secret).finish();
      c.tokens.push_back(t);
    }
  }
  // Environment overrides: ROOMTRACE_LISTEN, ROOMTRACE_DATA_DIR, ROOMTRACE_WORKERS, ...
  auto env = [](const char* name) -> const char* { return std::getenv(name); };
  auto num = [&](const char* name, auto& v) {
    if (const char* e = env(name)) {
      try {
        std::size_t used = 0;
        const long long x = std::stoll(e, &used);
        if (used != std::string(e).size()) throw std::invalid_argument("trailing characters");
        v = static_cast<std::remove_reference_t<decltype(v)>>(x);
      } catch (const std::exception&) {
        throw OptionError(std::string(name) + " = \"" + e + "\": expected an integer");
      }
    }
  };
  if (const char* e = env("ROOMTRACE_LISTEN")) c.listen = e;
  if (const char* e = env("ROOMTRACE_DATA_DIR")) c.data_dir = e;
  if (const char* e = env("ROOMTRACE_STORE")) c.store = e;
  if (const char* e = env("ROOMTRACE_CALLBACK_SECRET")) c.callback_secret = e;
  num("ROOMTRACE_WORKERS", c.workers);
  num("ROOMTRACE_JOB_THREADS", c.job_threads);
  num("ROOMTRACE_JOB_NICE", c.job_nice);
  num("ROOMTRACE_PROGRESS_INTERVAL_MS", c.progress_interval_ms);
  num("ROOMTRACE_IO_THREADS", c.io_threads);
  num("ROOMTRACE_MAX_UPLOAD_MB", c.max_upload_mb);
  num("ROOMTRACE_MAX_QUEUE", c.max_queue);
  num("ROOMTRACE_JOB_TIMEOUT_S", c.job_timeout_s);
  num("ROOMTRACE_JOB_MEMORY_MB", c.job_memory_mb);
  num("ROOMTRACE_READ_TIMEOUT_S", c.read_timeout_s);
  num("ROOMTRACE_IDLE_TIMEOUT_S", c.idle_timeout_s);
  num("ROOMTRACE_LEASE_S", c.lease_s);
  return c;
}

}  // namespace roomtrace::server
