// Occlusion labeling: hand-built box rooms for the rules, generated scenes scored by eval
// against the generator's exact visibility.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "pipeline/core/error.hpp"
#include "pipeline/eval/eval.hpp"
#include "pipeline/job/job.hpp"
#include "pipeline/occlusion/occlusion.hpp"
#include "pipeline/synth/synth.hpp"
#include "tests/pipeline/box_room.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;
using nlohmann::json;

namespace {

using rt_test::box_room;

// Points every 1 cm on the box's surfaces, except inside `hole` on wall 1 (y = 0:
// x in [x0, x1], z in [z0, z1]) and `shadow` on wall 3 (y = 3), plus a block's faces.
struct Block {
  double x0, y0, z0, x1, y1, z1;
};
PointCloud box_points(std::array<double, 4> hole, const std::vector<Block>& blocks = {}, std::array<double, 4> shadow = {9, 9, 9, 9}) {
  PointCloud c;
  const double W = 4, D = 3, H = 2.5, s = 0.01;
  auto in = [](const std::array<double, 4>& r, double x, double z) { return x >= r[0] && x <= r[1] && z >= r[2] && z <= r[3]; };
  for (double x = 0; x <= W; x += s)
    for (double z = 0; z <= H; z += s) {
      if (!in(hole, x, z)) c.add_world(x, 0, z);
      if (!in(shadow, x, z)) c.add_world(x, D, z);
    }
  for (double y = 0; y <= D; y += s)
    for (double z = 0; z <= H; z += s) c.add_world(0, y, z), c.add_world(W, y, z);
  for (double x = 0; x <= W; x += s)
    for (double y = 0; y <= D; y += s) c.add_world(x, y, 0), c.add_world(x, y, H);
  for (const auto& b : blocks) {
    for (double x = b.x0; x <= b.x1; x += s)
      for (double y = b.y0; y <= b.y1; y += s) c.add_world(x, y, b.z1);
    for (double x = b.x0; x <= b.x1; x += s)
      for (double z = b.z0; z <= b.z1; z += s) c.add_world(x, b.y0, z), c.add_world(x, b.y1, z);
    for (double y = b.y0; y <= b.y1; y += s)
      for (double z = b.z0; z <= b.z1; z += s) c.add_world(b.x0, y, z), c.add_world(b.x1, y, z);
  }
  return c;
}

CellLabel label_at(const SurfaceLabels& s, const Vec3d& p) {
  const auto& g = s.grid;
  double q[3] = {p[0] - g.origin[0], p[1] - g.origin[1], p[2] - g.origin[2]};
  const int i = static_cast<int>(std::floor((q[0] * g.u[0] + q[1] * g.u[1] + q[2] * g.u[2]) / g.cell));
  const int j = static_cast<int>(std::floor((q[0] * g.v[0] + q[1] * g.v[1] + q[2] * g.v[2]) / g.cell));
  EXPECT_TRUE(i >= 0 && j >= 0 && i < g.width && j < g.height) << s.id;
  return static_cast<CellLabel>(s.labels.at(i, g.height - 1 - j));
}

const SurfaceLabels& surface(const OcclusionResult& r, const std::string& id) {
  for (auto& s : r.surfaces)
    if (s.id == id) return s;
  throw std::runtime_error("no surface " + id);
}

}  // namespace

TEST(Occlusion, HoleIsEmptyBlockShadowIsOccludedRestOccupied) {
  // A window-like hole in wall 1 and a cabinet in front of wall 3 (y = 3).
  // The scanner at (2, 1, 1.5) cannot see wall 3 behind the cabinet, so it has no points there.
  PointCloud pts = box_points({1.0, 2.0, 1.0, 2.0}, {{1.5, 2.2, 0.0, 2.5, 2.6, 1.2}}, {1.3, 2.7, 0.0, 1.0});
  OcclusionResult r = label_occlusion(pts, box_room(), {Vec3d{2, 1.0, 1.5}}, {});
  const auto& w1 = surface(r, "R1.W1");
  EXPECT_EQ(label_at(w1, {1.5, 0, 1.5}), CellLabel::empty);      // the hole, nothing in front
  EXPECT_EQ(label_at(w1, {3.0, 0, 1.5}), CellLabel::occupied);   // plain wall
  const auto& w3 = surface(r, "R1.W3");
  EXPECT_EQ(label_at(w3, {2.0, 3, 0.5}), CellLabel::occluded);   // behind the cabinet
  EXPECT_EQ(label_at(w3, {0.5, 3, 0.5}), CellLabel::occupied);
  // Fractions: the hole is 1 m² of a 10 m² wall.
  EXPECT_NEAR(w1.empty, 0.1, 0.01);
  EXPECT_NEAR(w1.occupied, 0.9, 0.01);
  EXPECT_GT(w3.occluded, 0.03);
  // The depth image keeps the signed distance of the nearest point.
  EXPECT_NEAR(w1.depth.at(150, w1.grid.height - 1 - 25), 0.0, 1e-4);
  EXPECT_TRUE(std::isnan(w1.depth.at(75, w1.grid.height - 1 - 75)));
  EXPECT_GT(r.summary.rays, 0u);
  EXPECT_GT(r.summary.voxel_steps, r.summary.rays);
  EXPECT_TRUE(r.summary.warnings.empty());
}

