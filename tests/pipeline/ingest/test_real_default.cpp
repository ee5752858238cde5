// The default command (`roomtrace reconstruct FILE -o OUT`, profile auto) on the real scans in
// ../shared/data (third-party; never committed). Skipped when absent.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "pipeline/job/job.hpp"
#include "tests/test_util.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/io/readers.hpp"
#include "pipeline/room/room.hpp"

using namespace roomtrace;
using nlohmann::json;

namespace {
json run_default(const std::string& rel, const rt_test::TempDir& d) {
  JobInputs in;
  in.files = {rt_test::shared_data() + "/" + rel};
  return run_job(in, JobOptions{}, d.path().string()).model;
}
int count_kind(const json& room, const std::string& kind) {
  int n = 0;
  for (auto& s : room["surfaces"]) n += s["kind"] == kind;
  return n;
}
}  // namespace

// ScanNet scene0451_01 without --profile: auto measures an RGB-D reconstruction (spacing
// 2.3 cm, noise 0.6 cm) and picks rgbd; the room has its floor, ceiling and walls.
TEST(RealData, ScanNet0451DefaultPicksRgbd) {
  RT_REQUIRE_SHARED_DATA();
  rt_test::TempDir d;
  json m = run_default("scannet_scene0451_01/scene0451_01_labeled.txt", d);
  EXPECT_EQ(m["profile"]["picked"], "rgbd") << m["profile"].dump();
  EXPECT_FALSE(m["frame"]["leveled"].get<bool>());
  EXPECT_NEAR(m["stats"]["ingest"]["spacing_m"].get<double>(), 0.0225, 0.004);
  ASSERT_EQ(m["rooms"].size(), 1u);
  const json& r = m["rooms"][0];
  EXPECT_EQ(count_kind(r, "floor"), 1);
  EXPECT_EQ(count_kind(r, "ceiling"), 1);
  EXPECT_GE(count_kind(r, "wall"), 4);
  EXPECT_NEAR(r["ceiling_z"].get<double>() - r["floor_z"].get<double>(), 2.41, 0.05);
}

// The multi-room laser floor (no origins, about 10 cm spacing): auto picks sparse, the
// grids follow the spacing and the plane budget the footprint; several rooms come out.
TEST(RealData, TlsMultiroomDefaultPicksSparse) {
  RT_REQUIRE_SHARED_DATA();
  rt_test::TempDir d;
  json m = run_default("tls_multiroom/sample2.ply", d);
  EXPECT_EQ(m["profile"]["picked"], "sparse") << m["profile"].dump();
  EXPECT_GE(m["rooms"].size(), 8u);
  for (auto& r : m["rooms"]) {
    EXPECT_EQ(count_kind(r, "floor"), 1);
    EXPECT_GE(count_kind(r, "wall"), 3);
  }
}

// The larger laser floor: walls stopping short of the wall they meet leave a corner gap, too
// narrow for a door (closed) or a door by the corner (a passage that splits two rooms); the
// rooms behind them are rooms of their own (10 before the narrowest gaps were closed, 12 before
// the corner gaps, 15 now; about 15-16 are enclosed by full-height walls in a slice under
// the ceiling), and no two rooms share floor.
TEST(RealData, TlsMultiroomSample3RoomsApart) {
  RT_REQUIRE_SHARED_DATA();
  rt_test::TempDir d;
  json m = run_default("tls_multiroom/sample3.ply", d);
  EXPECT_GE(m["rooms"].size(), 15u);  // 12 before corner gaps closed rooms
  // Overlap by rasterising every room at 10 cm: a cell in two rooms is shared floor.
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (auto& r : m["rooms"])
    for (auto& p : r["polygon"]) {
      x0 = std::min(x0, p[0].get<double>()), x1 = std::max(x1, p[0].get<double>());
      y0 = std::min(y0, p[1].get<double>()), y1 = std::max(y1, p[1].get<double>());
    }
  const double c = 0.1;
  const int nx = static_cast<int>((x1 - x0) / c) + 1, ny = static_cast<int>((y1 - y0) / c) + 1;
  std::vector<int> owners(static_cast<std::size_t>(nx) * ny, 0);
  long inside = 0, shared = 0;
  for (auto& r : m["rooms"]) {
    const auto& poly = r["polygon"];
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const double x = x0 + (i + 0.5) * c, y = y0 + (j + 0.5) * c;
        bool in = false;
        for (std::size_t a = 0, b = poly.size() - 1; a < poly.size(); b = a++) {
          const double xa = poly[a][0], ya = poly[a][1], xb = poly[b][0], yb = poly[b][1];
          if ((ya > y) != (yb > y) && x < xa + (y - ya) * (xb - xa) / (yb - ya)) in = !in;
        }
        if (in) ++owners[static_cast<std::size_t>(j) * nx + i];
      }
  }
  for (int o : owners) inside += o > 0, shared += o > 1;
  EXPECT_GT(inside, 0);
  EXPECT_LT(shared, inside / 200) << shared << " of " << inside << " cells in two rooms";
}

// The outdoor street (3DTK) is refused by the default command: no interior.
TEST(RealData, OutdoorStreetDefaultRefused) {
  RT_REQUIRE_SHARED_DATA();
  rt_test::TempDir d;
  try {
    run_default("3dtk_outdoor/scan000.3d", d);
    FAIL() << "a room was made of a street";
  } catch (const RoomError& e) {
    EXPECT_NE(std::string(e.what()).find("no interior found"), std::string::npos) << e.what();
  }
}

