#include <gtest/gtest.h>

#include "pipeline/io/readers.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;

// 3DTK is left-handed, y up, cm: (x, y, z)_3dtk = (-y, z, x)_ours * 100.
TEST(Tdtk, UosWithoutPoseConvertsAxesAndUnits) {
  rt_test::TempDir tmp;
  io::Scan s = io::read_scan(rt_test::write(tmp.file("scan000.3d"), "100 0 0\n0 200 0\n0 0 300\n"));
  EXPECT_EQ(s.format, "uos");
  ASSERT_EQ(s.cloud.size(), 3u);
  auto near = [](Vec3d a, Vec3d b) { for (int k = 0; k < 3; ++k) EXPECT_NEAR(a[k], b[k], 1e-6); };
  near(s.cloud.world(0), {0, -1, 0});  // 3DTK x (right) → our -y
  near(s.cloud.world(1), {0, 0, 2});   // 3DTK y (up) → our z
  near(s.cloud.world(2), {3, 0, 0});   // 3DTK z (forward) → our x
  EXPECT_EQ(s.warnings.size(), 1u);    // no pose beside it
}

TEST(Tdtk, PoseTranslatesAndRotatesAndGivesTheOrigin) {
  rt_test::TempDir tmp;
  rt_test::write(tmp.file("scan001.3d"), "100 0 0\n");
  // Translation 3DTK (10, 150, -200) cm; 90° about 3DTK's y axis (our vertical axis).
  rt_test::write(tmp.file("scan001.pose"), "10 150 -200\n0 90 0\n");
  io::Scan s = io::read_scan(tmp.file("scan001.3d"));
  ASSERT_TRUE(s.cloud.origin.has_value());
  EXPECT_NEAR((*s.cloud.origin)[0], -2.0, 1e-9);
  EXPECT_NEAR((*s.cloud.origin)[1], -0.1, 1e-9);
  EXPECT_NEAR((*s.cloud.origin)[2], 1.5, 1e-9);
  // Ry(90°) maps 3DTK (100,0,0) to (0,0,-100); plus t → (10,150,-300) → ours (-3, -0.1, 1.5).
  Vec3d w = s.cloud.world(0);
  EXPECT_NEAR(w[0], -3.0, 1e-6);
  EXPECT_NEAR(w[1], -0.1, 1e-6);
  EXPECT_NEAR(w[2], 1.5, 1e-6);
  EXPECT_TRUE(s.warnings.empty());
}

TEST(Tdtk, FramesFileWinsAndLastLineCounts) {
  rt_test::TempDir tmp;
  rt_test::write(tmp.file("scan002.3d"), "0 0 0\n");
  rt_test::write(tmp.file("scan002.pose"), "999 999 999\n0 0 0\n");
  rt_test::write(tmp.file("scan002.frames"),
                 "1 0 0 0 0 1 0 0 0 0 1 0 1 2 3 1 2\n1 0 0 0 0 1 0 0 0 0 1 0 100 200 300 1 2\n");
  io::Scan s = io::read_scan(tmp.file("scan002.3d"));
  Vec3d w = s.cloud.world(0);
  EXPECT_NEAR(w[0], 3, 1e-6);
  EXPECT_NEAR(w[1], -1, 1e-6);
  EXPECT_NEAR(w[2], 2, 1e-6);
}