// Coarse far sampling: wall 1 seen only in vertical scan lines 2 cm wide every 14 cm (gaps
// of 12 cm, longer than gap_fill), with a 1 m hole. The regular gaps are surface, the hole
// is not; with gap_fill_max 0 the gaps stay empty.
TEST(Occlusion, RegularSamplingGapsLongerThanGapFillAreSurfaceButAHoleStays) {
  PointCloud pts = box_points({-1, 5, -1, 5});  // wall 1 left out here, sampled below
  for (double x = 0; x <= 4.0; x += 0.14)
    for (double dx = 0; dx < 0.02; dx += 0.005)
      for (double z = 0; z <= 2.5; z += 0.01)
        if (!(x + dx >= 1.0 && x + dx <= 2.0 && z >= 1.0 && z <= 2.0)) pts.add_world(x + dx, 0, z);
  OcclusionResult r = label_occlusion(pts, box_room(), {Vec3d{2, 1.5, 1.5}}, {});
  const auto& w1 = surface(r, "R1.W1");
  EXPECT_EQ(label_at(w1, {3.02, 0, 1.5}), CellLabel::occupied);  // between two scan lines
  EXPECT_EQ(label_at(w1, {0.50, 0, 0.5}), CellLabel::occupied);
  EXPECT_EQ(label_at(w1, {1.5, 0, 1.5}), CellLabel::empty);     // the hole
  EXPECT_EQ(label_at(w1, {1.1, 0, 1.9}), CellLabel::empty);
  EXPECT_GE(w1.empty, 0.1);   // the hole's edge is known to a gap: 1 m² of 10, widened by at most
  EXPECT_LE(w1.empty, 0.125);  // one 12 cm gap on each side
  OcclusionOptions off;
  off.gap_fill_max = 0;
  r = label_occlusion(pts, box_room(), {Vec3d{2, 1.5, 1.5}}, off);
  EXPECT_EQ(label_at(surface(r, "R1.W1"), {3.02, 0, 1.5}), CellLabel::empty);
  // Points on a lattice every 6 cm both ways: a cell off every sampled row and column is
  // surface too (it took a second round of the fill).
  PointCloud lat = box_points({-1, 5, -1, 5});
  for (double x = 0.005; x <= 4.0; x += 0.06)
    for (double z = 0.005; z <= 2.5; z += 0.06)
      if (!(x >= 1.0 && x <= 2.0 && z >= 1.0 && z <= 2.0)) lat.add_world(x, 0, z);
  r = label_occlusion(lat, box_room(), {Vec3d{2, 1.5, 1.5}}, {});
  const auto& wl = surface(r, "R1.W1");
  EXPECT_EQ(label_at(wl, {3.005 + 0.03, 0, 0.605 + 0.03}), CellLabel::occupied);
  EXPECT_EQ(label_at(wl, {1.5, 0, 1.5}), CellLabel::empty);
  EXPECT_GT(wl.occupied, 0.84) << "empty " << wl.empty;
}

TEST(Occlusion, SecondScannerTurnsOccludedIntoOccupiedOrEmpty) {
  PointCloud pts = box_points({1.0, 2.0, 1.0, 2.0}, {{1.0, 1.1, 0.0, 3.0, 1.3, 2.2}});  // a screen across the room
  const RoomModel room = box_room();
  OcclusionResult one = label_occlusion(pts, room, {Vec3d{2, 2.5, 1.5}}, {});
  OcclusionResult two = label_occlusion(pts, room, {Vec3d{2, 2.5, 1.5}, Vec3d{2, 0.6, 1.5}}, {});
  // From y = 2.5 the screen hides the hole; the scanner at y = 0.6 sees through it.
  EXPECT_EQ(label_at(surface(one, "R1.W1"), {1.5, 0, 1.5}), CellLabel::occluded);
  EXPECT_EQ(label_at(surface(two, "R1.W1"), {1.5, 0, 1.5}), CellLabel::empty);
  EXPECT_LT(surface(two, "R1.W1").occluded, surface(one, "R1.W1").occluded);
}

