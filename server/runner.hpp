#pragma once
// The worker pool: each job runs in its own process (`roomtrace run-job DIR`), so a crash,
// a runaway allocation or a hang in the pipeline ends that job, never the daemon. The
// child reports progress on a pipe; the worker enforces the timeout and memory limit,
// cancels on DELETE (SIGTERM: the pipeline's cancel flag) and requeues on shutdown.
// A heartbeat renews the lease of every job this daemon runs and puts back in the queue
// any job whose daemon stopped renewing; a run that lost its lease (or was dismissed by
// another daemon) is stopped and writes nothing. Each attempt writes its own folder
// (work-TOKEN, then out-TOKEN), and only the run whose token the store accepts is
// published, so a late writer cannot touch the winner's artifacts.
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
  Runner(Store& store, Metrics& metrics, const ServerConfig& cfg, std::string binary, std::string owner);
  ~Runner();
  void start();
  void notify();                          // a job was accepted
  void cancel(const std::string& job_id);  // a running job was dismissed
  void stop();                            // stop children, requeue their jobs, join
  std::string job_dir(const std::string& id) const;

 private:
  void loop();
  void heartbeat();
  void run(const Job& j);
  void sweep_spill_files();  // at start: spill files of runs killed with -9
  struct Running {
    int pid = 0;
    std::int64_t token = 0;
    bool cancel = false, lost = false;
  };
  Store& store_;
  Metrics& metrics_;
  ServerConfig cfg_;
  std::string binary_, owner_;
  std::vector<std::thread> threads_;
  std::mutex m_;
  std::condition_variable cv_;
  bool stopping_ = false;
  std::map<std::string, Running> running_;  // job id -> its child
  bool wake_ = false;
};

std::string sha256_file(const std::string& path);
std::string content_type_of(const std::string& name);

}  // namespace roomtrace::server
