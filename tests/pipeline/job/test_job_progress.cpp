// What a user of a job sees of its progress: the percent the daemon and the CLI are given.
#include <gtest/gtest.h>

#include <map>
#include <mutex>
#include <vector>

#include "pipeline/core/error.hpp"
#include "pipeline/job/job.hpp"
#include "pipeline/job/progress.hpp"
#include "pipeline/synth/synth.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;

namespace {
struct Reports {
  std::mutex m;
  std::vector<std::pair<std::string, double>> seen;
  Context ctx() {
    Context c;
    c.on_progress = [this](const std::string& s, double p) {
      std::lock_guard<std::mutex> l(m);
      seen.emplace_back(s, p);
    };
    return c;
  }
};
const std::string& office() {  // one generated office, shared by the tests
  static rt_test::TempDir* tmp = new rt_test::TempDir;
  static const std::string dir = [] {
    SynthOptions so;
    so.preset = "office", so.seed = 31, so.step_deg = 0.4;
    const std::string d = tmp->file("office");
    run_synth(so, d);
    return d;
  }();
  return dir;
}
}  // namespace

// Every stage the job runs is placed in the job's percent, in pipeline order, and the long
// stages report inside themselves, not only their 0 and 100.
TEST(JobProgress, StagesReportWithinThemselvesAndTheJobPercentNeverGoesBack) {
  rt_test::TempDir out;
  JobInputs in;
  in.manifest = office() + "/scans.json";
  Reports r;
  run_job(in, JobOptions{}, out.file("out"), r.ctx());
  std::map<std::string, std::vector<double>> by_stage;
  for (auto& [s, p] : r.seen) by_stage[s].push_back(p);
  for (const char* s : {"io", "preprocess.voxel", "planes.rht", "occlusion.raytrace", "openings.svm", "export.images", "reconstruct.inpaint"}) {
    const auto& v = by_stage[s];
    ASSERT_FALSE(v.empty()) << s;
    bool inside = false;
    for (double p : v) inside = inside || (p > 0 && p < 100);
    EXPECT_TRUE(inside) << s << " reported only its start and end";
  }
  // The daemon's view: through the throttle (no time limit here) the percent only grows,
  // from 0 to 100, and every stage the job ran is known to job_percent.
  ProgressThrottle t(0);
  std::vector<double> passed;
  for (auto& [s, p] : r.seen) {
    const double j = job_percent(s, p);
    EXPECT_GE(j, 0) << s << " has no share of the job's percent";
    if (t.due(s, p, j)) passed.push_back(j);
  }
  ASSERT_GT(passed.size(), 20u);
  EXPECT_EQ(passed.front(), 0);
  EXPECT_DOUBLE_EQ(passed.back(), 100);
  for (std::size_t k = 1; k < passed.size(); ++k) EXPECT_GE(passed[k], passed[k - 1]);
  // Without the throttle the job's own reports are in order too, except where workers race
  // within one stage (the receivers keep the maximum).
  double last = 0;
  for (auto& [s, p] : r.seen) {
    const double j = job_percent(s, p);
    if (s == "openings.svm" || s == "occlusion.raytrace") continue;
    EXPECT_GE(j + 1e-9, last) << s << " " << p;
    last = std::max(last, j);
  }
}
