// What a user of a job sees of its size and progress: the memory budget refusing a job up front,
// and the percent the daemon and the CLI are given.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <vector>

#include "pipeline/core/error.hpp"
#include "pipeline/io/e57_writer.hpp"
#include "pipeline/io/ply_writer.hpp"
#include "pipeline/job/budget.hpp"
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
  static rt_test::TempDir tmp_dir;  // removed at exit (a leaked one left a folder per test process)
  static rt_test::TempDir* tmp = &tmp_dir;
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

TEST(JobBudget, TooSmallABudgetIsRefusedBeforeAnyScanIsReadNamingSizeBudgetAndOption) {
  rt_test::TempDir out;
  JobInputs in;
  in.manifest = office() + "/scans.json";
  JobOptions o;
  o.memory_mb = 60;
  Reports r;
  // A spill file left by a run killed with -9 in the same OUT goes even when the job is refused.
  std::filesystem::create_directories(out.file("out"));
  std::ofstream(out.file("out/points.spill.tmp")) << std::string(1 << 16, 'x');
  try {
    run_job(in, o, out.file("out"), r.ctx());
    FAIL() << "a job over its budget ran";
  } catch (const OptionError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("scan_000.ply: needs about "), std::string::npos) << msg;
    EXPECT_NE(msg.find(" points), more than the memory budget of 60 MiB (memory_mb); raise memory_mb"), std::string::npos) << msg;
  }
  EXPECT_TRUE(r.seen.empty()) << "refused after stage " << r.seen.front().first;  // before the io stage started
  EXPECT_FALSE(std::filesystem::exists(out.file("out/points.spill.tmp")));
}

TEST(JobBudget, TheEstimateFollowsPointsGridAndCellsAndTheGridLimitIsCheckedUpFront) {
  MemoryEstimate e;
  const double base = e.mib();
  e.held_points = 10'000'000;  // the largest scan's: raw points are streamed
  EXPECT_NEAR(e.mib() - base, 10e6 * MemoryEstimate::kBytesPerHeldPoint / 1048576, 1e-6);
  MemoryBudget b{100000, "memory_mb"};
  OcclusionOptions oc;
  // A 100 x 100 x 10 m cloud at 2 cm voxels: 5000 x 5000 x 500 bits = 1.5 GB, past a 512 MiB grid limit.
  oc.max_grid_mb = 512;
  try {
    check_grid_memory(MemoryEstimate{}, {100, 100, 10}, true, oc, b);
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("more than occlusion.max_grid_mb = 512; raise occlusion.voxel or occlusion.max_grid_mb"), std::string::npos)
        << e.what();
  }
  oc.max_grid_mb = 4096;
  const MemoryEstimate g = check_grid_memory(MemoryEstimate{}, {100, 100, 10}, true, oc, b);
  EXPECT_GT(g.grid_bytes, 1500ull << 20);
  b.mib = 1000;
  b.option = "server config job_memory_mb";
  try {
    check_grid_memory(MemoryEstimate{}, {100, 100, 10}, true, oc, b);
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("voxel occupancy grid"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("more than the memory budget of 1000 MiB (server config job_memory_mb)"), std::string::npos) << e.what();
  }
  // The surfaces' estimate: one grid and its grown copy when a scanner is known (occlusion's
  // one grid over every room), a grid per room and a grown copy when none is.
  oc.max_grid_mb = 4096;
  const std::vector<RoomModel> rooms(15);
  const MemoryBudget none{0, "memory_mb"};
  EXPECT_EQ(check_surface_memory(g, rooms, true, oc, none).grid_copies, 2);
  EXPECT_EQ(check_surface_memory(g, rooms, false, oc, none).grid_copies, 16);
}

