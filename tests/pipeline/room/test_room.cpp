#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <nlohmann/json.hpp>

#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/eval/eval.hpp"
#include "pipeline/io/manifest.hpp"
#include "pipeline/job/job.hpp"
#include "pipeline/preprocess/voxel.hpp"
#include "pipeline/room/room_json.hpp"
#include "pipeline/synth/synth.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;
using nlohmann::json;

namespace {
struct RoomRun {
  json truth, model, report;
  RoomModel room;
};
// synth → planes → room → model.json → eval, the way `reconstruct` chains them.
RoomRun run_room(const std::string& preset, std::uint64_t seed) {
  rt_test::TempDir d;
  SynthOptions so;
  so.preset = preset, so.seed = seed, so.step_deg = 0.25, so.cell = 0.1;
  run_synth(so, d.path().string());
  io::Manifest m = io::load_manifest(d.file("scans.json"));
  PointCloud all;
  std::vector<Vec3d> origins;
  for (auto& s : io::read_inputs({}, &m)) {
    origins.push_back(*s.cloud.origin);
    all.append(s.cloud);
  }
  PointCloud cloud = voxel_reduce(all, VoxelOptions{});
  PlanesResult pr = detect_planes_rht(cloud, RhtOptions{});
  RoomRun r;
  r.room = build_room(cloud, pr, origins, RoomOptions{});
  r.model = {{"schema", "roomtrace.model/1"}, {"units", "m"}, {"rooms", {to_json(r.room)}}};
  write_text_atomic(d.file("model.json"), r.model.dump());
  r.report = run_eval(d.file("truth.json"), d.file("model.json"));
  std::ifstream in(d.file("truth.json"));
  r.truth = json::parse(in);
  return r;
}
}  // namespace

class RoomQuality : public ::testing::TestWithParam<std::tuple<std::string, int>> {};

TEST_P(RoomQuality, EveryWallFloorAndCeilingNoneSpuriousWithinTolerance) {
  auto [preset, seed] = GetParam();
  RoomRun r = run_room(preset, 200 + seed);
  const json& s = r.report["surfaces"];
  for (const char* kind : {"floor", "ceiling", "wall"}) {
    EXPECT_EQ(s[kind]["missed"], 0) << kind;
    EXPECT_EQ(s[kind]["spurious"], 0) << kind;
  }
  for (const auto& m : s["matches"]) {
    EXPECT_LE(m["offset_cm"].get<double>(), 2.0) << m;
    EXPECT_LE(m["angle_deg"].get<double>(), 0.5) << m;
  }
  EXPECT_GE(r.report["walls_isprs"]["completeness"].get<double>(), 0.95);
  EXPECT_GE(r.report["walls_isprs"]["correctness"].get<double>(), 0.95);
  // Room polygon corners within 3 cm of the true ones, counter-clockwise.
  const json& tp = r.truth["rooms"][0]["polygon"];
  ASSERT_EQ(r.room.polygon.size(), tp.size());
  double area2 = 0;
  for (std::size_t i = 0, j = r.room.polygon.size() - 1; i < r.room.polygon.size(); j = i++)
    area2 += r.room.polygon[j][0] * r.room.polygon[i][1] - r.room.polygon[i][0] * r.room.polygon[j][1];
  EXPECT_GT(area2, 0);
  for (const auto& tc : tp) {
    double best = 1e9;
    for (const auto& c : r.room.polygon) best = std::min(best, std::hypot(c[0] - tc[0].get<double>(), c[1] - tc[1].get<double>()));
    EXPECT_LE(best, 0.03) << preset << " corner " << tc;
  }
  // Walls' normals point into the room; their corners lie on their planes.
  for (const auto& w : r.room.surfaces) {
    for (const auto& c : w.corners) EXPECT_LT(std::fabs(w.normal[0] * c[0] + w.normal[1] * c[1] + w.normal[2] * c[2] + w.d), 1e-6);
  }
  EXPECT_GT(r.room.summary.discarded.size(), 0u);  // clutter planes were seen and discarded, with reasons
}
INSTANTIATE_TEST_SUITE_P(Presets, RoomQuality,
                         ::testing::Combine(::testing::Values("office", "seminar", "lshape", "skewed"), ::testing::Values(1, 2)),
                         [](const auto& i) { return std::get<0>(i.param) + "_seed" + std::to_string(std::get<1>(i.param)); });
