// E57: the third-party files in ../shared/data/e57 (skipped when absent), our writer read
// back by our reader and by web-e57, and every kind of damaged file refused in one line.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "pipeline/core/error.hpp"
#include "pipeline/io/e57_format.hpp"
#include "pipeline/io/e57_writer.hpp"
#include "pipeline/io/manifest.hpp"
#include "pipeline/io/readers.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;
namespace fs = std::filesystem;

namespace {

std::string e57_data() { return rt_test::shared_data() + "/e57"; }

// Every scan of an E57, zero-point scans included (read_scans drops those).
std::vector<io::Scan> read_all(const std::string& path, const io::ReadOptions& o = {}) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) throw std::runtime_error("cannot open " + path);
  try {
    auto v = io::read_e57(f, path, o);
    std::fclose(f);
    return v;
  } catch (...) {
    std::fclose(f);
    throw;
  }
}
std::size_t total(const std::vector<io::Scan>& v) {
  std::size_t n = 0;
  for (auto& s : v) n += s.cloud.size();
  return n;
}
std::string error_of(const std::string& path) {
  try {
    read_all(path);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}
void expect_point(const io::Scan& s, std::size_t i, double x, double y, double z, double tol = 2e-6) {
  ASSERT_LT(i, s.cloud.size());
  const Vec3d w = s.cloud.world(i);
  EXPECT_NEAR(w[0], x, tol) << i;
  EXPECT_NEAR(w[1], y, tol) << i;
  EXPECT_NEAR(w[2], z, tol) << i;
}
void expect_rgb(const io::Scan& s, std::size_t i, float r, float g, float b) {
  const Attribute* a = s.cloud.find("rgb");
  ASSERT_NE(a, nullptr);
  EXPECT_NEAR(a->data[3 * i], r, 1e-3);
  EXPECT_NEAR(a->data[3 * i + 1], g, 1e-3);
  EXPECT_NEAR(a->data[3 * i + 2], b, 1e-3);
}

std::string slurp(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

// The file's logical bytes (pages without checksums) and back, so a test can damage the
// content and still have valid checksums.
std::string unpage(const std::string& phys) {
  std::string out;
  for (std::size_t p = 0; p + io::e57::kPage <= phys.size(); p += io::e57::kPage) out.append(phys, p, io::e57::kLogical);
  return out;
}
std::string repage(const std::string& logical) {
  std::string out;
  for (std::size_t p = 0; p < logical.size(); p += io::e57::kLogical) {
    std::string page = logical.substr(p, io::e57::kLogical);
    page.resize(io::e57::kLogical, '\0');
    const std::uint32_t c = __builtin_bswap32(io::e57::crc32c(page.data(), page.size()));
    page.append(reinterpret_cast<const char*>(&c), 4);
    out += page;
  }
  return out;
}
std::string replace_once(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) s.replace(at, from.size(), to);
  return s;
}

// A scanner-style scan: a grid of rays around `origin`, a few of them lost (no return).
struct Synthetic {
  PointCloud cloud;
  int rows = 0;
  std::size_t lost = 0;
};
Synthetic grid_scan(const Vec3d& origin, int cols, int rows, unsigned seed) {
  Synthetic s;
  s.rows = rows;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  s.cloud.set_offset({std::round(origin[0]), std::round(origin[1]), std::round(origin[2])});
  Attribute& inten = s.cloud.attribute("intensity");
  Attribute& row = s.cloud.attribute("row_index");
  Attribute& col = s.cloud.attribute("column_index");
  for (int c = 0; c < cols; ++c)
    for (int r = 0; r < rows; ++r) {
      if (u(rng) < 0.1) {
        ++s.lost;
        continue;
      }
      const double az = -M_PI + 2 * M_PI * (c + 0.5) / cols, el = -0.7 + 1.7 * r / std::max(1, rows - 1), rng_m = 1 + 9 * u(rng);
      s.cloud.add_world(origin[0] + rng_m * std::cos(el) * std::cos(az), origin[1] + rng_m * std::cos(el) * std::sin(az),
                        origin[2] + rng_m * std::sin(el));
      inten.data.push_back(static_cast<float>(u(rng)));
      row.data.push_back(static_cast<float>(r));
      col.data.push_back(static_cast<float>(c));
    }
  s.cloud.origin = origin;
  return s;
}

}  // namespace

