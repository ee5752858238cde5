#include <gtest/gtest.h>
#include <lzf.h>

#include <cmath>

#include "pipeline/io/readers.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;
using rt_test::put;

namespace {
const char* kHeader =
    "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb label\nSIZE 4 4 4 4 2\n"
    "TYPE F F F F U\nCOUNT 1 1 1 1 1\nWIDTH 3\nHEIGHT 2\nVIEWPOINT 1.5 -2 0.25 1 0 0 0\nPOINTS 6\nDATA ";

float packed_rgb(int r, int g, int b) {
  std::uint32_t u = (r << 16) | (g << 8) | b;
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}
float px(int i) { return i == 2 ? NAN : 0.5f * i; }  // point 2 is an invalid (NaN) pixel
}  // namespace

class PcdFormats : public ::testing::TestWithParam<std::string> {};

TEST_P(PcdFormats, ReadsFieldsViewpointAndDropsNaN) {
  rt_test::TempDir tmp;
  std::string s = std::string(kHeader) + GetParam() + "\n";
  if (GetParam() == "ascii") {
    for (int i = 0; i < 6; ++i) {
      char line[200];
      std::snprintf(line, sizeof line, "%g %d %d %.9g %d\n", px(i), i, -i, packed_rgb(i, 2 * i, 255), 10 + i);
      s += line;
    }
  } else if (GetParam() == "binary") {
    for (int i = 0; i < 6; ++i) {
      put<float>(s, px(i)), put<float>(s, i), put<float>(s, -i), put<float>(s, packed_rgb(i, 2 * i, 255));
      put<std::uint16_t>(s, 10 + i);
    }
  } else {
    std::string raw;  // structure of arrays
    for (int i = 0; i < 6; ++i) put<float>(raw, px(i));
    for (int i = 0; i < 6; ++i) put<float>(raw, i);
    for (int i = 0; i < 6; ++i) put<float>(raw, -i);
    for (int i = 0; i < 6; ++i) put<float>(raw, packed_rgb(i, 2 * i, 255));
    for (int i = 0; i < 6; ++i) put<std::uint16_t>(raw, 10 + i);
    std::string comp(raw.size() * 2 + 16, '\0');
    unsigned n = lzf_compress(raw.data(), raw.size(), comp.data(), comp.size());
    ASSERT_GT(n, 0u);
    put<std::uint32_t>(s, n), put<std::uint32_t>(s, raw.size());
    s.append(comp.data(), n);
  }
  io::Scan sc = io::read_scan(rt_test::write(tmp.file("t.pcd"), s));
  EXPECT_EQ(sc.format, "pcd");
  ASSERT_EQ(sc.cloud.size(), 5u);
  EXPECT_EQ(sc.cloud.dropped_nonfinite, 1u);
  ASSERT_TRUE(sc.cloud.origin.has_value());
  EXPECT_EQ(*sc.cloud.origin, (Vec3d{1.5, -2, 0.25}));
  EXPECT_NEAR(sc.cloud.world(4)[0], 2.5, 1e-6);  // 6th point (index 5) after the dropped one
  EXPECT_NEAR(sc.cloud.world(4)[2], -5, 1e-6);
  const Attribute* rgb = sc.cloud.find("rgb");
  ASSERT_NE(rgb, nullptr);
  EXPECT_EQ(rgb->data[3 * 4 + 0], 5);
  EXPECT_EQ(rgb->data[3 * 4 + 1], 10);
  EXPECT_EQ(rgb->data[3 * 4 + 2], 255);
  EXPECT_EQ(sc.cloud.find("label")->data[4], 15);
}
INSTANTIATE_TEST_SUITE_P(All, PcdFormats, ::testing::Values("ascii", "binary", "binary_compressed"));
