// The default command (`roomtrace reconstruct FILE -o OUT`, profile auto) on the real scans in
// ../shared/data (third-party; never committed). Skipped when absent.
#include <gtest/gtest.h>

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

// The Kinect frame (x right, y down, z forward): up is found along -y (the floor, about 6°
// off the camera's y: the camera looked down a little) and the cloud leveled.
TEST(RealData, PclOfficeCameraFrameLeveled) {
  RT_REQUIRE_SHARED_DATA();
  io::Scan s = io::read_scan(rt_test::shared_data() + "/pcl_office1/office1.pcd");
  std::vector<std::optional<Vec3d>> o{s.cloud.origin};
  IngestResult r = ingest_cloud(s.cloud, o, "office1.pcd", IngestOptions{});
  ASSERT_TRUE(r.frame.leveled);
  EXPECT_LT(r.frame.up[1], -0.98);
  // Leveled: the floor is the lowest large surface and the camera is 1-2 m over it.
  std::vector<float> z;
  for (std::size_t i = 0; i < s.cloud.size(); ++i) z.push_back(static_cast<float>(s.cloud.world(i)[2]));
  std::nth_element(z.begin(), z.begin() + z.size() / 100, z.end());
  const double floor = z[z.size() / 100];
  EXPECT_GT((*o[0])[2] - floor, 0.8);
  EXPECT_LT((*o[0])[2] - floor, 2.0);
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