// ----- third-party files: counts and first points as the README of ../shared/data/e57 -----

TEST(E57Files, CartesianDoubleAndScaledIntegerBunnies) {
  RT_REQUIRE_SHARED_DATA();
  for (const char* f : {"bunnyDouble.e57", "bunnyInt32.e57"}) {
    auto v = read_all(e57_data() + "/libe57format/" + f);
    ASSERT_EQ(v.size(), 1u) << f;
    EXPECT_EQ(v[0].cloud.size(), 30571u) << f;
    expect_point(v[0], 0, -0.07063, 0.04015, 0.001226, 1e-5);
  }
}

TEST(E57Files, ColouredCubesFloatAndDouble) {
  RT_REQUIRE_SHARED_DATA();
  for (const char* f : {"ColouredCubeDouble.e57", "ColouredCubeFloat.e57"}) {
    auto v = read_all(e57_data() + "/libe57format/" + f);
    ASSERT_EQ(total(v), 7680u) << f;
    expect_point(v[0], 0, -0.5, -0.499056, 0.071363, 1e-6);
    expect_rgb(v[0], 0, 0, 0, 255);
  }
}

TEST(E57Files, FileWithoutImages2DIsRead) {
  RT_REQUIRE_SHARED_DATA();
  EXPECT_EQ(total(read_all(e57_data() + "/libe57format/ColourRepresentation.e57")), 153u);
}

TEST(E57Files, FilesWithoutPoints) {
  RT_REQUIRE_SHARED_DATA();
  for (const char* f : {"ZeroPoints.e57", "empty.e57", "PinholeImageWithDistortionParameters.e57"})
    EXPECT_EQ(total(read_all(e57_data() + "/libe57format/" + f)), 0u) << f;
  // As a job input a file without points is refused, not an empty job.
  try {
    io::read_scans(e57_data() + "/libe57format/ZeroPoints.e57");
    ADD_FAILURE() << "no throw";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("no valid points"), std::string::npos) << e.what();
  }
}

TEST(E57Files, InvalidFilesAreRefusedNamingFileAndOffset) {
  RT_REQUIRE_SHARED_DATA();
  for (const char* f : {"ZeroPointsInvalid.e57", "InvalidCVHeader.e57", "bad-crc.e57"}) {
    const std::string p = e57_data() + "/libe57format/" + f, e = error_of(p);
    EXPECT_NE(e.find(p + ": byte "), std::string::npos) << f << ": " << e;
  }
  EXPECT_NE(error_of(e57_data() + "/libe57format/bad-crc.e57").find("checksum"), std::string::npos);
  EXPECT_NE(error_of(e57_data() + "/libe57format/InvalidCVHeader.e57").find("section"), std::string::npos);
}

TEST(E57Files, PdalSingleFloatsIntensityColour) {
  RT_REQUIRE_SHARED_DATA();
  auto v = read_all(e57_data() + "/pdal/A4.e57");
  ASSERT_EQ(v.size(), 1u);
  ASSERT_EQ(v[0].cloud.size(), 4u);
  expect_point(v[0], 0, -44.300098, -1.132100, 0.335800);
  expect_point(v[0], 1, -44.506901, -0.886000, 0.328600);
  expect_rgb(v[0], 0, 0, 255, 0);
  EXPECT_NE(v[0].cloud.find("intensity"), nullptr);
  EXPECT_EQ(total(read_all(e57_data() + "/pdal/B2.e57")), 2u);
  EXPECT_EQ(total(read_all(e57_data() + "/pdal/A4_moved.e57")), 4u);
}

