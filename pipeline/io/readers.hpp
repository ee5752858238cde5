#pragma once
// Scan readers. Every reader streams, drops NaN/Inf points (counted in
// PointCloud::dropped_nonfinite) and throws InputError naming file and line or byte offset.
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/core/point_cloud.hpp"

namespace roomtrace::io {

struct ReadOptions {
  std::string format;               // "" = detect by content, then extension
  std::string columns;              // text formats: e.g. "x y z r g b label instance"; "" = header or default
  std::optional<Vec3d> offset;      // shared origin offset for a multi-scan job (m)
  std::string pose_file;            // 3DTK: .pose or .frames; "" = look beside the scan
  std::size_t max_line = 1u << 20;  // longest accepted text line (bytes)
};

// Known format names: ply, xyz (also .txt/.pts text columns), pts, pcd, uos (3DTK .3d),
// xyz3dtk (3DTK xyz), las; laz and e57 are recognised and refused.
std::string detect_format(const std::string& path);

struct Scan {
  std::string file;
  std::string format;
  PointCloud cloud;
  std::vector<std::string> warnings;
};
Scan read_scan(const std::string& path, const ReadOptions& opt = {});

// Stream entry points (used by read_scan and the fuzz targets); `name` appears in errors.
PointCloud read_ply(std::FILE* f, const std::string& name, const ReadOptions& opt);
PointCloud read_text(std::FILE* f, const std::string& name, const ReadOptions& opt, bool pts);
PointCloud read_pcd(std::FILE* f, const std::string& name, const ReadOptions& opt);
PointCloud read_las(std::FILE* f, const std::string& name, const ReadOptions& opt);
// 3DTK: points in left-handed, y-up centimetres (uos) or right-handed z-up centimetres
// (xyz3dtk), transformed by the pose, returned right-handed z-up metres.
PointCloud read_3dtk(std::FILE* f, const std::string& name, const ReadOptions& opt, bool rh_xyz,
                     const std::string& pose_path);

// Maps a property/column name to the canonical attribute (e.g. red→rgb[0]); internal but shared.
struct AttrSlot {
  std::string name;  // "" when the column is x, y or z
  int component = 0;
  int components = 1;
  int axis = -1;     // 0,1,2 for x,y,z
};
AttrSlot canonical_attribute(const std::string& column);

}  // namespace roomtrace::io
