// Every fixture in tests/data/invalid/ must give one clear line naming the file and the problem.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include "pipeline/core/error.hpp"
#include "pipeline/io/manifest.hpp"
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
    {"ply_more_points_than_body.ply", "truncated: header promises 5 vertices (at least 30 bytes) but only 12 bytes follow the header"},
    {"ply_unknown_type.ply", "line 4: unknown property type 'float128'"},
    {"ply_empty.ply", "empty file"},
    {"ply_no_xyz.ply", "vertex element lacks x, y or z"},
    {"ply_bad_format.ply", "unknown PLY format 'binary_middle_endian'"},
    {"ply_no_end_header.ply", "header ends before 'end_header'"},
    {"pcd_truncated_binary.pcd", "truncated: header promises 100 points (1200 bytes) but only 24 bytes follow the header"},
    {"pcd_bad_lzf.pcd", "corrupt LZF data"},
    {"pcd_zip_bomb.pcd", "more than LZF can expand"},
    {"pcd_unknown_type.pcd", "unknown TYPE 'X'"},
    {"pcd_points_mismatch.pcd", "truncated: header promises 3 points (at least 18 bytes) but only 6 bytes follow the header"},
    {"xyz_not_a_number.xyz", "line 2: not a number in column 2: 'five'"},
    {"xyz_too_few_columns.xyz", "line 2: expected 3 columns, got 2"},
    {"pts_count_mismatch.pts", "count line promises 3 points, file has 2"},
    {"las_truncated.las", "truncated: header promises 50 points (1000 bytes) but only 30 bytes follow the header"},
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

// A header promising more points than its file holds is refused from the header alone (the
// job's count pass), naming the file, the count and the bytes, before any body is read.
TEST(Invalid, HeaderCountsPastTheFileAreRefusedByTheCountPass) {
  for (const char* f : {"ply_truncated_binary.ply", "ply_more_points_than_body.ply", "pcd_truncated_binary.pcd", "las_truncated.las"}) {
    const std::string path = std::string(ROOMTRACE_TEST_DATA) + "/invalid/" + f;
    try {
      io::count_inputs({path}, nullptr);
      FAIL() << f << " was counted";
    } catch (const InputError& e) {
      const std::string msg = e.what();
      EXPECT_EQ(msg.rfind(path, 0), 0u) << msg;
      EXPECT_NE(msg.find("truncated: header promises "), std::string::npos) << msg;
      EXPECT_NE(msg.find(" bytes follow the header"), std::string::npos) << msg;
    }
  }
}

// A scan that grows while it is read (or has trailing bytes): the header's count is read, no more.
TEST(Invalid, AScanLongerThanItsHeaderIsReadToTheHeaderCount) {
  rt_test::TempDir tmp;
  std::string s = "ply\nformat binary_little_endian 1.0\nelement vertex 20\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  for (int i = 0; i < 20; ++i) rt_test::put<float>(s, i), rt_test::put<float>(s, 1), rt_test::put<float>(s, 2);
  s += std::string(5000, '\x7f');  // what a writer appended since
  const std::string p = rt_test::write(tmp.file("grown.ply"), s);
  EXPECT_EQ(io::read_scan(p).cloud.size(), 20u);
  const auto c = io::count_inputs({p}, nullptr);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c[0].points, 20u);
  EXPECT_TRUE(c[0].exact);
}

TEST(Invalid, CountPassReadsHeadersAndEstimatesTextScans) {
  rt_test::TempDir tmp;
  std::string ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 1 1\n2 2 2\n";
  std::string xyz;
  for (int i = 0; i < 1000; ++i) xyz += "1.000 2.000 3.000\n";
  const std::string a = rt_test::write(tmp.file("a.ply"), ply), b = rt_test::write(tmp.file("b.xyz"), xyz);
  std::uint64_t bytes = 0;
  io::ReadOptions ro;
  ro.on_bytes = [&](std::uint64_t n) { bytes = n; };
  const auto c = io::count_inputs({a, b}, nullptr, ro);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c[0].points, 3u);
  EXPECT_TRUE(c[0].exact);
  EXPECT_EQ(c[1].points, 1000u);  // 18 000 bytes of 18-byte lines
  EXPECT_FALSE(c[1].exact);
  // Reading reports the bytes read, up to the file's size.
  bytes = 0;
  io::read_scan(a, ro);
  EXPECT_EQ(bytes, ply.size());
}
