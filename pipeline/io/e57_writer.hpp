#pragma once
// E57 writer: scans with poses, written as scanners export them (spherical scaled integers,
// invalid-state records) or as cartesian floats.
#include <array>
#include <string>
#include <vector>

#include "pipeline/core/point_cloud.hpp"

namespace roomtrace::io {

struct E57WriteScan {
  const PointCloud* cloud = nullptr;  // world (file) frame; stored in the scan's frame (inverse pose)
  std::string name, guid;             // guid "" = derived from the name
  std::array<double, 4> quat_wxyz{1, 0, 0, 0};  // the scan's pose: file = R * scan + translation
  Vec3d translation{0, 0, 0};
  bool pose = true;  // false: no pose element (cartesian points of an unknown scanner position)
  // > 0 with row_index/column_index attributes (column-major, rows ascending): the grid's
  // cells without a point, up to the end of the last column, are written as records with
  // sphericalInvalidState 2.
  int grid_rows = 0;
};

struct E57WriteOptions {
  enum class Coords { spherical, cartesian_float, cartesian_double } coords = Coords::spherical;
  double range_step = 1e-4;  // m, ScaledInteger step of sphericalRange
  double angle_step = 1e-6;  // rad, ScaledInteger step of azimuth and elevation
  int intensity_bits = 16;   // ScaledInteger intensity over the 0..1 limits
  void check() const;        // throws OptionError naming the field
};

// Writes intensity (0..1), rgb (0..255), row_index/column_index when the cloud has them. Atomic.
void write_e57(const std::string& path, const std::vector<E57WriteScan>& scans, const E57WriteOptions& opt = {});

}  // namespace roomtrace::io
