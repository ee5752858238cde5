// Opening detection: the features on a hand-made wall, the SVM file, and generated scenes
// (seeds the training never saw: it uses 1001+) scored by eval.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>
#include <sstream>

#include "pipeline/core/error.hpp"
#include "pipeline/eval/eval.hpp"
#include "pipeline/job/job.hpp"
#include "pipeline/openings/openings.hpp"
#include "pipeline/synth/synth.hpp"
#include "tests/pipeline/box_room.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;
using nlohmann::json;

namespace {

// A 4 x 2.5 m wall at 2 cm: measured everywhere (depth noise 2 mm, plus a 1 cm tilt over
// the window's width) except an empty 1.2 x 1.0 m window at u 1.0, sill 1.0.
SurfaceLabels wall_with_window(double tilt = 0) {
  SurfaceLabels s;
  s.id = "W", s.kind = "wall";
  s.grid = {{0, 0, 0}, {1, 0, 0}, {0, 0, 1}, 0.02, 200, 125};
  s.labels = Image<std::uint8_t>(200, 125, static_cast<std::uint8_t>(CellLabel::occupied));
  s.depth = Image<float>(200, 125, 0.0f);
  std::mt19937 rng(3);
  std::normal_distribution<float> noise(0, 0.002f);
  for (int r = 0; r < 125; ++r)
    for (int c = 0; c < 200; ++c) {
      const int y = 124 - r;
      s.depth.at(c, r) = noise(rng) + static_cast<float>(tilt * c / 200.0);
      if (c >= 50 && c < 110 && y >= 50 && y < 100) {
        s.labels.at(c, r) = static_cast<std::uint8_t>(CellLabel::empty);
        s.depth.at(c, r) = std::numeric_limits<float>::quiet_NaN();
      }
    }
  return s;
}

const Candidate* exact(const std::vector<Candidate>& cs, int x0, int x1, int y0, int y1, int tol = 1) {
  for (auto& c : cs)
    if (std::abs(c.x0 - x0) <= tol && std::abs(c.x1 - x1) <= tol && std::abs(c.y0 - y0) <= tol && std::abs(c.y1 - y1) <= tol) return &c;
  return nullptr;
}

// A merged scene (no origins, 6 cm spacing) generated into tmp/scene, reconstructed into
// tmp/out with the default options; returns the eval report.
json merged_scene_report(const rt_test::TempDir& tmp, const std::string& preset, int seed, double step_deg = 0) {
  SynthOptions so;
  so.preset = preset, so.seed = seed, so.merged = true, so.spacing = 0.06, so.step_deg = step_deg;
  const std::string scene = tmp.file("scene"), out = tmp.file("out");
  run_synth(so, scene);
  JobInputs in;
  in.manifest = scene + "/scans.json";
  run_job(in, JobOptions{}, out);
  return run_eval(scene + "/truth.json", out + "/model.json");
}

}  // namespace

TEST(Openings, FourteenFeaturesOfTheTrueWindowCandidate) {
  const SurfaceLabels s = wall_with_window();
  WallOpenings st;
  std::vector<Candidate> cs = wall_candidates(s, OpeningOptions{}, &st);
  ASSERT_FALSE(cs.empty());
  EXPECT_GE(st.lines, 4);
  const Candidate* c = exact(cs, 50, 110, 50, 100);
  ASSERT_NE(c, nullptr) << cs.size() << " candidates";
  const auto& f = c->f;
  const double w = (c->x1 - c->x0) * 0.02, h = (c->y1 - c->y0) * 0.02;
  EXPECT_NEAR(f[0], w * h, 1e-4);                 // area
  EXPECT_NEAR(f[1], w / h, 1e-4);                 // aspect
  EXPECT_NEAR(f[2], (c->x1 - c->x0) / 200.0, 1e-5);
  EXPECT_NEAR(f[3], (c->y1 - c->y0) / 125.0, 1e-5);
  EXPECT_NEAR(f[4], (125 - c->y1) * 0.02, 1e-5);  // to the top
  EXPECT_NEAR(f[5], c->y0 * 0.02, 1e-5);          // to the bottom
  EXPECT_NEAR(f[6], c->x0 * 0.02, 1e-5);          // to the left
  EXPECT_NEAR(f[7], (200 - c->x1) * 0.02, 1e-5);  // to the right
  EXPECT_NEAR(f[8], 0.002, 0.0006);               // plane-fit RMS = the depth noise
  EXPECT_GT(f[11], 0.9f);                         // empty
  EXPECT_LT(f[9], 0.1f);                          // occupied
  EXPECT_NEAR(f[10], 0.0, 1e-6);                  // occluded
  EXPECT_GT(f[14], 0.8f);                         // edges along all four sides
  // The plane fit removes a tilt: RMS stays the noise, not the 1 cm ramp.
  const SurfaceLabels tilted = wall_with_window(0.05);
  std::vector<Candidate> ct = wall_candidates(tilted, OpeningOptions{});
  const Candidate* t = exact(ct, 50, 110, 50, 100);
  ASSERT_NE(t, nullptr);
  EXPECT_NEAR(t->f[8], 0.002, 0.0008);
}

