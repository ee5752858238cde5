#pragma once
#include <string>

#include "pipeline/core/point_cloud.hpp"

namespace roomtrace::io {

struct PlyWriteOptions {
  bool binary = true;       // binary_little_endian, else ascii
  bool double_xyz = false;  // also chosen automatically when |offset| > 1e4 m (float would lose mm)
};

// Writes world coordinates and every attribute (rgb as uchar red/green/blue, normal as
// nx/ny/nz, label/instance/scan_id/surface/source as int, the rest float). Atomic.
void write_ply(const std::string& path, const PointCloud& cloud, const PlyWriteOptions& opt = {});

}  // namespace roomtrace::io
