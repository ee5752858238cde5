#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iterator>

#include "pipeline/io/ply_writer.hpp"
#include "pipeline/io/readers.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;
using rt_test::put;

namespace {
// A PLY with a face element before the vertices, properties in an unusual order and type mix.
std::string make_ply(const std::string& fmt, int n) {
  const bool be = fmt == "binary_big_endian";
  std::string s = "ply\nformat " + fmt + " 1.0\ncomment test\nobj_info x\n"
                  "element face 2\nproperty list uchar int vertex_indices\n"
                  "element vertex " + std::to_string(n) + "\n"
                  "property uchar red\nproperty double z\nproperty short extra\nproperty float x\n"
                  "property uchar green\nproperty int y\nproperty uchar blue\nproperty float scalar_Intensity\n"
                  "end_header\n";
  if (fmt == "ascii") {
    s += "3 0 1 2\n4 0 1 2 3\n";
    for (int i = 0; i < n; ++i)
      s += std::to_string(i % 256) + " " + std::to_string(0.5 * i) + " " + std::to_string(-i) + " " +
           std::to_string(i * 0.25) + " 7 " + std::to_string(2 * i) + " 9 " + std::to_string(i * 0.125) + "\n";
    return s;
  }
  for (int f = 0; f < 2; ++f) {
    put<std::uint8_t>(s, 3 + f);
    for (int k = 0; k < 3 + f; ++k) put<std::int32_t>(s, k, be);
  }
  for (int i = 0; i < n; ++i) {
    put<std::uint8_t>(s, i % 256);
    put<double>(s, 0.5 * i, be);
    put<std::int16_t>(s, -i, be);
    put<float>(s, i * 0.25f, be);
    put<std::uint8_t>(s, 7);
    put<std::int32_t>(s, 2 * i, be);
    put<std::uint8_t>(s, 9);
    put<float>(s, i * 0.125f, be);
  }
  return s;
}
}  // namespace

class PlyFormats : public ::testing::TestWithParam<std::string> {};

TEST_P(PlyFormats, ReadsAnyPropertyOrderAndTypeAndKeepsExtras) {
  rt_test::TempDir tmp;
  const int n = 300;
  std::string path = rt_test::write(tmp.file("t.ply"), make_ply(GetParam(), n));
  io::Scan s = io::read_scan(path);
  EXPECT_EQ(s.format, "ply");
  ASSERT_EQ(s.cloud.size(), static_cast<std::size_t>(n));
  for (int i : {0, 1, 150, n - 1}) {
    Vec3d w = s.cloud.world(i);
    EXPECT_NEAR(w[0], i * 0.25, 1e-5);
    EXPECT_NEAR(w[1], 2.0 * i, 1e-5);
    EXPECT_NEAR(w[2], 0.5 * i, 1e-5);
    const Attribute* rgb = s.cloud.find("rgb");
    ASSERT_NE(rgb, nullptr);
    EXPECT_EQ(rgb->components, 3);
    EXPECT_EQ(rgb->data[3 * i], i % 256);
    EXPECT_EQ(rgb->data[3 * i + 1], 7);
    EXPECT_EQ(rgb->data[3 * i + 2], 9);
    ASSERT_NE(s.cloud.find("extra"), nullptr);
    EXPECT_EQ(s.cloud.find("extra")->data[i], -i);
    ASSERT_NE(s.cloud.find("intensity"), nullptr);
    EXPECT_NEAR(s.cloud.find("intensity")->data[i], i * 0.125, 1e-6);
  }
}
INSTANTIATE_TEST_SUITE_P(All, PlyFormats, ::testing::Values("ascii", "binary_little_endian", "binary_big_endian"));

