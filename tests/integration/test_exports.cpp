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

#include "export/exporters.hpp"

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

namespace {
// IFC4 attribute counts of the entity types roomtrace writes.
const std::map<std::string, int> kIfcAttributes = {
    {"IFCCARTESIANPOINT", 1}, {"IFCDIRECTION", 1}, {"IFCAXIS2PLACEMENT3D", 3}, {"IFCAXIS2PLACEMENT2D", 2},
    {"IFCGEOMETRICREPRESENTATIONCONTEXT", 6}, {"IFCGEOMETRICREPRESENTATIONSUBCONTEXT", 10}, {"IFCSIUNIT", 4},
    {"IFCUNITASSIGNMENT", 1}, {"IFCPROJECT", 9}, {"IFCLOCALPLACEMENT", 2}, {"IFCSITE", 14}, {"IFCBUILDING", 12},
    {"IFCBUILDINGSTOREY", 10}, {"IFCRELAGGREGATES", 6}, {"IFCSHAPEREPRESENTATION", 4}, {"IFCPRODUCTDEFINITIONSHAPE", 3},
    {"IFCRECTANGLEPROFILEDEF", 5}, {"IFCEXTRUDEDAREASOLID", 4}, {"IFCPOLYLINE", 1}, {"IFCARBITRARYCLOSEDPROFILEDEF", 3},
    {"IFCSPACE", 11}, {"IFCPROPERTYSINGLEVALUE", 4}, {"IFCPROPERTYSET", 5}, {"IFCRELDEFINESBYPROPERTIES", 6},
    {"IFCQUANTITYAREA", 5}, {"IFCQUANTITYLENGTH", 5}, {"IFCELEMENTQUANTITY", 6}, {"IFCWALL", 9}, {"IFCOPENINGELEMENT", 9},
    {"IFCRELVOIDSELEMENT", 6}, {"IFCDOOR", 13}, {"IFCWINDOW", 13}, {"IFCRELFILLSELEMENT", 6}, {"IFCSLAB", 9},
    {"IFCCOVERING", 9}, {"IFCRELSPACEBOUNDARY", 9}, {"IFCRELCONTAINEDINSPATIALSTRUCTURE", 6}};
const std::set<std::string> kRooted = {"IFCPROJECT", "IFCSITE", "IFCBUILDING", "IFCBUILDINGSTOREY", "IFCSPACE", "IFCWALL", "IFCOPENINGELEMENT",
                                       "IFCDOOR", "IFCWINDOW", "IFCSLAB", "IFCCOVERING", "IFCRELAGGREGATES", "IFCRELVOIDSELEMENT",
                                       "IFCRELFILLSELEMENT", "IFCRELSPACEBOUNDARY", "IFCRELCONTAINEDINSPATIALSTRUCTURE", "IFCPROPERTYSET",
                                       "IFCRELDEFINESBYPROPERTIES", "IFCELEMENTQUANTITY"};
}  // namespace

TEST(Exports, IfcOpensInWebIfcWithEveryElementAndRelation) {
  const json& m = scene().model;
  int walls = 0, windows = 0, doors = 0;
  for (auto& s : m["rooms"][0]["surfaces"]) {
    walls += s["kind"] == "wall";
    for (auto& o : s["openings"]) (o["kind"] == "door" ? doors : windows) += 1;
  }
  const std::string tools = std::string(ROOMTRACE_TEST_DATA) + "/../../tools/node_modules";
  ASSERT_TRUE(fs::is_directory(tools + "/web-ifc")) << "run deploy/install-deps.sh (it installs web-ifc)";
  const std::string out = run("NODE_PATH=" + tools + " node " + std::string(ROOMTRACE_TEST_DATA) + "/../integration/ifc_check.cjs " + scene().dir +
                              "/out/model.ifc");
  const json r = json::parse(out, nullptr, false);
  ASSERT_FALSE(r.is_discarded()) << out;
  EXPECT_EQ(r["schema"], "IFC4");
  EXPECT_EQ(r["IfcSpace"], m["rooms"].size());
  EXPECT_EQ(r["IfcWall"], walls);
  EXPECT_EQ(r["IfcWindow"], windows);
  EXPECT_EQ(r["IfcDoor"], doors);
  EXPECT_EQ(r["IfcOpeningElement"], windows + doors);
  EXPECT_EQ(r["IfcRelVoidsElement"], windows + doors);
  EXPECT_EQ(r["IfcRelFillsElement"], windows + doors);
  EXPECT_EQ(r["IfcSlab"], 1);
  EXPECT_EQ(r["IfcCovering"], 1);
  EXPECT_EQ(r["IfcRelSpaceBoundary"], m["rooms"][0]["surfaces"].size());
  EXPECT_EQ(r["geometry"], walls + 2 + windows + doors);  // bodies web-ifc could mesh
  // Each void relation links the opening to the wall model.json puts it in; fills carry the sizes.
  std::map<std::string, std::string> wall_of;
  std::map<std::string, std::pair<double, double>> size_of;
  for (auto& s : m["rooms"][0]["surfaces"])
    for (auto& o : s["openings"]) wall_of["Opening " + o["id"].get<std::string>()] = s["id"], size_of[o["id"]] = {o["width"], o["height"]};
  for (auto& v : r["voids"]) EXPECT_NE(v[2].get<std::string>().find(wall_of[v[1]]), std::string::npos) << v.dump();  // Tag: the wall's faces
  for (auto& f : r["fills"]) {
    EXPECT_NEAR(f[2].get<double>(), size_of[f[1]].first, 1e-5);
    EXPECT_NEAR(f[3].get<double>(), size_of[f[1]].second, 1e-5);
  }
}

