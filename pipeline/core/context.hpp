#pragma once
// What a running stage shares with whoever runs it (CLI or daemon worker): a cancel flag it
// polls between and inside loops, and a progress callback. Stages never print or exit.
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
};

}  // namespace roomtrace