INSTANTIATE_TEST_SUITE_P(Occluded, RoomQuality,
                         ::testing::Values(std::tuple<std::string, int>{"basement", 2}, std::tuple<std::string, int>{"multiscan", 2},
                                           std::tuple<std::string, int>{"basement", 4}, std::tuple<std::string, int>{"multiscan", 4},
                                           std::tuple<std::string, int>{"basement", 101}),
                         [](const auto& i) { return std::get<0>(i.param) + "_seed" + std::to_string(std::get<1>(i.param)); });
// Shelves reaching the ceiling band: in basement 203 and multiscan 201/203 a shelf front
// parallel to the back wall (and in 203 a side panel) joined the outline as walls.
INSTANTIATE_TEST_SUITE_P(ShelvesInTheBand, RoomQuality,
                         ::testing::Values(std::tuple<std::string, int>{"basement", 1}, std::tuple<std::string, int>{"multiscan", 1},
                                           std::tuple<std::string, int>{"basement", 3}, std::tuple<std::string, int>{"multiscan", 3}),
                         [](const auto& i) { return std::get<0>(i.param) + "_seed" + std::to_string(std::get<1>(i.param)); });

TEST(Room, MissingSurfacesFailWithWhatIsMissingAndWhatWasSeen) {
  PointCloud c;
  c.set_offset({0, 0, 0});
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) c.add_world(i * 0.05, j * 0.05, 0);  // a floor, nothing else
  PlanesResult pr = detect_planes_rht(c, RhtOptions{});
  ASSERT_EQ(pr.planes.size(), 1u);
  RoomOptions strict;
  strict.allow_missing_ceiling = false;
  try {
    build_room(c, pr, {{1, 1, 1.5}}, strict);
    FAIL();
  } catch (const RoomError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("no interior found"), std::string::npos) << m;
    EXPECT_NE(m.find("no vertical plane"), std::string::npos) << m;
    EXPECT_NE(m.find("planes seen: P1 n=(0.00,0.00,1.00)"), std::string::npos) << m;
  }
  try {
    build_room(c, PlanesResult{}, {{1, 1, 1.5}}, RoomOptions{});
    FAIL();
  } catch (const RoomError& e) {
    EXPECT_NE(std::string(e.what()).find("no interior found: no floor"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("planes seen: none"), std::string::npos) << e.what();
  }
}

TEST(Room, OptionsAreChecked) {
  EXPECT_NO_THROW(RoomOptions{}.check());
  RoomOptions o;
  o.door_min_width = 2, o.door_max_width = 1;
  try {
    o.check();
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("RoomOptions.door_max_width = 1"), std::string::npos) << e.what();
  }
}

namespace {
JobOptions rgbd() {
  JobOptions o;
  apply_profile("rgbd", o);
  return o;
}
}  // namespace