TEST(Ply, DropsNaNAndInfPointsAndCountsThem) {
  rt_test::TempDir tmp;
  std::string path = rt_test::write(tmp.file("nan.ply"),
      "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
      "1 2 3\nnan 0 0\n0 inf 0\n4 5 6\n");
  io::Scan s = io::read_scan(path);
  EXPECT_EQ(s.cloud.size(), 2u);
  EXPECT_EQ(s.cloud.dropped_nonfinite, 2u);
  ASSERT_EQ(s.warnings.size(), 1u);
  EXPECT_NE(s.warnings[0].find("dropped 2 points"), std::string::npos);
}

TEST(Ply, WriterRoundTripsBinaryAndAscii) {
  rt_test::TempDir tmp;
  PointCloud c;
  c.set_offset({0, 0, 0});
  for (int i = 0; i < 1000; ++i) c.add_world(i * 0.001, -i * 0.002, 1.5);
  auto& lab = c.attribute("label");
  auto& rgb = c.attribute("rgb", 3);
  for (int i = 0; i < 1000; ++i) lab.data[i] = static_cast<float>(i % 7), rgb.data[3 * i] = 200;
  for (bool binary : {true, false}) {
    std::string p = tmp.file(binary ? "b.ply" : "a.ply");
    io::write_ply(p, c, {.binary = binary});
    io::Scan s = io::read_scan(p);
    ASSERT_EQ(s.cloud.size(), 1000u);
    EXPECT_NEAR(s.cloud.world(999)[1], -1.998, 1e-6);
    EXPECT_EQ(s.cloud.find("label")->data[13], 6);
    EXPECT_EQ(s.cloud.find("rgb")->data[3 * 5], 200);
  }
}

