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
// Memory (job_memory_mb > 0): the daemon's jobs together stay within it by their estimates
// (pipeline/job/budget.hpp). A queued job is claimed only when its header estimate fits beside
// the running jobs' and no running job is still before its last estimate; a running job's
// later, larger estimates are each granted before it goes on, waiting while they do not fit,
// and it is paused while its resident memory would not fit (the stages no estimate covers).
// At most one job is growing at a time, so a waiting job only waits for jobs that finish.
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
  bool admit(const std::string& id);  // the claim's admission (job_memory_mb), under the store's transaction
  void grant(const std::string& id, int fd);  // answers the job's pending memory request when the total has room
  struct Running {
    int pid = 0;
    std::int64_t token = 0;
    bool cancel = false, lost = false;
    // The daemon's memory ledger (MiB): the job's last granted estimate and its resident
    // memory; growing until its last estimate ("surfaces") is granted; want > 0 while it waits.
    double reserved = 0, rss = 0, want = 0;
    std::string want_what;
    bool growing = true, wait_logged = false, paused = false;
  };
  struct Admission {
    double mib = 0;       // the job's estimate from its scans' headers
    std::string refusal;  // set when that alone is past job_memory_mb
    bool logged = false;  // its wait in the queue was logged
  };
  Admission estimate(const std::string& id);
  double others_mib(const std::string& id) const;  // under m_
  Store& store_;
  Metrics& metrics_;
  ServerConfig cfg_;
  std::string binary_, owner_;
  std::vector<std::thread> threads_;
  std::mutex m_;
  std::condition_variable cv_;
  bool stopping_ = false;
  std::map<std::string, Running> running_;  // job id -> its child
  std::map<std::string, Admission> estimates_;  // job id -> its header estimate, while queued or running
  bool wake_ = false;
};

std::string sha256_file(const std::string& path);
std::string content_type_of(const std::string& name);

}  // namespace roomtrace::server