// A scanner in the next room sees this room's walls only through its wall: a wall sampled in
// scan lines 4 cm apart is a sieve of 2 cm voxels a straight ray slips through, so without
// care the stretch of wall 3 hidden behind a column became "empty" (seen) from next door.
TEST(Occlusion, ScannerNextDoorSeesThroughADoorwayNotThroughTheSampledWall) {
  auto scene = [](bool doorway) {
    PointCloud pts = box_points({-1, 5, -1, 5}, {{1.8, 2.3, 0.0, 2.2, 2.5, 2.5}}, {0.2, 0.7, 0.0, 2.5});
    for (double x = 0; x <= 4.0; x += 0.04)
      for (double z = 0; z <= 2.5; z += 0.01)
        if (!(doorway && x >= 0.2 && x <= 0.7 && z >= 0.5 && z <= 2.0)) pts.add_world(x, 0, z);
    return pts;
  };
  const std::vector<std::optional<Vec3d>> origins = {Vec3d{3.5, 2.0, 1.5}, Vec3d{0.45, -1.0, 1.2}};
  OcclusionResult r = label_occlusion(scene(false), box_room(), origins, {});
  const auto& w3 = surface(r, "R1.W3");
  for (double x = 0.30; x <= 0.60; x += 0.01) EXPECT_EQ(label_at(w3, {x, 3, 1.2}), CellLabel::occluded) << "x " << x;
  EXPECT_EQ(label_at(surface(r, "R1.W1"), {2.0, 0, 1.2}), CellLabel::occupied);  // the scan lines' gaps are wall
  r = label_occlusion(scene(true), box_room(), origins, {});
  EXPECT_EQ(label_at(surface(r, "R1.W3"), {0.45, 3, 1.2}), CellLabel::empty);  // seen through the doorway
}

TEST(Occlusion, RoomsLabelledInOnePassAsOneAtATime) {
  // Two box rooms side by side, each with its own scanner and clutter: one pass over both
  // rooms' points gives each room what labelling it alone gives (its own occupancy grid).
  PointCloud a = box_points({1.0, 2.0, 1.0, 2.0}, {{1.0, 1.1, 0.0, 3.0, 1.3, 2.2}});
  PointCloud b = box_points({0.5, 1.5, 0.0, 2.0}, {{2.5, 0.8, 0.0, 3.2, 1.4, 1.0}});
  PointCloud all = a;
  for (std::size_t i = 0; i < b.size(); ++i) {
    const Vec3d w = b.world(i);
    all.add_world(w[0] + 4.2, w[1], w[2]);
  }
  all.scan_starts = {0, a.size()};
  RoomModel r1 = box_room(), r2 = box_room();
  for (auto& s : r2.surfaces) {
    s.id[1] = '2';
    for (auto& c : s.corners) c[0] += 4.2;
    s.d -= s.normal[0] * 4.2;
  }
  for (auto& p : r2.polygon) p[0] += 4.2;
  const std::vector<std::optional<Vec3d>> origins = {Vec3d{2, 2.5, 1.5}, Vec3d{6.2, 0.6, 1.5}};
  const std::vector<OcclusionResult> both = label_occlusion(CloudPoints(all), {r1, r2}, origins, {});
  ASSERT_EQ(both.size(), 2u);
  for (int k = 0; k < 2; ++k) {
    const OcclusionResult alone = label_occlusion(all, k == 0 ? r1 : r2, origins, {});
    ASSERT_EQ(alone.surfaces.size(), both[k].surfaces.size());
    for (std::size_t s = 0; s < alone.surfaces.size(); ++s) {
      EXPECT_EQ(alone.surfaces[s].labels.data, both[k].surfaces[s].labels.data) << alone.surfaces[s].id;
      EXPECT_EQ(0, std::memcmp(alone.surfaces[s].depth.data.data(), both[k].surfaces[s].depth.data.data(), alone.surfaces[s].depth.data.size() * 4))
          << alone.surfaces[s].id;
    }
  }
  EXPECT_EQ(label_at(surface(both[0], "R1.W1"), {1.5, 0, 1.5}), CellLabel::occluded);  // behind the screen
  EXPECT_EQ(label_at(surface(both[1], "R2.W1"), {5.2, 0, 1.0}), CellLabel::empty);     // the second room's hole
  // Scanners known (one is enough): one grid for both rooms. Without any origin
  // (voxels as coarse as the spacing) each room keeps the grid anchored at its own box.
  EXPECT_EQ(both[0].summary.grids, 1);
  const std::vector<OcclusionResult> one = label_occlusion(CloudPoints(all), {r1, r2}, {Vec3d{2, 2.5, 1.5}, std::nullopt}, {});
  EXPECT_EQ(one[0].summary.grids, 1);
  const std::vector<OcclusionResult> none = label_occlusion(CloudPoints(all), {r1, r2}, {std::nullopt, std::nullopt}, {});
  EXPECT_EQ(none[0].summary.grids, 2);
}

