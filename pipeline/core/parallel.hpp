#pragma once
// Runs fn(job) for job in [0, jobs) on `threads` threads (0 = all cores), jobs taken in order
// from a shared counter; the first exception thrown by any job is rethrown after all stop.
// set_max_threads(n) caps every stage of this process at n threads (the daemon's
// `job_threads`, passed to `roomtrace run-job --threads`); 0 = no cap.
#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace roomtrace {

inline std::atomic<int>& max_threads() {
  static std::atomic<int> cap{0};
  return cap;
}
inline void set_max_threads(int n) { max_threads() = std::max(0, n); }

inline int thread_count(int requested) {
  const int n = requested > 0 ? requested : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int cap = max_threads();
  return cap > 0 ? std::min(n, cap) : n;
}

template <class F>
void parallel_for(std::size_t jobs, int threads, F&& fn) {
  const int nt = static_cast<int>(std::min<std::size_t>(static_cast<std::size_t>(thread_count(threads)), std::max<std::size_t>(jobs, 1)));
  std::atomic<std::size_t> next{0};
  std::atomic<bool> failed{false};
  std::exception_ptr error;
  std::mutex m;
  auto work = [&] {
    for (std::size_t j; !failed.load(std::memory_order_relaxed) && (j = next.fetch_add(1)) < jobs;) {
      try {
        fn(j);
      } catch (...) {
        std::lock_guard<std::mutex> lock(m);
        if (!error) error = std::current_exception();
        failed = true;
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < nt; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace roomtrace
