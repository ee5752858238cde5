#include "server/runner.hpp"

#include <fcntl.h>
#include <openssl/evp.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <iostream>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/job/budget.hpp"
#include "pipeline/job/job.hpp"

namespace roomtrace::server {
namespace fs = std::filesystem;
using nlohmann::json;

std::string sha256_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  EVP_MD_CTX* ctx = EVP_MD_CTX_new();
  EVP_DigestInit_ex(ctx, EVP_sha256(), nullptr);
  std::vector<char> buf(1 << 20);
  while (f) {
    f.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    if (f.gcount() > 0) EVP_DigestUpdate(ctx, buf.data(), static_cast<std::size_t>(f.gcount()));
  }
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  EVP_DigestFinal_ex(ctx, md, &n);
  EVP_MD_CTX_free(ctx);
  return hex_digest(md, n);
}

std::string content_type_of(const std::string& name) {
  const std::string ext = fs::path(name).extension().string();
  if (ext == ".json") return "application/json";
  if (ext == ".png") return "image/png";
  if (ext == ".glb") return "model/gltf-binary";
  if (ext == ".gltf") return "model/gltf+json";
  if (ext == ".obj") return "model/obj";
  if (ext == ".mtl") return "model/mtl";
  if (ext == ".ifc") return "application/x-step";
  if (ext == ".ply") return "application/octet-stream";
  return "application/octet-stream";
}

Runner::Runner(Store& store, Metrics& metrics, const ServerConfig& cfg, std::string binary, std::string owner)
    : store_(store), metrics_(metrics), cfg_(cfg), binary_(std::move(binary)), owner_(std::move(owner)) {}

Runner::~Runner() { stop(); }

std::string Runner::job_dir(const std::string& id) const { return (fs::path(cfg_.data_dir) / "jobs" / id).string(); }

void Runner::start() {
  ::signal(SIGPIPE, SIG_IGN);  // a job that exits while its memory grant is written must not end the daemon
  sweep_spill_files();
  int n = cfg_.workers > 0 ? cfg_.workers : std::max(1u, std::thread::hardware_concurrency() / 2);
  for (int k = 0; k < n; ++k) threads_.emplace_back([this] { loop(); });
  threads_.emplace_back([this] { heartbeat(); });
}

// A run killed with -9 (the daemon's own kill at a limit, or the daemon killed and its child
// with it) leaves its spill file, as large as the job's points. At start, every spill file not
// of a run that is now running under its token is such a leftover.
void Runner::sweep_spill_files() {
  std::error_code ec;
  int removed = 0;
  for (auto& jd : fs::directory_iterator(fs::path(cfg_.data_dir) / "jobs", ec)) {
    std::error_code ec2;
    for (auto& e : fs::directory_iterator(jd.path(), ec2)) {
      const std::string n = e.path().filename().string();
      if (n.rfind("work-", 0) != 0 || !fs::exists(e.path() / "points.spill.tmp", ec2)) continue;
      std::optional<Job> job;
      try {
        job = store_.job_by_id(jd.path().filename().string());
      } catch (const std::exception&) {
        continue;  // the store is away: leave it for the next start
      }
      if (job && job->status == "running" && std::to_string(job->lease_token) == n.substr(5)) continue;  // another live daemon's run
      if (fs::remove(e.path() / "points.spill.tmp", ec2)) ++removed;
    }
  }
  if (removed > 0) std::cerr << "roomtrace serve: " << removed << " spill file(s) of interrupted runs removed\n" << std::flush;
}

Runner::Admission Runner::estimate(const std::string& id) {
  {
    std::lock_guard<std::mutex> l(m_);
    auto it = estimates_.find(id);
    if (it != estimates_.end()) return it->second;
  }
  Admission a;
  a.mib = MemoryEstimate::kBaseMiB;
  try {
    JobInputs in;
    in.manifest = (fs::path(job_dir(id)) / "input" / "scans.json").string();
    const auto counts = count_job_inputs(in);
    a.mib = check_input_memory(counts, MemoryBudget{}).mib();
    try {
      check_input_memory(counts, MemoryBudget{cfg_.job_memory_mb, "server config job_memory_mb"});
    } catch (const OptionError& e) {
      a.refusal = e.what();
    }
  } catch (const std::exception&) {
    // Unreadable headers: the job itself fails with the reader's message.
  }
  std::lock_guard<std::mutex> l(m_);
  return estimates_[id] = a;
}