TEST(Openings, DetectsTheWindowAndRelabelsItsCells) {
  OcclusionResult occ;
  occ.surfaces.push_back(wall_with_window());
  RoomModel room;
  room.floor_z = 0;
  OpeningsResult r = detect_openings(occ, room, OpeningOptions{});
  ASSERT_EQ(r.walls.size(), 1u);
  ASSERT_EQ(r.walls[0].openings.size(), 1u);
  const Opening& o = r.walls[0].openings[0];
  EXPECT_EQ(o.kind, "window");
  EXPECT_NEAR(o.u0, 1.0, 0.03);
  EXPECT_NEAR(o.width, 1.2, 0.04);
  EXPECT_NEAR(o.height, 1.0, 0.04);
  EXPECT_NEAR(o.sill, 1.0, 0.03);
  EXPECT_GT(o.confidence, 0.5);
  ASSERT_EQ(o.corners.size(), 4u);
  EXPECT_NEAR(o.corners[2][0], o.u0 + o.width, 1e-9);
  EXPECT_NEAR(o.corners[2][2], o.sill + o.height, 1e-9);
  // No empty cell is left: the window's are openings, any other would be occluded.
  std::size_t opening = 0, empty = 0;
  for (auto l : occ.surfaces[0].labels.data) opening += l == static_cast<std::uint8_t>(CellLabel::opening), empty += l == static_cast<std::uint8_t>(CellLabel::empty);
  EXPECT_EQ(empty, 0u);
  EXPECT_NEAR(static_cast<double>(opening), 60.0 * 50.0, 300.0);
  EXPECT_NEAR(occ.surfaces[0].opening, 3000.0 / 25000.0, 0.015);
}

namespace {
// A wall seen from no known origin (a merged cloud: labels from a virtual viewpoint), 4 x
// 2.52 m at 4 cm, as a merged basement's door wall: a column's shadow, point-less and
// hidden from floor to ceiling over u 0.4-1.44 m, runs into a door at u 1.2-2.08 m, 2.0 m
// high, so the door's left side and the left of its head lie in the shadow. `open`: the door
// gap is point-less and hidden too (its own leaf shadows it), and the leaf stands into the
// room at the door's right side, 0.88 m long and 2.0 m high (points every 5 cm). Closed: the
// seen part of the leaf (u 1.48-2.08) has points 4 cm behind the plane (less than
// openings.recess: the depth image hardly tells them from hidden cells) on every other cell
// (6 cm samples), the others hidden. The floor in front is sampled too.
// A wall surface of W x H cells of 4 cm in the plane y = 0, every cell occupied at depth 0.
SurfaceLabels occupied_wall_4cm(int W, int H) {
  SurfaceLabels s;
  s.id = "W", s.kind = "wall";
  s.grid = {{0, 0, 0}, {1, 0, 0}, {0, 0, 1}, 0.04, W, H};
  s.normal = {0, 1, 0};
  s.labels = Image<std::uint8_t>(W, H, static_cast<std::uint8_t>(CellLabel::occupied));
  s.depth = Image<float>(W, H, 0.0f);
  s.blocked = Image<std::uint8_t>(W, H, 0);
  return s;
}

struct MergedDoorWall {
  OcclusionResult occ;
  PointCloud pts;
};
MergedDoorWall merged_door_wall(bool open, int shadow_top = 63, int leaf_from = 37) {
  MergedDoorWall m;
  const int W = 100, H = 63;
  SurfaceLabels s = occupied_wall_4cm(W, H);
  std::mt19937 rng(4);
  std::normal_distribution<float> noise(0, 0.002f);
  for (int r = 0; r < H; ++r)
    for (int c = 0; c < W; ++c) {
      const int y = H - 1 - r;
      s.depth.at(c, r) = noise(rng);
      const bool shadow = c >= 10 && c < leaf_from - 1 && y < shadow_top, door = c >= 30 && c < 52 && y < 50;
      const bool leaf_point = !open && door && c >= leaf_from && (c + y) % 2 == 0;
      if (leaf_point) s.depth.at(c, r) = -0.038f + noise(rng);
      else if (shadow || door) {
        s.labels.at(c, r) = static_cast<std::uint8_t>(CellLabel::unobserved);
        s.depth.at(c, r) = std::numeric_limits<float>::quiet_NaN();
        s.blocked.at(c, r) = 1;
      }
    }
  m.occ.surfaces.push_back(s);
  for (double x = 0.05; x < 4.0; x += 0.05)
    for (double y = 0.1; y < 3.0; y += 0.05) m.pts.add_world(x, y, 0.01);
  if (open)
    for (double e = 0.03; e <= 0.881; e += 0.05)
      for (double z = 0.02; z <= 2.0; z += 0.05) m.pts.add_world(2.06, e, z);
  return m;
}
// The openings found on the merged door wall (none when its wall is not reported).
std::vector<Opening> door_wall_openings(MergedDoorWall& m) {  // detect_openings relabels m.occ
  RoomModel room;
  room.floor_z = 0;
  OpeningsResult r = detect_openings(m.occ, room, OpeningOptions{}, {}, &m.pts);
  return r.walls.size() == 1 ? r.walls[0].openings : std::vector<Opening>{};
}
}  // namespace