// The three street scans together (with their poses): the covered passage scan002 looks
// along is seen from the street through its open side (no scanner in it): still refused.
TEST(RealData, OutdoorStreetThreeScansDefaultRefused) {
  RT_REQUIRE_SHARED_DATA();
  rt_test::TempDir d;
  JobInputs in;
  for (const char* f : {"scan000.3d", "scan001.3d", "scan002.3d"}) in.files.push_back(rt_test::shared_data() + "/3dtk_outdoor/" + f);
  try {
    run_job(in, JobOptions{}, d.path().string());
    FAIL() << "a room was made of a street";
  } catch (const RoomError& e) {
    EXPECT_NE(std::string(e.what()).find("no interior found"), std::string::npos) << e.what();
  }
}

// The Kinect frame (x right, y down, z forward): up is found along -y and the cloud leveled.
// The floor's samples alone put up 6° off the camera's y, the walls' nearly along it (their
// tops then leaned 7-11°, past rgbd's 5°): refined over both, up moves about 4°.
TEST(RealData, PclOfficeCameraFrameLeveled) {
  RT_REQUIRE_SHARED_DATA();
  io::Scan s = io::read_scan(rt_test::shared_data() + "/pcl_office1/office1.pcd");
  std::vector<std::optional<Vec3d>> o{s.cloud.origin};
  IngestResult r = ingest_cloud(s.cloud, o, "office1.pcd", IngestOptions{});
  ASSERT_TRUE(r.frame.leveled);
  EXPECT_LT(r.frame.up[1], -0.99);
  EXPECT_GT(r.frame.refined_deg, 2.0);
  EXPECT_LT(r.frame.refined_deg, 8.0);
  // Leveled: the floor is the lowest large surface and the camera is 1-2 m over it.
  std::vector<float> z;
  for (std::size_t i = 0; i < s.cloud.size(); ++i) z.push_back(static_cast<float>(s.cloud.world(i)[2]));
  std::nth_element(z.begin(), z.begin() + z.size() / 100, z.end());
  const double floor = z[z.size() / 100];
  EXPECT_GT((*o[0])[2] - floor, 0.8);
  EXPECT_LT((*o[0])[2] - floor, 2.0);
}

// The Kinect frame by the default command: one room of what the camera saw. The camera
// looks at the back wall and two side walls and sees no ceiling (its view ends on the walls);
// the side behind it is open, so the room is closed there along the plan's lines and those
// walls say they were not seen; the camera stands inside.
TEST(RealData, PclOfficeDefaultGivesTheRoomInView) {
  RT_REQUIRE_SHARED_DATA();
  rt_test::TempDir d;
  json m = run_default("pcl_office1/office1.pcd", d);
  EXPECT_TRUE(m["frame"]["leveled"].get<bool>());
  ASSERT_EQ(m["rooms"].size(), 1u);
  const json& r = m["rooms"][0];
  EXPECT_EQ(count_kind(r, "floor"), 1);
  EXPECT_TRUE(r["ceiling_inferred"].get<bool>());
  int seen = 0, unseen = 0;
  double longest = 0;
  for (auto& s : r["surfaces"]) {
    if (s["kind"] != "wall") continue;
    if (s.value("unseen", false)) {
      ++unseen;
      EXPECT_EQ(s["inliers"].get<int>(), 0);
      continue;
    }
    ++seen;
    const auto& c = s["corners"];
    longest = std::max(longest, std::hypot(c[3][0].get<double>() - c[0][0].get<double>(), c[3][1].get<double>() - c[0][1].get<double>()));
  }
  EXPECT_GE(seen, 3);
  EXPECT_GE(unseen, 1);
  EXPECT_GT(longest, 2.8);  // the back wall, about 3.2 m seen
  // The camera inside the outline.
  ASSERT_EQ(m["scanners"].size(), 1u);
  const double cx = m["scanners"][0][0], cy = m["scanners"][0][1];
  bool inside = false;
  const auto& poly = r["polygon"];
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const double xi = poly[i][0], yi = poly[i][1], xj = poly[j][0], yj = poly[j][1];
    if ((yi > cy) != (yj > cy) && cx < (xj - xi) * (cy - yi) / (yj - yi) + xi) inside = !inside;
  }
  EXPECT_TRUE(inside);
}

// ScanNet scene0000_00 has no ceiling: the default command (auto: sparse, 3.7 cm spacing)
// gives the floor and the walls, the ceiling height inferred from the wall tops and flagged.
TEST(RealData, ScanNet0000NoCeilingInferred) {
  RT_REQUIRE_SHARED_DATA();
  rt_test::TempDir d;
  json m = run_default("scannet_scene0000_00/scene0000_00_xyzrgb.txt", d);
  EXPECT_EQ(m["profile"]["picked"], "sparse") << m["profile"].dump();
  ASSERT_EQ(m["rooms"].size(), 1u);
  const json& r = m["rooms"][0];
  EXPECT_EQ(count_kind(r, "floor"), 1);
  EXPECT_EQ(count_kind(r, "ceiling"), 0);
  EXPECT_GE(count_kind(r, "wall"), 6);
  EXPECT_TRUE(r["ceiling_inferred"].get<bool>());
  const double h = r["ceiling_z"].get<double>() - r["floor_z"].get<double>();
  EXPECT_GT(h, 2.3);
  EXPECT_LT(h, 3.0);
  bool warned = false;
  for (auto& w : m["warnings"]) warned = warned || w.get<std::string>().find("ceiling inferred") != std::string::npos;
  EXPECT_TRUE(warned);
}