TEST(E57Files, PdalTwoScansInOneFile) {
  RT_REQUIRE_SHARED_DATA();
  for (const char* f : {"A_B.e57", "A_merged_B.e57", "A_moved_B.e57"}) {
    auto v = read_all(e57_data() + "/pdal/" + f);
    EXPECT_EQ(total(v), 6u) << f;
  }
  // B's two points come first, then A's four.
  auto ab = read_all(e57_data() + "/pdal/A_B.e57");
  ASSERT_EQ(ab.size(), 2u);
  EXPECT_EQ(ab[0].cloud.size(), 2u);
  EXPECT_EQ(ab[1].cloud.size(), 4u);
  expect_point(ab[1], 0, -44.300098, -1.132100, 0.335800);
  EXPECT_EQ(ab[0].cloud.offset(), ab[1].cloud.offset());  // one shared offset
  auto dd = read_all(e57_data() + "/pdal/A_B_different_dims.e57");
  EXPECT_EQ(total(dd), 2u);
  // Scans are picked by index or guid.
  io::ReadOptions o;
  o.scan = "1";
  auto one = read_all(e57_data() + "/pdal/A_B.e57", o);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].cloud.size(), 4u);
  o.scan = ab[0].e57_guid;
  ASSERT_FALSE(o.scan.empty());
  EXPECT_EQ(read_all(e57_data() + "/pdal/A_B.e57", o)[0].cloud.size(), 2u);
  o.scan = "7";
  EXPECT_THROW(read_all(e57_data() + "/pdal/A_B.e57", o), InputError);
}

// ----- our writer -----

TEST(E57Writer, SphericalScaledIntegersPosesAndInvalidRecordsRoundTrip) {
  rt_test::TempDir tmp;
  Synthetic a = grid_scan({2.5, -1.25, 1.5}, 120, 37, 1), b = grid_scan({-3, 4, 1.2}, 90, 25, 2);
  std::vector<io::E57WriteScan> ws(2);
  ws[0].cloud = &a.cloud, ws[0].name = "a", ws[0].translation = *a.cloud.origin, ws[0].grid_rows = a.rows;
  ws[0].quat_wxyz = {0.6, 0, 0, 0.8};  // a yawed scanner
  ws[1].cloud = &b.cloud, ws[1].name = "b", ws[1].translation = *b.cloud.origin, ws[1].grid_rows = b.rows;
  ws[1].quat_wxyz = {std::sqrt(0.5), 0, std::sqrt(0.5), 0};
  const std::string p = tmp.file("s.e57");
  io::write_e57(p, ws);
  EXPECT_EQ(fs::file_size(p) % 1024, 0u);
  EXPECT_EQ(io::detect_format(p), "e57");
  auto v = io::read_scans(p);
  ASSERT_EQ(v.size(), 2u);
  const Synthetic* src[2] = {&a, &b};
  for (int k = 0; k < 2; ++k) {
    const PointCloud& in = src[k]->cloud;
    const PointCloud& out = v[k].cloud;
    ASSERT_EQ(out.size(), in.size()) << k;
    EXPECT_EQ(v[k].dropped_invalid, src[k]->lost) << k;
    ASSERT_TRUE(out.origin.has_value());
    for (int c = 0; c < 3; ++c) EXPECT_NEAR((*out.origin)[c], (*in.origin)[c], 1e-12);
    EXPECT_EQ(v[k].e57_name, k == 0 ? "a" : "b");
    // Quantisation: range 0.1 mm, angles 1 µrad at up to 10 m, plus float storage.
    double worst = 0, worst_i = 0;
    const Attribute* ii = in.find("intensity");
    const Attribute* io_ = out.find("intensity");
    ASSERT_NE(io_, nullptr);
    for (std::size_t i = 0; i < in.size(); ++i) {
      const Vec3d p0 = in.world(i), p1 = out.world(i);
      worst = std::max(worst, std::hypot(p0[0] - p1[0], p0[1] - p1[1], p0[2] - p1[2]));
      worst_i = std::max(worst_i, std::fabs(double(ii->data[i]) - io_->data[i]));
    }
    EXPECT_LT(worst, 1e-4) << k;
    EXPECT_LT(worst_i, 1.0 / 65535) << k;
    const Attribute* r = out.find("row_index");
    ASSERT_NE(r, nullptr);
    EXPECT_EQ(r->data, in.find("row_index")->data);
    EXPECT_EQ(out.find("column_index")->data, in.find("column_index")->data);
  }
}