// Merged basement doors behind the column (seeds 3000, 3004, 3005): the open leaf is seen,
// the gap's far side and head are not (no edge, no candidate but floor-to-ceiling ones, which
// the head rule drops). The leaf's length and top give the door.
TEST(Openings, OpenLeafGivesTheDoorItsWidthWhereTheGapIsHidden) {
  MergedDoorWall m = merged_door_wall(true);
  const std::vector<Opening> os = door_wall_openings(m);
  ASSERT_EQ(os.size(), 1u);
  const Opening& o = os[0];
  EXPECT_EQ(o.kind, "door");
  EXPECT_NEAR(o.u1, 2.08, 0.05);
  EXPECT_NEAR(o.width, 0.88, 0.07);
  EXPECT_NEAR(o.height, 2.0, 0.06);
  EXPECT_EQ(o.leaf, "right");
}

// Merged basement seed 6006: the column's shadow stops 40 cm under the wall's top, so the
// shadow and the gap make one floor-reaching rectangle with a head, 1.6-1.7 m wide, which the
// leaf beside it confirmed as a door. The leaf's length belies it: one door, 0.88 m wide.
TEST(Openings, OpenLeafReplacesTheTooWideDoorAtItsHinge) {
  MergedDoorWall m = merged_door_wall(true, 53);
  const std::vector<Opening> os = door_wall_openings(m);
  ASSERT_EQ(os.size(), 1u);
  const Opening& o = os[0];
  EXPECT_EQ(o.kind, "door");
  EXPECT_NEAR(o.u1, 2.08, 0.05);
  EXPECT_NEAR(o.width, 0.88, 0.07);
  EXPECT_NEAR(o.height, 2.0, 0.06);
}

// Merged basement closed doors behind the column (seeds 3001, 3003, 3008): the leaf's seen
// part, points a few cm behind the plane between hidden cells, meets the hidden shadow without
// an edge. It is the door with its right side, its height, floor-reaching, and as wide as the
// narrowest common door (openings.door_hidden_width, 0.8 m): the seen 0.6 m and the rest
// in the shadow.
TEST(Openings, ClosedLeafSeenInPartRunsOnIntoTheShadow) {
  MergedDoorWall m = merged_door_wall(false);
  const std::vector<Opening> os = door_wall_openings(m);
  ASSERT_EQ(os.size(), 1u);
  const Opening& o = os[0];
  EXPECT_EQ(o.kind, "door");
  EXPECT_NEAR(o.u1, 2.08, 0.05);
  EXPECT_NEAR(o.width, 0.8, 0.05);
  EXPECT_NEAR(o.v0, 0.0, 0.01);
  EXPECT_NEAR(o.height, 2.0, 0.06);
}

// Merged basement seeds 7004, 7017, 7018: the column's shadow leaves 0.13-0.35 m of the closed
// leaf seen, narrower than openings.min_width, so no door was found. Seen up to the shadow,
// it is the door 0.8 m wide, the rest in the shadow.
TEST(Openings, ClosedLeafSeenNarrowerThanAnOpeningIsStillTheDoor) {
  MergedDoorWall m = merged_door_wall(false, 63, 47);  // 0.2 m of the leaf seen
  const std::vector<Opening> os = door_wall_openings(m);
  ASSERT_EQ(os.size(), 1u);
  const Opening& o = os[0];
  EXPECT_EQ(o.kind, "door");
  EXPECT_NEAR(o.u1, 2.08, 0.05);
  EXPECT_NEAR(o.width, 0.8, 0.05);
  EXPECT_NEAR(o.height, 2.0, 0.06);
}

