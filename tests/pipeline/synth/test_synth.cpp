#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <tuple>

#include "pipeline/core/json_schema.hpp"
#include "pipeline/imageio/png.hpp"
#include "pipeline/io/manifest.hpp"
#include "pipeline/synth/synth.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;
using nlohmann::json;

namespace {
std::string slurp(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}
json truth_of(const std::string& dir) { return json::parse(slurp(dir + "/truth.json")); }
SynthOptions coarse(const std::string& preset, std::uint64_t seed = 3) {
  SynthOptions o;
  o.preset = preset;
  o.seed = seed;
  o.step_deg = 0.5;
  o.cell = 0.05;
  return o;
}
}  // namespace

TEST(Synth, SameSeedGivesByteIdenticalFiles) {
  rt_test::TempDir a, b, c;
  run_synth(coarse("office"), a.path().string());
  run_synth(coarse("office"), b.path().string());
  run_synth(coarse("office", 4), c.path().string());
  auto h = [](const std::string& s) { return std::hash<std::string>{}(s); };
  for (const char* f : {"scan_000.ply", "truth.json", "scans.json", "truth/R1.W1.png"}) {
    EXPECT_GT(slurp(a.file(f)).size(), 100u) << f;
    EXPECT_TRUE(slurp(a.file(f)) == slurp(b.file(f))) << f << " differs between two runs";
  }
  EXPECT_NE(h(slurp(a.file("scan_000.ply"))), h(slurp(c.file("scan_000.ply"))));
}

TEST(Synth, TruthAndManifestAreValid) {
  rt_test::TempDir d;
  run_synth(coarse("multiscan"), d.path().string());
  json t = truth_of(d.path().string());
  EXPECT_EQ(validate_json(builtin_schema("truth"), t), "");
  ASSERT_EQ(t["scans"].size(), 4u);
  io::Manifest m = io::load_manifest(d.file("scans.json"));
  auto scans = io::read_inputs({}, &m);
  ASSERT_EQ(scans.size(), 4u);
  for (std::size_t k = 0; k < 4; ++k) {
    ASSERT_TRUE(scans[k].cloud.origin.has_value());
    EXPECT_NEAR((*scans[k].cloud.origin)[2], t["scans"][k]["origin"][2].get<double>(), 1e-9);
    EXPECT_NE(scans[k].cloud.find("label"), nullptr);
    EXPECT_NE(scans[k].cloud.find("instance"), nullptr);
    EXPECT_EQ(scans[k].cloud.size(), t["scans"][k]["points"].get<std::size_t>());
  }
}

// A mapping system's merged cloud: one file without an origin, nothing beyond the rooms'
// margin, one point per spacing cube, and window glass returned by a pane recessed 5-20 cm.
TEST(Synth, MergedCloudIsCroppedResampledWithRecessedPanes) {
  rt_test::TempDir d;
  SynthOptions o = coarse("office", 5);
  o.merged = true, o.spacing = 0.06;
  run_synth(o, d.path().string());
  const json t = truth_of(d.path().string());
  EXPECT_EQ(validate_json(builtin_schema("truth"), t), "");
  EXPECT_FALSE(std::filesystem::exists(d.file("scan_000.ply")));
  io::Manifest m = io::load_manifest(d.file("scans.json"));
  auto scans = io::read_inputs({}, &m);
  ASSERT_EQ(scans.size(), 1u);
  const PointCloud& c = scans[0].cloud;
  EXPECT_FALSE(c.origin.has_value());
  EXPECT_EQ(c.size(), t["merged"]["points"].get<std::size_t>());
  const json& room = t["rooms"][0];
  double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  for (auto& p : room["polygon"]) x0 = std::min(x0, p[0].get<double>()), x1 = std::max(x1, p[0].get<double>()), y0 = std::min(y0, p[1].get<double>()), y1 = std::max(y1, p[1].get<double>());
  // Spacing: no two points share a 6 cm cube; crop: nothing beyond the 0.25 m margin.
  std::set<std::tuple<long, long, long>> cubes;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const Vec3d p = c.world(i);
    EXPECT_TRUE(p[0] > x0 - 0.26 && p[0] < x1 + 0.26 && p[1] > y0 - 0.26 && p[1] < y1 + 0.26) << p[0] << " " << p[1];
    EXPECT_TRUE(cubes.insert({std::lround(std::floor(p[0] / 0.06)), std::lround(std::floor(p[1] / 0.06)), std::lround(std::floor(p[2] / 0.06))}).second);
  }
  EXPECT_GT(c.size(), 15000u);  // walls, floor and ceiling of a 4 x 5 m room at 6 cm
  // Each window's pane: points inside its rectangle, at the truth's depth behind the wall.
  int windows = 0;
  for (auto& w : room["walls"]) {
    const auto n = w["plane"]["normal"];
    const double d = w["plane"]["d"];
    for (auto& op : w["openings"]) {
      if (op["kind"] != "window") continue;
      ++windows;
      const double pane = op["pane_depth"];
      EXPECT_GE(pane, 0.05);
      EXPECT_LE(pane, 0.20);
      const auto& a = op["corners"][0], &b = op["corners"][2];
      int on_pane = 0;
      for (std::size_t i = 0; i < c.size(); ++i) {
        const Vec3d p = c.world(i);
        const double e = n[0].get<double>() * p[0] + n[1].get<double>() * p[1] + d;  // + into the room
        const double u = (p[0] - a[0].get<double>()) * n[1].get<double>() - (p[1] - a[1].get<double>()) * n[0].get<double>();  // along the wall
        const double len = std::hypot(b[0].get<double>() - a[0].get<double>(), b[1].get<double>() - a[1].get<double>());
        if (u > 0.1 && u < len - 0.1 && p[2] > a[2].get<double>() + 0.1 && p[2] < b[2].get<double>() - 0.1 && std::fabs(e + pane) < 0.015) ++on_pane;
      }
      EXPECT_GT(on_pane, 20) << op["id"];
    }
  }
  EXPECT_GE(windows, 1);
}

