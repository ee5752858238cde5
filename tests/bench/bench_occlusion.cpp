// Occlusion labeling: rays and voxel steps per second, one and two threads.
//   build/bin/bench_occlusion
// Generates office (1 scan) and multiscan (4 scans), builds their rooms once, then times
// label_occlusion (median of 3 runs) at the default 2 cm cells.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <vector>

#include "pipeline/core/sysinfo.hpp"
#include "pipeline/job/job.hpp"
#include "pipeline/synth/synth.hpp"

using namespace roomtrace;

int main() {
  const auto dir = std::filesystem::temp_directory_path() / "roomtrace-bench-occlusion";
  for (const char* preset : {"office", "multiscan"}) {
    SynthOptions so;
    so.preset = preset, so.seed = 202;
    run_synth(so, (dir / preset).string());
    JobInputs in;
    in.manifest = (dir / preset / "scans.json").string();
    auto scans = load_inputs(in);
    std::vector<std::optional<Vec3d>> origins;
    std::vector<Vec3d> known;
    for (auto& s : scans) origins.push_back(s.cloud.origin), known.push_back(*s.cloud.origin);
    PointCloud all = merge_scans(scans);
    JobOptions jo;
    PointCloud reduced = voxel_reduce(all, jo.voxel);
    RoomModel room = build_room(reduced, detect_planes_rht(reduced, jo.rht), known, jo.room);
    for (int threads : {1, 2}) {
      OcclusionOptions o;
      o.threads = threads;
      std::vector<double> t, ray_t;
      OcclusionResult r;
      for (int k = 0; k < 3; ++k) {
        r = label_occlusion(all, room, origins, o);
        t.push_back(r.summary.seconds), ray_t.push_back(r.summary.ray_seconds);
      }
      std::sort(t.begin(), t.end()), std::sort(ray_t.begin(), ray_t.end());
      std::printf("%-9s scans %zu points %9zu threads %d: stage %.3f s (rays %.3f s), %zu cells, %zu rays = %.2f M rays/s, "
                  "%.1f M voxel steps/s, peak RSS %.0f MB\n",
                  preset, origins.size(), all.size(), threads, t[1], ray_t[1], r.summary.cells, r.summary.rays,
                  r.summary.rays / ray_t[1] / 1e6, r.summary.voxel_steps / ray_t[1] / 1e6, peak_rss_mb());
    }
  }
  std::filesystem::remove_all(dir);
}
