// Occlusion reconstruction: a hand-made wall with a hole behind clutter, and generated
// scenes scored by eval (RMS of the filled points to the true surfaces, none in openings).
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/photo.hpp>
#include <random>

#include "pipeline/core/error.hpp"
#include "pipeline/eval/eval.hpp"
#include "pipeline/io/readers.hpp"
#include "pipeline/job/job.hpp"
#include "pipeline/reconstruct/inpaint.hpp"
#include "pipeline/reconstruct/fill_depth.hpp"
#include "pipeline/synth/synth.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;

TEST(Inpaint, FillsOccludedCellsOnThePlaneWithTheMeasuredNoiseAndLeavesOpeningsEmpty) {
  // A 2 x 2 m wall at z = 0 (normal +z), points every 1 cm with 3 mm noise, except an
  // occluded 0.5 m square and a 0.4 m opening.
  OcclusionResult occ;
  SurfaceLabels s;
  s.id = "W", s.kind = "wall", s.normal = {0, 0, 1};
  s.grid = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, 0.02, 100, 100};
  s.labels = Image<std::uint8_t>(100, 100, static_cast<std::uint8_t>(CellLabel::occupied));
  s.depth = Image<float>(100, 100, 0.0f);
  PointCloud pts;
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0, 0.003);
  auto occluded = [](double x, double y) { return x >= 0.5 && x < 1.0 && y >= 0.5 && y < 1.0; };
  auto opening = [](double x, double y) { return x >= 1.4 && x < 1.8 && y >= 1.4 && y < 1.8; };
  for (int i = 0; i < 200; ++i)
    for (int j = 0; j < 200; ++j) {
      const double x = i * 0.01 + 0.005, y = j * 0.01 + 0.005;
      if (!occluded(x, y) && !opening(x, y)) pts.add_world(x, y, noise(rng));
    }
  for (int r = 0; r < 100; ++r)
    for (int c = 0; c < 100; ++c) {
      const double x = (c + 0.5) * 0.02, y = (100 - r - 0.5) * 0.02;
      if (occluded(x, y)) s.labels.at(c, r) = static_cast<std::uint8_t>(CellLabel::occluded);
      if (opening(x, y)) s.labels.at(c, r) = static_cast<std::uint8_t>(CellLabel::opening);
    }
  occ.surfaces.push_back(s);
  InpaintSummary sum;
  PointCloud out = reconstruct_surfaces(pts, occ, InpaintOptions{}, sum);
  EXPECT_EQ(sum.filled, 25u * 25u);  // the occluded cells, one point each
  EXPECT_NEAR(sum.sigma[0].second, 0.003, 0.0005);
  const Attribute* src = out.find("source");
  ASSERT_NE(src, nullptr);
  double sq = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < out.size(); ++i) {
    const Vec3d p = out.world(i);
    EXPECT_FALSE(opening(p[0], p[1])) << p[0] << " " << p[1];
    if (src->data[i] == 1) {
      EXPECT_TRUE(occluded(p[0], p[1]));
      sq += p[2] * p[2], ++n;
    }
  }
  // Filled points carry the measured spread: RMS about the noise, well under 1.5 x.
  EXPECT_NEAR(std::sqrt(sq / n), 0.003, 0.0012);
  InpaintOptions bad;
  bad.method = "magic";
  EXPECT_THROW(bad.check(), OptionError);
}

TEST(InpaintScenes, ReconstructedCloudIsOnTheTrueSurfaces) {
  rt_test::TempDir tmp;
  for (auto [preset, seed] : {std::pair{"office", 203}, {"multiscan", 202}}) {
    SynthOptions so;
    so.preset = preset, so.seed = seed;
    const std::string scene = tmp.file(preset), out = scene + "_out";
    run_synth(so, scene);
    JobInputs in;
    in.manifest = scene + "/scans.json";
    run_job(in, JobOptions{}, out);
    const nlohmann::json rep = run_eval(scene + "/truth.json", out + "/model.json", out + "/reconstructed.ply");
    const auto& r = rep["reconstructed"];
    EXPECT_GT(r["points"].get<int>(), 10000) << preset;
    EXPECT_LE(r["rms_m"].get<double>(), 1.5 * so.noise_sigma) << preset;
    // No filled point stands in an opening (both scenes' openings are all detected).
    EXPECT_EQ(r["in_openings"].get<int>(), 0) << preset << " " << r.dump();
    io::Scan back = io::read_scan(out + "/reconstructed.ply");
    for (const char* a : {"label", "surface", "source"}) EXPECT_NE(back.cloud.find(a), nullptr) << a;
  }
}

// The depth fill on a tilted plane (depth = 0.1 mm per cell along x): scattered sampling
// gaps come back on the plane, and a large hole no worse than plain cv::inpaint puts it.
TEST(Inpaint, FillDepthPutsGapsAndHolesBackOnThePlane) {
  const int W = 300, H = 200;
  cv::Mat truth(H, W, CV_16U), mask(H, W, CV_8U, cv::Scalar(0));
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) truth.at<std::uint16_t>(y, x) = static_cast<std::uint16_t>(32768 - 150 + x);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  auto in_hole = [](int x, int y) { return x >= 100 && x < 180 && y >= 60 && y < 140; };
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      if (u(rng) < 0.3 || in_hole(x, y)) mask.at<std::uint8_t>(y, x) = 255;
  cv::Mat depth = truth.clone();
  depth.setTo(32768, mask);  // unknown cells hold the plane's reference, not the truth
  auto worst = [&](const cv::Mat& out, bool hole) {
    double w = 0;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x)
        if (mask.at<std::uint8_t>(y, x) && in_hole(x, y) == hole)
          w = std::max(w, std::abs(out.at<std::uint16_t>(y, x) - truth.at<std::uint16_t>(y, x)) / 10.0);  // mm
    return w;
  };
  for (const char* method : {"telea", "ns"}) {
    const cv::Mat out = fill_depth(depth, mask, 3, method);
    cv::Mat plain;
    cv::inpaint(depth, mask, plain, 3, method[0] == 'n' ? cv::INPAINT_NS : cv::INPAINT_TELEA);
    cv::Mat changed = (out != truth) & ~mask;
    EXPECT_EQ(cv::countNonZero(changed), 0) << method << ": a measured cell changed";
    EXPECT_LT(worst(out, false), 0.5) << method << ": a sampling gap off the plane";
    EXPECT_LE(worst(out, true), worst(plain, true) + 0.5) << method << ": the hole, plain inpaint " << worst(plain, true) << " mm";
  }
}