// What a real terrestrial scanner does: nothing under the blind disc, things outside seen
// through windows, nothing behind opaque clutter.
TEST(Synth, ScannerSeesLikeATerrestrialScanner) {
  rt_test::TempDir d;
  SynthOptions o = coarse("office");
  run_synth(o, d.path().string());
  json t = truth_of(d.path().string());
  io::Scan s = io::read_scan(d.file("scan_000.ply"));
  const Vec3d org = *io::read_inputs({}, std::make_unique<io::Manifest>(io::load_manifest(d.file("scans.json"))).get())[0].cloud.origin;
  const Attribute* lab = s.cloud.find("label");
  std::size_t outside = 0, below_fov = 0;
  // Outside points lie beyond the window wall (y < 0 for wall R1.W1, which holds both windows).
  for (std::size_t i = 0; i < s.cloud.size(); ++i) {
    Vec3d p = s.cloud.world(i);
    double dx = p[0] - org[0], dy = p[1] - org[1], dz = p[2] - org[2];
    double el = std::atan2(dz, std::hypot(dx, dy)) * 180 / M_PI;
    if (el < o.fov_min_deg - 0.2) ++below_fov;
    if (lab->data[i] == 6 && p[1] < -0.3) ++outside;
  }
  EXPECT_EQ(below_fov, 0u);
  EXPECT_GT(outside, 100u) << "nothing seen through the windows";
  EXPECT_EQ(t["rooms"][0]["walls"][0]["openings"].size(), 2u);

  // Every measured wall point lies on a cell the truth calls occupied from this scan.
  const json& walls = t["rooms"][0]["walls"];
  std::size_t on_wall = 0, on_occupied = 0;
  for (std::size_t w = 0; w < walls.size(); ++w) {
    const json& sj = t["surfaces"][w];
    ASSERT_EQ(sj["id"], walls[w]["id"]);
    Image<std::uint8_t> vis = read_png_u8(d.file(sj["visibility_per_scan"][0]));
    const json& g = sj["grid"];
    const double cell = g["cell"], nx = walls[w]["plane"]["normal"][0], ny = walls[w]["plane"]["normal"][1], dd = walls[w]["plane"]["d"];
    for (std::size_t i = 0; i < s.cloud.size(); ++i) {
      if (lab->data[i] != 2) continue;
      Vec3d p = s.cloud.world(i);
      if (std::fabs(nx * p[0] + ny * p[1] + dd) > 0.02) continue;
      double u = (p[0] - g["origin"][0].get<double>()) * g["u"][0].get<double>() + (p[1] - g["origin"][1].get<double>()) * g["u"][1].get<double>();
      double v = p[2] - g["origin"][2].get<double>();
      int col = static_cast<int>(u / cell), row = vis.height - 1 - static_cast<int>(v / cell);
      if (col < 0 || row < 0 || col >= vis.width || row >= vis.height) continue;
      ++on_wall;
      on_occupied += vis.at(col, row) == 1;
    }
  }
  ASSERT_GT(on_wall, 10000u);
  EXPECT_GT(static_cast<double>(on_occupied) / on_wall, 0.99);
}

TEST(Synth, BasementWallIsHalfOccludedAndFourScansSeeMore) {
  rt_test::TempDir one, four;
  run_synth(coarse("basement", 5), one.path().string());
  run_synth(coarse("multiscan", 5), four.path().string());
  json t1 = truth_of(one.path().string()), t4 = truth_of(four.path().string());
  double worst1 = 0, worst4 = 0;
  for (std::size_t k = 0; k < 4; ++k) {
    worst1 = std::max(worst1, t1["surfaces"][k]["fractions"]["occluded"].get<double>());
    worst4 = std::max(worst4, t4["surfaces"][k]["fractions"]["occluded"].get<double>());
  }
  EXPECT_GT(worst1, 0.35);
  EXPECT_LT(worst1, 0.8);
  EXPECT_LT(worst4, worst1 - 0.1);
}

TEST(Synth, PresetsHaveTheirShapes) {
  for (const char* p : {"seminar", "lshape", "skewed", "floor"}) {
    rt_test::TempDir d;
    run_synth(coarse(p), d.path().string());
    json t = truth_of(d.path().string());
    const json& r = t["rooms"][0];
    if (std::string(p) == "seminar") {
      int windows = 0;
      for (auto& o : r["walls"][0]["openings"]) windows += o["kind"] == "window";
      EXPECT_EQ(windows, 3);
    }
    if (std::string(p) == "lshape") {
      EXPECT_EQ(r["walls"].size(), 6u);
    }
    if (std::string(p) == "skewed") {
      const auto& n = r["walls"][1]["plane"]["normal"];
      double ang = std::atan2(n[1].get<double>(), n[0].get<double>()) * 180 / M_PI;
      EXPECT_GT(std::fabs(std::fabs(ang) - 180), 5) << "east wall should not be axis-aligned";
    }
    if (std::string(p) == "floor") {
      EXPECT_EQ(t["rooms"].size(), 3u);
    }
  }
}

TEST(Synth, OptionsAreChecked) {
  SynthOptions o;
  EXPECT_NO_THROW(o.check());
  o.step_deg = 20;
  EXPECT_THROW(o.check(), std::invalid_argument);
  rt_test::TempDir d;
  SynthOptions u;
  u.preset = "castle";
  try {
    run_synth(u, d.path().string());
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("known presets: office, seminar"), std::string::npos) << e.what();
  }
}
