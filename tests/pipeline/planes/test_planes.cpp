#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>

#include "pipeline/core/error.hpp"
#include "pipeline/core/parallel.hpp"
#include "pipeline/io/manifest.hpp"
#include "pipeline/planes/planes.hpp"
#include "pipeline/preprocess/voxel.hpp"
#include "pipeline/synth/synth.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;
using nlohmann::json;

namespace {
struct Scene {
  json truth;
  PointCloud cloud;  // all scans, voxel-reduced (random, 2 cm)
  PointCloud full;
};
Scene make(const std::string& preset, std::uint64_t seed, VoxelOptions::Pick pick = VoxelOptions::Pick::random) {
  rt_test::TempDir d;
  SynthOptions o;
  o.preset = preset;
  o.seed = seed;
  o.step_deg = 0.25;
  o.cell = 0.1;
  run_synth(o, d.path().string());
  Scene s;
  std::ifstream in(d.file("truth.json"));
  s.truth = json::parse(in);
  io::Manifest m = io::load_manifest(d.file("scans.json"));
  for (auto& sc : io::read_inputs({}, &m)) s.full.append(sc.cloud);
  VoxelOptions vo;
  vo.pick = pick;
  s.cloud = voxel_reduce(s.full, vo);
  return s;
}
struct Surface {
  std::string id;
  Eigen::Vector3d n, c;
};
std::vector<Surface> structural(const json& t) {
  std::vector<Surface> out;
  for (auto& r : t["rooms"]) {
    Eigen::Vector2d cen(0, 0);
    for (auto& q : r["polygon"]) cen += Eigen::Vector2d(q[0], q[1]);
    cen /= static_cast<double>(r["polygon"].size());
    for (auto& w : r["walls"]) {
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      for (auto& q : w["corners"]) c += Eigen::Vector3d(q[0], q[1], q[2]) / 4;
      out.push_back({w["id"], Eigen::Vector3d(w["plane"]["normal"][0], w["plane"]["normal"][1], w["plane"]["normal"][2]), c});
    }
    out.push_back({r["id"].get<std::string>() + ".F", {0, 0, 1}, {cen.x(), cen.y(), r["floor_z"].get<double>()}});
    out.push_back({r["id"].get<std::string>() + ".C", {0, 0, -1}, {cen.x(), cen.y(), r["ceiling_z"].get<double>()}});
  }
  return out;
}
// The largest detected plane near a true surface: its angle (deg) and offset at the surface centre (m).
bool best_match(const Surface& s, const PlanesResult& r, double& ang, double& off) {
  std::size_t best = 0;
  for (const auto& p : r.planes) {
    Eigen::Vector3d n(p.normal[0], p.normal[1], p.normal[2]);
    const double a = std::acos(std::min(1.0, std::fabs(n.dot(s.n)))) * 180 / M_PI, o = std::fabs(n.dot(s.c) + p.d);
    if (a < 5 && o < 0.2 && p.inliers.size() > best) best = p.inliers.size(), ang = a, off = o;
  }
  return best > 0;
}
}  // namespace

class RhtQuality : public ::testing::TestWithParam<std::tuple<std::string, int>> {};

TEST_P(RhtQuality, EveryStructuralSurfaceWithinHalfADegreeAndOneCentimetre) {
  auto [preset, seed] = GetParam();
  Scene s = make(preset, 100 + seed);
  PlanesResult r = detect_planes_rht(s.cloud, RhtOptions{});
  for (const auto& surf : structural(s.truth)) {
    double ang = 99, off = 99;
    ASSERT_TRUE(best_match(surf, r, ang, off)) << preset << " " << surf.id << " not detected";
    EXPECT_LE(ang, 0.5) << preset << " " << surf.id;
    EXPECT_LE(off, 0.01) << preset << " " << surf.id;
  }
}
INSTANTIATE_TEST_SUITE_P(Presets, RhtQuality,
                         ::testing::Combine(::testing::Values("office", "seminar", "basement", "lshape", "skewed", "multiscan"),
                                            ::testing::Values(1, 2)),
                         [](const auto& i) { return std::get<0>(i.param) + "_seed" + std::to_string(std::get<1>(i.param)); });

