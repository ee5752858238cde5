// The storey: every room of generated multi-room scenes, clutter that is no wall, rooms of
// different heights, and a cloud with no interior refused.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "pipeline/core/atomic_file.hpp"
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
struct StoreyRun {
  json truth, report;
  Storey storey;
};
// synth → planes → storey → model.json → eval (the room stage alone: no occlusion or openings).
StoreyRun run_storey(const std::string& preset, std::uint64_t seed, int rooms = 0, double step_deg = 0.3, bool doors_to_ceiling = false) {
  rt_test::TempDir d;
  SynthOptions so;
  so.preset = preset, so.seed = seed, so.step_deg = step_deg, so.cell = 0.1, so.rooms = rooms, so.doors_to_ceiling = doors_to_ceiling;
  run_synth(so, d.path().string());
  std::vector<io::Scan> scans = load_inputs(JobInputs{{}, d.file("scans.json"), "", ""});
  std::vector<std::optional<Vec3d>> origins;
  for (auto& s : scans) origins.push_back(s.cloud.origin);
  PointCloud cloud = voxel_reduce(merge_scans(scans), VoxelOptions{});
  PlanesResult pr = detect_planes_rht(cloud, RhtOptions{});
  StoreyRun r;
  r.storey = build_storey(cloud, pr, origins, RoomOptions{});
  json jrooms = json::array();
  for (auto& room : r.storey.rooms) jrooms.push_back(to_json(room));
  json model = {{"schema", "roomtrace.model/1"}, {"units", "m"}, {"rooms", jrooms}, {"connections", connections_json(r.storey)}};
  write_text_atomic(d.file("model.json"), model.dump());
  r.report = run_eval(d.file("truth.json"), d.file("model.json"));
  std::ifstream in(d.file("truth.json"));
  r.truth = json::parse(in);
  return r;
}
}  // namespace

// Offices both sides of a corridor: every room one-to-one at plan IoU >= 0.9 with all its
// walls, shared walls as one element with both faces and the inner thickness, doors joining
// each office to the corridor.
TEST(Storey, CorridorEveryRoomItsWallsAndItsDoor) {
  StoreyRun r = run_storey("corridor", 7, 2);  // 2 offices a side + the corridor
  const json& rm = r.report["rooms"];
  EXPECT_EQ(rm["truth"], 5);
  EXPECT_EQ(rm["model"], 5) << rm.dump();
  EXPECT_EQ(rm["matched"], 5) << rm.dump();
  EXPECT_GE(rm["min_iou"].get<double>(), 0.9) << rm.dump();
  EXPECT_EQ(rm["all_walls_right"], 5) << rm.dump();
  EXPECT_EQ(r.report["surfaces"]["wall"]["missed"], 0);
  EXPECT_EQ(r.report["surfaces"]["wall"]["spurious"], 0);
  EXPECT_LE(r.report["surfaces"]["max_offset_cm"].get<double>(), 2.0);
  // Each office shares a 12 cm wall with the corridor: one element with the corridor's face
  // and the offices' faces behind it.
  int shared = 0;
  for (auto& w : r.storey.walls)
    if (w.faces.size() >= 2) {
      ++shared;
      EXPECT_NEAR(w.thickness, 0.12, 0.03) << w.id;
    }
  EXPECT_GE(shared, 4);
  // The plan's door gaps join every office to the corridor.
  EXPECT_GE(rm["doors"]["recall"].get<double>(), 0.8) << rm["doors"].dump();
}

// Corridor seed 5204 (3 offices a side): the 23 cm wall between the corridor and the south
// offices was an eighth "room", its inside lit by floor cells at its edges and the rays
// through its doors. No room is narrower than a wall.
// Doorways to the ceiling (no lintel: the plan sees no door gap, only a door-wide neck
// between two walls): still every office its own room, joined to the corridor.
TEST(Storey, DoorwaysWithoutLintelStillSplitRooms) {
  StoreyRun r = run_storey("corridor", 5101, 0, 0.3, true);
  const json& rm = r.report["rooms"];
  EXPECT_EQ(rm["model"], rm["truth"]) << rm.dump();
  EXPECT_EQ(rm["matched"], rm["truth"]) << rm.dump();
  EXPECT_GE(rm["min_iou"].get<double>(), 0.9) << rm.dump();
  EXPECT_EQ(r.report["surfaces"]["wall"]["spurious"], 0);
}