// The RGB-D room (walls leaning 1-4 degrees, a sofa, curtain and cabinets along the west wall,
// the south-east corner never seen): the floor and the labelled wall instances must lie on
// the model's floor and walls. The west side has two parallel candidates 18 cm apart (the
// window recess and the wall beside it), and which one the outline keeps depends on the
// sampling: of ten runs (seeds 1-5, unreduced and at the 2 cm default reduction) at least
// eight must put every large labelled wall on a model wall. Measured: 8 of 10.
TEST(RealData, ScanNetRoomFloorAndWallsFound) {
  RT_REQUIRE_SHARED_DATA();
  io::Scan s = io::read_scan(rt_test::shared_data() + "/scannet_scene0451_01/scene0451_01_labeled.txt");
  int good = 0;
  std::string report;
  for (double vox : {0.0, 0.02})
    for (std::uint64_t seed = 1; seed <= 5; ++seed) {
      JobOptions o = rgbd();
      o.rht.random_seed = seed;
      VoxelOptions vo;
      vo.voxel_size = vox > 0 ? vox : 0.02;
      const PointCloud cloud = vox > 0 ? voxel_reduce(s.cloud, vo) : s.cloud;
      PlanesResult pr = detect_planes_rht(cloud, o.rht);
      RoomModel room = build_room(cloud, pr, {}, o.room);  // a failure here fails the test
      const Attribute* lab = cloud.find("label");
      const Attribute* ins = cloud.find("instance");
      const RoomSurface* fl = nullptr;
      for (auto& f : room.surfaces) if (f.kind == "floor") fl = &f;
      ASSERT_NE(fl, nullptr);
      std::map<int, std::pair<int, int>> walls;  // instance → (near a model wall, total)
      int floor_near = 0, floor_total = 0;
      for (std::size_t i = 0; i < cloud.size(); ++i) {
        Vec3d p = cloud.world(i);
        auto dist = [&](const RoomSurface& w) { return std::fabs(w.normal[0] * p[0] + w.normal[1] * p[1] + w.normal[2] * p[2] + w.d); };
        if (lab->data[i] == 2) ++floor_total, floor_near += dist(*fl) < 0.05;
        if (lab->data[i] != 1) continue;
        auto& c = walls[static_cast<int>(ins->data[i])];
        ++c.second;
        for (auto& w : room.surfaces)
          if (w.kind == "wall" && dist(w) < 0.10) { ++c.first; break; }
      }
      EXPECT_GT(floor_near, floor_total * 9 / 10) << "voxel " << vox << " seed " << seed;
      ASSERT_EQ(walls.size(), 5u);
      bool large_ok = true;
      int matched = 0;
      std::ostringstream r;
      r << "voxel " << vox << " seed " << seed << ":";
      for (auto& [inst, c] : walls) {
        if (c.second >= 1000 && c.first <= c.second / 2) large_ok = false;
        matched += c.first > c.second / 2;
        r << " wall " << inst << " " << c.first << "/" << c.second;
      }
      good += large_ok && matched >= 4;
      report += r.str() + "\n";
    }
  EXPECT_GE(good, 8) << report;
}

// A scan with no ceiling: the room has floor and walls, its ceiling height inferred from the
// wall tops (flagged) but no ceiling surface, and says so;
// with allow_missing_ceiling off it is refused.
TEST(RealData, ScanNetWithoutItsTopHasNoCeilingAndSaysSo) {
  RT_REQUIRE_SHARED_DATA();
  io::Scan s = io::read_scan(rt_test::shared_data() + "/scannet_scene0451_01/scene0451_01_labeled.txt");
  std::vector<std::size_t> keep;
  for (std::size_t i = 0; i < s.cloud.size(); ++i)
    if (s.cloud.world(i)[2] < 2.3) keep.push_back(i);  // the unlabelled ceiling points above 2.35 m go
  PointCloud cut = s.cloud.subset(keep);
  PlanesResult pr = detect_planes_rht(cut, rgbd().rht);
  RoomModel room = build_room(cut, pr, {}, rgbd().room);
  // No ceiling surface; its height inferred from the wall tops (under the 2.3 m cut) and flagged.
  ASSERT_TRUE(room.ceiling_z.has_value());
  EXPECT_TRUE(room.ceiling_inferred);
  EXPECT_GT(*room.ceiling_z, 1.8);
  EXPECT_LE(*room.ceiling_z, 2.3);
  for (auto& f : room.surfaces) EXPECT_NE(f.kind, "ceiling") << "a ceiling surface was invented";
  EXPECT_GE(room.summary.walls, 4);
  bool warned = false;
  for (auto& w : room.summary.warnings) warned = warned || w.find("no ceiling found") != std::string::npos;
  EXPECT_TRUE(warned);
  RoomOptions strict = rgbd().room;
  strict.allow_missing_ceiling = false;
  try {
    build_room(cut, pr, {}, strict);
    FAIL() << "a ceiling was invented";
  } catch (const RoomError& e) {
    EXPECT_NE(std::string(e.what()).find("no ceiling found"), std::string::npos) << e.what();
  }
}

