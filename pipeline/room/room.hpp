#pragma once
// The room model (stage `room`): floor, ceiling and walls from the detected planes, walls
// chosen on the concave hull (2D alpha shape) of the vertical planes, clutter discarded.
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
  double alpha = 0.0;               // m, alpha radius of the concave hull; 0 = 6 hull cells, at least 0.25
  double hull_cell = 0.04;          // m, grid of the projected points fed to the alpha shape
  double min_support = 0.25;        // m, hull boundary length a plane must carry to be a wall candidate
  double max_gap = 3.0;             // m, coplanar wall pieces are bridged across gaps up to this
  double corner_gap = 1.5;          // m, an open ring's walls are extended to an unseen corner by up to this
  double merge_angle_deg = 2.0;     // deg, wall pieces within this angle...
  double merge_offset = 0.05;       // m, ...and this offset are one wall
  bool allow_missing_ceiling = false;  // build the room without a ceiling (a warning) instead of failing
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
};

struct RoomSummary {
  int planes_in = 0, horizontal = 0, vertical = 0, other = 0;
  int wall_pieces = 0, walls = 0;
  std::vector<std::pair<std::string, int>> discarded;  // reason, count
  double alpha = 0;
  std::array<double, 2> band{0, 0};  // z range of the points that made the outline
  double seconds = 0;
  std::vector<std::string> warnings;
};

struct RoomModel {
  std::string id = "R1";
  double floor_z = 0;
  std::optional<double> ceiling_z;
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

RoomModel build_room(const PointCloud& cloud, const PlanesResult& planes, const std::vector<Vec3d>& scanner_origins,
                     const RoomOptions& opt);

}  // namespace roomtrace
