// The 4-scan generated room written as one E57 (poses, spherical scaled integers) builds
// the same model as the same scans written as PLY + manifest.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "pipeline/job/job.hpp"
#include "pipeline/synth/synth.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;

// Seed 202: the window behind the vertical pipe; seed 6008: the same with a fan mounted in
// the window (before the fix: missed at 0.2°, and at 0.3° 0.46 m high from the PLYs against
// 0.60 m from the E57).
class E57Multiscan : public ::testing::TestWithParam<unsigned> {};

TEST_P(E57Multiscan, OneE57ReconstructsTheSameModelAsPlyAndManifest) {
  rt_test::TempDir tmp;
  nlohmann::json model[2];
  for (int k = 0; k < 2; ++k) {
    SynthOptions so;
    so.preset = "multiscan", so.seed = GetParam(), so.format = k == 0 ? "ply" : "e57";
    so.step_deg = 0.3;  // 4 x 400 k points: the same room as at 0.2°, under ASan in half the time
    const std::string scene = tmp.file(so.format), out = scene + "_out";
    run_synth(so, scene);
    JobInputs in;
    in.manifest = scene + "/scans.json";
    model[k] = run_job(in, JobOptions{}, out).model;
  }
  ASSERT_TRUE(std::filesystem::exists(tmp.file("e57/scans.e57")));
  const auto& a = model[0]["rooms"][0];
  const auto& b = model[1]["rooms"][0];
  EXPECT_NEAR(a["floor_z"].get<double>(), b["floor_z"].get<double>(), 1e-3);
  EXPECT_NEAR(a["ceiling_z"].get<double>(), b["ceiling_z"].get<double>(), 1e-3);
  ASSERT_EQ(a["surfaces"].size(), b["surfaces"].size());
  ASSERT_GE(a["surfaces"].size(), 6u);
  auto far = [](const nlohmann::json& p, const nlohmann::json& q) {
    double d = 0;
    for (std::size_t i = 0; i < p.size(); ++i)
      for (int c = 0; c < 3; ++c) d = std::max(d, std::fabs(p[i][c].get<double>() - q[i][c].get<double>()));
    return d;
  };
  std::size_t openings = 0;
  for (std::size_t i = 0; i < a["surfaces"].size(); ++i) {
    const auto& sa = a["surfaces"][i];
    const auto& sb = b["surfaces"][i];
    EXPECT_EQ(sa["id"], sb["id"]);
    EXPECT_EQ(sa["kind"], sb["kind"]);
    EXPECT_LT(far(sa["corners"], sb["corners"]), 0.005) << sa["id"];
    // The E57's points went through their poses (float rounding): the voxel reduction keeps
    // 386,620 points against 386,689, so the labels may differ by a little. Openings agree
    // in kind and within 3 cm on every side, the window behind the vertical pipe included.
    for (const char* l : {"occupied", "occluded", "opening", "empty"})
      EXPECT_NEAR(sa["labels"][l].get<double>(), sb["labels"][l].get<double>(), 0.02) << sa["id"] << " " << l;
    const auto oa = sa.value("openings", nlohmann::json::array()), ob = sb.value("openings", nlohmann::json::array());
    ASSERT_EQ(oa.size(), ob.size()) << sa["id"];
    for (std::size_t k = 0; k < oa.size(); ++k) {
      EXPECT_EQ(oa[k]["kind"], ob[k]["kind"]);
      EXPECT_LT(far(oa[k]["corners"], ob[k]["corners"]), 0.03) << sa["id"] << " " << oa[k]["kind"];
      EXPECT_NEAR(oa[k]["width"].get<double>(), ob[k]["width"].get<double>(), 0.03) << sa["id"];
      EXPECT_NEAR(oa[k]["height"].get<double>(), ob[k]["height"].get<double>(), 0.03) << sa["id"];
    }
    openings += oa.size();
  }
  EXPECT_GE(openings, 2u);
}

INSTANTIATE_TEST_SUITE_P(Seeds, E57Multiscan, ::testing::Values(202u, 6008u));