TEST(E57Writer, CartesianFloatIsExactAndManyPacketsAndOddWidths) {
  rt_test::TempDir tmp;
  PointCloud c;
  c.set_offset({100, 200, 10});
  Attribute& rgb = c.attribute("rgb", 3);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-20, 20);
  for (int i = 0; i < 50000; ++i) {  // several packets of 64 KiB
    c.add_world(100 + u(rng), 200 + u(rng), 10 + u(rng));
    for (int ch = 0; ch < 3; ++ch) rgb.data.push_back(static_cast<float>((i * (ch + 3)) % 256));
  }
  for (auto coords : {io::E57WriteOptions::Coords::cartesian_float, io::E57WriteOptions::Coords::cartesian_double}) {
    io::E57WriteOptions o;
    o.coords = coords;
    io::E57WriteScan w;
    w.cloud = &c;
    w.pose = false;
    io::write_e57(tmp.file("c.e57"), {w}, o);
    io::Scan s = io::read_scan(tmp.file("c.e57"));
    ASSERT_EQ(s.cloud.size(), c.size());
    EXPECT_FALSE(s.cloud.origin.has_value());  // no pose, cartesian: the scanner position is unknown
    for (std::size_t i = 0; i < c.size(); i += 97) {
      const Vec3d p0 = c.world(i), p1 = s.cloud.world(i);
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(p0[k], p1[k], 1e-5) << i;
    }
    EXPECT_EQ(s.cloud.find("rgb")->data, rgb.data);
  }
  // Odd bit widths (range 17 bits, angles 22 bits, intensity 5 bits) with a translation-only pose.
  Synthetic g = grid_scan({0.3, 0.2, 0.1}, 200, 50, 9);
  io::E57WriteOptions o;
  o.range_step = 1e-3, o.angle_step = 2e-6, o.intensity_bits = 5;
  io::E57WriteScan w;
  w.cloud = &g.cloud, w.translation = *g.cloud.origin, w.grid_rows = g.rows;
  io::write_e57(tmp.file("g.e57"), {w}, o);
  io::Scan s = io::read_scan(tmp.file("g.e57"));
  ASSERT_EQ(s.cloud.size(), g.cloud.size());
  EXPECT_EQ(s.dropped_invalid, g.lost);
  for (std::size_t i = 0; i < g.cloud.size(); ++i) {
    const Vec3d p0 = g.cloud.world(i), p1 = s.cloud.world(i);
    ASSERT_LT(std::hypot(p0[0] - p1[0], p0[1] - p1[1], p0[2] - p1[2]), 1e-3) << i;
    ASSERT_NEAR(s.cloud.find("intensity")->data[i], g.cloud.find("intensity")->data[i], 0.5 / 31 + 1e-6) << i;
  }
}