double Runner::others_mib(const std::string& id) const {
  double total = 0;
  for (auto& [k, r] : running_)
    if (k != id) total += std::max(r.reserved, r.rss);
  return total;
}

bool Runner::admit(const std::string& id) {
  if (cfg_.job_memory_mb == 0) return true;
  const Admission a = estimate(id);
  std::lock_guard<std::mutex> l(m_);
  if (a.refusal.empty()) {
    bool growing = false;
    for (auto& [k, r] : running_) growing = growing || r.growing;  // its next estimate may need what this job would take
    const double held = others_mib(id);
    if (growing || (!running_.empty() && held + a.mib > static_cast<double>(cfg_.job_memory_mb))) {
      Admission& e = estimates_[id];
      if (!e.logged)
        std::cerr << "roomtrace serve: job " << id << " (about " << std::lround(a.mib) << " MiB from its headers) waits in the queue for memory: "
                  << (growing ? "a running job has not made its last estimate" : "the running jobs hold " + std::to_string(std::lround(held)) + " MiB")
                  << " of job_memory_mb " << cfg_.job_memory_mb << "\n" << std::flush;
      e.logged = true;
      return false;
    }
  }
  Running& r = running_[id];
  r.reserved = a.refusal.empty() ? a.mib : 0, r.growing = a.refusal.empty();  // a refused job never starts a process
  return true;
}

void Runner::grant(const std::string& id, int fd) {
  std::lock_guard<std::mutex> l(m_);
  Running& r = running_[id];
  if (r.want <= 0 || fd < 0) return;
  bool alone = true;
  for (auto& [k, o] : running_) alone = alone && k == id;
  if (!alone && others_mib(id) + r.want > static_cast<double>(cfg_.job_memory_mb)) {
    if (!r.wait_logged)
      std::cerr << "roomtrace serve: job " << id << " waits for memory: its " << r.want_what << " need about " << r.want << " MiB, the other jobs hold "
                << std::lround(others_mib(id)) << " of job_memory_mb " << cfg_.job_memory_mb << "\n" << std::flush;
    r.wait_logged = true;
    return;
  }
  if (r.wait_logged) std::cerr << "roomtrace serve: job " << id << " goes on with " << r.want << " MiB\n" << std::flush;
  r.wait_logged = false;
  if (::write(fd, "go\n", 3) != 3) return;  // the job is gone; its exit is read next
  r.reserved = std::max(r.reserved, r.want), r.want = 0;
  if (r.want_what == "surfaces") {
    r.growing = false;  // its estimates are all in: the next queued job may be admitted
    wake_ = true;
    cv_.notify_all();
  }
}

void Runner::notify() {
  {
    std::lock_guard<std::mutex> l(m_);
    wake_ = true;
  }
  cv_.notify_all();
}

void Runner::cancel(const std::string& id) {
  std::lock_guard<std::mutex> l(m_);
  auto it = running_.find(id);
  if (it == running_.end() || it->second.pid <= 0) return;
  it->second.cancel = true;
  ::kill(it->second.pid, SIGTERM);
}

void Runner::heartbeat() {
  const auto every = std::chrono::duration<double>(std::clamp(cfg_.lease_s / 4, 0.25, 5.0));
  for (;;) {
    {
      std::unique_lock<std::mutex> l(m_);
      if (cv_.wait_for(l, every, [&] { return stopping_; })) return;
    }
    std::vector<std::pair<std::string, std::int64_t>> mine;
    {
      std::lock_guard<std::mutex> l(m_);
      for (auto& [id, r] : running_)
        if (r.token > 0) mine.emplace_back(id, r.token);  // 0: admitted, its claim not yet returned
    }
    for (auto& [id, token] : mine) {
      bool held = true, dismissed = false;
      try {
        held = store_.renew(id, token, cfg_.lease_s);
        if (!held) {
          auto j = store_.job_by_id(id);
          dismissed = j && j->status == "dismissed";  // DELETE reached another daemon
        }
      } catch (const std::exception&) {
        continue;  // the database is away: keep running; a lease it lets run out is lost then
      }
      if (held) continue;
      std::lock_guard<std::mutex> l(m_);
      auto it = running_.find(id);
      if (it == running_.end() || it->second.token != token) continue;
      if (dismissed) {
        it->second.cancel = true;
        if (it->second.pid > 0) ::kill(it->second.pid, SIGTERM);
      } else {
        it->second.lost = true;
        if (it->second.pid > 0) ::kill(it->second.pid, SIGKILL);
      }
    }
    try {
      const int n = store_.requeue_expired();
      if (n > 0) {
        std::cerr << "roomtrace serve: " << n << " job(s) whose daemon stopped renewing the lease requeued\n" << std::flush;
        notify();
      }
    } catch (const std::exception&) {
    }
  }
}

