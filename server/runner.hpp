#pragma once
// The worker pool: each job runs in its own process (`roomtrace run-job DIR`), so a crash,
// a runaway allocation or a hang in the pipeline ends that job, never the daemon. The
// child reports progress on a pipe; the worker enforces the timeout and memory limit,
// cancels on DELETE (SIGTERM: the pipeline's cancel flag) and requeues on shutdown.
#include <atomic>
#include <condition_variable>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "server/config.hpp"
#include "server/metrics.hpp"
#include "server/store.hpp"

namespace roomtrace::server {

class Runner {
 public:
  Runner(Store& store, Metrics& metrics, const ServerConfig& cfg, std::string binary);
  ~Runner();
  void start();
  void notify();                          // a job was accepted
  void cancel(const std::string& job_id);  // a running job was dismissed
  void stop();                            // stop children, requeue their jobs, join
  std::string job_dir(const std::string& id) const;

 private:
  void loop();
  void run(const Job& j);
  Store& store_;
  Metrics& metrics_;
  ServerConfig cfg_;
  std::string binary_;
  std::vector<std::thread> threads_;
  std::mutex m_;
  std::condition_variable cv_;
  bool stopping_ = false;
  std::map<std::string, int> running_;   // job id -> child pid
  std::map<std::string, bool> cancels_;  // job id -> cancel requested
};

std::string sha256_file(const std::string& path);
std::string content_type_of(const std::string& name);

}  // namespace roomtrace::server
