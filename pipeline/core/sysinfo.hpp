#pragma once
namespace roomtrace {
double peak_rss_mb();     // high-water mark of resident memory of this process
double now_seconds();     // steady clock
double current_rss_mb();  // resident memory now
double cpu_seconds();     // user + system time of this process's threads so far

// Samples the resident memory every few milliseconds on its own thread, so each stage of a
// job can report its own peak (the process's high-water mark only says the largest).
class RssSampler {
 public:
  RssSampler();
  ~RssSampler();
  RssSampler(const RssSampler&) = delete;
  RssSampler& operator=(const RssSampler&) = delete;
  double restart();  // the peak since the last restart (MB), and starts a new window
 private:
  struct State;
  State* s_;
};
}