// A south office's wall line drawn on across the corridor runs 8-9 cm in front of a north
// office's wall: the strip between them has no floor evidence of its own (the wall's feet
// are masked, the rays stop short of the wall) and was left out, the room's wall put on the
// line in front (9.2 cm off on corridor seed 5103, 9.1 on storey 5015).
TEST(Storey, ANarrowStripAlongAWallIsTheRoomsFloor) {
  StoreyRun r = run_storey("corridor", 5103);
  const json& rm = r.report["rooms"];
  EXPECT_EQ(rm["matched"], rm["truth"]) << rm.dump();
  EXPECT_LE(r.report["surfaces"]["max_offset_cm"].get<double>(), 2.0);
  EXPECT_EQ(r.report["surfaces"]["wall"]["spurious"], 0);
}

TEST(Storey, TheInsideOfAThickWallIsNoRoom) {
  StoreyRun r = run_storey("corridor", 5204, 0, SynthOptions{}.step_deg);  // at the generator's own step
  const json& rm = r.report["rooms"];
  EXPECT_EQ(rm["model"], rm["truth"]) << rm.dump();
  EXPECT_EQ(rm["matched"], rm["truth"]) << rm.dump();
  EXPECT_EQ(r.report["surfaces"]["wall"]["spurious"], 0);
  for (auto& room : r.storey.rooms) {
    double a = 0, per = 0;
    for (std::size_t k = 0; k < room.polygon.size(); ++k) {
      const auto &p = room.polygon[k], &q = room.polygon[(k + 1) % room.polygon.size()];
      a += p[0] * q[1] - q[0] * p[1], per += std::hypot(q[0] - p[0], q[1] - p[1]);
    }
    EXPECT_GT(std::fabs(a) / per, 0.5) << room.id;  // 2 area / perimeter > 1 m
  }
}

// Beams and a duct under the ceiling, a shelf off a wall, a column, a cabinet row: one room,
// four walls, nothing spurious.
TEST(Storey, BeamsDuctShelfAndColumnAreNoWalls) {
  for (std::uint64_t seed : {3, 8}) {
    StoreyRun r = run_storey("beams", seed);
    const json& s = r.report["surfaces"]["wall"];
    EXPECT_EQ(r.storey.rooms.size(), 1u) << "seed " << seed;
    EXPECT_EQ(s["missed"], 0) << "seed " << seed;
    EXPECT_EQ(s["spurious"], 0) << "seed " << seed;
    EXPECT_LE(r.report["surfaces"]["max_offset_cm"].get<double>(), 2.0) << "seed " << seed;
    bool beam_seen = false;
    for (auto& [why, n] : r.storey.summary.discarded) beam_seen = beam_seen || why.find("beam") != std::string::npos;
    EXPECT_TRUE(beam_seen) << "seed " << seed << ": no plane was set aside as a beam or duct";
  }
}

// Rooms of one storey with different ceilings each get their own height.
TEST(Storey, EachRoomItsOwnCeilingHeight) {
  StoreyRun r = run_storey("heights", 5);
  ASSERT_EQ(r.report["rooms"]["matched"], 3) << r.report["rooms"].dump();
  for (const json& pr : r.report["rooms"]["per_room"]) {
    const RoomModel* m = nullptr;
    for (auto& room : r.storey.rooms)
      if (room.id == pr["model"].get<std::string>()) m = &room;
    ASSERT_NE(m, nullptr);
    ASSERT_TRUE(m->ceiling_z.has_value());
    for (auto& t : r.truth["rooms"])
      if (t["id"] == pr["truth"]) EXPECT_NEAR(*m->ceiling_z, t["ceiling_z"].get<double>(), 0.03) << m->id;
  }
}

// An outdoor street (3DTK sample) has no interior: refused, saying what was seen.
TEST(RealData, OutdoorStreetHasNoInterior) {
  RT_REQUIRE_SHARED_DATA();
  JobInputs in;
  in.files = {rt_test::shared_data() + "/3dtk_outdoor/scan000.3d"};
  in.format = "uos";
  std::vector<io::Scan> scans;
  try {
    scans = load_inputs(in);
  } catch (const std::exception& e) {
    GTEST_SKIP() << "3DTK sample not readable here: " << e.what();
  }
  std::vector<std::optional<Vec3d>> origins;
  for (auto& s : scans) origins.push_back(s.cloud.origin);
  PointCloud cloud = voxel_reduce(merge_scans(scans), VoxelOptions{});
  PlanesResult pr = detect_planes_rht(cloud, RhtOptions{});
  try {
    build_storey(cloud, pr, origins, RoomOptions{});
    FAIL() << "a room was made of a street";
  } catch (const RoomError& e) {
    EXPECT_NE(std::string(e.what()).find("no interior found"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("planes seen"), std::string::npos) << e.what();
  }
}
