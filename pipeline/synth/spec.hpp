#pragma once
// What a preset describes: rooms (polygons, walls, openings), extra solids and scan
// positions. Internal to synth.
#include <random>
#include <string>
#include <vector>

#include "pipeline/synth/scene.hpp"

namespace roomtrace::synth {

struct V2 {
  double x = 0, y = 0;
};

struct OpeningSpec {
  std::string kind = "window";  // window | door
  double u0 = 0, width = 1, sill = 0.9, height = 1.2;  // m, in the wall's frame (u from the wall start)
  bool mullion = false;  // a vertical bar in the middle, inside the occupancy distance
  bool fan = false;      // a box mounted in the lower part of the window
  bool open = true;      // doors: open (see through) or closed (a leaf behind the wall plane)
  bool corridor = true;  // open doors: a corridor behind (false between two generated rooms)
  bool leaf = true;      // open doors: a leaf swung outward (one of a shared door's two sides has none)
  double pane = 0;       // windows: m behind the wall's inner face of a glass pane that returns points (0 = glass gives none)
};

struct RoomSpec {
  std::string id;
  std::vector<V2> polygon;  // counter-clockwise
  double floor_z = 0, ceiling_z = 2.8;
  std::vector<double> thickness;                 // per wall (edge k: polygon[k] → polygon[k+1])
  std::vector<std::vector<OpeningSpec>> openings;  // per wall
};

struct SceneSpec {
  std::vector<RoomSpec> rooms;
  std::vector<Solid> extra;  // clutter and the world outside
  std::vector<V3> scans;     // scanner positions
  bool leaves_inward = false;  // open door leaves swing into the room (merged clouds keep them)
};

bool inside_polygon(const std::vector<V2>& poly, double x, double y);

// Builds the named preset; throws std::invalid_argument listing the known names.
SceneSpec make_preset(const std::string& name, std::mt19937_64& rng, int rooms);
const std::vector<std::string>& preset_names();

// Turns the spec into solids: walls with holes, slabs, frames, door leaves, corridors.
void build_solids(const SceneSpec& spec, Scene& scene);

}  // namespace roomtrace::synth
