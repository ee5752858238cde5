// The CLI as a user runs it: the built binary, its JSON on stdout and its one-line errors.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "pipeline/core/json_schema.hpp"
#include <string>

namespace {
struct Result {
  int code;
  std::string out;
};
Result run(const std::string& args, bool with_stderr = false) {
  std::string cmd = std::string(ROOMTRACE_BIN) + " " + args + (with_stderr ? " 2>&1" : " 2>/dev/null");
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  int st = pclose(p);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, out};
}
const std::string kSample = ROOMTRACE_SAMPLE_DATA;
const std::string kInvalid = std::string(ROOMTRACE_TEST_DATA) + "/invalid/";
}  // namespace

TEST(Cli, InfoOnTheBundledSample) {
  Result r = run("info --manifest " + kSample + "/scans.json");
  ASSERT_EQ(r.code, 0) << r.out;
  auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["scans"].size(), 1u);
  const auto& s = j["scans"][0];
  EXPECT_EQ(s["format"], "ply");
  EXPECT_EQ(s["points"], 9432);
  EXPECT_EQ(j["points_total"], 9432);
  EXPECT_EQ(s["origin"], nlohmann::json({2.0, 1.5, 1.4}));
  EXPECT_NEAR(s["bbox_max"][0].get<double>(), 4.0, 0.02);
  EXPECT_NEAR(s["bbox_max"][2].get<double>(), 2.5, 0.02);
  EXPECT_EQ(s["attributes"], nlohmann::json({"label"}));
}

TEST(Cli, BadInputGivesOneLineAndExitCode1) {
  Result r = run("info " + kInvalid + "ply_truncated_binary.ply", true);
  EXPECT_EQ(r.code, 1);
  EXPECT_EQ(r.out.rfind("roomtrace: error: ", 0), 0u) << r.out;
  EXPECT_NE(r.out.find("ply_truncated_binary.ply: byte"), std::string::npos) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  r = run("info --manifest " + kInvalid + "manifest_escape/scans.json", true);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("leaves the manifest's folder"), std::string::npos) << r.out;
}

TEST(Cli, HelpForEverySubcommand) {
  Result r = run("--help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("info"), std::string::npos);
  r = run("info --help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("--manifest"), std::string::npos);
  EXPECT_NE(run("").code, 0);  // a subcommand is required
  EXPECT_NE(run("info").code, 0);
}

// convert: the sample (PLY + manifest origin) to E57 and back; info lists the E57's scans.
TEST(Cli, ConvertToE57AndBackAndInfoListsItsScans) {
  namespace fs = std::filesystem;
  char tmpl[] = "/tmp/roomtrace-cli-e57-XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  Result r = run("convert --manifest " + kSample + "/scans.json -o " + dir + "/one.e57", true);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("convert: 1 scan(s), 9432 points"), std::string::npos) << r.out;
  // Two scans in one file: the E57 twice.
  ASSERT_EQ(run("convert " + dir + "/one.e57 " + dir + "/one.e57 -o " + dir + "/two.e57").code, 0);
  r = run("info " + dir + "/two.e57");
  ASSERT_EQ(r.code, 0) << r.out;
  auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["scans"].size(), 2u);
  EXPECT_EQ(j["points_total"], 2 * 9432);
  for (int k = 0; k < 2; ++k) {
    const auto& s = j["scans"][k];
    EXPECT_EQ(s["format"], "e57");
    EXPECT_EQ(s["e57"]["scan"], k);
    EXPECT_EQ(s["e57"]["name"], "tiny_room.ply");
    EXPECT_EQ(s["e57"]["fields"], nlohmann::json({"sphericalRange", "sphericalAzimuth", "sphericalElevation", "sphericalInvalidState"}));
    const double want[3] = {2.0, 1.5, 1.4};
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(s["origin"][c].get<double>(), want[c], 1e-9);
  }
  EXPECT_NE(j["scans"][0]["e57"]["guid"], j["scans"][1]["e57"]["guid"]);
  // Back to one PLY with a scan_id per point; the points within the writer's 0.1 mm.
  ASSERT_EQ(run("convert " + dir + "/two.e57 -o " + dir + "/back.ply").code, 0);
  r = run("info " + dir + "/back.ply");
  ASSERT_EQ(r.code, 0) << r.out;
  j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["scans"][0]["points"], 2 * 9432);
  EXPECT_NE(std::find(j["scans"][0]["attributes"].begin(), j["scans"][0]["attributes"].end(), "scan_id"), j["scans"][0]["attributes"].end());
  auto orig = nlohmann::json::parse(run("info --manifest " + kSample + "/scans.json").out)["scans"][0];
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(j["scans"][0]["bbox_min"][c].get<double>(), orig["bbox_min"][c].get<double>(), 1e-4);
    EXPECT_NEAR(j["scans"][0]["bbox_max"][c].get<double>(), orig["bbox_max"][c].get<double>(), 1e-4);
  }
  r = run("info " + kInvalid + "e57_bad_crc.e57", true);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("e57_bad_crc.e57: byte 1024: page 1: CRC-32C checksum mismatch"), std::string::npos) << r.out;
  fs::remove_all(dir);
}