TEST(Ply, StreamedWriterPatchesTheCountAndMatchesTheWholeCloudWriter) {
  rt_test::TempDir tmp;
  PointCloud c;
  c.set_offset({0, 0, 0});
  for (int i = 0; i < 123457; ++i) c.add_world(i * 0.001, 2.0, -i * 0.0005);
  auto& lab = c.attribute("label");
  auto& val = c.attribute("weight");
  for (int i = 0; i < 123457; ++i) lab.data[i] = static_cast<float>(i % 3), val.data[i] = 0.25f * i;
  io::write_ply(tmp.file("whole.ply"), c);
  const std::size_t n = io::write_ply_streamed(tmp.file("streamed.ply"), c.offset(), {{"label", io::PlyColumn::i32}, {"weight", io::PlyColumn::f32}}, [&](io::PlyPointSink& out) {
    for (std::size_t i = 0; i < c.size(); ++i) {
      const float v[2] = {lab.data[i], val.data[i]};
      out.add(c.world(i), v);
    }
  });
  EXPECT_EQ(n, c.size());
  io::Scan a = io::read_scan(tmp.file("whole.ply")), b = io::read_scan(tmp.file("streamed.ply"));
  ASSERT_EQ(b.cloud.size(), 123457u);
  EXPECT_EQ(a.cloud.xyz(), b.cloud.xyz());
  EXPECT_EQ(a.cloud.find("label")->data, b.cloud.find("label")->data);
  EXPECT_EQ(a.cloud.find("weight")->data, b.cloud.find("weight")->data);
  // Nothing written: a header promising no points, not the placeholder's.
  io::write_ply_streamed(tmp.file("empty.ply"), {0, 0, 0}, {{"label", io::PlyColumn::u8}}, [](io::PlyPointSink&) {});
  std::ifstream f(tmp.file("empty.ply"));
  std::string text((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("\nelement vertex 0\ncomment"), std::string::npos);
  EXPECT_EQ(text.substr(text.size() - 11), "end_header\n");
}

// The reconstructed cloud's columns: uchar label and source, ushort surface, 16 bytes a point
// after float xyz; read back as written, and a value the type cannot hold is refused.
TEST(Ply, StreamedWriterSmallIntegerColumnsTakeTheirBytesAndReadBack) {
  rt_test::TempDir tmp;
  const std::vector<io::PlyColumn> cols = {{"label", io::PlyColumn::u8}, {"surface", io::PlyColumn::u16}, {"source", io::PlyColumn::u8}};
  const std::size_t n = io::write_ply_streamed(tmp.file("s.ply"), {10, 20, 0}, cols, [&](io::PlyPointSink& out) {
    EXPECT_EQ(out.record_bytes(), 16u);
    for (int i = 0; i < 1000; ++i) {
      const float v[3] = {static_cast<float>(i % 3), static_cast<float>(i * 60), static_cast<float>(i % 2)};
      out.add({10 + i * 0.01, 20.0, 1.5}, v);
    }
  });
  EXPECT_EQ(n, 1000u);
  std::ifstream f(tmp.file("s.ply"), std::ios::binary);
  const std::string text((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("property uchar label\nproperty ushort surface\nproperty uchar source\nend_header\n"), std::string::npos);
  EXPECT_EQ(text.size() - (text.find("end_header\n") + 11), 16u * 1000);
  io::Scan s = io::read_scan(tmp.file("s.ply"));
  ASSERT_EQ(s.cloud.size(), 1000u);
  EXPECT_NEAR(s.cloud.world(999)[0], 19.99, 1e-5);
  EXPECT_EQ(s.cloud.find("label")->data[998], 2);
  EXPECT_EQ(s.cloud.find("surface")->data[999], 59940);
  EXPECT_EQ(s.cloud.find("source")->data[999], 1);
  EXPECT_THROW(io::write_ply_streamed(tmp.file("bad.ply"), {0, 0, 0}, cols, [&](io::PlyPointSink& out) {
    const float v[3] = {0, 70000, 0};
    out.add({0, 0, 0}, v);
  }), std::runtime_error);  // "…/bad.ply: PLY column surface: 70000 does not fit its type"
}

// Streamed (ReadOptions::on_points), a binary PLY comes in windows of about 1 MiB of the
// file, the same floats the whole read gives, and the scan keeps none of them.
TEST(Ply, StreamedReadHandsOnWindowsAndKeepsNoPoints) {
  rt_test::TempDir tmp;
  PointCloud c;
  for (int i = 0; i < 200000; ++i) c.add_world(500 + i * 0.001, 2.0, -i * 0.0005);
  c.attribute("intensity");
  io::write_ply(tmp.file("w.ply"), c);
  const io::Scan whole = io::read_scan(tmp.file("w.ply"));
  std::vector<float> got;
  std::size_t windows = 0, largest = 0;
  io::ReadOptions o;
  o.on_points = [&](const float* xyz, std::size_t n, const Vec3d& at) {
    EXPECT_EQ(at, whole.cloud.offset());
    got.insert(got.end(), xyz, xyz + 3 * n), ++windows, largest = std::max(largest, n);
  };
  const io::Scan s = io::read_scan(tmp.file("w.ply"), o);
  EXPECT_TRUE(s.cloud.empty());
  EXPECT_EQ(s.cloud.streamed, 200000u);
  EXPECT_EQ(got, whole.cloud.xyz());
  EXPECT_GT(windows, 3u);
  EXPECT_LE(largest * 16, (1u << 20) + 16);  // 16-byte records: x y z intensity
}

TEST(Ply, WriterKeepsMillimetresOfGeoreferencedClouds) {
  rt_test::TempDir tmp;
  PointCloud c;
  c.add_world(512345.678, 5401234.567, 312.001);
  io::write_ply(tmp.file("g.ply"), c);
  io::Scan s = io::read_scan(tmp.file("g.ply"));
  EXPECT_NEAR(s.cloud.world(0)[0], 512345.678, 1e-3);
  EXPECT_NEAR(s.cloud.world(0)[1], 5401234.567, 1e-3);
}

TEST(Ply, DetectsByContentWhateverTheExtension) {
  rt_test::TempDir tmp;
  std::string p = rt_test::write(tmp.file("scan.dat"), make_ply("binary_little_endian", 3));
  EXPECT_EQ(io::detect_format(p), "ply");
  EXPECT_EQ(io::read_scan(p).cloud.size(), 3u);
}
