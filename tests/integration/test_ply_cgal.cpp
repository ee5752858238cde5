// reconstructed.ply read by a second, independent reader: CGAL's read_PLY (CGAL headers
// stay in this one test file).
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/IO/read_ply_points.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "pipeline/io/readers.hpp"

TEST(Exports, ReconstructedPlyReadsBackInCgalWithTheSameCount) {
  char tmpl[] = "/tmp/roomtrace-ply-XXXXXX";
  const std::string dir = mkdtemp(tmpl), bin = ROOMTRACE_BIN;
  ASSERT_EQ(std::system((bin + " synth --preset office --seed 6 --step 0.3 --cell 0.1 -o " + dir + " > /dev/null 2>&1").c_str()), 0);
  ASSERT_EQ(std::system((bin + " reconstruct --manifest " + dir + "/scans.json -o " + dir + "/out > /dev/null 2>&1").c_str()), 0);
  const std::string ply = dir + "/out/reconstructed.ply";
  roomtrace::io::Scan ours = roomtrace::io::read_scan(ply);
  using K = CGAL::Exact_predicates_inexact_constructions_kernel;
  std::vector<K::Point_3> pts;
  std::ifstream in(ply, std::ios::binary);
  ASSERT_TRUE(CGAL::IO::read_PLY(in, std::back_inserter(pts)));
  EXPECT_GT(ours.cloud.size(), 1000u);
  EXPECT_EQ(pts.size(), ours.cloud.size());
  // Same coordinates, point by point (world frame; ours stores them as offset + float).
  for (std::size_t i = 0; i < pts.size(); i += 997) {
    const auto w = ours.cloud.world(i);
    EXPECT_NEAR(pts[i].x(), w[0], 1e-5);
    EXPECT_NEAR(pts[i].z(), w[2], 1e-5);
  }
  std::filesystem::remove_all(dir);
}