void Runner::stop() {
  {
    std::lock_guard<std::mutex> l(m_);
    if (stopping_ && threads_.empty()) return;
    stopping_ = true;
    for (auto& [id, r] : running_)
      if (r.pid > 0) ::kill(r.pid, SIGTERM);
  }
  cv_.notify_all();
  for (auto& t : threads_) t.join();
  threads_.clear();
}

void Runner::loop() {
  for (;;) {
    {
      std::unique_lock<std::mutex> l(m_);
      if (stopping_) return;
    }
    std::optional<Job> j;
    std::string admitted;
    try {
      j = store_.claim(owner_, cfg_.lease_s, [&](const std::string& id) {
        if (!admit(id)) return false;
        admitted = id;
        return true;
      });
    } catch (const std::exception&) {
    }
    if (!j && !admitted.empty()) {
      std::lock_guard<std::mutex> l(m_);
      running_.erase(admitted);  // admitted, then the claim failed
    }
    if (!j) {
      // PostgreSQL wakes the workers by NOTIFY (the long wait is a safety net); with
      // SQLite another daemon's job is found by this poll.
      std::unique_lock<std::mutex> l(m_);
      cv_.wait_for(l, std::chrono::seconds(store_.notifies() ? 10 : 1), [&] { return stopping_ || wake_; });
      wake_ = false;
      continue;
    }
    {
      std::lock_guard<std::mutex> l(m_);
      running_[j->id].token = j->lease_token;  // keeps the reservation made by admit
    }
    try {
      run(*j);
    } catch (const std::exception& e) {
      try {
        if (store_.finish(j->id, j->lease_token, "failed", std::string("internal error: ") + e.what(), json::array())) metrics_.job_finished("failed");
        else
          std::cerr << "roomtrace serve: job " << j->id << ": the store refused the result (failed: " << e.what() << ") of token " << j->lease_token
                    << " (the lease went to another run, or the job was dismissed)\n" << std::flush;
      } catch (const std::exception&) {
      }
    }
    std::lock_guard<std::mutex> l(m_);
    running_.erase(j->id);
    estimates_.erase(j->id);
    wake_ = true;  // its memory is free: a queued job or a waiting one may fit now
    cv_.notify_all();
  }
}

namespace {
double rss_mb(int pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/statm");
  long long size = 0, resident = 0;
  f >> size >> resident;
  return resident * static_cast<double>(sysconf(_SC_PAGESIZE)) / 1048576.0;
}
void fsync_dir(const fs::path& p) {
  int fd = ::open(p.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd >= 0) ::fsync(fd), ::close(fd);
}
}  // namespace

