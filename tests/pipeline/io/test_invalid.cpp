// Every fixture in tests/data/invalid/ must give one clear line naming the file and the problem.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include "pipeline/core/error.hpp"
#include "pipeline/io/readers.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;

namespace {
struct Case {
  const char* file;
  const char* expect;  // substring of the error
};
void PrintTo(const Case& c, std::ostream* os) { *os << c.file; }
const Case kCases[] = {
    {"ply_truncated_binary.ply", "truncated: header promises 10 vertices"},
    {"ply_more_points_than_body.ply", "line 9: truncated: header promises 5 vertices, file has 2"},
    {"ply_unknown_type.ply", "line 4: unknown property type 'float128'"},
    {"ply_empty.ply", "empty file"},
    {"ply_no_xyz.ply", "vertex element lacks x, y or z"},
    {"ply_bad_format.ply", "unknown PLY format 'binary_middle_endian'"},
    {"ply_no_end_header.ply", "header ends before 'end_header'"},
    {"pcd_truncated_binary.pcd", "truncated: header promises 100 points, file has 2"},
    {"pcd_bad_lzf.pcd", "corrupt LZF data"},
    {"pcd_zip_bomb.pcd", "more than LZF can expand"},
    {"pcd_unknown_type.pcd", "unknown TYPE 'X'"},
    {"pcd_points_mismatch.pcd", "truncated: header promises 3 points, file has 1"},
    {"xyz_not_a_number.xyz", "line 2: not a number in column 2: 'five'"},
    {"xyz_too_few_columns.xyz", "line 2: expected 3 columns, got 2"},
    {"pts_count_mismatch.pts", "count line promises 3 points, file has 2"},
    {"las_truncated.las", "truncated: header promises 50 points, file has 1"},
    {"las_compressed.laz", "LAZ is not supported yet"},
    {"scan.e57", "byte 8: unsupported E57 version 0"},
    {"e57_truncated.e57", "byte 2048: truncated: the header gives 3072 bytes, the file has 2048"},
    {"e57_page_size.e57", "byte 40: page size 2048"},
    {"e57_bad_crc.e57", "byte 1024: page 1: CRC-32C checksum mismatch"},
    {"e57_bad_xml.e57", "XML section is not well formed"},
    {"e57_unknown_type.e57", "XML /data3D/0/points/prototype/sphericalRange: unknown field type 'ScaledIntegar'"},
    {"e57_quaternion.e57", "XML /data3D/0/pose/rotation: rotation quaternion has norm 2, not 1"},
    {"e57_bytestream.e57", "byte 80: data packet's bytestreams (65724 bytes) are longer than the packet"},
    {"e57_count.e57", "XML /data3D/0/points claims 99 records of 78 bits, its section of 284 bytes holds at most 25"},
    {"tdtk_bad_pose.3d", "tdtk_bad_pose.pose: line 1: .pose line has 2 numbers, expected 3"},
};
}  // namespace

class InvalidFixture : public ::testing::TestWithParam<Case> {};

TEST_P(InvalidFixture, RejectedWithAClearOneLineError) {
  const std::string path = std::string(ROOMTRACE_TEST_DATA) + "/invalid/" + GetParam().file;
  try {
    io::read_scan(path);
    FAIL() << path << " was accepted";
  } catch (const InputError& e) {
    std::string msg = e.what();
    const std::string stem = std::filesystem::path(GetParam().file).stem().string();  // the scan or its pose file
    EXPECT_NE(msg.find(stem), std::string::npos) << msg;
    EXPECT_NE(msg.find(GetParam().expect), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  }
}
INSTANTIATE_TEST_SUITE_P(All, InvalidFixture, ::testing::ValuesIn(kCases), [](const auto& info) {
  std::string n = info.param.file;
  for (auto& c : n) if (!isalnum(static_cast<unsigned char>(c))) c = '_';
  return n;
});

TEST(Invalid, TwoGigabyteHeaderLineCostsOneMegabyte) {
  rt_test::TempDir tmp;
  std::string p = tmp.file("huge_line.ply");
  rt_test::write(p, "ply\ncomment ");
  ASSERT_EQ(::truncate(p.c_str(), 2ll << 30), 0);  // sparse: a 2 GB line of zero bytes
  try {
    io::read_scan(p);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("line 2: line longer than 1048576 bytes"), std::string::npos) << e.what();
  }
}

TEST(Invalid, EmptyAndUnknownFiles) {
  rt_test::TempDir tmp;
  EXPECT_THROW(io::read_scan(rt_test::write(tmp.file("e.xyz"), "")), InputError);
  EXPECT_THROW(io::read_scan(rt_test::write(tmp.file("e.bin"), "hello")), InputError);
  EXPECT_THROW(io::read_scan(tmp.file("missing.ply")), InputError);
  EXPECT_THROW(io::read_scan(tmp.path().string()), InputError);  // a folder
}

// Random truncations of a valid binary PLY never crash and never read out of bounds (ASan).
TEST(Invalid, EveryTruncationOfABinaryPlyIsAnError) {
  rt_test::TempDir tmp;
  std::string s = "ply\nformat binary_big_endian 1.0\nelement vertex 20\nproperty double x\nproperty float y\n"
                  "property float z\nproperty list uchar int idx\nend_header\n";
  for (int i = 0; i < 20; ++i) {
    rt_test::put<double>(s, i, true), rt_test::put<float>(s, i, true), rt_test::put<float>(s, i, true);
    rt_test::put<std::uint8_t>(s, 2), rt_test::put<std::int32_t>(s, 1), rt_test::put<std::int32_t>(s, 2);
  }
  ASSERT_EQ(io::read_scan(rt_test::write(tmp.file("ok.ply"), s)).cloud.size(), 20u);
  for (std::size_t cut = 1; cut < s.size(); cut += 7)
    EXPECT_THROW(io::read_scan(rt_test::write(tmp.file("cut.ply"), s.substr(0, cut))), InputError) << cut;
}