TEST(Occlusion, CellsOutsideTheFieldOfViewAreNotEmpty) {
  // Only the hole region of the floor under the scanner... here: a hole straight below it.
  PointCloud pts = box_points({1.0, 2.0, 1.0, 2.0});
  OcclusionOptions o;
  o.fov_min_deg = -10;  // a scanner that never looks far down
  OcclusionResult r = label_occlusion(pts, box_room(), {Vec3d{2, 1.5, 1.5}}, o);
  // The hole in wall 1 lies between -10 and +30 degrees: empty. Everything has points
  // elsewhere, so nothing else may be empty.
  EXPECT_EQ(label_at(surface(r, "R1.W1"), {1.5, 0, 1.5}), CellLabel::empty);
  o.fov_min_deg = 40;  // now the hole is below the field of view: never observed, so occluded
  o.fov_max_deg = 80;
  r = label_occlusion(pts, box_room(), {Vec3d{2, 1.5, 1.5}}, o);
  EXPECT_EQ(label_at(surface(r, "R1.W1"), {1.5, 0, 1.5}), CellLabel::occluded);
}

TEST(Occlusion, MissingOrBadOriginsStillLabelWithAWarning) {
  PointCloud pts = box_points({1.0, 2.0, 1.0, 2.0});
  const RoomModel room = box_room();
  OcclusionResult r = label_occlusion(pts, room, {std::nullopt}, {});
  ASSERT_EQ(r.summary.warnings.size(), 1u);
  EXPECT_NE(r.summary.warnings[0].find("virtual viewpoint ("), std::string::npos) << r.summary.warnings[0];
  EXPECT_NE(r.summary.warnings[0].find("unobserved"), std::string::npos) << r.summary.warnings[0];
  const Vec3d est = estimate_origin(room, 1.5);
  EXPECT_NEAR(est[0], 2.0, 0.05);
  EXPECT_NEAR(est[1], 1.5, 0.05);
  EXPECT_NEAR(est[2], 1.5, 1e-9);
  EXPECT_TRUE(r.summary.origin_estimated);
  // Nobody knows where the sensor looked: the hole with nothing behind it is not known to be
  // empty (it could be a stretch nobody scanned), nor occluded (no viewpoint says so)...
  EXPECT_EQ(label_at(surface(r, "R1.W1"), {1.5, 0, 1.5}), CellLabel::unobserved);
  for (auto& s : r.surfaces) EXPECT_EQ(s.occluded, 0.0) << s.id;
  EXPECT_EQ(label_at(surface(r, "R1.W1"), {0.5, 0, 1.5}), CellLabel::occupied);
  // ...a door leaf 30 cm behind the hole, sampled every 3 cm as RGB-D is, shows it open.
  for (double x = 1.0; x <= 2.0; x += 0.03)
    for (double z = 1.0; z <= 2.0; z += 0.03) pts.add_world(x, -0.3, z);
  r = label_occlusion(pts, room, {std::nullopt}, {});
  EXPECT_EQ(label_at(surface(r, "R1.W1"), {1.5, 0, 1.5}), CellLabel::empty);
  EXPECT_EQ(label_at(surface(r, "R1.W1"), {1.3, 0, 1.3}), CellLabel::empty);
  // Behind the hole but beyond see_through: not seen through.
  OcclusionOptions near;
  near.see_through = 0.2;
  r = label_occlusion(pts, room, {std::nullopt}, near);
  EXPECT_EQ(label_at(surface(r, "R1.W1"), {1.5, 0, 1.5}), CellLabel::unobserved);

  r = label_occlusion(pts, room, {Vec3d{6, 1.5, 1.5}}, {});
  ASSERT_EQ(r.summary.warnings.size(), 1u);
  EXPECT_NE(r.summary.warnings[0].find("outside the room outline"), std::string::npos);
  EXPECT_EQ(r.surfaces.size(), 6u);

  r = label_occlusion(pts, room, {Vec3d{2, 0.03, 1.5}}, {});
  ASSERT_EQ(r.summary.warnings.size(), 1u);
  EXPECT_NE(r.summary.warnings[0].find("lies on a wall"), std::string::npos);
}