void Runner::run(const Job& j) {
  const std::string tok = std::to_string(j.lease_token), work_name = "work-" + tok, out_name = "out-" + tok;
  const fs::path dir = job_dir(j.id), work = dir / work_name, out = dir / out_name;
  std::error_code ec;
  fs::remove_all(work, ec);
  // Earlier attempts' spill files (a run killed with -9 keeps its folder until the job succeeds).
  for (auto& e : fs::directory_iterator(dir, ec))
    if (e.path().filename().string().rfind("work-", 0) == 0) fs::remove(e.path() / "points.spill.tmp", ec);
  if (cfg_.job_memory_mb > 0) {
    // Past job_memory_mb from its headers alone: refused before a process starts (the same
    // message the job would give; under a sanitizer the process alone passes a small limit).
    const Admission a = estimate(j.id);
    if (!a.refusal.empty()) {
      if (store_.finish(j.id, j.lease_token, "failed", a.refusal, json::array())) metrics_.job_finished("failed");
      return;
    }
  }
  fs::create_directories(work);
  int pipefd[2], grantfd[2];
  if (::pipe2(pipefd, O_CLOEXEC) != 0) throw std::runtime_error("pipe: " + std::string(std::strerror(errno)));
  if (::pipe2(grantfd, O_CLOEXEC) != 0) {
    ::close(pipefd[0]), ::close(pipefd[1]);
    throw std::runtime_error("pipe: " + std::string(std::strerror(errno)));
  }
  const bool admission = cfg_.job_memory_mb > 0;
  const int nice_value = cfg_.job_nice;
  const std::string log = (dir / "job.log").string(), dir_s = dir.string(), threads_s = std::to_string(cfg_.job_threads),
                    memory_s = std::to_string(cfg_.job_memory_mb),
                    progress_s = std::to_string(cfg_.progress_interval_ms);
  const int logfd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  const double t0 = std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
  const pid_t parent = ::getpid();
  // A SIGTERM (cancel) reaching the child between fork and exec would run the daemon's
  // inherited asio handler, which writes to the daemon's own signal pipe and shuts the
  // daemon down. So TERM/INT stay blocked across fork; the child restores the default
  // action before unblocking them.
  sigset_t block, old;
  sigemptyset(&block);
  sigaddset(&block, SIGTERM);
  sigaddset(&block, SIGINT);
  pthread_sigmask(SIG_BLOCK, &block, &old);
  pid_t pid = ::fork();
  if (pid != 0) pthread_sigmask(SIG_SETMASK, &old, nullptr);
  if (pid < 0) throw std::runtime_error("fork: " + std::string(std::strerror(errno)));
  if (pid == 0) {
    // Child: only async-signal-safe calls until exec. Dies with the daemon (no orphan
    // writing into a job that the restarted daemon runs again).
    struct sigaction dfl {};
    dfl.sa_handler = SIG_DFL;
    ::sigaction(SIGTERM, &dfl, nullptr);
    ::sigaction(SIGINT, &dfl, nullptr);
    ::sigaction(SIGPIPE, &dfl, nullptr);
    ::sigprocmask(SIG_SETMASK, &old, nullptr);  // the child has one thread
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(127);
    // Below the daemon: status reads, claims and lease renewals must not queue behind a
    // job's compute on a busy machine (the job's throughput hardly changes: it still gets
    // every cycle the daemon does not use).
    if (nice_value > 0) ::setpriority(PRIO_PROCESS, 0, nice_value);
    ::dup2(pipefd[1], 1);
    ::dup2(grantfd[0], 0);
    if (logfd >= 0) ::dup2(logfd, 2);
    const char* argv[] = {binary_.c_str(), "run-job", dir_s.c_str(), "--work", work_name.c_str(), "--threads", threads_s.c_str(), "--memory-mb", memory_s.c_str(),
                          "--progress-interval-ms", progress_s.c_str(),
                          admission ? "--admission" : nullptr, nullptr};
    ::execv(binary_.c_str(), const_cast<char* const*>(argv));
    ::_exit(127);
  }
  ::close(pipefd[1]);
  ::close(grantfd[0]);
  int grant_fd = grantfd[1];
  if (logfd >= 0) ::close(logfd);
  {
    std::lock_guard<std::mutex> l(m_);
    Running& r = running_[j.id];
    r.pid = pid;
    if (r.lost) ::kill(pid, SIGKILL);
    else if (stopping_ || r.cancel) ::kill(pid, SIGTERM);
  }
  std::string buf, last_error, artifacts_line, stage;
  double last_pct = -100;
  bool timed_out = false, over_memory = false, term_sent = false;
  double term_at = 0, peak = 0, t_start = t0, want_since = 0, paused_since = 0;
  auto now = [] { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); };
  for (;;) {
    pollfd p{pipefd[0], POLLIN, 0};
    const int rc = ::poll(&p, 1, 200);
    if (rc > 0) {
      char tmp[4096];
      const ssize_t n = ::read(pipefd[0], tmp, sizeof tmp);
      if (n <= 0) break;  // the child closed its end (exited)
      buf.append(tmp, static_cast<std::size_t>(n));
      for (std::size_t nl; (nl = buf.find('\n')) != std::string::npos; buf.erase(0, nl + 1)) {
        const std::string line = buf.substr(0, nl);
        if (line.rfind("progress ", 0) == 0) {
          std::istringstream ss(line.substr(9));
          std::string st;
          double pct = 0;
          ss >> st >> pct;
          // The child sends a few lines a second, never going back (ProgressThrottle); each
          // whole percent reaches the store, and each stage's start.
          if (pct >= last_pct && (st != stage || pct - last_pct >= 1 || pct >= 100)) {
            try {
              store_.progress(j.id, j.lease_token, st, pct);  // a stale token writes nothing; the heartbeat stops the run
            } catch (const std::exception&) {
            }
            stage = st, last_pct = pct;
          }
        } else if (line.rfind("error ", 0) == 0) {
          last_error = line.substr(6);
        } else if (line.rfind("artifacts ", 0) == 0) {
          artifacts_line = line.substr(10);
        } else if (line.rfind("memory ", 0) == 0) {
          std::istringstream ss(line.substr(7));
          double mib = 0;
          std::string what;
          ss >> mib >> what;
          std::lock_guard<std::mutex> l(m_);
          Running& r = running_[j.id];
          r.want = std::max(mib, 1.0), r.want_what = what;
          want_since = now();
        }
      }
    }
    if (admission && want_since > 0) {
      grant(j.id, grant_fd);
      std::lock_guard<std::mutex> l(m_);
      if (running_[j.id].want <= 0) t_start += now() - want_since, want_since = 0;  // waiting for memory is not the job's time
    }
    const double t = now();
    if (!term_sent) {
      if (t - t_start > cfg_.job_timeout_s) timed_out = true;
      if (cfg_.job_memory_mb > 0) {
        const double r = rss_mb(pid);
        peak = std::max(peak, r);
        if (r > static_cast<double>(cfg_.job_memory_mb)) over_memory = true;
        std::lock_guard<std::mutex> l(m_);
        Running& me = running_[j.id];
        me.rss = r;
        // The voxel tables (filled during ingest's pass) and the plane stage come before the
        // surfaces estimate and are in no estimate (planes ~430 MiB on the 51 M storey, against
        // its grid estimate of 217): a
        // growing job whose resident memory would take the total past the limit is paused
        // (SIGSTOP) until the other jobs are done, never killed.
        if (admission && me.growing) {
          bool alone = true;
          for (auto& [k, o] : running_) alone = alone && k == j.id;
          const bool over = !alone && others_mib(j.id) + std::max(me.reserved, r) > static_cast<double>(cfg_.job_memory_mb);
          if (over && !me.paused) {
            ::kill(pid, SIGSTOP);
            me.paused = true, paused_since = now();
            std::cerr << "roomtrace serve: job " << j.id << " paused at " << std::lround(r) << " MiB: the other jobs hold " << std::lround(others_mib(j.id))
                      << " of job_memory_mb " << cfg_.job_memory_mb << "\n" << std::flush;
          } else if (!over && me.paused) {
            ::kill(pid, SIGCONT);
            me.paused = false, t_start += now() - paused_since;
            std::cerr << "roomtrace serve: job " << j.id << " goes on\n" << std::flush;
          }
        }
      }
      if (timed_out || over_memory) {
        ::kill(pid, SIGKILL);
        term_sent = true, term_at = t;
      }
    } else if (t - term_at > 10) {
      ::kill(pid, SIGKILL);  // ignored SIGTERM
    }
    {
      std::lock_guard<std::mutex> l(m_);
      Running& r = running_[j.id];
      if ((stopping_ || r.cancel || r.lost) && !term_sent) term_sent = true, term_at = t;
      if (term_sent && r.paused) ::kill(pid, SIGCONT), r.paused = false;  // so it sees the SIGTERM
    }
    if (term_sent && grant_fd >= 0) ::close(grant_fd), grant_fd = -1;  // a job waiting for memory reads EOF and stops
  }
  ::close(pipefd[0]);
  if (grant_fd >= 0) ::close(grant_fd);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  bool cancelled, stopping, lost;
  {
    std::lock_guard<std::mutex> l(m_);
    const Running& r = running_[j.id];
    cancelled = r.cancel, lost = r.lost, stopping = stopping_;
  }
  const bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
  fs::remove(work / "points.spill.tmp", ec);  // a job killed (-9) cannot remove its own
  const auto finish = [&](const std::string& st, const std::string& error, const json& arts) {
    // The database may be away for a while: keep trying until it answers (or we stop;
    // then the lease runs out and the job runs again elsewhere).
    for (;;) {
      try {
        if (store_.finish(j.id, j.lease_token, st, error, arts)) return true;
        std::cerr << "roomtrace serve: job " << j.id << ": the store refused the result (" << st << ") of token " << tok
                  << " (the lease went to another run, or the job was dismissed)\n" << std::flush;
        return false;
      } catch (const StoreUnavailable&) {
        std::unique_lock<std::mutex> l(m_);
        if (cv_.wait_for(l, std::chrono::seconds(1), [&] { return stopping_; })) return false;
      }
    }
  };
  if (lost) {
    fs::remove_all(work, ec);
    std::cerr << "roomtrace serve: job " << j.id << " lost its lease (token " << tok << "); this run is dropped\n" << std::flush;
    return;
  }
  if (cancelled) {
    fs::remove_all(work, ec);
    metrics_.job_finished("dismissed");
    return;  // the store already says dismissed
  }
  if (stopping && !ok) {
    try {
      store_.requeue(j.id, j.lease_token);  // shut down mid-run: the next start (or another daemon) runs it again
    } catch (const std::exception&) {
    }
    return;
  }
  if (timed_out) {
    finish("failed", "timed out after " + std::to_string(cfg_.job_timeout_s) + " s (server config job_timeout_s)", json::array());
    metrics_.job_finished("failed");
    return;
  }
  if (over_memory) {
    finish("failed", "exceeded the memory limit of " + std::to_string(cfg_.job_memory_mb) + " MiB (server config job_memory_mb)", json::array());
    metrics_.job_finished("failed");
    return;
  }
  if (!ok) {
    std::string why = last_error;
    if (why.empty()) {
      if (WIFSIGNALED(status)) why = "the pipeline process crashed (signal " + std::to_string(WTERMSIG(status)) + ")";
      else why = "the pipeline process exited with code " + std::to_string(WEXITSTATUS(status)) + " (see job.log)";
    }
    finish("failed", why, json::array());
    metrics_.job_finished("failed");
    return;
  }
  // Publish: the attempt's folder becomes out-TOKEN in one rename; the status points at it
  // only if the store still accepts this token.
  fs::remove_all(out, ec);
  fs::rename(work, out, ec);
  if (ec) {
    // A newer run cleared this attempt's folder: it has the lease, this run is over.
    finish("failed", "cannot publish the artifacts: " + ec.message(), json::array());
    return;
  }
  fsync_dir(dir);
  json names = artifacts_line.empty() ? json::array() : json::parse(artifacts_line, nullptr, false);
  if (names.is_discarded()) names = json::array();
  json arts = json::array();
  for (auto& n : names) {
    const std::string name = n.get<std::string>();
    const fs::path f = out / name;
    if (!fs::is_regular_file(f)) continue;
    arts.push_back({{"name", name}, {"bytes", fs::file_size(f)}, {"sha256", sha256_file(f.string())}, {"content_type", content_type_of(name)},
                    {"dir", out_name}});
  }
  try {
    std::ifstream mf(out / "model.json");
    json m = json::parse(mf);
    for (auto& [st, s] : m["stats"]["timings_s"].items()) metrics_.stage(st, s.get<double>());
  } catch (const std::exception&) {
  }
  if (!finish("successful", "", arts)) {
    fs::remove_all(out, ec);
    return;
  }
  metrics_.job_finished("successful");
  // Earlier attempts' folders (a crashed or fenced-off run) are of no use now.
  for (auto& e : fs::directory_iterator(dir, ec)) {
    const std::string n = e.path().filename().string();
    if ((n.rfind("work-", 0) == 0 || n.rfind("out-", 0) == 0 || n == "out" || n == "work") && n != out_name) {
      const auto dash = n.find('-');
      std::int64_t t = 0;
      if (dash != std::string::npos) t = std::atoll(n.c_str() + dash + 1);
      if (t < j.lease_token) fs::remove_all(e.path(), ec);
    }
  }
}

}  // namespace roomtrace::server
