// The exports read back by real readers: the Khronos glTF validator (Node) and assimp.
#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string run(const std::string& cmd) {
  std::string out;
  std::array<char, 4096> buf;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return out;
  for (std::size_t n; (n = fread(buf.data(), 1, buf.size(), p)) > 0;) out.append(buf.data(), n);
  pclose(p);
  return out;
}

struct Scene {
  std::string dir;
  json model;
  Scene() {
    char tmpl[] = "/tmp/roomtrace-exports-XXXXXX";
    dir = mkdtemp(tmpl);
    const std::string bin = ROOMTRACE_BIN;
    EXPECT_EQ(std::system((bin + " synth --preset office --seed 203 -o " + dir + " > /dev/null 2>&1").c_str()), 0);
    EXPECT_EQ(std::system((bin + " reconstruct --manifest " + dir + "/scans.json -o " + dir + "/out > /dev/null 2>&1").c_str()), 0);
    std::ifstream f(dir + "/out/model.json");
    model = json::parse(f);
  }
  ~Scene() { fs::remove_all(dir); }
};
Scene& scene() {
  static Scene s;
  return s;
}

// Sum of triangle areas per mesh name.
std::map<std::string, double> areas(const aiScene* s) {
  std::map<std::string, double> out;
  for (unsigned m = 0; m < s->mNumMeshes; ++m) {
    const aiMesh* mesh = s->mMeshes[m];
    double a = 0;
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const auto& fc = mesh->mFaces[f];
      const aiVector3D p = mesh->mVertices[fc.mIndices[0]], q = mesh->mVertices[fc.mIndices[1]], r = mesh->mVertices[fc.mIndices[2]];
      a += ((q - p) ^ (r - p)).Length() / 2;
    }
    out[mesh->mName.C_Str()] += a;
  }
  return out;
}

}  // namespace

TEST(Exports, GlbPassesTheKhronosValidator) {
  const std::string tools = std::string(ROOMTRACE_TEST_DATA) + "/../../tools/node_modules";
  ASSERT_TRUE(fs::is_directory(tools + "/gltf-validator")) << "run deploy/install-deps.sh (it installs the validator)";
  const std::string out = run("NODE_PATH=" + tools + " node " + std::string(ROOMTRACE_TEST_DATA) + "/../integration/gltf_validate.cjs " +
                              scene().dir + "/out/model.glb");
  const json r = json::parse(out, nullptr, false);
  ASSERT_FALSE(r.is_discarded()) << out;
  EXPECT_EQ(r["errors"], 0) << r.dump(1);
  EXPECT_EQ(r["warnings"], 0) << r.dump(1);
}

TEST(Exports, AssimpReadsGlbAndObjWithEverySurfaceAndOpening) {
  const json& m = scene().model;
  std::set<std::string> ids;
  double wall_area = 0, opening_area = 0;
  for (auto& s : m["rooms"][0]["surfaces"]) {
    ids.insert(s["id"]);
    for (auto& o : s["openings"]) ids.insert(o["id"]), opening_area += o["width"].get<double>() * o["height"].get<double>();
  }
  ASSERT_GE(ids.size(), 9u);  // 4 walls, floor, ceiling and the office's 3 openings
  Assimp::Importer ig, io;
  const aiScene* g = ig.ReadFile(scene().dir + "/out/model.glb", 0);
  const aiScene* o = io.ReadFile(scene().dir + "/out/model.obj", 0);
  ASSERT_NE(g, nullptr) << ig.GetErrorString();
  ASSERT_NE(o, nullptr) << io.GetErrorString();
  EXPECT_EQ(g->mNumMeshes, ids.size());
  EXPECT_EQ(o->mNumMeshes, ids.size());
  std::set<std::string> gnames;
  const aiNode* root = g->mRootNode;
  std::function<void(const aiNode*)> walk = [&](const aiNode* n) {
    gnames.insert(n->mName.C_Str());
    for (unsigned k = 0; k < n->mNumChildren; ++k) walk(n->mChildren[k]);
  };
  walk(root);
  for (auto& id : ids) EXPECT_TRUE(gnames.count(id)) << id;  // node names survive (assimp's own glTF writer drops them)
  auto ga = areas(g), oa = areas(o);
  unsigned gt = 0, ot = 0;
  for (unsigned k = 0; k < g->mNumMeshes; ++k) gt += g->mMeshes[k]->mNumFaces;
  for (unsigned k = 0; k < o->mNumMeshes; ++k) ot += o->mMeshes[k]->mNumFaces;
  EXPECT_EQ(gt, ot);
  // Holes are cut: the walls' triangles cover the walls minus their openings.
  double walls_obj = 0, full = 0;
  for (auto& s : m["rooms"][0]["surfaces"]) {
    if (s["kind"] != "wall") continue;
    walls_obj += oa[s["id"]];
    const auto& c = s["corners"];
    auto d = [&](int a, int b) {
      double q = 0;
      for (int i = 0; i < 3; ++i) q += std::pow(c[a][i].get<double>() - c[b][i].get<double>(), 2);
      return std::sqrt(q);
    };
    full += d(0, 3) * (d(0, 1) + d(3, 2)) / 2;
  }
  EXPECT_NEAR(walls_obj, full - opening_area, 0.01 * full);
  // The GLB is y up: the floor lies at y = 0 there.
  double floor_y = 0;
  for (unsigned k = 0; k < g->mNumMeshes; ++k)
    if (std::string(g->mMeshes[k]->mName.C_Str()) == "R1.F") floor_y = g->mMeshes[k]->mVertices[0].y;
  EXPECT_NEAR(floor_y + m["origin_offset"][2].get<double>(), m["rooms"][0]["floor_z"].get<double>(), 0.01);
}