// Every stage the job runs is placed in the job's percent, in pipeline order, and the long
// stages report inside themselves, not only their 0 and 100.
TEST(JobProgress, StagesReportWithinThemselvesAndTheJobPercentNeverGoesBack) {
  rt_test::TempDir out;
  JobInputs in;
  in.manifest = office() + "/scans.json";
  Reports r;
  // The daemon's admission sees each estimate before the memory is taken, growing, the last
  // ("surfaces") before the occlusion stage starts.
  std::vector<std::pair<std::string, double>> estimates;
  std::size_t reports_before_surfaces = 0;
  MemoryHook hook = [&](double mib, const std::string& what) {
    estimates.emplace_back(what, mib);
    std::lock_guard<std::mutex> l(r.m);
    if (what == "surfaces") reports_before_surfaces = r.seen.size();
  };
  run_job(in, JobOptions{}, out.file("out"), r.ctx(), hook);
  ASSERT_EQ(estimates.size(), 3u);
  EXPECT_EQ(estimates[0].first, "inputs");
  EXPECT_EQ(estimates[1].first, "grid");
  EXPECT_EQ(estimates[2].first, "surfaces");
  EXPECT_GE(estimates[0].second, MemoryEstimate::kBaseMiB);
  EXPECT_GE(estimates[1].second, estimates[0].second);
  EXPECT_GE(estimates[2].second, estimates[1].second);
  for (std::size_t k = 0; k < reports_before_surfaces; ++k) EXPECT_NE(r.seen[k].first, "occlusion.raytrace");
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

// The spill file is written window by window as the scans are read (none held whole, an
// E57's scans included): its points are every scan's, in input order, re-based to the first
// scan's offset as one thread made them; a scan that cannot be read fails the job with its
// error.
TEST(JobSpill, ScansSpilledWindowByWindowAreTheOneThreadSpill) {
  rt_test::TempDir tmp;
  std::vector<std::string> files;
  std::vector<PointCloud> clouds;
  for (int k = 0; k < 5; ++k) {
    PointCloud& c = clouds.emplace_back();
    c.set_offset({100.0 * k, 50, 0});
    for (int i = 0; i < 20000 + 777 * k + (k == 3 ? 70000 : 0); ++i)
      c.add_world(100.0 * k + 0.001 * i, 50 + 0.37 * k + std::sin(0.01 * i), 0.5 * k + 0.0001 * i);
    if (k < 3) files.push_back(tmp.file("s" + std::to_string(k) + ".ply")), io::write_ply(files.back(), c);
  }
  // The last two in one E57 (the first of them more than one window of 65,536 records): its
  // scans come back after both are read, their points streamed in between.
  io::E57WriteOptions eo;
  eo.coords = io::E57WriteOptions::Coords::cartesian_double;
  std::vector<io::E57WriteScan> ws(2);
  for (int k = 0; k < 2; ++k) ws[k].cloud = &clouds[3 + k], ws[k].pose = false;
  files.push_back(tmp.file("two.e57"));
  io::write_e57(files.back(), ws, eo);
  JobInputs in;
  in.files = files;
  // One thread's spill: each scan read, re-based to the first one's offset in float.
  std::vector<float> want;
  std::vector<std::size_t> starts;
  Vec3d base{0, 0, 0};
  for (const io::Scan& s : load_inputs(in)) {
    if (starts.empty()) base = s.cloud.offset();
    starts.push_back(want.size() / 3);
    const Vec3d& o = s.cloud.offset();
    const double d[3] = {o[0] - base[0], o[1] - base[1], o[2] - base[2]};
    const std::vector<float>& xyz = s.cloud.xyz();
    for (std::size_t i = 0; i < xyz.size(); ++i) want.push_back(static_cast<float>(xyz[i] + d[i % 3]));
  }
  ASSERT_EQ(starts.size(), 5u);
  SpilledInputs got = spill_inputs(in, tmp.file("points.spill"));
  ASSERT_EQ(got.points->size(), want.size() / 3);
  EXPECT_EQ(got.points->scan_starts(), starts);
  EXPECT_EQ(got.files, (std::vector<std::string>{files[0], files[1], files[2], files[3], files[3]}));
  EXPECT_EQ(got.points->offset(), base);
  std::vector<float> seen;
  got.points->for_each([&](const PointChunk& c) { seen.insert(seen.end(), c.xyz, c.xyz + 3 * c.n); });
  EXPECT_TRUE(seen == want);
  JobInputs bad;
  bad.files = {files[0], tmp.file("missing.ply"), files[2]};
  EXPECT_THROW(spill_inputs(bad, tmp.file("points2.spill")), InputError);
}

// A job of binary PLY scans replays them from the inputs: no spill file while its passes
// run; spill_points (reconstruct --spill) spills them as before, and the model is the same.
TEST(JobSpill, BinaryScansAreReplayedNotSpilledUnlessAsked) {
  rt_test::TempDir out;
  JobInputs in;
  in.manifest = office() + "/scans.json";
  std::map<bool, nlohmann::json> models;
  for (const bool spill : {false, true}) {
    JobOptions o;
    o.spill_points = spill;
    const std::string dir = out.file(spill ? "spilled" : "replayed");
    int checked = 0;
    Context c;
    c.on_progress = [&](const std::string& s, double p) {
      if (s != "occlusion.raytrace" || p != 0) return;
      EXPECT_EQ(std::filesystem::exists(dir + "/points.spill.tmp"), spill);
      ++checked;
    };
    nlohmann::json m = run_job(in, o, dir, c).model;
    EXPECT_GE(checked, 1);
    EXPECT_FALSE(std::filesystem::exists(dir + "/points.spill.tmp"));
    m["stats"].erase("timings_s"), m["stats"].erase("cpu_s"), m["stats"].erase("peak_rss_mb"), m["stats"].erase("peak_rss_mb_by_stage");
    m["stats"]["ingest"].erase("seconds"), m["stats"]["inpaint"].erase("seconds");
    models[spill] = m;
  }
  EXPECT_EQ(models[false]["rooms"], models[true]["rooms"]);
  EXPECT_EQ(models[false]["stats"]["inpaint"], models[true]["stats"]["inpaint"]);
}
