// The judge, tested: a perfect model scores perfectly and each defect costs what it should.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>

#include "pipeline/core/atomic_file.hpp"
#include "pipeline/core/error.hpp"
#include "pipeline/core/labels.hpp"
#include "pipeline/eval/eval.hpp"
#include "pipeline/imageio/png.hpp"
#include "pipeline/io/ply_writer.hpp"
#include "pipeline/synth/synth.hpp"
#include "tests/test_util.hpp"

using namespace roomtrace;
using nlohmann::json;

namespace {
class EvalTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new rt_test::TempDir();
    SynthOptions o;
    o.preset = "office";
    o.seed = 11;
    o.step_deg = 0.5;
    o.cell = 0.05;
    run_synth(o, dir_->path().string());
    std::ifstream in(dir_->file("truth.json"));
    truth_ = json::parse(in);
  }
  static void TearDownTestSuite() { delete dir_; }
  json eval(const json& model, const std::string& ply = "") {
    write_text_atomic(dir_->file("model.json"), model.dump());
    return run_eval(dir_->file("truth.json"), dir_->file("model.json"), ply);
  }
  static rt_test::TempDir* dir_;
  static json truth_;
};
rt_test::TempDir* EvalTest::dir_ = nullptr;
json EvalTest::truth_;

json& wall(json& model, int k) { return model["rooms"][0]["surfaces"][k]; }
}  // namespace

