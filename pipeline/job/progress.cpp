#include "pipeline/job/progress.hpp"

#include <algorithm>
#include <utility>

#include "pipeline/core/sysinfo.hpp"

namespace roomtrace {
namespace {
// Seconds per stage of the storey benchmark (25.6 M points, 16 scans; README "The storey
// benchmark"); `large` has the same order with inpainting longer. Shares follow these. The
// voxel reduction rides on ingest's pass: its own stage is the sort and merge that follow.
constexpr std::pair<const char*, double> kStageSeconds[] = {
    {"io", 1.8},           {"ingest", 1.9},      {"preprocess.voxel", 0.2},   {"planes", 2.4},
    {"room", 0.8},         {"occlusion.raytrace", 6.3}, {"openings.svm", 1.4}, {"reconstruct.inpaint", 2.0},
    {"export.images", 1.5}, {"export.plan", 0.1}, {"export.glb", 0.1}, {"export.obj", 0.1}, {"export.ifc", 0.1}};
}  // namespace

double job_percent(const std::string& stage, double stage_percent) {
  // planes.rht and planes.ransac share one slot.
  const std::string key = stage.rfind("planes.", 0) == 0 ? "planes" : stage;
  double total = 0;
  for (auto& [n, s] : kStageSeconds) total += s;
  double before = 0;
  for (auto& [n, s] : kStageSeconds) {
    if (key == n) return 100 * (before + s * std::clamp(stage_percent, 0.0, 100.0) / 100) / total;
    before += s;
  }
  return -1;  // unknown: the receivers keep the last percent
}

bool ProgressThrottle::due(const std::string& stage, double stage_percent, double percent) {
  if (percent < last_pct_) return false;
  const double t = now_seconds();
  const bool edge = stage != stage_ || (stage_percent >= 100 && percent > last_pct_);
  if (!edge && t - last_t_ < interval_) return false;
  last_t_ = t, last_pct_ = percent, stage_ = stage;
  return true;
}

}  // namespace roomtrace