// The independent reader (web-e57, pinned in tools/) sees every point we wrote where our reader does.
TEST(E57Writer, WebE57ReadsEveryPointAsWeDo) {
  const std::string tools = std::string(ROOMTRACE_TEST_DATA) + "/../../tools";
  ASSERT_TRUE(fs::is_directory(tools + "/node_modules/web-e57")) << "run deploy/install-deps.sh (it installs web-e57)";
  rt_test::TempDir tmp;
  Synthetic a = grid_scan({1.5, 2.5, 1.4}, 180, 60, 3), b = grid_scan({-2, 0.5, 1.6}, 150, 40, 4);
  std::vector<io::E57WriteScan> ws(2);
  ws[0].cloud = &a.cloud, ws[0].name = "a", ws[0].translation = *a.cloud.origin, ws[0].grid_rows = a.rows;
  ws[0].quat_wxyz = {std::cos(0.35), 0, 0, std::sin(0.35)};
  ws[1].cloud = &b.cloud, ws[1].name = "b", ws[1].translation = *b.cloud.origin, ws[1].grid_rows = b.rows;
  ws[1].quat_wxyz = {std::cos(-1.1), 0, 0, std::sin(-1.1)};
  const std::string p = tmp.file("w.e57"), xyz = tmp.file("w.xyz");
  io::write_e57(p, ws);
  const std::string cmd = "node --experimental-wasm-modules --no-warnings " + tools + "/e57_to_xyz.mjs " + p + " > " + xyz;
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  auto ours = io::read_scans(p);
  std::ifstream in(xyz);
  std::string line;
  std::size_t n = 0;
  double worst = 0;
  for (auto& s : ours)
    for (std::size_t i = 0; i < s.cloud.size(); ++i) {
      ASSERT_TRUE(std::getline(in, line)) << "web-e57 has fewer points: " << n;
      std::istringstream ls(line);
      double x, y, z;
      ASSERT_TRUE(ls >> x >> y >> z) << line;
      const Vec3d w = s.cloud.world(i);
      worst = std::max({worst, std::fabs(w[0] - x), std::fabs(w[1] - y), std::fabs(w[2] - z)});
      ++n;
    }
  EXPECT_FALSE(std::getline(in, line)) << "web-e57 has more points than our " << n;
  EXPECT_EQ(n, a.cloud.size() + b.cloud.size());
  EXPECT_LT(worst, 2e-6);  // float storage of our cloud around its offset
}

// ----- damaged files -----

TEST(E57Invalid, EachDamageIsOneLineNamingFileAndPlace) {
  rt_test::TempDir tmp;
  Synthetic g = grid_scan({1, 2, 1.5}, 100, 40, 7);
  io::E57WriteScan w;
  w.cloud = &g.cloud, w.name = "s", w.translation = *g.cloud.origin, w.grid_rows = g.rows;
  w.quat_wxyz = {0.6, 0, 0, 0.8};
  const std::string good = tmp.file("good.e57");
  io::write_e57(good, {w});
  const std::string phys = slurp(good), logical = unpage(phys);
  ASSERT_EQ(io::read_scans(good)[0].cloud.size(), g.cloud.size());
  auto check = [&](const std::string& name, const std::string& bytes, const std::string& want) {
    const std::string p = rt_test::write(tmp.file(name), bytes), e = error_of(p);
    EXPECT_NE(e.find(p + ": "), std::string::npos) << name << ": " << e;
    EXPECT_NE(e.find(want), std::string::npos) << name << ": " << e;
    EXPECT_EQ(e.find('\n'), std::string::npos) << name << ": " << e;
  };
  for (std::size_t cut : {std::size_t(0), std::size_t(7), std::size_t(40), std::size_t(1024), phys.size() / 2, phys.size() - 1024}) {
    std::string b = phys.substr(0, cut);
    const std::string p = rt_test::write(tmp.file("cut.e57"), b);
    EXPECT_NE(error_of(p), "") << cut;
  }
  check("trunc.e57", phys.substr(0, phys.size() - 1024), "truncated");
  std::string page = logical;
  page[40] = 0, page[41] = 8;  // 2048-byte pages
  check("page.e57", repage(page), "page size 2048");
  std::string crc = phys;
  crc[1024 + 100] ^= 0x40;
  check("crc.e57", crc, "byte 1024: page 1: CRC-32C checksum mismatch");
  check("xml.e57", repage(replace_once(logical, "</e57Root>", "</e57Rooo>")), "XML section is not well formed");
  check("type.e57", repage(replace_once(logical, "type=\"ScaledInteger\"", "type=\"ScaledIntegar\"")),
        "XML /data3D/0/points/prototype/sphericalRange: unknown field type 'ScaledIntegar'");
  check("quat.e57", repage(replace_once(logical, "0.80000000000000004", "0.90000000000000004")),
        "XML /data3D/0/pose/rotation: rotation quaternion has norm 1.08");
  // The first packet's first bytestream claims 65535 bytes.
  std::string bs = logical;
  const std::size_t pkt = 48 + 32;
  ASSERT_EQ(bs[pkt], 1);  // a data packet
  bs[pkt + 6] = '\xff', bs[pkt + 7] = '\xff';
  check("bytestream.e57", repage(bs), "longer than the packet");
  // recordCount far above what the section holds: refused before any allocation.
  const std::string n = std::to_string(g.cloud.size() + g.lost);
  check("count.e57", repage(replace_once(logical, "recordCount=\"" + n + "\"", "recordCount=\"" + std::string(n.size(), '9') + "\"")),
        "XML /data3D/0/points claims " + std::string(n.size(), '9') + " records");
  // A section shorter than its packets.
  std::string short_sec = logical;
  std::uint64_t sec_len;
  std::memcpy(&sec_len, logical.data() + 48 + 8, 8);
  sec_len -= 4;
  std::memcpy(short_sec.data() + 48 + 8, &sec_len, 8);
  check("short.e57", repage(short_sec), "runs past the end of its section");
}