TEST(Exports, IfcEntityLinesAreWellFormedAndGlobalIdsStable) {
  std::ifstream f(scene().dir + "/out/model.ifc");
  std::string line, text;
  std::map<int, std::string> types;
  std::vector<std::pair<int, std::string>> bodies;
  std::set<std::string> guids;
  int lines = 0;
  while (std::getline(f, line)) {
    text += line + "\n";
    if (line.empty() || line[0] != '#') continue;
    ++lines;
    const auto eq = line.find('='), par = line.find('(');
    ASSERT_NE(eq, std::string::npos) << line;
    ASSERT_EQ(line.back(), ';') << line;
    const int id = std::stoi(line.substr(1, eq - 1));
    const std::string type = line.substr(eq + 1, par - eq - 1);
    EXPECT_FALSE(types.count(id)) << "duplicate #" << id;
    types[id] = type;
    // Top-level attributes: commas at depth 1 outside strings.
    int depth = 0, attrs = 1;
    bool in_str = false;
    const std::string args = line.substr(par, line.size() - par - 1);
    for (std::size_t i = 0; i < args.size(); ++i) {
      const char c = args[i];
      if (c == '\'') in_str = !in_str;
      if (in_str) continue;
      if (c == '(') ++depth;
      if (c == ')') --depth;
      if (c == ',' && depth == 1) ++attrs;
    }
    EXPECT_EQ(depth, 0) << line;
    ASSERT_TRUE(kIfcAttributes.count(type)) << type;
    EXPECT_EQ(attrs, kIfcAttributes.at(type)) << line;
    if (kRooted.count(type)) {
      const std::string g = args.substr(2, 22);
      EXPECT_EQ(args.substr(1, 1), "'") << line;
      EXPECT_EQ(args.substr(24, 1), "'") << line;
      EXPECT_EQ(g.find_first_not_of("0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz_$"), std::string::npos) << g;
      EXPECT_TRUE(g[0] >= '0' && g[0] <= '3') << g;  // the first character carries 2 bits
      EXPECT_TRUE(guids.insert(g).second) << "GlobalId used twice: " << g;
    }
    bodies.push_back({id, args});
  }
  EXPECT_GT(lines, 100);
  for (auto& [id, args] : bodies)  // every reference resolves to an earlier entity
    for (std::size_t at = args.find('#'); at != std::string::npos; at = args.find('#', at + 1)) {
      const int ref = std::stoi(args.substr(at + 1));
      EXPECT_TRUE(types.count(ref) && ref < id) << "#" << id << " refers to #" << ref;
    }
  // A re-run of the same job gives the same ids (only the header's timestamp differs).
  const std::string again = scene().dir + "/again.ifc";
  roomtrace::exporter::write_ifc(scene().model, again, "out");
  std::ifstream g(again);
  std::string text2((std::istreambuf_iterator<char>(g)), std::istreambuf_iterator<char>());
  EXPECT_EQ(text.substr(text.find("DATA;")), text2.substr(text2.find("DATA;")));
}

