#include <gtest/gtest.h>

#include "pipeline/core/error.hpp"
#include "pipeline/io/manifest.hpp"
#include "pipeline/io/ply_writer.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;

namespace {
void small_ply(const std::string& path, double x) {
  PointCloud c;
  c.set_offset({0, 0, 0});
  c.add_world(x, 0, 0);
  c.add_world(x, 1, 0);
  io::write_ply(path, c);
}
std::string error_of(const std::string& manifest) {
  try {
    io::load_manifest(manifest);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(Manifest, WorldAndScannerFramesWithOriginsAndUnits) {
  rt_test::TempDir tmp;
  small_ply(tmp.file("a.ply"), 100);  // cm
  small_ply(tmp.file("b.ply"), 100);
  rt_test::write(tmp.file("scans.json"), R"({ "units": "cm", "scans": [
    { "file": "a.ply", "origin": [50, 0, 150] },
    { "file": "b.ply", "frame": "scanner",
      "pose": { "position": [400, 200, 140], "rotation_quat_wxyz": [0.7071067811865476, 0, 0, 0.7071067811865476] } } ] })");
  io::Manifest m = io::load_manifest(tmp.file("scans.json"));
  ASSERT_EQ(m.scans.size(), 2u);
  auto scans = io::read_inputs({}, &m);
  ASSERT_EQ(scans.size(), 2u);
  EXPECT_EQ(scans[0].cloud.offset(), scans[1].cloud.offset());  // one shared frame
  EXPECT_NEAR(scans[0].cloud.world(0)[0], 1.0, 1e-6);
  EXPECT_EQ(*scans[0].cloud.origin, (Vec3d{0.5, 0, 1.5}));
  // 90° about z: scanner x (1 m) → world y; plus the position.
  Vec3d w = scans[1].cloud.world(0);
  EXPECT_NEAR(w[0], 4.0, 1e-6);
  EXPECT_NEAR(w[1], 3.0, 1e-6);
  EXPECT_NEAR(w[2], 1.4, 1e-6);
  Vec3d o = *scans[1].cloud.origin;
  EXPECT_NEAR(o[0], 4.0, 1e-9);
  EXPECT_NEAR(o[2], 1.4, 1e-9);
}

TEST(Manifest, ErrorsNameTheFileAndField) {
  const std::string d = std::string(ROOMTRACE_TEST_DATA) + "/invalid/";
  EXPECT_NE(error_of(d + "manifest_bad_origin.json").find("manifest_bad_origin.json: scans[0].origin: expected at most 3 items, got 4"), std::string::npos);
  EXPECT_NE(error_of(d + "manifest_unknown_field.json").find("scans[0].orign: unknown field"), std::string::npos);
  EXPECT_NE(error_of(d + "manifest_not_json.json").find("invalid JSON"), std::string::npos);
  EXPECT_NE(error_of(d + "manifest_not_json.json").find("line 1"), std::string::npos);
  EXPECT_NE(error_of(d + "manifest_number_overflow.json").find("number overflow"), std::string::npos);  // found by fuzz_manifest
  EXPECT_NE(error_of(d + "manifest_scanner_without_pose.json").find("scans[0].pose: required"), std::string::npos);
  EXPECT_NE(error_of(d + "manifest_escape/scans.json").find("scans[0].file: '../../etc/passwd' leaves the manifest's folder"), std::string::npos);
  EXPECT_NE(error_of(d + "manifest_absolute.json").find("is an absolute path"), std::string::npos);
}

TEST(Manifest, SymlinkOutOfTheFolderIsRefused) {
  rt_test::TempDir tmp;
  std::filesystem::create_directory_symlink("/etc", tmp.file("etc"));
  rt_test::write(tmp.file("scans.json"), R"({ "scans": [ { "file": "etc/passwd" } ] })");
  EXPECT_NE(error_of(tmp.file("scans.json")).find("leaves the manifest's folder (through a link)"), std::string::npos);
}

TEST(Manifest, MissingScanFileIsNamed) {
  rt_test::TempDir tmp;
  rt_test::write(tmp.file("scans.json"), R"({ "scans": [ { "file": "gone.ply" } ] })");
  EXPECT_NE(error_of(tmp.file("scans.json")).find("scans[0].file: 'gone.ply' not found"), std::string::npos);
}
