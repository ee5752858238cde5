#include "pipeline/core/sysinfo.hpp"

#include <sys/resource.h>

#include <chrono>

namespace roomtrace {
double peak_rss_mb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024.0;  // ru_maxrss is in KiB on Linux
}
double cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
}  // namespace roomtrace

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdio>
#include <mutex>
#include <thread>
#include <unistd.h>

namespace roomtrace {
double current_rss_mb() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return 0;
  unsigned long size = 0, resident = 0;
  const int n = std::fscanf(f, "%lu %lu", &size, &resident);
  std::fclose(f);
  return n == 2 ? static_cast<double>(resident) * static_cast<double>(sysconf(_SC_PAGESIZE)) / (1024.0 * 1024.0) : 0;
}

struct RssSampler::State {
  std::mutex m;
  std::condition_variable cv;
  bool stop = false;
  double peak = 0;
  std::thread t;
};

RssSampler::RssSampler() : s_(new State) {
  s_->peak = current_rss_mb();
  s_->t = std::thread([s = s_] {
    std::unique_lock<std::mutex> lk(s->m);
    while (!s->stop) {
      lk.unlock();
      const double r = current_rss_mb();
      lk.lock();
      s->peak = std::max(s->peak, r);
      s->cv.wait_for(lk, std::chrono::milliseconds(5));
    }
  });
}

RssSampler::~RssSampler() {
  {
    std::lock_guard<std::mutex> lk(s_->m);
    s_->stop = true;
  }
  s_->cv.notify_all();
  s_->t.join();
  delete s_;
}

double RssSampler::restart() {
  const double now = current_rss_mb();
  std::lock_guard<std::mutex> lk(s_->m);
  const double p = std::max(s_->peak, now);
  s_->peak = now;
  return p;
}
}  // namespace roomtrace
