#include <tiny_gltf.h>

#include <cstring>
#include <filesystem>
#include <map>
#include <stdexcept>

#include "export/exporters.hpp"
#include "export/mesh.hpp"
#include "pipeline/core/atomic_file.hpp"

namespace roomtrace::exporter {
using nlohmann::json;

namespace {

struct Look {
  const char* kind;
  double r, g, b, a, rough;
};
constexpr Look kLooks[] = {{"wall", 0.85, 0.85, 0.82, 1, 0.9},  {"floor", 0.55, 0.42, 0.30, 1, 0.8}, {"ceiling", 0.95, 0.95, 0.95, 1, 0.9},
                           {"window", 0.55, 0.75, 0.95, 0.35, 0.1}, {"door", 0.45, 0.28, 0.15, 1, 0.7}};

tinygltf::Value to_value(const json& j) {
  if (j.is_object()) {
    tinygltf::Value::Object o;
    for (auto& [k, v] : j.items()) o[k] = to_value(v);
    return tinygltf::Value(o);
  }
  if (j.is_array()) {
    tinygltf::Value::Array a;
    for (auto& v : j) a.push_back(to_value(v));
    return tinygltf::Value(a);
  }
  if (j.is_string()) return tinygltf::Value(j.get<std::string>());
  if (j.is_boolean()) return tinygltf::Value(j.get<bool>());
  if (j.is_number_integer() || j.is_number_unsigned()) return tinygltf::Value(static_cast<int>(j.get<long long>()));
  if (j.is_number()) return tinygltf::Value(j.get<double>());
  return tinygltf::Value();
}

}  // namespace

void write_glb(const json& model, const std::string& path) {
  tinygltf::Model g;
  g.asset.version = "2.0";
  g.asset.generator = "roomtrace";
  const P3 off = model.contains("origin_offset") ? P3{model["origin_offset"][0], model["origin_offset"][1], model["origin_offset"][2]} : P3{0, 0, 0};
  for (const auto& l : kLooks) {
    tinygltf::Material m;
    m.name = l.kind;
    m.pbrMetallicRoughness.baseColorFactor = {l.r, l.g, l.b, l.a};
    m.pbrMetallicRoughness.metallicFactor = 0;
    m.pbrMetallicRoughness.roughnessFactor = l.rough;
    m.doubleSided = true;
    if (l.a < 1) m.alphaMode = "BLEND";
    g.materials.push_back(m);
  }
  auto material_of = [&](const std::string& kind) {
    for (std::size_t k = 0; k < std::size(kLooks); ++k)
      if (kind == kLooks[k].kind) return static_cast<int>(k);
    return 0;
  };
  tinygltf::Buffer buf;
  tinygltf::Node root;
  root.name = "roomtrace";
  // z up -> y up: (x, y, z) -> (x, z, -y); the offset moves with it.
  root.translation = {off[0], off[2], -off[1]};
  root.extras = to_value({{"origin_offset", {off[0], off[1], off[2]}}, {"units", "m"}, {"up", "y (converted from the model's z up)"}});
  auto align = [&] {
    while (buf.data.size() % 4) buf.data.push_back(0);
  };
  // A node per room (its surfaces and openings as children), named by the room's id.
  std::map<std::string, int> room_node;
  for (const auto& r : model["rooms"]) {
    tinygltf::Node rn;
    rn.name = r["id"];
    json ex = {{"room", r["id"]}, {"floor_z", r.value("floor_z", 0.0)}, {"ceiling_z", r.contains("ceiling_z") ? r["ceiling_z"] : json(nullptr)}};
    if (r.contains("area")) ex["area"] = r["area"];
    rn.extras = to_value(ex);
    room_node[r["id"]] = static_cast<int>(g.nodes.size());
    g.nodes.push_back(rn);
  }
  for (const Mesh& m : room_meshes(model)) {
    if (m.indices.empty()) continue;
    align();
    const std::size_t pos_at = buf.data.size();
    float lo[3] = {1e30f, 1e30f, 1e30f}, hi[3] = {-1e30f, -1e30f, -1e30f};
    auto put = [&](float v) {
      unsigned char b[4];
      std::memcpy(b, &v, 4);
      buf.data.insert(buf.data.end(), b, b + 4);
    };
    for (const auto& p : m.positions) {
      const float v[3] = {static_cast<float>(p[0] - off[0]), static_cast<float>(p[2] - off[2]), static_cast<float>(-(p[1] - off[1]))};
      for (int k = 0; k < 3; ++k) put(v[k]), lo[k] = std::min(lo[k], v[k]), hi[k] = std::max(hi[k], v[k]);
    }
    const std::size_t nrm_at = buf.data.size();
    for (const auto& n : m.normals) put(static_cast<float>(n[0])), put(static_cast<float>(n[2])), put(static_cast<float>(-n[1]));
    const std::size_t idx_at = buf.data.size();
    for (auto i : m.indices) {
      unsigned char b[4];
      std::memcpy(b, &i, 4);
      buf.data.insert(buf.data.end(), b, b + 4);
    }
    const int bv0 = static_cast<int>(g.bufferViews.size());
    tinygltf::BufferView vp, vn, vi;
    vp.buffer = vn.buffer = vi.buffer = 0;
    vp.byteOffset = pos_at, vp.byteLength = nrm_at - pos_at, vp.target = TINYGLTF_TARGET_ARRAY_BUFFER;
    vn.byteOffset = nrm_at, vn.byteLength = idx_at - nrm_at, vn.target = TINYGLTF_TARGET_ARRAY_BUFFER;
    vi.byteOffset = idx_at, vi.byteLength = buf.data.size() - idx_at, vi.target = TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER;
    g.bufferViews.push_back(vp), g.bufferViews.push_back(vn), g.bufferViews.push_back(vi);
    const int ac0 = static_cast<int>(g.accessors.size());
    tinygltf::Accessor ap, an, ai;
    ap.bufferView = bv0, ap.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT, ap.count = m.positions.size(), ap.type = TINYGLTF_TYPE_VEC3;
    ap.minValues = {lo[0], lo[1], lo[2]}, ap.maxValues = {hi[0], hi[1], hi[2]};
    an.bufferView = bv0 + 1, an.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT, an.count = m.normals.size(), an.type = TINYGLTF_TYPE_VEC3;
    ai.bufferView = bv0 + 2, ai.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, ai.count = m.indices.size(), ai.type = TINYGLTF_TYPE_SCALAR;
    g.accessors.push_back(ap), g.accessors.push_back(an), g.accessors.push_back(ai);
    tinygltf::Primitive prim;
    prim.attributes["POSITION"] = ac0, prim.attributes["NORMAL"] = ac0 + 1;
    prim.indices = ac0 + 2;
    prim.material = material_of(m.kind);
    prim.mode = TINYGLTF_MODE_TRIANGLES;
    tinygltf::Mesh gm;
    gm.name = m.id;
    gm.primitives.push_back(prim);
    g.meshes.push_back(gm);
    tinygltf::Node node;
    node.name = m.id;
    node.mesh = static_cast<int>(g.meshes.size()) - 1;
    node.extras = to_value(m.extras);
    g.nodes.push_back(node);
    const int k = static_cast<int>(g.nodes.size()) - 1;
    const auto it = m.extras.contains("room") ? room_node.find(m.extras["room"].get<std::string>()) : room_node.end();
    if (it != room_node.end()) g.nodes[it->second].children.push_back(k);
    else root.children.push_back(k);
  }
  for (auto& [id, k] : room_node) root.children.push_back(k);
  align();
  g.buffers.push_back(buf);
  g.nodes.push_back(root);
  tinygltf::Scene scene;
  scene.name = "storey";
  scene.nodes = {static_cast<int>(g.nodes.size()) - 1};
  g.scenes.push_back(scene);
  g.defaultScene = 0;
  const std::string tmp = path + ".tmp.glb";
  tinygltf::TinyGLTF writer;
  if (!writer.WriteGltfSceneToFile(&g, tmp, true, true, false, true)) throw std::runtime_error(path + ": cannot write the GLB");
  // Re-publish through the atomic writer (fsync + rename) so a reader never sees half a file.
  std::FILE* f = std::fopen(tmp.c_str(), "rb");
  if (!f) throw std::runtime_error(tmp + ": cannot read back");
  std::string bytes;
  char chunk[1 << 16];
  for (std::size_t n; (n = std::fread(chunk, 1, sizeof chunk, f)) > 0;) bytes.append(chunk, n);
  std::fclose(f);
  std::filesystem::remove(tmp);
  write_text_atomic(path, bytes);
}

}  // namespace roomtrace::exporter