// A closed door seen whole on a wall seen from no known origin, its head 23 cm under the
// wall's top (TLS sample2 at 12 cm cells: two cells): the candidates find it, and the seen-leaf
// rule must not add it a second time (it took a final that near the top for one the head
// rule would drop).
TEST(Openings, ClosedLeafSeenWholeIsOneDoor) {
  const int W = 100, H = 63;
  SurfaceLabels s = occupied_wall_4cm(W, H);
  std::mt19937 rng(6);
  std::normal_distribution<float> noise(0, 0.002f);
  for (int r = 0; r < H; ++r)
    for (int c = 0; c < W; ++c) s.depth.at(c, r) = (c >= 30 && c < 52 && H - 1 - r < 57 ? -0.05f : 0.0f) + noise(rng);
  OcclusionResult occ;
  occ.surfaces.push_back(s);
  PointCloud pts;
  for (double x = 0.05; x < 4.0; x += 0.05)
    for (double y = 0.1; y < 3.0; y += 0.05) pts.add_world(x, y, 0.01);
  RoomModel room;
  room.floor_z = 0;
  OpeningsResult r = detect_openings(occ, room, OpeningOptions{}, {}, &pts);
  ASSERT_EQ(r.walls.size(), 1u);
  ASSERT_EQ(r.walls[0].openings.size(), 1u);
  const Opening& o = r.walls[0].openings[0];
  EXPECT_EQ(o.kind, "door");
  EXPECT_NEAR(o.width, 0.88, 0.05);
  EXPECT_NEAR(o.height, 2.28, 0.05);
}

TEST(Openings, ABadModelFileIsAClearError) {
  OcclusionResult occ;
  occ.surfaces.push_back(wall_with_window());
  OpeningOptions o;
  o.model = "/nonexistent/svm.yml";
  try {
    detect_openings(occ, RoomModel{}, o);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/svm.yml: cannot read the SVM model"), std::string::npos) << e.what();
  }
  o = {};
  o.max_width = 0.1;
  EXPECT_THROW(o.check(), OptionError);
  o = {};
  o.reveal = 0.05;  // deeper than recess (4.5 cm)
  try {
    o.check();
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("reveal"), std::string::npos) << e.what();
  }
}

TEST(Openings, TrainingIsReproducible) {
  rt_test::TempDir tmp;
  std::vector<std::array<float, kOpeningFeatures>> x;
  std::vector<int> y;
  std::mt19937 rng(5);
  std::normal_distribution<float> n(0, 1);
  for (int i = 0; i < 300; ++i) {
    std::array<float, kOpeningFeatures> f;
    const int label = i % 3 == 0 ? 1 : -1;
    for (auto& v : f) v = n(rng) + (label == 1 ? 1.5f : 0.0f);
    x.push_back(f), y.push_back(label);
  }
  const TrainReport a = train_opening_svm(x, y, 7, tmp.file("a.yml")), b = train_opening_svm(x, y, 7, tmp.file("b.yml"));
  auto slurp = [](const std::string& p) {
    std::ifstream f(p);
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
  };
  EXPECT_EQ(slurp(tmp.file("a.yml")), slurp(tmp.file("b.yml")));
  EXPECT_EQ(a.c, b.c);
  EXPECT_GT(a.cv_accuracy, 0.9);
  EXPECT_EQ(a.positives, 100);
  EXPECT_THROW(train_opening_svm({}, {}, 1, tmp.file("c.yml")), InputError);
}

TEST(OpeningScenes, PrecisionRecallKindAndSizeOnUnseenSeeds) {
  rt_test::TempDir tmp;
  int truth = 0, model = 0, matched = 0, kind_ok = 0, in_empty = 0;
  double ew = 0, eh = 0;
  for (auto [preset, seed] : {std::pair{"office", 203}, {"office", 204}, {"seminar", 203}, {"skewed", 202}, {"multiscan", 202}}) {
    SynthOptions so;
    so.preset = preset, so.seed = seed;
    const std::string scene = tmp.file(std::string(preset) + std::to_string(seed)), out = scene + "_out";
    run_synth(so, scene);
    JobInputs in;
    in.manifest = scene + "/scans.json";
    run_job(in, JobOptions{}, out);
    const json rep = run_eval(scene + "/truth.json", out + "/model.json");
    const json& o = rep["openings"];
    truth += o["truth"].get<int>(), model += o["model"].get<int>(), matched += o["matched"].get<int>();
    in_empty += o["in_walls_without_openings"].get<int>();
    for (auto& m : o["matches"]) {
      kind_ok += m["kind_truth"] == m["kind_model"];
      ew += m["width_error_m"].get<double>(), eh += m["height_error_m"].get<double>();
    }
    // Each office has a window with a mullion: found as one window, so nothing spurious.
    if (std::string(preset) == "office") {
      EXPECT_EQ(o["model"], o["matched"]) << preset << seed << "\n" << o.dump(1);
    }
  }
  ASSERT_GT(matched, 0);
  EXPECT_GE(double(matched) / model, 0.9) << matched << "/" << model;
  EXPECT_GE(double(matched) / truth, 0.9) << matched << "/" << truth;
  EXPECT_GE(double(kind_ok) / matched, 0.95);
  EXPECT_LE(ew / matched, 0.05);
  EXPECT_LE(eh / matched, 0.05);
  EXPECT_EQ(in_empty, 0);
}

