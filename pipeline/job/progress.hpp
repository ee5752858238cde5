#pragma once
// A job's progress as its receivers show it: the daemon's `progress.percent` and the CLI's
// bar. Stages report their own 0-100 through the Context; these turn that into the job's.
#include <string>

namespace roomtrace {

// The job's percent (0-100) at `stage_percent` of `stage`: each stage owns a share of 0-100
// in pipeline order, sized by its measured share of the time (README "Progress"). Unknown
// stages stay where the job is (the receivers keep the percent from going back).
double job_percent(const std::string& stage, double stage_percent);

// Decides which reports reach a slow receiver (a pipe, a terminal): each stage's first
// report and its end, others at most every `interval_s`; never one whose job percent is
// below the last one passed on.
class ProgressThrottle {
 public:
  explicit ProgressThrottle(double interval_s) : interval_(interval_s) {}
  // True when this report should be passed on; `percent` is the job's (job_percent).
  bool due(const std::string& stage, double stage_percent, double percent);

 private:
  double interval_, last_t_ = -1e300, last_pct_ = -1;
  std::string stage_;
};

}  // namespace roomtrace