TEST(Exports, GlbOfEveryPresetPassesTheValidator) {
  const std::string tools = std::string(ROOMTRACE_TEST_DATA) + "/../../tools/node_modules", bin = ROOMTRACE_BIN;
  char tmpl[] = "/tmp/roomtrace-presets-XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  for (const char* preset : {"seminar", "basement", "lshape", "skewed", "multiscan"}) {
    const std::string scene = dir + "/" + preset, out = scene + "_out";
    ASSERT_EQ(std::system((bin + " synth --preset " + preset + " --seed 202 -o " + scene + " > /dev/null 2>&1").c_str()), 0);
    ASSERT_EQ(std::system((bin + " reconstruct --manifest " + scene + "/scans.json -o " + out + " > /dev/null 2>&1").c_str()), 0) << preset;
    const json r = json::parse(run("NODE_PATH=" + tools + " node " + std::string(ROOMTRACE_TEST_DATA) + "/../integration/gltf_validate.cjs " + out +
                                   "/model.glb"),
                               nullptr, false);
    ASSERT_FALSE(r.is_discarded()) << preset;
    EXPECT_EQ(r["errors"], 0) << preset << " " << r.dump(1);
    Assimp::Importer im;
    EXPECT_NE(im.ReadFile(out + "/model.obj", 0), nullptr) << preset;
  }
  fs::remove_all(dir);
}

// A storey (four offices and a corridor): every wall between two rooms is one IfcWall with
// both rooms' boundaries on it, a door found on both faces is one IfcDoor, a GLB node per room.
TEST(Exports, StoreyWritesEachSharedWallAndDoorOnceAndANodePerRoom) {
  const std::string tools = std::string(ROOMTRACE_TEST_DATA) + "/../../tools/node_modules", bin = ROOMTRACE_BIN;
  char tmpl[] = "/tmp/roomtrace-storey-XXXXXX";
  const std::string dir = mkdtemp(tmpl), out = dir + "/out";
  ASSERT_EQ(std::system((bin + " synth --preset corridor --rooms 2 --seed 204 --step 0.3 -o " + dir + " > /dev/null 2>&1").c_str()), 0);
  ASSERT_EQ(std::system((bin + " reconstruct --manifest " + dir + "/scans.json -o " + out + " > /dev/null 2>&1").c_str()), 0);
  std::ifstream f(out + "/model.json");
  const json m = json::parse(f);
  ASSERT_EQ(m["rooms"].size(), 5u);
  int faces = 0, surfaces = 0, windows = 0, door_holes = 0;
  std::map<std::string, int> holes_of;  // connection -> door openings on it
  for (auto& r : m["rooms"])
    for (auto& s : r["surfaces"]) {
      ++surfaces;
      faces += s["kind"] == "wall";
      for (auto& o : s["openings"]) {
        if (o["kind"] == "window") ++windows;
        else if (o.contains("connection")) holes_of[o["connection"]] += 1;
        else ++door_holes;
      }
    }
  int listed = 0, shared = 0;
  for (auto& w : m["walls"]) listed += w["faces"].size(), shared += w["faces"].size() >= 2;
  EXPECT_EQ(listed, faces);  // every face in exactly one wall
  EXPECT_GE(shared, 4);      // the corridor's two long walls, the two partitions
  int two_sided = 0;
  for (auto& [c, n] : holes_of) two_sided += n == 2, door_holes += 1;
  EXPECT_GE(two_sided, 4) << "each office door found from both rooms";
  const json r = json::parse(run("NODE_PATH=" + tools + " node " + std::string(ROOMTRACE_TEST_DATA) + "/../integration/ifc_check.cjs " + out + "/model.ifc"),
                             nullptr, false);
  ASSERT_FALSE(r.is_discarded());
  EXPECT_EQ(r["IfcSpace"], 5);
  EXPECT_EQ(r["IfcWall"], m["walls"].size());
  EXPECT_EQ(r["IfcDoor"], door_holes);
  EXPECT_EQ(r["IfcWindow"], windows);
  EXPECT_EQ(r["IfcRelSpaceBoundary"], surfaces);
  const json v = json::parse(run("NODE_PATH=" + tools + " node " + std::string(ROOMTRACE_TEST_DATA) + "/../integration/gltf_validate.cjs " + out + "/model.glb"),
                             nullptr, false);
  ASSERT_FALSE(v.is_discarded());
  EXPECT_EQ(v["errors"], 0) << v.dump(1);
  Assimp::Importer ig;
  const aiScene* g = ig.ReadFile(out + "/model.glb", 0);
  ASSERT_NE(g, nullptr);
  const aiNode* top = g->mRootNode->mNumChildren == 1 ? g->mRootNode->mChildren[0] : g->mRootNode;
  std::set<std::string> rooms;
  for (unsigned k = 0; k < top->mNumChildren; ++k) {
    rooms.insert(top->mChildren[k]->mName.C_Str());
    EXPECT_GE(top->mChildren[k]->mNumChildren, 6u) << top->mChildren[k]->mName.C_Str();  // 4+ walls, floor, ceiling
  }
  std::set<std::string> want;
  for (auto& rm : m["rooms"]) want.insert(rm["id"].get<std::string>());
  EXPECT_EQ(rooms, want);
  fs::remove_all(dir);
}