// Two runs found the same planes, in the same order, after the same iterations.
static void expect_same_planes(const PlanesResult& a, const PlanesResult& b) {
  ASSERT_EQ(a.planes.size(), b.planes.size());
  for (std::size_t k = 0; k < a.planes.size(); ++k) {
    EXPECT_EQ(a.planes[k].inliers, b.planes[k].inliers);
    EXPECT_EQ(a.planes[k].normal, b.planes[k].normal);
    EXPECT_EQ(a.planes[k].d, b.planes[k].d);
  }
  EXPECT_EQ(a.summary.iterations, b.summary.iterations);
}

TEST(Rht, SameSeedSamePlanes) {
  Scene s = make("office", 7);
  expect_same_planes(detect_planes_rht(s.cloud, RhtOptions{}), detect_planes_rht(s.cloud, RhtOptions{}));
}

// The triples are drawn ahead on a second thread when there are two cores (rht.cpp's
// Drawer): the run must be the one thread's, candidate by candidate.
TEST(Rht, OneThreadAndTwoGiveTheSamePlanes) {
  Scene s = make("multiscan", 3);
  set_max_threads(1);
  PlanesResult a = detect_planes_rht(s.cloud, RhtOptions{});
  set_max_threads(2);
  PlanesResult b = detect_planes_rht(s.cloud, RhtOptions{});
  set_max_threads(0);
  ASSERT_GE(a.planes.size(), 6u);  // 4 walls, floor and ceiling at least
  expect_same_planes(a, b);
  EXPECT_EQ(a.summary.candidates, b.summary.candidates);
  EXPECT_GE(a.summary.candidates, static_cast<int>(a.planes.size()));
}

TEST(Rht, ResultCarriesHullsOutlinesAndSummary) {
  Scene s = make("seminar", 3);
  PlanesResult r = detect_planes_rht(s.cloud, RhtOptions{});
  ASSERT_GE(r.planes.size(), 6u);
  const Plane& floor_or_ceiling = r.planes[0];
  EXPECT_GT(floor_or_ceiling.area, 20.0);
  EXPECT_GE(floor_or_ceiling.convex_hull.size(), 4u);
  EXPECT_GE(floor_or_ceiling.outline.size(), 4u);
  EXPECT_LT(floor_or_ceiling.rms, 0.005);
  EXPECT_GT(floor_or_ceiling.extent[0], 5.0);
  for (const auto& p : r.planes) {
    Eigen::Vector3d n(p.normal[0], p.normal[1], p.normal[2]);
    EXPECT_NEAR(n.norm(), 1.0, 1e-9);
    for (const auto& q : p.convex_hull) EXPECT_LT(std::fabs(n.dot(Eigen::Vector3d(q[0], q[1], q[2])) + p.d), 1e-6);
  }
  EXPECT_GT(r.summary.iterations, 0);
  EXPECT_FALSE(r.summary.stop_reason.empty());
  EXPECT_NE(r.summary.brief().find("planes.rht"), std::string::npos);
}

TEST(Ransac, FindsTheWallsToo) {
  Scene s = make("office", 5);
  PlanesResult r = detect_planes_ransac(s.cloud, RansacOptions{});
  EXPECT_EQ(r.summary.method, "planes.ransac");
  for (const auto& surf : structural(s.truth)) {
    double ang = 99, off = 99;
    ASSERT_TRUE(best_match(surf, r, ang, off)) << surf.id;
    EXPECT_LE(ang, 0.5) << surf.id;
    EXPECT_LE(off, 0.01) << surf.id;
  }
}

// Snapping points to voxel centres stacks them in lattice layers that look like planes.
TEST(Rht, CentreVoxelReductionMakesMoreFalsePlanesThanRandom) {
  int random_planes = 0, centre_planes = 0;
  for (int seed : {1, 2}) {
    Scene r = make("basement", 40 + seed), c = make("basement", 40 + seed, VoxelOptions::Pick::centre);
    random_planes += static_cast<int>(detect_planes_rht(r.cloud, RhtOptions{}).planes.size());
    centre_planes += static_cast<int>(detect_planes_rht(c.cloud, RhtOptions{}).planes.size());
  }
  // (Votes kept across detections find the pipes' and the clutter's small planes in both;
  // measured on seeds 41, 42: random 129, centre 147.)
  EXPECT_GT(centre_planes, random_planes * 21 / 20) << "random " << random_planes << ", centre " << centre_planes;
}