// A merged cloud (no origins, cropped to the room, 6 cm spacing, recessed panes, leaves
// swung in): the walls, every opening of the right kind, and no cell called occluded,
// since no viewpoint is known.
TEST(OpeningScenes, MergedOfficeWithoutOrigins) {
  rt_test::TempDir tmp;
  const json rep = merged_scene_report(tmp, "office", 7);
  const std::string out = tmp.file("out");
  const json& w = rep["surfaces"]["wall"];
  EXPECT_EQ(w["matched"], w["truth"]) << rep["surfaces"].dump(1);
  EXPECT_EQ(w["spurious"], 0);
  EXPECT_LE(rep["surfaces"]["max_offset_cm"].get<double>(), 3.0);
  const json& o = rep["openings"];
  EXPECT_EQ(o["matched"], o["truth"]) << o.dump(1);
  EXPECT_EQ(o["model"], o["truth"]) << o.dump(1);
  EXPECT_EQ(o["kind_accuracy"], 1.0);
  const json model = json::parse(std::ifstream(out + "/model.json"));
  bool said = false;
  for (auto& m : model["warnings"]) said |= m.get<std::string>().find("unobserved") != std::string::npos;
  EXPECT_TRUE(said) << model["warnings"].dump();
  double unobserved = 0;
  for (auto& r : model["rooms"])
    for (auto& s : r["surfaces"]) {
      EXPECT_EQ(s["labels"]["occluded"].get<double>(), 0.0) << s["id"];
      unobserved += s["labels"]["unobserved"].get<double>();
    }
  EXPECT_GT(unobserved, 0.0);
}

namespace {
// The scene's window (or door) is found as one, its width and height within 5 cm.
void expect_found_with_its_size(const json& o, const std::string& kind = "window") {
  bool found = false;
  for (auto& m : o["matches"])
    if (m["kind_truth"] == kind) {
      found = m["kind_model"] == kind;
      EXPECT_LE(m["width_error_m"].get<double>(), 0.05) << m.dump();
      EXPECT_LE(m["height_error_m"].get<double>(), 0.05) << m.dump();
    }
  EXPECT_TRUE(found) << kind << " " << o.dump(1);
}
}  // namespace

// A merged basement (one scan, no origins, 6 cm): the open shelving along the north wall
// is no door (before: a 1.7 x 2.3 m "door" behind the shelves), and the window behind its
// pipe is found with its size. (The door of this scene, closed and behind the column, is
// still missed.)
TEST(OpeningScenes, MergedBasementShelvesAreNoOpenings) {
  rt_test::TempDir tmp;
  const json rep = merged_scene_report(tmp, "basement", 7);
  const json& o = rep["openings"];
  EXPECT_EQ(o["in_walls_without_openings"], 0) << o.dump(1);
  expect_found_with_its_size(o);
}

// A merged basement whose column stands between the scanner and the door wall (seed 2):
// the column's shadow, floor to ceiling, was a 1.1 x 2.5 m "door" (rays through 3.6 cm
// voxels slipped past the column, and nothing asked for a door's head), and the open
// shelving's top a window. Now every opening found is a true one and the window keeps its
// size; the door, half in the column's shadow, was missed until its open leaf gave its
// width and height.
TEST(OpeningScenes, MergedBasementColumnShadowIsNoDoor) {
  rt_test::TempDir tmp;
  const json rep = merged_scene_report(tmp, "basement", 2);
  const json& o = rep["openings"];
  EXPECT_EQ(o["model"], o["matched"]) << o.dump(1);
  EXPECT_EQ(o["in_walls_without_openings"], 0) << o.dump(1);
  expect_found_with_its_size(o);
  expect_found_with_its_size(o, "door");
}

// A merged basement (seed 7310) whose window's frame and reveal sit 1-4.5 cm behind the wall
// plane: those cells, read as wall, cut the window to under half its area (not matched);
// as a reveal among opening-like cells it is found, and the door stays as it was.
TEST(OpeningScenes, MergedBasementWindowFrameIsRevealNotWall) {
  rt_test::TempDir tmp;
  const json rep = merged_scene_report(tmp, "basement", 7310);
  const json& o = rep["openings"];
  EXPECT_EQ(o["matched"], o["truth"]) << o.dump(1);
  EXPECT_EQ(o["model"], o["truth"]) << o.dump(1);
  for (auto& m : o["matches"]) {
    EXPECT_EQ(m["kind_model"], m["kind_truth"]) << m.dump();
    EXPECT_GE(m["iou"].get<double>(), m["kind_truth"] == "door" ? 0.85 : 0.6) << m.dump();
  }
}

// A merged basement whose window has a fan mounted 2 cm inside it and the vertical pipe
// before it (seed 7001): the pipe's shadow and the fan leave the halves no edge where they
// meet, so the refined left half overlapped the right one by a cell and was not joined to
// it; the window was found as its right 0.47 m. It is one window with its size.
TEST(OpeningScenes, MergedBasementWindowWithFanBehindItsPipeIsOne) {
  rt_test::TempDir tmp;
  const json rep = merged_scene_report(tmp, "basement", 7001);
  const json& o = rep["openings"];
  EXPECT_EQ(o["in_walls_without_openings"], 0) << o.dump(1);
  expect_found_with_its_size(o);
}

