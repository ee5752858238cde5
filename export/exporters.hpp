#pragma once
// The model's exports, each from model.json alone (so the daemon can produce them too):
// GLB (tinygltf; assimp 5.2.5's glTF writer drops names and extras) and OBJ + MTL (assimp).
#include <nlohmann/json.hpp>
#include <string>

namespace roomtrace::exporter {

// glTF 2.0 binary: y up (glTF's convention; model.json is z up), vertices relative to the
// model's origin_offset (kept in the root node's translation and extras), one node per
// surface and per opening with id/kind/dimensions in `extras`, a material per kind.
void write_glb(const nlohmann::json& model, const std::string& path);
// Wavefront OBJ with one group per surface and opening, and its .mtl beside it (z up, as the model).
void write_obj(const nlohmann::json& model, const std::string& path);

}  // namespace roomtrace::exporter