TEST(Occlusion, OversizedSurfaceIsRefusedNamingTheOption) {
  PointCloud pts = box_points({1.0, 2.0, 1.0, 2.0});
  OcclusionOptions o;
  o.max_cells = 10000;
  try {
    label_occlusion(pts, box_room(), {Vec3d{2, 1.5, 1.5}}, o);
    FAIL() << "expected OptionError";
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("surface R1.W1 needs 200 x 125 cells"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("occlusion.max_cells"), std::string::npos) << e.what();
  }
  o = {};
  o.cell = -1;
  EXPECT_THROW(o.check(), OptionError);
}

// Generated scenes, end to end (reconstruct, then eval against the exact visibility).
namespace {
json labels_report(const std::string& preset, std::uint64_t seed, const rt_test::TempDir& tmp, json* model = nullptr) {
  SynthOptions so;
  so.preset = preset, so.seed = seed;
  const std::string scene = tmp.file(preset), out = tmp.file(preset + "_out");
  run_synth(so, scene);
  JobInputs in;
  in.manifest = scene + "/scans.json";
  JobResult r = run_job(in, JobOptions{}, out);
  EXPECT_FALSE(std::filesystem::exists(out + "/points.spill.tmp"));  // the job's replayed points go with it
  if (model) *model = r.model;
  return run_eval(scene + "/truth.json", out + "/model.json");
}
}  // namespace

TEST(OcclusionScenes, OfficeAndSeminarLabelsMatchTheTruth) {
  rt_test::TempDir tmp;
  for (auto [preset, seed] : {std::pair{"office", 203}, {"office", 204}, {"seminar", 203}}) {
    json rep = labels_report(preset, seed, tmp);
    ASSERT_TRUE(rep.contains("labels")) << preset;
    EXPECT_EQ(rep["labels"]["surfaces"], 6) << preset;
    for (const char* cls : {"occupied", "occluded", "empty"})
      EXPECT_GE(rep["labels"]["accuracy"][cls].get<double>(), 0.95) << preset << " " << seed << " " << cls << "\n" << rep["labels"].dump(1);
  }
}

TEST(OcclusionScenes, BasementLabelsAndFourScansUncoverTheWorstWall) {
  rt_test::TempDir tmp;
  json m1, m4;
  json r1 = labels_report("basement", 202, tmp, &m1), r4 = labels_report("multiscan", 202, tmp, &m4);
  for (auto* rep : {&r1, &r4}) {
    // The final labels (opening cells count as empty): every class at 95 %.
    for (const char* cls : {"occupied", "occluded", "empty"})
      EXPECT_GE((*rep)["labels"]["accuracy"][cls].get<double>(), 0.95) << cls << "\n" << (*rep)["labels"].dump(1);
  }
  // The basement's worst wall (most occluded from one scanner) with four scanners.
  std::string worst;
  double occ1 = -1;
  for (auto& s : m1["rooms"][0]["surfaces"])
    if (s["kind"] == "wall" && s["labels"]["occluded"].get<double>() > occ1) occ1 = s["labels"]["occluded"], worst = s["id"];
  double occ4 = -1;
  for (auto& s : m4["rooms"][0]["surfaces"])
    if (s["id"] == worst) occ4 = s["labels"]["occluded"];
  EXPECT_GT(occ1, 0.3) << worst;
  EXPECT_GE(occ4, 0.0) << worst;
  EXPECT_LT(occ4, 0.6 * occ1) << worst << ": " << occ1 << " -> " << occ4;
}

