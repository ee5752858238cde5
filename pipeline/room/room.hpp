#pragma once
// One room's model (floor, ceiling, walls) and the room stage's options; the stage itself
// builds a whole storey (storey.hpp).
#include <array>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "pipeline/core/point_cloud.hpp"
#include "pipeline/planes/planes.hpp"

namespace roomtrace {

struct RoomOptions {
  double angle_epsilon_deg = 3.0;   // deg, horizontal/vertical split tolerance
  double min_floor_area = 1.5;      // m², floor and ceiling candidates at least this large
  double layer_merge = 0.05;        // m, horizontal pieces within this height are one layer
  double min_support = 0.25;        // m, length of wall (floor to ceiling, or over clutter to it) a candidate needs
  double max_gap = 3.0;             // m, an unseen gap in a wall (a shelf in front) is bridged up to this
  double merge_angle_deg = 2.0;     // deg, wall pieces within this angle...
  double merge_offset = 0.05;       // m, ...and this offset are one wall
  bool allow_missing_ceiling = true;   // build rooms without a ceiling (walls end at their points' top, a warning) instead of failing
  // The storey's plan (storey.hpp):
  double plan_cell = 0.10;          // m, grid of the floor/ceiling coverage and ray maps
  double extend = 0;                // m, a wall candidate's line reaches this plus its seen length past its ends in the
                                    // cell complex; 0 = the whole line (an unscanned corner still closes)
  double wall_top_tolerance = 0.35; // m, a wall's points reach within this of the ceiling over it
  double min_wall_span = 0.8;       // m, a wall seen only over clutter spans at least this (beams, ducts span less)
  double door_min_width = 0.6;      // m, a gap under a lintel this wide...
  double door_max_width = 1.6;      // m, ...up to this is a door between two rooms
  double smoothness = 1.0;          // m, weight of cutting the plan where no wall stands, per m of cut
  double min_wall_length = 0.2;     // m, shorter walls of a room outline are steps between two rooms' lines, removed
  double min_room_area = 1.5;       // m², smaller inside regions are no room (door reveals, slivers)
  double wall_margin = 0.06;        // m, floor/ceiling points this near a wall line are no evidence of floor space (wall feet)
  double max_wall_thickness = 0.5;  // m, two facing walls of two rooms at most this apart are one wall
  void check() const;
};

struct RoomSurface {
  std::string id, kind;                       // kind: floor | ceiling | wall
  std::array<double, 3> normal{0, 0, 1};      // unit, into the room; n·p + d = 0
  double d = 0;
  std::vector<std::array<double, 3>> corners;  // counter-clockwise seen from inside
  double rms = 0;
  std::size_t inliers = 0;
  std::vector<std::uint32_t> inlier_indices;  // into the planes' input cloud
  std::vector<int> planes;                    // indices of the merged detected planes
  bool unseen = false;                        // wall: no wall seen on this edge; the room is closed along the plan's line
};

struct RoomSummary {
  int planes_in = 0, horizontal = 0, vertical = 0, other = 0;
  int wall_pieces = 0, walls = 0;
  std::vector<std::pair<std::string, int>> discarded;  // reason, count
  double seconds = 0;
  std::vector<std::string> warnings;
};

struct RoomModel {
  std::string id = "R1";
  double floor_z = 0;
  std::optional<double> ceiling_z;
  bool ceiling_inferred = false;               // no ceiling seen: ceiling_z is where the walls' points end
  std::vector<std::array<double, 2>> polygon;  // counter-clockwise, world xy
  std::vector<RoomSurface> surfaces;           // walls in polygon order, then floor, ceiling
  RoomSummary summary;
};

// Throws RoomError when walls, floor or ceiling cannot be found; the message says which are
// missing and lists the planes that were seen.
class RoomError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The largest room of the storey (build_storey), named R1: for callers that want one room.
RoomModel build_room(const PointCloud& cloud, const PlanesResult& planes, const std::vector<Vec3d>& scanner_origins,
                     const RoomOptions& opt);

}  // namespace roomtrace