TEST(Cli, SynthThenEvalThroughTheCommandLine) {
  char tmpl[] = "/tmp/roomtrace-cli-XXXXXX";
  std::string dir = mkdtemp(tmpl);
  Result r = run("synth --preset skewed --seed 9 --step 1 --cell 0.1 -o " + dir);
  ASSERT_EQ(r.code, 0) << r.out;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_GT(j["points_total"].get<int>(), 10000);
  // eval of a model that is not one: a clear error naming the field.
  std::FILE* f = std::fopen((dir + "/model.json").c_str(), "w");
  std::fputs(R"({"schema":"roomtrace.model/1","units":"m","rooms":[{"id":"R1","surfaces":[{"id":"W","kind":"wall"}]}]})", f);
  std::fclose(f);
  r = run("eval --truth " + dir + "/truth.json --model " + dir + "/model.json", true);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("model.json: rooms[0].surfaces[0].plane: required field missing"), std::string::npos) << r.out;
  r = run("synth --preset castle -o " + dir, true);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("known presets: office, seminar, basement, lshape, skewed, multiscan, large, floor"), std::string::npos) << r.out;
  std::filesystem::remove_all(dir);
}

TEST(Cli, PlanesWritesValidPlanesJsonAndAColoredPly) {
  char tmpl[] = "/tmp/roomtrace-cli-XXXXXX";
  std::string dir = mkdtemp(tmpl);
  ASSERT_EQ(run("synth --preset office --seed 4 --step 0.5 --cell 0.1 -o " + dir).code, 0);
  Result r = run("planes --manifest " + dir + "/scans.json -o " + dir + "/planes.json --colored-ply " + dir + "/planes.ply", true);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("planes.rht"), std::string::npos) << r.out;
  std::ifstream in(dir + "/planes.json");
  auto j = nlohmann::json::parse(in);
  EXPECT_EQ(roomtrace::validate_json(roomtrace::builtin_schema("planes"), j), "");
  EXPECT_GE(j["planes"].size(), 6u);
  r = run("info " + dir + "/planes.ply");
  ASSERT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("\"plane\""), std::string::npos);
  r = run("planes --manifest " + dir + "/scans.json --method ransac -o " + dir + "/planes_ransac.json", true);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("planes.ransac"), std::string::npos);
  // A config with a misspelt option is refused, naming it.
  std::ofstream(dir + "/bad.json") << R"({"rht": {"accumulator_treshold": 30}})";
  r = run("planes --manifest " + dir + "/scans.json --config " + dir + "/bad.json -o " + dir + "/x.json", true);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("rht.accumulator_treshold: unknown option"), std::string::npos) << r.out;
  std::ofstream(dir + "/bad2.json") << R"({"rht": {"rho_step": -1}})";
  r = run("planes --manifest " + dir + "/scans.json --config " + dir + "/bad2.json -o " + dir + "/x.json", true);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("RhtOptions.rho_step = -1: must be positive"), std::string::npos) << r.out;
  std::filesystem::remove_all(dir);
}