// Seed 7104 scanned at 0.3°: the halves' snapped sides crossed by 3 cells (9 cm), and the
// window was found as its right 0.54 m. It is one window of the true width (its head
// 5-6 cm low, as the half's was).
TEST(OpeningScenes, MergedBasementWindowHalvesCrossingBy9cmAreOne) {
  rt_test::TempDir tmp;
  const json rep = merged_scene_report(tmp, "basement", 7104, 0.3);
  bool found = false;
  for (auto& m : rep["openings"]["matches"])
    if (m["kind_truth"] == "window" && m["kind_model"] == "window") found = m["width_error_m"].get<double>() <= 0.05;
  EXPECT_TRUE(found) << rep["openings"].dump(1);
}

// Seed 7114 scanned at 0.3°: the column's shadow stops under the wall's top, so shadow and
// door made one floor-reaching rectangle with a head, 1.76 m wide from the wall's end to the
// closed leaf's seen side, and the leaf gave way to it. The leaf seen up to the shadow belies
// it: the door is found, and nothing else.
TEST(OpeningScenes, MergedBasementClosedLeafReplacesTheTooWideDoorAtItsSide) {
  rt_test::TempDir tmp;
  const json rep = merged_scene_report(tmp, "basement", 7114, 0.3);
  const json& o = rep["openings"];
  EXPECT_EQ(o["model"], o["matched"]) << o.dump(1);
  bool door = false;
  for (auto& m : o["matches"]) door |= m["kind_truth"] == "door" && m["kind_model"] == "door";
  EXPECT_TRUE(door) << o.dump(1);
}

// ScanNet scene0451_01, the default command: two doors 42 cm apart on one wall (true u
// 0.89-1.64 and 2.06-3.08 m) are two doors, not one 2.1 m wide rectangle over both.
TEST(RealData, ScanNet0451DoorsApartAreTwo) {
  RT_REQUIRE_SHARED_DATA();
  rt_test::TempDir d;
  JobInputs in;
  in.files = {rt_test::shared_data() + "/scannet_scene0451_01/scene0451_01_labeled.txt"};
  const json m = run_job(in, JobOptions{}, d.path().string()).model;
  bool two = false, merged = false;
  for (auto& r : m["rooms"])
    for (auto& s : r["surfaces"]) {
      bool left = false, right = false;
      for (auto& op : s.value("openings", json::array())) {
        if (op["kind"] != "door") continue;
        const double u0 = op["rect_uv"][0], u1 = op["rect_uv"][2];
        left |= u0 <= 1.0 && u1 >= 1.5 && u1 <= 2.0;
        right |= u0 >= 1.9 && u0 <= 2.2 && u1 >= 2.9;
        merged |= u0 < 1.5 && u1 > 2.2 && u1 < 3.5;
      }
      two |= left && right;
    }
  EXPECT_TRUE(two);
  EXPECT_FALSE(merged);
}

// ScanNet scene0451_01, the default command: the door at y 2.75-3.72 m in the wall x = 0.3 m
// has a chair before its lower half and a curtain rail over its head; the point-less band
// between, with nothing in front of it, is no shadow, so the door is found. No floor-reaching
// "door" is lower than a door (the furniture before a window's lower wall).
// The model of ScanNet scene0451_01 by the default command, made once for the tests below.
static const json& scannet0451_model() {
  static const json m = [] {
    rt_test::TempDir d;
    JobInputs in;
    in.files = {rt_test::shared_data() + "/scannet_scene0451_01/scene0451_01_labeled.txt"};
    return run_job(in, JobOptions{}, d.path().string()).model;
  }();
  return m;
}

TEST(RealData, ScanNet0451DoorBehindAChairIsFound) {
  RT_REQUIRE_SHARED_DATA();
  const json& m = scannet0451_model();
  int found = 0, low = 0;
  for (auto& r : m["rooms"])
    for (auto& s : r["surfaces"])
      for (auto& op : s.value("openings", json::array())) {
        if (op["kind"] != "door") continue;
        const auto& c = op["corners"];
        const double ya = c[0][1].get<double>(), yb = c[2][1].get<double>();
        const double y0 = std::min(ya, yb), y1 = std::max(ya, yb), x = c[0][0].get<double>(), h = op["height"].get<double>();
        low += h < 1.6;
        found += x < 0.6 && y0 > 2.5 && y0 < 2.9 && y1 > 3.5 && y1 < 3.9 && h > 1.8;
      }
  EXPECT_EQ(found, 1);
  EXPECT_EQ(low, 0);
}

