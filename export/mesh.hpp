#pragma once
// Triangle meshes of a model.json room: walls with their openings cut out, floor and
// ceiling polygons, and a panel per opening. Shared by the GLB and OBJ exporters.
#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace roomtrace::exporter {

using P3 = std::array<double, 3>;

struct Mesh {
  std::string id, kind;  // floor | ceiling | wall | window | door
  std::vector<P3> positions, normals;
  std::vector<std::uint32_t> indices;  // triangles, counter-clockwise seen from the normal side
  nlohmann::json extras;               // id, kind, dimensions
};

// A wall quad (corners bottom-start, top-start, top-end, bottom-end) with holes where its
// openings are (rectangles in the wall's own frame), split into rectangles that avoid them.
Mesh wall_mesh(const nlohmann::json& surface);
// A simple polygon (ear clipping), facing along `normal`.
Mesh polygon_mesh(const nlohmann::json& surface);
// A panel filling an opening, `inset` metres behind the wall surface.
Mesh opening_mesh(const nlohmann::json& opening, const P3& wall_normal, double inset);

// Every mesh of every room: surfaces then openings.
std::vector<Mesh> room_meshes(const nlohmann::json& model);

}  // namespace roomtrace::exporter