TEST_F(EvalTest, ModelEqualToTheTruthScoresPerfectly) {
  json r = eval(model_from_truth(truth_));
  EXPECT_EQ(r["surfaces"]["wall"]["matched"], 4);
  EXPECT_EQ(r["surfaces"]["wall"]["spurious"], 0);
  EXPECT_EQ(r["surfaces"]["floor"]["matched"], 1);
  EXPECT_EQ(r["surfaces"]["ceiling"]["matched"], 1);
  EXPECT_NEAR(r["surfaces"]["max_offset_cm"].get<double>(), 0, 1e-6);
  EXPECT_NEAR(r["surfaces"]["max_angle_deg"].get<double>(), 0, 1e-6);
  EXPECT_DOUBLE_EQ(r["walls_isprs"]["completeness"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(r["walls_isprs"]["correctness"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(r["openings"]["precision"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(r["openings"]["recall"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(r["openings"]["kind_accuracy"].get<double>(), 1.0);
  EXPECT_NEAR(r["openings"]["mean_width_error_m"].get<double>(), 0, 1e-9);
}

TEST_F(EvalTest, AWallMovedFiveCentimetresShowsFiveCentimetres) {
  json m = model_from_truth(truth_);
  json& w = wall(m, 1);
  const double nx = w["plane"]["normal"][0], ny = w["plane"]["normal"][1];
  w["plane"]["d"] = w["plane"]["d"].get<double>() - 0.05;  // n.p + d = 0 moves 5 cm along +n
  for (auto& c : w["corners"]) c[0] = c[0].get<double>() + 0.05 * nx, c[1] = c[1].get<double>() + 0.05 * ny;
  json r = eval(m);
  EXPECT_EQ(r["surfaces"]["wall"]["matched"], 4);
  EXPECT_NEAR(r["surfaces"]["max_offset_cm"].get<double>(), 5.0, 1e-6);
  for (auto& x : r["surfaces"]["matches"]) {
    if (x["model"] == w["id"]) {
      EXPECT_NEAR(x["offset_cm"].get<double>(), 5.0, 1e-6);
    }
  }
  EXPECT_DOUBLE_EQ(r["walls_isprs"]["correctness"].get<double>(), 1.0);  // still inside the 10 cm buffer
}

TEST_F(EvalTest, AWallMovedBeyondTheBufferIsIncorrect) {
  json m = model_from_truth(truth_);
  json& w = wall(m, 1);
  w["plane"]["d"] = w["plane"]["d"].get<double>() - 0.2;
  for (auto& c : w["corners"]) c[0] = c[0].get<double>() + 0.2 * w["plane"]["normal"][0].get<double>(), c[1] = c[1].get<double>() + 0.2 * w["plane"]["normal"][1].get<double>();
  json r = eval(m);
  EXPECT_LT(r["walls_isprs"]["correctness"].get<double>(), 0.85);
  EXPECT_LT(r["walls_isprs"]["completeness"].get<double>(), 0.85);
}

TEST_F(EvalTest, MissingAndSpuriousOpeningsCostRecallAndPrecision) {
  json m = model_from_truth(truth_);
  int n = 0;
  for (auto& w : truth_["rooms"][0]["walls"]) n += static_cast<int>(w["openings"].size());
  ASSERT_EQ(n, 3);  // office: 2 windows + 1 door
  wall(m, 0)["openings"].erase(0);
  json r = eval(m);
  EXPECT_NEAR(r["openings"]["recall"].get<double>(), 2.0 / 3, 1e-9);
  EXPECT_DOUBLE_EQ(r["openings"]["precision"].get<double>(), 1.0);

  m = model_from_truth(truth_);
  json o2 = wall(m, 0)["openings"][0];
  o2["id"] = "X1";
  json& w1 = wall(m, 1);  // a wall without openings gets one
  const auto& wc = w1["corners"];
  o2["corners"] = {wc[0], wc[1], wc[2], wc[3]};
  for (int k = 0; k < 4; ++k) o2["corners"][k][2] = k == 0 || k == 3 ? 0.9 : 1.9;
  w1["openings"] = {o2};
  r = eval(m);
  EXPECT_NEAR(r["openings"]["precision"].get<double>(), 3.0 / 4, 1e-9);
  EXPECT_DOUBLE_EQ(r["openings"]["recall"].get<double>(), 1.0);
  EXPECT_EQ(r["openings"]["in_walls_without_openings"], 1);
}

TEST_F(EvalTest, OpeningSizeErrorsAndKindAreMeasured) {
  json m = model_from_truth(truth_);
  json& o = wall(m, 0)["openings"][0];
  o["width"] = o["width"].get<double>() + 0.04;
  o["kind"] = "door";
  json r = eval(m);
  EXPECT_NEAR(r["openings"]["mean_width_error_m"].get<double>(), 0.04 / 3, 1e-9);
  EXPECT_NEAR(r["openings"]["kind_accuracy"].get<double>(), 2.0 / 3, 1e-9);
}

TEST_F(EvalTest, LabelImagesAreScoredAgainstTheTrueVisibility) {
  json m = model_from_truth(truth_);
  // Give every model surface the truth's own grid and visibility as a palette image.
  std::size_t flipped = 0, occupied_total = 0;
  for (auto& s : m["rooms"][0]["surfaces"]) {
    const json* ts = nullptr;
    for (auto& t : truth_["surfaces"]) if (t["id"] == s["id"]) ts = &t;
    ASSERT_NE(ts, nullptr) << s["id"];
    Image<std::uint8_t> vis = read_png_u8(dir_->file((*ts)["visibility"]));
    std::vector<std::uint8_t> rgb(vis.data.size() * 3);
    for (std::size_t i = 0; i < vis.data.size(); ++i) {
      int v = vis.data[i];
      if (v == 1) ++occupied_total;
      if (v == 1 && s["id"] == "R1.W2" && i % 2 == 0) v = 2, ++flipped;  // half of one wall's occupied cells wrong
      for (int c = 0; c < 3; ++c) rgb[3 * i + c] = kLabelPalette[v][c];
    }
    std::string name = s["id"].get<std::string>() + "_labels.png";
    write_png_rgb(dir_->file(name), vis.width, vis.height, rgb);
    s["grid"] = (*ts)["grid"];
    s["labels_image"] = name;
  }
  json r = eval(m);
  ASSERT_TRUE(r.contains("labels"));
  EXPECT_EQ(r["labels"]["surfaces"], 6);
  EXPECT_DOUBLE_EQ(r["labels"]["accuracy"]["occluded"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(r["labels"]["accuracy"]["empty"].get<double>(), 1.0);
  EXPECT_NEAR(r["labels"]["accuracy"]["occupied"].get<double>(), 1.0 - double(flipped) / occupied_total, 1e-9);
}

TEST_F(EvalTest, ReconstructedPointsRms) {
  json m = model_from_truth(truth_);
  PointCloud c;
  c.set_offset({0, 0, 0});
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, 0.004);
  const json& w = truth_["rooms"][0]["walls"][1];  // a wall without openings
  const double nx = w["plane"]["normal"][0], ny = w["plane"]["normal"][1];
  const auto& a = w["corners"][0];
  const auto& b = w["corners"][3];
  for (int i = 1; i < 200; ++i) {
    double t = i / 200.0, e = noise(rng);
    c.add_world(a[0].get<double>() + t * (b[0].get<double>() - a[0].get<double>()) + e * nx,
                a[1].get<double>() + t * (b[1].get<double>() - a[1].get<double>()) + e * ny, 0.5 + t * 1.5);
  }
  auto& src = c.attribute("source");
  for (std::size_t i = 0; i < c.size(); i += 2) src.data[i] = 1;
  io::write_ply(dir_->file("reconstructed.ply"), c);
  json r = eval(m, dir_->file("reconstructed.ply"));
  EXPECT_EQ(r["reconstructed"]["points"], 100);
  EXPECT_NEAR(r["reconstructed"]["rms_m"].get<double>(), 0.004, 0.0012);
  EXPECT_EQ(r["reconstructed"]["in_openings"], 0);
}

TEST_F(EvalTest, MalformedFilesNameTheField) {
  json m = model_from_truth(truth_);
  m["rooms"][0]["surfaces"][0].erase("plane");
  try {
    eval(m);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("model.json: rooms[0].surfaces[0].plane: required field missing"), std::string::npos) << e.what();
  }
  m = model_from_truth(truth_);
  m["rooms"][0]["surfaces"][2]["kind"] = "roof";
  try {
    eval(m);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("rooms[0].surfaces[2].kind"), std::string::npos) << e.what();
  }
  write_text_atomic(dir_->file("broken.json"), "{\"schema\": ");
  EXPECT_THROW(run_eval(dir_->file("truth.json"), dir_->file("broken.json")), InputError);
  EXPECT_THROW(run_eval(dir_->file("model.json"), dir_->file("model.json")), InputError);  // a model is not a truth
}