TEST(Cli, ReconstructWritesAModelThatEvalScores) {
  char tmpl[] = "/tmp/roomtrace-cli-XXXXXX";
  std::string dir = mkdtemp(tmpl);
  ASSERT_EQ(run("synth --preset office --seed 6 --step 0.3 --cell 0.1 -o " + dir).code, 0);
  Result r = run("reconstruct --manifest " + dir + "/scans.json -o " + dir + "/out", true);
  ASSERT_EQ(r.code, 0) << r.out;
  std::ifstream in(dir + "/out/model.json");
  auto m = nlohmann::json::parse(in);
  EXPECT_EQ(roomtrace::validate_json(roomtrace::builtin_schema("model"), m), "");
  EXPECT_EQ(m["rooms"][0]["surfaces"].size(), 6u);  // 4 walls, floor, ceiling
  EXPECT_GT(m["stats"]["points_in"].get<int>(), m["stats"]["points_used"].get<int>());
  EXPECT_TRUE(m["stats"]["timings_s"].contains("planes.rht"));
  EXPECT_TRUE(m["stats"]["timings_s"].contains("room"));
  EXPECT_TRUE(m["stats"]["timings_s"].contains("occlusion.raytrace"));
  // CPU seconds per stage, the same stages: plane detection works, so it spends some.
  EXPECT_EQ(m["stats"]["cpu_s"].size(), m["stats"]["timings_s"].size());
  EXPECT_GT(m["stats"]["cpu_s"]["planes.rht"].get<double>(), 0.0);
  for (auto& s : m["rooms"][0]["surfaces"]) {
    EXPECT_TRUE(std::filesystem::is_regular_file(dir + "/out/" + s["labels_image"].get<std::string>())) << s["id"];
    EXPECT_TRUE(std::filesystem::is_regular_file(dir + "/out/surfaces/" + s["id"].get<std::string>() + "_depth.png")) << s["id"];
    const double sum = s["labels"]["occupied"].get<double>() + s["labels"]["occluded"].get<double>() + s["labels"]["empty"].get<double>() +
                       s["labels"]["opening"].get<double>() + s["labels"]["unobserved"].get<double>();
    EXPECT_NEAR(sum, 1.0, 1e-9) << s["id"];
  }
  r = run("eval --truth " + dir + "/truth.json --model " + dir + "/out/model.json");
  ASSERT_EQ(r.code, 0);
  auto rep = nlohmann::json::parse(r.out);
  EXPECT_EQ(rep["surfaces"]["wall"]["matched"], 4);
  EXPECT_EQ(rep["surfaces"]["wall"]["spurious"], 0);
  EXPECT_LT(rep["surfaces"]["max_offset_cm"].get<double>(), 2.0);
  // The scene's folder is its scans.json; a folder without one is refused, naming it.
  r = run("reconstruct " + dir + " -o " + dir + "/out_folder", true);
  ASSERT_EQ(r.code, 0) << r.out;
  std::ifstream inf(dir + "/out_folder/model.json");
  EXPECT_EQ(nlohmann::json::parse(inf)["rooms"][0]["surfaces"].size(), 6u);
  r = run("reconstruct " + dir + "/out -o " + dir + "/bad", true);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find(dir + "/out: a folder without scans.json"), std::string::npos) << r.out;
  r = run("info " + dir);
  ASSERT_EQ(r.code, 0);
  EXPECT_EQ(nlohmann::json::parse(r.out)["scans"].size(), 1u);
  // A scan of a bare floor: the job fails with one line naming what is missing.
  r = run("reconstruct " + std::string(ROOMTRACE_TEST_DATA) + "/invalid/xyz_too_few_columns.xyz -o " + dir + "/bad", true);
  EXPECT_EQ(r.code, 1);
  // An unknown sensor profile is refused, in a config and on the command line.
  std::ofstream(dir + "/sonar.json") << R"({"profile": "sonar"})";
  r = run("reconstruct --manifest " + dir + "/scans.json --config " + dir + "/sonar.json -o " + dir + "/bad", true);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("profile = \"sonar\": must be auto, laser, rgbd or sparse"), std::string::npos) << r.out;
  r = run("reconstruct --manifest " + dir + "/scans.json --profile sonar -o " + dir + "/bad", true);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("--profile"), std::string::npos) << r.out;
  std::filesystem::remove_all(dir);
}
