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
struct IfcOptions {
  double wall_thickness = 0.20;  // m, walls are extruded this far behind their inner face
  double slab_thickness = 0.20;  // m, the floor slab below the floor
};
// IFC4 (IFC-SPF): project, site, building, storey, a space per room (Pset_SpaceCommon,
// Qto_SpaceBaseQuantities, space boundaries), IfcWall per wall, IfcSlab floor, IfcCovering
// ceiling, IfcOpeningElement voiding its wall filled by an IfcWindow or IfcDoor. GlobalIds
// derive from job_id and the element id, so a re-run gives the same ids.
void write_ifc(const nlohmann::json& model, const std::string& path, const std::string& job_id, const IfcOptions& opt = {});
// The 22-character IFC GlobalId of a name-based UUID of `seed`.
std::string ifc_guid(const std::string& seed);

// Wavefront OBJ with one group per surface and opening, and its .mtl beside it (z up, as the model).
void write_obj(const nlohmann::json& model, const std::string& path);

}  // namespace roomtrace::exporter
