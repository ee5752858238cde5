#pragma once
// What a running stage shares with whoever runs it (CLI or daemon worker): a cancel flag it
// polls between and inside loops, and a progress callback. Stages never print or exit.
// Parallel stages may report from their worker threads: a receiver serializes and keeps the
// percent from going back (pipeline/job/progress.hpp's ProgressThrottle).
#include <atomic>
#include <functional>
#include <stdexcept>
#include <string>

namespace roomtrace {

class Cancelled : public std::runtime_error {
 public:
  Cancelled() : std::runtime_error("cancelled") {}
};

struct Context {
  const std::atomic<bool>* cancel = nullptr;
  std::function<void(const std::string& stage, double percent)> on_progress;

  bool cancelled() const { return cancel && cancel->load(std::memory_order_relaxed); }
  void check_cancel() const {
    if (cancelled()) throw Cancelled();
  }
  // percent in [0, 100] of the named stage.
  void progress(const std::string& stage, double percent) const {
    if (on_progress) on_progress(stage, percent);
  }
  // A context whose 0-100 lands in [from, to] of the same stage: one room (or surface) of
  // several, each reporting its own 0-100, keeps the stage's percent moving forward.
  Context part(double from, double to) const {
    Context c;
    c.cancel = cancel;
    if (on_progress)
      c.on_progress = [f = on_progress, from, to](const std::string& s, double p) { f(s, from + (to - from) * p / 100); };
    return c;
  }
};

}  // namespace roomtrace
