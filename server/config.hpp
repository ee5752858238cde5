#pragma once
// The daemon's configuration: a JSON file (deploy/roomtrace.example.json), then ROOMTRACE_*
// environment variables, then command-line flags; check() names the bad field.
#include <cstdint>
#include <string>
#include <vector>

namespace roomtrace::server {

struct Token {
  std::string tenant;
  std::string sha256;  // hex SHA-256 of the bearer token (the token itself is never stored)
  std::string callback_secret;  // HMAC-SHA256 key of the tenant's callbacks ("" = the tenant cannot subscribe)
};

struct ServerConfig {
  std::string listen = "127.0.0.1:8080";  // ADDR:PORT; port 0 picks a free one (logged)
  std::string data_dir = "roomtrace-data";  // uploads/, jobs/, roomtrace.db; shared by every daemon of one queue
  std::string store;               // job store: "" = SQLite data_dir/roomtrace.db, "sqlite:PATH", "postgresql://..."
  double lease_s = 30;             // s, a running job's lease; its daemon renews it every lease_s / 4
  int status_cache_ms = 1000;      // ms, the longest a cached job status may lag another daemon's change
  int workers = 0;                 // pipeline processes at once; 0 = one per 2 cores
  int job_threads = 0;             // threads of one job's parallel stages; 0 = all cores
  int progress_interval_ms = 250;  // ms, the shortest time between two progress updates of a job within a stage
  int job_nice = 10;               // nice value of the job processes (0-19): the daemon's HTTP and queue work keeps the CPU first
  int io_threads = 2;              // HTTP I/O threads
  std::uint64_t max_upload_mb = 4096;   // MiB, one upload or bundle body
  std::uint64_t max_json_kb = 1024;     // KiB, a JSON request body
  std::uint64_t header_limit_kb = 16;   // KiB, request header
  int max_queue = 100;             // accepted (waiting) jobs; past it 503 + Retry-After
  int job_timeout_s = 3600;        // s, a running job past it fails
  std::uint64_t job_memory_mb = 16384;  // MiB all of the daemon's jobs may use together (runner.hpp), each job's budget and its resident-memory kill; 0 = no limit
  int read_timeout_s = 30;         // s, a request header or each body chunk must arrive within it
  int idle_timeout_s = 60;         // s, an idle keep-alive connection is closed after it
  std::uint64_t bundle_max_entries = 10000;  // files in a .tar/.zip bundle
  std::vector<Token> tokens;       // none: loopback only, every request is tenant "default"
  std::string binary;              // the roomtrace binary that runs jobs (default: this one)
  std::string callback_secret;     // the callbacks' HMAC key of tenant "default" (no tokens)
  bool callbacks_allow_private = false;  // callbacks to loopback / link-local / private addresses (tests, one-machine setups)
  double callback_backoff_s = 2;   // s, first retry delay of a callback; doubles up to 600 s
  int callback_max_attempts = 8;   // deliveries tried before a callback is given up
  int callback_timeout_s = 10;     // s, connect + answer of one delivery
  std::string callback_secret_of(const std::string& tenant) const;

  void check() const;  // throws OptionError naming the field
  std::string host() const;
  unsigned short port() const;
};

// Reads the file (may be empty = defaults), then ROOMTRACE_<FIELD> variables; unknown
// fields are refused.
ServerConfig load_config(const std::string& path);

std::string sha256_hex(const std::string& data);
// Lower-case hex of a digest.
std::string hex_digest(const unsigned char* md, unsigned n);

}  // namespace roomtrace::server