// ScanNet scene0451_01, the default command: the sweeps stop 0.4-0.5 m under the ceiling, so
// the tops of the walls and of the wardrobes along R1.W4 are point-less bands; a band up to a
// wall's top is no window (a window has wall above it). Before: a 0.9 x 0.6 m "window" over the
// wardrobes. The window-less walls have none, and the three doors of R1.W3 stay.
TEST(RealData, ScanNet0451NoWindowUpToTheWallTop) {
  RT_REQUIRE_SHARED_DATA();
  const json& m = scannet0451_model();
  int headless = 0, doors_w3 = 0;
  for (auto& r : m["rooms"])
    for (auto& s : r["surfaces"]) {
      if (s["kind"] != "wall") continue;
      const double top = s["grid"]["height"].get<int>() * s["grid"]["cell"].get<double>();
      for (auto& op : s.value("openings", json::array())) {
        headless += op["rect_uv"][3].get<double>() > top - 0.15;
        doors_w3 += s["id"] == "R1.W3" && op["kind"] == "door";
      }
    }
  EXPECT_EQ(headless, 0);
  EXPECT_EQ(doors_w3, 3);
}

using rt_test::box_room;

// Storey seeds 5020-5031: office scanners looking out of their windows met the wing's outer
// wall at a grazing angle, its outside face sampled only where they saw it; their rays
// slipped between those samples to the inside face behind a cabinet, which became a
// 1.0-1.7 m "door" in 11 of 12 scenes. Here: a room whose cabinet hides part of wall 3 from
// its own scanner, and a scanner 14 m off outside that sees only the 25 cm thick wall's
// outside face (its returns every 0.3°). Wall 3 has no opening; wall 1 keeps its window.
TEST(OpeningScenes, WallBehindACabinetSeenOnlyFromOutsideIsNoDoor) {
  PointCloud pts;
  const double W = 4, D = 3, H = 2.5, s = 0.01;
  auto window = [](double x, double z) { return x >= 1.4 && x <= 2.6 && z >= 1.0 && z <= 2.0; };
  auto behind_cabinet = [](double x, double z) { return x >= 1.52 && x <= 2.68 && z <= 1.88; };
  for (double x = 0; x <= W; x += s)
    for (double z = 0; z <= H; z += s) {
      if (!window(x, z)) pts.add_world(x, 0, z);
      if (!behind_cabinet(x, z)) pts.add_world(x, D, z);
    }
  for (double y = 0; y <= D; y += s)
    for (double z = 0; z <= H; z += s) pts.add_world(0, y, z), pts.add_world(W, y, z);
  for (double x = 0; x <= W; x += s)
    for (double y = 0; y <= D; y += s) pts.add_world(x, y, 0), pts.add_world(x, y, H);
  // The cabinet against wall 3: x 1.5-2.7, 45 cm deep, 1.9 m high (front, top, sides).
  for (double x = 1.5; x <= 2.7; x += s) {
    for (double z = 0; z <= 1.9; z += s) pts.add_world(x, 2.55, z);
    for (double y = 2.55; y <= D; y += s) pts.add_world(x, y, 1.9);
  }
  for (double y = 2.55; y <= D; y += s)
    for (double z = 0; z <= 1.9; z += s) pts.add_world(1.5, y, z), pts.add_world(2.7, y, z);
  const std::size_t inside_scan = pts.size();
  // The second scan: wall 3's outside face (y = 3.25) where the outside scanner's rays meet it.
  const Vec3d out{-12.0, 5.5, 1.4};
  for (double az = -90; az <= 0; az += 0.3)
    for (double el = -40; el <= 40; el += 0.3) {
      const double a = az * M_PI / 180, e = el * M_PI / 180;
      const double dx = std::cos(e) * std::cos(a), dy = std::cos(e) * std::sin(a), dz = std::sin(e);
      if (dy > -1e-6) continue;
      const double t = (D + 0.25 - out[1]) / dy, x = out[0] + t * dx, z = out[2] + t * dz;
      if (x >= -0.25 && x <= W + 0.25 && z >= 0 && z <= H) pts.add_world(x, D + 0.25, z);
    }
  pts.scan_starts = {0, inside_scan};
  const RoomModel room = box_room();
  OcclusionResult occ = label_occlusion(pts, room, {Vec3d{2.0, 1.0, 1.5}, out}, {});
  OpeningsResult r = detect_openings(occ, room, OpeningOptions{}, {}, &pts);
  for (const auto& w : r.walls) {
    if (w.surface == "R1.W3") {
      for (const auto& o : w.openings) ADD_FAILURE() << "R1.W3: a " << o.kind << " " << o.width << " x " << o.height << " m at u " << o.u0;
    } else if (w.surface == "R1.W1") {
      ASSERT_EQ(w.openings.size(), 1u);
      EXPECT_EQ(w.openings[0].kind, "window");
      EXPECT_NEAR(w.openings[0].width, 1.2, 0.05);
      EXPECT_NEAR(w.openings[0].height, 1.0, 0.05);
    } else {
      EXPECT_TRUE(w.openings.empty()) << w.surface;
    }
  }
}

