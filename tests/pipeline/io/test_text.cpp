#include <gtest/gtest.h>

#include "pipeline/core/error.hpp"
#include "pipeline/io/readers.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;

TEST(Text, ColumnMapCommentsAndAttributes) {
  rt_test::TempDir tmp;
  std::string p = rt_test::write(tmp.file("s.txt"),
                                 "# scan export\n1.5 2 3 10 20 30 4 17\n\n  -1 -2 -3 1 2 3 5 18  \n# tail\n");
  io::ReadOptions o;
  o.columns = "x y z r g b label instance";
  io::Scan s = io::read_scan(p, o);
  ASSERT_EQ(s.cloud.size(), 2u);
  EXPECT_DOUBLE_EQ(s.cloud.world(0)[0], 1.5);
  EXPECT_DOUBLE_EQ(s.cloud.world(1)[2], -3);
  EXPECT_EQ(s.cloud.find("rgb")->data, (std::vector<float>{10, 20, 30, 1, 2, 3}));
  EXPECT_EQ(s.cloud.find("label")->data, (std::vector<float>{4, 5}));
  EXPECT_EQ(s.cloud.find("instance")->data, (std::vector<float>{17, 18}));
}

TEST(Text, HeaderCommentNamesTheColumns) {
  rt_test::TempDir tmp;
  std::string p = rt_test::write(tmp.file("h.xyz"), "# z y x intensity | notes here\n3 2 1 0.5\n");
  io::Scan s = io::read_scan(p);
  ASSERT_EQ(s.cloud.size(), 1u);
  EXPECT_DOUBLE_EQ(s.cloud.world(0)[0], 1);
  EXPECT_DOUBLE_EQ(s.cloud.world(0)[2], 3);
  EXPECT_FLOAT_EQ(s.cloud.find("intensity")->data[0], 0.5f);
}

TEST(Text, PtsCountLineAndDefaultSevenColumns) {
  rt_test::TempDir tmp;
  std::string p = rt_test::write(tmp.file("s.pts"), "2\r\n1 2 3 -100 255 0 0\r\n4 5 6 200 0 255 0\r\n");
  io::Scan s = io::read_scan(p);
  EXPECT_EQ(s.format, "pts");
  ASSERT_EQ(s.cloud.size(), 2u);
  EXPECT_EQ(s.cloud.find("intensity")->data, (std::vector<float>{-100, 200}));
  EXPECT_EQ(s.cloud.find("rgb")->data[4], 255);
}

TEST(Text, SkipColumnAndNaN) {
  rt_test::TempDir tmp;
  std::string p = rt_test::write(tmp.file("s.xyz"), "9 1 2 3\n9 nan 2 3\n");
  io::ReadOptions o;
  o.columns = "_ x y z";
  io::Scan s = io::read_scan(p, o);
  ASSERT_EQ(s.cloud.size(), 1u);
  EXPECT_EQ(s.cloud.dropped_nonfinite, 1u);
  EXPECT_DOUBLE_EQ(s.cloud.world(0)[0], 1);
  EXPECT_TRUE(s.cloud.attributes().empty());
}

TEST(Text, ColumnMapWithoutXyzIsRefused) {
  rt_test::TempDir tmp;
  std::string p = rt_test::write(tmp.file("s.xyz"), "1 2 3\n");
  io::ReadOptions o;
  o.columns = "a b c";
  EXPECT_THROW(io::read_scan(p, o), InputError);
}