TEST(OcclusionScenes, WindowWithNothingInFrontIsEmpty) {
  rt_test::TempDir tmp;
  json model;
  labels_report("office", 203, tmp, &model);
  std::ifstream tf(tmp.file("office/truth.json"));
  const json truth = json::parse(tf);
  auto read_labels = [](const std::string& png, const json& g) {
    SurfaceLabels sl;
    sl.grid = {g["origin"], g["u"], g["v"], g["cell"], g["width"], g["height"]};
    int w, h;
    auto rgb = read_png_rgb(png, w, h);
    sl.labels = Image<std::uint8_t>(w, h);
    for (std::size_t i = 0; i < sl.labels.data.size(); ++i)
      sl.labels.data[i] = static_cast<std::uint8_t>(label_of_colour(rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]));
    return sl;
  };
  int checked = 0;
  for (auto& w : truth["rooms"][0]["walls"])
    for (auto& o : w["openings"]) {
      if (o["kind"] != "window" || o.value("fan", false) || o.value("mullion", false)) continue;
      auto c0 = o["corners"][0], c2 = o["corners"][2];
      const Vec3d p{(c0[0].get<double>() + c2[0].get<double>()) / 2, (c0[1].get<double>() + c2[1].get<double>()) / 2,
                    (c0[2].get<double>() + c2[2].get<double>()) / 2};
      // Only windows whose centre the generator saw through (nothing standing in front).
      for (auto& ts : truth["surfaces"]) {
        if (ts["id"] != w["id"]) continue;
        SurfaceLabels tv;
        tv.grid = {ts["grid"]["origin"], ts["grid"]["u"], ts["grid"]["v"], ts["grid"]["cell"], ts["grid"]["width"], ts["grid"]["height"]};
        tv.labels = read_png_u8(tmp.file("office/") + ts["visibility"].get<std::string>());
        if (label_at(tv, p) != CellLabel::empty) continue;
        for (auto& s : model["rooms"][0]["surfaces"]) {
          if (s["kind"] != "wall") continue;
          const Vec3d n = s["plane"]["normal"];
          if (std::fabs(n[0] * p[0] + n[1] * p[1] + n[2] * p[2] + s["plane"]["d"].get<double>()) > 0.05) continue;
          SurfaceLabels sl = read_labels(tmp.file("office_out/") + s["labels_image"].get<std::string>(), s["grid"]);
          // Empty, and opening detection then explains it as an opening.
          EXPECT_EQ(label_at(sl, p), CellLabel::opening) << o.dump();
          ++checked;
        }
      }
    }
  EXPECT_GE(checked, 1);
}

// The range images' fast bins are the exact rule's, bin for bin: random directions over the
// sphere and directions a hair either side of every bin edge (where the fast path must
// hand over to the exact one).
TEST(Occlusion, FastDirectionBinsAreTheExactOnes) {
  const double bin = 0.25 * M_PI / 180, el0 = -40 * M_PI / 180;
  const DirectionBins b{el0, bin, static_cast<int>(std::ceil(2 * M_PI / bin)), static_cast<int>(std::ceil(100 * M_PI / 180 / bin)) + 1};
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1, 1), range(0.05, 60);
  std::size_t same = 0, n = 0;
  double worst = 0;
  auto check = [&](double x, double y, double z) {
    const double r = std::sqrt(x * x + y * y + z * z);
    int i1 = -7, j1 = -7, i2 = -7, j2 = -7;
    const bool a = b.exact(x, y, z, r, i1, j1), f = b.fast(x, y, z, r, i2, j2);
    ++n;
    same += a == f && (!a || (i1 == i2 && j1 == j2));
    // (the angle apart, modulo a turn: atan2(-0.0, -3) is -pi, the polynomial gives +pi)
    worst = std::max(worst, std::fabs(std::remainder(DirectionBins::fast_atan2(y, x) - std::atan2(y, x), 2 * M_PI)));
  };
  for (int k = 0; k < 2000000; ++k) {
    const double x = u(rng), y = u(rng), z = u(rng), s = range(rng) / std::sqrt(x * x + y * y + z * z);
    check(s * x, s * y, s * z);
  }
  for (int j = -2; j <= b.H + 2; ++j)
    for (int i = 0; i <= b.W; i += 7)
      for (double e : {-1e-9, -1e-13, 0.0, 1e-13, 1e-9})
        for (double a : {-1e-9, 0.0, 1e-9}) {
          const double el = el0 + j * bin + e, az = -M_PI + i * bin + a, r = range(rng);
          check(r * std::cos(el) * std::cos(az), r * std::cos(el) * std::sin(az), r * std::sin(el));
        }
  check(0, 0, 1), check(0, 0, -2), check(0, 0, 0), check(1e-7, 0, 0), check(-3, 0, 0), check(-3, -0.0, 0), check(0, -2, 0);
  EXPECT_EQ(same, n);
  EXPECT_LT(worst, 1.2e-5);
}
