#pragma once
// Scan readers. Every reader streams, drops NaN/Inf points (counted in
// PointCloud::dropped_nonfinite) and throws InputError naming file and line or byte offset.
#include <cstdint>
#include <cstdio>
#include <functional>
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
  std::string scan;                 // E57: one scan by index ("0") or guid; "" = every scan
  bool e57_apply_pose = true;       // E57: false = points stay in each scan's own frame
  // Called once per scan as soon as its header is read, with the points it promises (after
  // the check that the file can hold them), before the body; may throw to refuse the scan.
  // Text formats (xyz, pts, 3DTK) have no count and do not call it.
  std::function<void(std::uint64_t points)> on_header;
  // Stop after the header: every scan comes back with no points (a job's points counted up front).
  bool header_only = false;
  // Positions only, every other property skipped (a job spills xyz and nothing else). PLY, E57.
  bool xyz_only = false;
  // Bytes of this file read so far, called once per read window (1 MiB): the job's progress.
  std::function<void(std::uint64_t bytes)> on_bytes;
  // Streamed: each window of points read (n points, 3 floats each, local to `offset`) is
  // handed here and not kept, so a scan is never held whole (the scan comes back without
  // points, their count in cloud.streamed; other attributes are dropped). Binary PLY, binary
  // PCD and LAS stream a window (~1 MiB of the file) at a time, E57 65,536 records at a time;
  // the other formats hand their points on once read. for_each_input hands them on in the job's frame and offset.
  std::function<void(const float* xyz, std::size_t n, const Vec3d& offset)> on_points;
  // for_each_input: called with each input's path before it is opened.
  std::function<void(const std::string& path)> on_open;
  // E57: called before each scan's points are read (with on_points, where one scan's points
  // end and the next's begin: a file's scans come back after all of them are read).
  std::function<void()> on_scan;
};

// The points a reader holds so far go to opt.on_points (when set) and the cloud keeps none:
// called by the readers after each window.
inline void hand_on_points(PointCloud& c, const ReadOptions& opt) {
  if (!opt.on_points || c.empty()) return;
  opt.on_points(c.xyz().data(), c.size(), c.offset());
  c.streamed += c.size();
  c.truncate(0);
  for (auto& a : c.attributes_mut()) a.data.clear();
}

// Known format names: ply, xyz (also .txt/.pts text columns), pts, pcd, uos (3DTK .3d),
// xyz3dtk (3DTK xyz), las, e57; laz is recognised and refused.
std::string detect_format(const std::string& path);

struct Scan {
  std::string file;
  std::string format;
  PointCloud cloud;
  std::vector<std::string> warnings;
  std::size_t dropped_invalid = 0;  // E57: records whose invalid-state field was set
  // E57 only: which scan of /data3D this is, its name, guid, prototype fields, pose.
  int e57_index = -1;
  std::string e57_name, e57_guid;
  std::vector<std::string> e57_fields;
  bool e57_pose = false;
};
// One scan; an E57 file must then hold exactly one (or opt.scan picks one).
Scan read_scan(const std::string& path, const ReadOptions& opt = {});
// Every scan in the file: one for most formats, each selected /data3D scan for E57.
std::vector<Scan> read_scans(const std::string& path, const ReadOptions& opt = {});

// Stream entry points (used by read_scan and the fuzz targets); `name` appears in errors.
PointCloud read_ply(std::FILE* f, const std::string& name, const ReadOptions& opt);
PointCloud read_text(std::FILE* f, const std::string& name, const ReadOptions& opt, bool pts);
PointCloud read_pcd(std::FILE* f, const std::string& name, const ReadOptions& opt);
PointCloud read_las(std::FILE* f, const std::string& name, const ReadOptions& opt);
// E57: each scan's points in the file's frame (its pose applied), origin = pose translation.
// Scans share one offset; invalid-state records are dropped and counted.
std::vector<Scan> read_e57(std::FILE* f, const std::string& name, const ReadOptions& opt);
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