TEST(Rht, DegenerateInputsGiveNoPlaneAndAWarning) {
  PointCloud few;
  few.set_offset({0, 0, 0});
  few.add_world(0, 0, 0), few.add_world(1, 0, 0);
  PlanesResult r = detect_planes_rht(few, RhtOptions{});
  EXPECT_TRUE(r.planes.empty());
  ASSERT_FALSE(r.summary.warnings.empty());

  PointCloud line;
  line.set_offset({0, 0, 0});
  for (int i = 0; i < 5000; ++i) line.add_world(i * 0.001, 0, 0);
  r = detect_planes_rht(line, RhtOptions{});
  EXPECT_TRUE(r.planes.empty());
  EXPECT_FALSE(r.summary.warnings.empty());

  PointCloud noise;
  noise.set_offset({0, 0, 0});
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(0, 3);
  for (int i = 0; i < 30000; ++i) noise.add_world(u(rng), u(rng), u(rng));
  RhtOptions o;
  o.max_iterations = 400000;
  r = detect_planes_rht(noise, o);
  EXPECT_TRUE(r.planes.empty()) << r.planes.size() << " planes in uniform noise";
  EXPECT_LE(r.summary.iterations, o.max_iterations);
  EXPECT_TRUE(detect_planes_ransac(noise, RansacOptions{}).planes.empty());
}

TEST(Rht, OptionsAreCheckedWithTheFieldName) {
  EXPECT_NO_THROW(RhtOptions{}.check());
  EXPECT_NO_THROW(RansacOptions{}.check());
  auto msg = [](auto o) {
    try {
      o.check();
    } catch (const OptionError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  RhtOptions o;
  o.max_point_distance = 0.01;
  EXPECT_NE(msg(o).find("RhtOptions.max_point_distance = 0.01: must exceed min_point_distance"), std::string::npos) << msg(o);
  o = RhtOptions{};
  o.fit.distance_tolerance = -1;
  EXPECT_NE(msg(o).find("RhtOptions.fit.distance_tolerance"), std::string::npos);
  o = RhtOptions{};
  o.angle_step_deg = 45;
  EXPECT_NE(msg(o).find("angle_step_deg"), std::string::npos);
  RansacOptions r;
  r.iterations = 0;
  EXPECT_NE(msg(r).find("RansacOptions.iterations"), std::string::npos);
}

// The real RGB-D room: the floor and each of the 5 labelled walls is matched by a plane.
TEST(RealData, ScanNetFloorAndWallsAreDetected) {
  RT_REQUIRE_SHARED_DATA();
  io::Scan s = io::read_scan(rt_test::shared_data() + "/scannet_scene0451_01/scene0451_01_labeled.txt");
  // RGB-D: sparser and noisier than a laser scan, so a coarser accumulator.
  RhtOptions o;
  o.fit.min_inliers = 40, o.fit.patch_cell = 0.3, o.fit.max_rms = 0.03, o.fit.distance_tolerance = 0.05, o.fit.min_area = 0.02;
  o.accumulator_threshold = 8, o.angle_step_deg = 5, o.rho_step = 0.1, o.max_point_distance = 0.6;
  PlanesResult r = detect_planes_rht(s.cloud, o);
  const Attribute* lab = s.cloud.find("label");
  const Attribute* ins = s.cloud.find("instance");
  std::map<int, std::vector<std::size_t>> groups;  // wall instances and the floor
  for (std::size_t i = 0; i < s.cloud.size(); ++i)
    if (lab->data[i] == 1 || lab->data[i] == 2) groups[static_cast<int>(lab->data[i]) * 1000 + static_cast<int>(ins->data[i])].push_back(i);
  ASSERT_EQ(groups.size(), 6u);
  for (auto& [key, idx] : groups) {
    std::size_t best = 0;
    for (const auto& p : r.planes) {
      std::size_t near = 0;
      for (auto i : idx) {
        Vec3d w = s.cloud.world(i);
        near += std::fabs(p.normal[0] * w[0] + p.normal[1] * w[1] + p.normal[2] * w[2] + p.d) < 0.05;
      }
      best = std::max(best, near);
    }
    EXPECT_GT(best, idx.size() / 2) << (key / 1000 == 2 ? "floor" : "wall instance " + std::to_string(key % 1000));
  }
}
