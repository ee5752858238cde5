#pragma once
// Callbacks (OGC API - Processes `subscriber`): the delivery side of the outbox. A thread
// takes due notifications from the store (any daemon may), POSTs each to its URI signed
// with the tenant's secret, and records the outcome; failures retry with doubling delays.
//   X-Roomtrace-Timestamp: unix seconds
//   X-Roomtrace-Signature: sha256=HEX(HMAC-SHA256(secret, TIMESTAMP + "." + BODY))
// A receiver recomputes it and refuses a timestamp far from its clock (a replay).
#include <atomic>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>

#include "server/config.hpp"
#include "server/store.hpp"

namespace roomtrace::server {

// "" when the URI may be called back, else why not (scheme, host, a loopback or link-local
// address unless allow_private). Resolves the host name.
std::string check_callback_uri(const std::string& uri, bool allow_private);

std::string hmac_sha256_hex(const std::string& key, const std::string& data);

class Notifier {
 public:
  Notifier(Store& store, const ServerConfig& cfg);
  ~Notifier();
  void start();
  void stop();

 private:
  void loop();
  // The HTTP status (0 when none came back); error filled on failure.
  int deliver(const Callback& c, std::string& error);
  Store& store_;
  ServerConfig cfg_;
  std::thread thread_;
  std::mutex m_;
  std::condition_variable cv_;
  bool stopping_ = false;
};

}  // namespace roomtrace::server
