#include <gtest/gtest.h>

#include "pipeline/core/point_cloud.hpp"

using namespace roomtrace;

TEST(PointCloud, KeepsMillimetresAtGeoreferencedCoordinates) {
  PointCloud c;
  c.add_world(512345.678, 5401234.567, 312.001);
  c.add_world(512345.679, 5401234.568, 312.002);
  EXPECT_EQ(c.offset()[0], 512346.0);  // first point rounded to whole metres
  Vec3d w = c.world(1);
  EXPECT_NEAR(w[0], 512345.679, 1e-4);
  EXPECT_NEAR(w[1], 5401234.568, 1e-4);
  EXPECT_NEAR(w[2], 312.002, 1e-4);
}

TEST(PointCloud, AppendRebasesAndFillsMissingAttributes) {
  PointCloud a, b;
  a.set_offset({0, 0, 0});
  a.add_world(1, 2, 3);
  a.attribute("label").data[0] = 5;
  b.set_offset({100, 0, 0});
  b.add_world(101, 2, 3);
  b.attribute("intensity").data[0] = 0.5f;
  a.append(b);
  ASSERT_EQ(a.size(), 2u);
  EXPECT_NEAR(a.world(1)[0], 101.0, 1e-5);
  EXPECT_EQ(a.find("label")->data, (std::vector<float>{5, 0}));
  EXPECT_EQ(a.find("intensity")->data, (std::vector<float>{0, 0.5f}));
}

TEST(PointCloud, SubsetKeepsAttributes) {
  PointCloud c;
  c.set_offset({0, 0, 0});
  for (int i = 0; i < 5; ++i) c.add_world(i, 0, 0);
  auto& rgb = c.attribute("rgb", 3);
  for (int i = 0; i < 15; ++i) rgb.data[i] = static_cast<float>(i);
  PointCloud s = c.subset({1, 4});
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s.world(1)[0], 4.0);
  EXPECT_EQ(s.find("rgb")->data, (std::vector<float>{3, 4, 5, 12, 13, 14}));
  auto [lo, hi] = s.bounds();
  EXPECT_EQ(lo[0], 1.0);
  EXPECT_EQ(hi[0], 4.0);
}

TEST(PointCloud, ScanStartsNameEachPointsScanAndBecomeAnAttributeInSubsets) {
  PointCloud c;
  c.set_offset({0, 0, 0});
  for (int i = 0; i < 10; ++i) c.add_world(i, 0, 0);
  c.scan_starts = {0, 4, 4, 7};  // scan 2 is empty
  EXPECT_EQ(c.scan_of(0), 0);
  EXPECT_EQ(c.scan_of(3), 0);
  EXPECT_EQ(c.scan_of(4), 2);
  EXPECT_EQ(c.scan_of(6), 2);
  EXPECT_EQ(c.scan_of(7), 3);
  EXPECT_EQ(c.scan_of(9), 3);
  PointCloud s = c.subset({1, 5, 8});
  const Attribute* sid = s.find("scan_id");
  ASSERT_NE(sid, nullptr);
  EXPECT_EQ(sid->data, (std::vector<float>{0, 2, 3}));
}