// ----- manifests -----

TEST(E57Manifest, SelectsScansAndOverridesAPose) {
  rt_test::TempDir tmp;
  Synthetic a = grid_scan({1, 1, 1.5}, 60, 20, 11), b = grid_scan({4, 1, 1.5}, 60, 20, 12);
  std::vector<io::E57WriteScan> ws(2);
  ws[0].cloud = &a.cloud, ws[0].name = "a", ws[0].guid = "{guid-a}", ws[0].translation = *a.cloud.origin;
  ws[1].cloud = &b.cloud, ws[1].name = "b", ws[1].guid = "{guid-b}", ws[1].translation = *b.cloud.origin;
  io::write_e57(tmp.file("two.e57"), ws);
  rt_test::write(tmp.file("all.json"), R"({"scans": [{"file": "two.e57"}]})");
  auto all = io::read_inputs({}, std::make_unique<io::Manifest>(io::load_manifest(tmp.file("all.json"))).get());
  ASSERT_EQ(all.size(), 2u);
  EXPECT_NEAR((*all[1].cloud.origin)[0], 4, 1e-12);
  rt_test::write(tmp.file("pick.json"), R"({"scans": [{"file": "two.e57", "scan": "{guid-b}"}, {"file": "two.e57", "scan": 0}]})");
  auto pick = io::read_inputs({}, std::make_unique<io::Manifest>(io::load_manifest(tmp.file("pick.json"))).get());
  ASSERT_EQ(pick.size(), 2u);
  EXPECT_EQ(pick[0].e57_name, "b");
  EXPECT_EQ(pick[1].e57_name, "a");
  EXPECT_EQ(pick[0].cloud.size(), b.cloud.size());
  // A manifest pose replaces the file's: scan a moved by +10 m in x and turned 180° about z.
  rt_test::write(tmp.file("pose.json"),
                 R"({"scans": [{"file": "two.e57", "scan": 0, "pose": {"position": [11, 1, 1.5], "rotation_quat_wxyz": [0, 0, 0, 1]}}]})");
  auto moved = io::read_inputs({}, std::make_unique<io::Manifest>(io::load_manifest(tmp.file("pose.json"))).get());
  ASSERT_EQ(moved.size(), 1u);
  EXPECT_NEAR((*moved[0].cloud.origin)[0], 11, 1e-9);
  for (std::size_t i = 0; i < a.cloud.size(); i += 13) {
    const Vec3d p0 = a.cloud.world(i), p1 = moved[0].cloud.world(i);
    EXPECT_NEAR(p1[0], 11 - (p0[0] - 1), 2e-4);
    EXPECT_NEAR(p1[1], 1 - (p0[1] - 1), 2e-4);
    EXPECT_NEAR(p1[2], p0[2], 2e-4);
  }
  rt_test::write(tmp.file("bad.json"), R"({"scans": [{"file": "two.e57", "pose": {"position": [1, 1, 1]}}]})");
  EXPECT_THROW(io::read_inputs({}, std::make_unique<io::Manifest>(io::load_manifest(tmp.file("bad.json"))).get()), InputError);
  rt_test::write(tmp.file("note57.json"), R"({"scans": [{"file": "x.xyz", "scan": 0}]})");
  rt_test::write(tmp.file("x.xyz"), "1 2 3\n");
  EXPECT_THROW(io::read_inputs({}, std::make_unique<io::Manifest>(io::load_manifest(tmp.file("note57.json"))).get()), InputError);
}

