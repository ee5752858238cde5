// The real scans in ../shared/data (third-party; never committed). Skipped when absent.
#include <gtest/gtest.h>

#include "pipeline/io/manifest.hpp"
#include "pipeline/io/readers.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;

namespace {
io::Scan read(const std::string& rel) { return io::read_scan(rt_test::shared_data() + "/" + rel); }
}  // namespace

TEST(RealData, TlsMultiroomPly) {
  RT_REQUIRE_SHARED_DATA();
  EXPECT_EQ(read("tls_multiroom/sample2.ply").cloud.size(), 137623u);
  EXPECT_EQ(read("tls_multiroom/sample3.ply").cloud.size(), 138093u);
  io::Scan s = read("tls_multiroom/sample1.ply");
  EXPECT_EQ(s.cloud.size(), 76738u);
  EXPECT_NE(s.cloud.find("intensity"), nullptr);
  EXPECT_NE(s.cloud.find("rgb"), nullptr);
}

TEST(RealData, ScanNetTextWithClassAndInstance) {
  RT_REQUIRE_SHARED_DATA();
  io::Scan s = read("scannet_scene0451_01/scene0451_01_labeled.txt");
  ASSERT_EQ(s.cloud.size(), 107046u);
  const Attribute* label = s.cloud.find("label");
  ASSERT_NE(label, nullptr);
  ASSERT_NE(s.cloud.find("instance"), nullptr);
  std::size_t walls = 0;
  for (float v : label->data) walls += v == 1;
  EXPECT_EQ(walls, 9346u);  // classes.json / stats.txt: wall points
  auto [lo, hi] = s.cloud.bounds();
  EXPECT_NEAR(hi[0], 4.3262095, 1e-5);
  EXPECT_NEAR(hi[2], 2.5406144, 1e-5);
}

TEST(RealData, PclOfficeCompressedPcd) {
  RT_REQUIRE_SHARED_DATA();
  io::Scan s = read("pcl_office1/office1.pcd");
  EXPECT_EQ(s.cloud.size(), 254456u);
  EXPECT_EQ(s.cloud.size() + s.cloud.dropped_nonfinite, 640u * 480u);
  ASSERT_TRUE(s.cloud.origin.has_value());
  auto [lo, hi] = s.cloud.bounds();
  EXPECT_NEAR(lo[2], 1.833, 1e-3);
  EXPECT_NEAR(hi[2], 5.364, 1e-3);
}

TEST(RealData, TdtkOutdoorWithPoses) {
  RT_REQUIRE_SHARED_DATA();
  for (const char* f : {"scan000.3d", "scan001.3d", "scan002.3d"}) {
    io::Scan s = read(std::string("3dtk_outdoor/") + f);
    EXPECT_EQ(s.cloud.size(), 81360u) << f;
    EXPECT_EQ(s.format, "uos");
    EXPECT_TRUE(s.warnings.empty()) << "pose file not found for " << f;
    ASSERT_TRUE(s.cloud.origin.has_value());
  }
  // scan002.pose translation (-7.998, -15.353, 337.973) cm in 3DTK → ours (3.3797, 0.0800, -0.1535) m.
  io::Scan s = read("3dtk_outdoor/scan002.3d");
  EXPECT_NEAR((*s.cloud.origin)[0], 3.3797, 1e-3);
}
