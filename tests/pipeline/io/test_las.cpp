#include <gtest/gtest.h>

#include "pipeline/core/error.hpp"
#include "pipeline/io/readers.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;
using rt_test::put;

namespace {
const int kRecLen[] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};

std::string make_las(int fmt, int minor, int n) {
  const int hsize = minor >= 4 ? 375 : 227;
  const int vlr = 54 + 10;  // one VLR with a 10-byte payload, to be skipped
  std::string h(hsize, '\0');
  std::memcpy(&h[0], "LASF", 4);
  h[24] = 1, h[25] = static_cast<char>(minor);
  auto at = [&](int off, auto v) { std::memcpy(&h[off], &v, sizeof v); };
  at(94, static_cast<std::uint16_t>(hsize));
  at(96, static_cast<std::uint32_t>(hsize + vlr));
  at(100, static_cast<std::uint32_t>(1));
  h[104] = static_cast<char>(fmt);
  at(105, static_cast<std::uint16_t>(kRecLen[fmt] + 2));  // 2 extra bytes per record
  at(107, static_cast<std::uint32_t>(minor >= 4 ? 0 : n));
  at(131, 0.001), at(139, 0.001), at(147, 0.01);
  at(155, 500000.0), at(163, 5400000.0), at(171, 100.0);
  if (minor >= 4) at(247, static_cast<std::uint64_t>(n));
  std::string s = h + std::string(vlr, 'v');
  const bool ext = fmt >= 6;
  int rgb_at = fmt == 2 ? 20 : (fmt == 3 || fmt == 5) ? 28 : (fmt == 7 || fmt == 8 || fmt == 10) ? 30 : -1;
  for (int i = 0; i < n; ++i) {
    std::string r(kRecLen[fmt] + 2, '\0');
    auto rec = [&](int off, auto v) { std::memcpy(&r[off], &v, sizeof v); };
    rec(0, static_cast<std::int32_t>(1234 + i)), rec(4, static_cast<std::int32_t>(-5678)), rec(8, static_cast<std::int32_t>(250));
    rec(12, static_cast<std::uint16_t>(1000 + i));
    r[ext ? 16 : 15] = static_cast<char>(ext ? 6 : (2 | 0x20));  // classification (flags in the high bits pre-1.4)
    rec(ext ? 20 : 18, static_cast<std::uint16_t>(7));
    if (rgb_at >= 0) rec(rgb_at, static_cast<std::uint16_t>(65535)), rec(rgb_at + 2, static_cast<std::uint16_t>(0)), rec(rgb_at + 4, static_cast<std::uint16_t>(257 * 128));
    s += r;
  }
  return s;
}
}  // namespace

class LasFormats : public ::testing::TestWithParam<int> {};

TEST_P(LasFormats, AppliesScaleAndOffsetAndReadsAttributes) {
  const int fmt = GetParam();
  rt_test::TempDir tmp;
  io::Scan s = io::read_scan(rt_test::write(tmp.file("t.las"), make_las(fmt, fmt >= 6 ? 4 : 2, 4)));
  EXPECT_EQ(s.format, "las");
  ASSERT_EQ(s.cloud.size(), 4u);
  Vec3d w = s.cloud.world(3);
  EXPECT_NEAR(w[0], 500001.237, 1e-4);
  EXPECT_NEAR(w[1], 5399994.322, 1e-4);
  EXPECT_NEAR(w[2], 102.5, 1e-4);
  EXPECT_EQ(s.cloud.find("intensity")->data[3], 1003);
  EXPECT_EQ(s.cloud.find("label")->data[0], fmt >= 6 ? 6 : 2);
  EXPECT_EQ(s.cloud.find("scan_id")->data[0], 7);
  const Attribute* rgb = s.cloud.find("rgb");
  if (fmt == 2 || fmt == 3 || fmt == 5 || fmt == 7 || fmt == 8 || fmt == 10) {
    ASSERT_NE(rgb, nullptr);
    EXPECT_FLOAT_EQ(rgb->data[0], 255);
    EXPECT_FLOAT_EQ(rgb->data[2], 128);
  } else {
    EXPECT_EQ(rgb, nullptr);
  }
}
INSTANTIATE_TEST_SUITE_P(PointFormats0to10, LasFormats, ::testing::Range(0, 11));

TEST(Las, Version13HeaderReads) {
  rt_test::TempDir tmp;
  EXPECT_EQ(io::read_scan(rt_test::write(tmp.file("t.las"), make_las(1, 3, 5))).cloud.size(), 5u);
}
