#include <assimp/Exporter.hpp>
#include <assimp/scene.h>

#include <unistd.h>

#include <filesystem>
#include <stdexcept>

#include "pipeline/core/atomic_file.hpp"
#include "export/exporters.hpp"
#include "export/mesh.hpp"

namespace roomtrace::exporter {
using nlohmann::json;

void write_obj(const json& model, const std::string& path) {
  const std::vector<Mesh> meshes = room_meshes(model);
  static const char* kinds[] = {"wall", "floor", "ceiling", "window", "door"};
  static const float colours[][3] = {{0.85f, 0.85f, 0.82f}, {0.55f, 0.42f, 0.30f}, {0.95f, 0.95f, 0.95f}, {0.55f, 0.75f, 0.95f}, {0.45f, 0.28f, 0.15f}};
  aiScene scene;  // owns what we hand it (freed by its destructor)
  scene.mNumMaterials = 5;
  scene.mMaterials = new aiMaterial*[5];
  for (int k = 0; k < 5; ++k) {
    auto* m = new aiMaterial();
    aiString name(kinds[k]);
    m->AddProperty(&name, AI_MATKEY_NAME);
    aiColor3D c(colours[k][0], colours[k][1], colours[k][2]);
    m->AddProperty(&c, 1, AI_MATKEY_COLOR_DIFFUSE);
    const float opacity = k == 3 ? 0.35f : 1.0f;
    m->AddProperty(&opacity, 1, AI_MATKEY_OPACITY);
    scene.mMaterials[k] = m;
  }
  std::vector<const Mesh*> used;
  for (auto& m : meshes)
    if (!m.indices.empty()) used.push_back(&m);
  scene.mNumMeshes = static_cast<unsigned>(used.size());
  scene.mMeshes = new aiMesh*[used.size()];
  scene.mRootNode = new aiNode("roomtrace");
  scene.mRootNode->mNumChildren = static_cast<unsigned>(used.size());
  scene.mRootNode->mChildren = new aiNode*[used.size()];
  for (std::size_t i = 0; i < used.size(); ++i) {
    const Mesh& src = *used[i];
    auto* m = new aiMesh();
    m->mName = src.id;
    m->mPrimitiveTypes = aiPrimitiveType_TRIANGLE;
    m->mNumVertices = static_cast<unsigned>(src.positions.size());
    m->mVertices = new aiVector3D[m->mNumVertices];
    m->mNormals = new aiVector3D[m->mNumVertices];
    for (unsigned v = 0; v < m->mNumVertices; ++v) {
      m->mVertices[v] = aiVector3D(static_cast<float>(src.positions[v][0]), static_cast<float>(src.positions[v][1]), static_cast<float>(src.positions[v][2]));
      m->mNormals[v] = aiVector3D(static_cast<float>(src.normals[v][0]), static_cast<float>(src.normals[v][1]), static_cast<float>(src.normals[v][2]));
    }
    m->mNumFaces = static_cast<unsigned>(src.indices.size() / 3);
    m->mFaces = new aiFace[m->mNumFaces];
    for (unsigned f = 0; f < m->mNumFaces; ++f) {
      m->mFaces[f].mNumIndices = 3;
      m->mFaces[f].mIndices = new unsigned[3]{src.indices[3 * f], src.indices[3 * f + 1], src.indices[3 * f + 2]};
    }
    m->mMaterialIndex = 0;
    for (unsigned k = 0; k < 5; ++k)
      if (src.kind == kinds[k]) m->mMaterialIndex = k;
    scene.mMeshes[i] = m;
    auto* node = new aiNode(src.id);
    node->mParent = scene.mRootNode;
    node->mNumMeshes = 1;
    node->mMeshes = new unsigned[1]{static_cast<unsigned>(i)};
    scene.mRootNode->mChildren[i] = node;
  }
  // assimp writes FILE.obj and FILE.mtl itself; write under temp names, then rename both.
  namespace fs = std::filesystem;
  const fs::path final_obj(path), tmp_obj = fs::path(path).replace_filename(".tmp-" + final_obj.filename().string());
  Assimp::Exporter ex;
  if (ex.Export(&scene, "obj", tmp_obj.string()) != AI_SUCCESS) throw std::runtime_error(path + ": " + ex.GetErrorString());
  const fs::path tmp_mtl = fs::path(tmp_obj).replace_extension(".mtl"), final_mtl = fs::path(final_obj).replace_extension(".mtl");
  // The .obj names its .mtl; point it at the final name.
  std::string text;
  {
    std::FILE* f = std::fopen(tmp_obj.c_str(), "rb");
    char chunk[1 << 16];
    for (std::size_t n; f && (n = std::fread(chunk, 1, sizeof chunk, f)) > 0;) text.append(chunk, n);
    if (f) std::fclose(f);
  }
  const std::string from = "mtllib " + tmp_mtl.filename().string(), to = "mtllib " + final_mtl.filename().string();
  if (auto at = text.find(from); at != std::string::npos) text.replace(at, from.size(), to);
  std::FILE* f = std::fopen(tmp_obj.c_str(), "wb");
  if (!f) throw std::runtime_error(path + ": cannot rewrite");
  const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  if (std::fclose(f) != 0 || !ok) throw std::runtime_error(path + ": cannot rewrite");
  // The .mtl first: an .obj under its final name always finds its materials.
  publish_file_atomic(tmp_mtl.string(), final_mtl.string());
  publish_file_atomic(tmp_obj.string(), final_obj.string());
}

}  // namespace roomtrace::exporter