namespace {
// Generated office seed 9 at a coarse step: its one scan.
io::Scan office9_scan() {
  rt_test::TempDir d;
  SynthOptions so;
  so.preset = "office", so.seed = 9, so.step_deg = 0.3, so.cell = 0.1;
  run_synth(so, d.path().string());
  io::Manifest m = io::load_manifest(d.file("scans.json"));
  return io::read_inputs({}, &m)[0];
}
}  // namespace

// Without a ceiling the room is open at the top and the warning says why (allow_missing_ceiling,
// the default); with it off the room is refused.
TEST(Room, MissingCeilingAllowedGivesAnOpenRoomAndAWarning) {
  io::Scan s = office9_scan();
  std::vector<std::size_t> keep;
  for (std::size_t i = 0; i < s.cloud.size(); ++i)
    if (s.cloud.world(i)[2] < 2.6) keep.push_back(i);  // the ceiling (about 2.8 m) is cut away
  PointCloud cut = voxel_reduce(s.cloud.subset(keep), VoxelOptions{});
  PlanesResult pr = detect_planes_rht(cut, RhtOptions{});
  RoomOptions strict;
  strict.allow_missing_ceiling = false;
  EXPECT_THROW(build_room(cut, pr, {*s.cloud.origin}, strict), RoomError);
  RoomModel room = build_room(cut, pr, {*s.cloud.origin}, RoomOptions{});
  ASSERT_TRUE(room.ceiling_z.has_value());
  EXPECT_TRUE(room.ceiling_inferred);
  EXPECT_LT(*room.ceiling_z, 2.6);  // where the walls' points end, under the cut
  EXPECT_GT(*room.ceiling_z, 2.3);
  EXPECT_EQ(room.summary.walls, 4);
  ASSERT_FALSE(room.summary.warnings.empty());
  EXPECT_NE(room.summary.warnings[0].find("no ceiling found"), std::string::npos);
  for (auto& f : room.surfaces) EXPECT_NE(f.kind, "ceiling");
}

// A room seen from one side (a camera frame, a scan cropped short of a wall): the far wall
// and the half metre of floor and ceiling before it are cut away. The room still comes out,
// closed along a line just past the floor seen, and that wall says it was not seen.
TEST(Room, OpenSideIsClosedAndFlaggedUnseen) {
  io::Scan s = office9_scan();
  PointCloud full = voxel_reduce(s.cloud, VoxelOptions{});
  RoomModel whole = build_room(full, detect_planes_rht(full, RhtOptions{}), {*s.cloud.origin}, RoomOptions{});
  double x0 = 1e9, x1 = -1e9, y1 = -1e9;
  for (auto& v : whole.polygon) x0 = std::min(x0, v[0]), x1 = std::max(x1, v[0]), y1 = std::max(y1, v[1]);
  for (auto& f : whole.surfaces) EXPECT_FALSE(f.unseen) << f.id;
  std::vector<std::size_t> keep;
  for (std::size_t i = 0; i < s.cloud.size(); ++i)
    if (s.cloud.world(i)[1] < y1 - 0.5) keep.push_back(i);
  PointCloud cut = voxel_reduce(s.cloud.subset(keep), VoxelOptions{});
  RoomModel room = build_room(cut, detect_planes_rht(cut, RhtOptions{}), {*s.cloud.origin}, RoomOptions{});
  int unseen = 0;
  for (auto& f : room.surfaces) {
    if (f.kind != "wall" || !f.unseen) continue;
    ++unseen;
    EXPECT_EQ(f.inliers, 0u);
    EXPECT_NEAR(std::fabs(f.normal[1]), 1.0, 1e-3) << f.id;  // the cut side, across y
    EXPECT_NEAR(-f.d / f.normal[1], y1 - 0.5, 0.35) << f.id;
  }
  EXPECT_EQ(unseen, 1);
  double cx0 = 1e9, cx1 = -1e9;
  for (auto& v : room.polygon) cx0 = std::min(cx0, v[0]), cx1 = std::max(cx1, v[0]);
  EXPECT_NEAR(cx0, x0, 0.05);  // the side walls are the seen ones
  EXPECT_NEAR(cx1, x1, 0.05);
  bool warned = false;
  for (auto& w : room.summary.warnings) warned = warned || w.find("no wall seen") != std::string::npos;
  EXPECT_TRUE(warned);
}
