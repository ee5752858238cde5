#pragma once
// `roomtrace reconstruct`'s progress on stderr: on a terminal one redrawn line per stage
// (bar, percent, points/s, time left), finished with the stage's time; otherwise the plain
// "reconstruct: STAGE..." lines scripts read.
#include <cstdint>
#include <mutex>
#include <string>


namespace roomtrace::cli {

class ProgressBar {
 public:
  // points: the job's input points (for points/s; 0 = unknown); tty: draw bars.
  ProgressBar(std::string prefix, std::uint64_t points, bool tty);
  ~ProgressBar() { end_line(); }
  void operator()(const std::string& stage, double percent);  // any thread
  void end_line();  // before other output (warnings, an error): closes a bar being drawn

 private:
  void draw(double pct, bool done);
  std::string prefix_, stage_;
  std::uint64_t points_;
  bool tty_, open_ = false, finished_ = true;  // finished_: the current stage's line is done
  double t_stage_ = 0, last_draw_ = -1e300, pct_ = 0;
  std::mutex m_;
};

}  // namespace roomtrace::cli