// Streamed (ReadOptions::on_points, as a job's spill reads): a two-scan file's points come in
// windows of at most 65,536 records, each scan's marked by on_scan, the same floats as a whole
// read, and the scans come back holding none of them (their count in `streamed`).
TEST(E57Stream, ScansComeInWindowsMarkedPerScanAndAreNotHeld) {
  rt_test::TempDir tmp;
  Synthetic a = grid_scan({1, 1, 1.5}, 400, 300, 21), b = grid_scan({4, 2, 1.4}, 350, 250, 22);
  std::vector<io::E57WriteScan> ws(2);
  ws[0].cloud = &a.cloud, ws[0].translation = *a.cloud.origin, ws[0].grid_rows = a.rows;
  ws[1].cloud = &b.cloud, ws[1].translation = *b.cloud.origin, ws[1].grid_rows = b.rows;
  const std::string p = tmp.file("two.e57");
  io::write_e57(p, ws);
  const auto whole = io::read_scans(p);
  ASSERT_EQ(whole.size(), 2u);
  io::ReadOptions o;
  std::vector<std::vector<float>> got;  // per scan, re-based to the whole read's offset
  std::size_t windows = 0, widest = 0;
  o.on_scan = [&] { got.emplace_back(); };
  o.on_points = [&](const float* xyz, std::size_t n, const Vec3d& at) {
    ASSERT_FALSE(got.empty());
    ++windows, widest = std::max(widest, n);
    const Vec3d& w = whole[got.size() - 1].cloud.offset();
    for (std::size_t i = 0; i < 3 * n; ++i) got.back().push_back(static_cast<float>(xyz[i] + (at[i % 3] - w[i % 3])));
  };
  const auto streamed = io::read_scans(p, o);
  ASSERT_EQ(streamed.size(), 2u);
  ASSERT_EQ(got.size(), 2u);
  for (int k = 0; k < 2; ++k) {
    EXPECT_TRUE(streamed[k].cloud.empty()) << k;
    EXPECT_EQ(streamed[k].cloud.streamed, whole[k].cloud.size()) << k;
    EXPECT_EQ(streamed[k].dropped_invalid, whole[k].dropped_invalid) << k;
    EXPECT_EQ(got[k], whole[k].cloud.xyz()) << k;
    EXPECT_EQ(streamed[k].cloud.origin, whole[k].cloud.origin) << k;
  }
  EXPECT_LE(widest, 65536u);
  EXPECT_GE(windows, (a.cloud.size() + b.cloud.size()) / 65536);
}