namespace {
// One face of a 4 m wall (2 cm cells, 2.5 m high) along x: at y = 0 facing +y, or its other
// face 12 cm behind, facing -y, its u running the other way (as a room's walls do).
SurfaceLabels face_of_wall(const std::string& id, bool back, CellLabel fill) {
  SurfaceLabels s;
  s.id = id, s.kind = "wall";
  s.grid = back ? SurfaceGrid{{4, -0.12, 0}, {-1, 0, 0}, {0, 0, 1}, 0.02, 200, 125} : SurfaceGrid{{0, 0, 0}, {1, 0, 0}, {0, 0, 1}, 0.02, 200, 125};
  s.normal = back ? Vec3d{0, -1, 0} : Vec3d{0, 1, 0};
  s.labels = Image<std::uint8_t>(200, 125, static_cast<std::uint8_t>(fill));
  return s;
}
// A door from world x0 to x1 on a face, 2.04 m high: its opening and its cells relabeled.
Opening door_on(SurfaceLabels& s, double x0, double x1) {
  const bool back = s.grid.u[0] < 0;
  Opening o;
  o.kind = "door", o.u0 = back ? 4 - x1 : x0, o.u1 = back ? 4 - x0 : x1, o.v0 = 0, o.v1 = 2.04;
  o.width = x1 - x0, o.height = 2.04;
  const double y = back ? -0.12 : 0;
  o.corners = {{x0, y, 0}, {x0, y, 2.04}, {x1, y, 2.04}, {x1, y, 0}};
  for (int r = 0; r < 102; ++r)
    for (int x = static_cast<int>(std::lround(o.u0 / 0.02)); x < static_cast<int>(std::lround(o.u1 / 0.02)); ++x)
      s.labels.at(x, 124 - r) = static_cast<std::uint8_t>(CellLabel::opening);
  return o;
}
}  // namespace

// A door seen from both faces of its wall is one hole. On the leaf's side, the part of an
// opening beside the door (the open leaf's shadow at its hinge) lies where the other face is
// seen as wall: a 0.4 m piece there (storey 5440) goes, a 1.44 m door holding that shadow
// (storey 5500) is trimmed to the hole. A door the other face saw only in part (its hole
// hidden there, not wall) stays whole, and so does one where the other face has no hole at
// all (a closed leaf flush with that face).
TEST(Openings, WhereTheWallsOtherFaceIsWallBesideItsHoleAnOpeningIsTrimmedToTheHole) {
  OcclusionResult occ;
  occ.surfaces = {face_of_wall("R1.W1", false, CellLabel::occluded), face_of_wall("R2.W3", true, CellLabel::occupied)};
  OpeningsResult ops;
  ops.walls.resize(2);
  ops.walls[0].surface = "R1.W1", ops.walls[1].surface = "R2.W3";
  ops.walls[1].openings = {door_on(occ.surfaces[1], 1.0, 1.9)};
  ops.walls[0].openings = {door_on(occ.surfaces[0], 0.62, 1.02), door_on(occ.surfaces[0], 1.1, 1.9), door_on(occ.surfaces[0], 3.0, 3.8),
                           door_on(occ.surfaces[0], 0.4, 1.84)};
  const std::vector<std::pair<std::string, std::string>> opp = {{"R1.W1", "R2.W3"}, {"R2.W3", "R1.W1"}};
  auto t = through_wall(ops, occ, opp);
  ASSERT_EQ(t.size(), 2u);
  ASSERT_EQ(t[0].size(), 2u);
  EXPECT_EQ(t[0][0].opening, 0u);  // the piece beside the door: 2 cm of it left
  EXPECT_NEAR(t[0][0].u1 - t[0][0].u0, 0.02, 1e-6);
  EXPECT_EQ(t[0][1].opening, 3u);  // the door with the shadow: the hole's 1.0-1.84
  EXPECT_NEAR(t[0][1].u0, 1.0, 1e-6);
  EXPECT_NEAR(t[0][1].u1, 1.84, 1e-6);
  EXPECT_TRUE(t[1].empty());                       // the other face's door lies in R1's holes
  EXPECT_TRUE(through_wall(ops, occ, {}).at(0).empty());  // faces not known to be one wall

  // The other face saw 0.4 m of a 1 m door, its hole hidden (occluded, not wall) beside:
  // the whole door on this face stays.
  occ.surfaces[1] = face_of_wall("R2.W3", true, CellLabel::occupied);
  for (int r = 0; r < 102; ++r)
    for (int x = 105; x < 155; ++x) occ.surfaces[1].labels.at(x, 124 - r) = static_cast<std::uint8_t>(CellLabel::occluded);
  ops.walls[1].openings = {door_on(occ.surfaces[1], 1.5, 1.9)};
  ops.walls[0].openings = {door_on(occ.surfaces[0], 0.9, 1.9)};
  EXPECT_TRUE(through_wall(ops, occ, opp)[0].empty());
}
